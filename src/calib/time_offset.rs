//! Clock offset of a LiDAR to the IMU from rotation during motion.
//!
//! Consecutive sweeps are registered (rotation-deskewed with the gyro at the current offset
//! guess) to get the LiDAR's rotation between the sweeps' mean point times `t_a`, `t_b`
//! (sensor clock). Expressed in the body frame with the calibrated extrinsic, it must equal the
//! gyro's integrated rotation over `[t_a + d, t_b + d]` for the right offset `d` (rig convention
//! `t_imu = t_sensor + d`). We minimise
//! `S(d) = sum_k |Log(R_gyro(t_a + d, t_b + d)^T R_lidar,k)|^2`
//! on a grid, refine the minimum with a parabola through neighbouring grid values, and report the
//! standard deviation from the curvature: `sigma_d^2 = 2 sigma_r^2 / S''(d)` with
//! `sigma_r^2 = S(d) / (3K - 1)` (Gauss-Newton covariance of a 1-parameter least-squares fit).
//! The sensitivity comes from angular acceleration, so the segment must contain changing rotation.

use crate::decode::{ImuSample, LidarScan};
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::lie::{exp_so3, log_so3};
use crate::registration::gicp::{self, GicpParams, RobustKernel, Stage};
use crate::registration::solver::SolverParams;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Parameters of [`select_pairs`] and [`estimate_pairs`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimeOffsetParams {
    /// Offsets searched: initial guess +- this, seconds.
    pub search_range_s: f64,
    /// Grid step of the search, seconds.
    pub grid_step_s: f64,
    /// Sweep pairs used (evenly spread over the motion), per LiDAR.
    pub max_pairs: usize,
    /// Pairs are sweeps `i - s` and `i` with the largest `s <= pair_stride` whose gyro rotation
    /// stays below `max_pair_rotation_deg`: a longer interval sees a larger change of angular
    /// rate, so the offset signal grows while the registration noise stays the same, but too
    /// much rotation leaves a narrow field of view without overlap.
    pub pair_stride: usize,
    pub max_pair_rotation_deg: f64,
    /// Fewest pairs with an accepted registration.
    pub min_pairs: usize,
    /// Pairs whose registration fits worse than this inlier fraction are dropped.
    pub min_fitness: f64,
    /// Deskew-register-estimate rounds (later rounds deskew with the previous offset and
    /// per-pair velocities).
    pub rounds: usize,
    /// Pairs whose rotation residual exceeds this multiple of the median are dropped.
    pub outlier_factor: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub gicp: GicpParams,
}

impl Default for TimeOffsetParams {
    fn default() -> Self {
        Self {
            search_range_s: 0.25,
            grid_step_s: 0.001,
            max_pairs: 60,
            pair_stride: 3,
            max_pair_rotation_deg: 15.0,
            min_pairs: 10,
            min_fitness: 0.5,
            rounds: 2,
            outlier_factor: 3.0,
            min_range_m: 0.5,
            max_range_m: 60.0,
            gicp: GicpParams {
                // One stage: the gyro gives the rotation to a fraction of a degree already.
                stages: vec![Stage {
                    voxel_size_m: 0.25,
                    max_correspondence_distance_m: 0.5,
                }],
                kernel: RobustKernel::Huber { scale_m: 0.1 },
                // The gyro gives a close initial rotation; a few iterations suffice and bound
                // the cost per pair (100 pairs x 2 rounds per LiDAR).
                solver: SolverParams {
                    max_iterations: 12,
                    rotation_eps_rad: 2e-5,
                    translation_eps_m: 1e-4,
                    ..SolverParams::default()
                },
                ..GicpParams::default()
            },
        }
    }
}

/// The estimate for one LiDAR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeOffsetEstimate {
    /// `t_imu = t_sensor + time_offset_s`.
    pub time_offset_s: f64,
    /// One-sigma uncertainty, seconds.
    pub std_s: f64,
    /// Sweep pairs used.
    pub num_pairs: usize,
    /// RMS of the rotation residuals at the optimum, degrees.
    pub residual_rms_deg: f64,
    /// RMS LiDAR rotation rate over the pairs used, deg/s (the signal).
    pub rotation_rate_rms_deg_s: f64,
}

