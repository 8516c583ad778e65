//! Synthetic scenes for front-end tests and benchmarks: rays cast from a sensor against finite
//! planar patches (a hall with pillars and boxes), VLP-16-like and Livox-like scan patterns.
//! Points are returned in the sensor frame of `world_from_sensor`. Used by `tests/front_end.rs`
//! and (via `#[path]`) by `benches/`.
#![allow(dead_code)]

use mmslam::decode::LidarPoint;
use mmslam::geom::Pose;
use mmslam::time::Stamp;
use nalgebra::Vector3;

/// A finite planar patch `center + a u + b v`, |a| <= half_u, |b| <= half_v.
pub struct Patch {
    pub center: Vector3<f64>,
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    pub half_u: f64,
    pub half_v: f64,
}

impl Patch {
    pub fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let n = self.u.cross(&self.v);
        let den = n.dot(dir);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = n.dot(&(self.center - origin)) / den;
        let d = origin + dir * t - self.center;
        (t > 0.0 && d.dot(&self.u).abs() <= self.half_u && d.dot(&self.v).abs() <= self.half_v)
            .then_some(t)
    }
}

/// Axis-aligned box `lo..hi` as six patches.
pub fn boxed(lo: [f64; 3], hi: [f64; 3]) -> Vec<Patch> {
    let c = Vector3::new(
        (lo[0] + hi[0]) / 2.0,
        (lo[1] + hi[1]) / 2.0,
        (lo[2] + hi[2]) / 2.0,
    );
    let h = Vector3::new(
        (hi[0] - lo[0]) / 2.0,
        (hi[1] - lo[1]) / 2.0,
        (hi[2] - lo[2]) / 2.0,
    );
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let face = |off: Vector3<f64>, u: Vector3<f64>, v: Vector3<f64>, hu: f64, hv: f64| Patch {
        center: c + off,
        u,
        v,
        half_u: hu,
        half_v: hv,
    };
    vec![
        face(x * h.x, y, z, h.y, h.z),
        face(-x * h.x, y, z, h.y, h.z),
        face(y * h.y, x, z, h.x, h.z),
        face(-y * h.y, x, z, h.x, h.z),
        face(z * h.z, x, y, h.x, h.y),
        face(-z * h.z, x, y, h.x, h.y),
    ]
}

/// A 60 x 40 x 8 m hall with a grid of pillars and some boxes on the floor.
pub fn hall() -> Vec<Patch> {
    let mut s = boxed([-30.0, -20.0, -1.5], [30.0, 20.0, 6.5]);
    for i in -2..=2 {
        for j in -1..=1 {
            let (x, y) = (i as f64 * 10.0 + 3.0, j as f64 * 10.0 + 2.0);
            s.extend(boxed([x, y, -1.5], [x + 0.6, y + 0.6, 6.5]));
        }
    }
    for k in 0..8 {
        let (x, y) = (k as f64 * 6.0 - 22.0, if k % 2 == 0 { -6.0 } else { 7.0 });
        s.extend(boxed(
            [x, y, -1.5],
            [x + 1.2, y + 0.8, -0.5 + 0.3 * k as f64],
        ));
    }
    s
}

/// The sensor-frame point hit by the sensor-frame ray `dir_s`, if any.
pub fn cast(
    scene: &[Patch],
    world_from_sensor: &Pose,
    dir_s: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let origin = world_from_sensor.translation.vector;
    let dir_w = world_from_sensor.rotation * dir_s;
    let t = scene
        .iter()
        .filter_map(|p| p.hit(&origin, &dir_w))
        .min_by(|a, b| a.total_cmp(b))?;
    Some(dir_s * t)
}

fn lidar_point(p: Vector3<f64>, ring: u16, t_ns: i64) -> LidarPoint {
    LidarPoint {
        xyz: [p.x as f32, p.y as f32, p.z as f32],
        intensity: 50.0,
        t: Stamp(t_ns),
        ring,
    }
}

/// VLP-16: 16 rings from -15 to +15 deg, 1800 azimuth steps (0.2 deg): 28 800 rays. Range
/// noise uniform with standard deviation `sigma_m` (0 for exact ranges).
pub fn vlp16(scene: &[Patch], world_from_sensor: &Pose, sigma_m: f64) -> Vec<LidarPoint> {
    let mut rng = Rng(5);
    let a = sigma_m * 3f64.sqrt();
    let mut out = Vec::with_capacity(28_800);
    for k in 0..1800 {
        let az = (k as f64 * 0.2).to_radians();
        for ring in 0..16u16 {
            let el = (-15.0 + 2.0 * ring as f64).to_radians();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            if let Some(p) = cast(scene, world_from_sensor, &dir) {
                let p = p + dir * (a * (2.0 * rng.next() - 1.0));
                out.push(lidar_point(p, ring, k as i64 * 55_555));
            }
        }
    }
    out
}

/// Livox-Horizon-like: 6 lines, 4000 samples each (24 000 rays) on a rosette-like trace over
/// +-40 deg azimuth and +-12 deg elevation; range noise as for [`vlp16`].
pub fn livox(scene: &[Patch], world_from_sensor: &Pose, sigma_m: f64) -> Vec<LidarPoint> {
    let mut rng = Rng(6);
    let a = sigma_m * 3f64.sqrt();
    let mut out = Vec::with_capacity(24_000);
    let tau = std::f64::consts::TAU;
    for k in 0..4000 {
        let s = k as f64 / 4000.0;
        for line in 0..6u16 {
            let ph = line as f64 * 0.7;
            let az = 40f64.to_radians() * (tau * 7.0 * s + ph).sin();
            let el = 12f64.to_radians() * (tau * 5.65 * s + 2.0 * ph).sin();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            if let Some(p) = cast(scene, world_from_sensor, &dir) {
                let p = p + dir * (a * (2.0 * rng.next() - 1.0));
                out.push(lidar_point(p, line, k as i64 * 25_000));
            }
        }
    }
    out
}

/// Deterministic uniform numbers in [0, 1) (SplitMix64).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` random points on the patches (area-weighted), and `m` on the patches' borders
/// (the scene's edges), in the world frame.
pub fn surface_samples(
    scene: &[Patch],
    n: usize,
    m: usize,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let mut rng = Rng(11);
    let areas: Vec<f64> = scene.iter().map(|p| p.half_u * p.half_v).collect();
    let total: f64 = areas.iter().sum();
    let mut planes = Vec::with_capacity(n);
    let mut edges = Vec::with_capacity(m);
    for (p, a) in scene.iter().zip(&areas) {
        let k = (a / total * n as f64).round() as usize;
        for _ in 0..k {
            let (s, t) = (rng.next() * 2.0 - 1.0, rng.next() * 2.0 - 1.0);
            planes.push(p.center + p.u * (s * p.half_u) + p.v * (t * p.half_v));
        }
        let perim = p.half_u + p.half_v;
        let total_perim: f64 = scene.iter().map(|q| q.half_u + q.half_v).sum();
        let k = (perim / total_perim * m as f64).round() as usize;
        for _ in 0..k {
            let s = rng.next() * 2.0 - 1.0;
            let side = (rng.next() * 4.0) as usize;
            let (a, b) = match side {
                0 => (s, 1.0),
                1 => (s, -1.0),
                2 => (1.0, s),
                _ => (-1.0, s),
            };
            edges.push(p.center + p.u * (a * p.half_u) + p.v * (b * p.half_v));
        }
    }
    (edges, planes)
}
