//! Map outputs of `mmslam run` on `testdata/tiny`: with `[map] per_sensor` one map per LiDAR
//! (`map_<lidar>.ply` / `.laz`) besides the fused map, each holding only that LiDAR's points;
//! the fused map is unchanged by the option; every file is byte-identical with 1 and 2 threads;
//! no temporary file is left in the output directory.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::calib::Rig;
use mmslam::config::Config;
use std::collections::BTreeMap;
use std::path::Path;

/// Runs tiny on `threads` threads into `dir`; returns every file of `dir` by name.
fn outputs(threads: usize, per_sensor: bool, dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut config = Config::load(&common::testdata("tiny/mmslam.toml")).unwrap();
    config.map.per_sensor = per_sensor;
    common::run_tiny(&config, threads, dir).1
}

/// The `sensor` byte of every vertex of a PLY written by `output::ply`.
fn ply_sensor_ids(bytes: &[u8]) -> Vec<u8> {
    let marker = b"end_header\n";
    let start = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap()
        + marker.len();
    bytes[start..]
        .chunks_exact(mmslam::output::ply::RECORD_LEN)
        .map(|r| r[mmslam::output::ply::RECORD_LEN - 1])
        .collect()
}

#[test]
fn per_sensor_maps_hold_one_lidar_each_and_are_deterministic() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let one = outputs(1, true, a.path());
    let two = outputs(2, true, b.path());
    let fused_only = outputs(2, false, c.path());

    let names: Vec<&str> = one.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "map.laz",
            "map.ply",
            "map_livox.laz",
            "map_livox.ply",
            "map_velodyne.laz",
            "map_velodyne.ply",
            "run.json",
            "trajectory.tum"
        ],
        "unexpected files (a temporary file left behind?)"
    );
    for (name, bytes) in &one {
        assert!(
            two[name] == *bytes,
            "{name} differs between 1 and 2 threads"
        );
    }
    // The option adds files; the fused map and trajectory stay the same bytes.
    for name in ["map.ply", "map.laz", "trajectory.tum"] {
        assert!(
            fused_only[name] == one[name],
            "{name} changed with per_sensor"
        );
    }
    assert!(!fused_only.contains_key("map_velodyne.ply"));

    let fused = ply_sensor_ids(&one["map.ply"]);
    let velodyne = ply_sensor_ids(&one["map_velodyne.ply"]);
    let livox = ply_sensor_ids(&one["map_livox.ply"]);
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let id = |name: &str| rig.lidar_by_name(name).unwrap().id.0;
    let (v_id, l_id) = (id("velodyne"), id("livox"));
    assert!(!velodyne.is_empty() && velodyne.iter().all(|&s| s == v_id));
    assert!(!livox.is_empty() && livox.iter().all(|&s| s == l_id));
    // Every fused voxel comes from at least one LiDAR's voxels, and both LiDARs contribute.
    assert!(fused.len() <= velodyne.len() + livox.len());
    assert!(fused.len() >= velodyne.len().max(livox.len()));
    assert!(fused.contains(&v_id) && fused.contains(&l_id));

    let report: serde_json::Value = serde_json::from_slice(&one["run.json"]).unwrap();
    let per = report["per_sensor_maps"].as_array().unwrap();
    assert_eq!(per.len(), 2);
    for entry in per {
        let n = entry["points"].as_u64().unwrap() as usize;
        match entry["sensor"].as_str().unwrap() {
            "velodyne" => assert_eq!(n, velodyne.len()),
            "livox" => assert_eq!(n, livox.len()),
            other => panic!("unexpected sensor {other}"),
        }
    }
}
