//! Variables on manifolds, keyed by [`VarId`], with right-perturbation retraction.
//!
//! | kind | tangent (order) | retraction `x ⊞ d` | local `x ⊟ x0` |
//! |---|---|---|---|
//! | `Pose` | `[dtheta, dt]` (6) | `R Exp(dtheta)`, `t + R dt` | `[Log(R0^T R), R0^T (t - t0)]` |
//! | `Vec3` | 3 | `v + d` | `v - v0` |
//! | `Bias` | `[dbg, dba]` (6) | additive | additive |
//!
//! Both parts of a pose are perturbed in the body frame, as `docs/CONVENTIONS.md` prescribes:
//! `(R, t) ⊞ (dθ, dt) = (R Exp(dθ), t + R dt)` (the rotation and translation perturbations are
//! decoupled, i.e. SO(3) x R^3 with a body-frame translation step, not the SE(3) exponential).

use crate::geom::Pose;
use crate::geom::lie::{exp_so3, log_so3, right_jacobian_inv_so3};
use crate::imu::Bias;
use nalgebra::{DMatrix, DVector, Translation3, Vector3, Vector6};

/// Key of a variable. Variables are ordered by id in every linear system (deterministic).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct VarId(pub u64);

/// The kind of a variable (what a factor expects at each of its keys).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarKind {
    Pose,
    Vec3,
    Bias,
}

/// A variable's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Pose(Pose),
    Vec3(Vector3<f64>),
    Bias(Bias),
}

impl Value {
    pub fn kind(&self) -> VarKind {
        match self {
            Value::Pose(_) => VarKind::Pose,
            Value::Vec3(_) => VarKind::Vec3,
            Value::Bias(_) => VarKind::Bias,
        }
    }

    /// Tangent dimension.
    pub fn dim(&self) -> usize {
        match self {
            Value::Pose(_) | Value::Bias(_) => 6,
            Value::Vec3(_) => 3,
        }
    }

    pub fn as_pose(&self) -> Option<&Pose> {
        match self {
            Value::Pose(p) => Some(p),
            _ => None,
        }
    }

    pub fn as_vec3(&self) -> Option<&Vector3<f64>> {
        match self {
            Value::Vec3(v) => Some(v),
            _ => None,
        }
    }

    pub fn as_bias(&self) -> Option<&Bias> {
        match self {
            Value::Bias(b) => Some(b),
            _ => None,
        }
    }

    /// `self ⊞ d`; `d` shorter than [`Value::dim`] is padded with zeros.
    pub fn retract(&self, d: &[f64]) -> Value {
        let at = |k: usize| d.get(k).copied().unwrap_or(0.0);
        let v3 = |o: usize| Vector3::new(at(o), at(o + 1), at(o + 2));
        match self {
            Value::Pose(p) => Value::Pose(Pose::from_parts(
                Translation3::from(p.translation.vector + p.rotation * v3(3)),
                p.rotation * exp_so3(&v3(0)),
            )),
            Value::Vec3(v) => Value::Vec3(v + v3(0)),
            Value::Bias(b) => Value::Bias(Bias {
                gyro: b.gyro + v3(0),
                accel: b.accel + v3(3),
            }),
        }
    }

    /// `self ⊟ x0`: the tangent vector `d` with `x0 ⊞ d = self` (zeros of `x0.dim()` when the
    /// kinds differ).
    pub fn local(&self, x0: &Value) -> DVector<f64> {
        match (self, x0) {
            (Value::Pose(p), Value::Pose(p0)) => {
                let r = log_so3(&(p0.rotation.inverse() * p.rotation));
                let t = p0.rotation.inverse() * (p.translation.vector - p0.translation.vector);
                DVector::from_iterator(6, r.iter().chain(t.iter()).copied())
            }
            (Value::Vec3(v), Value::Vec3(v0)) => DVector::from_column_slice((v - v0).as_slice()),
            (Value::Bias(b), Value::Bias(b0)) => {
                let d: Vector6<f64> = b.to_vector() - b0.to_vector();
                DVector::from_column_slice(d.as_slice())
            }
            _ => DVector::zeros(x0.dim()),
        }
    }

    /// `d (self ⊞ e) ⊟ x0 / d e` at `e = 0` (identity except for poses:
    /// `diag(Jr^-1(Log(R0^T R)), R0^T R)`).
    pub fn local_jacobian(&self, x0: &Value) -> DMatrix<f64> {
        let mut j = DMatrix::identity(self.dim(), self.dim());
        if let (Value::Pose(p), Value::Pose(p0)) = (self, x0) {
            let r = log_so3(&(p0.rotation.inverse() * p.rotation));
            j.view_mut((0, 0), (3, 3))
                .copy_from(&right_jacobian_inv_so3(&r));
            let rel = (p0.rotation.inverse() * p.rotation)
                .to_rotation_matrix()
                .into_inner();
            j.view_mut((3, 3), (3, 3)).copy_from(&rel);
        }
        j
    }
}
