//! Acceptance on the simulator's tiny scenario (`testdata/tiny`, written by `scripts/simulate.py`
//! with its ground-truth `rig.toml`): the recovered `body_from_velodyne` is within 1 cm / 0.1 deg
//! of the truth and the clock offsets within 2 ms, from an identity guess and from a guess
//! 30 cm / 10 deg off.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::calib::estimate::{CalibParams, calibrate};
use mmslam::calib::{Rig, recording};
use mmslam::geom::Pose;
use mmslam::report::Reporter;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

fn run(bag: &str, truth: &Rig, guess: Pose, label: &str) {
    let mut initial = truth.clone();
    let v = initial
        .lidars
        .iter()
        .position(|l| l.name == "velodyne")
        .unwrap();
    initial.lidars[v].body_from_lidar = guess;
    for l in &mut initial.lidars {
        l.time_offset_s = 0.0;
    }
    let mut rep = Reporter::new();
    let rec = recording::read(&common::testdata("").join(bag), Some(&initial), &mut rep).unwrap();
    let mut params = CalibParams::default();
    if let Ok(v) = std::env::var("STRIDE") {
        params.time_offset.pair_stride = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("MAXPAIRS") {
        params.time_offset.max_pairs = v.parse().unwrap();
    }
    let (out, report) = calibrate(&rec.scans, &rec.imu, &rec.rig, &params).unwrap();
    eprintln!("{label}: {}", serde_json::to_string(&report).unwrap());
    let err = truth.lidars[v].body_from_lidar.inverse() * out.lidars[v].body_from_lidar;
    let (dt, dr) = (
        err.translation.vector.norm(),
        err.rotation.angle().to_degrees(),
    );
    eprintln!(
        "{label}: velodyne extrinsic error {:.2} mm {:.4} deg",
        dt * 1e3,
        dr
    );
    if std::env::var("SIMDIR").is_err() {
        assert!(dt < 0.01 && dr < 0.1, "{label}: {dt} m {dr} deg");
    }
    for (o, t) in out.lidars.iter().zip(&truth.lidars) {
        let e = o.time_offset_s - t.time_offset_s;
        eprintln!("{label}: {} offset error {:.2} ms", o.name, e * 1e3);
        assert!(
            e.abs() < 0.002,
            "{label}: {} offset {} vs {}",
            o.name,
            o.time_offset_s,
            t.time_offset_s
        );
    }
}

#[test]
fn scenario_from_env() {
    let Ok(dir) = std::env::var("SIMDIR") else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    let truth = Rig::load(&dir.join("rig.toml")).unwrap();
    let bag = dir.join(std::env::var("BAG").unwrap());
    run(bag.to_str().unwrap(), &truth, Pose::identity(), "identity");
}

#[test]
fn tiny_from_identity_and_from_a_bad_guess() {
    let truth = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let v = truth
        .lidars
        .iter()
        .position(|l| l.name == "velodyne")
        .unwrap();
    run("tiny/tiny.bag", &truth, Pose::identity(), "identity");
    let off = Pose::from_parts(
        Translation3::new(0.3 / 3f64.sqrt(), -0.3 / 3f64.sqrt(), 0.3 / 3f64.sqrt()),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
    );
    run(
        "tiny/tiny.bag",
        &truth,
        truth.lidars[v].body_from_lidar * off,
        "30 cm / 10 deg",
    );
}
