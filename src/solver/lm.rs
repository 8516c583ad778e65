//! Levenberg-Marquardt on the manifold (Madsen, Nielsen & Tingleff, "Methods for non-linear
//! least squares problems", 2004: Marquardt diagonal damping, gain-ratio update of lambda).

use super::linear::{
    Assembled, FactorBlocks, LinearSolver, Solver, assemble, damping, dense_hessian,
};
use super::problem::{Layout, Problem};
use super::variable::{Value, VarId};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmParams {
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub function_tolerance: f64,
    /// Stop when the largest gradient component is below this.
    pub gradient_tolerance: f64,
    /// Stop when `|dx| <= step_tolerance * (|x| + step_tolerance)`.
    pub step_tolerance: f64,
    pub initial_lambda: f64,
    /// Give up when lambda exceeds this (no descent direction found).
    pub max_lambda: f64,
    /// Floor of the damped diagonal (Ceres' `min_lm_diagonal` plays the same role).
    pub min_diagonal: f64,
    pub linear_solver: LinearSolver,
    /// `Auto` uses the dense solver up to this many tangent dimensions.
    pub dense_max_dim: usize,
}

impl Default for LmParams {
    fn default() -> Self {
        LmParams {
            max_iterations: 50,
            function_tolerance: 1e-10,
            gradient_tolerance: 1e-12,
            step_tolerance: 1e-12,
            initial_lambda: 1e-4,
            max_lambda: 1e16,
            min_diagonal: 1e-6,
            linear_solver: LinearSolver::Auto,
            dense_max_dim: 400,
        }
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    FunctionTolerance,
    GradientTolerance,
    StepTolerance,
    MaxIterations,
    /// Lambda grew past `max_lambda` without an accepted step.
    LambdaTooLarge,
    /// Nothing to optimize (no free variables or no factors).
    NothingToDo,
}

/// The convergence report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    pub iterations: usize,
    pub initial_cost: f64,
    pub final_cost: f64,
    pub converged: bool,
    pub termination: Termination,
}

impl Problem {
    /// Minimizes the total cost over the free variables (in place).
    pub fn solve(&mut self, params: &LmParams) -> Result<SolveReport> {
        let layout = self.layout();
        let initial_cost = self.cost()?;
        if layout.dim == 0 || self.factors().is_empty() {
            let t = Termination::NothingToDo;
            return Ok(report(0, initial_cost, initial_cost, t));
        }
        let blocks = factor_blocks(self, &layout);
        let mut sys = self.assemble_with(&blocks, layout.dim)?;
        let solver = Solver::new(params.linear_solver, &layout, &sys, params.dense_max_dim)
            .ok_or_else(|| {
                Error::Input("solver: could not analyse the Hessian structure".into())
            })?;
        let mut st = LmState {
            lambda: params.initial_lambda,
            nu: 2.0,
            cost: initial_cost,
        };
        for it in 0..params.max_iterations {
            if sys.grad.amax() <= params.gradient_tolerance {
                return Ok(report(
                    it,
                    initial_cost,
                    st.cost,
                    Termination::GradientTolerance,
                ));
            }
            let stop = match self.lm_step(&layout, &solver, &sys, &mut st, params)? {
                Step::Accepted { converged } => converged,
                Step::GaveUp => Some(Termination::LambdaTooLarge),
            };
            if let Some(t) = stop {
                return Ok(report(it + 1, initial_cost, st.cost, t));
            }
            sys = self.assemble_with(&blocks, layout.dim)?;
        }
        Ok(report(
            params.max_iterations,
            initial_cost,
            st.cost,
            Termination::MaxIterations,
        ))
    }

    /// Tries steps with growing lambda until one lowers the cost.
    fn lm_step(
        &mut self,
        layout: &Layout,
        solver: &Solver,
        sys: &Assembled,
        st: &mut LmState,
        params: &LmParams,
    ) -> Result<Step> {
        while st.lambda <= params.max_lambda {
            let damp = damping(&sys.diag, st.lambda, params.min_diagonal);
            let Some(dx) = solver.solve(sys, &damp) else {
                st.reject();
                continue;
            };
            let candidate = retract_all(self.values(), layout, &dx);
            let new_cost = self.cost_at(&candidate)?;
            // Predicted decrease of the damped model: 1/2 dx^T (D dx - g).
            let predicted = 0.5 * dx.dot(&(damp.component_mul(&dx) - &sys.grad));
            let rho = (st.cost - new_cost) / predicted.max(f64::MIN_POSITIVE);
            if new_cost.is_finite() && new_cost < st.cost && rho > 0.0 {
                let converged = convergence(st.cost, new_cost, &dx, self.values(), params);
                *self.values_mut() = candidate;
                st.accept(new_cost, rho);
                return Ok(Step::Accepted { converged });
            }
            if step_is_negligible(&dx, self.values(), params) {
                return Ok(Step::Accepted {
                    converged: Some(Termination::StepTolerance),
                });
            }
            st.reject();
        }
        Ok(Step::GaveUp)
    }

