//! Output writers: TUM round trip through the evaluation reader, PLY record layout, LAS/LAZ
//! read back with the `las` reader, byte-identical reruns, and crash safety of atomic writes.
//!
//! `write_samples_for_python` also writes the samples into `$MMSLAM_SAMPLES_OUT` when that is
//! set: `scripts/tests/test_outputs.py` checks them with laspy, plyfile and evo.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use mmslam::eval::read::read_tum;
use mmslam::geom::Pose;
use mmslam::geom::pose::{pose_from_xyz_quat_xyzw, quat_xyzw};
use mmslam::output::{self, MapCloud};
use mmslam::time::Stamp;
use std::io::Write;
use std::path::{Path, PathBuf};

const T0: i64 = 1_700_000_000_123_456_789;

/// 500 poses at 10 Hz on a rising spiral, turning about z and tilting a little.
fn trajectory() -> Vec<(Stamp, Pose)> {
    (0..500)
        .map(|i| {
            let f = i as f64 * 0.02;
            let yaw = f * 0.5;
            let (s, c) = (yaw / 2.0).sin_cos();
            let tilt = 0.05 * f.sin();
            let q = [tilt, 0.0, s, c];
            let t = Stamp(T0 + i * 100_000_003);
            (
                t,
                pose_from_xyz_quat_xyzw([10.0 * f.cos(), 10.0 * f.sin(), 0.1 * f], q),
            )
        })
        .collect()
}

/// 20,000 points at UTM-like coordinates with integer intensities, two sensors.
fn cloud() -> MapCloud {
    let mut c = MapCloud::default();
    for i in 0..20_000u32 {
        let f = f64::from(i);
        let p = [
            500_000.0 + (f * 0.618).sin() * 80.0 + f * 1e-3,
            5_400_000.0 + (f * 0.377).cos() * 60.0,
            120.0 + (f * 0.1).sin() * 5.0,
        ];
        let intensity = (i % 256) as f32;
        let t = Stamp(T0 + i64::from(i) * 5_000_017);
        c.push(p, intensity, t, (i % 2) as u8);
    }
    c
}

fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(name).tempdir().unwrap()
}

fn leftovers(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect()
}

#[test]
fn tum_round_trips_with_full_precision() {
    let dir = temp_dir("tum");
    let path = dir.path().join("traj.tum");
    let poses = trajectory();
    output::tum::write(&path, &poses).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(lines.len(), poses.len());
    for (line, (t, pose)) in lines.iter().zip(&poses) {
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f.len(), 8);
        // The stamp is exact to the nanosecond.
        let (sec, frac) = f[0].split_once('.').unwrap();
        assert_eq!(frac.len(), 9);
        let ns = sec.parse::<i64>().unwrap() * 1_000_000_000 + frac.parse::<i64>().unwrap();
        assert_eq!(ns, t.0);
        for k in 0..3 {
            assert_eq!(f[1 + k].split_once('.').unwrap().1.len(), 9);
            let v: f64 = f[1 + k].parse().unwrap();
            assert!((v - pose.translation.vector[k]).abs() <= 5e-10);
        }
        // Quaternions are written in shortest round-trip form: bit-exact.
        let q = quat_xyzw(pose);
        for k in 0..4 {
            assert_eq!(f[4 + k].parse::<f64>().unwrap().to_bits(), q[k].to_bits());
        }
    }
    let back = read_tum(&path).unwrap();
    assert_eq!(back.len(), 500);
    let p = back.poses[123].t;
    assert!((p - poses[123].1.translation.vector).norm() < 1e-9);
}

#[test]
fn tum_rejects_unsorted_stamps_and_writes_nothing() {
    let dir = temp_dir("tum-bad");
    let path = dir.path().join("traj.tum");
    let mut poses = trajectory();
    poses.swap(10, 11);
    let err = output::tum::write(&path, &poses).unwrap_err().to_string();
    assert!(err.contains("not increasing"), "{err}");
    assert!(!path.exists());
    assert!(leftovers(dir.path()).is_empty());
}

#[test]
fn ply_has_the_declared_layout_and_exact_values() {
    let dir = temp_dir("ply");
    let path = dir.path().join("map.ply");
    let c = cloud();
    output::ply::write(&path, &c).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let header = output::ply::header(c.len());
    assert!(bytes.starts_with(header.as_bytes()));
    assert!(header.contains("element vertex 20000\n"));
    let body = &bytes[header.len()..];
    assert_eq!(body.len(), c.len() * output::ply::RECORD_LEN);
    assert_eq!(output::ply::RECORD_LEN, 37);
    let f64_at = |r: &[u8], o: usize| f64::from_le_bytes(r[o..o + 8].try_into().unwrap());
    for (i, rec) in body.chunks(37).enumerate().step_by(997) {
        assert_eq!(f64_at(rec, 0), c.positions[i][0]);
        assert_eq!(f64_at(rec, 8), c.positions[i][1]);
        assert_eq!(f64_at(rec, 16), c.positions[i][2]);
        assert_eq!(
            f32::from_le_bytes(rec[24..28].try_into().unwrap()),
            c.intensity[i]
        );
        assert_eq!(f64_at(rec, 28), c.time[i].as_secs_f64());
        assert_eq!(rec[36], c.sensor[i]);
    }
}

