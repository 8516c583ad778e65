//! IMU initialization from the start of a recording: the accelerometer unit (for
//! `AccelUnit::Auto`), the gravity direction and the gyro bias from the quietest window.
//!
//! The start is often not perfectly still (a hand-held rig settling, a vehicle idling), so
//! instead of averaging the first N samples (LIO-Livox averages the first 31, anchors 3.A.10)
//! we slide a window of `window_s` over the first `search_s` seconds and use the window with
//! the lowest motion score `accel_std / |mean accel| + gyro_std` (accel noise relative to
//! gravity plus gyro noise in rad/s), and report how still it was.
//!
//! World frame: z up, gravity `(0, 0, -g)` with the rig's magnitude; the initial
//! `world_from_body` has roll and pitch from the mean specific force and yaw 0.

use super::types::{Bias, accel_scale};
use crate::calib::ImuCalib;
use crate::decode::ImuSample;
use crate::error::{Error, Result};
use crate::time::Stamp;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuInitParams {
    /// Length of the averaging window, s. One second gives a gyro-bias standard error of
    /// about `gyro_noise_density / sqrt(1 s)`, well below typical bias instability.
    pub window_s: f64,
    /// Only the first `search_s` seconds are searched for the quietest window.
    pub search_s: f64,
    /// Minimum number of samples in a window.
    pub min_samples: usize,
    /// A window is reported as still when both total standard deviations are below this many
    /// times what the rig's noise densities predict at the measured sample rate
    /// (`density * sqrt(rate) * sqrt(3)`), so no noise figure is repeated here.
    pub still_noise_factor: f64,
    /// With a known gravity magnitude the accelerometer bias along gravity is observable at rest
    /// (`|mean accel| - g`); the horizontal part is not (it tilts the gravity estimate).
    pub estimate_accel_bias_along_gravity: bool,
}

impl Default for ImuInitParams {
    fn default() -> Self {
        ImuInitParams {
            window_s: 1.0,
            search_s: 10.0,
            min_samples: 20,
            still_noise_factor: 3.0,
            estimate_accel_bias_along_gravity: true,
        }
    }
}

/// The initialization result.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuInit {
    /// Gravity-aligned body orientation at the window (yaw 0).
    pub world_from_body: UnitQuaternion<f64>,
    pub bias: Bias,
    /// Factor from raw accelerometer values to m/s^2 (the resolved `AccelUnit`).
    pub accel_scale: f64,
    pub window_start: Stamp,
    pub window_end: Stamp,
    pub samples_used: usize,
    /// Total (3-axis) standard deviations inside the window: how still it was.
    pub gyro_std_rad_s: f64,
    pub accel_std_m_s2: f64,
    /// Both standard deviations are below the `ImuInitParams` thresholds.
    pub still: bool,
}

/// Mean and total standard deviation of a window, from prefix sums.
#[derive(Clone, Copy, Debug)]
struct WindowStats {
    first: usize,
    count: usize,
    gyro_mean: Vector3<f64>,
    gyro_std: f64,
    accel_mean: Vector3<f64>,
    accel_std: f64,
}

impl WindowStats {
    fn score(&self) -> f64 {
        self.accel_std / self.accel_mean.norm().max(1e-12) + self.gyro_std
    }
}

/// Prefix sums of values and squared norms, offset by the first value against cancellation.
struct Prefix {
    offset: Vector3<f64>,
    sum: Vec<Vector3<f64>>,
    sq: Vec<f64>,
}

impl Prefix {
    fn new(values: impl Iterator<Item = Vector3<f64>>, offset: Vector3<f64>) -> Prefix {
        let mut sum = vec![Vector3::zeros()];
        let mut sq = vec![0.0];
        let (mut s, mut q) = (Vector3::zeros(), 0.0);
        for v in values {
            let d = v - offset;
            s += d;
            q += d.norm_squared();
            sum.push(s);
            sq.push(q);
        }
        Prefix { offset, sum, sq }
    }

    /// Mean and total standard deviation over `[i, j)` (`i < j <= len`).
    fn stats(&self, i: usize, j: usize) -> (Vector3<f64>, f64) {
        let n = (j - i) as f64;
        let (Some(sj), Some(si), Some(qj), Some(qi)) = (
            self.sum.get(j),
            self.sum.get(i),
            self.sq.get(j),
            self.sq.get(i),
        ) else {
            return (self.offset, f64::INFINITY);
        };
        let mean = (sj - si) / n;
        let var = ((qj - qi) / n - mean.norm_squared()).max(0.0);
        (mean + self.offset, var.sqrt())
    }
}

