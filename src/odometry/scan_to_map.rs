//! Single-pose scan-to-map registration: Gauss-Newton on `world_from_body` with point-to-edge
//! (paper eq. 11) and point-to-plane (eq. 12, in centroid + normal form) residuals against a
//! [`LocalMap`], a robust kernel (IRLS), correspondences re-found every iteration with a
//! shrinking search distance (the anchor's 5 -> 3.2 -> 1 m schedule, `docs/anchors.md` 3.A.8),
//! and degeneracy handling by solution remapping (Zhang et al., ICRA 2016).
//!
//! Perturbation: `R <- R Exp(dtheta)`, `t <- t + R dt` with the tangent `[dtheta; dt]`, so for a
//! body point `p` mapped to `p_w = R p + t`: `d p_w / d dtheta = -R [p]x`, `d p_w / d dt = R`.
//!
//! Degeneracy: the 6x6 Gauss-Newton Hessian `H = sum w J^T J` is scaled so rotation is in metres
//! at a lever arm `L = rotation_scale_m` (`H' = S^-1 H S^-1`, `S = diag(L, L, L, 1, 1, 1)`) and
//! divided by the total weight, making its eigenvalues the fraction of unit-residual information
//! per direction: 0.1-0.3 in a box room; along a featureless corridor's axis about 1e-4, and
//! about 4e-3 for the roll about that axis (lever arm only the corridor's half-width); on
//! simulator sweeps (`mmsim` office and hall, VLP-16 alone) the weakest direction, the roll,
//! gave 4.6e-3. The default threshold 0.002 separates these. A fixed `L` keeps the measure
//! independent of the room size (with `L` = the RMS range, 20 m in the hall, the same roll
//! read 1.2e-3 and was flagged).
//! Directions with eigenvalue below `degenerate_eigenvalue` get no update: the step is the
//! pseudo-inverse solution restricted to the well-constrained eigenvectors, so the pose keeps
//! the prediction along degenerate directions. The frame is then reported `degenerate`.
//!
//! Determinism: correspondence search and accumulation run in fixed chunks of `chunk_size`
//! points in parallel; chunk results are collected in order and summed sequentially.

use super::lidar_factors::robust_gate_m;
use super::local_map::LocalMap;
use crate::geom::Pose;
use crate::geom::lie::{exp_so3, hat};
use crate::merge::MergedFrame;
use crate::spatial::{Neighbour, voxel_downsample};
use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Translation3, Vector3, Vector6};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Robust kernel applied to each residual's norm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustKernel {
    Huber,
    Cauchy,
}

/// `[scan_to_map]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScanToMapParams {
    pub max_iterations: usize,
    /// Correspondence search distance of the first iteration (m).
    pub max_corr_dist_start_m: f64,
    /// Final (smallest) correspondence search distance (m).
    pub max_corr_dist_end_m: f64,
    /// Factor applied to the search distance after each iteration.
    pub corr_dist_shrink: f64,
    pub kernel: RobustKernel,
    /// Robust kernel scale (m).
    pub kernel_scale_m: f64,
    /// Converged when the rotation step is below this (rad) ...
    pub converge_rotation_rad: f64,
    /// ... and the translation step below this (m), at the final search distance.
    pub converge_translation_m: f64,
    /// Fewer matched residuals than this: keep the prediction.
    pub min_matches: usize,
    /// Normalized Hessian eigenvalue below which a direction is degenerate (see module docs).
    pub degenerate_eigenvalue: f64,
    /// Length `L` (m) that converts rotation into metres for the degeneracy test; 0 uses the
    /// frame's RMS range instead.
    pub rotation_scale_m: f64,
    /// Adaptive outlier gate: from the second iteration on, residuals larger than
    /// `gate_sigmas` robust standard deviations (1.4826 x median of the previous iteration's
    /// matched residuals) get no weight. Removes wrong matches near map corners, where a few
    /// neighbours from two faces fit a tilted plane within `plane_max_deviation_m`.
    pub gate_sigmas: f64,
    /// The gate never goes below this (m).
    pub gate_min_m: f64,
    /// Weight of edge residuals relative to plane residuals.
    pub edge_weight: f64,
    /// A point's correspondence is searched again only after it moved more than this since
    /// its last search (m); 0 searches every iteration. A quarter of the map's plane leaf: the
    /// neighbours' plane still holds there, and fewer re-searches mean fewer correspondences
    /// flipping between iterations (docs/benchmarks.md, twenty-third session).
    pub reuse_distance_m: f64,
    /// Points per parallel chunk (fixed, so results do not depend on the thread count).
    pub chunk_size: usize,
    /// Plane budget of the registration: a frame with more planes registers a spatially even
    /// subset, the planes downsampled at a voxel leaf that starts at `plane_budget_leaf_m` and
    /// grows until the budget holds (at most [`MAX_PLANE_LEAF_FACTOR`] times); 0: all planes.
    /// The map still receives every plane. Large open scenes (a hall seen to 40 m) give over
    /// 4 000 merged planes per sweep, whose correspondence searches dominate the solve while
    /// adding little constraint (docs/benchmarks.md, sixth session).
    pub max_planes: usize,
    /// First voxel leaf of the plane budget (m).
    pub plane_budget_leaf_m: f64,
}

