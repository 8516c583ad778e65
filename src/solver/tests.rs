//! Solver tests: every factor's Jacobians vs central differences (one list), LM on a pose
//! graph, robust kernels, marginalization vs the full problem, determinism.

use super::factors::imu::ImuKeys;
use super::factors::*;
use super::*;
use crate::calib::ImuNoise;
use crate::geom::Pose;
use crate::geom::lie::{exp_so3, log_so3};
use crate::imu::tests::TestRng;
use crate::imu::{
    Accel, Bias, Gyro, ImuMeasurement, ImuState, ImuTrack, PreintParams, Preintegration,
    gravity_world,
};
use crate::time::Stamp;
use nalgebra::{DMatrix, DVector, Translation3, UnitQuaternion, Vector3};

fn noise() -> ImuNoise {
    ImuNoise {
        gyro_noise_density: 2e-3,
        accel_noise_density: 2e-2,
        gyro_random_walk: 1e-4,
        accel_random_walk: 1e-3,
    }
}

fn pose(r: [f64; 3], t: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        exp_so3(&Vector3::from(r)),
    )
}

fn wavy_meas(dur_s: f64) -> Vec<ImuMeasurement> {
    (0..=(dur_s * 200.0) as usize + 1)
        .map(|k| {
            let t = k as f64 / 200.0;
            ImuMeasurement {
                t: Stamp::from_secs_f64(t),
                gyro: Gyro(Vector3::new(0.3 * (2.0 * t).sin(), -0.2, 0.6 + 0.1 * t)),
                accel: Accel(Vector3::new(0.5 * (3.0 * t).cos(), 0.2, 9.7)),
            }
        })
        .collect()
}

/// Every factor type with values where its Jacobians are non-trivial.
fn all_factors() -> Vec<(Box<dyn Factor>, Vec<Value>)> {
    let (a, b, c, d, e) = (VarId(1), VarId(2), VarId(3), VarId(4), VarId(5));
    let ta = pose([0.3, -0.2, 0.5], [1.0, 2.0, -0.5]);
    let tb = pose([-0.1, 0.4, 1.2], [1.5, 1.2, 0.3]);
    let b0 = Bias {
        gyro: Vector3::new(0.01, -0.02, 0.015),
        accel: Vector3::new(0.1, -0.05, 0.2),
    };
    let b1 = Bias {
        gyro: Vector3::new(0.015, -0.01, 0.01),
        accel: Vector3::new(0.05, 0.0, 0.1),
    };
    let pre = Preintegration::from_measurements(
        &wavy_meas(1.0),
        Stamp(0),
        Stamp(800_000_000),
        b0,
        noise(),
    )
    .unwrap();
    let keys = ImuKeys {
        pose_i: a,
        vel_i: b,
        bias_i: c,
        pose_j: d,
        vel_j: e,
    };
    let imu_g = ImuFactor::with_gravity(keys, pre.clone(), VarId(6)).unwrap();
    let imu = ImuFactor::new(keys, pre, gravity_world(9.81)).unwrap();
    let (v0, v1) = (Vector3::new(0.5, -0.3, 0.1), Vector3::new(0.8, 0.2, -0.4));
    let info6 = DMatrix::from_fn(6, 6, |r, c| {
        if r == c {
            10.0 + r as f64
        } else if r > c {
            0.5
        } else {
            0.0
        }
    });
    let marg = MarginalPriorFactor::new(
        vec![a, b],
        vec![Value::Pose(tb), Value::Vec3(v1)],
        DMatrix::from_fn(7, 9, |r, c| ((r * 9 + c) as f64 * 0.37).sin()),
        DVector::from_fn(7, |r, _| r as f64 * 0.1),
    )
    .unwrap();
    let imu_values = vec![
        Value::Pose(ta),
        Value::Vec3(v0),
        Value::Bias(b1),
        Value::Pose(tb),
        Value::Vec3(v1),
    ];
    // A gravity vector off the axis and off the nominal magnitude, so every Jacobian term acts.
    let gravity = Value::Vec3(Vector3::new(0.3, -0.2, -9.7));
    let mut imu_g_values = imu_values.clone();
    imu_g_values.push(gravity);
    vec![
        (Box::new(imu_g), imu_g_values),
        (
            Box::new(GravityMagnitudeFactor::new(a, 9.81, 0.01).unwrap()),
            vec![gravity],
        ),
        (Box::new(imu), imu_values),
        (
            Box::new(BiasRandomWalkFactor::new(a, b, &noise(), 0.5).unwrap()),
            vec![Value::Bias(b0), Value::Bias(b1)],
        ),
        (
            Box::new(PriorFactor::pose(a, tb, 0.01, 0.05).unwrap()),
            vec![Value::Pose(ta)],
        ),
        (
            Box::new(PriorFactor::vec3(a, v1, 0.1).unwrap()),
            vec![Value::Vec3(v0)],
        ),
        (
            Box::new(PriorFactor::bias(a, b0, 0.01, 0.1).unwrap()),
            vec![Value::Bias(b1)],
        ),
        (
            Box::new(
                BetweenFactor::new(a, b, pose([0.1, 0.2, -0.3], [0.3, -0.1, 0.7]), info6).unwrap(),
            ),
            vec![Value::Pose(ta), Value::Pose(tb)],
        ),
        (
            Box::new(
                PointToPlaneFactor::new(
                    a,
                    Vector3::new(2.0, -1.0, 0.5),
                    Vector3::new(0.2, 0.3, 0.9),
                    -1.5,
                    20.0,
                )
                .unwrap(),
            ),
            vec![Value::Pose(ta)],
        ),
        (
            Box::new(
                PointToLineFactor::new(
                    a,
                    Vector3::new(2.0, -1.0, 0.5),
                    Vector3::new(1.0, 0.0, 0.0),
                    Vector3::new(1.2, 0.5, 0.3),
                    20.0,
                )
                .unwrap(),
            ),
            vec![Value::Pose(ta)],
        ),
        (Box::new(marg), vec![Value::Pose(ta), Value::Vec3(v0)]),
    ]
}

