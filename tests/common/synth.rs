//! Synthetic calibration recording shared by `tests/calibrate_synthetic.rs` and
//! `benches/registration.rs`: an analytic room with axis-aligned boxes ray-cast by a Livox-like
//! solid-state LiDAR (housing the IMU, known `body_from_livox`) and a VLP-16-like spinning LiDAR,
//! 1 cm range noise, IMU noise and bias, a still start, then smooth rotation about all axes, and
//! per-LiDAR clock offsets (`t_sensor = t_true - offset`).
#![allow(dead_code)]

use mmslam::calib::rig::DEFAULT_IMU_NOISE;
use mmslam::calib::{AccelUnit, ImuCalib, LidarCalib, LidarKind, Rig, SensorId};
use mmslam::decode::{ImuSample, LidarPoint, LidarScan};
use mmslam::geom::Pose;
use mmslam::geom::lie::log_so3;
use mmslam::time::Stamp;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

pub const STILL_S: f64 = 3.0;
pub const END_S: f64 = 11.0;
pub const LIVOX_OFFSET_S: f64 = 0.012;
pub const VELO_OFFSET_S: f64 = -0.027;

/// Deterministic uniform numbers in [0, 1) (xorshift64*).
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
}

struct Scene {
    room: ([f64; 3], [f64; 3]),
    boxes: Vec<([f64; 3], [f64; 3])>,
}

impl Scene {
    fn new() -> Self {
        Self {
            room: ([-7.0, -5.0, -1.5], [8.0, 6.0, 2.5]),
            boxes: vec![
                ([3.0, -1.0, -1.5], [4.0, 0.5, 0.5]),
                ([4.5, 1.5, -1.5], [5.5, 2.2, 1.5]),
                ([2.5, 2.5, -0.5], [3.2, 3.5, 0.3]),
                ([5.0, -3.5, -1.5], [6.5, -2.5, 2.5]),
                ([-4.0, -3.0, -1.5], [-3.0, -2.0, 1.0]),
                ([-3.5, 2.0, -1.5], [-2.5, 3.5, 0.0]),
                ([6.0, -0.8, 0.8], [7.0, 0.6, 1.6]),
            ],
        }
    }

    fn cast(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
        let (lo, hi) = self.room;
        let mut t = f64::INFINITY;
        for k in 0..3 {
            let b = if d[k] > 0.0 { hi[k] } else { lo[k] };
            if d[k].abs() > 1e-12 {
                t = t.min((b - o[k]) / d[k]);
            }
        }
        for (lo, hi) in &self.boxes {
            let (mut tmin, mut tmax) = (f64::NEG_INFINITY, f64::INFINITY);
            for k in 0..3 {
                let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
                tmin = tmin.max(a.min(b));
                tmax = tmax.min(a.max(b));
            }
            if tmax >= tmin && tmin > 0.0 {
                t = t.min(tmin);
            }
        }
        t
    }
}

/// `world_from_body` at true time `t`: still, then smooth rotation about all axes.
fn world_from_body(t: f64) -> Pose {
    let s = (t - STILL_S).max(0.0);
    let env = 0.5 * (1.0 - (std::f64::consts::PI * s.min(1.0)).cos());
    let w = std::f64::consts::TAU;
    let yaw = env * (0.5 * (w * 0.45 * s).sin() + 0.2 * (w * 0.9 * s).sin());
    let pitch = env * 0.08 * (w * 0.7 * s).sin();
    let roll = env * 0.06 * (w * 1.1 * s).sin();
    let x = env * 0.3 * (w * 0.2 * s).sin();
    let y = env * 0.2 * (w * 0.3 * s).sin();
    Pose::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn imu_samples(rng: &mut Rng, end_s: f64) -> Vec<ImuSample> {
    let h = 1e-4;
    (0..(end_s * 200.0) as i64)
        .map(|k| {
            let t = k as f64 / 200.0;
            let (a, b, c) = (
                world_from_body(t - h),
                world_from_body(t),
                world_from_body(t + h),
            );
            let gyro = log_so3(&(a.rotation.inverse() * c.rotation)) / (2.0 * h);
            let acc_w = (c.translation.vector - 2.0 * b.translation.vector + a.translation.vector)
                / (h * h)
                + Vector3::new(0.0, 0.0, 9.80665);
            let acc = b.rotation.inverse() * acc_w;
            let n = |r: &mut Rng, s: f64| Vector3::new(r.gauss(), r.gauss(), r.gauss()) * s;
            ImuSample {
                t: Stamp::from_secs_f64(t),
                gyro_rad_s: gyro + Vector3::new(0.002, -0.001, 0.0015) + n(rng, 0.005),
                accel_raw: (acc + n(rng, 0.03)) / 9.80665,
            }
        })
        .collect()
}

/// One frame: `dirs(rng, fraction)` gives (direction in sensor frame, ring, time fraction).
fn frame(
    scene: &Scene,
    rng: &mut Rng,
    id: u8,
    t0: f64,
    offset_s: f64,
    body_from_sensor: &Pose,
    rays: &[(Vector3<f64>, u16, f64)],
) -> LidarScan {
    let points = rays
        .iter()
        .filter_map(|(d, ring, f)| {
            let t = t0 + 0.1 * f;
            let w_from_s = world_from_body(t) * body_from_sensor;
            let dw = w_from_s.rotation * d;
            let o = w_from_s.translation.vector;
            let r = scene.cast(&o, &dw) + 0.01 * rng.gauss();
            (r.is_finite() && r > 0.3 && r < 50.0).then(|| {
                let p = d * r;
                LidarPoint {
                    xyz: [p.x as f32, p.y as f32, p.z as f32],
                    intensity: 10.0,
                    t: Stamp::from_secs_f64(t - offset_s),
                    ring: *ring,
                }
            })
        })
        .collect();
    LidarScan {
        sensor: SensorId(id),
        header_stamp: Stamp::from_secs_f64(t0 - offset_s),
        points,
    }
}

fn livox_rays(rng: &mut Rng) -> Vec<(Vector3<f64>, u16, f64)> {
    (0..8000)
        .map(|k| {
            let az = (rng.next() - 0.5) * 70f64.to_radians();
            let el = (rng.next() - 0.5) * 25f64.to_radians();
            let d = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
            (d, (k % 6) as u16, k as f64 / 8000.0)
        })
        .collect()
}

fn velodyne_rays() -> Vec<(Vector3<f64>, u16, f64)> {
    let mut v = Vec::new();
    for a in 0..900 {
        let az = f64::from(a) * 0.4f64.to_radians();
        for ring in 0..16u16 {
            let el = (-15.0 + 2.0 * f64::from(ring)).to_radians();
            v.push((
                Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()),
                ring,
                f64::from(a) / 900.0,
            ));
        }
    }
    v
}

