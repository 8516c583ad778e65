//! Registration and calibration benchmarks (divan).
//!
//! - `gicp_velodyne_pair`: our GICP on the real Velodyne pair (`registration_pairs/small_gicp`,
//!   69k + 70k points), single stage 0.25 m (the small_gicp comparison setting) and the default
//!   coarse-to-fine schedule; skipped when `shared/realdata` is absent.
//! - `calibrate_60s`: `calib::estimate::calibrate` on a 60 s synthetic two-LiDAR recording
//!   (the "under 10 s" budget; bag decoding not included).
//!
//! `cargo bench --bench registration` (set `DIVAN_THREADS`/`RAYON_NUM_THREADS` as needed).
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use mmslam::calib::estimate::{CalibParams, calibrate};
use mmslam::geom::Pose;
use mmslam::io::pointfile::read_xyz;
use mmslam::registration::gicp::{self, GicpParams, Stage};

fn main() {
    divan::main();
}

type Cloud = Vec<nalgebra::Vector3<f64>>;

fn pair() -> Option<(Cloud, Cloud)> {
    let dir = common::realdata_file("registration_pairs/small_gicp")?;
    Some((
        read_xyz(&dir.join("target.ply")).ok()?,
        read_xyz(&dir.join("source.ply")).ok()?,
    ))
}

#[divan::bench(args = ["single_0.25", "coarse_to_fine"], sample_count = 10)]
fn gicp_velodyne_pair(bencher: divan::Bencher, schedule: &str) {
    let Some((target, source)) = pair() else {
        return;
    };
    let mut params = GicpParams::default();
    if schedule == "single_0.25" {
        params.stages = vec![Stage {
            voxel_size_m: 0.25,
            max_correspondence_distance_m: 1.0,
        }];
    }
    bencher.bench(|| gicp::align(&target, &source, &Pose::identity(), &params));
}

#[divan::bench(sample_count = 3)]
fn calibrate_60s(bencher: divan::Bencher) {
    let rec = common::synth::record(0.0, 60.0, false);
    let rig = common::synth::rig(Pose::identity());
    let params = CalibParams::default();
    if let Err(e) = calibrate(&rec.scans, &rec.imu, &rig, &params) {
        panic!("calibration of the 60 s recording failed: {e}");
    }
    bencher.bench(|| calibrate(&rec.scans, &rec.imu, &rig, &params));
}
