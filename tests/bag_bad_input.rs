//! Bad input never panics and never allocates from a lie: truncated files (cut at many
//! offsets), a corrupted chunk, a wrong compression name, absurd length fields, a PointCloud2
//! shorter than row_step*height and a CustomMsg whose point_num disagrees with its points each
//! give an error naming the file (and topic/offset or time), or, for a damaged tail, a warning
//! plus the messages before it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::bag;
use mmslam::calib::SensorId;
use mmslam::decode;
use std::path::Path;

/// Open and read everything; Ok((messages, warnings)) or the first error as text.
fn read_all(path: &Path) -> Result<(usize, Vec<String>), String> {
    let src = bag::open(path).map_err(|e| e.to_string())?;
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let mut n = 0;
    for m in src.messages(&all) {
        m.map_err(|e| e.to_string())?;
        n += 1;
    }
    Ok((n, src.warnings().to_vec()))
}

fn error_of(rel: &str) -> String {
    let path = common::testdata(rel);
    let err = read_all(&path).expect_err(rel);
    assert!(
        err.contains(&path.display().to_string()),
        "{rel}: error does not name the file: {err}"
    );
    err
}

#[test]
fn container_corruption_is_an_error_naming_file_and_offset() {
    let e = error_of("bad/corrupt_chunk.mcap");
    assert!(e.contains("corrupt chunk at byte 44"), "{e}");
    let e = error_of("bad/absurd_chunk_size.mcap");
    assert!(e.contains("claims 1099511627776 uncompressed bytes"), "{e}");
    let e = error_of("bad/wrong_compression.bag");
    assert!(
        e.contains("unknown compression \"lz5\"") && e.contains("byte 4109"),
        "{e}"
    );
    let e = error_of("bad/absurd_chunk_size.bag");
    assert!(e.contains("claims 4294967280 uncompressed bytes"), "{e}");
}

#[test]
fn absurd_record_length_without_footer_keeps_the_messages_before_it() {
    let (n, warnings) =
        read_all(&common::testdata("bad/absurd_record_length_no_footer.mcap")).unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("damaged MCAP tail at byte")),
        "{warnings:?}"
    );
    assert!(n > 0 && n < 32, "{n} messages before the damage");
}

#[test]
fn broken_payloads_name_topic_time_and_byte() {
    let path = common::testdata("bad/bad_messages.mcap");
    let src = bag::open(&path).unwrap();
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let mut errors = Vec::new();
    for m in src.messages(&all) {
        let m = m.unwrap();
        let t = &src.topics()[m.topic];
        let e = if t.type_name.ends_with("Imu") {
            decode::decode_imu(&m.data, &t.type_name, &t.encoding).map(|_| ())
        } else {
            decode::decode_lidar(&m.data, &t.type_name, &t.encoding, SensorId(0)).map(|_| ())
        };
        let e = e
            .expect_err(&t.name)
            .into_error(src.path(), &t.name, m.log_time);
        errors.push(e.to_string());
    }
    assert_eq!(errors.len(), 4);
    let has = |topic: &str, what: &str| {
        let e = errors.iter().find(|e| e.contains(topic)).unwrap();
        assert!(e.contains(what) && e.contains("bad_messages.mcap"), "{e}");
        assert!(e.contains(" at 1700000000.00000000"), "{e}");
    };
    has("/short_cloud", "shorter than row_step 1408 * height 1");
    has("/bad_livox", "point_num 41 disagrees with the 40 points");
    has("/absurd_fields", "fields: length 2147483647 needs at least");
    has("/short_imu", "need 8 bytes");
}

/// Cut `rel` at many offsets: no panic; an error naming the file, or the messages before the
/// cut (never more than the whole file has) with a warning about the damaged tail.
fn truncate_everywhere(rel: &str, step: usize) -> (usize, usize) {
    let src_path = common::testdata(rel);
    let bytes = std::fs::read(&src_path).unwrap();
    let full = read_all(&src_path).unwrap().0;
    let dir = tempfile::tempdir().unwrap();
    let name = src_path.file_name().unwrap();
    let path = dir.path().join(name);
    let (mut errors, mut partial) = (0, 0);
    for cut in (0..bytes.len()).step_by(step) {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        match read_all(&path) {
            Err(e) => {
                assert!(e.contains(&path.display().to_string()), "cut {cut}: {e}");
                errors += 1;
            }
            Ok((n, warnings)) => {
                assert!(n <= full, "cut {cut}: {n} > {full}");
                assert!(
                    !warnings.is_empty() || n == full,
                    "cut {cut}: silent loss ({n} of {full})"
                );
                partial += 1;
            }
        }
    }
    (errors, partial)
}

