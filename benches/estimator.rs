//! Estimator core: IMU preintegration of one 0.1 s sweep at 200 Hz, LM on a 1000-pose
//! two-lap pose graph started from drifting dead reckoning (sparse faer LLT), and one
//! Schur-complement marginalization of the oldest state of a 10-state IMU window.
//! Run: `cargo bench --bench estimator`.

// Fixtures are built from constants; a failure there is a bug in the bench itself.
#![allow(clippy::expect_used)]

use divan::Bencher;
use mmslam::calib::ImuNoise;
use mmslam::geom::Pose;
use mmslam::geom::lie::exp_so3;
use mmslam::imu::{Accel, Bias, Gyro, ImuMeasurement, Preintegration, gravity_world};
use mmslam::solver::factors::imu::ImuKeys;
use mmslam::solver::factors::{BetweenFactor, BiasRandomWalkFactor, ImuFactor, PriorFactor};
use mmslam::solver::{LmParams, MarginalParams, Problem, Value, VarId, marginalize};
use mmslam::time::Stamp;
use nalgebra::{DMatrix, Translation3, Vector3};

const POSES: usize = 1000;
const WINDOW: usize = 10;

fn main() {
    eprintln!(
        "params: imu_rate_hz=200 sweep_s=0.1 pose_graph_poses={POSES} window_states={WINDOW}"
    );
    divan::main();
}

fn noise() -> ImuNoise {
    ImuNoise {
        gyro_noise_density: 7.5e-4,
        accel_noise_density: 5.4e-3,
        gyro_random_walk: 6e-5,
        accel_random_walk: 9e-4,
    }
}

fn pose(r: [f64; 3], t: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        exp_so3(&Vector3::from(r)),
    )
}

fn meas(dur_s: f64) -> Vec<ImuMeasurement> {
    (0..=(dur_s * 200.0) as usize + 1)
        .map(|k| {
            let t = k as f64 / 200.0;
            ImuMeasurement {
                t: Stamp::from_secs_f64(t),
                gyro: Gyro(Vector3::new(0.3 * (2.0 * t).sin(), -0.1, 0.5)),
                accel: Accel(Vector3::new(0.5 * (3.0 * t).cos(), 0.2, 9.8)),
            }
        })
        .collect()
}

#[divan::bench]
fn preintegrate_sweep(b: Bencher) {
    let m = meas(0.2);
    b.bench(|| {
        Preintegration::from_measurements(
            &m,
            Stamp(3_000_000),
            Stamp(103_000_000),
            Bias::zero(),
            noise(),
        )
    });
}

fn pose_graph() -> Problem {
    let truth: Vec<Pose> = (0..POSES)
        .map(|k| {
            let a = k as f64 / POSES as f64 * 4.0 * std::f64::consts::PI;
            pose([0.0, 0.0, a], [20.0 * a.cos(), 20.0 * a.sin(), 0.0])
        })
        .collect();
    let mut p = Problem::new();
    let mut guess = truth[0];
    let info = DMatrix::identity(6, 6) * 100.0;
    for k in 0..POSES {
        p.add_variable(VarId(k as u64), Value::Pose(guess));
        if k + 1 < POSES {
            let rel = truth[k].inverse() * truth[k + 1];
            guess *= rel * pose([0.002, -0.001, 0.003], [0.01, 0.0, 0.0]);
        }
    }
    let mut edges: Vec<(usize, usize)> = (0..POSES - 1).map(|k| (k, k + 1)).collect();
    edges.extend((0..POSES / 2).step_by(25).map(|k| (k, k + POSES / 2)));
    for (i, j) in edges {
        let f = BetweenFactor::new(
            VarId(i as u64),
            VarId(j as u64),
            truth[i].inverse() * truth[j],
            info.clone(),
        );
        p.add_factor(Box::new(f.expect("6x6")), None)
            .expect("keys exist");
    }
    let prior = PriorFactor::pose(VarId(0), truth[0], 1e-3, 1e-3).expect("positive sigmas");
    p.add_factor(Box::new(prior), None).expect("keys exist");
    p
}

#[divan::bench(sample_count = 5)]
fn lm_pose_graph_1000(b: Bencher) {
    b.with_inputs(pose_graph)
        .bench_local_values(|mut p| p.solve(&LmParams::default()));
}

fn imu_window() -> Problem {
    let m = meas(WINDOW as f64 * 0.1 + 0.1);
    let g = gravity_world(9.80665);
    let mut p = Problem::new();
    let id = |k: usize, s: u64| VarId(k as u64 * 10 + s);
    for k in 0..WINDOW {
        p.add_variable(
            id(k, 0),
            Value::Pose(pose(
                [0.0, 0.0, 0.05 * k as f64],
                [0.1 * k as f64, 0.0, 0.0],
            )),
        );
        p.add_variable(id(k, 1), Value::Vec3(Vector3::new(1.0, 0.0, 0.0)));
        p.add_variable(id(k, 2), Value::Bias(Bias::zero()));
    }
    for k in 0..WINDOW - 1 {
        let (a, e) = (
            Stamp(100_000_000 * k as i64),
            Stamp(100_000_000 * (k as i64 + 1)),
        );
        let pre =
            Preintegration::from_measurements(&m, a, e, Bias::zero(), noise()).expect("samples");
        let keys = ImuKeys {
            pose_i: id(k, 0),
            vel_i: id(k, 1),
            bias_i: id(k, 2),
            pose_j: id(k + 1, 0),
            vel_j: id(k + 1, 1),
        };
        let f = ImuFactor::new(keys, pre, g).expect("covariance");
        p.add_factor(Box::new(f), None).expect("keys exist");
        let rw = BiasRandomWalkFactor::new(id(k, 2), id(k + 1, 2), &noise(), 0.1).expect("noise");
        p.add_factor(Box::new(rw), None).expect("keys exist");
    }
    let prior = PriorFactor::pose(id(0, 0), Pose::identity(), 0.01, 0.01).expect("positive sigmas");
    p.add_factor(Box::new(prior), None).expect("keys exist");
    p
}

#[divan::bench]
fn marginalize_oldest_of_window(b: Bencher) {
    let p = imu_window();
    let drop = [VarId(0), VarId(1), VarId(2)];
    b.bench(|| marginalize(&p, &drop, &MarginalParams::default()));
}
