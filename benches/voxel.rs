//! Voxel downsampling (`spatial::voxel_downsample`, the closest-to-centroid point per voxel) on
//! inputs shaped like the pipeline's: a spinning scan in ring order (15 000 / 28 000 / 51 000
//! points, the merge's and the keyframe clouds' sizes), the local map's union of 30 keyframe
//! clouds each already in voxel order (150 000 points), points in random order (a solid-state
//! sweep's, 51 000) and a large map (1 000 000, as map quality groups the written map). The
//! grouping sort (`spatial::VoxelOrder`) is most of the time.
//! Run: `cargo bench --bench voxel` (numbers in docs/benchmarks.md, seventeenth session).
#![allow(clippy::unwrap_used, clippy::expect_used)] // benches may unwrap

use divan::Bencher;
use divan::counter::ItemsCount;
use mmslam::spatial::voxel_downsample;
use nalgebra::Vector3;

fn main() {
    divan::main();
}

/// A 16-ring scan of the walls of a 30 x 20 x 5 m room, `n` points in ring order.
fn ring_scan(n: usize) -> Vec<Vector3<f64>> {
    let rings = 16;
    let per = n / rings;
    let mut pts = Vec::with_capacity(n);
    for r in 0..rings {
        let elevation = -0.26 + 0.52 * r as f64 / rings as f64;
        for k in 0..per {
            let az = std::f64::consts::TAU * k as f64 / per as f64;
            let (dx, dy) = (az.cos(), az.sin());
            let t = (15.0 / dx.abs().max(1e-9)).min(10.0 / dy.abs().max(1e-9));
            pts.push(Vector3::new(t * dx, t * dy, t * elevation.tan()));
        }
    }
    pts
}

/// `n` points uniform in a 40 x 30 x 5 m box, in random order.
fn random_cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut s = seed;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| Vector3::new(40.0 * u(), 30.0 * u(), 5.0 * u()))
        .collect()
}

/// 30 clouds of 5 000 points, each downsampled at `leaf_m` first (so in voxel order, as the
/// local map's keyframe clouds are), concatenated.
fn keyframe_union(leaf_m: f64) -> Vec<Vector3<f64>> {
    (0..30)
        .flat_map(|k| {
            let cloud = random_cloud(5_000 * 3, 100 + k);
            let mut down = voxel_downsample(&cloud, leaf_m / 4.0, |p| *p);
            down.truncate(5_000);
            down
        })
        .collect()
}

#[divan::bench(args = [15_000, 28_000, 51_000])]
fn ring_order(bencher: Bencher, n: usize) {
    let pts = ring_scan(n);
    bencher
        .counter(ItemsCount::new(pts.len()))
        .bench(|| voxel_downsample(divan::black_box(&pts), 0.05, |p| *p).len());
}

#[divan::bench]
fn local_map_union(bencher: Bencher) {
    let pts = keyframe_union(0.4);
    bencher
        .counter(ItemsCount::new(pts.len()))
        .bench(|| voxel_downsample(divan::black_box(&pts), 0.4, |p| *p).len());
}

#[divan::bench(args = [51_000, 1_000_000])]
fn random_order(bencher: Bencher, n: usize) {
    let pts = random_cloud(n, 7);
    bencher
        .counter(ItemsCount::new(pts.len()))
        .bench(|| voxel_downsample(divan::black_box(&pts), 0.05, |p| *p).len());
}
