//! `mmslam eval`: APE / RPE / end-to-end error of estimates against a ground truth, numbers
//! that agree with evo. Exit codes (stable, see docs/eval.md): 0 ok, 1 error, 3 a `--max-*`
//! bound was crossed.

use anyhow::Context;
use clap::ValueEnum;
use mmslam::eval::{self, Align, DeltaUnit, EvalParams, EvalResult, Thresholds, TrajFormat};
use std::path::PathBuf;
use std::process::ExitCode;

/// A `--max-*` bound was crossed.
pub const EXIT_THRESHOLD: u8 = 3;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FormatArg {
    Tum,
    Kitti,
    Euroc,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum AlignArg {
    Se3,
    Sim3,
    Origin,
    None,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum UnitArg {
    Frames,
    M,
    S,
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Ground truth file (with --bag: its topic).
    #[arg(long)]
    pub gt: String,
    /// Estimated trajectories (with --bag: topics).
    #[arg(required = true)]
    pub est: Vec<String>,
    /// File layout: tum, kitti (3x4 matrices), euroc (GT as EuRoC CSV, estimates as TUM).
    #[arg(long, value_enum, default_value = "tum")]
    pub format: FormatArg,
    /// KITTI times file (one stamp per line), used for GT and estimates.
    #[arg(long)]
    pub gt_times: Option<PathBuf>,
    /// Read GT and estimates as pose topics of this ROS 1 bag.
    #[arg(long)]
    pub bag: Option<PathBuf>,
    /// Alignment of each estimate to the GT [default: se3].
    #[arg(long, value_enum)]
    pub align: Option<AlignArg>,
    /// Largest stamp difference for association, seconds [default: 0.01].
    #[arg(long)]
    pub max_diff: Option<f64>,
    /// Added to the estimate stamps before association, seconds [default: 0].
    #[arg(long)]
    pub t_offset: Option<f64>,
    /// RPE pair distance [default: 1].
    #[arg(long)]
    pub rpe_delta: Option<f64>,
    /// Unit of --rpe-delta [default: frames].
    #[arg(long, value_enum)]
    pub rpe_unit: Option<UnitArg>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write an SVG plot (top view + APE over time).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Exit with 3 if ape.trans.rmse exceeds this many metres.
    #[arg(long)]
    pub max_ape: Option<f64>,
    /// Exit with 3 if rpe.trans.rmse exceeds this many metres.
    #[arg(long)]
    pub max_rpe: Option<f64>,
    /// Exit with 3 if end_to_end.m exceeds this many metres.
    #[arg(long)]
    pub max_end_to_end: Option<f64>,
}

impl EvalArgs {
    fn params(&self) -> EvalParams {
        let d = EvalParams::default();
        EvalParams {
            align: self.align.map_or(d.align, |a| match a {
                AlignArg::Se3 => Align::Se3,
                AlignArg::Sim3 => Align::Sim3,
                AlignArg::Origin => Align::Origin,
                AlignArg::None => Align::None,
            }),
            max_diff_s: self.max_diff.unwrap_or(d.max_diff_s),
            t_offset_s: self.t_offset.unwrap_or(d.t_offset_s),
            rpe_delta: self.rpe_delta.unwrap_or(d.rpe_delta),
            rpe_unit: self.rpe_unit.map_or(d.rpe_unit, |u| match u {
                UnitArg::Frames => DeltaUnit::Frames,
                UnitArg::M => DeltaUnit::M,
                UnitArg::S => DeltaUnit::S,
            }),
        }
    }

    fn thresholds(&self) -> Thresholds {
        Thresholds {
            max_ape_m: self.max_ape,
            max_rpe_m: self.max_rpe,
            max_end_to_end_m: self.max_end_to_end,
        }
    }

    fn trajectory_format(&self) -> TrajFormat {
        match self.format {
            FormatArg::Tum => TrajFormat::Tum,
            FormatArg::Kitti => TrajFormat::Kitti,
            FormatArg::Euroc => TrajFormat::Euroc,
        }
    }

    fn load(&self, name: &str, is_gt: bool) -> anyhow::Result<eval::Trajectory> {
        let times = self.gt_times.as_deref();
        let traj = match &self.bag {
            Some(bag) => eval::bag::read_bag_topic(bag, name)?,
            None if is_gt => eval::read::read_gt(name.as_ref(), self.trajectory_format(), times)?,
            None => eval::read::read_est(name.as_ref(), self.trajectory_format(), times)?,
        };
        Ok(traj)
    }
}

fn table(r: &EvalResult) -> String {
    let mut s = format!(
        "{}\n  vs {}: {} of {} estimated poses matched ({} GT poses)\n",
        r.est, r.gt, r.n_matched, r.n_est, r.n_gt
    );
    s.push_str(&format!(
        "  {:<14} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>6}\n",
        "metric", "rmse", "mean", "median", "std", "min", "max", "n"
    ));
    let rows = [
        ("ape.trans [m]", &r.ape_trans),
        ("ape.rot [deg]", &r.ape_rot_deg),
        ("rpe.trans [m]", &r.rpe_trans),
        ("rpe.rot [deg]", &r.rpe_rot_deg),
    ];
    for (name, st) in rows {
        s.push_str(&format!(
            "  {name:<14} {:>10.6} {:>10.6} {:>10.6} {:>10.6} {:>10.6} {:>10.6} {:>6}\n",
            st.rmse, st.mean, st.median, st.std, st.min, st.max, st.n
        ));
    }
    s.push_str(&format!(
        "  end-to-end {:.6} m = {:.4} % of the {:.3} m path (GT path {:.3} m)\n",
        r.end_to_end_m,
        r.percent_of_path(),
        r.path_length_m,
        r.gt_path_length_m
    ));
    s
}

fn json(results: &[EvalResult], params: &EvalParams) -> anyhow::Result<String> {
    let items: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let mut obj = serde_json::Map::new();
            obj.insert("est".into(), r.est.clone().into());
            obj.insert("n_matched".into(), r.n_matched.into());
            obj.insert("n_est".into(), r.n_est.into());
            obj.insert("n_gt".into(), r.n_gt.into());
            obj.insert("alignment".into(), serde_json::to_value(r.alignment)?);
            for (k, v) in r.metrics() {
                // Counts are integers in the JSON.
                let value = if k.ends_with(".n") {
                    serde_json::Value::from(v as u64)
                } else {
                    serde_json::Value::from(v)
                };
                obj.insert(k, value);
            }
            Ok(serde_json::Value::Object(obj))
        })
        .collect::<anyhow::Result<_>>()?;
    let gt = results.first().map(|r| r.gt.clone()).unwrap_or_default();
    let doc = serde_json::json!({ "gt": gt, "params": params, "results": items });
    Ok(serde_json::to_string_pretty(&doc)?)
}

/// Runs `mmslam eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let params = args.params();
    let gt = args
        .load(&args.gt, true)
        .context("reading the ground truth")?;
    let mut results = Vec::new();
    for est_name in &args.est {
        let est = args.load(est_name, false)?;
        let r =
            eval::evaluate(&gt, &est, &params).with_context(|| format!("evaluating {est_name}"))?;
        results.push(r);
    }
    if args.json {
        println!("{}", json(&results, &params)?);
    } else {
        for r in &results {
            print!("{}", table(r));
        }
    }
    if let Some(path) = &args.plot {
        eval::plot::write_svg(path, &results)?;
    }
    let crossed: Vec<String> = results
        .iter()
        .flat_map(|r| r.crossed(&args.thresholds()))
        .collect();
    for msg in &crossed {
        eprintln!("threshold crossed: {msg}");
    }
    Ok(if crossed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_THRESHOLD)
    })
}
