//! Window mode (the default with an IMU) gives byte-identical outputs whatever the thread count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::Rig;
use mmslam::config::Config;
use mmslam::output::run::{RunContext, write_all};
use mmslam::pipeline::{RunOptions, run};
use mmslam::report::Reporter;
use std::path::Path;

/// Runs `testdata/tiny` on a pool of `threads` and returns the bytes of every output file.
fn outputs(threads: usize, dir: &Path) -> Vec<(String, Vec<u8>)> {
    let bag = common::testdata("tiny/tiny.mcap");
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let mut config = Config::default();
    config.odometry.mode = mmslam::odometry::OdometryMode::Window;
    let options = RunOptions::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut reporter = Reporter::new();
        let stream =
            SensorStream::open(&bag, Some(&rig), &RoleOverrides::default(), &mut reporter).unwrap();
        let out = run(&stream, &config, &options, &mut reporter, &mut |_| {}).unwrap();
        assert!(
            out.frames.iter().any(|f| f.window.is_some()),
            "the window must run by default with an IMU"
        );
        let ctx = RunContext {
            input: &bag,
            source: stream.source(),
            config: &config,
            options: &options,
            reporter: &reporter,
            with_timings: false,
        };
        let mut files = write_all(dir, &out, &ctx).unwrap();
        files.sort();
        files
            .iter()
            .map(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read(p).unwrap())
            })
            .collect()
    })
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
