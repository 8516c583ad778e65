//! Role detection, overrides, the fallback rig, and the SensorStream entry point.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::bag::roles::{self, Role, RoleOverrides};
use mmslam::bag::{self, SensorMsg, SensorStream};
use mmslam::calib::{AccelUnit, LidarKind, Rig, SensorId};
use mmslam::report::Reporter;

fn fixture(rel: &str) -> std::path::PathBuf {
    common::testdata(&format!("fixtures/{rel}"))
}

fn overrides(spinning: &[&str], solid: &[&str], imu: Option<&str>) -> RoleOverrides {
    RoleOverrides {
        spinning: spinning.iter().map(|s| s.to_string()).collect(),
        solid_state: solid.iter().map(|s| s.to_string()).collect(),
        imu: imu.map(str::to_string),
    }
}

#[test]
fn detection_by_type_and_fields_with_reasons() {
    for rel in ["ros2_mcap", "ros1_lz4.bag", "ros1_zstd.mcap"] {
        let src = bag::open(&fixture(rel)).unwrap();
        let d = roles::detect(src.as_ref()).unwrap();
        let role = |t: &str| d.iter().find(|x| x.topic == t).unwrap().role;
        assert_eq!(role("/livox/imu"), Some(Role::Imu), "{rel}");
        assert_eq!(role("/livox/lidar"), Some(Role::SolidState), "{rel}");
        assert_eq!(role("/livox/points"), Some(Role::SolidState), "{rel}");
        assert_eq!(role("/velodyne_points"), Some(Role::Spinning), "{rel}");
        assert_eq!(role("/velodyne_old"), Some(Role::Spinning), "{rel}");
        assert_eq!(role("/hesai/points"), Some(Role::Spinning), "{rel}");
        let reason = &d
            .iter()
            .find(|x| x.topic == "/livox/points")
            .unwrap()
            .reason;
        assert!(reason.contains("line/tag"), "{reason}");
        assert_eq!(d.len(), 7);
    }
}

#[test]
fn ambiguous_and_wrong_topics_list_the_candidates() {
    let src = bag::open(&fixture("ros2_mcap")).unwrap();
    let e = roles::resolve(src.as_ref(), None, &RoleOverrides::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("several topics look like the spinning LiDAR"),
        "{e}"
    );
    assert!(
        e.contains("/hesai/points") && e.contains("/velodyne_old") && e.contains("--spinning"),
        "{e}"
    );
    let o = overrides(&["/nope"], &["/livox/lidar"], None);
    let e = roles::resolve(src.as_ref(), None, &o)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no topic \"/nope\"")
            && e.contains("/velodyne_points (sensor_msgs/msg/PointCloud2)"),
        "{e}"
    );
    let o = overrides(
        &["/velodyne_points"],
        &["/livox/lidar"],
        Some("/velodyne_points"),
    );
    let e = roles::resolve(src.as_ref(), None, &o)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not usable as the IMU") && e.contains("/livox/imu (sensor_msgs/msg/Imu)"),
        "{e}"
    );
}

#[test]
fn fallback_rig_from_overrides() {
    let src = bag::open(&fixture("ros1_none.bag")).unwrap();
    let o = overrides(&["/velodyne_points"], &["/livox/lidar"], None);
    let r = roles::resolve(src.as_ref(), None, &o).unwrap();
    assert!(r.rig_is_fallback);
    let names: Vec<&str> = r.rig.lidars.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["livox", "velodyne"]);
    assert_eq!(r.rig.lidars[1].kind, LidarKind::Spinning);
    assert_eq!(r.rig.lidars[1].id, SensorId(1));
    assert_eq!(
        r.rig.lidars[0].body_from_lidar,
        mmslam::geom::Pose::identity()
    );
    let imu = r.rig.imu.as_ref().unwrap();
    assert_eq!(
        (imu.topic.as_str(), imu.accel_unit),
        ("/livox/imu", AccelUnit::Auto)
    );
    assert!((imu.rate_hz - 200.0).abs() < 1e-6);
    // The fallback rig is a valid rig file.
    assert_eq!(Rig::from_toml_str(&r.rig.to_toml_string()).unwrap(), r.rig);
    let vel = src.topic_index("/velodyne_points").unwrap();
    assert!(
        r.lidar_topics
            .contains(&(SensorId(1), vel, LidarKind::Spinning))
    );
}

const RIG: &str = r#"
[sensors.imu]
topic = "/livox/imu"
kind = "imu"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
body_from_sensor = { translation = [0.05, 0.02, 0.07], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.old]
topic = "/velodyne_old"
kind = "spinning"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
"#;

