//! Local map and scan-to-map on realistic sizes: a ~200k-point local map of a synthetic hall,
//! and a merged VLP-16 + Livox frame (features extracted from ~28k + ~24k rays).
//! `cargo bench --bench scan_to_map`.
//!
//! Also compares the kd-tree the local map uses (`spatial::knn`) against kiddo's and a voxel
//! hash (bounded points per voxel, 27-cell search) written here only for the measurement.
#![allow(clippy::expect_used)] // benches may panic on a broken fixture

#[path = "../tests/synthetic_scene/mod.rs"]
mod common;

use mmslam::calib::{LidarKind, Rig, SensorId};
use mmslam::decode::LidarPoint;
use mmslam::features::{FeatureLabel, FeatureParams, FeaturePoint, extract_features};
use mmslam::geom::Pose;
use mmslam::merge::{MergeParams, MergedFrame, merge_features};
use mmslam::odometry::{LocalMap, LocalMapParams, ScanToMapParams, scan_to_map};
use mmslam::spatial::{KnnIndex, Neighbour};
use mmslam::time::Stamp;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rustc_hash::FxHashMap;

fn at(x: f64, y: f64) -> mmslam::geom::Pose {
    mmslam::geom::Pose::translation(x, y, 0.0)
}

fn main() {
    divan::main();
}

const RIG: &str = r#"
[sensors.imu]
topic = "/imu"
kind = "imu"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
"#;

fn world_frame(edges: Vec<Vector3<f64>>, planes: Vec<Vector3<f64>>) -> MergedFrame {
    let fp = |p: Vector3<f64>, label| FeaturePoint {
        xyz: p,
        t: Stamp(0),
        intensity: 0.0,
        sensor: SensorId(0),
        channel: 0,
        label,
        spread_m: 0.0,
    };
    MergedFrame {
        t_ref: Stamp(0),
        edges: edges
            .into_iter()
            .map(|p| fp(p, FeatureLabel::Line))
            .collect(),
        planes: planes
            .into_iter()
            .map(|p| fp(p, FeatureLabel::Plane))
            .collect(),
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    }
}

/// Map of ~180k plane + ~20k edge points (no map voxelization: the points are already spread).
fn map_params() -> LocalMapParams {
    LocalMapParams {
        edge_leaf_m: 0.0,
        plane_leaf_m: 0.0,
        ..Default::default()
    }
}

fn big_map_frame() -> MergedFrame {
    let (edges, planes) = common::surface_samples(&common::hall(), 180_000, 20_000);
    world_frame(edges, planes)
}

/// Raw VLP-16 and Livox sweeps at the sensor origin (both LiDARs at the body origin).
fn sweeps(origin: &Pose) -> (Vec<LidarPoint>, Vec<LidarPoint>) {
    let scene = common::hall();
    (
        common::vlp16(&scene, origin, 0.03),
        common::livox(&scene, origin, 0.02),
    )
}

/// Features of both sweeps, merged into the body frame.
fn merge_sweeps(velo: &[LidarPoint], livox: &[LidarPoint], rig: &Rig) -> MergedFrame {
    let fp = FeatureParams::default();
    let sets = vec![
        extract_features(SensorId(0), LidarKind::SolidState, livox, &fp),
        extract_features(SensorId(1), LidarKind::Spinning, velo, &fp),
    ];
    merge_features(&sets, rig, Stamp(0), &MergeParams::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn rig() -> Rig {
    Rig::from_toml_str(RIG).unwrap_or_else(|e| panic!("{e}"))
}

#[divan::bench(sample_count = 10)]
fn local_map_insert_200k(bencher: divan::Bencher) {
    let frame = big_map_frame();
    bencher.bench(|| {
        let mut map = LocalMap::new(&map_params());
        map.insert(&Pose::identity(), divan::black_box(&frame));
        map.num_planes()
    });
}

#[divan::bench(sample_count = 10)]
fn scan_to_map_vlp16_livox_200k_map(bencher: divan::Bencher) {
    let mut map = LocalMap::new(&map_params());
    map.insert(&Pose::identity(), &big_map_frame());
    let truth = at(1.0, -3.0);
    let (velo, livox) = sweeps(&truth);
    let frame = merge_sweeps(&velo, &livox, &rig());
    let prediction = truth
        * Pose::from_parts(
            Translation3::new(0.15, -0.1, 0.05),
            UnitQuaternion::from_euler_angles(0.0, 0.01, 0.03),
        );
    let params = ScanToMapParams::default();
    let res = scan_to_map(&frame, &map, &prediction, &params);
    let err = (truth.inverse() * res.world_from_body)
        .translation
        .vector
        .norm();
    eprintln!(
        "frame: {} edges, {} planes; map {} + {}; iterations {}, error {:.4} m, matches {} + {}",
        frame.edges.len(),
        frame.planes.len(),
        map.num_edges(),
        map.num_planes(),
        res.iterations,
        err,
        res.num_edge_matches,
        res.num_plane_matches
    );
    bencher.bench(|| scan_to_map(divan::black_box(&frame), &map, &prediction, &params));
}

#[divan::bench(sample_count = 10)]
fn features_and_merge_vlp16_livox(bencher: divan::Bencher) {
    let (velo, livox) = sweeps(&at(1.0, -3.0));
    let rig = rig();
    bencher.bench(|| {
        merge_sweeps(divan::black_box(&velo), &livox, &rig)
            .planes
            .len()
    });
}

/// A voxel hash with at most `cap` points per voxel; kNN by scanning the 27 cells around the
/// query (exact only within one voxel size, as such maps are used).
struct VoxelHash {
    leaf: f64,
    cells: FxHashMap<[i64; 3], Vec<[f64; 3]>>,
}

impl VoxelHash {
    fn new(points: &[[f64; 3]], leaf: f64, cap: usize) -> VoxelHash {
        let mut cells: FxHashMap<[i64; 3], Vec<[f64; 3]>> = FxHashMap::default();
        for p in points {
            let key = p.map(|c| (c / leaf).floor() as i64);
            let cell = cells.entry(key).or_default();
            if cell.len() < cap {
                cell.push(*p);
            }
        }
        VoxelHash { leaf, cells }
    }

    fn nearest(&self, q: &[f64; 3], k: usize, out: &mut Vec<(f64, [f64; 3])>) {
        out.clear();
        let key = q.map(|c| (c / self.leaf).floor() as i64);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cell) = self.cells.get(&[key[0] + dx, key[1] + dy, key[2] + dz])
                    else {
                        continue;
                    };
                    for p in cell {
                        let d2 =
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        out.push((d2, *p));
                    }
                }
            }
        }
        out.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        out.truncate(k);
    }
}

