//! Tests of preintegration, propagation and initialization against closed forms, numeric
//! differentiation and Monte Carlo.

use super::*;
use crate::calib::{AccelUnit, ImuCalib, ImuNoise};
use crate::decode::ImuSample;
use crate::geom::Pose;
use crate::geom::lie::{exp_so3, log_so3};
use crate::time::Stamp;
use nalgebra::{UnitQuaternion, Vector3};

/// Deterministic Gaussian noise for tests (xorshift64* + Box-Muller).
pub(crate) struct TestRng(u64);

impl TestRng {
    pub(crate) fn new(seed: u64) -> Self {
        TestRng(seed.max(1))
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    pub(crate) fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    pub(crate) fn vec3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

fn noise() -> ImuNoise {
    ImuNoise {
        gyro_noise_density: 1e-3,
        accel_noise_density: 1e-2,
        gyro_random_walk: 1e-5,
        accel_random_walk: 1e-4,
    }
}

const T0: i64 = 1_000_000_000;

/// Samples at `rate_hz` starting 1.7 ms before `T0` (so sweep times fall between samples).
fn sampled(
    rate_hz: f64,
    dur_s: f64,
    f: impl Fn(f64) -> (Vector3<f64>, Vector3<f64>),
) -> Vec<ImuMeasurement> {
    let n = (dur_s * rate_hz) as usize + 3;
    (0..n)
        .map(|k| {
            let t = Stamp(T0 - 1_700_000 + (k as f64 * 1e9 / rate_hz) as i64);
            let (w, a) = f(t.secs_since(Stamp(T0)));
            ImuMeasurement {
                t,
                gyro: Gyro(w),
                accel: Accel(a),
            }
        })
        .collect()
}

fn preint(meas: &[ImuMeasurement], dur_s: f64, bias: Bias) -> Preintegration {
    let end = Stamp(T0).offset_secs(dur_s);
    Preintegration::from_measurements(meas, Stamp(T0), end, bias, noise()).unwrap()
}

#[test]
fn constant_rotation_rate_is_exact() {
    let w = Vector3::new(0.3, -0.5, 1.2);
    let meas = sampled(200.0, 1.0, |_| (w, Vector3::zeros()));
    let p = preint(&meas, 0.8, Bias::zero());
    let err = log_so3(&(exp_so3(&(w * 0.8)).inverse() * p.delta().rotation)).norm();
    assert!(err < 1e-12, "rotation error {err}");
    assert!(p.delta().velocity.norm() < 1e-15 && p.delta().position.norm() < 1e-15);
    assert!((p.dt_s() - 0.8).abs() < 1e-12);
    assert_eq!(p.extrapolated_s(), 0.0);
}

#[test]
fn constant_acceleration_is_exact() {
    let a = Vector3::new(0.5, -1.0, 9.81);
    let meas = sampled(100.0, 2.0, |_| (Vector3::zeros(), a));
    let p = preint(&meas, 1.5, Bias::zero());
    assert!((p.delta().velocity - a * 1.5).norm() < 1e-12);
    assert!((p.delta().position - a * (0.5 * 1.5 * 1.5)).norm() < 1e-12);
}

/// Reference by very fine midpoint integration of the continuous signals.
fn fine_reference(f: &dyn Fn(f64) -> (Vector3<f64>, Vector3<f64>), dur_s: f64) -> Delta {
    let n = 200_000;
    let h = dur_s / n as f64;
    let mut d = Delta::identity();
    for k in 0..n {
        let (w, a) = f((k as f64 + 0.5) * h);
        d.step(&w, &a, h);
    }
    d
}

#[test]
fn rotating_and_accelerating_matches_fine_integration() {
    let f = |_t: f64| (Vector3::new(0.2, -0.4, 1.5), Vector3::new(1.0, 0.5, 9.8));
    let meas = sampled(200.0, 2.0, f);
    let p = preint(&meas, 1.9, Bias::zero());
    let r = fine_reference(&f, 1.9);
    let dp = (p.delta().position - r.position).norm();
    let dv = (p.delta().velocity - r.velocity).norm();
    let dr = log_so3(&(r.rotation.inverse() * p.delta().rotation)).norm();
    // Second-order scheme at 5 ms: errors at the micro level; first order would be ~1e-2.
    assert!(
        dp < 2e-5 && dv < 2e-5 && dr < 1e-10,
        "dp {dp} dv {dv} dr {dr}"
    );
}

fn wavy(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(0.5 * (2.0 * t).sin(), 0.3 * (3.0 * t).cos(), 0.8 + 0.2 * t),
        Vector3::new(1.0 + (1.5 * t).sin(), -0.5 * t, 9.8 + 0.3 * (4.0 * t).cos()),
    )
}

fn shifted(b: &Bias, k: usize, eps: f64) -> Bias {
    let mut v = b.to_vector();
    v[k] += eps;
    Bias::from_vector(&v)
}

#[test]
fn bias_jacobians_match_numeric_differentiation() {
    let meas = sampled(200.0, 1.5, wavy);
    let b0 = Bias {
        gyro: Vector3::new(0.01, -0.02, 0.005),
        accel: Vector3::new(0.1, 0.05, -0.1),
    };
    let p = preint(&meas, 1.2, b0);
    let j = p.jacobians();
    let eps = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..6 {
        let plus = preint(&meas, 1.2, shifted(&b0, k, eps));
        let minus = preint(&meas, 1.2, shifted(&b0, k, -eps));
        let dr = log_so3(&(minus.delta().rotation.inverse() * plus.delta().rotation)) / (2.0 * eps);
        let dv = (plus.delta().velocity - minus.delta().velocity) / (2.0 * eps);
        let dp = (plus.delta().position - minus.delta().position) / (2.0 * eps);
        let (ar, av, ap) = if k < 3 {
            (
                j.r_bg.column(k).into_owned(),
                j.v_bg.column(k).into_owned(),
                j.p_bg.column(k).into_owned(),
            )
        } else {
            (
                Vector3::zeros(),
                j.v_ba.column(k - 3).into_owned(),
                j.p_ba.column(k - 3).into_owned(),
            )
        };
        worst = worst
            .max((dr - ar).norm())
            .max((dv - av).norm())
            .max((dp - ap).norm());
    }
    assert!(worst < 1e-6, "worst Jacobian column error {worst}");
}

/// Error of the first-order correction against re-integration at a bias change `b`.
fn correction_error(p: &Preintegration, b: &Bias) -> f64 {
    let c = p.correct(b);
    let mut q = p.clone();
    q.repropagate(*b);
    let er = log_so3(&(q.delta().rotation.inverse() * c.rotation)).norm();
    er.max((c.position - q.delta().position).norm())
        .max((c.velocity - q.delta().velocity).norm())
}

#[test]
fn correction_is_second_order_accurate_and_flags_large_changes() {
    let meas = sampled(200.0, 1.0, wavy);
    let p = preint(&meas, 1.0, Bias::zero());
    let b = Bias {
        gyro: Vector3::new(0.003, 0.0, -0.002),
        accel: Vector3::new(0.02, -0.03, 0.01),
    };
    let half = Bias {
        gyro: b.gyro * 0.5,
        accel: b.accel * 0.5,
    };
    let (e1, e2) = (correction_error(&p, &b), correction_error(&p, &half));
    // The correction moves the mean by ~2 cm here; what is left is quadratic in the change.
    assert!(e1 < 1e-4, "correction error {e1}");
    assert!((3.5..4.5).contains(&(e1 / e2)), "error ratio {}", e1 / e2);
    let params = PreintParams::default();
    assert!(!p.needs_repropagation(&b, &params));
    let far = Bias {
        gyro: Vector3::new(0.05, 0.0, 0.0),
        accel: Vector3::zeros(),
    };
    assert!(p.needs_repropagation(&far, &params));
}

#[test]
fn covariance_matches_monte_carlo() {
    let rate = 200.0;
    let dur = 1.0;
    let truth = sampled(rate, dur, wavy);
    let p = preint(&truth, dur, Bias::zero());
    let (sg, sa) = (
        noise().gyro_noise_density * rate.sqrt(),
        noise().accel_noise_density * rate.sqrt(),
    );
    let mut rng = TestRng::new(7);
    let runs = 600;
    let mut acc = [0.0f64; 3];
    for _ in 0..runs {
        let noisy: Vec<_> = truth
            .iter()
            .map(|m| ImuMeasurement {
                t: m.t,
                gyro: Gyro(m.gyro.0 + rng.vec3(sg)),
                accel: Accel(m.accel.0 + rng.vec3(sa)),
            })
            .collect();
        let q = preint(&noisy, dur, Bias::zero());
        let e_r = log_so3(&(p.delta().rotation.inverse() * q.delta().rotation));
        for (k, e) in e_r.iter().enumerate() {
            acc[k] += e * e;
        }
    }
    // Rotation errors are right perturbations of dR (`dR_noisy = dR Exp(e)`).
    let cov = p.covariance();
    for k in [0usize, 1, 2] {
        let ratio = acc[k] / runs as f64 / cov[(k, k)];
        assert!(
            (0.75..1.33).contains(&ratio),
            "rotation component {k}: MC/model = {ratio}"
        );
    }
    check_translational_mc(&truth, &p, runs, sg, sa);
}

/// Position/velocity errors are additive in the preintegration frame (`dp + delta_p`).
fn check_translational_mc(
    truth: &[ImuMeasurement],
    p: &Preintegration,
    runs: usize,
    sg: f64,
    sa: f64,
) {
    let mut rng = TestRng::new(11);
    let mut acc = [0.0f64; 6];
    for _ in 0..runs {
        let noisy: Vec<_> = truth
            .iter()
            .map(|m| ImuMeasurement {
                t: m.t,
                gyro: Gyro(m.gyro.0 + rng.vec3(sg)),
                accel: Accel(m.accel.0 + rng.vec3(sa)),
            })
            .collect();
        let q = preint(&noisy, p.dt_s(), Bias::zero());
        let e_p = q.delta().position - p.delta().position;
        let e_v = q.delta().velocity - p.delta().velocity;
        for (k, e) in e_p.iter().chain(e_v.iter()).enumerate() {
            acc[k] += e * e;
        }
    }
    for (k, sum) in acc.iter().enumerate() {
        let ratio = sum / runs as f64 / p.covariance()[(k + 3, k + 3)];
        assert!(
            (0.7..1.4).contains(&ratio),
            "translational component {k}: MC/model = {ratio}"
        );
    }
}

#[test]
fn predict_agrees_with_dense_track_and_closed_form() {
    let w = Vector3::new(0.0, 0.0, 0.7);
    let a_body = Vector3::new(0.4, 0.0, 9.80665);
    let meas = sampled(200.0, 1.2, |_| (w, a_body));
    let g = gravity_world(9.80665);
    let s0 = ImuState {
        world_from_body: Pose::from_parts(
            Vector3::new(1.0, 2.0, 3.0).into(),
            UnitQuaternion::identity(),
        ),
        v_world: Vector3::new(0.5, 0.0, 0.0),
        bias: Bias::zero(),
    };
    let end = Stamp(T0).offset_secs(1.0);
    let p =
        Preintegration::from_measurements(&meas, Stamp(T0), end, Bias::zero(), noise()).unwrap();
    let s1 = p.predict(&s0, &g);
    let track = ImuTrack::new(&meas, Stamp(T0), end, &s0, g).unwrap();
    let s1t = track.state_at(end);
    assert!((s1.position() - s1t.position()).norm() < 1e-9);
    assert!((s1.v_world - s1t.v_world).norm() < 1e-9);
    // Closed form: yaw rate w, body-x acceleration 0.4 (gravity cancels): planar motion.
    let t = 0.37;
    let pose = track.world_from_body(Stamp(T0).offset_secs(t));
    let wz: f64 = 0.7;
    let vx = 0.5 + 0.4 * (wz * t).sin() / wz;
    let vy = 0.4 * (1.0 - (wz * t).cos()) / wz;
    let v = track.state_at(Stamp(T0).offset_secs(t)).v_world;
    assert!((v - Vector3::new(vx, vy, 0.0)).norm() < 1e-5, "v {v:?}");
    assert!((pose.rotation.angle() - wz * t).abs() < 1e-9);
    let rel = track.ref_from_body(Stamp(T0), Stamp(T0).offset_secs(t));
    assert!((rel.rotation.angle() - wz * t).abs() < 1e-9);
}

fn calib(unit: AccelUnit) -> ImuCalib {
    ImuCalib {
        name: "imu".into(),
        topic: "/imu".into(),
        time_offset_s: 0.0,
        body_from_imu: Pose::identity(),
        accel_unit: unit,
        gravity_m_s2: 9.80665,
        noise: noise(),
        rate_hz: 200.0,
    }
}

#[test]
fn init_finds_quiet_window_gravity_and_gyro_bias() {
    let g = 9.80665;
    let truth = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.0);
    let bg = Vector3::new(0.01, -0.02, 0.005);
    let mut rng = TestRng::new(3);
    let samples: Vec<ImuSample> = (0..1200)
        .map(|k| {
            let t = k as f64 / 200.0;
            // Shaking for the first 1.5 s, then still; accel reported in g.
            let shake = if t < 1.5 { (17.0 * t).sin() } else { 0.0 };
            let f =
                truth.inverse() * Vector3::new(0.0, 0.0, g) + Vector3::new(2.0, -1.0, 3.0) * shake;
            ImuSample {
                t: Stamp(T0 + (t * 1e9) as i64),
                gyro_rad_s: bg + Vector3::new(0.5, 0.2, -0.3) * shake + rng.vec3(0.003),
                accel_raw: (f + rng.vec3(0.02)) / g,
            }
        })
        .collect();
    let init = initialize(&samples, &calib(AccelUnit::Auto), &ImuInitParams::default()).unwrap();
    assert_eq!(init.accel_scale, g);
    assert!(init.still);
    assert!(
        init.window_start >= Stamp(T0 + 1_500_000_000),
        "window at {}",
        init.window_start
    );
    // Gravity direction: world z in the body frame matches the truth to < 0.05 degrees.
    let up_est = init.world_from_body.inverse() * Vector3::z();
    let up_true = truth.inverse() * Vector3::z();
    let ang = up_est.angle(&up_true).to_degrees();
    assert!(ang < 0.05, "gravity direction error {ang} deg");
    assert!(
        (init.bias.gyro - bg).norm() < 1e-3,
        "gyro bias {:?}",
        init.bias.gyro
    );
    assert!(init.world_from_body.euler_angles().2.abs() < 1e-12);
    assert!(init.bias.accel.norm() < 0.01);
    assert!(init.gyro_std_rad_s < 0.01);
}

