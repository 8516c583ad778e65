//! Levenberg-Marquardt on SE(3) for point-correspondence costs (GICP, point-to-plane, ICP).
//!
//! Each source point `p` contributes the residual `r = q - T p` (target point `q` found anew at
//! every linearization), weighted by an information matrix `M` (GICP: `(C_q + R C_p R^T)^-1`,
//! Segal et al. 2009 eq. 2; point-to-plane: `n n^T`) and a robust IRLS weight. With the right
//! perturbation `T Exp(xi)`, `dr/dxi = [R hat(p), -R]`. Sums run over fixed chunks folded in
//! chunk order (deterministic for any thread count).

use super::se3::exp_se3;
use crate::geom::Pose;
use crate::geom::lie::hat;
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Robust kernel on the Euclidean residual length `d = |q - T p|` (metres), as an IRLS weight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    /// `w = 1` for `d <= scale_m`, else `scale_m / d`.
    Huber { scale_m: f64 },
    /// `w = 1 / (1 + (d / scale_m)^2)`.
    Cauchy { scale_m: f64 },
    /// `w = scale_m^4 / (scale_m^2 + d^2)^2` (Geman-McClure, normalized to w(0) = 1).
    GemanMcClure { scale_m: f64 },
}

impl RobustKernel {
    /// The IRLS weight for a residual of length `d` metres.
    pub fn weight(&self, d: f64) -> f64 {
        match *self {
            RobustKernel::None => 1.0,
            RobustKernel::Huber { scale_m } => {
                if d <= scale_m {
                    1.0
                } else {
                    scale_m / d
                }
            }
            RobustKernel::Cauchy { scale_m } => 1.0 / (1.0 + (d / scale_m).powi(2)),
            RobustKernel::GemanMcClure { scale_m } => {
                let c2 = scale_m * scale_m;
                c2 * c2 / (c2 + d * d).powi(2)
            }
        }
    }
}

/// Optimizer settings shared by GICP and point-to-plane ICP.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverParams {
    /// Outer iterations (linearizations) per stage.
    pub max_iterations: usize,
    /// Converged when an accepted step rotates less than this (radians) ...
    pub rotation_eps_rad: f64,
    /// ... and translates less than this (metres).
    pub translation_eps_m: f64,
    /// Initial LM damping (added to the Hessian diagonal, scaled by its largest entry).
    pub initial_lambda: f64,
    /// Damping multiplier on a rejected step (divisor on an accepted one).
    pub lambda_factor: f64,
    /// Rejected steps tried per iteration before giving up.
    pub max_inner_iterations: usize,
    /// Points per parallel chunk; fixed so reductions do not depend on the thread count.
    pub chunk_size: usize,
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            max_iterations: 64,
            rotation_eps_rad: 1e-5,
            translation_eps_m: 1e-5,
            initial_lambda: 1e-6,
            lambda_factor: 10.0,
            max_inner_iterations: 10,
            chunk_size: 512,
        }
    }
}

/// One correspondence: residual `q - T p`, its information matrix, the source point `p`.
pub struct Correspondence {
    pub residual: Vector3<f64>,
    pub information: Matrix3<f64>,
    pub source_point: Vector3<f64>,
}

/// A cost made of per-source-point correspondences.
pub trait CorrespondenceCost: Sync {
    /// Number of source points.
    fn len(&self) -> usize;
    /// No source points.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The target index matched to source point `i` under `target_from_source` (inliers only).
    fn associate(&self, target_from_source: &Pose, i: usize) -> Option<usize>;
    /// The residual of source point `i` against target point `j` under `target_from_source`.
    fn residual(&self, target_from_source: &Pose, i: usize, j: usize) -> Option<Correspondence>;
}

/// Sums of one linearization.
#[derive(Clone, Debug, PartialEq)]
pub struct Linearized {
    /// Gauss-Newton Hessian `sum w J^T M J` (state order rotation, translation).
    pub hessian: Matrix6<f64>,
    /// Gradient `sum w J^T M r`.
    pub gradient: Vector6<f64>,
    /// Cost `sum 0.5 w r^T M r`.
    pub cost: f64,
    pub num_inliers: usize,
    /// `sum |r|^2` over inliers (for the RMSE).
    pub sum_sq_dist_m2: f64,
}

impl Linearized {
    fn zero() -> Self {
        Self {
            hessian: Matrix6::zeros(),
            gradient: Vector6::zeros(),
            cost: 0.0,
            num_inliers: 0,
            sum_sq_dist_m2: 0.0,
        }
    }

    fn add(&mut self, o: &Linearized) {
        self.hessian += o.hessian;
        self.gradient += o.gradient;
        self.cost += o.cost;
        self.num_inliers += o.num_inliers;
        self.sum_sq_dist_m2 += o.sum_sq_dist_m2;
    }

