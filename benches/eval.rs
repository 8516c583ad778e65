//! `mmslam eval` cost on 100,000 poses (target: < 1 s): reading two TUM files, association,
//! SE(3) alignment, APE, RPE (per frame and per 10 m) and end-to-end, as the CLI does.
//! Run: `cargo bench --bench eval`. Results: docs/benchmarks.md, section "Eval".
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use mmslam::eval::{self, DeltaUnit, EvalParams, Trajectory};
use std::path::PathBuf;

const N: usize = 100_000;

fn main() {
    divan::main();
}

/// Writes a 100,000-pose ground truth and a noisy, offset estimate (both TUM) once.
fn files() -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("mmslam-bench-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (gt, est) = (dir.join("gt.tum"), dir.join("est.tum"));
    let mut g = String::new();
    let mut e = String::new();
    for i in 0..N {
        let a = i as f64 * 1e-3;
        let (s, c) = (a / 2.0).sin_cos();
        let t = 1.7e9 + i as f64 * 0.01;
        let (x, y, z) = (50.0 * a.cos(), 50.0 * a.sin(), 0.01 * a);
        g.push_str(&format!("{t:.6} {x} {y} {z} 0 0 {s} {c}\n"));
        let n = 0.01 * (i as f64 * 0.37).sin();
        e.push_str(&format!(
            "{:.6} {} {} {} 0 0 {s} {c}\n",
            t + 0.001,
            x + n + 3.0,
            y - n,
            z
        ));
    }
    std::fs::write(&gt, g).unwrap();
    std::fs::write(&est, e).unwrap();
    (gt, est)
}

fn load() -> (Trajectory, Trajectory) {
    let (gt, est) = files();
    (
        eval::read::read_tum(&gt).unwrap(),
        eval::read::read_tum(&est).unwrap(),
    )
}

#[divan::bench(sample_count = 10)]
fn read_and_evaluate_100k(bencher: divan::Bencher) {
    let (gt, est) = files();
    let params = EvalParams::default();
    bencher.bench(|| {
        let g = eval::read::read_tum(&gt).unwrap();
        let e = eval::read::read_tum(&est).unwrap();
        eval::evaluate(&g, &e, &params).unwrap()
    });
}

#[divan::bench(sample_count = 10, args = ["frames", "10m"])]
fn evaluate_100k(bencher: divan::Bencher, rpe: &str) {
    let (gt, est) = load();
    let params = match rpe {
        "10m" => EvalParams {
            rpe_delta: 10.0,
            rpe_unit: DeltaUnit::M,
            ..EvalParams::default()
        },
        _ => EvalParams::default(),
    };
    bencher.bench(|| eval::evaluate(&gt, &est, &params).unwrap());
}