/// The plane budget's leaf grows to at most this multiple of `plane_budget_leaf_m`.
pub const MAX_PLANE_LEAF_FACTOR: f64 = 4.0;
/// Least growth of the plane budget's leaf per step.
pub const PLANE_LEAF_GROWTH: f64 = 1.25;

impl Default for ScanToMapParams {
    fn default() -> Self {
        ScanToMapParams {
            max_iterations: 30,
            max_corr_dist_start_m: 5.0,
            max_corr_dist_end_m: 1.0,
            corr_dist_shrink: 0.6,
            kernel: RobustKernel::Huber,
            kernel_scale_m: 0.1,
            converge_rotation_rad: 1e-5,
            converge_translation_m: 1e-4,
            min_matches: 30,
            degenerate_eigenvalue: 0.002,
            rotation_scale_m: 10.0,
            gate_sigmas: 3.0,
            gate_min_m: 0.01,
            edge_weight: 1.0,
            reuse_distance_m: 0.1,
            chunk_size: 512,
            max_planes: 3000,
            plane_budget_leaf_m: 0.5,
        }
    }
}

/// Outcome of one scan-to-map solve.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanToMapResult {
    pub world_from_body: Pose,
    pub iterations: usize,
    /// The step fell below the convergence bounds (false: iteration cap or too few matches).
    pub converged: bool,
    /// Matches at the final pose (within the outlier gate). When converged, these and the
    /// Hessian come from the last iteration, whose step was below the convergence bounds.
    pub num_edge_matches: usize,
    pub num_plane_matches: usize,
    /// Matches rejected by the outlier gate at the final pose.
    pub num_gated: usize,
    /// The final outlier gate (m).
    pub gate_m: f64,
    /// RMS of the inlier (unweighted) residual distances at the final pose (m).
    pub rmse_m: f64,
    /// Some direction had a normalized Hessian eigenvalue below `degenerate_eigenvalue`.
    pub degenerate: bool,
    /// Smallest normalized eigenvalue (see module docs); 0 when nothing matched.
    pub min_eigenvalue: f64,
    /// Number of degenerate directions (0..=6).
    pub degenerate_directions: usize,
    /// Gauss-Newton Hessian `sum w J^T J` at the final pose, tangent `[dtheta; dt]`.
    pub hessian: Matrix6<f64>,
}

/// Sums of one linearization, and the matched residual norms (for the next gate).
#[derive(Clone, Debug)]
struct Normal {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    weight: f64,
    sq_sum: f64,
    edges: usize,
    planes: usize,
    gated: usize,
    dists: Vec<f64>,
}

impl Normal {
    fn zero() -> Normal {
        Normal {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            weight: 0.0,
            sq_sum: 0.0,
            edges: 0,
            planes: 0,
            gated: 0,
            dists: Vec::new(),
        }
    }

