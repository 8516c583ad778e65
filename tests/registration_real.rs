//! GICP on real scan pairs against small_gicp 1.0.1 (PyPI, `num_threads=1`, voxel 0.25 m, max
//! correspondence 1 m, k = 20; values produced by `scripts/compare_small_gicp.py`), and against
//! the pairs' stored estimates / ground truth. Skips when `shared/realdata` is absent.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use mmslam::geom::Pose;
use mmslam::io::pointfile::read_xyz;
use mmslam::registration::gicp::{self, GicpParams, Stage};
use nalgebra::{Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use std::path::Path;

/// small_gicp 1.0.1 result on small_gicp/{target,source}.ply (rows 0-2 of T_target_source).
const SMALL_GICP_VELODYNE: [f64; 12] = [
    0.9998880005014991,
    0.014896854064879693,
    -0.0014388162091780146,
    0.49142275702410954,
    -0.014915352188883419,
    0.9997929891643913,
    -0.013838753080138948,
    0.12876401040889618,
    0.0012323644735575308,
    0.013858663597229062,
    0.9999032046758841,
    -0.021509915521784585,
];
/// small_gicp 1.0.1 result on libpointmatcher car_cloud400 (target) / car_cloud401 (source).
const SMALL_GICP_CAR: [f64; 12] = [
    0.9825124483550667,
    0.16550776266745282,
    -0.08530222344198812,
    -0.008536922035720897,
    -0.14896185986569005,
    0.97355655505438,
    0.17319930258520783,
    0.22513522076272807,
    0.11171236785910192,
    -0.1574636929817852,
    0.9811857786677561,
    -0.07154719759972515,
];

fn pose_from_rows(v: &[f64]) -> Pose {
    let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m));
    Pose::from_parts(Translation3::new(v[3], v[7], v[11]), r)
}

fn read_matrix(path: &Path) -> Pose {
    let text = std::fs::read_to_string(path).unwrap();
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let m = Matrix4::from_row_slice(&v[..16]);
    pose_from_rows(m.transpose().as_slice())
}

/// (translation mm, rotation deg) of `a^-1 b`.
fn diff(a: &Pose, b: &Pose) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        d.translation.vector.norm() * 1e3,
        d.rotation.angle().to_degrees(),
    )
}

fn reference_params() -> GicpParams {
    GicpParams {
        stages: vec![Stage {
            voxel_size_m: 0.25,
            max_correspondence_distance_m: 1.0,
        }],
        ..GicpParams::default()
    }
}

fn run(target: &Path, source: &Path, params: &GicpParams) -> gicp::RegistrationResult {
    let t = read_xyz(target).unwrap();
    let s = read_xyz(source).unwrap();
    gicp::align(&t, &s, &Pose::identity(), params).unwrap()
}

#[test]
fn velodyne_pair_matches_small_gicp() {
    let Some(dir) = common::realdata_file("registration_pairs") else {
        return;
    };
    let reference = pose_from_rows(&SMALL_GICP_VELODYNE);
    for (t, s) in [
        ("small_gicp/target.ply", "small_gicp/source.ply"),
        ("fast_gicp/251370668.pcd", "fast_gicp/251371071.pcd"),
    ] {
        for params in [reference_params(), GicpParams::default()] {
            let r = run(&dir.join(t), &dir.join(s), &params);
            let (dt, dr) = diff(&reference, &r.target_from_source);
            eprintln!(
                "{t}: vs small_gicp {dt:.3} mm {dr:.4} deg, fitness {:.3}",
                r.fitness
            );
            assert!(r.converged);
            assert!(
                dt < 10.0 && dr < 0.05,
                "{t}: {dt} mm, {dr} deg from small_gicp"
            );
            assert!(r.fitness > 0.9, "fitness {}", r.fitness);
        }
    }
    // The stored estimates were made with other settings (they differ from each other by
    // 0.5 deg), so they bound the answer only loosely.
    let r = run(
        &dir.join("small_gicp/target.ply"),
        &dir.join("small_gicp/source.ply"),
        &reference_params(),
    );
    for stored in ["small_gicp/T_target_source.txt", "fast_gicp/relative.txt"] {
        let (dt, dr) = diff(&read_matrix(&dir.join(stored)), &r.target_from_source);
        eprintln!("vs {stored}: {dt:.1} mm {dr:.3} deg");
        assert!(dt < 30.0 && dr < 1.0, "{stored}: {dt} mm {dr} deg");
    }
}

#[test]
fn car_pair_matches_small_gicp_and_ground_truth() {
    let Some(dir) = common::realdata_file("registration_pairs/libpointmatcher") else {
        return;
    };
    let r = run(
        &dir.join("car_cloud400.csv"),
        &dir.join("car_cloud401.csv"),
        &reference_params(),
    );
    let (dt, dr) = diff(&pose_from_rows(&SMALL_GICP_CAR), &r.target_from_source);
    eprintln!("car: vs small_gicp {dt:.3} mm {dr:.4} deg");
    assert!(dt < 10.0 && dr < 0.05, "{dt} mm {dr} deg from small_gicp");
    // Ground truth of 401 in 400 (carCloudList.csv): both small_gicp and we land 8 cm / 0.25 deg
    // from it with these settings (a 25k-point outdoor pair), so the bound is looser here.
    let list = std::fs::read_to_string(dir.join("carCloudList.csv")).unwrap();
    let row: Vec<f64> = list
        .lines()
        .nth(2)
        .unwrap()
        .split(',')
        .skip(1)
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let (gt_dt, gt_dr) = diff(&pose_from_rows(&row), &r.target_from_source);
    eprintln!("car: vs ground truth {gt_dt:.1} mm {gt_dr:.3} deg");
    assert!(
        gt_dt < 100.0 && gt_dr < 0.3,
        "{gt_dt} mm {gt_dr} deg from ground truth"
    );
}

#[test]
fn result_is_identical_for_any_thread_count() {
    let Some(dir) = common::realdata_file("registration_pairs/small_gicp") else {
        return;
    };
    let t = read_xyz(&dir.join("target.ply")).unwrap();
    let s = read_xyz(&dir.join("source.ply")).unwrap();
    let params = GicpParams::default();
    let poses: Vec<[f64; 7]> = [1, 2, 3]
        .iter()
        .map(|&n| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap();
            let r = pool.install(|| gicp::align(&t, &s, &Pose::identity(), &params).unwrap());
            let q = r.target_from_source.rotation.coords;
            let v = r.target_from_source.translation.vector;
            [v.x, v.y, v.z, q.x, q.y, q.z, q.w]
        })
        .collect();
    assert_eq!(poses[0].map(f64::to_bits), poses[1].map(f64::to_bits));
    assert_eq!(poses[0].map(f64::to_bits), poses[2].map(f64::to_bits));
}