/// Initializes from decoded samples (sorted by time, accelerations still raw, stamps as
/// decoded). The times are only used for window lengths; the window is reported with the
/// rig's IMU offset applied, like [`super::to_measurements`].
pub fn initialize(
    samples: &[ImuSample],
    calib: &ImuCalib,
    params: &ImuInitParams,
) -> Result<ImuInit> {
    let span = search_span(samples, params)?;
    let best = quietest_window(span, params)?;
    let window = span
        .get(best.first..best.first + best.count)
        .unwrap_or(span);
    let scale = accel_scale(calib.accel_unit, calib.gravity_m_s2, window)?;
    let rot = calib.body_from_imu.rotation;
    let accel = rot * (best.accel_mean * scale);
    let gyro = rot * best.gyro_mean;
    let accel_std = best.accel_std * scale;
    let along = if params.estimate_accel_bias_along_gravity {
        (accel.norm() - calib.gravity_m_s2) * accel.normalize()
    } else {
        Vector3::zeros()
    };
    let (first, last) = window_times(span, &best);
    let (gyro_limit, accel_limit) = still_limits(calib, first, last, best.count, params);
    Ok(ImuInit {
        world_from_body: gravity_aligned(&accel),
        bias: Bias { gyro, accel: along },
        accel_scale: scale,
        window_start: first.offset_secs(calib.time_offset_s),
        window_end: last.offset_secs(calib.time_offset_s),
        samples_used: best.count,
        gyro_std_rad_s: best.gyro_std,
        accel_std_m_s2: accel_std,
        still: best.gyro_std <= gyro_limit && accel_std <= accel_limit,
    })
}

/// Stillness limits from the rig's noise densities and the window's measured rate.
fn still_limits(
    calib: &ImuCalib,
    first: Stamp,
    last: Stamp,
    count: usize,
    params: &ImuInitParams,
) -> (f64, f64) {
    let span_s = last.secs_since(first);
    let rate_hz = if span_s > 0.0 && count > 1 {
        (count - 1) as f64 / span_s
    } else {
        calib.rate_hz
    };
    let k = params.still_noise_factor * (3.0 * rate_hz.max(0.0)).sqrt();
    (
        k * calib.noise.gyro_noise_density,
        k * calib.noise.accel_noise_density,
    )
}

fn window_times(span: &[ImuSample], w: &WindowStats) -> (Stamp, Stamp) {
    let first = span.get(w.first).map(|s| s.t).unwrap_or_default();
    let last = span
        .get(w.first + w.count - 1)
        .map(|s| s.t)
        .unwrap_or(first);
    (first, last)
}

/// The finite, time-ordered samples of the first `search_s` seconds.
fn search_span<'a>(samples: &'a [ImuSample], params: &ImuInitParams) -> Result<&'a [ImuSample]> {
    if let Some(w) = samples.windows(2).find(|w| w[1].t < w[0].t) {
        return Err(Error::Input(format!(
            "IMU samples out of order at {} (after {})",
            w[1].t, w[0].t
        )));
    }
    let Some(t0) = samples.first().map(|s| s.t) else {
        return Err(Error::Input("IMU initialization: no IMU samples".into()));
    };
    let limit = t0.offset_secs(params.search_s);
    let n = samples.partition_point(|s| s.t <= limit);
    let span = samples.get(..n).unwrap_or(samples);
    let finite = |s: &ImuSample| {
        s.gyro_rad_s
            .iter()
            .chain(s.accel_raw.iter())
            .all(|x| x.is_finite())
    };
    if let Some(bad) = span.iter().find(|s| !finite(s)) {
        return Err(Error::Input(format!(
            "IMU initialization: non-finite sample at {}",
            bad.t
        )));
    }
    if span.len() < params.min_samples.max(2) {
        return Err(Error::Input(format!(
            "IMU initialization needs at least {} samples in the first {} s, got {}",
            params.min_samples.max(2),
            params.search_s,
            span.len()
        )));
    }
    Ok(span)
}

/// Slides the window over `span`; the first window with the lowest score wins (deterministic).
fn quietest_window(span: &[ImuSample], params: &ImuInitParams) -> Result<WindowStats> {
    let g0 = span.first().map(|s| s.gyro_rad_s).unwrap_or_default();
    let a0 = span.first().map(|s| s.accel_raw).unwrap_or_default();
    let gyro = Prefix::new(span.iter().map(|s| s.gyro_rad_s), g0);
    let accel = Prefix::new(span.iter().map(|s| s.accel_raw), a0);
    let min_n = params.min_samples.max(2);
    let mut best: Option<WindowStats> = None;
    let mut j = 0;
    for (i, s) in span.iter().enumerate() {
        let t_end = s.t.offset_secs(params.window_s);
        while j < span.len() && span.get(j).is_some_and(|x| x.t < t_end) {
            j += 1;
        }
        let full = j < span.len() || i == 0;
        if !full || j - i < min_n {
            continue;
        }
        let w = window_stats(&gyro, &accel, i, j);
        if best.is_none_or(|b| w.score() < b.score()) {
            best = Some(w);
        }
    }
    best.ok_or_else(|| {
        Error::Input(format!(
            "IMU initialization: no window with {min_n} samples"
        ))
    })
}

fn window_stats(gyro: &Prefix, accel: &Prefix, i: usize, j: usize) -> WindowStats {
    let (gyro_mean, gyro_std) = gyro.stats(i, j);
    let (accel_mean, accel_std) = accel.stats(i, j);
    WindowStats {
        first: i,
        count: j - i,
        gyro_mean,
        gyro_std,
        accel_mean,
        accel_std,
    }
}

/// `world_from_body` with yaw 0 such that the mean specific force points along world +z
/// (at rest the accelerometer measures `-g` in the body frame, i.e. "up").
pub fn gravity_aligned(accel_mean_body: &Vector3<f64>) -> UnitQuaternion<f64> {
    let a = accel_mean_body;
    let roll = a.y.atan2(a.z);
    let pitch = (-a.x).atan2((a.y * a.y + a.z * a.z).sqrt());
    UnitQuaternion::from_euler_angles(roll, pitch, 0.0)
}
