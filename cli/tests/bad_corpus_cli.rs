//! Every file of `testdata/bad/` through the `mmslam` binary: `topics` and `run` never panic,
//! exit non-zero when the job cannot be done (or 0 with warnings when it can continue), name
//! the file (and topic/time where it applies) in what they print, and leave no partial output
//! in the `--out` directory.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use common::{mmslam, testdata};
use std::path::Path;

/// What `mmslam run --rig testdata/tiny/rig.toml` must do with one bad file.
enum Run {
    /// Exit 1; stderr contains this (besides the file name).
    Fails(&'static str),
    /// Exit 0; run.json has a warning whose message contains this.
    Warns(&'static str),
}

/// (file, `topics` exits 0, what `run` does). The library-level expectations are in
/// tests/bag_bad_input.rs; both tables must list every file of testdata/bad.
const CASES: &[(&str, bool, Run)] = &[
    (
        "absurd_chunk_size.bag",
        false,
        Run::Fails("claims 4294967280 uncompressed bytes"),
    ),
    // `topics` reads the summary only, so chunk damage shows up in `run`
    (
        "absurd_chunk_size.mcap",
        true,
        Run::Fails("claims 1099511627776 uncompressed bytes"),
    ),
    (
        "absurd_record_length_no_footer.mcap",
        true,
        Run::Fails("damaged MCAP tail"),
    ),
    (
        "absurd_string_length.mcap",
        true,
        Run::Warns("summary unreadable"),
    ),
    ("bad_messages.mcap", true, Run::Fails("no topic")),
    (
        "corrupt_chunk.mcap",
        true,
        Run::Fails("corrupt chunk at byte 44"),
    ),
    (
        "empty_topics.mcap",
        true,
        Run::Fails("no topic \"/livox/imu\""),
    ),
    (
        "fuzz_mcap_channel_topic_claims_2p9_gb.mcap",
        false,
        Run::Fails("a length field runs past the record"),
    ),
    (
        "fuzz_mcap_record_claims_2p50_bytes.mcap",
        false,
        Run::Fails("CRC-32 mismatch"),
    ),
    (
        "fuzz_ros2_sqlite_stamps_overflow_span.db3",
        true,
        Run::Fails("no topic \"/livox/imu\""),
    ),
    (
        "imu_payload_on_lidar_topic.mcap",
        true,
        Run::Fails("/velodyne_points"),
    ),
    (
        "imu_type_on_lidar_topic.mcap",
        true,
        Run::Fails("topic \"/velodyne_points\" has type"),
    ),
    (
        "mcap_cut_at_record_boundary.mcap",
        true,
        Run::Fails("damaged MCAP tail"),
    ),
    (
        "mcap_cut_in_magic.mcap",
        false,
        Run::Fails("not an MCAP file"),
    ),
    (
        "mcap_cut_in_summary.mcap",
        true,
        Run::Warns("summary unreadable"),
    ),
    (
        "mcap_cut_inside_chunk.mcap",
        true,
        Run::Fails("damaged MCAP tail"),
    ),
    // flipped bytes in point values: the chunk CRC catches them when the chunk is read
    (
        "mcap_flipped_bytes.mcap",
        true,
        Run::Fails("CRC-32 mismatch"),
    ),
    ("no_imu.mcap", true, Run::Fails("/livox/imu")),
    (
        "ros1_absurd_header_length.bag",
        false,
        Run::Fails("header length 4294967280"),
    ),
    (
        "ros1_cut_at_record_boundary.bag",
        false,
        Run::Fails("(truncated?)"),
    ),
    ("ros1_cut_in_index.bag", false, Run::Fails("runs past byte")),
    (
        "ros1_cut_inside_chunk.bag",
        false,
        Run::Fails("(truncated?)"),
    ),
    // flipped bytes in a message definition the reader does not use: the messages are intact;
    // the fixture is too short for a good run (verdict lost), like the other readable ones
    ("ros1_flipped_bytes.bag", true, Run::Warns("lost")),
    ("ros1_no_index.bag", false, Run::Fails("bag has no index")),
    ("ros2_mcap_truncated", true, Run::Fails("damaged MCAP tail")),
    (
        "sqlite_cut_at_page_boundary.db3",
        false,
        Run::Fails("sqlite3"),
    ),
    ("sqlite_cut_inside_page.db3", false, Run::Fails("sqlite3")),
    ("sqlite_empty_file.db3", false, Run::Fails("sqlite3")),
    ("sqlite_flipped_bytes.db3", true, Run::Warns("lost")),
    (
        "wrong_compression.bag",
        false,
        Run::Fails("unknown compression \"lz5\""),
    ),
];

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn every_bad_file_through_topics_and_run() {
    let bad = testdata("bad");
    let listed: Vec<String> = CASES.iter().map(|c| c.0.to_string()).collect();
    assert_eq!(files_in(&bad), listed, "testdata/bad and CASES disagree");
    let rig = testdata("tiny/rig.toml");
    let scratch = std::env::temp_dir().join(format!("mmslam-bad-corpus-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let mut failures = Vec::new();
    for (name, topics_ok, run) in CASES {
        let path = bad.join(name);
        let p = path.to_str().unwrap();
        let (code, _, err) = mmslam(&["topics", p]);
        let want = if *topics_ok { 0 } else { 1 };
        if code != want || (!topics_ok && !err.contains(p)) {
            failures.push(format!("topics {name}: exit {code} (want {want}): {err}"));
        }
        let out = scratch.join(name);
        let o = out.to_str().unwrap();
        let args = [
            "run",
            p,
            "--out",
            o,
            "--rig",
            rig.to_str().unwrap(),
            "--max-sweeps",
            "4",
        ];
        let (code, _, err) = mmslam(&[&args[..], &["--no-timings", "--threads", "1"]].concat());
        let written = files_in(&out);
        match run {
            Run::Fails(what) => {
                if code != 1 || !err.contains(p) || !err.contains(what) {
                    failures.push(format!(
                        "run {name}: exit {code}, want 1 naming {what:?}: {err}"
                    ));
                }
                if !written.is_empty() {
                    failures.push(format!("run {name}: failed but left {written:?}"));
                }
            }
            Run::Warns(what) => {
                let report = std::fs::read_to_string(out.join("run.json")).unwrap_or_default();
                if code != 0 || !report.contains(what) {
                    failures.push(format!(
                        "run {name}: exit {code}, want 0 and a warning {what:?}: {err}"
                    ));
                }
                let want = ["map.laz", "map.ply", "run.json", "trajectory.tum"];
                if written != want {
                    failures.push(format!("run {name}: wrote {written:?}"));
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