fn map_points() -> Vec<[f64; 3]> {
    let (_, planes) = common::surface_samples(&common::hall(), 200_000, 0);
    planes.iter().map(|p| [p.x, p.y, p.z]).collect()
}

fn queries() -> Vec<[f64; 3]> {
    let (_, q) = common::surface_samples(&common::hall(), 5_000, 0);
    q.iter()
        .map(|p| [p.x + 0.02, p.y - 0.01, p.z + 0.01])
        .collect()
}

#[divan::bench(sample_count = 10)]
fn kdtree_build_200k(bencher: divan::Bencher) {
    let pts = map_points();
    bencher.bench(|| KnnIndex::new(divan::black_box(&pts)).len());
}

#[divan::bench(sample_count = 10)]
fn kdtree_5k_knn5_in_200k(bencher: divan::Bencher) {
    let idx = KnnIndex::new(&map_points());
    let qs = queries();
    bencher.bench(|| {
        let mut out: Vec<Neighbour> = Vec::new();
        let mut s = 0.0;
        for q in &qs {
            idx.nearest_within(q, 5, f64::INFINITY, &mut out);
            s += out.last().map_or(0.0, |n| n.dist2);
        }
        s
    });
}

/// The same queries with kiddo's `ImmutableKdTree` (the index before the twenty-eighth
/// session), for comparison with `kdtree_5k_knn5_in_200k`.
#[divan::bench(sample_count = 10)]
fn kiddo_5k_knn5_in_200k(bencher: divan::Bencher) {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&map_points()).expect("a tree");
    let qs = queries();
    let k = std::num::NonZeroUsize::new(5).expect("5 is not zero");
    bencher.bench(|| {
        let mut s = 0.0;
        for q in &qs {
            let found = tree
                .query(q)
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .execute();
            s += found.last().map_or(0.0, |n| n.distance);
        }
        s
    });
}

#[divan::bench(sample_count = 10)]
fn kiddo_build_200k(bencher: divan::Bencher) {
    let pts = map_points();
    bencher.bench(|| {
        kiddo::ImmutableKdTree::<f64, 3>::new_from_slice(divan::black_box(&pts))
            .map(|t| t.size())
            .unwrap_or(0)
    });
}

#[divan::bench(sample_count = 10)]
fn voxel_hash_build_200k(bencher: divan::Bencher) {
    let pts = map_points();
    bencher.bench(|| VoxelHash::new(divan::black_box(&pts), 0.5, 20).cells.len());
}

#[divan::bench(sample_count = 10)]
fn voxel_hash_5k_knn5_in_200k(bencher: divan::Bencher) {
    let vh = VoxelHash::new(&map_points(), 0.5, 20);
    let qs = queries();
    bencher.bench(|| {
        let mut out = Vec::new();
        let mut s = 0.0;
        for q in &qs {
            vh.nearest(q, 5, &mut out);
            s += out.last().map_or(0.0, |n| n.0);
        }
        s
    });
}

/// Voxel downsampling of a local map's worth of plane points (the local map's rebuild and the
/// merge run it per keyframe / per sweep), at the default plane leaf.
#[divan::bench(sample_count = 20)]
fn voxel_downsample_200k(bencher: divan::Bencher) {
    let frame = big_map_frame();
    let pts: Vec<Vector3<f64>> = frame
        .planes
        .iter()
        .chain(&frame.edges)
        .map(|p| p.xyz)
        .collect();
    let leaf_m = LocalMapParams::default().plane_leaf_m;
    bencher
        .bench(|| mmslam::spatial::voxel_downsample(divan::black_box(&pts), leaf_m, |p| *p).len());
}
