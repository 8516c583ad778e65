//! Normal-equation assembly in a fixed order and the damped solve (dense nalgebra Cholesky for
//! small systems, faer sparse LLT with a cached symbolic factorization for large ones).

use super::problem::{Layout, WeightedLinearization};
use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Pair, SparseColMat, SymbolicSparseColMat};
use nalgebra::{DMatrix, DVector};

/// For each factor, the `(offset, dim)` of each key in the layout (`None`: constant).
pub type FactorBlocks = Vec<Vec<Option<(usize, usize)>>>;

/// Lower-triangle entries of `H = J^T J` (in traversal order), `g = J^T r` and `diag(H)`.
#[derive(Clone, Debug)]
pub struct Assembled {
    pub rows: Vec<usize>,
    pub cols: Vec<usize>,
    pub vals: Vec<f64>,
    pub grad: DVector<f64>,
    pub diag: DVector<f64>,
}

/// Assembles the normal equations. Traversal: factors in order, then key pairs `(a, b)` with
/// `offset_a >= offset_b` in key order, then entries column-major: the same order every call.
pub fn assemble(blocks: &FactorBlocks, lins: &[WeightedLinearization], n: usize) -> Assembled {
    let mut out = Assembled {
        rows: Vec::new(),
        cols: Vec::new(),
        vals: Vec::new(),
        grad: DVector::zeros(n),
        diag: DVector::zeros(n),
    };
    for (keys, wl) in blocks.iter().zip(lins) {
        add_factor(&mut out, keys, wl);
    }
    out
}

fn add_factor(out: &mut Assembled, keys: &[Option<(usize, usize)>], wl: &WeightedLinearization) {
    let free: Vec<(usize, usize, &DMatrix<f64>)> = keys
        .iter()
        .zip(&wl.lin.jacobians)
        .filter_map(|(k, j)| k.map(|(o, d)| (o, d, j)))
        .collect();
    for &(oa, _, ja) in &free {
        let g = ja.transpose() * &wl.lin.residual;
        for (i, v) in g.iter().enumerate() {
            out.grad[oa + i] += v;
        }
        for &(ob, _, jb) in &free {
            if oa >= ob {
                add_block(out, oa, ob, &(ja.transpose() * jb));
            }
        }
    }
}

fn add_block(out: &mut Assembled, ro: usize, co: usize, b: &DMatrix<f64>) {
    for c in 0..b.ncols() {
        for r in 0..b.nrows() {
            let (row, col) = (ro + r, co + c);
            if row < col {
                continue;
            }
            let v = b[(r, c)];
            if row == col {
                out.diag[row] += v;
            }
            out.rows.push(row);
            out.cols.push(col);
            out.vals.push(v);
        }
    }
}

/// Marquardt damping `lambda * max(H_ii, min_diag)` on the diagonal.
pub fn damping(diag: &DVector<f64>, lambda: f64, min_diag: f64) -> DVector<f64> {
    diag.map(|d| lambda * d.max(min_diag))
}

/// Which factorization to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolver {
    /// Dense up to `LmParams::dense_max_dim`, sparse beyond.
    Auto,
    Dense,
    Sparse,
}

/// A damped solver for one problem structure (the sparse symbolic factorization is cached).
pub enum Solver {
    Dense { n: usize },
    Sparse(Box<SparseCache>),
}

pub struct SparseCache {
    n: usize,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: faer::sparse::Argsort<usize>,
    llt: SymbolicLlt<usize>,
}

impl Solver {
    /// Prepares for the structure of `a` (the same traversal gives the same pattern later).
    pub fn new(
        kind: LinearSolver,
        layout: &Layout,
        a: &Assembled,
        dense_max_dim: usize,
    ) -> Option<Solver> {
        let n = layout.dim;
        let dense = match kind {
            LinearSolver::Dense => true,
            LinearSolver::Sparse => false,
            LinearSolver::Auto => n <= dense_max_dim,
        };
        if dense {
            return Some(Solver::Dense { n });
        }
        let pairs: Vec<Pair<usize, usize>> = a
            .rows
            .iter()
            .zip(&a.cols)
            .map(|(&r, &c)| Pair::new(r, c))
            .chain((0..n).map(|i| Pair::new(i, i)))
            .collect();
        let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(n, n, &pairs).ok()?;
        let llt = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower).ok()?;
        Some(Solver::Sparse(Box::new(SparseCache {
            n,
            symbolic,
            argsort,
            llt,
        })))
    }

    /// Solves `(H + D) x = -g`; `None` when the matrix is not positive definite.
    pub fn solve(&self, a: &Assembled, damp: &DVector<f64>) -> Option<DVector<f64>> {
        match self {
            Solver::Dense { n } => solve_dense(*n, a, damp),
            Solver::Sparse(c) => c.solve(a, damp),
        }
    }
}

fn solve_dense(n: usize, a: &Assembled, damp: &DVector<f64>) -> Option<DVector<f64>> {
    let mut h = DMatrix::<f64>::zeros(n, n);
    for ((&r, &c), &v) in a.rows.iter().zip(&a.cols).zip(&a.vals) {
        h[(r, c)] += v;
        if r != c {
            h[(c, r)] += v;
        }
    }
    for i in 0..n {
        h[(i, i)] += damp[i];
    }
    let chol = h.cholesky()?;
    Some(chol.solve(&(-&a.grad)))
}

impl SparseCache {
    fn solve(&self, a: &Assembled, damp: &DVector<f64>) -> Option<DVector<f64>> {
        let vals: Vec<f64> = a.vals.iter().copied().chain(damp.iter().copied()).collect();
        let h = SparseColMat::new_from_argsort(self.symbolic.clone(), &self.argsort, &vals).ok()?;
        let llt = Llt::try_new_with_symbolic(self.llt.clone(), h.as_ref(), Side::Lower).ok()?;
        let rhs = faer::Mat::<f64>::from_fn(self.n, 1, |i, _| -a.grad[i]);
        let x = llt.solve(&rhs);
        let out = DVector::from_fn(self.n, |i, _| x[(i, 0)]);
        out.iter().all(|v| v.is_finite()).then_some(out)
    }
}

/// The dense symmetric `H` (full, both triangles) of an assembled system.
pub fn dense_hessian(n: usize, a: &Assembled) -> DMatrix<f64> {
    let mut h = DMatrix::<f64>::zeros(n, n);
    for ((&r, &c), &v) in a.rows.iter().zip(&a.cols).zip(&a.vals) {
        h[(r, c)] += v;
        if r != c {
            h[(c, r)] += v;
        }
    }
    h
}