    fn add(mut self, o: &Normal) -> Normal {
        self.gated += o.gated;
        self.dists.extend_from_slice(&o.dists);
        self.h += o.h;
        self.g += o.g;
        self.weight += o.weight;
        self.sq_sum += o.sq_sum;
        self.edges += o.edges;
        self.planes += o.planes;
        self
    }

    /// Records a residual of norm `dist`: `None` when the gate rejects it, else its weight
    /// (`base_w` times the kernel's), added to the total.
    fn weigh(
        &mut self,
        dist: f64,
        gate: f64,
        base_w: f64,
        params: &ScanToMapParams,
    ) -> Option<f64> {
        self.dists.push(dist);
        if dist > gate {
            self.gated += 1;
            return None;
        }
        let w = base_w * kernel_weight(params.kernel, params.kernel_scale_m, dist);
        self.weight += w;
        Some(w)
    }

    fn matches(&self) -> usize {
        self.edges + self.planes
    }

    /// The gate for the next iteration: `gate_sigmas` robust sigmas of these residuals.
    fn next_gate(&mut self, params: &ScanToMapParams) -> f64 {
        robust_gate_m(&mut self.dists, params.gate_sigmas, params.gate_min_m)
    }
}

/// Solves the body pose of `frame` against `map`, starting from `prediction` (see module docs).
pub fn scan_to_map(
    frame: &MergedFrame,
    map: &LocalMap,
    prediction: &Pose,
    params: &ScanToMapParams,
) -> ScanToMapResult {
    let thinned = within_plane_budget(frame, params);
    let frame = thinned.as_ref().unwrap_or(frame);
    let scale = if params.rotation_scale_m > 0.0 {
        params.rotation_scale_m
    } else {
        rms_range(frame)
    };
    let mut pose = *prediction;
    let mut max_d = params.max_corr_dist_start_m.max(params.max_corr_dist_end_m);
    let (mut iterations, mut gate, mut last) = (0, f64::INFINITY, None);
    let mut caches = Caches::new(frame);
    while iterations < params.max_iterations {
        let mut ne = linearize(frame, map, &pose, max_d, gate, params, &mut caches);
        if ne.matches() < params.min_matches.max(6) {
            break;
        }
        iterations += 1;
        let used_gate = gate;
        let at_end = max_d <= params.max_corr_dist_end_m;
        gate = ne.next_gate(params);
        let (delta, _, _) = remapped_step(&ne, scale, params.degenerate_eigenvalue);
        pose = retract(&pose, &delta);
        let small = delta.fixed_rows::<3>(0).norm() < params.converge_rotation_rad
            && delta.fixed_rows::<3>(3).norm() < params.converge_translation_m;
        if at_end && small {
            // The step is below the bounds: this linearization describes the final pose.
            last = Some((ne, used_gate));
            break;
        }
        max_d = (max_d * params.corr_dist_shrink).max(params.max_corr_dist_end_m);
    }
    let solve = Solve {
        pose,
        iterations,
        gate,
        last,
    };
    finish(frame, map, solve, scale, params, &mut caches)
}

/// `frame` with its planes within `max_planes` (see [`ScanToMapParams::max_planes`]); `None`
/// when they already are. Each step downsamples the previous step's planes at a leaf grown by
/// the square root of the excess (a surface's count falls with the leaf squared), at least by
/// [`PLANE_LEAF_GROWTH`].
fn within_plane_budget(frame: &MergedFrame, params: &ScanToMapParams) -> Option<MergedFrame> {
    let budget = params.max_planes;
    if budget == 0 || frame.planes.len() <= budget || params.plane_budget_leaf_m <= 0.0 {
        return None;
    }
    let max_leaf_m = MAX_PLANE_LEAF_FACTOR * params.plane_budget_leaf_m;
    let mut leaf_m = params.plane_budget_leaf_m;
    let mut planes = voxel_downsample(&frame.planes, leaf_m, |p| p.xyz);
    while planes.len() > budget && leaf_m < max_leaf_m {
        let excess = planes.len() as f64 / budget as f64;
        leaf_m = (leaf_m * excess.sqrt().max(PLANE_LEAF_GROWTH)).min(max_leaf_m);
        planes = voxel_downsample(&planes, leaf_m, |p| p.xyz);
    }
    Some(MergedFrame {
        t_ref: frame.t_ref,
        edges: frame.edges.clone(),
        planes,
        per_sensor: frame.per_sensor.clone(),
        bad_frames: frame.bad_frames.clone(),
    })
}

