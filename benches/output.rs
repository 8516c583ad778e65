//! The map path of a run: keyframe clouds thinned and spilled as they arrive
//! (`GlobalMap::add_keyframe`), and the output stage after the last sweep: the render from the
//! keyframe poses (`GlobalMap::render`), `map.ply`, `map.laz` and the map quality of the
//! written map. Input shaped like the hall's: 120 keyframes, each a 16-ring scan of 28 000
//! points of a 60 x 30 x 6 m hall, taken along its length; at the default 5 cm map voxel the
//! rendered map has about a million points (the hall scenario's has 3.2 M).
//! Run: `cargo bench --bench output` (numbers in docs/benchmarks.md, twenty-sixth session).
#![allow(clippy::unwrap_used, clippy::expect_used)] // benches may unwrap

use divan::Bencher;
use divan::counter::ItemsCount;
use mmslam::calib::SensorId;
use mmslam::decode::LidarPoint;
use mmslam::eval::map_quality::{MapQualityParams, map_quality};
use mmslam::geom::Pose;
use mmslam::output::{MapCloud, las, ply};
use mmslam::pipeline::mapping::{GlobalMap, MapParams};
use mmslam::sync::BodyPoint;
use mmslam::time::Stamp;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::sync::OnceLock;

fn main() {
    divan::main();
}

const KEYFRAMES: usize = 120;
const RINGS: usize = 16;
const POINTS_PER_SCAN: usize = 28_000;

/// Half extents of the hall around its centre (m); the floor is 1.5 m below the sensor.
const HALF_X_M: f64 = 30.0;
const HALF_Y_M: f64 = 15.0;
const FLOOR_M: f64 = -1.5;
const CEILING_M: f64 = 4.5;

/// Distance from `origin` along unit `d` to the hall's boundary.
fn to_boundary(origin: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    let axis = |o: f64, d: f64, lo: f64, hi: f64| {
        if d > 1e-12 {
            (hi - o) / d
        } else if d < -1e-12 {
            (lo - o) / d
        } else {
            f64::INFINITY
        }
    };
    axis(origin.x, d.x, -HALF_X_M, HALF_X_M)
        .min(axis(origin.y, d.y, -HALF_Y_M, HALF_Y_M))
        .min(axis(origin.z, d.z, FLOOR_M, CEILING_M))
}

/// Keyframe `k`'s pose: along the hall's length, weaving a little, turning slowly.
fn world_from_body(k: usize) -> Pose {
    let s = k as f64 / KEYFRAMES as f64;
    let x = -25.0 + 50.0 * s;
    let y = 3.0 * (7.0 * s).sin();
    let yaw = 0.6 * (3.0 * s).sin();
    Pose::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

/// Keyframe `k`'s sweep in its body frame (the LiDAR at the body origin), ring by ring.
fn scan(k: usize) -> Vec<LidarPoint> {
    let pose = world_from_body(k);
    let origin = pose.translation.vector;
    let per = POINTS_PER_SCAN / RINGS;
    let t0 = 1_700_000_000_000_000_000 + k as i64 * 500_000_000;
    let mut pts = Vec::with_capacity(POINTS_PER_SCAN);
    for r in 0..RINGS {
        let elevation = -0.26 + 0.52 * r as f64 / (RINGS - 1) as f64;
        for i in 0..per {
            // a ring's azimuths shift a little from sweep to sweep, as a spinning LiDAR's do
            let az = std::f64::consts::TAU * (i as f64 + 0.37 * k as f64) / per as f64;
            let body_dir = Vector3::new(
                elevation.cos() * az.cos(),
                elevation.cos() * az.sin(),
                elevation.sin(),
            );
            let world_dir = pose.rotation * body_dir;
            let range = to_boundary(&origin, &world_dir);
            let p = body_dir * range;
            pts.push(LidarPoint {
                xyz: [p.x as f32, p.y as f32, p.z as f32],
                intensity: (i % 256) as f32,
                t: Stamp(t0 + (i * 100_000_000 / per) as i64),
                ring: r as u16,
            });
        }
    }
    pts
}

fn scans() -> &'static Vec<Vec<LidarPoint>> {
    static SCANS: OnceLock<Vec<Vec<LidarPoint>>> = OnceLock::new();
    SCANS.get_or_init(|| (0..KEYFRAMES).map(scan).collect())
}

/// The body points of a sweep, as `Sweep::body_points` gives them (identity extrinsic).
fn body_points(points: &[LidarPoint]) -> Vec<BodyPoint<'_>> {
    points
        .iter()
        .map(|p| BodyPoint {
            body: p.position(),
            range_m: p.position().norm(),
            point: p,
            sensor: SensorId(0),
        })
        .collect()
}

fn build_map() -> GlobalMap {
    let mut map = GlobalMap::new(&MapParams::default());
    for (k, s) in scans().iter().enumerate() {
        map.add_keyframe(&body_points(s), &world_from_body(k))
            .unwrap();
    }
    map
}

fn map() -> &'static GlobalMap {
    static MAP: OnceLock<GlobalMap> = OnceLock::new();
    MAP.get_or_init(build_map)
}

fn cloud() -> &'static MapCloud {
    static CLOUD: OnceLock<MapCloud> = OnceLock::new();
    CLOUD.get_or_init(|| map().render(None).unwrap())
}

/// Thinning and spilling every keyframe of the run, as the back end does one at a time.
#[divan::bench(sample_count = 5)]
fn add_keyframes(b: Bencher) {
    let points: usize = scans().iter().map(Vec::len).sum();
    b.counter(ItemsCount::new(points)).bench(build_map);
}

#[divan::bench(sample_count = 5)]
fn render(b: Bencher) {
    let map = map();
    b.counter(ItemsCount::new(cloud().len()))
        .bench(|| map.render(None).unwrap());
}

#[divan::bench(sample_count = 5)]
fn write_ply(b: Bencher) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.ply");
    b.counter(ItemsCount::new(cloud().len()))
        .bench(|| ply::write(&path, cloud()).unwrap());
}

#[divan::bench(sample_count = 5)]
fn write_laz(b: Bencher) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.laz");
    b.counter(ItemsCount::new(cloud().len()))
        .bench(|| las::write(&path, cloud()).unwrap());
}

#[divan::bench(sample_count = 5)]
fn quality(b: Bencher) {
    let params = MapQualityParams::default();
    b.counter(ItemsCount::new(cloud().len()))
        .bench(|| map_quality(&cloud().positions, &params).unwrap());
}