#[test]
fn every_factor_jacobian_matches_central_differences() {
    let factors = all_factors();
    assert_eq!(factors.len(), 11);
    for (f, values) in &factors {
        let err = numeric::check_jacobians(f.as_ref(), values, 1e-6).unwrap();
        assert!(err < 1e-6, "{}: Jacobian error {err:e}", f.name());
        let refs: Vec<&Value> = values.iter().collect();
        let lin = f.linearize(&refs).unwrap();
        assert_eq!(lin.residual.len(), f.dim(), "{}", f.name());
        assert!(
            lin.residual.norm() > 1e-3,
            "{}: degenerate test point",
            f.name()
        );
    }
}

fn truth_ring(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            pose(
                [0.0, 0.1 * a.sin(), a],
                [5.0 * a.cos(), 5.0 * a.sin(), 0.3 * a.sin()],
            )
        })
        .collect()
}

/// A ring pose graph: odometry edges, loop edges every 5 poses, prior on pose 0; the initial
/// guess is noisy dead reckoning.
fn ring_problem(n: usize, meas_noise: f64, outlier: bool) -> (Problem, Vec<Pose>) {
    let truth = truth_ring(n);
    let mut rng = TestRng::new(5);
    let info = DMatrix::identity(6, 6) * 100.0;
    let mut p = Problem::new();
    let mut guess = truth[0];
    for (k, t) in truth.iter().enumerate() {
        p.add_variable(
            VarId(k as u64),
            Value::Pose(if k == 0 { *t } else { guess }),
        );
        if k + 1 < n {
            let rel = t.inverse() * truth[k + 1];
            guess *= rel * pose([0.02, -0.01, 0.03], [0.05, 0.02, -0.03]);
        }
    }
    let mut edges: Vec<(usize, usize)> = (0..n).map(|k| (k, (k + 1) % n)).collect();
    edges.extend((0..n).step_by(5).map(|k| (k, (k + 7) % n)));
    for &(i, j) in &edges {
        let noisy = truth[i].inverse()
            * truth[j]
            * pose(rng.vec3(meas_noise).into(), rng.vec3(meas_noise).into());
        let f = BetweenFactor::new(VarId(i as u64), VarId(j as u64), noisy, info.clone()).unwrap();
        p.add_factor(Box::new(f), outlier.then_some(Loss::Cauchy { scale: 1.0 }))
            .unwrap();
    }
    if outlier {
        let bad = BetweenFactor::new(
            VarId(2),
            VarId(12),
            pose([1.0, 0.0, 0.5], [3.0, -2.0, 1.0]),
            info.clone(),
        )
        .unwrap();
        p.add_factor(Box::new(bad), Some(Loss::Cauchy { scale: 1.0 }))
            .unwrap();
    }
    p.add_factor(
        Box::new(PriorFactor::pose(VarId(0), truth[0], 1e-3, 1e-3).unwrap()),
        None,
    )
    .unwrap();
    (p, truth)
}