pub fn body_from_livox() -> Pose {
    Pose::from_parts(
        Translation3::new(0.05512, 0.02226, -0.0297),
        UnitQuaternion::identity(),
    )
}

pub fn true_body_from_velodyne() -> Pose {
    Pose::from_parts(
        Translation3::new(0.08, -0.04, 0.16),
        UnitQuaternion::from_euler_angles(1f64.to_radians(), -2f64.to_radians(), 4f64.to_radians()),
    )
}

pub struct Recording {
    pub scans: Vec<LidarScan>,
    pub imu: Vec<ImuSample>,
}

pub fn record(start_s: f64, end_s: f64, velodyne_behind_only: bool) -> Recording {
    let scene = Scene::new();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let imu: Vec<ImuSample> = imu_samples(&mut rng, END_S)
        .into_iter()
        .filter(|m| m.t.as_secs_f64() >= start_s)
        .collect();
    let vrays = velodyne_rays();
    let mut scans = Vec::new();
    for k in 0..((end_s - 0.2) * 10.0) as usize {
        let t0 = k as f64 * 0.1 + 0.01;
        if t0 < start_s {
            continue;
        }
        let lrays = livox_rays(&mut rng);
        scans.push(frame(
            &scene,
            &mut rng,
            0,
            t0,
            LIVOX_OFFSET_S,
            &body_from_livox(),
            &lrays,
        ));
        let mut v = frame(
            &scene,
            &mut rng,
            1,
            t0 + 0.03,
            VELO_OFFSET_S,
            &true_body_from_velodyne(),
            &vrays,
        );
        if velodyne_behind_only {
            v.points.retain(|p| p.xyz[0] < -1.0);
        }
        scans.push(v);
    }
    Recording { scans, imu }
}

pub fn rig(body_from_velodyne: Pose) -> Rig {
    Rig {
        imu: Some(ImuCalib {
            name: "imu".into(),
            topic: "/livox/imu".into(),
            time_offset_s: 0.0,
            body_from_imu: Pose::identity(),
            accel_unit: AccelUnit::G,
            gravity_m_s2: 9.80665,
            noise: DEFAULT_IMU_NOISE,
            rate_hz: 200.0,
        }),
        lidars: vec![
            LidarCalib {
                id: SensorId(0),
                name: "livox".into(),
                topic: "/livox/lidar".into(),
                kind: LidarKind::SolidState,
                time_offset_s: 0.0,
                body_from_lidar: body_from_livox(),
                range_sigma_m: LidarKind::SolidState.default_range_sigma_m(),
            },
            LidarCalib {
                id: SensorId(1),
                name: "velodyne".into(),
                topic: "/velodyne_points".into(),
                kind: LidarKind::Spinning,
                time_offset_s: 0.0,
                body_from_lidar: body_from_velodyne,
                range_sigma_m: LidarKind::Spinning.default_range_sigma_m(),
            },
        ],
    }
}
