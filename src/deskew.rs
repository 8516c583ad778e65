//! Motion compensation: every point is moved to the sweep's reference time (its end) using the
//! body motion during the sweep, evaluated at the point's own time.
//!
//! For a point `p_l` measured at time `t` by LiDAR `l`:
//! `p_l(end) = lidar_from_body * end_from_body(t) * body_from_lidar * p_l(t)`,
//! where `end_from_body(t)` is the body pose at `t` expressed in the body frame at the sweep end
//! (from IMU propagation, or constant velocity without an IMU).

use crate::decode::LidarPoint;
use crate::geom::Pose;
use crate::geom::pose::interpolate;
use crate::time::Stamp;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the motion during a sweep is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeskewMode {
    /// Rotation and translation propagated from the IMU (needs an IMU).
    Imu,
    /// Constant velocity from the last two pose estimates.
    ConstantVelocity,
    /// No motion compensation.
    Off,
}

/// Largest `[deskew] state_lag_sweeps`: more overlap than a few sweeps buys nothing (the
/// front end is one stage) and only lengthens the IMU span each deskew integrates.
pub const MAX_STATE_LAG_SWEEPS: usize = 4;

/// `[deskew]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeskewParams {
    pub mode: DeskewMode,
    /// Resolution of the motion table the points are interpolated from.
    pub table_step_s: f64,
    /// Sweep `j` is deskewed from the motion state after sweep `j - 1 - state_lag_sweeps`,
    /// carried forward by the IMU, so its deskew and features can run while the estimator
    /// solves the sweeps in between (`pipeline::front_end`). 0 (the default): from the
    /// previous sweep's state, no overlap; on 2 cores a lag of 1 saved ~5 % of the wall time
    /// and moved the accuracy both ways (docs/benchmarks.md, sixteenth session).
    pub state_lag_sweeps: usize,
}

impl Default for DeskewParams {
    fn default() -> Self {
        DeskewParams {
            mode: DeskewMode::Imu,
            table_step_s: 0.002,
            state_lag_sweeps: 0,
        }
    }
}

/// Body poses over a time span on a uniform grid, relative to the body at the span's end.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionTable {
    t0: Stamp,
    step_ns: i64,
    end_from_body: Vec<Pose>,
}

/// Points processed per rayon task; fixed so results do not depend on the thread count.
const CHUNK: usize = 4096;

impl MotionTable {
    /// Samples `end_from_body(t)` on `[t0, t1]` every `step_s` (both ends included).
    pub fn from_fn(t0: Stamp, t1: Stamp, step_s: f64, f: impl Fn(Stamp) -> Pose) -> Self {
        let step_ns = ((step_s * 1e9).round() as i64).max(1_000);
        let span = (t1.0 - t0.0).max(0);
        let n = (span / step_ns + 2) as usize;
        let end_from_body = (0..n)
            .map(|i| f(Stamp(t0.0 + i as i64 * step_ns)))
            .collect();
        MotionTable {
            t0,
            step_ns,
            end_from_body,
        }
    }

    /// No motion: every point stays where it was measured.
    pub fn identity(t: Stamp) -> Self {
        MotionTable {
            t0: t,
            step_ns: 1_000_000,
            end_from_body: vec![Pose::identity()],
        }
    }

    /// Constant velocity over `[start, end]`, given the body motion over the sweep
    /// (`start_from_end`: the end pose in the start frame).
    pub fn constant_velocity(start: Stamp, end: Stamp, start_from_end: &Pose, step_s: f64) -> Self {
        let span = end.0.saturating_sub(start.0).max(1) as f64;
        let end_from_start = start_from_end.inverse();
        MotionTable::from_fn(start, end, step_s, |t| {
            let s = t.0.saturating_sub(start.0) as f64 / span;
            // Pose at t in the start frame, then into the end frame.
            end_from_start * interpolate(&Pose::identity(), start_from_end, s)
        })
    }

    /// `self(t) * other(t)^-1` on this table's grid: moves a point that `other` deskewed to
    /// where `self` would have put it (both tables in the same frame).
    pub fn relative_to(&self, other: &MotionTable) -> MotionTable {
        let end_from_body = self
            .end_from_body
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let t = Stamp(self.t0.0.saturating_add(i as i64 * self.step_ns));
                e * other.end_from_body_at(t).inverse()
            })
            .collect();
        MotionTable {
            t0: self.t0,
            step_ns: self.step_ns,
            end_from_body,
        }
    }

    /// `end_from_body(t)`; clamped to the table's span (points slightly outside it keep the
    /// nearest pose rather than being extrapolated).
    pub fn end_from_body_at(&self, t: Stamp) -> Pose {
        let (i, frac) = self.locate(t);
        match (self.end_from_body.get(i), self.end_from_body.get(i + 1)) {
            (Some(a), Some(b)) => interpolate(a, b, frac),
            (Some(a), None) => *a,
            _ => Pose::identity(),
        }
    }

    /// Table index at or before `t` (clamped) and the fraction of the step after it.
    fn locate(&self, t: Stamp) -> (usize, f64) {
        let last = self.end_from_body.len().saturating_sub(1);
        let rel = (t.0 - self.t0.0).max(0);
        let i = ((rel / self.step_ns) as usize).min(last);
        let frac = ((rel - i as i64 * self.step_ns) as f64 / self.step_ns as f64).clamp(0.0, 1.0);
        (i, frac)
    }
}

