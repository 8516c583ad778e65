//! Feature extraction on realistic sweep sizes: VLP-16 (~28k points) and Livox Horizon
//! (~24k points) in a synthetic hall, and the deskew before it. `cargo bench --bench features`.

#[path = "../tests/synthetic_scene/mod.rs"]
mod common;

use mmslam::calib::{LidarKind, SensorId};
use mmslam::features::{FeatureParams, extract_features};

fn at(x: f64, y: f64) -> mmslam::geom::Pose {
    mmslam::geom::Pose::translation(x, y, 0.0)
}

fn main() {
    divan::main();
}

#[divan::bench]
fn vlp16_sweep(bencher: divan::Bencher) {
    let pts = common::vlp16(&common::hall(), &at(1.0, -3.0), 0.03);
    let params = FeatureParams::default();
    bencher.bench(|| {
        extract_features(
            SensorId(1),
            LidarKind::Spinning,
            divan::black_box(&pts),
            &params,
        )
    });
}

#[divan::bench]
fn livox_sweep(bencher: divan::Bencher) {
    let pts = common::livox(&common::hall(), &at(1.0, -3.0), 0.02);
    let params = FeatureParams::default();
    bencher.bench(|| {
        extract_features(
            SensorId(0),
            LidarKind::SolidState,
            divan::black_box(&pts),
            &params,
        )
    });
}

/// Deskew of a VLP-16 sweep (28 800 points over 100 ms) with a 2 ms motion table turning at
/// 1 rad/s and moving at 1 m/s: the front end's step before the features.
#[divan::bench]
fn deskew_vlp16_sweep(bencher: divan::Bencher) {
    use mmslam::deskew::{MotionTable, deskew_points};
    use mmslam::time::Stamp;
    let pts = common::vlp16(&common::hall(), &at(1.0, -3.0), 0.03);
    let end = pts.iter().map(|p| p.t).max().unwrap_or(Stamp(0));
    let start = pts.iter().map(|p| p.t).min().unwrap_or(Stamp(0));
    let start_from_end = mmslam::geom::Pose::from_parts(
        nalgebra::Translation3::new(0.1, 0.0, 0.0),
        nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.0, 0.0, 0.1)),
    );
    let motion = MotionTable::constant_velocity(start, end, &start_from_end, 0.002);
    let body_from_lidar = at(0.05, 0.02);
    bencher
        .with_inputs(|| pts.clone())
        .bench_local_refs(|p| deskew_points(p, &body_from_lidar, &motion));
}