    fn assemble_with(&self, blocks: &FactorBlocks, n: usize) -> Result<Assembled> {
        let lins = self.linearize(&self.all_factor_indices())?;
        Ok(assemble(blocks, &lins, n))
    }

    /// The Gauss-Newton information `J^T J` (robust-weighted) over the free variables at the
    /// current values, with its layout: the inverse is the covariance; small eigenvalues
    /// reveal degenerate directions.
    pub fn information(&self) -> Result<(Layout, DMatrix<f64>)> {
        let layout = self.layout();
        let blocks = factor_blocks(self, &layout);
        let sys = self.assemble_with(&blocks, layout.dim)?;
        let h = dense_hessian(layout.dim, &sys);
        Ok((layout, h))
    }
}

struct LmState {
    lambda: f64,
    nu: f64,
    cost: f64,
}

impl LmState {
    fn accept(&mut self, cost: f64, rho: f64) {
        self.cost = cost;
        self.lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
        self.nu = 2.0;
    }

    fn reject(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }
}

enum Step {
    Accepted { converged: Option<Termination> },
    GaveUp,
}

fn report(iterations: usize, initial_cost: f64, final_cost: f64, t: Termination) -> SolveReport {
    let converged = matches!(
        t,
        Termination::FunctionTolerance
            | Termination::GradientTolerance
            | Termination::StepTolerance
            | Termination::NothingToDo
    );
    SolveReport {
        iterations,
        initial_cost,
        final_cost,
        converged,
        termination: t,
    }
}

fn convergence(
    old: f64,
    new: f64,
    dx: &DVector<f64>,
    values: &BTreeMap<VarId, Value>,
    params: &LmParams,
) -> Option<Termination> {
    if old - new <= params.function_tolerance * old {
        return Some(Termination::FunctionTolerance);
    }
    step_is_negligible(dx, values, params).then_some(Termination::StepTolerance)
}

fn step_is_negligible(
    dx: &DVector<f64>,
    values: &BTreeMap<VarId, Value>,
    params: &LmParams,
) -> bool {
    dx.norm() <= params.step_tolerance * (state_norm(values) + params.step_tolerance)
}

/// A scale for the step test: the norm of all translations / vectors.
fn state_norm(values: &BTreeMap<VarId, Value>) -> f64 {
    values
        .values()
        .map(|v| match v {
            Value::Pose(p) => p.translation.vector.norm_squared() + 1.0,
            Value::Vec3(x) => x.norm_squared(),
            Value::Bias(b) => b.to_vector().norm_squared(),
        })
        .sum::<f64>()
        .sqrt()
}

/// `(offset, dim)` per key of every factor, `None` for constant variables.
pub(crate) fn factor_blocks(p: &Problem, layout: &Layout) -> FactorBlocks {
    factor_blocks_for(p, layout, &p.all_factor_indices())
}

/// `(offset, dim)` per key of the selected factors (`None`: not in the layout).
pub(crate) fn factor_blocks_for(p: &Problem, layout: &Layout, which: &[usize]) -> FactorBlocks {
    which
        .iter()
        .filter_map(|&i| p.factors().get(i))
        .map(|e| e.factor.keys().iter().map(|&k| layout.find(k)).collect())
        .collect()
}

/// Applies `dx` to every free variable.
pub(crate) fn retract_all(
    values: &BTreeMap<VarId, Value>,
    layout: &Layout,
    dx: &DVector<f64>,
) -> BTreeMap<VarId, Value> {
    let mut out = values.clone();
    for &(id, off, dim) in &layout.blocks {
        if let (Some(v), Some(d)) = (out.get_mut(&id), dx.as_slice().get(off..off + dim)) {
            *v = v.retract(d);
        }
    }
    out
}
