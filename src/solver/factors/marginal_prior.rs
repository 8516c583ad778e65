//! The prior left by marginalization (see `solver::marginal`): `r = r0 + J0 (x ⊟ x0)` over the
//! kept variables, with `J0`, `r0` and the linearization point `x0` fixed at marginalization
//! time (first-estimate Jacobians), so the information the prior carries does not change as
//! the estimates move. The Jacobian w.r.t. the right perturbation of `x` is
//! `J0 * d(x ⊟ x0)/dx` (identity at `x0`; `Jr^-1` on pose rotations elsewhere).

use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug, PartialEq)]
pub struct MarginalPriorFactor {
    keys: Vec<VarId>,
    x0: Vec<Value>,
    /// `(offset, dim)` of each key's columns in `jacobian`.
    blocks: Vec<(usize, usize)>,
    jacobian: DMatrix<f64>,
    residual: DVector<f64>,
}

impl MarginalPriorFactor {
    /// `None` when the shapes do not match the values' tangent dimensions.
    pub fn new(
        keys: Vec<VarId>,
        x0: Vec<Value>,
        jacobian: DMatrix<f64>,
        residual: DVector<f64>,
    ) -> Option<Self> {
        let mut blocks = Vec::with_capacity(x0.len());
        let mut off = 0;
        for v in &x0 {
            blocks.push((off, v.dim()));
            off += v.dim();
        }
        let ok =
            keys.len() == x0.len() && jacobian.ncols() == off && jacobian.nrows() == residual.len();
        ok.then_some(MarginalPriorFactor {
            keys,
            x0,
            blocks,
            jacobian,
            residual,
        })
    }

    pub fn linearization_point(&self) -> &[Value] {
        &self.x0
    }

    /// `J0` (rows = rank of the marginal information).
    pub fn jacobian(&self) -> &DMatrix<f64> {
        &self.jacobian
    }

    /// The information `J0^T J0` the prior carries.
    pub fn information(&self) -> DMatrix<f64> {
        self.jacobian.transpose() * &self.jacobian
    }
}

impl Factor for MarginalPriorFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        self.x0.iter().map(|v| v.kind()).collect()
    }
    fn dim(&self) -> usize {
        self.residual.len()
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let mut r = self.residual.clone();
        let mut jacobians = Vec::with_capacity(self.keys.len());
        for ((x, x0), &(off, dim)) in values.iter().zip(&self.x0).zip(&self.blocks) {
            if x.kind() != x0.kind() {
                return None;
            }
            let j0 = self.jacobian.columns(off, dim);
            r += j0 * x.local(x0);
            jacobians.push(j0 * x.local_jacobian(x0));
        }
        (jacobians.len() == self.keys.len()).then_some(Linearization {
            residual: r,
            jacobians,
        })
    }
    fn name(&self) -> &'static str {
        "marginal_prior"
    }
}
