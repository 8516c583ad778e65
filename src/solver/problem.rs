//! A least-squares problem: variables (ordered by id), constant flags and factors (in insertion
//! order). Everything that reaches a linear system is traversed in these fixed orders.

use super::factor::{Factor, Linearization, Loss, robust_weight};
use super::variable::{Value, VarId};
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

/// A factor with its robust kernel.
#[derive(Debug)]
pub struct FactorEntry {
    pub factor: Box<dyn Factor>,
    pub loss: Option<Loss>,
}

#[derive(Debug, Default)]
pub struct Problem {
    values: BTreeMap<VarId, Value>,
    constant: BTreeSet<VarId>,
    factors: Vec<FactorEntry>,
}

/// Where each free variable sits in the tangent vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// `(id, offset, dim)` in id order.
    pub blocks: Vec<(VarId, usize, usize)>,
    pub dim: usize,
    index: BTreeMap<VarId, (usize, usize)>,
}

impl Layout {
    /// Offset and dimension of a variable, `None` when it is not in the layout.
    pub fn find(&self, id: VarId) -> Option<(usize, usize)> {
        self.index.get(&id).copied()
    }

    /// Layout of the given `(id, dim)` pairs in the given order.
    pub fn from_dims(dims: impl IntoIterator<Item = (VarId, usize)>) -> Layout {
        let mut blocks = Vec::new();
        let mut index = BTreeMap::new();
        let mut dim = 0;
        for (id, d) in dims {
            if index.insert(id, (dim, d)).is_none() {
                blocks.push((id, dim, d));
                dim += d;
            }
        }
        Layout { blocks, dim, index }
    }
}

/// One factor linearized, robust-weighted (IRLS), with its cost contribution.
#[derive(Clone, Debug)]
pub struct WeightedLinearization {
    pub lin: Linearization,
    /// `1/2 rho(|r|^2)`.
    pub cost: f64,
}

impl Problem {
    pub fn new() -> Self {
        Problem::default()
    }

    /// Adds or replaces a variable.
    pub fn add_variable(&mut self, id: VarId, value: Value) {
        self.values.insert(id, value);
    }

    /// Holds a variable fixed (or frees it again).
    pub fn set_constant(&mut self, id: VarId, constant: bool) {
        if constant {
            self.constant.insert(id);
        } else {
            self.constant.remove(&id);
        }
    }

    pub fn is_constant(&self, id: VarId) -> bool {
        self.constant.contains(&id)
    }

    /// Adds a factor after checking that its keys exist and have the expected kinds.
    pub fn add_factor(&mut self, factor: Box<dyn Factor>, loss: Option<Loss>) -> Result<usize> {
        let kinds = factor.kinds();
        let mut sorted = factor.keys().to_vec();
        sorted.sort();
        if sorted.windows(2).any(|w| w[0] == w[1]) {
            return Err(Error::Input(format!(
                "solver: factor {} uses a variable twice",
                factor.name()
            )));
        }
        if kinds.len() != factor.keys().len() {
            return Err(Error::Input(format!(
                "solver: factor {} has inconsistent keys",
                factor.name()
            )));
        }
        for (id, kind) in factor.keys().iter().zip(kinds) {
            match self.values.get(id) {
                Some(v) if v.kind() == kind => {}
                Some(v) => {
                    return Err(Error::Input(format!(
                        "solver: factor {} expects {kind:?} at {id:?}, found {:?}",
                        factor.name(),
                        v.kind()
                    )));
                }
                None => {
                    return Err(Error::Input(format!(
                        "solver: factor {} uses unknown variable {id:?}",
                        factor.name()
                    )));
                }
            }
        }
        self.factors.push(FactorEntry { factor, loss });
        Ok(self.factors.len() - 1)
    }

    pub fn value(&self, id: VarId) -> Option<&Value> {
        self.values.get(&id)
    }

    pub fn values(&self) -> &BTreeMap<VarId, Value> {
        &self.values
    }

    pub fn factors(&self) -> &[FactorEntry] {
        &self.factors
    }

    pub(crate) fn values_mut(&mut self) -> &mut BTreeMap<VarId, Value> {
        &mut self.values
    }

    /// Removes variables and every factor touching them; returns the removed factors (in order).
    pub fn remove_variables(&mut self, ids: &[VarId]) -> Vec<FactorEntry> {
        let drop: BTreeSet<VarId> = ids.iter().copied().collect();
        for id in &drop {
            self.values.remove(id);
            self.constant.remove(id);
        }
        let (gone, kept): (Vec<_>, Vec<_>) = std::mem::take(&mut self.factors)
            .into_iter()
            .partition(|f| f.factor.keys().iter().any(|k| drop.contains(k)));
        self.factors = kept;
        gone
    }

    /// The free (non-constant) variables in id order.
    pub fn layout(&self) -> Layout {
        Layout::from_dims(
            self.values
                .iter()
                .filter(|(id, _)| !self.constant.contains(id))
                .map(|(id, v)| (*id, v.dim())),
        )
    }

    /// Values of a factor's keys, in key order.
    pub(crate) fn factor_values<'a>(
        &'a self,
        values: &'a BTreeMap<VarId, Value>,
        f: &dyn Factor,
    ) -> Result<Vec<&'a Value>> {
        f.keys()
            .iter()
            .map(|k| {
                values
                    .get(k)
                    .ok_or_else(|| Error::Input(format!("solver: variable {k:?} vanished")))
            })
            .collect()
    }

    /// Total cost `sum 1/2 rho(|r|^2)` at `values`.
    pub fn cost_at(&self, values: &BTreeMap<VarId, Value>) -> Result<f64> {
        let costs: Vec<Result<f64>> = self
            .factors
            .par_iter()
            .map(|e| {
                let vals = self.factor_values(values, e.factor.as_ref())?;
                let r = e.factor.residual(&vals).ok_or_else(|| kind_error(e))?;
                Ok(0.5 * robust_weight(e.loss.as_ref(), r.norm_squared()).0)
            })
            .collect();
        costs.into_iter().try_fold(0.0, |acc, c| c.map(|c| acc + c))
    }

    pub fn cost(&self) -> Result<f64> {
        self.cost_at(&self.values)
    }

    /// Linearizes the selected factors at the current values (ordered collect; IRLS-weighted).
    pub fn linearize(&self, which: &[usize]) -> Result<Vec<WeightedLinearization>> {
        let out: Vec<Result<WeightedLinearization>> = which
            .par_iter()
            .map(|&k| {
                let e = self
                    .factors
                    .get(k)
                    .ok_or_else(|| Error::Input(format!("solver: no factor {k}")))?;
                linearize_entry(self, e)
            })
            .collect();
        out.into_iter().collect()
    }

    pub fn all_factor_indices(&self) -> Vec<usize> {
        (0..self.factors.len()).collect()
    }
}

fn kind_error(e: &FactorEntry) -> Error {
    Error::Input(format!(
        "solver: factor {} got a variable of the wrong kind",
        e.factor.name()
    ))
}

fn linearize_entry(p: &Problem, e: &FactorEntry) -> Result<WeightedLinearization> {
    let vals = p.factor_values(&p.values, e.factor.as_ref())?;
    let mut lin = e.factor.linearize(&vals).ok_or_else(|| kind_error(e))?;
    let (rho, w) = robust_weight(e.loss.as_ref(), lin.residual.norm_squared());
    if w != 1.0 {
        lin.residual *= w;
        for j in &mut lin.jacobians {
            *j *= w;
        }
    }
    Ok(WeightedLinearization {
        lin,
        cost: 0.5 * rho,
    })
}
