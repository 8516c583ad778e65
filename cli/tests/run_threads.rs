//! `mmslam run` writes the same bytes with `--threads 1` and `--threads 2`, in processes of
//! their own, so every thread of the run (reader, front end, estimator, back end) and the
//! output writers see that worker count: for the serial front end (the default) and the front
//! end one sweep ahead (`[deskew] state_lag_sweeps = 1`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{mmslam, testdata};
use std::path::Path;

/// The output files of a run (`run.json` without its timings, which differ run to run).
fn outputs(dir: &Path, threads: &str, config: &Path) -> Vec<(String, Vec<u8>)> {
    let bag = testdata("tiny/tiny.mcap");
    let rig = testdata("tiny/rig.toml");
    let (code, _, err) = mmslam(&[
        "run",
        bag.to_str().unwrap(),
        "--rig",
        rig.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--threads",
        threads,
    ]);
    assert_eq!(code, 0, "{err}");
    let mut files = Vec::new();
    for name in ["trajectory.tum", "map.ply", "map.laz", "run.json"] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let bytes = if name == "run.json" {
            let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            // Every stage is timed, the output stage (maps, map quality, report) included.
            let stages = &v["timings"]["stages_s"];
            for stage in [
                "decode", "sync", "deskew", "features", "merge", "odometry", "output",
            ] {
                let s = stages[format!("{stage}_s")].as_f64();
                assert!(s.is_some_and(|s| s > 0.0), "{stage}: {stages}");
            }
            v.as_object_mut().unwrap().remove("timings");
            serde_json::to_vec(&v).unwrap()
        } else {
            bytes
        };
        files.push((name.to_string(), bytes));
    }
    files
}

#[test]
fn run_outputs_are_identical_for_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    for lag in [0, 1] {
        let config = tmp.path().join(format!("lag{lag}.toml"));
        std::fs::write(&config, format!("[deskew]\nstate_lag_sweeps = {lag}\n")).unwrap();
        let one = outputs(&tmp.path().join(format!("one{lag}")), "1", &config);
        let two = outputs(&tmp.path().join(format!("two{lag}")), "2", &config);
        let trajectory = &one[0].1;
        assert!(
            trajectory.iter().filter(|&&b| b == b'\n').count() > 10,
            "lag {lag}: suspiciously short trajectory"
        );
        for ((name, a), (_, b)) in one.iter().zip(&two) {
            assert!(a == b, "lag {lag}: {name} differs between 1 and 2 threads");
        }
    }
}