fn max_error(p: &Problem, truth: &[Pose]) -> f64 {
    truth
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let e = p
                .value(VarId(k as u64))
                .and_then(|v| v.as_pose())
                .map(|x| x.inverse() * t)
                .unwrap();
            e.translation.vector.norm().max(e.rotation.angle())
        })
        .fold(0.0, f64::max)
}

#[test]
fn lm_recovers_noise_free_pose_graph_exactly() {
    let (mut p, truth) = ring_problem(30, 0.0, false);
    let before = max_error(&p, &truth);
    let rep = p.solve(&LmParams::default()).unwrap();
    let after = max_error(&p, &truth);
    assert!(before > 0.5, "initial error {before}");
    assert!(rep.converged && rep.final_cost < 1e-16, "{rep:?}");
    assert!(after < 1e-8, "final error {after}");
    assert!(rep.iterations < 20);
}

#[test]
fn dense_and_sparse_solvers_agree() {
    let solve = |kind| {
        let (mut p, truth) = ring_problem(30, 0.01, false);
        let params = LmParams {
            linear_solver: kind,
            ..LmParams::default()
        };
        let before = max_error(&p, &truth);
        let rep = p.solve(&params).unwrap();
        assert!(max_error(&p, &truth) < before / 5.0);
        (rep, max_error(&p, &truth), p)
    };
    let (rd, ed, pd) = solve(LinearSolver::Dense);
    let (rs, es, ps) = solve(LinearSolver::Sparse);
    assert!(rd.converged && rs.converged, "{rd:?} {rs:?}");
    assert!((rd.final_cost - rs.final_cost).abs() <= 1e-9 * rd.final_cost);
    assert!(ed < 0.2 && (ed - es).abs() < 1e-8, "dense {ed} sparse {es}");
    let a = pd
        .value(VarId(17))
        .and_then(|v| v.as_pose())
        .copied()
        .unwrap();
    let b = ps
        .value(VarId(17))
        .and_then(|v| v.as_pose())
        .copied()
        .unwrap();
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
}

#[test]
fn cauchy_kernel_rejects_an_outlier_edge() {
    let (mut p, truth) = ring_problem(30, 0.002, true);
    p.solve(&LmParams::default()).unwrap();
    let robust = max_error(&p, &truth);
    // Same graph and outlier without a kernel: the outlier drags the ring.
    let (mut q, _) = ring_problem(30, 0.002, false);
    let bad = BetweenFactor::new(
        VarId(2),
        VarId(12),
        pose([1.0, 0.0, 0.5], [3.0, -2.0, 1.0]),
        DMatrix::identity(6, 6) * 100.0,
    )
    .unwrap();
    q.add_factor(Box::new(bad), None).unwrap();
    q.solve(&LmParams::default()).unwrap();
    let non_robust = max_error(&q, &truth);
    assert!(robust < 0.03, "robust error {robust}");
    assert!(
        non_robust > 5.0 * robust,
        "non-robust {non_robust} vs robust {robust}"
    );
}