/// Body orientation from integrating the gyro (bias removed), sampled at the IMU stamps.
pub struct GyroTrack {
    t: Vec<i64>,
    q: Vec<UnitQuaternion<f64>>,
    /// Rotation vector of the step into sample `k`: `q[k] = q[k - 1] * Exp(step[k])` (`step[0]`
    /// is zero). Between samples the orientation is `q[k - 1] * Exp(s * step[k])`: the slerp
    /// from `q[k - 1]` to `q[k]`, evaluated without `acos` and `sin`.
    step: Vec<Vector3<f64>>,
}

impl GyroTrack {
    /// Integrates `imu` (sorted) with the midpoint rule.
    pub fn new(imu: &[ImuSample], gyro_bias: &Vector3<f64>) -> Self {
        let mut t = Vec::with_capacity(imu.len());
        let mut q = Vec::with_capacity(imu.len());
        let mut step = Vec::with_capacity(imu.len());
        let mut cur = UnitQuaternion::identity();
        for (k, m) in imu.iter().enumerate() {
            let mut phi = Vector3::zeros();
            if let Some(prev) = k.checked_sub(1).and_then(|j| imu.get(j)) {
                let dt = (m.t.0 - prev.t.0) as f64 * 1e-9;
                let w = 0.5 * (m.gyro_rad_s + prev.gyro_rad_s) - gyro_bias;
                phi = w * dt;
                cur *= exp_so3(&phi);
            }
            t.push(m.t.0);
            q.push(cur);
            step.push(phi);
        }
        Self { t, q, step }
    }

    /// Orientation at `t_ns` (IMU clock), interpolated along the gyro step between the
    /// neighbouring samples (= their slerp), `None` outside the samples.
    pub fn at(&self, t_ns: f64) -> Option<UnitQuaternion<f64>> {
        let first = *self.t.first()? as f64;
        let last = *self.t.last()? as f64;
        if !(t_ns >= first && t_ns <= last) {
            return None;
        }
        if self.t.len() < 2 {
            return self.q.first().copied();
        }
        let k = self
            .upper_index(t_ns, first, last)
            .clamp(1, self.t.len() - 1);
        let (t0, t1) = (self.t[k - 1] as f64, self.t[k] as f64);
        let s = if t1 > t0 {
            (t_ns - t0) / (t1 - t0)
        } else {
            0.0
        };
        Some(self.q[k - 1] * exp_small(&(self.step[k] * s)))
    }

    /// The first index whose stamp is after `t_ns` (`partition_point(|x| x <= t_ns)`), found
    /// from a guess for evenly spaced samples and a short walk; a binary search when the walk
    /// gets long (gaps, irregular rates).
    fn upper_index(&self, t_ns: f64, first: f64, last: f64) -> usize {
        let n = self.t.len();
        let before = |k: usize| (self.t[k] as f64) <= t_ns;
        let span = last - first;
        let guess = if span > 0.0 {
            ((t_ns - first) / span * (n - 1) as f64) as usize
        } else {
            0
        };
        let mut k = guess.min(n);
        for _ in 0..8 {
            if k > 0 && !before(k - 1) {
                k -= 1;
            } else if k < n && before(k) {
                k += 1;
            } else {
                return k;
            }
        }
        self.t.partition_point(|&x| (x as f64) <= t_ns)
    }

    /// Body rotation from `a` to `b` (IMU clock, ns): `R(a)^T R(b)`.
    pub fn between(&self, a_ns: f64, b_ns: f64) -> Option<UnitQuaternion<f64>> {
        Some(self.at(a_ns)?.inverse() * self.at(b_ns)?)
    }
}

