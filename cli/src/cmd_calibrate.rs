//! `mmslam calibrate BAG --out rig.toml [--rig initial.toml] [--json]`: LiDAR extrinsics and clock
//! offsets from a recording that starts (or pauses) standing still and then moves.

use anyhow::{Context, Result};
use mmslam::calib::Rig;
use mmslam::calib::estimate::{CalibParams, CalibReport, calibrate_bag};
use mmslam::output::atomic;
use mmslam::report::Reporter;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// MCAP file, ROS 1 .bag, ROS 2 bag folder or .db3 file.
    pub bag: PathBuf,
    /// Where to write the calibrated rig (TOML). Not written when the calibration is refused.
    #[arg(long)]
    pub out: PathBuf,
    /// Initial rig: topics, the reference LiDAR's factory `body_from_sensor`, initial guesses.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Calibration parameters (TOML, `CalibParams`); defaults otherwise.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

fn load_params(path: Option<&PathBuf>) -> Result<CalibParams> {
    match path {
        Some(p) => Ok(CalibParams::load(p)?),
        None => Ok(CalibParams::default()),
    }
}

/// Runs the calibration; an error (including a refused calibration) leaves `--out` untouched.
pub fn run(args: &CalibrateArgs) -> Result<()> {
    let params = load_params(args.params.as_ref())?;
    let initial = args.rig.as_deref().map(Rig::load).transpose()?;
    if initial.is_none() {
        tracing::warn!(
            "no --rig: topics are detected and the reference LiDAR's body_from_sensor is taken as identity \
             (give the factory IMU-to-LiDAR extrinsic in a rig file for a meaningful body frame)"
        );
    }
    let mut reporter = Reporter::new();
    // Two passes over the bag (metadata, then the chosen scans): memory stays flat in its length.
    let result = calibrate_bag(&args.bag, initial.as_ref(), &params, &mut reporter);
    for w in reporter.warnings() {
        tracing::warn!("{w:?}");
    }
    let (rig, report) =
        result.with_context(|| format!("calibrating from {}", args.bag.display()))?;
    // Temporary file beside `--out`, renamed over it once complete: never half a rig file.
    atomic::write_bytes(&args.out, rig.to_toml_string().as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", summary(&report));
    }
    tracing::info!("wrote {}", args.out.display());
    Ok(())
}

/// Human-readable residuals and verdict.
fn summary(r: &CalibReport) -> String {
    let mut s = format!(
        "verdict: {}\nreference LiDAR: {}\nstationary segment: {:.2} .. {:.2} s (IMU clock), gyro bias [{:.5}, {:.5}, {:.5}] rad/s\n",
        r.verdict,
        r.reference_lidar,
        r.stationary_start_s,
        r.stationary_end_s,
        r.gyro_bias_rad_s[0],
        r.gyro_bias_rad_s[1],
        r.gyro_bias_rad_s[2]
    );
    for l in &r.lidars {
        let t = l.body_from_sensor.translation;
        let q = l.body_from_sensor.rotation_xyzw;
        let _ = writeln!(
            s,
            "\n[{}]{}\n  body_from_sensor: t = [{:.4}, {:.4}, {:.4}] m, q_xyzw = [{:.6}, {:.6}, {:.6}, {:.6}] (changed {:.4} m / {:.3} deg)",
            l.name,
            if l.is_reference { " (reference)" } else { "" },
            t[0],
            t[1],
            t[2],
            q[0],
            q[1],
            q[2],
            q[3],
            l.change_from_initial_m,
            l.change_from_initial_deg
        );
        if let Some(e) = &l.extrinsic {
            let _ = writeln!(
                s,
                "  fit: overlap {:.1} % ({} pts), RMSE {:.3} m, condition {:.0}, 1-sigma {:.1} mm / {:.3} deg, {} iterations",
                e.overlap * 100.0,
                e.overlap_points,
                e.rmse_m,
                e.condition_number,
                e.translation_std_m * 1e3,
                e.rotation_std_deg,
                e.iterations
            );
        }
        if let Some(o) = &l.time_offset {
            let _ = writeln!(
                s,
                "  time_offset_s = {:.4} +- {:.4} s ({} sweep pairs, residual {:.3} deg RMS, rotation rate {:.1} deg/s RMS)",
                o.time_offset_s,
                o.std_s,
                o.num_pairs,
                o.residual_rms_deg,
                o.rotation_rate_rms_deg_s
            );
        }
    }
    s
}
