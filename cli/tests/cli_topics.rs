//! `mmslam topics` end to end: table, JSON, exit codes.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use common::{mmslam, testdata};

#[test]
fn topics_json_lists_counts_rates_and_roles() {
    let bag = testdata("fixtures/ros1_lz4.bag");
    let (code, out, err) = mmslam(&["topics", bag.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["format"], "ros1 bag");
    let topics = v["topics"].as_array().unwrap();
    assert_eq!(topics.len(), 7);
    let imu = topics.iter().find(|t| t["name"] == "/livox/imu").unwrap();
    assert_eq!(imu["message_count"], 20);
    assert_eq!(imu["encoding"], "ros1");
    assert!((imu["rate_hz"].as_f64().unwrap() - 200.0).abs() < 1e-6);
    let roles = v["roles"].as_array().unwrap();
    let livox = roles.iter().find(|r| r["topic"] == "/livox/lidar").unwrap();
    assert_eq!(livox["role"], "solid_state");
}

#[test]
fn topics_table_and_error_exit_code() {
    let bag = testdata("fixtures/ros2_mcap");
    let (code, out, _) = mmslam(&["topics", bag.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(
        out.contains("rosbag2 (mcap)") && out.contains("/velodyne_points"),
        "{out}"
    );
    assert!(
        out.contains("spinning LiDAR: PointCloud2 with a ring field"),
        "{out}"
    );
    assert!(out.contains("time span: 1700000000.000501000"), "{out}");
    let bad = testdata("bad/wrong_compression.bag");
    let (code, _, err) = mmslam(&["topics", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(
        err.contains("wrong_compression.bag") && err.contains("lz5"),
        "{err}"
    );
}

#[test]
fn topics_with_role_flags_resolves_or_lists_candidates() {
    let bag = testdata("fixtures/ros2_mcap");
    let b = bag.to_str().unwrap();
    let (code, out, err) = mmslam(&[
        "topics",
        b,
        "--spinning",
        "/velodyne_points",
        "--solid-state",
        "/livox/lidar",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["resolved"]["imu"], "/livox/imu");
    assert_eq!(v["resolved"]["fallback_rig"], true);
    assert_eq!(v["resolved"]["lidars"][1]["sensor"], "velodyne");
    assert_eq!(v["resolved"]["lidars"][1]["topic"], "/velodyne_points");
    let (code, _, err) = mmslam(&["topics", b, "--imu", "/nope"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("several topics look like the spinning LiDAR"),
        "{err}"
    );
    let flags = [
        "topics",
        b,
        "--spinning",
        "/velodyne_points",
        "--solid-state",
        "/livox/lidar",
    ];
    let (code, _, err) = mmslam(&[&flags[..], &["--imu", "/nope"]].concat());
    assert_eq!(code, 1);
    assert!(
        err.contains("no topic \"/nope\"") && err.contains("/livox/imu"),
        "{err}"
    );
}
