//! The committed simulator recording (`testdata/tiny`), written by the independent `rosbags`
//! package in five containers, read by mmslam's own readers: every file has the counts, types and
//! first log times the simulator recorded in `expected_values.json`, the first VLP-16 cloud, Livox
//! frame and IMU samples decode to the exact values the simulator wrote, and the prefix formats
//! hold exactly the first messages of the full MCAP.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::bag::{self, MessageSource};
use mmslam::calib::SensorId;
use mmslam::decode;
use serde_json::Value;
use std::collections::BTreeMap;

fn expected() -> Value {
    let text = std::fs::read_to_string(common::testdata("tiny/expected_values.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn first_message(src: &dyn MessageSource, topic: &str) -> bag::RawMessage {
    let i = src
        .topic_index(topic)
        .unwrap_or_else(|| panic!("no topic {topic}"));
    src.messages(&[i]).next().unwrap().unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn every_container_matches_what_the_simulator_wrote() {
    let exp = expected();
    for (name, file) in exp["files"].as_object().unwrap() {
        let path = common::testdata(&format!("tiny/{}", file["path"].as_str().unwrap()));
        let src = bag::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        for (topic, count) in file["counts"].as_object().unwrap() {
            let i = src
                .topic_index(topic)
                .unwrap_or_else(|| panic!("{name}: no {topic}"));
            let info = &src.topics()[i];
            assert_eq!(
                info.message_count,
                count.as_u64().unwrap(),
                "{name} {topic} count"
            );
            // rosbags reports ROS 2 style names (`pkg/msg/Type`); ROS 1 containers record `pkg/Type`.
            let want = file["msgtypes"][topic].as_str().unwrap();
            assert_eq!(
                info.type_name.replace("/msg/", "/"),
                want.replace("/msg/", "/"),
                "{name} {topic} type"
            );
            let first = file["first_log_time_ns"][topic].as_i64().unwrap();
            assert_eq!(
                info.first_time.map(|t| t.0),
                Some(first),
                "{name} {topic} first log time"
            );
            // The iterator agrees with the statistics.
            assert_eq!(
                src.messages(&[i]).count() as u64,
                info.message_count,
                "{name} {topic}"
            );
        }
        check_velodyne(src.as_ref(), &exp["first_velodyne_points"], name);
        check_livox(src.as_ref(), &exp["first_livox_lidar"], name);
        check_imu(src.as_ref(), &exp["first5_livox_imu"], name);
    }
}

fn check_velodyne(src: &dyn MessageSource, exp: &Value, ctx: &str) {
    let m = first_message(src, "/velodyne_points");
    let info = &src.topics()[m.topic];
    let d = decode::decode_lidar(&m.data, &info.type_name, &info.encoding, SensorId(1)).unwrap();
    let stamp = exp["stamp"]["ns"].as_i64().unwrap();
    assert_eq!(d.scan.header_stamp.0, stamp, "{ctx}");
    assert_eq!(
        d.scan.points.len() as u64,
        exp["width"].as_u64().unwrap(),
        "{ctx}: dense cloud"
    );
    let n = d.scan.points.len();
    let firsts = exp["first5"].as_array().unwrap().iter().enumerate();
    let lasts = exp["last5"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(k, e)| (n - 5 + k, e));
    for (k, e) in firsts.chain(lasts) {
        let p = &d.scan.points[k];
        assert_eq!(
            p.xyz,
            [f(&e["x"]) as f32, f(&e["y"]) as f32, f(&e["z"]) as f32],
            "{ctx}: point {k}"
        );
        assert_eq!(p.intensity, f(&e["intensity"]) as f32, "{ctx}: point {k}");
        assert_eq!(
            i64::from(p.ring),
            e["ring"].as_i64().unwrap(),
            "{ctx}: point {k}"
        );
        // Per-point time = header stamp + `time` (seconds, f32, relative, mostly negative).
        let want = stamp as f64 + f(&e["time"]) * 1e9;
        assert!(
            (p.t.0 as f64 - want).abs() <= 1.0,
            "{ctx}: point {k} time {} vs {want}",
            p.t.0
        );
    }
}

fn check_livox(src: &dyn MessageSource, exp: &Value, ctx: &str) {
    let m = first_message(src, "/livox/lidar");
    let info = &src.topics()[m.topic];
    let d = decode::decode_lidar(&m.data, &info.type_name, &info.encoding, SensorId(0)).unwrap();
    let timebase = exp["timebase"].as_i64().unwrap();
    let n_all = exp["point_num"].as_u64().unwrap() as usize;
    let n_zero = exp["n_zero_points"].as_u64().unwrap() as usize;
    // Points without a return (all zero, as the driver publishes them) may be dropped.
    let n = d.scan.points.len();
    assert!(
        n == n_all || n == n_all - n_zero,
        "{ctx}: {n} of {n_all} points ({n_zero} empty)"
    );
    let by_time: BTreeMap<i64, &decode::LidarPoint> =
        d.scan.points.iter().map(|p| (p.t.0, p)).collect();
    for e in exp["first5"]
        .as_array()
        .unwrap()
        .iter()
        .chain(exp["last5"].as_array().unwrap())
    {
        let t = timebase + e["offset_time"].as_i64().unwrap();
        if f(&e["x"]) == 0.0 && f(&e["y"]) == 0.0 && f(&e["z"]) == 0.0 {
            continue;
        }
        let p = by_time
            .get(&t)
            .unwrap_or_else(|| panic!("{ctx}: no point at timebase + offset {t}"));
        assert_eq!(
            p.xyz,
            [f(&e["x"]) as f32, f(&e["y"]) as f32, f(&e["z"]) as f32],
            "{ctx}: point at {t}"
        );
        assert_eq!(
            p.intensity,
            f(&e["reflectivity"]) as f32,
            "{ctx}: point at {t}"
        );
        assert_eq!(
            i64::from(p.ring),
            e["line"].as_i64().unwrap(),
            "{ctx}: point at {t}"
        );
    }
}

fn check_imu(src: &dyn MessageSource, exp: &Value, ctx: &str) {
    let i = src.topic_index("/livox/imu").unwrap();
    let info = &src.topics()[i];
    for (m, e) in src.messages(&[i]).zip(exp.as_array().unwrap()) {
        let m = m.unwrap();
        let s = decode::decode_imu(&m.data, &info.type_name, &info.encoding).unwrap();
        assert_eq!(s.t.0, e["stamp"]["ns"].as_i64().unwrap(), "{ctx}");
        let g: Vec<f64> = e["angular_velocity"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect();
        let a: Vec<f64> = e["linear_acceleration"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect();
        // serde_json's float parsing may differ from Python's repr in the last bit.
        for (got, want) in s
            .gyro_rad_s
            .iter()
            .chain(s.accel_raw.iter())
            .zip(g.iter().chain(&a))
        {
            assert!(
                (got - want).abs() <= 2.0 * f64::EPSILON * want.abs(),
                "{ctx}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn prefix_formats_hold_the_first_messages_of_the_full_recording() {
    let full = bag::open(&common::testdata("tiny/tiny.mcap")).unwrap();
    let all: Vec<usize> = (0..full.topics().len()).collect();
    let reference: Vec<(String, i64)> = full
        .messages(&all)
        .map(|m| {
            let m = m.unwrap();
            (full.topics()[m.topic].name.clone(), m.log_time.0)
        })
        .collect();
    for rel in [
        "tiny.bag",
        "tiny_ros2",
        "tiny_ros2_sqlite3",
        "tiny_ros1.mcap",
    ] {
        let src = bag::open(&common::testdata(&format!("tiny/{rel}"))).unwrap();
        let idx: Vec<usize> = (0..src.topics().len()).collect();
        let got: Vec<(String, i64)> = src
            .messages(&idx)
            .map(|m| {
                let m = m.unwrap();
                (src.topics()[m.topic].name.clone(), m.log_time.0)
            })
            .collect();
        assert!(got.len() > 50, "{rel}: {} messages", got.len());
        assert_eq!(got.as_slice(), &reference[..got.len()], "{rel}");
    }
}

/// The digest a run takes of the bytes it reads equals the plain BLAKE3 of the file, whether
/// the run read every message, only the first one, or none (what the reads skipped or did not
/// reach is read when the digest is finished); a folder bag has none (the run hashes it apart).
#[test]
fn digest_of_the_reads_is_the_file_digest() {
    let files = ["tiny/tiny.bag", "tiny/tiny.mcap", "tiny/tiny_ros1.mcap"];
    for file in files {
        let path = common::testdata(file);
        let whole = mmslam::output::run::input_digest(std::slice::from_ref(&path)).unwrap();
        for read in [usize::MAX, 1, 0] {
            let src = bag::open(&path).unwrap();
            assert!(src.start_digest().unwrap(), "{file}");
            let all: Vec<usize> = (0..src.topics().len()).collect();
            assert_eq!(
                src.messages(&all).take(read).filter(|m| m.is_ok()).count() > 0,
                read > 0
            );
            let (bytes, blake3) = src.finish_digest().unwrap().unwrap();
            assert_eq!(
                (bytes, blake3.as_str()),
                (whole.bytes, whole.blake3.as_str()),
                "{file}"
            );
            assert_eq!(bytes, std::fs::metadata(&path).unwrap().len());
        }
    }
    let folder = bag::open(&common::testdata("tiny/tiny_ros2")).unwrap();
    assert!(!folder.start_digest().unwrap());
    assert!(folder.finish_digest().unwrap().is_none());
}

/// A bag folder's input digest covers the bag's own files (`metadata.yaml` and the storage
/// files it lists, in name order), not the other files a user keeps beside them: the digest of
/// a copy with notes added is the original's, and the plain BLAKE3 of the two files in a row.
#[test]
fn a_folder_digest_covers_the_bag_files_only() {
    let original = common::testdata("tiny/tiny_ros2");
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("tiny_ros2");
    std::fs::create_dir(&copy).unwrap();
    for name in ["metadata.yaml", "tiny_ros2.mcap"] {
        std::fs::copy(original.join(name), copy.join(name)).unwrap();
    }
    std::fs::write(copy.join("notes.txt"), b"recorded on a sunny day\n").unwrap();
    std::fs::write(copy.join("a_first.txt"), b"sorts before the bag's files\n").unwrap();
    let files = bag::open(&copy).unwrap().files();
    assert_eq!(
        files,
        vec![copy.join("metadata.yaml"), copy.join("tiny_ros2.mcap")]
    );
    let digest = mmslam::output::run::input_digest(&files).unwrap();
    let of_original =
        mmslam::output::run::input_digest(&bag::open(&original).unwrap().files()).unwrap();
    assert_eq!(digest, of_original);
    let mut both = std::fs::read(copy.join("metadata.yaml")).unwrap();
    both.extend(std::fs::read(copy.join("tiny_ros2.mcap")).unwrap());
    assert_eq!(digest.bytes, both.len() as u64);
    assert_eq!(digest.blake3, blake3::hash(&both).to_hex().to_string());
    // Without metadata.yaml the folder's bag is its storage files.
    std::fs::remove_file(copy.join("metadata.yaml")).unwrap();
    assert_eq!(
        bag::open(&copy).unwrap().files(),
        vec![copy.join("tiny_ros2.mcap")]
    );
}

/// A folder without metadata.yaml is read as one bag from the files of the first file's
/// storage, and says so: a warning names the files read and the bag files of other kinds left
/// out (an `.mcap` opened as sqlite, or the reverse, failed before).
#[test]
fn a_folder_without_metadata_names_what_it_reads() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("mixed");
    std::fs::create_dir(&folder).unwrap();
    std::fs::copy(
        common::testdata("tiny/tiny_ros2/tiny_ros2.mcap"),
        folder.join("a.mcap"),
    )
    .unwrap();
    std::fs::copy(
        common::testdata("tiny/tiny_ros2_sqlite3/tiny_ros2_sqlite3.db3"),
        folder.join("b.db3"),
    )
    .unwrap();
    std::fs::copy(common::testdata("tiny/tiny.bag"), folder.join("c.bag")).unwrap();
    let src = bag::open(&folder).unwrap();
    assert_eq!(src.format(), "rosbag2 (mcap)");
    assert_eq!(src.files(), vec![folder.join("a.mcap")]);
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let reference = bag::open(&common::testdata("tiny/tiny_ros2")).unwrap();
    let ref_all: Vec<usize> = (0..reference.topics().len()).collect();
    assert_eq!(
        src.messages(&all).count(),
        reference.messages(&ref_all).count()
    );
    let w = src.warnings().first().expect("a warning");
    assert!(
        w.contains("no metadata.yaml") && w.contains("1 .mcap file(s)") && w.contains("(a.mcap)"),
        "{w}"
    );
    assert!(w.ends_with("not read: b.db3, c.bag"), "{w}");
    // the sqlite3 storage when its file sorts first
    std::fs::rename(folder.join("b.db3"), folder.join("0.db3")).unwrap();
    let src = bag::open(&folder).unwrap();
    assert_eq!(src.format(), "rosbag2 (sqlite3)");
    assert!(
        src.warnings()
            .first()
            .is_some_and(|w| w.ends_with("not read: a.mcap, c.bag")),
        "{:?}",
        src.warnings()
    );
}