/// A small visual-inertial-like window: states k = 0..n at 0.4 s with pose, velocity, bias;
/// IMU and bias factors between them, noisy point-to-plane factors on each pose, priors on
/// state 0. Returns the problem (initialized off the truth) and the true states.
fn imu_window(n: usize, seed: u64) -> (Problem, Vec<ImuState>) {
    let dt_ns = 400_000_000i64;
    let meas = wavy_meas(n as f64 * 0.4 + 0.1);
    let g = gravity_world(9.81);
    let s0 = ImuState {
        world_from_body: pose([0.1, -0.05, 0.3], [0.0, 0.0, 1.0]),
        v_world: Vector3::new(1.0, 0.0, 0.0),
        bias: Bias::zero(),
    };
    let track = ImuTrack::new(&meas, Stamp(0), Stamp(dt_ns * n as i64), &s0, g).unwrap();
    let truth: Vec<ImuState> = (0..=n)
        .map(|k| track.state_at(Stamp(dt_ns * k as i64)))
        .collect();
    let mut rng = TestRng::new(seed);
    let mut p = Problem::new();
    let id = |k: usize, slot: u64| VarId(k as u64 * 10 + slot);
    for (k, s) in truth.iter().enumerate() {
        let off = pose(rng.vec3(0.02).into(), rng.vec3(0.1).into());
        p.add_variable(id(k, 0), Value::Pose(s.world_from_body * off));
        p.add_variable(id(k, 1), Value::Vec3(s.v_world + rng.vec3(0.1)));
        p.add_variable(id(k, 2), Value::Bias(Bias::zero()));
        add_planes(&mut p, id(k, 0), &s.world_from_body, &mut rng);
    }
    for k in 0..n {
        let (a, b) = (Stamp(dt_ns * k as i64), Stamp(dt_ns * (k as i64 + 1)));
        let pre = Preintegration::from_measurements(&meas, a, b, Bias::zero(), noise()).unwrap();
        let keys = ImuKeys {
            pose_i: id(k, 0),
            vel_i: id(k, 1),
            bias_i: id(k, 2),
            pose_j: id(k + 1, 0),
            vel_j: id(k + 1, 1),
        };
        p.add_factor(Box::new(ImuFactor::new(keys, pre, g).unwrap()), None)
            .unwrap();
        p.add_factor(
            Box::new(BiasRandomWalkFactor::new(id(k, 2), id(k + 1, 2), &noise(), 0.4).unwrap()),
            None,
        )
        .unwrap();
    }
    let t0 = &truth[0];
    p.add_factor(
        Box::new(PriorFactor::pose(id(0, 0), t0.world_from_body, 0.01, 0.01).unwrap()),
        None,
    )
    .unwrap();
    p.add_factor(
        Box::new(PriorFactor::vec3(id(0, 1), t0.v_world, 0.05).unwrap()),
        None,
    )
    .unwrap();
    p.add_factor(
        Box::new(PriorFactor::bias(id(0, 2), Bias::zero(), 0.01, 0.05).unwrap()),
        None,
    )
    .unwrap();
    (p, truth)
}

/// Points on three orthogonal world planes seen from the body, 2 cm noise, Huber kernel.
fn add_planes(p: &mut Problem, key: VarId, wfb: &Pose, rng: &mut TestRng) {
    let planes = [
        (Vector3::z(), 0.0),
        (Vector3::x(), -6.0),
        (Vector3::y(), 4.0),
    ];
    for (n, d) in planes {
        for k in 0..4 {
            let u = n.cross(&Vector3::new(0.3, 0.5, 0.7)).normalize();
            let v = n.cross(&u);
            let on_plane =
                -d * n + u * (k as f64 - 1.5) * 2.0 + v * ((k * 7 % 4) as f64 - 1.5) * 1.5;
            let pb = wfb.inverse() * nalgebra::Point3::from(on_plane + n * rng.normal() * 0.02);
            let f = PointToPlaneFactor::new(key, pb.coords, n, d, 1.0 / 0.02).unwrap();
            p.add_factor(Box::new(f), Some(Loss::Huber { delta: 3.0 }))
                .unwrap();
        }
    }
}