/// State at the end of the iterations; `last` is the converged iteration's linearization and
/// its gate (absent when the iterations stopped without converging).
struct Solve {
    pose: Pose,
    iterations: usize,
    gate: f64,
    last: Option<(Normal, f64)>,
}

fn finish(
    frame: &MergedFrame,
    map: &LocalMap,
    solve: Solve,
    scale: f64,
    params: &ScanToMapParams,
    caches: &mut Caches,
) -> ScanToMapResult {
    let Solve {
        pose,
        iterations,
        gate,
        last,
    } = solve;
    let converged = last.is_some();
    let (ne, gate) = last.unwrap_or_else(|| {
        let end_d = params.max_corr_dist_end_m;
        let ne = linearize(frame, map, &pose, end_d, gate, params, caches);
        (ne, gate)
    });
    let (_, min_eig, n_degenerate) = remapped_step(&ne, scale, params.degenerate_eigenvalue);
    let n = ne.matches();
    ScanToMapResult {
        world_from_body: pose,
        iterations,
        converged,
        num_edge_matches: ne.edges,
        num_plane_matches: ne.planes,
        num_gated: ne.gated,
        gate_m: gate,
        rmse_m: if n > 0 {
            (ne.sq_sum / n as f64).sqrt()
        } else {
            0.0
        },
        degenerate: n_degenerate > 0,
        min_eigenvalue: min_eig,
        degenerate_directions: n_degenerate,
        hessian: ne.h,
    }
}

/// `R <- R Exp(dtheta)`, `t <- t + R dt`.
fn retract(pose: &Pose, delta: &Vector6<f64>) -> Pose {
    let dtheta = delta.fixed_rows::<3>(0).into_owned();
    let dt = delta.fixed_rows::<3>(3).into_owned();
    let rotation = pose.rotation * exp_so3(&dtheta);
    let t = pose.translation.vector + pose.rotation * dt;
    Pose::from_parts(Translation3::from(t), rotation)
}

/// RMS body-frame range of the frame's points (rotation scale `L`), at least 1 m.
fn rms_range(frame: &MergedFrame) -> f64 {
    let pts = frame.edges.iter().chain(&frame.planes);
    let n = frame.edges.len() + frame.planes.len();
    if n == 0 {
        return 1.0;
    }
    (pts.map(|p| p.xyz.norm_squared()).sum::<f64>() / n as f64)
        .sqrt()
        .max(1.0)
}

/// The Gauss-Newton step restricted to well-constrained directions, the smallest normalized
/// eigenvalue and the number of degenerate directions.
fn remapped_step(ne: &Normal, scale: f64, threshold: f64) -> (Vector6<f64>, f64, usize) {
    if ne.weight <= 0.0 {
        return (Vector6::zeros(), 0.0, 6);
    }
    let s_inv = Vector6::new(1.0 / scale, 1.0 / scale, 1.0 / scale, 1.0, 1.0, 1.0);
    let hs = Matrix6::from_fn(|i, j| ne.h[(i, j)] * s_inv[i] * s_inv[j] / ne.weight);
    let gs = ne.g.component_mul(&s_inv) / ne.weight;
    let eig = SymmetricEigen::new(hs);
    let mut step = Vector6::zeros();
    let mut degenerate = 0;
    for (k, &lambda) in eig.eigenvalues.iter().enumerate() {
        if lambda < threshold {
            degenerate += 1;
            continue;
        }
        let v = eig.eigenvectors.column(k);
        step -= v * (v.dot(&gs) / lambda);
    }
    let min_eig = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    (step.component_mul(&s_inv), min_eig.max(0.0), degenerate)
}

