//! Stationary-segment detection from the IMU: windows in which the gyro and accelerometer barely
//! vary. The calibration accumulates LiDAR frames only inside such a segment (the paper's static
//! start-up phase, sec. III-B), because the frames are stacked without motion compensation.

use crate::decode::ImuSample;
use crate::time::Stamp;
use serde::{Deserialize, Serialize};

/// Thresholds of [`detect`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StationaryParams {
    /// Sliding-window length, seconds.
    pub window_s: f64,
    /// Largest per-axis gyro standard deviation in a still window, rad/s (noise at 200 Hz of a
    /// MEMS gyro is about 0.01 rad/s).
    pub gyro_std_max_rad_s: f64,
    /// Largest mean gyro magnitude in a still window (bias plus slow rotation), rad/s.
    pub gyro_mean_max_rad_s: f64,
    /// Largest per-axis accelerometer standard deviation in a still window, m/s^2.
    pub accel_std_max_m_s2: f64,
    /// Shortest segment worth using, seconds.
    pub min_duration_s: f64,
}

impl Default for StationaryParams {
    fn default() -> Self {
        Self {
            window_s: 0.5,
            gyro_std_max_rad_s: 0.03,
            gyro_mean_max_rad_s: 0.05,
            accel_std_max_m_s2: 0.25,
            min_duration_s: 1.0,
        }
    }
}

/// A time interval `[start, end]` in the IMU clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    pub start: Stamp,
    pub end: Stamp,
}

impl Segment {
    pub fn duration_s(&self) -> f64 {
        (self.end.0 - self.start.0) as f64 * 1e-9
    }

    pub fn contains(&self, t: Stamp) -> bool {
        t >= self.start && t <= self.end
    }
}

/// Prefix sums of x and x^2 for six channels (gyro xyz, accel xyz in m/s^2).
struct Prefix {
    s: Vec<[f64; 6]>,
    s2: Vec<[f64; 6]>,
}

impl Prefix {
    fn new(imu: &[ImuSample], accel_scale: f64) -> Self {
        let mut s = vec![[0.0; 6]];
        let mut s2 = vec![[0.0; 6]];
        for m in imu {
            let v = [
                m.gyro_rad_s.x,
                m.gyro_rad_s.y,
                m.gyro_rad_s.z,
                m.accel_raw.x * accel_scale,
                m.accel_raw.y * accel_scale,
                m.accel_raw.z * accel_scale,
            ];
            let (mut a, mut b) = (
                *s.last().unwrap_or(&[0.0; 6]),
                *s2.last().unwrap_or(&[0.0; 6]),
            );
            for k in 0..6 {
                a[k] += v[k];
                b[k] += v[k] * v[k];
            }
            s.push(a);
            s2.push(b);
        }
        Self { s, s2 }
    }

    /// Means and standard deviations of samples `i..j`.
    fn stats(&self, i: usize, j: usize) -> Option<([f64; 6], [f64; 6])> {
        let (a, b, a0, b0) = (
            self.s.get(j)?,
            self.s2.get(j)?,
            self.s.get(i)?,
            self.s2.get(i)?,
        );
        let n = (j - i) as f64;
        let mut mean = [0.0; 6];
        let mut std = [0.0; 6];
        for k in 0..6 {
            mean[k] = (a[k] - a0[k]) / n;
            std[k] = ((b[k] - b0[k]) / n - mean[k] * mean[k]).max(0.0).sqrt();
        }
        Some((mean, std))
    }
}

fn still(mean: &[f64; 6], std: &[f64; 6], p: &StationaryParams) -> bool {
    let gyro_mean = (mean[0].powi(2) + mean[1].powi(2) + mean[2].powi(2)).sqrt();
    std[..3].iter().all(|&s| s <= p.gyro_std_max_rad_s)
        && std[3..].iter().all(|&s| s <= p.accel_std_max_m_s2)
        && gyro_mean <= p.gyro_mean_max_rad_s
}

/// Still segments (sorted, disjoint, each at least `min_duration_s` long). `imu` must be sorted by
/// time; `accel_scale` converts the recorded acceleration to m/s^2.
pub fn detect(imu: &[ImuSample], accel_scale: f64, p: &StationaryParams) -> Vec<Segment> {
    let prefix = Prefix::new(imu, accel_scale);
    let win_ns = (p.window_s * 1e9) as i64;
    let mut out: Vec<Segment> = Vec::new();
    let mut j = 0;
    for (i, m) in imu.iter().enumerate() {
        j = j.max(i + 1);
        while j < imu.len() && imu[j].t.0 - m.t.0 <= win_ns {
            j += 1;
        }
        if imu[j - 1].t.0 - m.t.0 < win_ns / 2 || j - i < 3 {
            continue;
        }
        let Some((mean, std)) = prefix.stats(i, j) else {
            continue;
        };
        if still(&mean, &std, p) {
            let seg = Segment {
                start: m.t,
                end: imu[j - 1].t,
            };
            match out.last_mut() {
                Some(last) if seg.start <= last.end => last.end = last.end.max(seg.end),
                _ => out.push(seg),
            }
        }
    }
    out.retain(|s| s.duration_s() >= p.min_duration_s);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn finds_the_still_start_and_not_the_motion() {
        let mut imu = Vec::new();
        for k in 0..2000 {
            let t = k as f64 * 0.005;
            let moving = t >= 3.0;
            let w = if moving {
                0.5 * (3.0 * t).sin()
            } else {
                0.002 * (k % 3) as f64
            };
            imu.push(ImuSample {
                t: Stamp((t * 1e9) as i64),
                gyro_rad_s: Vector3::new(0.001, w, 0.0),
                accel_raw: Vector3::new(
                    0.0,
                    0.0,
                    1.0 + if moving { 0.2 * (5.0 * t).cos() } else { 0.0 },
                ),
            });
        }
        let segs = detect(&imu, 9.80665, &StationaryParams::default());
        assert_eq!(segs.len(), 1);
        assert_eq!(segs[0].start, Stamp(0));
        assert!(
            (segs[0].end.0 as f64 * 1e-9 - 3.0).abs() < 0.3,
            "{:?}",
            segs[0]
        );
    }
}