#[test]
fn imu_window_converges_near_truth() {
    let (mut p, truth) = imu_window(4, 9);
    let rep = p.solve(&LmParams::default()).unwrap();
    assert!(rep.converged, "{rep:?}");
    for (k, s) in truth.iter().enumerate() {
        let x = p
            .value(VarId(k as u64 * 10))
            .and_then(|v| v.as_pose())
            .copied()
            .unwrap();
        let e = x.inverse() * s.world_from_body;
        assert!(
            e.translation.vector.norm() < 0.02 && e.rotation.angle() < 0.005,
            "state {k}: {e:?}"
        );
        let v = p
            .value(VarId(k as u64 * 10 + 1))
            .and_then(|v| v.as_vec3())
            .copied()
            .unwrap();
        assert!((v - s.v_world).norm() < 0.05, "velocity {k}");
    }
}

/// Tangent-space covariance of the listed variables from the problem's information.
fn covariance_of(p: &Problem, ids: &[VarId]) -> DMatrix<f64> {
    let (layout, h) = p.information().unwrap();
    let cov = h.try_inverse().unwrap();
    let idx: Vec<usize> = ids
        .iter()
        .flat_map(|id| {
            let (o, d) = layout.find(*id).unwrap();
            o..o + d
        })
        .collect();
    DMatrix::from_fn(idx.len(), idx.len(), |r, c| cov[(idx[r], idx[c])])
}

#[test]
fn marginalization_matches_the_full_problem() {
    let (mut full, _) = imu_window(4, 21);
    full.solve(&LmParams {
        function_tolerance: 1e-14,
        ..LmParams::default()
    })
    .unwrap();
    let kept: Vec<VarId> = full
        .values()
        .keys()
        .copied()
        .filter(|id| id.0 >= 10)
        .collect();
    let cov_full = covariance_of(&full, &kept);
    let optimum: Vec<Value> = kept.iter().map(|id| *full.value(*id).unwrap()).collect();

    let (mut window, _) = imu_window(4, 21);
    for (id, v) in full.values() {
        window.add_variable(*id, *v);
    }
    let drop = [VarId(0), VarId(1), VarId(2)];
    let m = marginalize_out(&mut window, &drop, &MarginalParams::default()).unwrap();
    assert_eq!((m.dropped_dim, m.kept_dim, m.rank), (15, 15, 15));
    let cov_red = covariance_of(&window, &kept);
    let rel = (&cov_red - &cov_full).amax() / cov_full.amax();
    assert!(rel < 1e-6, "marginal covariance differs by {rel:e}");

    // A second marginalization folds the first prior in.
    let (mut twice, _) = imu_window(4, 21);
    for (id, v) in full.values() {
        twice.add_variable(*id, *v);
    }
    marginalize_out(&mut twice, &drop, &MarginalParams::default()).unwrap();
    let later: Vec<VarId> = kept.iter().copied().filter(|id| id.0 >= 20).collect();
    let m2 = marginalize_out(
        &mut twice,
        &[VarId(10), VarId(11), VarId(12)],
        &MarginalParams::default(),
    )
    .unwrap();
    assert_eq!(m2.rank, 15);
    let rel2 = (covariance_of(&twice, &later) - covariance_of(&full, &later)).amax()
        / covariance_of(&full, &later).amax();
    assert!(
        rel2 < 1e-6,
        "second marginal covariance differs by {rel2:e}"
    );

    // Move away from the optimum and re-solve: the reduced problem returns to it.
    for (k, id) in kept.iter().enumerate() {
        let d: Vec<f64> = (0..optimum[k].dim())
            .map(|i| 0.01 * ((k + i) as f64).sin())
            .collect();
        window.add_variable(*id, optimum[k].retract(&d));
    }
    window
        .solve(&LmParams {
            function_tolerance: 1e-14,
            ..LmParams::default()
        })
        .unwrap();
    for (k, id) in kept.iter().enumerate() {
        let e = window.value(*id).unwrap().local(&optimum[k]).amax();
        assert!(e < 1e-6, "variable {id:?} off the full optimum by {e:e}");
    }
}

