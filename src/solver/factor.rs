//! The factor interface and robust kernels.

use super::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A whitened residual and its Jacobians, one `dim x var_dim` block per key (in key order),
/// w.r.t. the right-perturbation tangent of each variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Linearization {
    pub residual: DVector<f64>,
    pub jacobians: Vec<DMatrix<f64>>,
}

/// A residual block. Residuals are already whitened (multiplied by the square root of the
/// information), so the cost is `1/2 rho(|r|^2)` with the factor's robust kernel `rho`.
pub trait Factor: Send + Sync + std::fmt::Debug {
    /// The connected variables, in the order `linearize` expects their values.
    fn keys(&self) -> &[VarId];
    /// The kind expected at each key (checked when the factor is added).
    fn kinds(&self) -> Vec<VarKind>;
    /// Residual dimension.
    fn dim(&self) -> usize;
    /// Residual and analytic Jacobians at `values` (same order as `keys`); `None` when a value
    /// has the wrong kind.
    fn linearize(&self, values: &[&Value]) -> Option<Linearization>;
    /// Residual only (defaults to `linearize`; override when cheaper).
    fn residual(&self, values: &[&Value]) -> Option<DVector<f64>> {
        self.linearize(values).map(|l| l.residual)
    }
    /// A short name for reports.
    fn name(&self) -> &'static str;
}

/// Robust kernel on the squared whitened residual `s = |r|^2`; cost `1/2 rho(s)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Quadratic up to `|r| = delta`, linear beyond.
    Huber { delta: f64 },
    /// `c^2 log(1 + s / c^2)`: outliers' influence decays (LiLi-OM uses c = 1 on LiDAR terms).
    Cauchy { scale: f64 },
}

impl Loss {
    /// `(rho(s), rho'(s))`.
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Huber { delta } => {
                let d2 = delta * delta;
                if s <= d2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * delta * r - d2, delta / r)
                }
            }
            Loss::Cauchy { scale } => {
                let c2 = scale * scale;
                (c2 * (1.0 + s / c2).ln(), 1.0 / (1.0 + s / c2))
            }
        }
    }
}

/// `rho(s)` and the IRLS weight `sqrt(rho'(s))` applied to residual and Jacobians.
pub fn robust_weight(loss: Option<&Loss>, s: f64) -> (f64, f64) {
    match loss {
        None => (s, 1.0),
        Some(l) => {
            let (rho, d) = l.evaluate(s);
            (rho, d.max(0.0).sqrt())
        }
    }
}
