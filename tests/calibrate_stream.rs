//! `calibrate_bag` (two passes over the bag: metadata, then only the chosen scans) gives exactly
//! what `calibrate` gives on the whole bag in memory: the same rig file, byte for byte, the same
//! report, or the same refusal. On the committed `testdata/tiny` bags with the extrinsic checks
//! relaxed, so that `tiny.mcap` calibrates to the end (with the defaults it is refused as poorly
//! constrained; the other containers hold only the first 0.3 s and are refused for want of a
//! still segment, both ways alike), and on the CI `office_short` scenario when generated. The
//! 61 s office bag is compared by hand (`docs/benchmarks.md`, thirteenth session).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::bag::stream::{MsgKey, SensorMsg};
use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::estimate::{CalibParams, calibrate, calibrate_bag};
use mmslam::calib::{Rig, recording};
use mmslam::report::Reporter;
use std::path::Path;

/// Both paths on `bag`; returns the rig file text when the calibration went through.
fn same_both_ways(bag: &Path, rig: &Rig, params: &CalibParams) -> Option<String> {
    let mut rep = Reporter::new();
    let rec = recording::read(bag, Some(rig), &mut rep).unwrap();
    let in_memory = calibrate(&rec.scans, &rec.imu, &rec.rig, params);
    let mut rep2 = Reporter::new();
    let streamed = calibrate_bag(bag, Some(rig), params, &mut rep2);
    // The first pass reports what reading everything reports.
    assert_eq!(rep.warnings(), rep2.warnings(), "{}", bag.display());
    match (in_memory, streamed) {
        (Ok((rig_a, rep_a)), Ok((rig_b, rep_b))) => {
            let (a, b) = (rig_a.to_toml_string(), rig_b.to_toml_string());
            assert_eq!(a, b, "{}: rig files differ", bag.display());
            assert_eq!(rep_a, rep_b, "{}: reports differ", bag.display());
            assert_eq!(
                serde_json::to_string(&rep_a).unwrap(),
                serde_json::to_string(&rep_b).unwrap()
            );
            Some(a)
        }
        (Err(a), Err(b)) => {
            assert_eq!(a.to_string(), b.to_string(), "{}", bag.display());
            eprintln!("{}: both refused: {a}", bag.display());
            None
        }
        (a, b) => panic!(
            "{}: in memory {:?}, streamed {:?}",
            bag.display(),
            a.map(|r| r.1),
            b.map(|r| r.1)
        ),
    }
}

/// Extrinsic checks that tiny's sparse clouds pass (the estimate itself is unchanged).
fn relaxed() -> CalibParams {
    let mut p = CalibParams::default();
    p.extrinsic.max_translation_std_m = 10.0;
    p.extrinsic.max_rotation_std_deg = 90.0;
    p.extrinsic.max_condition_number = 1e12;
    p.extrinsic.max_rmse_m = 10.0;
    p.extrinsic.min_overlap = 0.0;
    p.extrinsic.min_overlap_points = 1;
    p
}

#[test]
fn tiny_streamed_equals_in_memory_in_every_container() {
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let mut written = 0;
    for bag in [
        "tiny/tiny.mcap",
        "tiny/tiny.bag",
        "tiny/tiny_ros1.mcap",
        "tiny/tiny_ros2",
        "tiny/tiny_ros2_sqlite3",
    ] {
        let bag = common::testdata(bag);
        if let Some(text) = same_both_ways(&bag, &rig, &relaxed()) {
            written += 1;
            eprintln!("{}:\n{text}", bag.display());
        }
        // Defaults: the same refusal both ways.
        assert!(same_both_ways(&bag, &rig, &CalibParams::default()).is_none());
    }
    // The comparison must cover a full calibration, not only refusals.
    assert!(written >= 1, "no tiny bag calibrated with relaxed checks");
}

#[test]
fn without_time_offsets_too() {
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let mut p = relaxed();
    p.estimate_time_offsets = false;
    let text = same_both_ways(&common::testdata("tiny/tiny.mcap"), &rig, &p);
    assert!(text.is_some());
}

#[test]
fn office_short_streamed_equals_in_memory() {
    let dir = std::env::var("MMSLAM_SIM_CI")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| common::repo_dir().join("data/sim-ci"))
        .join("office_short");
    let bag = dir.join("office_short.bag");
    if !bag.is_file() {
        eprintln!("notice: {} not generated; skipping", bag.display());
        return;
    }
    let rig = Rig::load(&dir.join("rig.toml")).unwrap();
    assert!(same_both_ways(&bag, &rig, &CalibParams::default()).is_some());
}

/// The second pass's filter: the kept messages are exactly those of the unfiltered stream with
/// those keys, in the same order, and keys count every message of a topic.
#[test]
fn keyed_iteration_with_a_filter_yields_the_kept_subset() {
    let bag = common::testdata("tiny/tiny.mcap");
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).unwrap();
    let mut rep = Reporter::new();
    let s = SensorStream::open(&bag, Some(&rig), &RoleOverrides::default(), &mut rep).unwrap();
    let all: Vec<(MsgKey, SensorMsg)> = s.iter_keyed(&mut rep, None).map(|m| m.unwrap()).collect();
    let plain: Vec<SensorMsg> = s.iter(&mut rep).map(|m| m.unwrap()).collect();
    assert_eq!(all.len(), plain.len());
    assert!(all.iter().map(|m| &m.1).eq(plain.iter()));
    let mut per_topic = std::collections::BTreeMap::new();
    for (k, _) in &all {
        let next = per_topic.entry(k.topic).or_insert(0u64);
        assert_eq!(k.index, *next, "keys count every message of a topic");
        *next += 1;
    }
    // Every third LiDAR scan, no IMU.
    let keep = |k: MsgKey| {
        all.iter()
            .any(|(a, m)| *a == k && matches!(m, SensorMsg::Lidar(_)))
            && k.index.is_multiple_of(3)
    };
    let want: Vec<&(MsgKey, SensorMsg)> = all.iter().filter(|(k, _)| keep(*k)).collect();
    let mut quiet = Reporter::new();
    let got: Vec<(MsgKey, SensorMsg)> = s
        .iter_keyed(&mut quiet, Some(&keep))
        .map(|m| m.unwrap())
        .collect();
    assert!(!want.is_empty());
    assert_eq!(got.len(), want.len());
    assert!(got.iter().zip(want).all(|(g, w)| g == w));
}