#[test]
fn empty_problem_reports_nothing_to_do() {
    let mut p = Problem::new();
    p.add_variable(VarId(0), Value::Vec3(Vector3::zeros()));
    assert_eq!(
        p.solve(&LmParams::default()).unwrap().termination,
        Termination::NothingToDo
    );
    let wrong = PriorFactor::pose(VarId(0), Pose::identity(), 0.1, 0.1).unwrap();
    assert!(p.add_factor(Box::new(wrong), None).is_err());
}

fn bits(p: &Problem) -> Vec<u64> {
    let mut out = Vec::new();
    for v in p.values().values() {
        match v {
            Value::Pose(x) => out.extend(
                x.translation
                    .vector
                    .iter()
                    .chain(x.rotation.coords.iter())
                    .map(|f| f.to_bits()),
            ),
            Value::Vec3(x) => out.extend(x.iter().map(|f| f.to_bits())),
            Value::Bias(b) => out.extend(b.to_vector().iter().map(|f| f.to_bits())),
        }
    }
    out
}

#[test]
fn solving_is_bit_identical_across_runs_and_thread_counts() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut p, _) = imu_window(5, 33);
            let rep = p.solve(&LmParams::default()).unwrap();
            let drop = [VarId(0), VarId(1), VarId(2)];
            marginalize_out(&mut p, &drop, &MarginalParams::default()).unwrap();
            p.solve(&LmParams::default()).unwrap();
            (rep.final_cost.to_bits(), bits(&p))
        })
    };
    let a = run(1);
    assert_eq!(a, run(1));
    assert_eq!(a, run(2));
    assert_eq!(a, run(4));
}

#[test]
fn rotation_local_roundtrip() {
    let x0 = Value::Pose(pose([0.2, 0.1, -0.3], [1.0, 2.0, 3.0]));
    let d = [0.1, -0.2, 0.3, 0.5, 0.6, -0.7];
    let x = x0.retract(&d);
    let back = x.local(&x0);
    assert!((back - DVector::from_row_slice(&d)).amax() < 1e-12);
    let q: UnitQuaternion<f64> = exp_so3(&Vector3::new(0.1, 0.0, 0.0));
    assert!((log_so3(&q).x - 0.1).abs() < 1e-15);
}

#[test]
fn constant_variables_do_not_move() {
    let (mut p, truth) = ring_problem(12, 0.0, false);
    let start = *p.value(VarId(3)).unwrap();
    p.set_constant(VarId(3), true);
    let rep = p.solve(&LmParams::default()).unwrap();
    assert!(rep.converged);
    assert_eq!(*p.value(VarId(3)).unwrap(), start);
    assert_eq!(p.layout().dim, 11 * 6);
    // The fixed (wrong) pose makes the rest compromise: cost cannot reach zero.
    assert!(rep.final_cost > 1.0 && max_error(&p, &truth) > 0.01);
}

/// One window slot of the sliding-window test.
struct Slot {
    t: Stamp,
    state: ImuState,
    planes: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
}

/// A hand-held-like motion inside a room: positions and orientations as smooth functions.
fn room_motion(t: f64) -> Pose {
    let p = [
        2.0 * (0.5 * t).sin(),
        1.5 * (0.3 * t).sin() - 1.0,
        1.0 + 0.2 * (0.9 * t).sin(),
    ];
    pose([0.1 * t.sin(), 0.15 * (0.7 * t).cos(), 0.6 * t], p)
}

/// Ideal body-frame gyro and specific force of `room_motion` by central differences.
fn room_imu(t: f64, g: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let h = 1e-4;
    let (a, b, c) = (room_motion(t - h), room_motion(t), room_motion(t + h));
    let w = log_so3(&(a.rotation.inverse() * c.rotation)) / (2.0 * h);
    let acc = (a.translation.vector - 2.0 * b.translation.vector + c.translation.vector) / (h * h);
    (w, b.rotation.inverse() * (acc - g))
}