    /// RMSE of the inlier residual lengths, metres (0 without inliers).
    pub fn rmse_m(&self) -> f64 {
        if self.num_inliers == 0 {
            0.0
        } else {
            (self.sum_sq_dist_m2 / self.num_inliers as f64).sqrt()
        }
    }
}

fn accumulate(acc: &mut Linearized, t: &Pose, c: &Correspondence, kernel: &RobustKernel) {
    let d2 = c.residual.norm_squared();
    let w = kernel.weight(d2.sqrt());
    let r = t.rotation.to_rotation_matrix().into_inner();
    let mut j = SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(r * hat(&c.source_point)));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r));
    let jtm = j.transpose() * c.information;
    acc.hessian += w * jtm * j;
    acc.gradient += w * jtm * c.residual;
    acc.cost += 0.5 * w * (c.residual.transpose() * c.information * c.residual)[(0, 0)];
    acc.num_inliers += 1;
    acc.sum_sq_dist_m2 += d2;
}

/// Finds the correspondences of every source point at `t` (in source order).
pub fn associate(
    cost: &impl CorrespondenceCost,
    t: &Pose,
    chunk_size: usize,
) -> Vec<Option<usize>> {
    (0..cost.len())
        .into_par_iter()
        .with_min_len(chunk_size.max(1))
        .map(|i| cost.associate(t, i))
        .collect()
}

/// Linearizes `cost` at `t` with fixed correspondences `assoc`: chunked parallel sums folded in
/// chunk order.
pub fn linearize(
    cost: &impl CorrespondenceCost,
    assoc: &[Option<usize>],
    t: &Pose,
    kernel: &RobustKernel,
    chunk_size: usize,
) -> Linearized {
    let parts: Vec<Linearized> = assoc
        .par_chunks(chunk_size.max(1))
        .enumerate()
        .map(|(c, chunk)| {
            let mut acc = Linearized::zero();
            let base = c * chunk_size.max(1);
            for (k, j) in chunk.iter().enumerate() {
                if let Some(corr) = j.and_then(|j| cost.residual(t, base + k, j)) {
                    accumulate(&mut acc, t, &corr, kernel);
                }
            }
            acc
        })
        .collect();
    let mut total = Linearized::zero();
    for p in &parts {
        total.add(p);
    }
    total
}

/// Outcome of [`optimize`].
#[derive(Clone, Debug)]
pub struct Optimized {
    pub target_from_source: Pose,
    pub converged: bool,
    pub iterations: usize,
    /// Linearization at the returned pose.
    pub last: Linearized,
}

/// Solves `(H + lambda diag) dx = -g`; `None` when singular.
fn damped_step(l: &Linearized, lambda: f64) -> Option<Vector6<f64>> {
    let scale = l.hessian.diagonal().max().max(1e-12);
    let h = l.hessian + Matrix6::identity() * (lambda * scale);
    let dx = h.cholesky()?.solve(&(-l.gradient));
    dx.iter().all(|v| v.is_finite()).then_some(dx)
}

fn small_step(dx: &Vector6<f64>, p: &SolverParams) -> bool {
    dx.fixed_rows::<3>(0).norm() < p.rotation_eps_rad
        && dx.fixed_rows::<3>(3).norm() < p.translation_eps_m
}

/// How many earlier iterations [`optimize`] compares each new pose with to recognise a cycle
/// of correspondence flips (periods 2 to this).
const CYCLE_MEMORY: usize = 4;

/// `a` and `b` differ by less than the step tolerances of `p`.
fn same_pose(a: &Pose, b: &Pose, p: &SolverParams) -> bool {
    let d = a.inverse() * b;
    d.rotation.angle() < p.rotation_eps_rad && d.translation.vector.norm() < p.translation_eps_m
}

/// Where `t` closes a cycle: the index into `recent` (poses at the start of earlier
/// iterations, oldest first, the last one the start of this iteration) of the earliest pose
/// that `t` repeats, the last one excluded (repeating it is a small step).
fn cycle_start(recent: &[(Pose, Linearized)], t: &Pose, p: &SolverParams) -> Option<usize> {
    let before_last = recent.len().checked_sub(1)?;
    (0..before_last).find(|&k| recent.get(k).is_some_and(|(r, _)| same_pose(r, t, p)))
}

