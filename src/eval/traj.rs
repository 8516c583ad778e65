//! Trajectory types used by evaluation. Poses are kept as raw rotation matrix + translation
//! (not `Isometry3`), because KITTI files hold matrices that are orthogonal only to ~1e-9 and
//! evo works on them as they are; forcing them onto SO(3) would move results by ~1e-7.

use nalgebra::{Matrix3, Vector3};

/// A rigid transform `a_from_b` as a 3×3 matrix and a translation: `p_a = r p_b + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Se3 {
    pub fn identity() -> Self {
        Se3 {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// The inverse under the assumption `r⁻¹ = rᵀ` (evo's `se3_inverse`).
    pub fn inverse(&self) -> Self {
        let r_inv = self.r.transpose();
        Se3 {
            r: r_inv,
            t: -(r_inv * self.t),
        }
    }

    /// Composition `self ∘ other`.
    pub fn compose(&self, other: &Se3) -> Self {
        Se3 {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// `self⁻¹ ∘ other`: `other` expressed in the frame of `self` (evo's `relative_se3`).
    pub fn relative(&self, other: &Se3) -> Self {
        self.inverse().compose(other)
    }

    /// From a `Pose` (unit quaternion + translation) of the rest of the library.
    pub fn from_pose(pose: &crate::geom::Pose) -> Self {
        Se3 {
            r: *pose.rotation.to_rotation_matrix().matrix(),
            t: pose.translation.vector,
        }
    }
}

/// A sequence of poses `world_from_body`, with time stamps in seconds when the format has them
/// (TUM, EuRoC, bags; KITTI only with a times file).
#[derive(Clone, Debug, Default)]
pub struct Trajectory {
    /// Where it came from (file name, or `file:topic`), for messages and reports.
    pub name: String,
    /// Seconds, parallel to `poses`; `None` when the format has no time.
    pub stamps_s: Option<Vec<f64>>,
    pub poses: Vec<Se3>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    pub fn positions(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        self.poses.iter().map(|p| p.t)
    }

    /// Keeps only the poses (and stamps) at `ids`, in that order (repeats allowed).
    pub fn select(&self, ids: &[usize]) -> Trajectory {
        let pick = |v: &[Se3]| ids.iter().filter_map(|&i| v.get(i).copied()).collect();
        Trajectory {
            name: self.name.clone(),
            stamps_s: self
                .stamps_s
                .as_ref()
                .map(|s| ids.iter().filter_map(|&i| s.get(i).copied()).collect()),
            poses: pick(&self.poses),
        }
    }

    /// Arc length of the positions in metres.
    pub fn path_length_m(&self) -> f64 {
        self.poses
            .windows(2)
            .map(|w| (w[1].t - w[0].t).norm())
            .sum()
    }
}
