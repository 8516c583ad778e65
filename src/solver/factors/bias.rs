//! Bias random walk between consecutive states: `r = S (b_j - b_i)` with
//! `S = diag(1 / (sigma_bg_w sqrt(dt)), 1 / (sigma_ba_w sqrt(dt)))` from the rig's continuous
//! random-walk densities (Forster eq. 47-48).

use super::{dyn_mat, sqrt_information_diag};
use crate::calib::ImuNoise;
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug, PartialEq)]
pub struct BiasRandomWalkFactor {
    keys: [VarId; 2],
    sqrt_info: DMatrix<f64>,
}

impl BiasRandomWalkFactor {
    /// `None` when `dt_s` or the noise densities are not positive.
    pub fn new(bias_i: VarId, bias_j: VarId, noise: &ImuNoise, dt_s: f64) -> Option<Self> {
        let sg = noise.gyro_random_walk * dt_s.max(0.0).sqrt();
        let sa = noise.accel_random_walk * dt_s.max(0.0).sqrt();
        let sqrt_info = sqrt_information_diag(&[sg, sg, sg, sa, sa, sa])?;
        Some(BiasRandomWalkFactor {
            keys: [bias_i, bias_j],
            sqrt_info,
        })
    }
}

impl Factor for BiasRandomWalkFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Bias, VarKind::Bias]
    }
    fn dim(&self) -> usize {
        6
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let (bi, bj) = (values.first()?.as_bias()?, values.get(1)?.as_bias()?);
        let d = bj.to_vector() - bi.to_vector();
        let r = &self.sqrt_info * DVector::from_column_slice(d.as_slice());
        Some(Linearization {
            residual: r,
            jacobians: vec![-dyn_mat(&self.sqrt_info), dyn_mat(&self.sqrt_info)],
        })
    }
    fn name(&self) -> &'static str {
        "bias_random_walk"
    }
}
