//! Sliding-window bias convergence (issue 7): on the full simulator office (4 U-turns, 61 s),
//! the window's gyro and accelerometer bias estimates must agree with the simulator's true
//! biases (`gt_bias.csv`) to within 2x the window's own marginal standard deviation: the
//! per-axis median of `|estimate - truth| / sigma` over the keyframes of the second half of the
//! run must be below 2. The LiDAR noise model is set to 5 cm per match, the value at which the
//! window's covariance is consistent here (docs/estimator.md); with the default 2 cm the
//! horizontal accelerometer axes are 2.5-3.7 sigma off.
//!
//! Needs the full scenarios (`bash scripts/gen_scenarios.sh`, `$MMSLAM_SIM_FULL/office/` or
//! `data/sim/office/`), so it is `#[ignore]`d (about a minute):
//! `cargo test --release --test window_bias -- --ignored`.

#![allow(clippy::unwrap_used)] // tests may unwrap (style.md)

mod common;

use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::Rig;
use mmslam::config::Config;
use mmslam::odometry::OdometryMode;
use mmslam::pipeline::{RunOptions, run};
use mmslam::report::Reporter;

/// `(t_s, [bg_x, bg_y, bg_z, ba_x, ba_y, ba_z])` rows of the simulator's bias file.
fn true_biases(path: &std::path::Path) -> Vec<(f64, [f64; 6])> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            (v[0], [v[1], v[2], v[3], v[4], v[5], v[6]])
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
#[ignore = "full scenario, a minute: cargo test --release --test window_bias -- --ignored"]
fn window_biases_converge_within_two_sigma_on_the_office() {
    let Some(dir) = common::scenario_dir("MMSLAM_SIM_FULL", "sim", "office") else {
        return;
    };
    let mut config = Config::default();
    config.odometry.mode = OdometryMode::Window;
    config.window.lidar_sigma_m = Some(0.05);
    let rig = Rig::load(&dir.join("rig.toml")).unwrap();
    let mut rep = Reporter::new();
    let bag = dir.join("office.bag");
    let stream = SensorStream::open(&bag, Some(&rig), &RoleOverrides::default(), &mut rep).unwrap();
    let options = RunOptions {
        no_loops: true,
        ..RunOptions::default()
    };
    let out = run(&stream, &config, &options, &mut rep, &mut |_| {}).unwrap();
    let truth = true_biases(&dir.join("gt_bias.csv"));
    let (t0, t1) = (
        out.frames.first().unwrap().t.as_secs_f64(),
        out.frames.last().unwrap().t.as_secs_f64(),
    );
    let mut ratios: [Vec<f64>; 6] = Default::default();
    for f in &out.frames {
        let t = f.t.as_secs_f64();
        let sigma = f.window.as_ref().and_then(|w| w.bias_sigma);
        let (Some(sigma), Some(bg), Some(ba)) = (sigma, f.bias_gyro, f.bias_accel) else {
            continue;
        };
        if t < 0.5 * (t0 + t1) {
            continue;
        }
        let at = truth
            .partition_point(|(tt, _)| *tt < t)
            .min(truth.len() - 1);
        let est = [bg[0], bg[1], bg[2], ba[0], ba[1], ba[2]];
        for k in 0..6 {
            ratios[k].push((est[k] - truth[at].1[k]).abs() / sigma[k]);
        }
    }
    assert!(ratios[0].len() >= 50, "{} keyframes", ratios[0].len());
    let med: Vec<f64> = ratios.into_iter().map(median).collect();
    eprintln!("median |err|/sigma (gyro xyz, accel xyz): {med:.2?}");
    for (k, m) in med.iter().enumerate() {
        assert!(*m < 2.0, "axis {k}: median |err|/sigma {m:.2}");
    }
}