/// The correspondence of one frame point, kept across iterations while the point moves less
/// than `reuse_distance_m` from where it was searched (`None`: not searched yet).
#[derive(Clone, Copy, Debug, Default)]
struct Cached {
    searched: Option<Search>,
}

#[derive(Clone, Copy, Debug)]
struct Search {
    /// World position of the point when it was searched.
    p_w: Vector3<f64>,
    /// The match found there (`None`: none within the search distance of that time).
    term: Option<Term>,
}

/// Per-point correspondence caches for the edges and planes of one frame.
struct Caches {
    edges: Vec<Cached>,
    planes: Vec<Cached>,
}

impl Caches {
    fn new(frame: &MergedFrame) -> Caches {
        Caches {
            edges: vec![Cached::default(); frame.edges.len()],
            planes: vec![Cached::default(); frame.planes.len()],
        }
    }
}

/// Correspondences and normal equations at `pose`, in fixed chunks, summed in order.
fn linearize(
    frame: &MergedFrame,
    map: &LocalMap,
    pose: &Pose,
    max_d: f64,
    gate: f64,
    params: &ScanToMapParams,
    caches: &mut Caches,
) -> Normal {
    let chunk = params.chunk_size.max(1);
    // Edges and planes in one parallel loop (one hand-over to the pool per iteration, not
    // two), their chunks' sums collected in order: edges first, then planes.
    let edge_parts = frame
        .edges
        .par_chunks(chunk)
        .zip(caches.edges.par_chunks_mut(chunk))
        .map(|(c, cache)| {
            let term = |q: &Vector3<f64>, s: &mut Vec<Neighbour>| edge_term(map, q, max_d, s);
            let pts = c.iter().map(|p| p.xyz);
            accumulate(pts, cache, pose, max_d, term, gate, params)
        });
    let plane_parts = frame
        .planes
        .par_chunks(chunk)
        .zip(caches.planes.par_chunks_mut(chunk))
        .map(|(c, cache)| {
            let term = |q: &Vector3<f64>, s: &mut Vec<Neighbour>| plane_term(map, q, max_d, s);
            let pts = c.iter().map(|p| p.xyz);
            accumulate(pts, cache, pose, max_d, term, gate, params)
        });
    let parts: Vec<Normal> = edge_parts.chain(plane_parts).collect();
    parts.iter().fold(Normal::zero(), |acc, n| acc.add(n))
}

/// A correspondence: a line (`r = A (p_w - c)` with the projector `A = I - d d^T`, three
/// rows) or a plane (`r = n^T (p_w - c)`, one row). `reach_m` is the distance from the query to
/// the farthest map neighbour used.
#[derive(Clone, Copy, Debug)]
struct Term {
    shape: Shape,
    c: Vector3<f64>,
    reach_m: f64,
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    Line { projector: Matrix3<f64> },
    Plane { normal: Vector3<f64> },
}

fn edge_term(
    map: &LocalMap,
    p_w: &Vector3<f64>,
    max_d: f64,
    s: &mut Vec<Neighbour>,
) -> Option<Term> {
    let m = map.edge_match(p_w, max_d, s)?;
    let d = m.direction;
    Some(Term {
        shape: Shape::Line {
            projector: Matrix3::identity() - d * d.transpose(),
        },
        c: m.point,
        reach_m: m.reach_m,
    })
}

fn plane_term(
    map: &LocalMap,
    p_w: &Vector3<f64>,
    max_d: f64,
    s: &mut Vec<Neighbour>,
) -> Option<Term> {
    let m = map.plane_match(p_w, max_d, s)?;
    Some(Term {
        shape: Shape::Plane { normal: m.normal },
        c: m.centroid,
        reach_m: m.reach_m,
    })
}

