//! Bags written by `rosbags` / Python `mcap` (scripts/gen_fixtures.py) decode to exactly the
//! values the generator wrote: every field of every point, in every container.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::bag::{self, MessageSource};
use mmslam::calib::SensorId;
use mmslam::decode::{self, TimeSource};
use serde_json::Value;

const CONTAINERS: &[&str] = &[
    "ros1_none.bag",
    "ros1_bz2.bag",
    "ros1_lz4.bag",
    "ros2_sqlite",
    "ros2_sqlite/ros2_sqlite.db3",
    "ros2_sqlite_zstd_file",
    "ros2_sqlite_zstd_message",
    "ros2_mcap",
    "ros2_mcap/ros2_mcap.mcap",
    "ros1_zstd.mcap",
    "ros1_lz4.mcap",
];

fn expected() -> Value {
    let text = std::fs::read_to_string(common::testdata("fixtures/expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn time_source(name: &str) -> TimeSource {
    match name {
        "relative_seconds" => TimeSource::RelativeSeconds,
        "relative_nanos" => TimeSource::RelativeNanos,
        "absolute_seconds" => TimeSource::AbsoluteSeconds,
        "absolute_nanos" => TimeSource::AbsoluteNanos,
        "livox_offset" => TimeSource::LivoxOffset,
        "header_stamp" => TimeSource::HeaderStamp,
        other => panic!("unknown time source {other}"),
    }
}

/// f32 values stored as IEEE-754 bits (JSON float parsing is not bit-exact).
fn f32s(v: &Value) -> Vec<f32> {
    let bits = |x: &Value| f32::from_bits(u32::try_from(x.as_u64().unwrap()).unwrap());
    v.as_array().unwrap().iter().map(bits).collect()
}

fn f64s(v: &Value) -> Vec<f64> {
    let bits = |x: &Value| f64::from_bits(x.as_u64().unwrap());
    v.as_array().unwrap().iter().map(bits).collect()
}

fn i64s(v: &Value) -> Vec<i64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect()
}

fn check_scan(src: &dyn MessageSource, m: &bag::RawMessage, exp: &Value, ctx: &str) -> usize {
    let info = &src.topics()[m.topic];
    let d = decode::decode_lidar(&m.data, &info.type_name, &info.encoding, SensorId(3))
        .unwrap_or_else(|e| panic!("{ctx}: {e}"));
    assert_eq!(
        d.scan.header_stamp.0,
        exp["stamp"].as_i64().unwrap(),
        "{ctx}"
    );
    assert_eq!(d.scan.sensor, SensorId(3));
    assert_eq!(
        d.time_source,
        time_source(exp["time_source"].as_str().unwrap()),
        "{ctx}"
    );
    let p = &exp["points"];
    let (x, y, z, i) = (
        f32s(&p["x"]),
        f32s(&p["y"]),
        f32s(&p["z"]),
        f32s(&p["intensity"]),
    );
    let (ring, t) = (i64s(&p["ring"]), i64s(&p["t"]));
    assert_eq!(d.scan.points.len(), x.len(), "{ctx}: point count");
    for (k, pt) in d.scan.points.iter().enumerate() {
        assert_eq!(pt.xyz, [x[k], y[k], z[k]], "{ctx}: point {k} xyz");
        assert_eq!(pt.intensity, i[k], "{ctx}: point {k} intensity");
        assert_eq!(i64::from(pt.ring), ring[k], "{ctx}: point {k} ring");
        assert_eq!(pt.t.0, t[k], "{ctx}: point {k} time");
    }
    d.scan.points.len()
}

fn check_imu(src: &dyn MessageSource, m: &bag::RawMessage, exp: &Value, ctx: &str) {
    let info = &src.topics()[m.topic];
    let s = decode::decode_imu(&m.data, &info.type_name, &info.encoding).unwrap();
    assert_eq!(s.t.0, exp["stamp"].as_i64().unwrap(), "{ctx}");
    let (g, a) = (f64s(&exp["gyro"]), f64s(&exp["accel"]));
    assert_eq!(s.gyro_rad_s.as_slice(), g.as_slice(), "{ctx}: gyro");
    assert_eq!(s.accel_raw.as_slice(), a.as_slice(), "{ctx}: accel");
}

/// Every message of one container against expected.json; returns (messages, points).
fn check_container(rel: &str, exp: &Value) -> (usize, usize) {
    let path = common::testdata(&format!("fixtures/{rel}"));
    let src = bag::open(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let msgs = exp["messages"].as_array().unwrap();
    assert_eq!(src.topics().len(), 7, "{rel}: topics {:?}", src.topics());
    let total: u64 = src.topics().iter().map(|t| t.message_count).sum();
    assert_eq!(total as usize, msgs.len(), "{rel}: message count");
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let got: Vec<bag::RawMessage> = src.messages(&all).map(|m| m.unwrap()).collect();
    assert_eq!(got.len(), msgs.len(), "{rel}");
    let mut points = 0;
    for (k, (m, e)) in got.iter().zip(msgs).enumerate() {
        let ctx = format!("{rel} message {k}");
        let info = &src.topics()[m.topic];
        assert_eq!(info.name, e["topic"].as_str().unwrap(), "{ctx}: order");
        assert_eq!(
            m.log_time.0,
            e["log_time"].as_i64().unwrap(),
            "{ctx}: log time"
        );
        if info.name == "/livox/imu" {
            check_imu(src.as_ref(), m, e, &ctx);
        } else {
            points += check_scan(src.as_ref(), m, e, &ctx);
        }
    }
    (got.len(), points)
}

#[test]
fn every_container_decodes_to_the_written_values() {
    let exp = expected();
    for rel in CONTAINERS {
        let (n, points) = check_container(rel, &exp);
        assert_eq!(n, 32, "{rel}");
        // 3x64 + 2x64 + 2x64 + 2x64 (PointCloud2) + 28 of 32 (NaN-padded) + 2x40 (CustomMsg)
        assert_eq!(points, 3 * 64 + 6 * 64 + 28 + 80, "{rel}");
    }
}

#[test]
fn topic_types_and_encodings_per_container() {
    let ros1 = bag::open(&common::testdata("fixtures/ros1_lz4.mcap")).unwrap();
    let livox = ros1.topic_index("/livox/lidar").unwrap();
    assert_eq!(ros1.topics()[livox].type_name, "livox_ros_driver/CustomMsg");
    assert_eq!(ros1.topics()[livox].encoding, bag::Encoding::Ros1);
    let ros2 = bag::open(&common::testdata("fixtures/ros2_mcap")).unwrap();
    let livox = ros2.topic_index("/livox/lidar").unwrap();
    assert_eq!(
        ros2.topics()[livox].type_name,
        "livox_ros_driver2/msg/CustomMsg"
    );
    assert_eq!(ros2.topics()[livox].encoding, bag::Encoding::Cdr);
    let imu = ros2.topic_index("/livox/imu").unwrap();
    assert_eq!(ros2.topics()[imu].message_count, 20);
    // 20 IMU messages 5 ms apart: (20 - 1) / 0.095 s = 200 Hz.
    let rate = ros2.topics()[imu].rate_hz().unwrap();
    assert!((rate - 200.0).abs() < 1e-6, "{rate}");
    assert!(ros2.warnings().is_empty(), "{:?}", ros2.warnings());
}

#[test]
fn topic_filter_yields_only_the_selected_topic_in_order() {
    let src = bag::open(&common::testdata("fixtures/ros1_bz2.bag")).unwrap();
    let imu = src.topic_index("/livox/imu").unwrap();
    let times: Vec<i64> = src
        .messages(&[imu])
        .map(|m| m.unwrap().log_time.0)
        .collect();
    assert_eq!(times.len(), 20);
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    assert!(src.messages(&[]).next().is_none());
}
