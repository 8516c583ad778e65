//! Marginalization by the Schur complement (the paper's prior term; VINS-Mono / LIO-Livox
//! scheme, anchors 3.A.11): linearize the factors touching the dropped variables, form
//! `H = J^T J`, `b = J^T r` over `[dropped | kept]`, eliminate the dropped block with an
//! eigenvalue-thresholded pseudo-inverse
//! `H* = H_kk - H_km H_mm^+ H_mk`, `b* = b_k - H_km H_mm^+ b_m`,
//! and factor `H* = V S V^T` into a prior `J0 = S^{1/2} V^T`, `r0 = S^{-1/2} V^T b*` (only
//! eigenvalues above the threshold), so that `1/2 |r0 + J0 dx|^2 = 1/2 dx^T H* dx + b*^T dx + c`.

use super::factors::MarginalPriorFactor;
use super::linear::assemble;
use super::lm::factor_blocks_for;
use super::problem::{Layout, Problem};
use super::variable::VarId;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MarginalParams {
    /// Eigenvalues of `H_mm` and of the Schur complement below this are treated as zero
    /// (1e-8 in LIO-Livox and LiLi-OM).
    pub eigenvalue_threshold: f64,
}

impl Default for MarginalParams {
    fn default() -> Self {
        MarginalParams {
            eigenvalue_threshold: 1e-8,
        }
    }
}

/// What marginalization produced.
#[derive(Debug)]
pub struct Marginalization {
    /// `None` when no kept variable is connected to the dropped ones.
    pub prior: Option<MarginalPriorFactor>,
    /// Tangent dimensions eliminated and kept, and the rank of the prior.
    pub dropped_dim: usize,
    pub kept_dim: usize,
    pub rank: usize,
    /// Indices (in the problem) of the factors that were folded into the prior.
    pub factors_used: Vec<usize>,
}

/// Marginalizes `drop` out of `problem` at the current values. The problem is not modified:
/// call `problem.remove_variables(drop)` and add the prior afterwards (see
/// [`marginalize_out`]).
pub fn marginalize(
    problem: &Problem,
    drop: &[VarId],
    params: &MarginalParams,
) -> Result<Marginalization> {
    let dropped: BTreeSet<VarId> = drop.iter().copied().collect();
    let used: Vec<usize> = problem
        .factors()
        .iter()
        .enumerate()
        .filter(|(_, e)| e.factor.keys().iter().any(|k| dropped.contains(k)))
        .map(|(i, _)| i)
        .collect();
    let layout = marginal_layout(problem, &dropped, &used)?;
    let m: usize = layout
        .blocks
        .iter()
        .filter(|b| dropped.contains(&b.0))
        .map(|b| b.2)
        .sum();
    let n = layout.dim;
    let lins = problem.linearize(&used)?;
    let blocks = factor_blocks_for(problem, &layout, &used);
    let sys = assemble(&blocks, &lins, n);
    let h = super::linear::dense_hessian(n, &sys);
    let (hs, bs) = schur(&h, &sys.grad, m, params.eigenvalue_threshold);
    let kept: Vec<(VarId, usize, usize)> = layout
        .blocks
        .iter()
        .filter(|b| !dropped.contains(&b.0))
        .copied()
        .collect();
    let (prior, rank) = prior_from_schur(problem, &kept, &hs, &bs, params.eigenvalue_threshold)?;
    Ok(Marginalization {
        prior,
        dropped_dim: m,
        kept_dim: n - m,
        rank,
        factors_used: used,
    })
}

/// Marginalizes `drop`, removes it (and the factors touching it) from `problem` and adds the
/// prior. Returns the report (its `prior` moved into the problem, so `None` there).
pub fn marginalize_out(
    problem: &mut Problem,
    drop: &[VarId],
    params: &MarginalParams,
) -> Result<Marginalization> {
    let mut m = marginalize(problem, drop, params)?;
    problem.remove_variables(drop);
    if let Some(p) = m.prior.take() {
        problem.add_factor(Box::new(p), None)?;
    }
    Ok(m)
}

/// Dropped free variables first (id order), then the kept free variables they connect to.
fn marginal_layout(problem: &Problem, dropped: &BTreeSet<VarId>, used: &[usize]) -> Result<Layout> {
    let mut kept = BTreeSet::new();
    for &i in used {
        let e = problem
            .factors()
            .get(i)
            .ok_or_else(|| Error::Input(format!("solver: no factor {i}")))?;
        kept.extend(e.factor.keys().iter().filter(|k| !dropped.contains(k)));
    }
    let free = |id: &VarId| !problem.is_constant(*id);
    let dim = |id: VarId| problem.value(id).map(|v| (id, v.dim()));
    let order = dropped
        .iter()
        .filter(|id| free(id))
        .chain(kept.iter().filter(|id| free(id)));
    Ok(Layout::from_dims(order.filter_map(|&id| dim(id))))
}

/// Symmetric pseudo-inverse keeping eigenvalues above `threshold`.
fn pseudo_inverse(a: &DMatrix<f64>, threshold: f64) -> DMatrix<f64> {
    let e = SymmetricEigen::new(sym(a));
    let inv = e
        .eigenvalues
        .map(|l| if l > threshold { 1.0 / l } else { 0.0 });
    &e.eigenvectors * DMatrix::from_diagonal(&inv) * e.eigenvectors.transpose()
}

fn sym(a: &DMatrix<f64>) -> DMatrix<f64> {
    (a + a.transpose()) * 0.5
}

/// The Schur complement of the leading `m x m` block.
fn schur(
    h: &DMatrix<f64>,
    b: &DVector<f64>,
    m: usize,
    threshold: f64,
) -> (DMatrix<f64>, DVector<f64>) {
    let n = h.nrows();
    let k = n - m;
    let hmm = h.view((0, 0), (m, m)).into_owned();
    let hkm = h.view((m, 0), (k, m)).into_owned();
    let hkk = h.view((m, m), (k, k)).into_owned();
    let inv = pseudo_inverse(&hmm, threshold);
    let hs = sym(&(hkk - &hkm * &inv * hkm.transpose()));
    let bs = b.rows(m, k) - &hkm * (&inv * b.rows(0, m));
    (hs, bs)
}

fn prior_from_schur(
    problem: &Problem,
    kept: &[(VarId, usize, usize)],
    hs: &DMatrix<f64>,
    bs: &DVector<f64>,
    threshold: f64,
) -> Result<(Option<MarginalPriorFactor>, usize)> {
    if kept.is_empty() {
        return Ok((None, 0));
    }
    let e = SymmetricEigen::new(hs.clone());
    let idx: Vec<usize> = (0..e.eigenvalues.len())
        .filter(|&i| e.eigenvalues[i] > threshold)
        .collect();
    let k = hs.nrows();
    let mut j0 = DMatrix::zeros(idx.len(), k);
    let mut r0 = DVector::zeros(idx.len());
    for (row, &i) in idx.iter().enumerate() {
        let s = e.eigenvalues[i].sqrt();
        let v = e.eigenvectors.column(i);
        j0.row_mut(row).copy_from(&(v.transpose() * s));
        r0[row] = v.dot(bs) / s;
    }
    let keys: Vec<VarId> = kept.iter().map(|b| b.0).collect();
    let x0 = keys
        .iter()
        .map(|&id| {
            problem
                .value(id)
                .copied()
                .ok_or_else(|| Error::Input(format!("solver: no variable {id:?}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let prior = MarginalPriorFactor::new(keys, x0, j0, r0)
        .ok_or_else(|| Error::Input("solver: marginal prior shapes do not match".into()))?;
    Ok((Some(prior), idx.len()))
}
