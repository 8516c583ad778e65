//! `mmslam calibrate` end to end: a refused calibration exits 1 with the reason and writes no
//! file; a good one (the CI `office_short` scenario, when generated) writes a rig that parses.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use assert_cmd::Command;
use predicates::str::contains;

#[test]
fn refusal_exits_nonzero_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rig.toml");
    Command::cargo_bin("mmslam")
        .unwrap()
        .arg("calibrate")
        .arg(common::testdata("tiny/tiny.bag"))
        .arg("--rig")
        .arg(common::testdata("tiny/rig.toml"))
        .arg("--out")
        .arg(&out)
        .assert()
        .code(1)
        .stderr(contains("poorly constrained"));
    assert!(!out.exists());
}

#[test]
fn good_recording_writes_a_rig_and_json_report() {
    let ci = common::repo_dir().join("data/sim_ci/office_short");
    if !ci.join("office_short.bag").is_file() {
        eprintln!("notice: data/sim_ci/office_short not generated; skipping");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rig.toml");
    let a = Command::cargo_bin("mmslam")
        .unwrap()
        .arg("calibrate")
        .arg(ci.join("office_short.bag"))
        .arg("--rig")
        .arg(ci.join("rig.toml"))
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .assert()
        .success();
    let report: serde_json::Value = serde_json::from_slice(&a.get_output().stdout).unwrap();
    assert_eq!(report["verdict"], "ok");
    let rig = mmslam::calib::Rig::load(&out).unwrap();
    let truth = mmslam::calib::Rig::load(&ci.join("rig.toml")).unwrap();
    let e = truth.lidars[1].body_from_lidar.inverse() * rig.lidars[1].body_from_lidar;
    assert!(
        e.translation.vector.norm() < 0.01,
        "{}",
        e.translation.vector.norm()
    );
}
