//! The sliding window on a synthetic sequence with known truth: a box room seen as plane
//! features, analytic IMU readings with white noise and a constant bias, keyframes every
//! 0.25 s with perturbed initial states. The window must recover pose, velocity and bias, the
//! bias within 2x its own (noise-implied) standard deviation, and marginalization must not
//! change the newest estimate much compared with a window that keeps every keyframe.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use mmslam::calib::{ImuNoise, SensorId};
use mmslam::features::{FeatureLabel, FeaturePoint};
use mmslam::geom::Pose;
use mmslam::geom::lie::{exp_so3, log_so3};
use mmslam::imu::{Accel, Bias, Gyro, ImuMeasurement, ImuState, gravity_world};
use mmslam::merge::MergedFrame;
use mmslam::odometry::{LocalMap, LocalMapParams, SlidingWindow, WindowParams, WindowReport};
use mmslam::time::Stamp;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

const NOISE: ImuNoise = ImuNoise {
    gyro_noise_density: 2.4e-4,
    accel_noise_density: 1.7e-3,
    gyro_random_walk: 2e-5,
    accel_random_walk: 3e-4,
};
const RATE_HZ: f64 = 200.0;
const END_S: f64 = 4.0;
const KEYFRAME_S: f64 = 0.25;

fn true_bias() -> Bias {
    Bias {
        gyro: Vector3::new(0.003, -0.002, 0.004),
        accel: Vector3::new(0.08, -0.05, 0.1),
    }
}

const W: [f64; 3] = [0.05, -0.03, 0.3];

fn position(t: f64) -> Vector3<f64> {
    Vector3::new(0.2 * t * t, 0.3 * t, 0.1 * t.sin())
}
fn velocity(t: f64) -> Vector3<f64> {
    Vector3::new(0.4 * t, 0.3, 0.1 * t.cos())
}
fn acceleration(t: f64) -> Vector3<f64> {
    Vector3::new(0.4, 0.0, -0.1 * t.sin())
}
fn rotation(t: f64) -> UnitQuaternion<f64> {
    exp_so3(&(Vector3::from(W) * t))
}
fn pose(t: f64) -> Pose {
    Pose::from_parts(Translation3::from(position(t)), rotation(t))
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-12), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn vec3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma
    }
}

/// Analytic gyro `w + bg` and accel `R^T (a - g) + ba`, plus discrete white noise.
fn imu(rng: &mut Rng) -> Vec<ImuMeasurement> {
    let g = gravity_world(9.80665);
    let b = true_bias();
    let n = (END_S * RATE_HZ) as usize;
    let sg = NOISE.gyro_noise_density * RATE_HZ.sqrt();
    let sa = NOISE.accel_noise_density * RATE_HZ.sqrt();
    (0..=n)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            let r = rotation(t);
            ImuMeasurement {
                t: Stamp::from_secs_f64(t),
                gyro: Gyro(Vector3::from(W) + b.gyro + rng.vec3(sg)),
                accel: Accel(r.inverse() * (acceleration(t) - g) + b.accel + rng.vec3(sa)),
            }
        })
        .collect()
}

/// World points on the walls, floor and ceiling of a 12 x 10 x 4 m room and on a tilted
/// ramp (so that no direction is degenerate).
fn room() -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    let step = 0.25;
    let grid = |a0: f64, a1: f64| {
        let n = ((a1 - a0) / step) as usize;
        (0..=n).map(move |i| a0 + i as f64 * step)
    };
    for a in grid(-6.0, 6.0) {
        for c in grid(-1.5, 2.5) {
            pts.push(Vector3::new(a, -5.0, c));
            pts.push(Vector3::new(a, 5.0, c));
        }
        for b in grid(-5.0, 5.0) {
            pts.push(Vector3::new(a, b, -1.5));
            pts.push(Vector3::new(a, b, 2.5));
        }
    }
    for b in grid(-5.0, 5.0) {
        for c in grid(-1.5, 2.5) {
            pts.push(Vector3::new(-6.0, b, c));
            pts.push(Vector3::new(6.0, b, c));
        }
    }
    for a in grid(1.0, 4.0) {
        for b in grid(-4.0, -2.0) {
            pts.push(Vector3::new(a, b, -1.5 + 0.4 * (a - 1.0)));
        }
    }
    pts
}

/// The room seen from `world_from_body` as plane features (3 mm noise).
fn frame(t: f64, world: &[Vector3<f64>], rng: &mut Rng) -> MergedFrame {
    let body_from_world = pose(t).inverse();
    let planes = world
        .iter()
        .map(|p| FeaturePoint {
            xyz: body_from_world.transform_point(&(*p).into()).coords + rng.vec3(0.003),
            t: Stamp::from_secs_f64(t),
            intensity: 0.0,
            sensor: SensorId(0),
            channel: 0,
            label: FeatureLabel::Plane,
            spread_m: 0.0,
        })
        .collect();
    MergedFrame {
        t_ref: Stamp::from_secs_f64(t),
        edges: Vec::new(),
        planes,
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    }
}

fn params(size: usize) -> WindowParams {
    WindowParams {
        size,
        first_gyro_bias_sigma_rad_s: 0.02,
        first_accel_bias_sigma_m_s2: 0.5,
        lidar_sigma_m: Some(0.01),
        ..WindowParams::default()
    }
}

