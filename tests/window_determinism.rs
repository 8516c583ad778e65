//! Window mode gives byte-identical outputs whatever the thread count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::config::Config;
use std::path::Path;

/// Runs `testdata/tiny` in window mode on a pool of `threads`; the bytes of every output file.
fn outputs(threads: usize, dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut config = Config::default();
    config.odometry.mode = mmslam::odometry::OdometryMode::Window;
    let (out, files) = common::run_tiny(&config, threads, dir);
    assert!(
        out.frames.iter().any(|f| f.window.is_some()),
        "window mode must run the window with an IMU"
    );
    files.into_iter().collect()
}

#[test]
fn window_outputs_identical_with_one_and_two_threads() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let one = outputs(1, a.path());
    let two = outputs(2, b.path());
    assert_eq!(one.len(), two.len());
    assert!(one.iter().any(|(n, _)| n == "trajectory.tum"));
    for ((na, ba), (nb, bb)) in one.iter().zip(&two) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs between 1 and 2 threads");
    }
}
