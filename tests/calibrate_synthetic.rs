//! Calibration on a synthetic recording: an analytic room with boxes ray-cast by a Livox-like
//! solid-state LiDAR (the IMU's housing, known `body_from_livox`) and a VLP-16-like spinning
//! LiDAR, with 1 cm range noise, IMU noise, a 3 s still start and 8 s of rotating motion, and
//! per-LiDAR clock offsets. Checks the recovered `body_from_velodyne` (1 cm / 0.1 deg) and the
//! offsets (2 ms) from an identity guess and from a guess 30 cm / 10 deg off, and the refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::synth::{
    END_S, LIVOX_OFFSET_S, Recording, VELO_OFFSET_S, body_from_livox, record, rig,
    true_body_from_velodyne,
};
use mmslam::calib::Rig;
use mmslam::calib::estimate::{CalibParams, calibrate};
use mmslam::geom::Pose;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

fn check(rec: &Recording, init: Pose, label: &str) {
    let (out, report) =
        calibrate(&rec.scans, &rec.imu, &rig(init), &CalibParams::default()).unwrap();
    eprintln!(
        "{label}: {}",
        serde_json::to_string_pretty(&report).unwrap()
    );
    let err = true_body_from_velodyne().inverse() * out.lidars[1].body_from_lidar;
    let (dt, dr) = (
        err.translation.vector.norm(),
        err.rotation.angle().to_degrees(),
    );
    let (ol, ov) = (out.lidars[0].time_offset_s, out.lidars[1].time_offset_s);
    eprintln!(
        "{label}: extrinsic error {:.2} mm {:.4} deg; offsets livox {:.2} ms velodyne {:.2} ms",
        dt * 1e3,
        dr,
        (ol - LIVOX_OFFSET_S) * 1e3,
        (ov - VELO_OFFSET_S) * 1e3
    );
    assert!(dt < 0.01 && dr < 0.1, "{label}: {dt} m {dr} deg");
    assert!(
        (ol - LIVOX_OFFSET_S).abs() < 0.002,
        "{label}: livox offset {ol}"
    );
    assert!(
        (ov - VELO_OFFSET_S).abs() < 0.002,
        "{label}: velodyne offset {ov}"
    );
    // Reference untouched; the written rig parses back to the same numbers.
    assert_eq!(out.lidars[0].body_from_lidar, body_from_livox());
    let back = Rig::from_toml_str(&out.to_toml_string()).unwrap();
    let d = back.lidars[1].body_from_lidar.inverse() * out.lidars[1].body_from_lidar;
    assert!(d.translation.vector.norm() < 1e-9);
}

#[test]
fn recovers_extrinsic_and_offsets_from_identity_and_from_a_bad_guess() {
    let rec = record(0.0, END_S, false);
    check(&rec, Pose::identity(), "identity guess");
    let off = Pose::from_parts(
        Translation3::new(0.3 / 3f64.sqrt(), -0.3 / 3f64.sqrt(), 0.3 / 3f64.sqrt()),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
    );
    check(
        &rec,
        true_body_from_velodyne() * off,
        "30 cm / 10 deg guess",
    );
}

#[test]
fn refuses_without_a_stationary_segment() {
    let rec = record(3.5, END_S, false);
    let e = calibrate(
        &rec.scans,
        &rec.imu,
        &rig(Pose::identity()),
        &CalibParams::default(),
    )
    .unwrap_err();
    eprintln!("{e}");
    assert!(e.to_string().contains("no stationary segment"), "{e}");
}

#[test]
fn refuses_without_overlap() {
    let rec = record(0.0, END_S, true);
    let e = calibrate(
        &rec.scans,
        &rec.imu,
        &rig(Pose::identity()),
        &CalibParams::default(),
    )
    .unwrap_err();
    eprintln!("{e}");
    assert!(
        e.to_string().contains("overlap") || e.to_string().contains("too few points"),
        "{e}"
    );
}
