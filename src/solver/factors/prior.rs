//! Prior on one variable: `r = S (x ⊟ x0)` (pose, velocity or bias priors).

use super::{dyn_mat, sqrt_information_diag};
use crate::geom::Pose;
use crate::imu::Bias;
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct PriorFactor {
    keys: [VarId; 1],
    mean: Value,
    /// `dim x dim` square-root information.
    sqrt_info: DMatrix<f64>,
}

impl PriorFactor {
    /// General prior; `None` when `sqrt_info` is not `dim x dim` for the value's tangent.
    pub fn new(key: VarId, mean: Value, sqrt_info: DMatrix<f64>) -> Option<Self> {
        (sqrt_info.nrows() == mean.dim() && sqrt_info.ncols() == mean.dim()).then_some(
            PriorFactor {
                keys: [key],
                mean,
                sqrt_info,
            },
        )
    }

    /// Pose prior with isotropic rotation (rad) and translation (m) standard deviations.
    pub fn pose(key: VarId, mean: Pose, sigma_rot_rad: f64, sigma_trans_m: f64) -> Option<Self> {
        let s = sqrt_information_diag(&[
            sigma_rot_rad,
            sigma_rot_rad,
            sigma_rot_rad,
            sigma_trans_m,
            sigma_trans_m,
            sigma_trans_m,
        ])?;
        PriorFactor::new(key, Value::Pose(mean), s)
    }

    /// Velocity (or any 3-vector) prior.
    pub fn vec3(key: VarId, mean: Vector3<f64>, sigma: f64) -> Option<Self> {
        PriorFactor::new(key, Value::Vec3(mean), sqrt_information_diag(&[sigma; 3])?)
    }

    /// Bias prior with gyro (rad/s) and accel (m/s^2) standard deviations.
    pub fn bias(key: VarId, mean: Bias, sigma_gyro: f64, sigma_accel: f64) -> Option<Self> {
        let s = sqrt_information_diag(&[
            sigma_gyro,
            sigma_gyro,
            sigma_gyro,
            sigma_accel,
            sigma_accel,
            sigma_accel,
        ])?;
        PriorFactor::new(key, Value::Bias(mean), s)
    }
}

impl Factor for PriorFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![self.mean.kind()]
    }
    fn dim(&self) -> usize {
        self.mean.dim()
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let x = values.first()?;
        if x.kind() != self.mean.kind() {
            return None;
        }
        let residual = &self.sqrt_info * x.local(&self.mean);
        let j = &self.sqrt_info * x.local_jacobian(&self.mean);
        Some(Linearization {
            residual,
            jacobians: vec![dyn_mat(&j)],
        })
    }
    fn name(&self) -> &'static str {
        "prior"
    }
}
