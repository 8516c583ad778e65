//! Factors, one per module. All residuals are whitened; Jacobians are analytic and checked
//! against central differences in `solver::tests` (one list of every factor type there).

pub mod between;
pub mod bias;
pub mod gravity;
pub mod imu;
pub mod marginal_prior;
pub mod point_to_line;
pub mod point_to_plane;
pub mod prior;

pub use between::BetweenFactor;
pub use bias::BiasRandomWalkFactor;
pub use gravity::GravityMagnitudeFactor;
pub use imu::ImuFactor;
pub use marginal_prior::MarginalPriorFactor;
pub use point_to_line::PointToLineFactor;
pub use point_to_plane::PointToPlaneFactor;
pub use prior::PriorFactor;

use nalgebra::{DMatrix, Dim, Matrix, RawStorage};

/// Square root of the information for a covariance `cov = L L^T`: `L^-1` (so the whitened
/// residual `L^-1 r` has unit covariance). `None` when `cov` is not positive definite.
pub fn sqrt_information(cov: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let l = cov.clone().cholesky()?.l();
    l.solve_lower_triangular(&DMatrix::identity(cov.nrows(), cov.ncols()))
}

/// Diagonal square-root information from standard deviations (`None` if any is not positive).
pub fn sqrt_information_diag(sigmas: &[f64]) -> Option<DMatrix<f64>> {
    if sigmas.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return None;
    }
    Some(DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        sigmas.len(),
        sigmas.iter().map(|s| 1.0 / s),
    )))
}

/// A fixed-size matrix as a `DMatrix`.
pub(crate) fn dyn_mat<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    m: &Matrix<f64, R, C, S>,
) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)])
}