/// `Exp(phi)` for the small rotation of one IMU step (|phi| < 0.02 rad, i.e. below
/// 230 deg/s at 200 Hz) from the Taylor series of `cos(h)` and `sin(h) / h`, `h = |phi| / 2`,
/// whose first omitted terms are below 1e-20: [`exp_so3`] to rounding, without trigonometric
/// calls (this runs once per deskewed point). Larger rotations use [`exp_so3`].
fn exp_small(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let h2 = 0.25 * phi.norm_squared();
    if h2 >= 1e-4 {
        return exp_so3(phi);
    }
    let cos_h = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0)));
    let sinc_h = 1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0)));
    let v = phi * (0.5 * sinc_h);
    UnitQuaternion::new_unchecked(Quaternion::new(cos_h, v.x, v.y, v.z))
}

/// First, last and mean point time of a scan, ns (sensor clock), computed once per scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanTimes {
    pub first_ns: i64,
    pub last_ns: i64,
    pub mean_ns: f64,
}

impl ScanTimes {
    /// `None` for a scan without points.
    pub fn of(scan: &LidarScan) -> Option<ScanTimes> {
        let t0 = scan.points.first()?.t.0;
        let (mut lo, mut hi, mut sum) = (i64::MAX, i64::MIN, 0.0);
        for p in &scan.points {
            lo = lo.min(p.t.0);
            hi = hi.max(p.t.0);
            sum += (p.t.0 - t0) as f64;
        }
        Some(ScanTimes {
            first_ns: lo,
            last_ns: hi,
            mean_ns: t0 as f64 + sum / scan.points.len() as f64,
        })
    }

    /// First and last point time in seconds, moved into the IMU clock by `offset_s`.
    pub fn span_imu_s(&self, offset_s: f64) -> (f64, f64) {
        (
            self.first_ns as f64 * 1e-9 + offset_s,
            self.last_ns as f64 * 1e-9 + offset_s,
        )
    }
}

/// Points of `scan` moved to the LiDAR pose at `t_ref_ns`: rotation from the gyro, translation
/// from a constant LiDAR-frame velocity (estimated by the previous round, zero at first).
fn deskewed(
    scan: &LidarScan,
    t_ref_ns: f64,
    offset_s: f64,
    velocity: &Vector3<f64>,
    track: &GyroTrack,
    body_from_lidar: &Pose,
    p: &TimeOffsetParams,
) -> Vec<Vector3<f64>> {
    let r_bl = body_from_lidar.rotation;
    let off = offset_s * 1e9;
    // lidar_from_body * body(t_ref)^-1, once per scan.
    let ref_inv = track
        .at(t_ref_ns + off)
        .map(|a| r_bl.inverse() * a.inverse());
    scan.points
        .iter()
        .filter_map(|pt| {
            let v = pt.position();
            let r = v.norm();
            if !(r >= p.min_range_m && r <= p.max_range_m) {
                return None;
            }
            let corr = match (ref_inv, track.at(pt.t.0 as f64 + off)) {
                (Some(a), Some(b)) => a * b * r_bl,
                _ => UnitQuaternion::identity(),
            };
            Some(corr * v + velocity * ((pt.t.0 as f64 - t_ref_ns) * 1e-9))
        })
        .collect()
}

/// One registered pair: sensor-clock mean times and the LiDAR rotation a -> b in the body frame.
#[derive(Clone, Copy, Debug)]
struct Pair {
    ta_ns: f64,
    tb_ns: f64,
    rotation: UnitQuaternion<f64>,
    /// LiDAR-frame velocity from the registered translation, m/s.
    velocity: Vector3<f64>,
}