/// Levenberg-Marquardt from `init`. Each iteration re-associates, linearizes, and tries damped
/// steps; a step is accepted when it does not increase the cost evaluated with the SAME
/// correspondences (otherwise nearest-neighbour switches make the cost jump and good steps fail).
///
/// Near the minimum the correspondences can flip back and forth: each set's minimum lies where
/// the other set is found, and the iterations visit the same two (or three, four) poses until
/// `max_iterations` (on the office's loop closures half of all GICP iterations went to 17 such
/// stages). A pose that comes back within the step tolerances of one of the last
/// [`CYCLE_MEMORY`] iterations' ends the optimization at the member of the cycle with the
/// lowest cost under its own correspondences, *not* converged: the iterations up to the cap
/// would only have visited the same poses again, so the verdict is the cap's, sooner (a later
/// stage goes on from that pose; a loop whose last stage cycles is rejected).
pub fn optimize(
    cost: &impl CorrespondenceCost,
    init: &Pose,
    kernel: &RobustKernel,
    p: &SolverParams,
) -> Optimized {
    let mut t = *init;
    let mut assoc = associate(cost, &t, p.chunk_size);
    let mut lin = linearize(cost, &assoc, &t, kernel, p.chunk_size);
    let mut lambda = p.initial_lambda;
    let mut converged = false;
    let mut iterations = 0;
    let mut recent: Vec<(Pose, Linearized)> = Vec::with_capacity(CYCLE_MEMORY + 1);
    while iterations < p.max_iterations && !converged && lin.num_inliers > 0 {
        iterations += 1;
        if recent.len() > CYCLE_MEMORY {
            recent.remove(0);
        }
        recent.push((t, lin.clone()));
        let mut accepted = false;
        for _ in 0..p.max_inner_iterations.max(1) {
            let Some(dx) = damped_step(&lin, lambda) else {
                lambda *= p.lambda_factor;
                continue;
            };
            let cand = t * exp_se3(&dx);
            let cand_lin = linearize(cost, &assoc, &cand, kernel, p.chunk_size);
            if cand_lin.cost <= lin.cost {
                t = cand;
                lambda = (lambda / p.lambda_factor).max(1e-12);
                converged = small_step(&dx, p);
                accepted = true;
                break;
            }
            if small_step(&dx, p) {
                // Even a tiny step does not lower the cost: we sit in the minimum.
                converged = true;
                break;
            }
            lambda *= p.lambda_factor;
        }
        if !accepted {
            // No damped step lowers the cost with these correspondences: a local minimum (up to
            // the derivative of `R C_p R^T`, which GICP neglects).
            converged = true;
            break;
        }
        assoc = associate(cost, &t, p.chunk_size);
        lin = linearize(cost, &assoc, &t, kernel, p.chunk_size);
        if !converged && let Some(k) = cycle_start(&recent, &t, p) {
            for (r, l) in recent.drain(k..) {
                if l.cost < lin.cost {
                    (t, lin) = (r, l);
                }
            }
            break;
        }
    }
    Optimized {
        target_from_source: t,
        converged,
        iterations,
        last: lin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Targets are the source points shifted by 0.5 m along x, towards +x when the pose is
    /// left of 0 and towards -x otherwise: every minimum lies where the other set is found.
    struct Flipping {
        points: Vec<Vector3<f64>>,
    }

    impl CorrespondenceCost for Flipping {
        fn len(&self) -> usize {
            self.points.len()
        }
        fn associate(&self, t: &Pose, i: usize) -> Option<usize> {
            // Target index `i` in the +x set, `i + n` in the -x set.
            let n = self.points.len();
            let plus = t.translation.vector.x < 0.0;
            (i < n).then_some(if plus { i } else { i + n })
        }
        fn residual(&self, t: &Pose, i: usize, j: usize) -> Option<Correspondence> {
            let n = self.points.len();
            let p = *self.points.get(i)?;
            let shift = if j < n { 0.5 } else { -0.5 };
            let q = p + Vector3::new(shift, 0.0, 0.0);
            Some(Correspondence {
                residual: q - t.transform_point(&p.into()).coords,
                information: Matrix3::identity(),
                source_point: p,
            })
        }
    }

    #[test]
    fn a_cycle_of_correspondence_flips_ends_early_as_not_converged() {
        let points = (0..8)
            .map(|k| {
                let a = f64::from(k);
                Vector3::new(a.cos(), a.sin(), 0.3 * a - 1.0)
            })
            .collect();
        let cost = Flipping { points };
        let init = Pose::from_parts(
            nalgebra::Translation3::new(0.1, 0.0, 0.0),
            nalgebra::UnitQuaternion::identity(),
        );
        let p = SolverParams::default();
        let o = optimize(&cost, &init, &RobustKernel::None, &p);
        assert!(!o.converged);
        // 0.1 -> -0.5 -> +0.5 -> -0.5: the third pose repeats the first (64 without the check).
        assert!(o.iterations <= 4, "{} iterations", o.iterations);
        assert!((o.target_from_source.translation.vector.x.abs() - 0.5).abs() < 1e-6);
        assert_eq!(o.last.num_inliers, 8);
    }
}
