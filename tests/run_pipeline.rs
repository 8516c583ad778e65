//! The whole pipeline on the committed tiny recording: determinism across thread counts, and
//! damaged inputs (no IMU, a silent LiDAR, NaN and absurd points, time going backwards) that
//! must run to the end with warnings instead of failing or panicking.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::Rig;
use mmslam::config::Config;
use mmslam::pipeline::{self, RunOptions, RunOutput};
use mmslam::report::Reporter;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn tiny() -> (PathBuf, Rig) {
    let bag = common::testdata("tiny/tiny.mcap");
    let rig = Rig::load(&common::testdata("tiny/rig.toml")).expect("tiny rig");
    (bag, rig)
}

fn run(bag: &Path, rig: &Rig, options: &RunOptions) -> (RunOutput, Reporter) {
    let mut reporter = Reporter::new();
    let stream = SensorStream::open(bag, Some(rig), &RoleOverrides::default(), &mut reporter)
        .expect("open bag");
    let out = pipeline::run(
        &stream,
        &Config::default(),
        options,
        &mut reporter,
        &mut |_| {},
    )
    .expect("run completes");
    (out, reporter)
}

/// Every byte the run would write except timings: trajectory, map, per-frame report.
fn fingerprint(out: &RunOutput) -> String {
    let mut s = String::new();
    for (t, p) in &out.trajectory {
        s.push_str(&mmslam::output::tum::format_line(*t, p));
    }
    let map = out.map.render(None).unwrap();
    for (p, i, t, id) in map.iter() {
        s.push_str(&format!("{:?} {i:?} {t} {id}\n", p));
    }
    s.push_str(&serde_json::to_string(&out.frames).expect("frames serialize"));
    s
}

#[test]
fn outputs_are_identical_for_one_and_two_threads() {
    let (bag, rig) = tiny();
    let in_pool = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool");
        pool.install(|| fingerprint(&run(&bag, &rig, &RunOptions::default()).0))
    };
    let one = in_pool(1);
    let two = in_pool(2);
    assert!(
        one.len() > 1000,
        "suspiciously small output ({} bytes)",
        one.len()
    );
    assert!(one == two, "outputs differ between 1 and 2 threads");
}

/// Rewrites an MCAP message by message (`edit` may drop or change each), keeping topics.
fn rewrite(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, u64, Vec<u8>) -> Option<(u64, Vec<u8>)>,
) {
    let source = mmslam::bag::open(src).expect("open source");
    let topics = source.topics().to_vec();
    let file = std::fs::File::create(dst).expect("create");
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library("mmslam-test")
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    let mut channels = BTreeMap::new();
    for (i, t) in topics.iter().enumerate() {
        let schema = w.add_schema(&t.type_name, "ros2msg", b"").expect("schema");
        let ch = w
            .add_channel(schema, &t.name, "cdr", &BTreeMap::new())
            .expect("channel");
        channels.insert(i, ch);
    }
    let all: Vec<usize> = (0..topics.len()).collect();
    let mut seq = 0u32;
    for m in source.messages(&all) {
        let m = m.expect("message");
        let topic = &topics[m.topic].name;
        let Some((log_time, data)) = edit(topic, m.log_time.0 as u64, m.data.to_vec()) else {
            continue;
        };
        seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channels[&m.topic],
            sequence: seq,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header, &data).expect("write");
    }
    w.finish().expect("finish");
}

/// The byte range of a CDR PointCloud2's `data` (just before the trailing `is_dense` byte).
fn cloud_data_range(msg: &[u8], point_step: usize) -> Option<std::ops::Range<usize>> {
    let len = msg.len();
    (0..len.saturating_sub(5) / point_step)
        .rev()
        .map(|k| k * point_step)
        .find(|&n| {
            let p = len - 1 - n - 4;
            msg.get(p..p + 4)
                .is_some_and(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize == n)
        })
        .map(|n| len - 1 - n..len - 1)
}

fn warning_kinds(rep: &Reporter) -> Vec<String> {
    let mut k: Vec<String> = rep.warnings().iter().map(|w| w.kind.clone()).collect();
    k.extend(rep.suppressed().keys().map(|(kind, _)| kind.clone()));
    k.sort();
    k.dedup();
    k
}

fn first_log_time(bag: &Path) -> u64 {
    let source = mmslam::bag::open(bag).expect("open");
    source
        .topics()
        .iter()
        .filter_map(|t| t.first_time)
        .min()
        .map(|t| t.0 as u64)
        .unwrap_or(0)
}