#[test]
fn truncated_files_never_panic() {
    let (e, p) = truncate_everywhere("fixtures/ros1_zstd.mcap", 97);
    // An MCAP cut anywhere after the first chunk keeps what precedes the cut.
    assert!(p > 200, "mcap: {e} errors, {p} partial reads");
    let (e, p) = truncate_everywhere("fixtures/ros2_mcap/ros2_mcap.mcap", 131);
    assert!(p > 200, "ros2 mcap: {e} errors, {p} partial reads");
    let (e, _) = truncate_everywhere("fixtures/ros1_lz4.bag", 89);
    // A ROS 1 bag's index is at its end: any cut loses it, which is an error.
    assert!(e > 300, "ros1: {e} errors");
    let (e, p) = truncate_everywhere("fixtures/ros2_sqlite/ros2_sqlite.db3", 1021);
    assert!(e + p > 60, "sqlite: {e} errors, {p} reads");
}

#[test]
fn not_a_bag_and_missing_files() {
    let e = error_of("fixtures/expected.json");
    assert!(e.contains("not a recognised bag"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.mcap");
    let e = bag::open(&missing).err().unwrap().to_string();
    assert!(e.contains("nope.mcap"), "{e}");
    std::fs::write(dir.path().join("metadata.yaml"), "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  relative_file_paths: [gone.db3]\n").unwrap();
    let e = bag::open(dir.path()).err().unwrap().to_string();
    assert!(e.contains("gone.db3"), "{e}");
}

/// What one file of `testdata/bad/` must produce when read through the library.
enum Want {
    /// Opening or reading fails with an error naming the file and containing this text.
    Error(&'static str),
    /// Every message reads; `warning` (if any) is among the source's warnings, and decoding
    /// the messages as their topics' types fails with `decode` (if any) for at least one.
    Reads {
        warning: Option<&'static str>,
        decode: Option<&'static str>,
    },
}

/// Each file's expected outcome; the files are written by `scripts/make_bad_corpus.py`.
const BAD_CORPUS: &[(&str, Want)] = &[
    (
        "absurd_chunk_size.bag",
        Want::Error("claims 4294967280 uncompressed bytes"),
    ),
    (
        "absurd_chunk_size.mcap",
        Want::Error("claims 1099511627776 uncompressed bytes"),
    ),
    (
        "absurd_record_length_no_footer.mcap",
        Want::Reads {
            warning: Some("damaged MCAP tail at byte"),
            decode: None,
        },
    ),
    (
        "absurd_string_length.mcap",
        Want::Reads {
            warning: Some("MCAP summary unreadable"),
            decode: None,
        },
    ),
    (
        "bad_messages.mcap",
        Want::Reads {
            warning: None,
            decode: Some("point_num 41 disagrees"),
        },
    ),
    (
        "corrupt_chunk.mcap",
        Want::Error("corrupt chunk at byte 44"),
    ),
    (
        "empty_topics.mcap",
        Want::Reads {
            warning: None,
            decode: None,
        },
    ),
    // Found by the mcap fuzz target: a channel whose topic string claims 2.9 GB; the crate
    // reserved it (an abort under a 1 GB address-space limit); now a length check first.
    (
        "fuzz_mcap_channel_topic_claims_2p9_gb.mcap",
        Want::Error("MCAP record (opcode 0x04) at byte 537: a length field runs past the record"),
    ),
    // Found by the mcap fuzz target: a chunk record claiming 2^50 bytes made the mcap crate's
    // chunk reader reserve them (process abort); the damaged chunk's CRC now stops it first.
    (
        "fuzz_mcap_record_claims_2p50_bytes.mcap",
        Want::Error("CRC-32 mismatch"),
    ),
    // Found by the ros2_sqlite fuzz target: message timestamps about 1e10 s apart; the topic
    // rate computation overflowed i64 nanoseconds (a panic with debug assertions).
    (
        "fuzz_ros2_sqlite_stamps_overflow_span.db3",
        Want::Error("sqlite3 reading messages: Invalid column type Text"),
    ),
    (
        "imu_payload_on_lidar_topic.mcap",
        Want::Reads {
            warning: None,
            decode: Some("topic /velodyne_points at 17"),
        },
    ),
    (
        "imu_type_on_lidar_topic.mcap",
        Want::Reads {
            warning: None,
            decode: None,
        },
    ),
    (
        "mcap_cut_at_record_boundary.mcap",
        Want::Reads {
            warning: Some("no data-end or footer record"),
            decode: None,
        },
    ),
    (
        "mcap_cut_in_magic.mcap",
        Want::Error("not an MCAP file (bad magic at byte 0)"),
    ),
    (
        "mcap_cut_in_summary.mcap",
        Want::Reads {
            warning: Some("MCAP summary unreadable"),
            decode: None,
        },
    ),
    (
        "mcap_cut_inside_chunk.mcap",
        Want::Reads {
            warning: Some("record runs past the end of the file"),
            decode: None,
        },
    ),
    // The flipped bytes land in message payloads (point values) of an uncompressed chunk:
    // the chunk's CRC-32 no longer matches.
    (
        "mcap_flipped_bytes.mcap",
        Want::Error("corrupt chunk at byte 46 (compression \"\"): CRC-32 mismatch"),
    ),
    (
        "no_imu.mcap",
        Want::Reads {
            warning: None,
            decode: None,
        },
    ),
    (
        "ros1_absurd_header_length.bag",
        Want::Error("header length 4294967280 runs past byte"),
    ),
    (
        "ros1_cut_at_record_boundary.bag",
        Want::Error("(truncated?)"),
    ),
    ("ros1_cut_in_index.bag", Want::Error("runs past byte 39290")),
    ("ros1_cut_inside_chunk.bag", Want::Error("(truncated?)")),
    // The flipped bytes land in the message definition text of the connection record the
    // first chunk repeats, which the reader does not use (ROS 1 has no checksums); the
    // `rosbag` crate used before rejected the chunk because that text was no longer UTF-8.
    (
        "ros1_flipped_bytes.bag",
        Want::Reads {
            warning: None,
            decode: None,
        },
    ),
    ("ros1_no_index.bag", Want::Error("bag has no index")),
    (
        "ros2_mcap_truncated",
        Want::Reads {
            warning: Some("ros2_mcap.mcap: damaged MCAP tail at byte"),
            decode: None,
        },
    ),
    ("sqlite_cut_at_page_boundary.db3", Want::Error("sqlite3")),
    ("sqlite_cut_inside_page.db3", Want::Error("sqlite3")),
    ("sqlite_empty_file.db3", Want::Error("sqlite3")),
    // Likewise inside the message BLOBs: sqlite reads them, the values are just different.
    (
        "sqlite_flipped_bytes.db3",
        Want::Reads {
            warning: None,
            decode: None,
        },
    ),
    (
        "wrong_compression.bag",
        Want::Error("unknown compression \"lz5\""),
    ),
];

/// Every decode failure of every message, as the library error text (file, topic, time).
fn decode_errors(path: &Path) -> Vec<String> {
    let Ok(src) = bag::open(path) else {
        return Vec::new();
    };
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let mut out = Vec::new();
    for m in src.messages(&all).flatten() {
        let t = &src.topics()[m.topic];
        let r = match decode::MsgKind::from_type_name(&t.type_name) {
            Some(decode::MsgKind::Imu) => {
                decode::decode_imu(&m.data, &t.type_name, &t.encoding).map(|_| ())
            }
            Some(_) => {
                decode::decode_lidar(&m.data, &t.type_name, &t.encoding, SensorId(0)).map(|_| ())
            }
            None => Ok(()),
        };
        if let Err(e) = r {
            out.push(e.into_error(src.path(), &t.name, m.log_time).to_string());
        }
    }
    out
}

#[test]
fn every_file_in_the_bad_corpus_gives_its_expected_outcome() {
    let dir = common::testdata("bad");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    let listed: Vec<String> = BAD_CORPUS.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(on_disk, listed, "testdata/bad and BAD_CORPUS disagree");
    for (name, want) in BAD_CORPUS {
        let path = dir.join(name);
        let got = std::panic::catch_unwind(|| read_all(&path))
            .unwrap_or_else(|_| panic!("{name}: reading panicked"));
        let decode = std::panic::catch_unwind(|| decode_errors(&path))
            .unwrap_or_else(|_| panic!("{name}: decoding panicked"));
        for e in &decode {
            assert!(e.contains(&path.display().to_string()), "{name}: {e}");
        }
        match (want, got) {
            (Want::Error(what), Err(e)) => {
                assert!(e.contains(&path.display().to_string()), "{name}: {e}");
                assert!(e.contains(what), "{name}: {e}");
            }
            (Want::Reads { warning, decode: d }, Ok((_, warnings))) => {
                if let Some(w) = warning {
                    assert!(
                        warnings.iter().any(|x| x.contains(w)),
                        "{name}: {warnings:?}"
                    );
                } else {
                    assert!(warnings.is_empty(), "{name}: {warnings:?}");
                }
                match d {
                    Some(d) => assert!(decode.iter().any(|e| e.contains(d)), "{name}: {decode:?}"),
                    None => assert!(decode.is_empty(), "{name}: {decode:?}"),
                }
            }
            (Want::Error(what), Ok(r)) => panic!("{name}: read {r:?}, expected an error ({what})"),
            (Want::Reads { .. }, Err(e)) => panic!("{name}: expected to read, got {e}"),
        }
    }
}