#[allow(clippy::too_many_arguments)]
fn register_pair(
    a: &LidarScan,
    b: &LidarScan,
    (ta, tb): (f64, f64),
    offset_s: f64,
    velocity: &Vector3<f64>,
    track: &GyroTrack,
    body_from_lidar: &Pose,
    p: &TimeOffsetParams,
) -> Option<Pair> {
    let pa = deskewed(a, ta, offset_s, velocity, track, body_from_lidar, p);
    let pb = deskewed(b, tb, offset_s, velocity, track, body_from_lidar, p);
    let r_bl = body_from_lidar.rotation;
    let guess_body = track.between(ta + offset_s * 1e9, tb + offset_s * 1e9)?;
    let init = Pose::from_parts(Translation3::identity(), r_bl.inverse() * guess_body * r_bl);
    let r = gicp::align(&pa, &pb, &init, &p.gicp).ok()?;
    (r.fitness >= p.min_fitness).then(|| Pair {
        ta_ns: ta,
        tb_ns: tb,
        rotation: r_bl * r.target_from_source.rotation * r_bl.inverse(),
        velocity: r.target_from_source.translation.vector / ((tb - ta) * 1e-9).max(1e-3),
    })
}

/// `S(d)` and the number of pairs inside the IMU span.
fn cost(pairs: &[Pair], track: &GyroTrack, d_s: f64) -> (f64, usize) {
    let off = d_s * 1e9;
    let mut s = 0.0;
    let mut n = 0;
    for pr in pairs {
        if let Some(g) = track.between(pr.ta_ns + off, pr.tb_ns + off) {
            s += log_so3(&(g.inverse() * pr.rotation)).norm_squared();
            n += 1;
        }
    }
    (s, n)
}

/// Grid search plus parabolic refinement; returns (offset, S, S'').
fn minimise(
    pairs: &[Pair],
    track: &GyroTrack,
    center_s: f64,
    p: &TimeOffsetParams,
) -> Option<(f64, f64, f64)> {
    let h = p.grid_step_s.max(1e-5);
    let steps = (p.search_range_s / h).ceil() as i64;
    let n_all = pairs.len();
    let grid: Vec<(f64, f64)> = (-steps..=steps)
        .map(|k| center_s + k as f64 * h)
        .map(|d| {
            let (s, n) = cost(pairs, track, d);
            // Offsets that push pairs outside the IMU span are penalised as missing data.
            (d, if n == n_all { s } else { f64::INFINITY })
        })
        .collect();
    let (k, _) = grid
        .iter()
        .enumerate()
        .filter(|(_, g)| g.1.is_finite())
        .min_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
    let (k0, k2) = (k.checked_sub(1)?, k + 1);
    let (sm, s0, sp) = (grid.get(k0)?.1, grid[k].1, grid.get(k2)?.1);
    let curv = (sp - 2.0 * s0 + sm) / (h * h);
    if !(curv > 0.0 && sm.is_finite() && sp.is_finite()) {
        return None;
    }
    let shift = (0.5 * (sm - sp) / (sp - 2.0 * s0 + sm)).clamp(-1.0, 1.0) * h;
    let d = grid[k].0 + shift;
    Some((d, cost(pairs, track, d).0, curv))
}

/// Scan index pairs `(i - s, i)`, both in motion, with the largest `s <= p.pair_stride` whose
/// gyro rotation (at `offset_s`) is at most `p.max_pair_rotation_deg`; evenly thinned to
/// `p.max_pairs`.
fn pick_pairs(
    times: &[Option<ScanTimes>],
    moving: &dyn Fn(&ScanTimes) -> bool,
    track: &GyroTrack,
    offset_s: f64,
    p: &TimeOffsetParams,
) -> Vec<(usize, usize)> {
    let off = offset_s * 1e9;
    let max_rot = p.max_pair_rotation_deg.to_radians();
    let fits = |a: usize, b: usize| -> bool {
        let (Some(Some(ta)), Some(Some(tb))) = (times.get(a), times.get(b)) else {
            return false;
        };
        moving(ta)
            && moving(tb)
            && track
                .between(ta.mean_ns + off, tb.mean_ns + off)
                .is_some_and(|q| q.angle() <= max_rot)
    };
    let all: Vec<(usize, usize)> = (1..times.len())
        .filter_map(|i| {
            (1..=p.pair_stride.max(1).min(i))
                .rev()
                .find(|&s| fits(i - s, i))
                .map(|s| (i - s, i))
        })
        .collect();
    if all.len() <= p.max_pairs || p.max_pairs == 0 {
        return all;
    }
    (0..p.max_pairs)
        .filter_map(|k| all.get(k * all.len() / p.max_pairs))
        .copied()
        .collect()
}