/// Biased, noisy 200 Hz measurements of `room_motion`.
fn biased_run(dur_s: f64, bias: &Bias, seed: u64) -> Vec<ImuMeasurement> {
    let g = gravity_world(9.81);
    let mut rng = TestRng::new(seed);
    let (sg, sa) = (
        noise().gyro_noise_density * 200f64.sqrt(),
        noise().accel_noise_density * 200f64.sqrt(),
    );
    (0..=(dur_s * 200.0) as usize)
        .map(|k| {
            let t = k as f64 / 200.0;
            let (w, f) = room_imu(t, &g);
            ImuMeasurement {
                t: Stamp::from_secs_f64(t),
                gyro: Gyro(w + bias.gyro + rng.vec3(sg)),
                accel: Accel(f + bias.accel + rng.vec3(sa)),
            }
        })
        .collect()
}

/// The true state of `room_motion` at `t`.
fn room_state(t: Stamp) -> ImuState {
    let s = t.as_secs_f64();
    let h = 1e-5;
    let v =
        (room_motion(s + h).translation.vector - room_motion(s - h).translation.vector) / (2.0 * h);
    ImuState {
        world_from_body: room_motion(s),
        v_world: v,
        bias: Bias::zero(),
    }
}

fn plane_obs(truth: &Pose, rng: &mut TestRng) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    let planes = [
        (Vector3::z(), 0.0),
        (Vector3::x(), -6.0),
        (Vector3::y(), 4.0),
        (Vector3::new(1.0, 1.0, 0.0).normalize(), -8.0),
    ];
    let mut out = Vec::new();
    for (n, d) in planes {
        let u = n.cross(&Vector3::new(0.3, 0.5, 0.7)).normalize();
        let v = n.cross(&u);
        for k in 0..6 {
            let w = -d * n + u * (k as f64 - 2.5) * 1.5 + v * ((k * 5 % 6) as f64 - 2.5);
            let pb = truth.inverse() * nalgebra::Point3::from(w + n * rng.normal() * 0.02);
            out.push((pb.coords, n, d));
        }
    }
    out
}

/// Builds the window problem: state k has ids 10k..10k+2.
fn window_problem(
    slots: &[Slot],
    preints: &[Preintegration],
    prior: Option<&MarginalPriorFactor>,
    base: u64,
) -> Problem {
    let id = |k: usize, s: u64| VarId((base + k as u64) * 10 + s);
    let mut p = Problem::new();
    for (k, sl) in slots.iter().enumerate() {
        p.add_variable(id(k, 0), Value::Pose(sl.state.world_from_body));
        p.add_variable(id(k, 1), Value::Vec3(sl.state.v_world));
        p.add_variable(id(k, 2), Value::Bias(sl.state.bias));
        for (pb, n, d) in &sl.planes {
            let f = PointToPlaneFactor::new(id(k, 0), *pb, *n, *d, 1.0 / 0.02).unwrap();
            p.add_factor(Box::new(f), Some(Loss::Huber { delta: 3.0 }))
                .unwrap();
        }
    }
    for (k, pre) in preints.iter().enumerate() {
        let keys = ImuKeys {
            pose_i: id(k, 0),
            vel_i: id(k, 1),
            bias_i: id(k, 2),
            pose_j: id(k + 1, 0),
            vel_j: id(k + 1, 1),
        };
        p.add_factor(
            Box::new(ImuFactor::new(keys, pre.clone(), gravity_world(9.81)).unwrap()),
            None,
        )
        .unwrap();
        let rw = BiasRandomWalkFactor::new(id(k, 2), id(k + 1, 2), &noise(), pre.dt_s()).unwrap();
        p.add_factor(Box::new(rw), None).unwrap();
    }
    match prior {
        Some(pr) => {
            p.add_factor(Box::new(pr.clone()), None).unwrap();
        }
        None => {
            let s = &slots[0].state;
            p.add_factor(
                Box::new(PriorFactor::pose(id(0, 0), s.world_from_body, 1e-3, 1e-3).unwrap()),
                None,
            )
            .unwrap();
            p.add_factor(
                Box::new(PriorFactor::vec3(id(0, 1), s.v_world, 0.1).unwrap()),
                None,
            )
            .unwrap();
            p.add_factor(
                Box::new(PriorFactor::bias(id(0, 2), Bias::zero(), 0.05, 0.2).unwrap()),
                None,
            )
            .unwrap();
        }
    }
    p
}