/// `lidar_end_from_lidar_t` at one table time, as rotation matrix and translation.
#[derive(Clone, Copy)]
struct Affine {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl Affine {
    fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }
}

/// Moves `points` (LiDAR frame, measured at their own times) to the sweep reference time.
///
/// The transform is evaluated at the table times once per sweep; a point between two table
/// times gets the linear blend of the two transformed positions. Against interpolating the pose
/// on the manifold this differs by about `theta^2 / 8` times the range, `theta` the rotation of
/// one table step: at 2 ms steps and 200 deg/s, 0.6 mm at 100 m.
pub fn deskew_points(points: &mut [LidarPoint], body_from_lidar: &Pose, motion: &MotionTable) {
    let lidar_from_body = body_from_lidar.inverse();
    let table: Vec<Affine> = motion
        .end_from_body
        .iter()
        .map(|end_from_body| {
            let m = lidar_from_body * end_from_body * body_from_lidar;
            Affine {
                r: m.rotation.to_rotation_matrix().into_inner(),
                t: m.translation.vector,
            }
        })
        .collect();
    points.par_chunks_mut(CHUNK).for_each(|chunk| {
        for p in chunk {
            let (i, frac) = motion.locate(p.t);
            let x = p.position();
            let q = match (table.get(i), table.get(i + 1)) {
                (Some(a), Some(b)) => a.apply(&x) * (1.0 - frac) + b.apply(&x) * frac,
                (Some(a), None) => a.apply(&x),
                _ => x,
            };
            p.xyz = [q.x as f32, q.y as f32, q.z as f32];
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pose::pose_from_xyz_quat_xyzw;
    use nalgebra::{Point3, UnitQuaternion, Vector3};

    const MS: i64 = 1_000_000;

    /// A sensor turning at `w` rad/s about z while moving at `v` m/s along x observes a fixed
    /// world point; after deskew every measurement must land on the point seen from the end pose.
    #[test]
    fn deskew_recovers_a_static_point_under_rotation_and_translation() {
        let (w, v) = (1.2_f64, 2.0_f64);
        let world_from_body = |t_s: f64| {
            Pose::from_parts(
                nalgebra::Translation3::new(v * t_s, 0.0, 0.0),
                UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, w * t_s)),
            )
        };
        let body_from_lidar =
            pose_from_xyz_quat_xyzw([0.1, -0.05, 0.2], [0.0, 0.0, 0.0871557, 0.9961947]);
        let landmark = Point3::new(5.0, 3.0, 1.0);
        let end_s = 0.1;
        let world_from_end = world_from_body(end_s);
        let motion = MotionTable::from_fn(Stamp(0), Stamp(100 * MS), 0.001, |t| {
            world_from_end.inverse() * world_from_body(t.0 as f64 * 1e-9)
        });
        let mut points: Vec<LidarPoint> = (0..=100)
            .map(|i| {
                let t_s = i as f64 * 1e-3;
                let world_from_lidar = world_from_body(t_s) * body_from_lidar;
                let p = world_from_lidar.inverse() * landmark;
                LidarPoint {
                    xyz: [p.x as f32, p.y as f32, p.z as f32],
                    intensity: 0.0,
                    t: Stamp(i * MS),
                    ring: 0,
                }
            })
            .collect();
        deskew_points(&mut points, &body_from_lidar, &motion);
        let expected = (world_from_end * body_from_lidar).inverse() * landmark;
        for p in &points {
            let err = (Point3::from(p.position()) - expected).norm();
            assert!(err < 2e-5, "deskew error {err} m");
        }
        // Without deskew the first point is off by the motion over the sweep (decimetres).
        let first = (world_from_body(0.0) * body_from_lidar).inverse() * landmark;
        assert!((first - expected).norm() > 0.1);
    }

    #[test]
    fn constant_velocity_table_matches_its_endpoints() {
        let start_from_end =
            pose_from_xyz_quat_xyzw([1.0, 0.0, 0.0], [0.0, 0.0, 0.0998334, 0.9950042]);
        let m = MotionTable::constant_velocity(Stamp(0), Stamp(100 * MS), &start_from_end, 0.002);
        let at_end = m.end_from_body_at(Stamp(100 * MS));
        assert!(at_end.translation.vector.norm() < 1e-9 && at_end.rotation.angle() < 1e-9);
        let at_start = m.end_from_body_at(Stamp(0));
        let diff = at_start * start_from_end;
        assert!(diff.translation.vector.norm() < 1e-9 && diff.rotation.angle() < 1e-9);
    }
}