/// A sweep pair for [`estimate_pairs`]: the indices of its two scans (into the list the pair
/// was picked from) and their mean point times, ns (sensor clock).
pub type PairPick = (usize, usize, (f64, f64));

/// Picks the sweep pairs that estimate the clock offset from per-scan times alone (no points):
/// `times` are those of the LiDAR's time-sorted scans (`None` for a scan without points),
/// `moving` says whether a scan lies in the motion part of the recording, `initial_offset_s`
/// is the offset the gyro rotation of a pair is judged at.
pub fn select_pairs(
    times: &[Option<ScanTimes>],
    moving: &dyn Fn(&ScanTimes) -> bool,
    track: &GyroTrack,
    initial_offset_s: f64,
    p: &TimeOffsetParams,
) -> Vec<PairPick> {
    let mean = |i: usize| times.get(i).copied().flatten().map(|t| t.mean_ns);
    pick_pairs(times, moving, track, initial_offset_s, p)
        .into_iter()
        .filter_map(|(a, b)| Some((a, b, (mean(a)?, mean(b)?))))
        .collect()
}

/// Estimates the clock offset of one LiDAR from the sweep pairs [`select_pairs`] picked (each
/// with its two scans and their mean point times); `initial_offset_s` centres the search.
pub fn estimate_pairs(
    name: &str,
    pairs: &[(&LidarScan, &LidarScan, (f64, f64))],
    body_from_lidar: &Pose,
    track: &GyroTrack,
    initial_offset_s: f64,
    p: &TimeOffsetParams,
) -> Result<TimeOffsetEstimate> {
    let mut offset = initial_offset_s;
    let mut out = None;
    let mut velocities = vec![Vector3::zeros(); pairs.len()];
    for _ in 0..p.rounds.max(1) {
        let registered: Vec<Option<Pair>> = pairs
            .par_iter()
            .zip(velocities.par_iter())
            .with_min_len(1)
            .map(|(&(a, b, t), v)| register_pair(a, b, t, offset, v, track, body_from_lidar, p))
            .collect();
        for (v, r) in velocities.iter_mut().zip(&registered) {
            if let Some(r) = r {
                *v = r.velocity;
            }
        }
        let pairs = trimmed(registered.into_iter().flatten().collect(), track, offset, p);
        if pairs.len() < p.min_pairs {
            return Err(Error::Calib(format!(
                "{name}: time offset needs motion: only {} registered sweep pairs outside the stationary segment (need {})",
                pairs.len(),
                p.min_pairs
            )));
        }
        let (d, s, curv) = minimise(&pairs, track, offset, p).ok_or_else(|| {
            Error::Calib(format!(
                "{name}: time offset: no clear minimum within +-{} s of {} s (too little rotation change, or the offset lies outside the search range)",
                p.search_range_s, offset
            ))
        })?;
        offset = d;
        out = Some(summarise(&pairs, d, s, curv));
    }
    out.ok_or_else(|| Error::Calib(format!("{name}: time offset: no estimate")))
}

/// Drops mis-registered pairs: residual above `outlier_factor` times the median at the
/// offset that minimises the untrimmed cost.
fn trimmed(pairs: Vec<Pair>, track: &GyroTrack, center_s: f64, p: &TimeOffsetParams) -> Vec<Pair> {
    let Some((d, _, _)) = minimise(&pairs, track, center_s, p) else {
        return pairs;
    };
    let res: Vec<f64> = pairs
        .iter()
        .map(|pr| cost(std::slice::from_ref(pr), track, d).0.sqrt())
        .collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let Some(&median) = sorted.get(sorted.len() / 2) else {
        return pairs;
    };
    pairs
        .into_iter()
        .zip(res)
        .filter(|(_, r)| *r <= p.outlier_factor * median)
        .map(|(pr, _)| pr)
        .collect()
}

