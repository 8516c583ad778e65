//! Acceptance on the simulator's scenarios (`scripts/simulate.py`, ground-truth `rig.toml`
//! beside each bag): the recovered `body_from_velodyne` within 1 cm / 0.1 deg of the truth and
//! the clock offsets within 2 ms, from an identity guess and from a guess 30 cm / 10 deg off,
//! with all initial offsets zero.
//!
//! - `office_short` from the CI set (`bash scripts/gen_scenarios.sh --ci`, written to
//!   `data/sim_ci/`, or `$MMSLAM_SIM_CI`): the full acceptance; skipped when not generated.
//! - the committed `testdata/tiny` (480 Livox points per frame, 1 000 Velodyne points per sweep,
//!   a 6 m x 4 m room whose floor and ceiling the Livox barely sees): too sparse for the bounds
//!   (GICP lands 1.5-6.5 cm off), and the calibration must say so: it is refused as poorly
//!   constrained instead of writing a wrong extrinsic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::calib::estimate::{CalibParams, calibrate};
use mmslam::calib::{Rig, recording};
use mmslam::geom::Pose;
use mmslam::report::Reporter;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

struct Bounds {
    extrinsic_m: f64,
    extrinsic_deg: f64,
    offset_s: f64,
}

fn run(bag: &Path, truth: &Rig, guess: Pose, label: &str, b: &Bounds) {
    let v = truth
        .lidars
        .iter()
        .position(|l| l.name == "velodyne")
        .unwrap();
    let mut initial = truth.clone();
    initial.lidars[v].body_from_lidar = guess;
    for l in &mut initial.lidars {
        l.time_offset_s = 0.0;
    }
    let mut rep = Reporter::new();
    let rec = recording::read(bag, Some(&initial), &mut rep).unwrap();
    let (out, report) = calibrate(&rec.scans, &rec.imu, &rec.rig, &CalibParams::default()).unwrap();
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
    assert!(
        dt < b.extrinsic_m && dr < b.extrinsic_deg,
        "{label}: {dt} m {dr} deg"
    );
    for (o, t) in out.lidars.iter().zip(&truth.lidars) {
        let e = o.time_offset_s - t.time_offset_s;
        eprintln!("{label}: {} offset error {:.2} ms", o.name, e * 1e3);
        assert!(
            e.abs() < b.offset_s,
            "{label}: {} offset {} vs {}",
            o.name,
            o.time_offset_s,
            t.time_offset_s
        );
    }
}

fn both_guesses(bag: &Path, truth: &Rig, b: &Bounds) {
    let v = truth
        .lidars
        .iter()
        .position(|l| l.name == "velodyne")
        .unwrap();
    run(bag, truth, Pose::identity(), "identity guess", b);
    let off = Pose::from_parts(
        Translation3::new(0.3 / 3f64.sqrt(), -0.3 / 3f64.sqrt(), 0.3 / 3f64.sqrt()),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
    );
    run(
        bag,
        truth,
        truth.lidars[v].body_from_lidar * off,
        "30 cm / 10 deg guess",
        b,
    );
}

fn sim_ci(name: &str) -> Option<PathBuf> {
    let dir = std::env::var("MMSLAM_SIM_CI")
        .map(PathBuf::from)
        .unwrap_or_else(|_| common::repo_dir().join("data/sim_ci"))
        .join(name);
    if !dir.join(format!("{name}.bag")).is_file() {
        eprintln!(
            "notice: {} not generated (bash scripts/gen_scenarios.sh --ci); skipping",
            dir.display()
        );
        return None;
    }
    Some(dir)
}

#[test]
fn office_short_meets_the_acceptance_bounds() {
    let Some(dir) = sim_ci("office_short") else {
        return;
    };
    let truth = Rig::load(&dir.join("rig.toml")).unwrap();
    let acceptance = Bounds {
        extrinsic_m: 0.01,
        extrinsic_deg: 0.1,
        offset_s: 0.002,
    };
    both_guesses(&dir.join("office_short.bag"), &truth, &acceptance);
}

#[test]
fn tiny_is_refused_as_poorly_constrained() {
    let truth = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let mut rep = Reporter::new();
    let rec = recording::read(&common::testdata("tiny/tiny.bag"), Some(&truth), &mut rep).unwrap();
    let e = calibrate(&rec.scans, &rec.imu, &rec.rig, &CalibParams::default()).unwrap_err();
    eprintln!("{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("velodyne") && msg.contains("poorly constrained"),
        "{msg}"
    );
}