fn check_las(path: &Path, c: &MapCloud) {
    let mut reader = las::Reader::from_path(path).unwrap();
    let header = reader.header().clone();
    assert_eq!(header.number_of_points(), c.len() as u64);
    assert_eq!(header.version(), las::Version::new(1, 4));
    assert_eq!(header.point_format().to_u8().unwrap(), 6);
    let date = header.date().unwrap();
    assert_eq!(date.to_string(), "2024-01-01");
    // Offset: centre of the bounding box, rounded to whole metres.
    let xs = c.positions.iter().map(|p| p[0]);
    let (lo, hi) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    assert_eq!(header.transforms().x.offset, ((lo + hi) / 2.0).round());
    assert_eq!(header.transforms().x.scale, 0.001);
    let data = reader.read_all().unwrap();
    let points: Vec<las::Point> = data.points().map(|p| p.unwrap()).collect();
    assert_eq!(points.len(), c.len());
    let mut worst: f64 = 0.0;
    for (p, (pos, intensity, t, sensor)) in points.iter().zip(c.iter()) {
        worst = worst
            .max((p.x - pos[0]).abs())
            .max((p.y - pos[1]).abs())
            .max((p.z - pos[2]).abs());
        assert_eq!(p.intensity, intensity as u16);
        assert_eq!(p.gps_time, Some(t.as_secs_f64()));
        assert_eq!(p.point_source_id, u16::from(sensor));
    }
    // Millimetre scale: rounding error at most half a millimetre.
    assert!(worst <= 0.0005 + 1e-9, "worst coordinate error {worst}");
}

#[test]
fn las_and_laz_read_back_within_scale_and_rerun_byte_identical() {
    let dir = temp_dir("las");
    let c = cloud();
    for ext in ["las", "laz"] {
        let a = dir.path().join(format!("a.{ext}"));
        let b = dir.path().join(format!("b.{ext}"));
        output::las::write(&a, &c).unwrap();
        output::las::write(&b, &c).unwrap();
        check_las(&a, &c);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }
    let las_len = std::fs::metadata(dir.path().join("a.las")).unwrap().len();
    let laz_len = std::fs::metadata(dir.path().join("a.laz")).unwrap().len();
    assert_eq!(las_len, 375 + 30 * c.len() as u64);
    assert!(laz_len * 2 < las_len, "LAZ {laz_len} B vs LAS {las_len} B");
    assert!(leftovers(dir.path()).is_empty());
}

#[test]
fn failed_write_keeps_the_old_file_and_leaves_no_temp() {
    let dir = temp_dir("atomic");
    let path = dir.path().join("out.txt");
    std::fs::write(&path, "old").unwrap();
    let res = output::atomic::write_with(&path, |w| {
        w.write_all(b"half of the new con").unwrap();
        Err(mmslam::Error::Input("simulated crash".into()))
    });
    assert!(res.is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    assert!(leftovers(dir.path()).is_empty());
    output::atomic::write_bytes(&path, b"new").unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
}

#[test]
fn ragged_cloud_is_an_error() {
    let dir = temp_dir("ragged");
    let mut c = cloud();
    c.sensor.pop();
    for name in ["m.ply", "m.las"] {
        let path = dir.path().join(name);
        let err = if name.ends_with("ply") {
            output::ply::write(&path, &c)
        } else {
            output::las::write(&path, &c)
        };
        assert!(err.unwrap_err().to_string().contains("differ in length"));
        assert!(!path.exists());
    }
}

/// Writes the samples (and the truth they encode) for the Python reader test.
fn write_samples(dir: &Path) {
    let poses = trajectory();
    output::tum::write(&dir.join("traj.tum"), &poses).unwrap();
    // A second trajectory with a known perturbation, for evo_ape.
    let est: Vec<(Stamp, Pose)> = poses
        .iter()
        .enumerate()
        .map(|(i, (t, p))| {
            let d = nalgebra::Vector3::new(0.01 * (i as f64 * 0.1).sin(), 0.02, 0.0);
            (
                *t,
                Pose::from_parts((p.translation.vector + d).into(), p.rotation),
            )
        })
        .collect();
    output::tum::write(&dir.join("est.tum"), &est).unwrap();
    let c = cloud();
    output::ply::write(&dir.join("map.ply"), &c).unwrap();
    output::las::write(&dir.join("map.las"), &c).unwrap();
    output::las::write(&dir.join("map.laz"), &c).unwrap();
    let mut truth = String::from("x,y,z,intensity,time_s,sensor\n");
    for (p, i, t, s) in c.iter() {
        truth.push_str(&format!(
            "{},{},{},{},{},{}\n",
            p[0],
            p[1],
            p[2],
            i,
            t.as_secs_f64(),
            s
        ));
    }
    std::fs::write(dir.join("map_truth.csv"), truth).unwrap();
}

#[test]
fn write_samples_for_python() {
    let dir = temp_dir("samples");
    write_samples(dir.path());
    for f in [
        "traj.tum",
        "est.tum",
        "map.ply",
        "map.las",
        "map.laz",
        "map_truth.csv",
    ] {
        assert!(dir.path().join(f).metadata().unwrap().len() > 1000, "{f}");
    }
    if let Ok(out) = std::env::var("MMSLAM_SAMPLES_OUT") {
        std::fs::create_dir_all(&out).unwrap();
        write_samples(Path::new(&out));
    }
}