fn summarise(pairs: &[Pair], d: f64, s: f64, curv: f64) -> TimeOffsetEstimate {
    let k = pairs.len() as f64;
    let sigma_r2 = s / (3.0 * k - 1.0).max(1.0);
    let rate2: f64 = pairs
        .iter()
        .map(|p| (log_so3(&p.rotation).norm() / ((p.tb_ns - p.ta_ns) * 1e-9).max(1e-6)).powi(2))
        .sum::<f64>()
        / k;
    TimeOffsetEstimate {
        time_offset_s: d,
        std_s: (2.0 * sigma_r2 / curv).sqrt(),
        num_pairs: pairs.len(),
        residual_rms_deg: (s / k).sqrt().to_degrees(),
        rotation_rate_rms_deg_s: rate2.sqrt().to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::Stamp;

    /// Distance of two unit quaternions as rotations (q and -q are the same), without the
    /// `acos` of `angle_to`, which loses precision near identity.
    fn dist(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        (a.coords - b.coords)
            .norm()
            .min((a.coords + b.coords).norm())
    }

    /// 200 Hz with jitter, one dropped sample and a 40 ms gap; up to 230 deg/s.
    fn track() -> (Vec<ImuSample>, GyroTrack) {
        let mut imu = Vec::new();
        let mut t_ns = 1_700_000_000_000_000_000i64;
        for k in 0..400 {
            t_ns += match k {
                57 => 10_000_000,
                200 => 40_000_000,
                _ => 5_000_000 + (k % 7) * 13_000 - 39_000,
            };
            let x = k as f64 * 0.03;
            imu.push(ImuSample {
                t: Stamp(t_ns),
                gyro_rad_s: Vector3::new(0.4 * x.sin(), 4.0 * (0.7 * x).cos(), 1.2),
                accel_raw: Vector3::new(0.0, 0.0, 1.0),
            });
        }
        let bias = Vector3::new(0.01, -0.02, 0.005);
        let tr = GyroTrack::new(&imu, &bias);
        (imu, tr)
    }

    #[test]
    fn interpolation_equals_slerp_and_the_index_equals_a_binary_search() {
        let (imu, tr) = track();
        let (t0, t1) = (imu[0].t.0 as f64, imu[imu.len() - 1].t.0 as f64);
        let mut worst: f64 = 0.0;
        for i in 0..=20_000 {
            let t = t0 + (t1 - t0) * i as f64 / 20_000.0;
            let exact = tr.t.partition_point(|&x| (x as f64) <= t);
            assert_eq!(tr.upper_index(t, t0, t1), exact, "at {t}");
            let k = exact.clamp(1, tr.t.len() - 1);
            let s = (t - tr.t[k - 1] as f64) / (tr.t[k] - tr.t[k - 1]) as f64;
            let slerp = tr.q[k - 1].slerp(&tr.q[k], s);
            worst = worst.max(dist(&tr.at(t).unwrap(), &slerp));
        }
        // Measured 4.7e-7 rad against nalgebra's slerp (which of the two loses the digits was
        // not pinned down); 1e-6 rad is 0.1 mm at 100 m range, far below what calibration
        // resolves.
        assert!(worst < 1e-6, "largest difference to slerp {worst} rad");
        // 1 ms outside (at 1.7e18 ns an f64 resolves only 256 ns)
        assert!(tr.at(t0 - 1e6).is_none() && tr.at(t1 + 1e6).is_none());
    }

    #[test]
    fn small_angle_exponential_matches_the_exact_one() {
        for &a in &[0.0, 1e-9, 1e-4, 3e-3, 0.0199, 0.0201, 0.3] {
            let phi = Vector3::new(0.6, -0.48, 0.64) * a;
            let d = dist(&exp_small(&phi), &exp_so3(&phi));
            assert!(d < 1e-14, "|phi| {a}: {d}");
            assert!((exp_small(&phi).quaternion().norm() - 1.0).abs() < 1e-14);
        }
    }
}
