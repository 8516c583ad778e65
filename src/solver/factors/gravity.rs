//! The known magnitude of the gravity variable: `r = (|g| - g0) / sigma`, one row. With it the
//! window estimates only the direction of gravity (2 degrees of freedom); the magnitude is the
//! rig's `gravity_m_s2`.

use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug, PartialEq)]
pub struct GravityMagnitudeFactor {
    keys: [VarId; 1],
    magnitude_m_s2: f64,
    sigma_m_s2: f64,
}

impl GravityMagnitudeFactor {
    /// `None` unless both numbers are positive and finite.
    pub fn new(key: VarId, magnitude_m_s2: f64, sigma_m_s2: f64) -> Option<Self> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        (ok(magnitude_m_s2) && ok(sigma_m_s2)).then_some(GravityMagnitudeFactor {
            keys: [key],
            magnitude_m_s2,
            sigma_m_s2,
        })
    }
}

impl Factor for GravityMagnitudeFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Vec3]
    }
    fn dim(&self) -> usize {
        1
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let g = values.first()?.as_vec3()?;
        let n = g.norm();
        if n <= 0.0 {
            return None;
        }
        let r = (n - self.magnitude_m_s2) / self.sigma_m_s2;
        let j = g.transpose() / (n * self.sigma_m_s2);
        Some(Linearization {
            residual: DVector::from_element(1, r),
            jacobians: vec![DMatrix::from_row_slice(1, 3, j.as_slice())],
        })
    }
    fn name(&self) -> &'static str {
        "gravity_magnitude"
    }
}
