//! Real bags from other projects (shared/realdata, read in place; skipped when absent):
//! counts, topic names, log-time order, raw bytes and a decoded value per type.
//! Reference numbers (order signatures, first-message hashes) come from the independent Python
//! `rosbags` 0.11.9 reader.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::bag::{self, MessageSource, RawMessage};
use mmslam::decode::WireReader;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

fn hex16(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

struct Read {
    src: Box<dyn MessageSource>,
    msgs: Vec<RawMessage>,
}

fn read(rel: &str) -> Option<Read> {
    let path = common::realdata_file(rel)?;
    let src = bag::open(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let all: Vec<usize> = (0..src.topics().len()).collect();
    let msgs: Vec<RawMessage> = src.messages(&all).map(|m| m.unwrap()).collect();
    let total: u64 = src.topics().iter().map(|t| t.message_count).sum();
    assert_eq!(
        total as usize,
        msgs.len(),
        "{rel}: topic counts vs messages read"
    );
    assert!(
        msgs.windows(2).all(|w| w[0].log_time <= w[1].log_time),
        "{rel}: log-time order"
    );
    Some(Read { src, msgs })
}

impl Read {
    fn counts(&self) -> BTreeMap<String, u64> {
        self.src
            .topics()
            .iter()
            .map(|t| (t.name.clone(), t.message_count))
            .collect()
    }

    /// sha256 of "topic:log_time;" over all messages, first 16 hex digits (as rosbags computes).
    fn order_signature(&self) -> String {
        let mut h = Sha256::new();
        for m in &self.msgs {
            h.update(format!("{}:{};", self.src.topics()[m.topic].name, m.log_time.0).as_bytes());
        }
        h.finalize()
            .iter()
            .take(8)
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    fn first(&self, topic: &str) -> &RawMessage {
        let i = self.src.topic_index(topic).unwrap();
        self.msgs.iter().find(|m| m.topic == i).unwrap()
    }
}

fn counts(pairs: &[(&str, u64)]) -> BTreeMap<String, u64> {
    pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
}

const TURTLESIM: &[(&str, u64)] = &[
    ("/rosout", 10),
    ("/tf", 2688),
    ("/tf_static", 1),
    ("/turtle1/cmd_vel", 357),
    ("/turtle1/color_sensor", 1351),
    ("/turtle1/pose", 1344),
    ("/turtle2/cmd_vel", 208),
    ("/turtle2/color_sensor", 1344),
    ("/turtle2/pose", 1344),
];

#[test]
fn ros1_turtlesim_bags_in_every_compression() {
    let mut streams = Vec::new();
    for rel in ["example.bag", "example-bz2.bag", "example-lz4.bag"] {
        let Some(r) = read(&format!("ros1_bags/rosbag_js/{rel}")) else {
            return;
        };
        assert_eq!(r.msgs.len(), 8647, "{rel}");
        assert_eq!(r.counts(), counts(TURTLESIM), "{rel}");
        assert_eq!(r.order_signature(), "03e18d7cc616ab4d", "{rel}");
        let pose = r.first("/turtle1/pose");
        assert_eq!(pose.log_time.0, 1_396_293_888_056_045_055);
        assert_eq!(
            (hex16(&pose.data).as_str(), pose.data.len()),
            ("ffc3264882c9792a", 20)
        );
        // turtlesim/Pose: float32 x, y, theta, ...; the turtle starts at x = y = 5.544445.
        let mut w = WireReader::ros1(&pose.data);
        let (x, y) = (w.f32("x").unwrap(), w.f32("y").unwrap());
        assert!(
            (x - 5.544445).abs() < 1e-5 && (y - 5.544445).abs() < 1e-5,
            "{x} {y}"
        );
        assert_eq!(r.src.topics()[pose.topic].type_name, "turtlesim/Pose");
        streams.push(r.msgs);
    }
    assert!(
        streams.windows(2).all(|w| w[0] == w[1]),
        "bz2/lz4 differ from uncompressed"
    );
}

#[test]
fn ros1_unsorted_chunks_come_out_sorted_and_empty_bag_is_empty() {
    let Some(r) = read("ros1_bags/rosbag_js/example-unsorted-chunks.bag") else {
        return;
    };
    let times: Vec<i64> = r.msgs.iter().map(|m| m.log_time.0).collect();
    assert_eq!(times, [1_000_000_000, 2_000_000_000, 3_000_000_000]);
    assert_eq!(r.order_signature(), "74b9107f4a11a40f");
    // std_msgs/String "foo" payload: u32 length + bytes.
    assert_eq!(hex16(&r.msgs[0].data), "d7c0db5a2a0b7eb9");
    let Some(empty) = read("ros1_bags/rosbag_js/no-messages.bag") else {
        return;
    };
    assert!(empty.msgs.is_empty());
}

#[test]
fn ros1_ouster_packets_and_evo_poses() {
    let Some(r) = read("ros1_bags/ouster/512x10_raw.bag") else {
        return;
    };
    let c = counts(&[
        ("/os_node0/imu_packets", 10),
        ("/os_node0/lidar_packets", 32),
        ("/os_node0/metadata", 1),
    ]);
    assert_eq!(r.counts(), c);
    assert_eq!(r.order_signature(), "d986bbfdbee747c8");
    let lidar = r.first("/os_node0/lidar_packets");
    assert_eq!(
        (hex16(&lidar.data).as_str(), lidar.data.len()),
        ("64aba5359bbb8482", 8452)
    );
    let Some(evo) = read("evo/bags/ROS_example.bag") else {
        return;
    };
    let c = counts(&[("ORB-SLAM", 8362), ("S-PTAM", 5439), ("groundtruth", 12765)]);
    assert_eq!(evo.counts(), c);
    assert_eq!(evo.order_signature(), "b54fb7fe6ed21619");
    // geometry_msgs/PoseStamped: Header (seq, stamp, frame_id) then the position as f64s.
    let gt = evo.first("groundtruth");
    let mut w = WireReader::ros1(&gt.data);
    let (stamp, frame) = w.header().unwrap();
    let p = w.vec3("position").unwrap();
    assert_eq!(hex16(&gt.data), "71464c027db5c371");
    assert!(stamp.0 > 1_502_792_570_000_000_000, "{stamp}");
    assert!(
        !frame.is_empty() && p.iter().all(|v| v.is_finite() && v.abs() < 1e3),
        "{frame} {p:?}"
    );
}

/// std_msgs/String in CDR.
fn cdr_string(data: &[u8]) -> String {
    WireReader::cdr(data).unwrap().string("data").unwrap()
}

#[test]
fn rosbag2_talker_and_cdr_test_in_both_storages() {
    for storage in ["sqlite3", "mcap"] {
        let Some(r) = read(&format!("rosbag2_test_bags/{storage}/talker")) else {
            return;
        };
        let c = counts(&[("/parameter_events", 0), ("/rosout", 10), ("/topic", 10)]);
        assert_eq!(r.counts(), c, "{storage}");
        let first = r.first("/topic");
        assert_eq!(cdr_string(&first.data), "Hello, world! 0", "{storage}");
        let Some(c) = read(&format!("rosbag2_test_bags/{storage}/cdr_test")) else {
            return;
        };
        assert_eq!(
            c.counts(),
            counts(&[("/array_topic", 4), ("/test_topic", 3)])
        );
        assert_eq!(c.order_signature(), "a19ffa36b8d801d4", "{storage}");
        let a = c.first("/array_topic");
        assert_eq!(
            (hex16(&a.data).as_str(), a.data.len()),
            ("cbc8c77c5d70887f", 696)
        );
        let t = c.first("/test_topic");
        assert_eq!(
            (hex16(&t.data).as_str(), t.data.len()),
            ("8b3c754b9aefecad", 52)
        );
    }
}

#[test]
fn rosbag2_split_bag_merges_five_files() {
    let Some(r) = read("rosbag2_test_bags/mcap/wbag") else {
        return;
    };
    assert_eq!(r.msgs.len(), 6074);
    let c = counts(&[
        ("AAA", 804),
        ("BBB", 742),
        ("CCC", 742),
        ("DDD", 753),
        ("EEE", 804),
        ("FFF", 772),
        ("GGG", 731),
        ("HHH", 726),
    ]);
    assert_eq!(r.counts(), c);
    assert_eq!(r.order_signature(), "bb934c52a47c781f");
    assert_eq!(hex16(&r.first("HHH").data), "5323652188ee12c5");
    assert_eq!(r.first("AAA").log_time.0, 1001);
}

#[test]
fn rosbag2_seek_bag_empty_bag_and_bare_files() {
    let Some(r) = read("rosbag2_test_bags/mcap/test_bag_for_seek") else {
        return;
    };
    assert_eq!(r.counts(), counts(&[("topic1", 5)]));
    assert_eq!(r.order_signature(), "bc026acd18cba496");
    let Some(e) = read("rosbag2_test_bags/sqlite3/empty_bag") else {
        return;
    };
    assert!(e.msgs.is_empty());
    for rel in [
        "mcap/topics_and_services.mcap",
        "sqlite3/topics_and_services.db3",
    ] {
        let Some(t) = read(&format!("rosbag2_test_bags/{rel}")) else {
            return;
        };
        let n = |name: &str| t.counts().get(name).copied();
        assert_eq!(n("/add_two_ints/_service_event"), Some(6), "{rel}");
        assert_eq!(n("/parameter_events"), Some(7), "{rel}");
    }
    let Some(o) = read("rosbag2_test_bags/mcap/only_topics.mcap") else {
        return;
    };
    let c = counts(&[
        ("/events/write_split", 0),
        ("/parameter_events", 7),
        ("/rosout", 0),
    ]);
    assert_eq!(o.counts(), c);
}

/// velodyne_msgs/VelodyneScan: Header, VelodynePacket[] {builtin_interfaces/Time stamp; uint8[1206] data}.
fn velodyne_packets(data: &[u8]) -> usize {
    let mut w = WireReader::cdr(data).unwrap();
    w.header().unwrap();
    let n = w.seq_len(1214, "packets").unwrap();
    for _ in 0..n {
        w.i32("sec").unwrap();
        w.u32("nsec").unwrap();
        w.bytes(1206, "data").unwrap();
    }
    assert!(w.remaining() < 4, "{} bytes left", w.remaining());
    n
}

#[test]
fn nebula_velodyne_bags_including_empty_serialization_format() {
    let cases = [
        (
            "velodyne_vlp16",
            "/velodyne_packets",
            vec![151, 151, 151, 150],
        ),
        (
            "velodyne_vlp32",
            "/sensing/lidar/front/velodyne_packets",
            vec![],
        ),
        ("velodyne_vls128", "/velodyne_packets", vec![]),
    ];
    for (dir, name, packets) in cases {
        let Some(r) = read(&format!("nebula/{dir}/packets")) else {
            return;
        };
        assert_eq!(r.src.topics().len(), 1, "{dir}");
        let topic = r.src.topic_index(name).unwrap();
        let info = &r.src.topics()[topic];
        assert_eq!(info.type_name, "velodyne_msgs/msg/VelodyneScan", "{dir}");
        assert_eq!(info.encoding, bag::Encoding::Cdr, "{dir}");
        let got: Vec<usize> = r.msgs.iter().map(|m| velodyne_packets(&m.data)).collect();
        if !packets.is_empty() {
            assert_eq!(got, packets, "{dir}");
        }
        match dir {
            "velodyne_vlp32" => assert_eq!(got.len(), 5),
            "velodyne_vls128" => {
                assert_eq!(got.len(), 4);
                assert!(got.iter().all(|&n| (383..=604).contains(&n)), "{got:?}");
            }
            _ => {}
        }
    }
}