fn assert_finite(out: &RunOutput) {
    assert!(!out.trajectory.is_empty());
    for (_, p) in &out.trajectory {
        assert!(p.translation.vector.iter().all(|v| v.is_finite()));
        assert!(p.rotation.coords.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn a_bag_without_imu_runs_lidar_only_with_a_warning() {
    let (bag, rig) = tiny();
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join("no_imu.mcap");
    rewrite(&bag, &dst, |topic, t, d| {
        (topic != "/livox/imu").then_some((t, d))
    });
    let mut reporter = Reporter::new();
    let stream = SensorStream::open(&dst, Some(&rig), &RoleOverrides::default(), &mut reporter);
    // The rig names an IMU topic that the bag lacks: a clear error naming it, or a run without it.
    match stream {
        Err(e) => assert!(e.to_string().contains("/livox/imu"), "{e}"),
        Ok(stream) => {
            let out = pipeline::run(
                &stream,
                &Config::default(),
                &RunOptions::default(),
                &mut reporter,
                &mut |_| {},
            )
            .expect("run");
            assert_finite(&out);
            assert!(warning_kinds(&reporter).contains(&"no_imu".to_string()));
        }
    }
    let mut no_imu_rig = rig.clone();
    no_imu_rig.imu = None;
    let (out, rep) = run(&dst, &no_imu_rig, &RunOptions::default());
    assert_finite(&out);
    assert!(
        out.trajectory.len() >= 40,
        "{} sweeps",
        out.trajectory.len()
    );
    assert!(
        warning_kinds(&rep).contains(&"no_imu".to_string()),
        "{:?}",
        warning_kinds(&rep)
    );
}

#[test]
fn a_silent_lidar_is_reported_and_the_run_goes_on() {
    let (bag, rig) = tiny();
    let t0 = first_log_time(&bag);
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join("silent.mcap");
    let (a, b) = (t0 + 2_000_000_000, t0 + 3_500_000_000);
    rewrite(&bag, &dst, |topic, t, d| {
        (topic != "/velodyne_points" || t < a || t > b).then_some((t, d))
    });
    let (out, rep) = run(&dst, &rig, &RunOptions::default());
    assert_finite(&out);
    assert!(
        warning_kinds(&rep).contains(&"lidar_dropout".to_string()),
        "{:?}",
        warning_kinds(&rep)
    );
    // Sweeps keep coming through the gap at the nominal period.
    let in_gap = out
        .trajectory
        .iter()
        .filter(|(t, _)| (t.0 as u64) > a + 600_000_000 && (t.0 as u64) < b)
        .count();
    assert!(in_gap >= 5, "{in_gap} sweeps inside the 1.5 s gap");
}

#[test]
fn nan_and_absurd_points_and_time_going_backwards_are_survived() {
    let (bag, rig) = tiny();
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join("damaged.mcap");
    let mut n_velo = 0;
    let mut n_imu = 0;
    rewrite(&bag, &dst, |topic, t, mut d| {
        match topic {
            "/velodyne_points" => {
                n_velo += 1;
                if let Some(r) = cloud_data_range(&d, 22) {
                    for (k, p) in d[r].chunks_exact_mut(22).enumerate() {
                        let x = if k % 7 == 0 {
                            f32::NAN
                        } else if k % 11 == 0 {
                            1.0e6
                        } else {
                            continue;
                        };
                        p[0..4].copy_from_slice(&x.to_le_bytes());
                    }
                }
                if n_velo == 20 {
                    // Header stamp one second back: its points are in the past.
                    let sec = i32::from_le_bytes([d[4], d[5], d[6], d[7]]) - 1;
                    d[4..8].copy_from_slice(&sec.to_le_bytes());
                }
            }
            "/livox/imu" => {
                n_imu += 1;
                if n_imu % 97 == 0 {
                    let sec = i32::from_le_bytes([d[4], d[5], d[6], d[7]]) - 1;
                    d[4..8].copy_from_slice(&sec.to_le_bytes());
                }
            }
            _ => {}
        }
        Some((t, d))
    });
    assert!(n_velo > 20 && n_imu > 200);
    let (out, rep) = run(&dst, &rig, &RunOptions::default());
    assert_finite(&out);
    let kinds = warning_kinds(&rep);
    assert!(kinds.contains(&"time_backwards".to_string()), "{kinds:?}");
    assert!(
        out.trajectory.len() >= 40,
        "{} sweeps",
        out.trajectory.len()
    );
    let map = out.map.render(None).unwrap();
    assert!(
        map.positions
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite() && v.abs() < 1e3))
    );
}
