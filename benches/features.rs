//! Feature extraction on realistic sweep sizes: VLP-16 (~28k points) and Livox Horizon
//! (~24k points) in a synthetic hall. `cargo bench --bench features`.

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