/// Runs the sequence; returns the final newest state and the last report.
fn run(size: usize) -> (ImuState, WindowReport) {
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let meas = imu(&mut rng);
    let world = room();
    let mut window = SlidingWindow::new(
        &params(size),
        &LocalMapParams::default(),
        gravity_world(9.80665),
        NOISE,
        Vec::new(),
    );
    let empty = LocalMap::new(&LocalMapParams::default());
    let mut last = None;
    let n = (END_S / KEYFRAME_S).round() as usize;
    for k in 0..=n {
        let t = k as f64 * KEYFRAME_S;
        let bias = window.latest().map_or(Bias::zero(), |(_, s)| s.bias);
        let (dp, dr, dv) = if k == 0 {
            (Vector3::zeros(), Vector3::zeros(), Vector3::zeros())
        } else {
            (rng.vec3(0.02), rng.vec3(0.01), rng.vec3(0.1))
        };
        let p = pose(t);
        let initial = ImuState {
            world_from_body: Pose::from_parts(
                Translation3::from(p.translation.vector + dp),
                p.rotation * exp_so3(&dr),
            ),
            v_world: velocity(t) + dv,
            bias,
        };
        let f = frame(t, &world, &mut rng);
        last = Some(
            window
                .push(Stamp::from_secs_f64(t), &f, initial, &meas, &empty)
                .unwrap(),
        );
    }
    let (_, state) = window.latest().unwrap();
    (state, last.unwrap())
}

#[test]
fn window_recovers_pose_velocity_and_bias() {
    let (state, report) = run(5);
    assert!(report.marginalized, "the window must have marginalized");
    let truth = pose(END_S);
    let dp = (state.world_from_body.translation.vector - truth.translation.vector).norm();
    let dr = log_so3(&(truth.rotation.inverse() * state.world_from_body.rotation)).norm();
    let dv = (state.v_world - velocity(END_S)).norm();
    println!(
        "pose error {:.2} mm, {:.4} deg; velocity error {:.2} mm/s",
        dp * 1e3,
        dr.to_degrees(),
        dv * 1e3
    );
    assert!(dp < 0.005, "position error {dp} m");
    assert!(dr < 0.1f64.to_radians(), "rotation error {dr} rad");
    assert!(dv < 0.02, "velocity error {dv} m/s");
    let sigma = report.bias_sigma.expect("bias covariance");
    let err = state.bias.to_vector() - true_bias().to_vector();
    println!("bias error {:?}\nbias sigma {:?}", err.as_slice(), sigma);
    for k in 0..6 {
        assert!(
            err[k].abs() <= 2.0 * sigma[k],
            "bias component {k}: error {} > 2 sigma = {}",
            err[k],
            2.0 * sigma[k]
        );
    }
    // The bound must be informative: the accel bias is known to better than 2 cm/s^2.
    assert!(sigma[3..].iter().all(|s| *s < 0.02), "{sigma:?}");
}

#[test]
fn marginalization_keeps_the_newest_estimate() {
    let (small, _) = run(3);
    let (full, _) = run(100);
    let dp =
        (small.world_from_body.translation.vector - full.world_from_body.translation.vector).norm();
    let dv = (small.v_world - full.v_world).norm();
    let db = (small.bias.accel - full.bias.accel).norm();
    println!(
        "tau=3 vs all keyframes: {:.3} mm, {:.3} mm/s, accel bias {:.4} m/s^2",
        dp * 1e3,
        dv * 1e3,
        db
    );
    assert!(dp < 0.002, "position differs by {dp} m");
    assert!(dv < 0.01, "velocity differs by {dv} m/s");
    assert!(db < 0.01, "accel bias differs by {db} m/s^2");
}

/// A sweep between keyframes is estimated from the newest keyframe's state *as uncertain as
/// the window knows it*: right after the first keyframe, whose velocity came in 5 cm/s off
/// and is known only to its 2 cm/s prior, the sweep 0.5 s later must follow its LiDAR
/// factor (the room, 3 mm noise) instead of integrating the wrong velocity as exact (2.5 cm).
#[test]
fn sweep_between_keyframes_follows_lidar_when_the_keyframe_velocity_is_uncertain() {
    let mut rng = Rng(0x5eed_1234_abcd_0002);
    let meas = imu(&mut rng);
    let world = room();
    let mut window = SlidingWindow::new(
        &params(5),
        &LocalMapParams::default(),
        gravity_world(9.80665),
        NOISE,
        Vec::new(),
    );
    let v_error = Vector3::new(0.05, 0.0, 0.0);
    let initial = ImuState {
        world_from_body: pose(0.0),
        v_world: velocity(0.0) + v_error,
        bias: true_bias(),
    };
    let first = frame(0.0, &world, &mut rng);
    let empty = LocalMap::new(&LocalMapParams::default());
    window
        .push(Stamp::from_secs_f64(0.0), &first, initial, &meas, &empty)
        .unwrap();
    let mut map = LocalMap::new(&LocalMapParams::default());
    map.insert(&pose(0.0), &first);
    let t = 0.5;
    let sweep = frame(t, &world, &mut rng);
    let truth = pose(t);
    let start = Pose::from_parts(
        Translation3::from(truth.translation.vector + v_error * t),
        truth.rotation,
    );
    let state = window
        .refine_frame(Stamp::from_secs_f64(t), &sweep, &map, &start, &meas)
        .unwrap()
        .expect("a refined state");
    let dp = (state.world_from_body.translation.vector - truth.translation.vector).norm();
    println!("sweep position error {:.2} mm", dp * 1e3);
    assert!(dp < 0.003, "position error {dp} m");
}
