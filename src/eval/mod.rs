//! Trajectory evaluation that agrees with evo 1.38.1 (`evo_ape` / `evo_rpe`) to 1e-6 relative
//! on the reference cases: readers, time association, alignment, APE, RPE, end-to-end error,
//! CI thresholds and an SVG plot. The rules and equations are in `docs/eval.md`.
//!
//! Pipeline per estimate: read → [`assoc::associate`] → [`align::align`] → metrics.

pub mod align;
pub mod assoc;
pub mod bag;
pub mod map_quality;
pub mod metrics;
pub mod plot;
pub mod read;
pub mod rot;
pub mod traj;

pub use align::{Align, Sim3};
pub use metrics::{DeltaUnit, Stats};
pub use read::TrajFormat;
pub use traj::{Se3, Trajectory};

use crate::Result;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Evaluation settings. The defaults follow evo except the alignment: `se3`, because an
/// odometry frame is never the ground-truth frame (evo's default is no alignment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalParams {
    pub align: Align,
    /// Largest accepted stamp difference when associating, seconds (evo `--t_max_diff`).
    pub max_diff_s: f64,
    /// Added to the estimate's stamps before associating, seconds (evo `--t_offset`).
    pub t_offset_s: f64,
    /// RPE pair distance, in `rpe_unit` (evo `-d`).
    pub rpe_delta: f64,
    pub rpe_unit: DeltaUnit,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams {
            align: Align::Se3,
            max_diff_s: 0.01,
            t_offset_s: 0.0,
            rpe_delta: 1.0,
            rpe_unit: DeltaUnit::Frames,
        }
    }
}

/// CI bounds; a crossed bound makes `mmslam eval` exit with code 3.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Thresholds {
    /// Bound on `ape.trans.rmse`, metres.
    pub max_ape_m: Option<f64>,
    /// Bound on `rpe.trans.rmse`, metres.
    pub max_rpe_m: Option<f64>,
    /// Bound on `end_to_end.m`, metres.
    pub max_end_to_end_m: Option<f64>,
}

/// Per-pose series kept for plotting.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Seconds since the first associated pose, or the pose index when there are no stamps.
    pub x: Vec<f64>,
    /// Whether `x` is time (true) or index (false).
    pub x_is_time: bool,
    pub ape_trans_m: Vec<f64>,
    /// Associated ground-truth and aligned estimated positions.
    pub gt_xyz: Vec<[f64; 3]>,
    pub est_xyz: Vec<[f64; 3]>,
}

/// Everything evaluated for one estimate.
#[derive(Clone, Debug, Serialize)]
pub struct EvalResult {
    pub gt: String,
    pub est: String,
    pub n_gt: usize,
    pub n_est: usize,
    pub n_matched: usize,
    pub alignment: Option<Sim3>,
    pub ape_trans: Stats,
    pub ape_rot_deg: Stats,
    pub rpe_trans: Stats,
    pub rpe_rot_deg: Stats,
    pub end_to_end_m: f64,
    /// Path length of the aligned estimate, metres.
    pub path_length_m: f64,
    pub gt_path_length_m: f64,
    #[serde(skip)]
    pub series: Series,
}

fn push_stats(out: &mut BTreeMap<String, f64>, prefix: &str, s: &Stats) {
    let fields = [
        ("rmse", s.rmse),
        ("mean", s.mean),
        ("median", s.median),
        ("std", s.std),
        ("min", s.min),
        ("max", s.max),
        ("sse", s.sse),
        ("n", s.n as f64),
    ];
    for (k, v) in fields {
        out.insert(format!("{prefix}.{k}"), v);
    }
}

impl EvalResult {
    /// Flat metrics keyed like `ape.trans.rmse`, `rpe.rot.max`, `end_to_end.m` (sorted).
    pub fn metrics(&self) -> BTreeMap<String, f64> {
        let mut m = BTreeMap::new();
        push_stats(&mut m, "ape.trans", &self.ape_trans);
        push_stats(&mut m, "ape.rot", &self.ape_rot_deg);
        push_stats(&mut m, "rpe.trans", &self.rpe_trans);
        push_stats(&mut m, "rpe.rot", &self.rpe_rot_deg);
        m.insert("end_to_end.m".into(), self.end_to_end_m);
        m.insert("end_to_end.percent_of_path".into(), self.percent_of_path());
        m.insert("path_length_m".into(), self.path_length_m);
        m.insert("gt_path_length_m".into(), self.gt_path_length_m);
        m
    }

    /// `100 · end_to_end / path_length` (0 for a path of length 0).
    pub fn percent_of_path(&self) -> f64 {
        if self.path_length_m > 0.0 {
            100.0 * self.end_to_end_m / self.path_length_m
        } else {
            0.0
        }
    }

    /// One message per crossed bound, naming the metric, its value and the bound.
    pub fn crossed(&self, th: &Thresholds) -> Vec<String> {
        let checks = [
            ("ape.trans.rmse", self.ape_trans.rmse, th.max_ape_m),
            ("rpe.trans.rmse", self.rpe_trans.rmse, th.max_rpe_m),
            ("end_to_end.m", self.end_to_end_m, th.max_end_to_end_m),
        ];
        checks
            .into_iter()
            .filter_map(|(k, v, bound)| {
                let b = bound?;
                (v > b || v.is_nan())
                    .then(|| format!("{}: {k} = {v:.6} exceeds the bound {b}", self.est))
            })
            .collect()
    }
}

fn series(gt: &Trajectory, est: &Trajectory, ape: &[f64]) -> Series {
    let xyz = |t: &Trajectory| t.positions().map(|p| [p.x, p.y, p.z]).collect();
    let (x, x_is_time) = match &est.stamps_s {
        Some(s) => {
            let t0 = s.first().copied().unwrap_or(0.0);
            (s.iter().map(|t| t - t0).collect(), true)
        }
        None => ((0..est.len()).map(|i| i as f64).collect(), false),
    };
    Series {
        x,
        x_is_time,
        ape_trans_m: ape.to_vec(),
        gt_xyz: xyz(gt),
        est_xyz: xyz(est),
    }
}

/// Associates, aligns and measures one estimate against the ground truth.
pub fn evaluate(gt: &Trajectory, est: &Trajectory, params: &EvalParams) -> Result<EvalResult> {
    let (gt_a, mut est_a) = assoc::associate(gt, est, params.max_diff_s, params.t_offset_s)?;
    let alignment = align::align(&mut est_a, &gt_a, params.align)?;
    let ape = metrics::ape_trans(&gt_a, &est_a);
    let ape_rot = metrics::ape_rot_deg(&gt_a, &est_a);
    let pairs = metrics::rpe_pairs(&est_a, params.rpe_delta, params.rpe_unit)?;
    let (rpe_t, rpe_r) = metrics::rpe_errors(&gt_a, &est_a, &pairs);
    Ok(EvalResult {
        gt: gt.name.clone(),
        est: est.name.clone(),
        n_gt: gt.len(),
        n_est: est.len(),
        n_matched: gt_a.len(),
        alignment,
        ape_trans: Stats::of(&ape)?,
        ape_rot_deg: Stats::of(&ape_rot)?,
        rpe_trans: Stats::of(&rpe_t)?,
        rpe_rot_deg: Stats::of(&rpe_r)?,
        end_to_end_m: metrics::end_to_end_m(&est_a),
        path_length_m: est_a.path_length_m(),
        gt_path_length_m: gt_a.path_length_m(),
        series: series(&gt_a, &est_a, &ape),
    })
}