/// The point's correspondence at `p_w`: the cached one while the point stayed within
/// `reuse_distance_m` of where it was searched (the search distance only shrinks, so a cached
/// miss stays a miss and a cached match is dropped once its neighbours are out of reach),
/// otherwise a new search.
fn lookup(
    cache: &mut Cached,
    p_w: &Vector3<f64>,
    max_d: f64,
    reuse_m: f64,
    search: impl FnOnce() -> Option<Term>,
) -> Option<Term> {
    if let Some(s) = &cache.searched {
        let moved = (p_w - s.p_w).norm();
        if moved < reuse_m {
            return s.term.filter(|t| t.reach_m + moved <= max_d);
        }
    }
    let term = search();
    cache.searched = Some(Search { p_w: *p_w, term });
    term
}

/// The normal equations of the points' correspondences (lines weighted by `edge_weight`).
fn accumulate(
    points: impl Iterator<Item = Vector3<f64>>,
    cache: &mut [Cached],
    pose: &Pose,
    max_d: f64,
    term: impl Fn(&Vector3<f64>, &mut Vec<Neighbour>) -> Option<Term>,
    gate: f64,
    params: &ScanToMapParams,
) -> Normal {
    let mut ne = Normal::zero();
    let mut scratch = Vec::new();
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    for (p, cached) in points.zip(cache.iter_mut()) {
        let p_w = pose.transform_point(&p.into()).coords;
        let found = lookup(cached, &p_w, max_d, params.reuse_distance_m, || {
            term(&p_w, &mut scratch)
        });
        let Some(t) = found else {
            continue;
        };
        let v = p_w - t.c;
        match &t.shape {
            Shape::Line { projector } => {
                let r = projector * v;
                let dist = r.norm();
                let Some(w) = ne.weigh(dist, gate, params.edge_weight, params) else {
                    continue;
                };
                let j = line_jacobian(projector, &rot, &p);
                ne.h += w * j.transpose() * j;
                ne.g += w * j.transpose() * r;
                ne.sq_sum += dist * dist;
                ne.edges += 1;
            }
            Shape::Plane { normal } => {
                let r = normal.dot(&v);
                let dist = (r * r).sqrt();
                let Some(w) = ne.weigh(dist, gate, 1.0, params) else {
                    continue;
                };
                // one row: `w j^T j` and `w j^T r` as outer products, not 3x6 products of
                // which two rows are zero
                let j = plane_jacobian(normal, &rot, &p);
                let wj = w * j;
                for (col, &jc) in j.iter().enumerate() {
                    for (row, &wjr) in wj.iter().enumerate() {
                        ne.h[(row, col)] += wjr * jc;
                    }
                }
                ne.g += wj * r;
                ne.sq_sum += dist * dist;
                ne.planes += 1;
            }
        }
    }
    ne
}

/// `d r / d [dtheta; dt] = A [-R [p]x, R]` for `r = A (R p + t - c)`.
fn line_jacobian(
    a: &Matrix3<f64>,
    rot: &Matrix3<f64>,
    p: &Vector3<f64>,
) -> nalgebra::Matrix3x6<f64> {
    let mut j = nalgebra::Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-a * rot * hat(p)));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(a * rot));
    j
}

/// `d r / d [dtheta; dt] = [-n^T R [p]x, n^T R]` for `r = n^T (R p + t - c)`, as a column.
fn plane_jacobian(n: &Vector3<f64>, rot: &Matrix3<f64>, p: &Vector3<f64>) -> Vector6<f64> {
    let rotation_part = (-n).transpose() * rot * hat(p);
    let translation_part = n.transpose() * rot;
    Vector6::new(
        rotation_part[0],
        rotation_part[1],
        rotation_part[2],
        translation_part[0],
        translation_part[1],
        translation_part[2],
    )
}

/// IRLS weight of a residual with norm `r`.
fn kernel_weight(kernel: RobustKernel, scale: f64, r: f64) -> f64 {
    match kernel {
        RobustKernel::Huber if r > scale => scale / r,
        RobustKernel::Huber => 1.0,
        RobustKernel::Cauchy => 1.0 / (1.0 + (r / scale).powi(2)),
    }
}

#[cfg(test)]
mod tests;