fn read_back(p: &Problem, slots: &mut [Slot], base: u64) {
    for (k, sl) in slots.iter_mut().enumerate() {
        let id = |s: u64| VarId((base + k as u64) * 10 + s);
        sl.state.world_from_body = *p.value(id(0)).and_then(|v| v.as_pose()).unwrap();
        sl.state.v_world = *p.value(id(1)).and_then(|v| v.as_vec3()).unwrap();
        sl.state.bias = *p.value(id(2)).and_then(|v| v.as_bias()).unwrap();
    }
}

/// The estimator pattern the sliding window will use: add a state predicted by the IMU,
/// rebuild and solve the window, re-integrate when the bias moved far, marginalize the oldest.
#[test]
fn sliding_window_with_marginalization_tracks_truth_and_biases() {
    let true_bias = Bias {
        gyro: Vector3::new(0.02, -0.015, 0.01),
        accel: Vector3::new(0.1, -0.08, 0.05),
    };
    let meas = biased_run(8.2, &true_bias, 77);
    let g = gravity_world(9.81);
    let mut rng = TestRng::new(78);
    let step = 200_000_000i64;
    let first = room_state(Stamp(0));
    let mut slots = vec![Slot {
        t: Stamp(0),
        state: first,
        planes: plane_obs(&first.world_from_body, &mut rng),
    }];
    let mut preints: Vec<Preintegration> = Vec::new();
    let mut prior: Option<MarginalPriorFactor> = None;
    let (mut base, width) = (0u64, 5usize);
    let mut worst_pos: f64 = 0.0;
    for k in 1..=40 {
        let t = Stamp(step * k);
        let last = slots.last().unwrap();
        let pre =
            Preintegration::from_measurements(&meas, last.t, t, last.state.bias, noise()).unwrap();
        let guess = pre.predict(&last.state, &g);
        let truth = room_state(t);
        slots.push(Slot {
            t,
            state: guess,
            planes: plane_obs(&truth.world_from_body, &mut rng),
        });
        preints.push(pre);
        let mut p = window_problem(&slots, &preints, prior.as_ref(), base);
        assert!(p.solve(&LmParams::default()).unwrap().converged);
        read_back(&p, &mut slots, base);
        for (pre, sl) in preints.iter_mut().zip(&slots) {
            if pre.needs_repropagation(&sl.state.bias, &PreintParams::default()) {
                pre.repropagate(sl.state.bias);
            }
        }
        let newest = slots.last().unwrap().state;
        if k > 10 {
            worst_pos = worst_pos.max((newest.position() - truth.position()).norm());
        }
        if slots.len() > width {
            let p = window_problem(&slots, &preints, prior.as_ref(), base);
            let drop = [VarId(base * 10), VarId(base * 10 + 1), VarId(base * 10 + 2)];
            prior = marginalize(&p, &drop, &MarginalParams::default())
                .unwrap()
                .prior;
            slots.remove(0);
            preints.remove(0);
            base += 1;
        }
    }
    let est = slots.last().unwrap().state.bias;
    let (eg, ea) = (
        (est.gyro - true_bias.gyro).norm(),
        (est.accel - true_bias.accel).norm(),
    );
    eprintln!(
        "sliding window: worst position error {worst_pos:.4} m, gyro bias error {eg:.5} rad/s, accel bias error {ea:.4} m/s^2"
    );
    assert!(worst_pos < 0.02, "position error {worst_pos}");
    assert!(eg < 2e-3, "gyro bias error {eg}");
    assert!(ea < 0.05, "accel bias error {ea}");
}