#[test]
fn init_reports_a_restless_start() {
    let samples: Vec<ImuSample> = (0..400)
        .map(|k| {
            let t = k as f64 / 200.0;
            ImuSample {
                t: Stamp(T0 + (t * 1e9) as i64),
                gyro_rad_s: Vector3::new(0.3 * (9.0 * t).sin(), 0.0, 0.0),
                accel_raw: Vector3::new(0.0, 2.0 * (7.0 * t).cos(), 9.8),
            }
        })
        .collect();
    let init = initialize(
        &samples,
        &calib(AccelUnit::MetersPerSecond2),
        &ImuInitParams::default(),
    )
    .unwrap();
    assert!(!init.still);
    assert!(init.gyro_std_rad_s > 0.1);
    assert!(
        initialize(
            &samples[..5],
            &calib(AccelUnit::Auto),
            &ImuInitParams::default()
        )
        .is_err()
    );
}

#[test]
fn measurements_are_scaled_once_and_bad_samples_skipped() {
    let good = ImuSample {
        t: Stamp(T0),
        gyro_rad_s: Vector3::new(0.1, 0.0, 0.0),
        accel_raw: Vector3::new(0.0, 0.0, 1.0),
    };
    let bad = ImuSample {
        accel_raw: Vector3::new(f64::NAN, 0.0, 1.0),
        ..good
    };
    let c = ImuCalib {
        time_offset_s: 0.01,
        ..calib(AccelUnit::G)
    };
    let scale = accel_scale(c.accel_unit, c.gravity_m_s2, &[]).unwrap();
    let (m, skipped) = to_measurements(&[good, bad, good], &c, scale);
    assert_eq!((m.len(), skipped), (2, 1));
    assert_eq!(m[0].accel.0.z, 9.80665);
    assert_eq!(m[0].t, Stamp(T0 + 10_000_000));
}
