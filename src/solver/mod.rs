//! A small nonlinear least-squares core of our own (no Rust crate offers marginalization,
//! `crates.md` 2.6): manifold variables, factors with analytic Jacobians, robust kernels,
//! Levenberg-Marquardt over a normal-equation system assembled in a fixed order, and
//! Schur-complement marginalization into a first-estimate prior.
//!
//! Public API (math conventions in `docs/estimator.md`):
//! - [`VarId`] (ordered key), [`Value`]`::{Pose, Vec3, Bias}` with `retract` (`x ⊞ d`, right
//!   perturbation; pose tangent `[rotation, translation]`, `(R, t) ⊞ (dθ, dt) = (R Exp(dθ),
//!   t + R dt)` as in `docs/CONVENTIONS.md`) and `local`
//!   (`x ⊟ x0`).
//! - [`Factor`] trait: `keys()`, `kinds()`, `dim()`, `linearize(&[&Value]) -> Linearization`
//!   (whitened residual + one Jacobian block per key). Factors in [`factors`]:
//!   [`factors::ImuFactor`] (keys `[pose_i, vel_i, bias_i, pose_j, vel_j]`),
//!   [`factors::BiasRandomWalkFactor`], [`factors::PriorFactor`] (`pose`, `vec3`, `bias`),
//!   [`factors::BetweenFactor`], [`factors::PointToPlaneFactor`] (eq. 12),
//!   [`factors::PointToLineFactor`] (eq. 11), [`factors::MarginalPriorFactor`].
//! - [`Loss`]`::{Huber, Cauchy}` per factor (IRLS weighting `sqrt(rho')`).
//! - [`Problem`]: `add_variable`, `set_constant`, `add_factor(Box<dyn Factor>, Option<Loss>)`,
//!   `solve(&LmParams) -> SolveReport {iterations, initial_cost, final_cost, converged,
//!   termination}`, `cost()`, `information()` (J^T J and layout, for covariance/degeneracy),
//!   `remove_variables`.
//! - [`marginalize`] / [`marginalize_out`]`(problem, &drop, &MarginalParams)`.
//! - [`numeric::check_jacobians`]: compare any factor's Jacobians with central differences
//!   (use it in your own factor tests).
//!
//! Determinism: variables are ordered by id, factors by insertion; linearization runs in
//! parallel with an ordered collect and assembly is sequential, so results do not depend on
//! the thread count. Dense nalgebra Cholesky up to `LmParams::dense_max_dim` tangent
//! dimensions, faer sparse LLT (symbolic factorization cached per solve) beyond.

pub mod factor;
pub mod factors;
pub mod linear;
pub mod lm;
pub mod marginal;
pub mod numeric;
pub mod problem;
pub mod variable;

#[cfg(test)]
mod tests;

pub use factor::{Factor, Linearization, Loss};
pub use linear::LinearSolver;
pub use lm::{LmParams, SolveReport, Termination};
pub use marginal::{MarginalParams, Marginalization, marginalize, marginalize_out};
pub use problem::{Layout, Problem};
pub use variable::{Value, VarId, VarKind};