#[test]
fn sensor_stream_yields_decoded_messages_in_log_time_order() {
    let rig = Rig::from_toml_str(RIG).unwrap();
    for rel in ["ros2_sqlite", "ros1_bz2.bag", "ros1_lz4.mcap"] {
        let mut rep = Reporter::new();
        let s = SensorStream::open(
            &fixture(rel),
            Some(&rig),
            &RoleOverrides::default(),
            &mut rep,
        )
        .unwrap();
        assert_eq!(s.accel_unit(50).unwrap(), AccelUnit::G, "{rel}");
        let msgs: Vec<SensorMsg> = s.iter(&mut rep).map(|m| m.unwrap()).collect();
        let per = |id: u8| {
            msgs.iter()
                .filter(|m| matches!(m, SensorMsg::Lidar(l) if l.sensor == SensorId(id)))
                .count()
        };
        // Rig LiDARs sorted by name: livox 0, old 1, velodyne 2.
        assert_eq!((per(0), per(1), per(2)), (2, 2, 3), "{rel}");
        let imu = msgs
            .iter()
            .filter(|m| matches!(m, SensorMsg::Imu(_)))
            .count();
        assert_eq!(imu, 20, "{rel}");
        assert_eq!(
            rep.count("no_point_time"),
            1,
            "{rel}: the old Velodyne layout"
        );
        assert_eq!(
            rep.count("time_backwards") + rep.count("decode_failed"),
            0,
            "{rel}"
        );
        assert_eq!(rep.count("fallback_rig"), 0);
    }
}

#[test]
fn sensor_stream_skips_undecodable_messages_with_warnings() {
    let mut rep = Reporter::new();
    let o = overrides(&["/short_cloud"], &["/bad_livox"], Some("/short_imu"));
    let path = common::testdata("bad/bad_messages.mcap");
    let s = SensorStream::open(&path, None, &o, &mut rep).unwrap();
    assert_eq!(s.iter(&mut rep).count(), 0);
    assert_eq!(rep.count("decode_failed"), 3);
    assert_eq!(rep.count("fallback_rig"), 1);
    let w = &rep
        .warnings()
        .iter()
        .find(|w| w.kind == "decode_failed")
        .unwrap()
        .message;
    assert!(w.contains("bad_messages.mcap"), "{w}");
    let e = s.accel_unit(10).unwrap_err().to_string();
    assert!(e.contains("/short_imu"), "{e}");
}

/// A ROS 1 sensor_msgs/Imu payload with the given header stamp (ns).
fn ros1_imu(stamp_ns: u64) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&((stamp_ns / 1_000_000_000) as u32).to_le_bytes());
    b.extend_from_slice(&((stamp_ns % 1_000_000_000) as u32).to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    let values = [
        [0.0; 4].as_slice(),
        &[0.0; 9],
        &[0.1, 0.2, 0.3],
        &[0.0; 9],
        &[0.0, 0.0, 1.0],
        &[0.0; 9],
    ];
    for v in values.concat() {
        b.extend_from_slice(&f64::to_le_bytes(v));
    }
    b
}

#[test]
fn header_stamps_going_backwards_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("imu.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros1")
        .library("test")
        .create(f)
        .unwrap();
    let s = w.add_schema("sensor_msgs/Imu", "ros1msg", b"").unwrap();
    let c = w
        .add_channel(s, "/imu", "ros1", &Default::default())
        .unwrap();
    // Log times increase, but the third header stamp is earlier than the second.
    for (k, stamp) in [10_000_000u64, 20_000_000, 15_000_000, 30_000_000]
        .iter()
        .enumerate()
    {
        let h = mcap::records::MessageHeader {
            channel_id: c,
            sequence: k as u32,
            log_time: 100 + k as u64,
            publish_time: 0,
        };
        w.write_to_known_channel(&h, &ros1_imu(1_700_000_000_000_000_000 + stamp))
            .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let mut rep = Reporter::new();
    let s = SensorStream::open(&path, None, &RoleOverrides::default(), &mut rep).unwrap();
    let msgs: Vec<SensorMsg> = s.iter(&mut rep).map(|m| m.unwrap()).collect();
    let n = msgs.len();
    assert_eq!(n, 4);
    assert_eq!(rep.count("time_backwards"), 1);
    let w = rep
        .warnings()
        .iter()
        .find(|w| w.kind == "time_backwards")
        .unwrap();
    assert_eq!(w.source.as_deref(), Some("/imu"));
    assert_eq!(s.accel_unit(10).unwrap(), AccelUnit::G);
}
