//! Analysis of one channel (ring or line): continuity, breaks, along-channel scatter test and
//! per-sector caps. See the parent module docs for the method.

use super::FeatureLabel;
use crate::spatial::{scatter_of_sums, sym3_eigenvalues};
use nalgebra::{Matrix3, Vector3};

/// The per-channel thresholds, shared by both LiDAR kinds (built from their params).
#[derive(Clone, Debug)]
pub(crate) struct ChannelConfig {
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub depth_jump_m: f64,
    pub depth_jump_ratio: f64,
    pub gap_ratio: f64,
    pub min_half_window: usize,
    pub max_half_window: usize,
    pub arm_length_m: f64,
    pub plane_max_ratio: f64,
    pub arm_max_ratio: f64,
    pub edge_min_ratio: f64,
    pub edge_max_cos: f64,
    pub grazing_max_cos: f64,
    /// Range noise (1 sigma) of the sensor.
    pub noise_m: f64,
    pub occlusion_margin: usize,
    pub sectors: usize,
    pub max_edges_per_sector: usize,
    pub max_planes_per_sector: usize,
    /// Place line edges at the intersection of their arms ([`corner_point`]).
    pub refine_lines: bool,
    /// Place breaks half a spacing beyond the last near sample ([`break_point`]).
    pub refine_breaks: bool,
    /// Breaks are edge features (else they only bound the segments).
    pub use_breaks: bool,
}

impl ChannelConfig {
    /// Planes are decided along the channel (a spinning ring); an infinite `plane_max_ratio`
    /// leaves them to the sweep's 3D neighbourhood (solid-state, `features::Neighbourhood`).
    fn planes_along_channel(&self) -> bool {
        self.plane_max_ratio != f64::INFINITY
    }

    /// The index ranges `lo..hi` of the sectors of a channel of `n` points, in order: the
    /// sectors every per-sector cap counts in.
    pub(crate) fn sector_ranges(&self, n: usize) -> impl Iterator<Item = (usize, usize)> {
        let sectors = self.sectors;
        (0..sectors).map(move |s| (n * s / sectors, n * (s + 1) / sectors))
    }
}

/// A valid point of a channel: position in the sensor frame, range, index in the input.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChannelPt {
    pub p: Vector3<f64>,
    pub range: f64,
    pub src: usize,
}

/// What the analysis found for one point of a channel (kept small: one per input point, read
/// again by the solid-state 3D tests and the per-sector selection).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PointEval {
    /// `l2 / l1` of the centred window (the bend).
    pub bend: f64,
    /// Plane score (smaller = flatter) if the point is a plane: along a channel the centred
    /// window's spread ratio ([`Window::spread_ratio`]), in 3D (solid-state) `l3 / l2` of the
    /// block. Only a sector with more planes than its cap ranks them.
    pub plane_score: Option<f64>,
    /// 1-sigma uncertainty of an edge's position along the channel from the sampling (m):
    /// the edge is somewhere in a gap of one spacing `s` (`s / sqrt(12)` about its refined
    /// position, `s / sqrt(3)` RMS about a raw break's sample); 0 for a refined line edge.
    /// Single precision, as the feature point carries it.
    pub spread_m: f32,
    /// Neighbours used on each side (adapted to the point spacing).
    pub half: u32,
    /// Where the edge's position between the samples is in [`ChannelEval::refined`], if it was
    /// refined (see [`corner_point`] and [`break_point`]; [`NOT_REFINED`]: the sample itself).
    refined: u32,
    /// Full window inside a continuous segment, not grazing, not occluded.
    pub usable: bool,
    pub grazing: bool,
    pub occluded: bool,
    /// Edge label (line or break), if any.
    pub label: Option<FeatureLabel>,
}

/// [`PointEval::refined`] of a point kept at its sample.
const NOT_REFINED: u32 = u32::MAX;

impl Default for PointEval {
    fn default() -> Self {
        PointEval {
            bend: 0.0,
            plane_score: None,
            spread_m: 0.0,
            half: 0,
            refined: NOT_REFINED,
            usable: false,
            grazing: false,
            occluded: false,
            label: None,
        }
    }
}

impl PointEval {
    fn half(&self) -> usize {
        self.half as usize
    }
}

/// The analysis of one channel: a [`PointEval`] per point and the refined edge positions they
/// refer to (few: only edges are refined, and only with `refine_edges`).
#[derive(Clone, Debug, Default)]
pub(crate) struct ChannelEval {
    pub points: Vec<PointEval>,
    refined: Vec<Vector3<f64>>,
}

impl ChannelEval {
    /// The refined position of point `e`, if it has one.
    pub(crate) fn refined(&self, e: &PointEval) -> Option<Vector3<f64>> {
        self.refined.get(e.refined as usize).copied()
    }
}

/// Stores a refined edge position in `refined`; what [`PointEval::refined`] holds for it.
fn push_refined(refined: &mut Vec<Vector3<f64>>, at: Option<Vector3<f64>>) -> u32 {
    match (at, u32::try_from(refined.len())) {
        (Some(p), Ok(i)) if i != NOT_REFINED => {
            refined.push(p);
            i
        }
        _ => NOT_REFINED,
    }
}

/// A run is straight if its RMS deviation from a line (sqrt of `l2`) stays within this many
/// noise sigmas (plus the ratio term): a noisy straight run has `l2` about sigma^2.
const STRAIGHT_SIGMAS: f64 = 1.5;
/// A window is bent if its RMS deviation exceeds this many sigmas. A 90-degree corner with
/// arms of length `a` has `l2 = a^2 / 24`: with sigma = 3 cm, arms of 0.4 m clear 2 sigma.
const BENT_SIGMAS: f64 = 2.0;
// A window straight within `STRAIGHT_SIGMAS` is never bent (`scatter_test` relies on it).
const _: () = assert!(STRAIGHT_SIGMAS <= BENT_SIGMAS);

/// Power-iteration steps of [`Prefix::principal_line`]: the chord starts within a few degrees
/// of the principal direction and each step shrinks the error by `l2 / l1 < arm_max_ratio`.
const POWER_STEPS: usize = 4;

/// Running sums for O(1) window scatter matrices (one record per prefix: the coordinate sums
/// and the six distinct second moments, relative to the first point so they stay well
/// conditioned), and the channel's points for chord directions.
struct Prefix<'a> {
    sums: Vec<[f64; 9]>,
    origin: Vector3<f64>,
    pts: &'a [ChannelPt],
}

impl<'a> Prefix<'a> {
    fn new(pts: &'a [ChannelPt]) -> Prefix<'a> {
        let origin = pts.first().map(|c| c.p).unwrap_or_else(Vector3::zeros);
        let mut sums = Vec::with_capacity(pts.len() + 1);
        let mut acc = [0.0; 9];
        sums.push(acc);
        // (an `extend` over the slice: one capacity check, not one per point)
        sums.extend(pts.iter().map(|c| {
            let [x, y, z] = (c.p - origin).into();
            for (a, v) in acc
                .iter_mut()
                .zip([x, y, z, x * x, x * y, x * z, y * y, y * z, z * z])
            {
                *a += v;
            }
            acc
        }));
        Prefix { sums, origin, pts }
    }

    /// The centroid of points `lo..=hi`.
    fn centroid(&self, lo: usize, hi: usize) -> Option<Vector3<f64>> {
        let n = (hi + 1).checked_sub(lo)? as f64;
        let (a, b) = (self.sums.get(hi + 1)?, self.sums.get(lo)?);
        Some(self.origin + Vector3::new(a[0] - b[0], a[1] - b[1], a[2] - b[2]) / n)
    }

    /// The least-squares line through points `lo..=hi`: centroid and principal direction
    /// (power iteration from the chord, which converges in a few steps on a straight run
    /// where `l2 / l1` is below a percent). `None` if degenerate.
    fn principal_line(&self, lo: usize, hi: usize) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let w = self.window(lo, hi)?;
        let mut dir = w.dir;
        for _ in 0..POWER_STEPS {
            dir = (w.scatter * dir).try_normalize(1e-300)?;
        }
        Some((self.centroid(lo, hi)?, dir))
    }

    /// The scatter matrix of points `lo..=hi` and the chord direction from the first to the
    /// last point (the principal direction of a straight run, and a stable "along the scan"
    /// direction for the grazing test of a bent one). `None` if degenerate.
    fn window(&self, lo: usize, hi: usize) -> Option<Window> {
        let n = (hi + 1).checked_sub(lo)? as f64;
        let (a, b) = (self.sums.get(hi + 1)?, self.sums.get(lo)?);
        let scatter = scatter_of_sums(n, std::array::from_fn(|k| a[k] - b[k]));
        let chord = self.pts.get(hi)?.p - self.pts.get(lo)?.p;
        let len = chord.norm();
        // (as `try_normalize(1e-12)`, with one division instead of three)
        let dir = (len > 1e-12).then(|| chord * (1.0 / len))?;
        Some(Window::new(scatter, dir))
    }

    /// The scatter eigenvalues and chord direction of points `lo..=hi`.
    fn line_fit(&self, lo: usize, hi: usize) -> Option<Fit> {
        self.window(lo, hi)?.fit()
    }
}

/// A run of points: its scatter matrix `S`, chord direction `d`, and `S d` and the chord's
/// Rayleigh quotient `d^T S d`, which both the straightness bound and the plane score use.
struct Window {
    scatter: Matrix3<f64>,
    dir: Vector3<f64>,
    scatter_dir: Vector3<f64>,
    rayleigh: f64,
}

impl Window {
    fn new(scatter: Matrix3<f64>, dir: Vector3<f64>) -> Window {
        let scatter_dir = scatter * dir;
        Window {
            scatter,
            dir,
            scatter_dir,
            rayleigh: dir.dot(&scatter_dir),
        }
    }

    /// The largest two eigenvalues (closed form); `None` if the run has no spread.
    fn fit(&self) -> Option<Fit> {
        let [l1, l2, _] = sym3_eigenvalues(&self.scatter);
        (l1 > 0.0).then_some(Fit {
            l1,
            l2: l2.max(0.0),
            dir: self.dir,
        })
    }

    /// `(l2 + l3) / l1`, the mean squared distance of the run from its line relative to its
    /// spread along it (how a plane candidate along a channel is ranked: the flatter, the
    /// smaller), without the eigenvalues: `l1` is estimated from the chord direction `d` by
    /// `|S d|^2 / d^T S d`, which lies between the chord's Rayleigh quotient and `l1` and, with
    /// the chord `e` radians off the principal direction, is within `l2 e^2` of `l1`, far below
    /// `l2` on a straight run. Infinite for a run without spread.
    fn spread_ratio(&self) -> f64 {
        let r = self.rayleigh;
        if r.is_nan() || r <= 0.0 {
            return f64::INFINITY;
        }
        // `(trace - l1) / l1` with `l1 = |S d|^2 / r`, in one division
        let sd2 = self.scatter_dir.norm_squared();
        (self.scatter.trace() * r - sd2).max(0.0) / sd2
    }

    /// `fit()` would be straight within `ratio` plus `dev_m` ([`Fit::is_straight`]): decided
    /// without the eigenvalues when the run is clearly straight. The Rayleigh quotient `r` of
    /// the chord direction bounds `l1` from below, so `l2 <= trace - l1 <= trace - r`; a `true`
    /// is certain (up to rounding), a `false` only means "look closer".
    fn surely_straight(&self, ratio: f64, dev_m: f64) -> bool {
        let r = self.rayleigh;
        r > 0.0 && self.scatter.trace() - r < ratio * r + dev_m * dev_m
    }
}

/// Largest two scatter eigenvalues of a run of points and its principal direction.
#[derive(Clone, Copy, Debug)]
struct Fit {
    l1: f64,
    l2: f64,
    dir: Vector3<f64>,
}

impl Fit {
    /// Straight within `ratio` of the spread plus an RMS deviation of `dev_m`.
    fn is_straight(&self, ratio: f64, dev_m: f64) -> bool {
        self.l2 < ratio * self.l1 + dev_m * dev_m
    }
}

/// Analyses one channel in time order; one [`PointEval`] per point.
pub(crate) fn analyze(pts: &[ChannelPt], cfg: &ChannelConfig) -> ChannelEval {
    if pts.is_empty() {
        return ChannelEval::default();
    }
    // steps[i]: from point i to i + 1, with its length
    let steps: Vec<(Step, f64)> = pts
        .windows(2)
        .map(|w| match w {
            [a, b] => step(a, b, cfg),
            _ => (Step::Continuous, 0.0),
        })
        .collect();
    let seg = segment_ids(&steps);
    let mut ev: Vec<PointEval> = (0..pts.len())
        .map(|i| PointEval {
            half: u32::try_from(half_window(&steps, i, cfg)).unwrap_or(u32::MAX),
            ..Default::default()
        })
        .collect();
    let prefix = Prefix::new(pts);
    let mut refined = Vec::new();
    mark_jumps(pts, &steps, &seg, &prefix, cfg, &mut ev, &mut refined);
    for i in 0..pts.len() {
        scatter_test(pts, &seg, &prefix, cfg, i, &mut ev, &mut refined);
    }
    suppress_non_max_lines(&mut ev);
    ChannelEval {
        points: ev,
        refined,
    }
}

/// Neighbours per side so that an arm spans about `arm_length_m` (a fixed point count would
/// span a few centimetres at short range, where range noise hides any corner).
fn half_window(steps: &[(Step, f64)], i: usize, cfg: &ChannelConfig) -> usize {
    // the spacing to each neighbour in the same segment
    let gap = |k: usize| -> Option<f64> {
        let &(s, d) = steps.get(k)?;
        (s == Step::Continuous).then_some(d)
    };
    let (sum, n) = match (i.checked_sub(1).and_then(gap), gap(i)) {
        (Some(a), Some(b)) => (a + b, 2.0),
        (Some(d), None) | (None, Some(d)) => (d, 1.0),
        (None, None) => (0.0, 0.0),
    };
    let lo = cfg.min_half_window.max(2);
    // no spacing (or no neighbour in the segment): the shortest window
    if sum.is_nan() || sum <= 0.0 {
        return lo;
    }
    // `arm / spacing` with `spacing = sum / n`, in one division
    let k = crate::spatial::ceil_i64(cfg.arm_length_m * n / sum).max(0) as usize;
    k.clamp(lo, cfg.max_half_window.max(lo))
}

/// Kind of discontinuity between consecutive points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Step {
    Continuous,
    Jump,
    Gap,
}

/// The kind of step from `a` to `b`, and its length.
fn step(a: &ChannelPt, b: &ChannelPt, cfg: &ChannelConfig) -> (Step, f64) {
    let r = a.range.min(b.range);
    let d = (a.p - b.p).norm();
    let kind = if (a.range - b.range).abs() > cfg.depth_jump_m + cfg.depth_jump_ratio * r {
        Step::Jump
    } else if d > cfg.gap_ratio * r {
        Step::Gap
    } else {
        Step::Continuous
    };
    (kind, d)
}

/// Segment id per point (one more point than steps): consecutive continuous points share an id.
fn segment_ids(steps: &[(Step, f64)]) -> Vec<usize> {
    let mut ids = Vec::with_capacity(steps.len() + 1);
    let mut id = 0usize;
    ids.push(id);
    ids.extend(steps.iter().map(|&(s, _)| {
        id += usize::from(s != Step::Continuous);
        id
    }));
    ids
}

/// Breaks on the near side of each depth jump, occlusion marks on the far side.
fn mark_jumps(
    pts: &[ChannelPt],
    steps: &[(Step, f64)],
    seg: &[usize],
    prefix: &Prefix,
    cfg: &ChannelConfig,
    ev: &mut [PointEval],
    refined: &mut Vec<Vector3<f64>>,
) {
    for (i, &(kind, _)) in steps.iter().enumerate() {
        if kind != Step::Jump {
            continue;
        }
        let (Some(a), Some(b)) = (pts.get(i), pts.get(i + 1)) else {
            continue;
        };
        // near side: i (arm goes backwards) or i + 1 (arm goes forwards)
        let (near, far, dir_back) = if a.range < b.range {
            (i, i + 1, true)
        } else {
            (i + 1, i, false)
        };
        mark_occluded(seg, far, !dir_back, cfg.occlusion_margin, ev);
        let half = ev.get(near).map_or(cfg.min_half_window, PointEval::half);
        if let Some(arm) = arm_range(seg, near, half, dir_back)
            && arm_is_clean(pts, prefix, arm, near, cfg)
            && let Some(e) = ev.get_mut(near)
        {
            e.label = Some(FeatureLabel::Break);
            let s = arm_spacing(pts, arm);
            e.spread_m = (s / 12f64.sqrt()) as f32;
            if cfg.refine_breaks {
                e.refined = push_refined(refined, break_point(pts, prefix, arm, near));
            }
            if e.refined == NOT_REFINED {
                e.spread_m = (s / 3f64.sqrt()) as f32;
            }
        }
    }
}

/// The mean spacing of points `lo..=hi` (m).
fn arm_spacing(pts: &[ChannelPt], (lo, hi): (usize, usize)) -> f64 {
    match (pts.get(lo), pts.get(hi)) {
        (Some(a), Some(b)) if hi > lo => (b.p - a.p).norm() / (hi - lo) as f64,
        _ => 0.0,
    }
}

/// Where the near surface of a depth jump ends: half a spacing beyond its last sample, along
/// its arm (the surface ends somewhere between that sample and the next, which already hit
/// the far side; the spacing, and so the sample's offset, grows with range).
fn break_point(
    pts: &[ChannelPt],
    prefix: &Prefix,
    (lo, hi): (usize, usize),
    near: usize,
) -> Option<Vector3<f64>> {
    let at = pts.get(near)?.p;
    let (_, dir) = prefix.principal_line(lo, hi)?;
    let inner = if near == hi {
        pts.get(lo)?
    } else {
        pts.get(hi)?
    };
    let outward = at - inner.p;
    let spacing = outward.norm() / (hi - lo).max(1) as f64;
    let sign = if dir.dot(&outward) >= 0.0 { 1.0 } else { -1.0 };
    Some(at + dir * (sign * 0.5 * spacing))
}

/// Marks `margin` points of the far segment starting at `far`, going away from the jump.
fn mark_occluded(seg: &[usize], far: usize, backwards: bool, margin: usize, ev: &mut [PointEval]) {
    let Some(&id) = seg.get(far) else { return };
    for k in 0..margin {
        let j = if backwards {
            far.checked_sub(k)
        } else {
            Some(far + k)
        };
        match j {
            Some(j) if seg.get(j) == Some(&id) => {
                if let Some(e) = ev.get_mut(j) {
                    e.occluded = true;
                }
            }
            _ => break,
        }
    }
}

/// The index range of the arm from `i` over `half` neighbours in one direction, if the whole
/// arm lies in `i`'s segment.
fn arm_range(seg: &[usize], i: usize, half: usize, backwards: bool) -> Option<(usize, usize)> {
    let (lo, hi) = if backwards {
        (i.checked_sub(half)?, i)
    } else {
        (i, i + half)
    };
    let id = seg.get(i)?;
    (seg.get(lo)? == id && seg.get(hi)? == id).then_some((lo, hi))
}

/// An arm is clean if it is straight and not seen at grazing incidence.
fn arm_is_clean(
    pts: &[ChannelPt],
    prefix: &Prefix,
    (lo, hi): (usize, usize),
    at: usize,
    cfg: &ChannelConfig,
) -> bool {
    let Some(fit) = prefix.line_fit(lo, hi) else {
        return false;
    };
    fit.is_straight(cfg.arm_max_ratio, STRAIGHT_SIGMAS * cfg.noise_m)
        && !is_grazing(pts, at, &fit.dir, cfg)
}

fn is_grazing(pts: &[ChannelPt], at: usize, dir: &Vector3<f64>, cfg: &ChannelConfig) -> bool {
    pts.get(at)
        .is_none_or(|c| dir.dot(&c.p).abs() > cfg.grazing_max_cos * c.range)
}

/// The centred-window test: plane (straight) or line edge (bent, two straight arms).
fn scatter_test(
    pts: &[ChannelPt],
    seg: &[usize],
    prefix: &Prefix,
    cfg: &ChannelConfig,
    i: usize,
    ev: &mut [PointEval],
    refined: &mut Vec<Vector3<f64>>,
) {
    let Some(k) = ev.get(i).map(PointEval::half) else {
        return;
    };
    let (Some(left), Some(right)) = (arm_range(seg, i, k, true), arm_range(seg, i, k, false))
    else {
        return;
    };
    let Some(window) = prefix.window(left.0, right.1) else {
        return;
    };
    let Some(e) = ev.get_mut(i) else { return };
    // A point that is not a break needs its eigenvalues only if it may be a line edge: a
    // solid-state run's planes are decided in 3D (`features::Neighbourhood`), and a spinning
    // ring's clearly straight window is a plane, scored without eigenvalues. That skips the
    // eigenvalues for most points.
    if e.label.is_none() {
        let along_channel = cfg.planes_along_channel();
        // (a plane window is then straight within the looser line-edge bound too, so it
        // cannot be a line edge: `STRAIGHT_SIGMAS <= BENT_SIGMAS`, and the ratios are checked)
        let plane = along_channel
            && cfg.edge_min_ratio >= cfg.plane_max_ratio
            && window.surely_straight(cfg.plane_max_ratio, STRAIGHT_SIGMAS * cfg.noise_m);
        if plane
            || (!along_channel
                && window.surely_straight(cfg.edge_min_ratio, BENT_SIGMAS * cfg.noise_m))
        {
            e.grazing = is_grazing(pts, i, &window.dir, cfg);
            e.usable = !e.grazing && !e.occluded;
            if plane && e.usable {
                e.plane_score = Some(window.spread_ratio());
            }
            return;
        }
    }
    let Some(fit) = window.fit() else {
        return;
    };
    let grazing = is_grazing(pts, i, &fit.dir, cfg);
    e.bend = fit.l2 / fit.l1;
    e.grazing = grazing;
    e.usable = !grazing && !e.occluded;
    if !e.usable || e.label.is_some() {
        return;
    }
    let bent = !fit.is_straight(cfg.edge_min_ratio, BENT_SIGMAS * cfg.noise_m);
    if bent && is_corner(pts, prefix, left, right, i, cfg) {
        e.label = Some(FeatureLabel::Line);
        if cfg.refine_lines {
            e.refined = push_refined(refined, corner_point(pts, prefix, left, right, i));
        }
        if e.refined == NOT_REFINED {
            e.spread_m = (arm_spacing(pts, (left.0, right.1)) / 12f64.sqrt()) as f32;
        }
    } else if fit.is_straight(cfg.plane_max_ratio, STRAIGHT_SIGMAS * cfg.noise_m) {
        e.plane_score = Some(window.spread_ratio());
    }
}

/// The corner a line edge marks, between the samples: the point nearest to both arms' lines
/// (the window split at the sample where two lines fit it best, that sample in neither arm: it
/// may lie on either face). The sharpest sample is up to a spacing off the corner, on one face
/// or the other, and the spacing grows with range, so the raw samples of one corner seen from
/// far and from near disagree by a range-dependent amount that a forward-looking sensor turns
/// into drift. `None` (keep the sample) if the lines miss each other or the corner lands more
/// than two of the window's largest steps away.
fn corner_point(
    pts: &[ChannelPt],
    prefix: &Prefix,
    left: (usize, usize),
    right: (usize, usize),
    i: usize,
) -> Option<Vector3<f64>> {
    let at = pts.get(i)?.p;
    let (lo, hi) = (left.0, right.1);
    // The arms split where two lines fit best, not at the sharpest sample: where one face is
    // sampled densely and the other sparsely (a wall above a floor seen at grazing incidence)
    // the sharpest bend is a sample or two into the dense face, and splitting there would
    // bend the sparse arm's line towards it.
    let split = best_split(prefix, lo, hi).unwrap_or(i);
    let (l_lo, l_hi) = (lo, split.checked_sub(1)?);
    let (r_lo, r_hi) = (split + 1, hi);
    if l_hi < l_lo + 2 || r_hi < r_lo + 2 {
        return None;
    }
    let (pl, dl) = prefix.principal_line(l_lo, l_hi)?;
    let (pr, dr) = prefix.principal_line(r_lo, r_hi)?;
    let b = dl.dot(&dr);
    let denom = 1.0 - b * b;
    if denom < 0.1 {
        return None;
    }
    let w = pl - pr;
    let (d, e) = (dl.dot(&w), dr.dot(&w));
    let s = (b * e - d) / denom;
    let t = (e - b * d) / denom;
    let corner = 0.5 * ((pl + dl * s) + (pr + dr * t));
    // The largest step in the window: the sparse face's spacing where the two differ.
    let spacing = pts
        .get(lo..=hi)?
        .windows(2)
        .map(|w| match w {
            [a, b] => (b.p - a.p).norm(),
            _ => 0.0,
        })
        .fold(0.0, f64::max);
    ((corner - at).norm() <= 2.0 * spacing).then_some(corner)
}

/// The sample between the two arms of a bent run `lo..=hi`: the `m` that minimizes the summed
/// squared distances of `lo..m` and `m+1..=hi` from their own least-squares lines (each arm at
/// least three points; `m` itself, which may lie on either face, is in neither). `None` if the
/// run is too short.
fn best_split(prefix: &Prefix, lo: usize, hi: usize) -> Option<usize> {
    let sse = |a: usize, b: usize| -> Option<f64> {
        let w = prefix.window(a, b)?;
        let [l1, _, _] = sym3_eigenvalues(&w.scatter);
        Some((w.scatter.trace() - l1).max(0.0) * (b + 1 - a) as f64)
    };
    let mut best: Option<(f64, usize)> = None;
    for m in (lo + 3)..hi.saturating_sub(2) {
        let (Some(a), Some(b)) = (sse(lo, m - 1), sse(m + 1, hi)) else {
            continue;
        };
        if best.is_none_or(|(c, _)| a + b < c) {
            best = Some((a + b, m));
        }
    }
    best.map(|(_, m)| m)
}

fn is_corner(
    pts: &[ChannelPt],
    prefix: &Prefix,
    left: (usize, usize),
    right: (usize, usize),
    i: usize,
    cfg: &ChannelConfig,
) -> bool {
    let (Some(l), Some(r)) = (
        prefix.line_fit(left.0, left.1),
        prefix.line_fit(right.0, right.1),
    ) else {
        return false;
    };
    l.is_straight(cfg.arm_max_ratio, STRAIGHT_SIGMAS * cfg.noise_m)
        && r.is_straight(cfg.arm_max_ratio, STRAIGHT_SIGMAS * cfg.noise_m)
        && l.dir.dot(&r.dir).abs() < cfg.edge_max_cos
        && !is_grazing(pts, i, &l.dir, cfg)
        && !is_grazing(pts, i, &r.dir, cfg)
}

/// Keeps a line edge only where its bend is the largest among line edges within its window
/// (ties go to the earlier point), so one corner crossing gives one edge per channel.
fn suppress_non_max_lines(ev: &mut [PointEval]) {
    let is_line = |e: &PointEval| e.label == Some(FeatureLabel::Line);
    let keep: Vec<bool> = (0..ev.len())
        .map(|i| {
            let Some(e) = ev.get(i).filter(|e| is_line(e)) else {
                return false;
            };
            let lo = i.saturating_sub(e.half());
            let hi = i.saturating_add(e.half()).min(ev.len().saturating_sub(1));
            (lo..=hi).all(|j| {
                ev.get(j)
                    .is_none_or(|o| !is_line(o) || o.bend < e.bend || (o.bend == e.bend && j >= i))
            })
        })
        .collect();
    for (e, k) in ev.iter_mut().zip(keep) {
        if is_line(e) && !k {
            e.label = None;
        }
    }
}

/// Applies the per-sector caps: returns (edge index, label) and plane indices, in channel order.
pub(crate) fn select(
    ev: &[PointEval],
    cfg: &ChannelConfig,
) -> (Vec<(usize, FeatureLabel)>, Vec<usize>) {
    let n = ev.len();
    let cap = |per_sector: usize| n.min(cfg.sectors.saturating_mul(per_sector));
    let mut edges = Vec::with_capacity(cap(cfg.max_edges_per_sector));
    let mut planes = Vec::with_capacity(cap(cfg.max_planes_per_sector));
    // candidates of one sector, reused across sectors
    let mut scratch = Candidates::default();
    // (sectors are consecutive index ranges, each selection in index order: so is the whole)
    for (lo, hi) in cfg.sector_ranges(n) {
        select_sector(ev, lo, hi, cfg, &mut scratch, (&mut edges, &mut planes));
    }
    (edges, planes)
}

/// Edge candidates of a sector: (rank, -bend, index, label).
type EdgeCandidate = (u8, f64, usize, FeatureLabel);

/// A sector's edge and plane candidates (plane: [`plane_rank`]), and the copies [`keep_best`]
/// selects on.
#[derive(Default)]
struct Candidates {
    edges: Vec<EdgeCandidate>,
    planes: Vec<u128>,
    edges_copy: Vec<EdgeCandidate>,
    planes_copy: Vec<u128>,
}

/// A plane candidate's rank as one integer: its score in `f64::total_cmp` order in the high
/// half, its index in the low half (the tie-break). Selecting on plain integers costs a few
/// instructions per comparison where the (score, index) pair's comparator cost many: a ring
/// sector ranks a few hundred candidates, and every sector of every sweep does.
fn plane_rank(score: f64, index: usize) -> u128 {
    let bits = score.to_bits();
    // negative values reversed, positive ones above them: the order of `total_cmp`
    let ordered = if bits >> 63 == 1 {
        !bits
    } else {
        bits | (1 << 63)
    };
    (u128::from(ordered) << 64) | index as u128
}

/// The index [`plane_rank`] carries.
fn ranked_index(rank: u128) -> usize {
    rank as u64 as usize
}

fn select_sector(
    ev: &[PointEval],
    lo: usize,
    hi: usize,
    cfg: &ChannelConfig,
    c: &mut Candidates,
    (edges, planes): (&mut Vec<(usize, FeatureLabel)>, &mut Vec<usize>),
) {
    let Candidates {
        edges: e,
        planes: p,
        edges_copy,
        planes_copy,
    } = c;
    let sector = ev.get(lo..hi).unwrap_or(&[]);
    // One pass: edges (breaks rank 0, then lines by decreasing bend; ties by index) and the
    // planes that are not edges.
    e.clear();
    p.clear();
    for (j, pe) in sector.iter().enumerate() {
        match (pe.label, pe.plane_score) {
            (Some(l), _) if cfg.use_breaks || l != FeatureLabel::Break => {
                e.push((u8::from(l != FeatureLabel::Break), -pe.bend, lo + j, l));
            }
            (None, Some(score)) => p.push(plane_rank(score, lo + j)),
            _ => {}
        }
    }
    keep_best(e, cfg.max_edges_per_sector, edges_copy, |a, b| {
        a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2))
    });
    edges.extend(e.iter().map(|&(_, _, i, l)| (i, l)));
    keep_best(p, cfg.max_planes_per_sector, planes_copy, u128::cmp);
    planes.extend(p.iter().map(|&r| ranked_index(r)));
}

/// Keeps the `cap` smallest items of `v` under the total order `cmp`, in their order in `v`:
/// the `cap`-th smallest is found by a selection on a copy (`scratch`), and the items not
/// after it stay. The order is total (ties broken by index), so exactly `cap` stay, the set a
/// full sort would keep.
fn keep_best<T: Copy>(
    v: &mut Vec<T>,
    cap: usize,
    scratch: &mut Vec<T>,
    cmp: impl Fn(&T, &T) -> std::cmp::Ordering,
) {
    if v.len() <= cap {
        return;
    }
    if cap == 0 {
        v.clear();
        return;
    }
    scratch.clear();
    scratch.extend_from_slice(v);
    let (_, &mut last, _) = scratch.select_nth_unstable_by(cap - 1, &cmp);
    v.retain(|x| cmp(x, &last) != std::cmp::Ordering::Greater);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points along a 0.8 m run in direction `dir`, offset perpendicular to it by a
    /// deterministic zig-zag of amplitude `dev_m` in two directions.
    fn run(dir: Vector3<f64>, dev_m: f64) -> Vec<ChannelPt> {
        let dir = dir.normalize();
        let u = dir
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
        let w = dir.cross(&u);
        (0..41)
            .map(|i| {
                let s = i as f64 * 0.02 - 0.4;
                let a = ((i * 7919) % 13) as f64 / 6.0 - 1.0;
                let b = ((i * 104_729) % 11) as f64 / 5.0 - 1.0;
                let p = Vector3::new(3.0, -2.0, 0.5) + dir * s + (u * a + w * 0.5 * b) * dev_m;
                ChannelPt {
                    p,
                    range: p.norm(),
                    src: i,
                }
            })
            .collect()
    }

    #[test]
    fn plane_rank_orders_as_the_score_then_the_index() {
        let scores = [
            f64::NAN,
            f64::INFINITY,
            2.5e-3,
            1e-300,
            0.0,
            -0.0,
            -1e-3,
            f64::NEG_INFINITY,
            -f64::NAN,
            2.5e-3,
        ];
        let pairs: Vec<(f64, usize)> = scores
            .iter()
            .copied()
            .zip([7, 3, 9, 0, 5, 1, 8, 2, 6, 4])
            .collect();
        for a in &pairs {
            for b in &pairs {
                let want = a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                let got = plane_rank(a.0, a.1).cmp(&plane_rank(b.0, b.1));
                assert_eq!(got, want, "{a:?} against {b:?}");
            }
            assert_eq!(ranked_index(plane_rank(a.0, a.1)), a.1);
        }
    }

    #[test]
    fn spread_ratio_is_the_eigenvalue_ratio_of_a_straight_run_and_ranks_by_flatness() {
        let mut previous = 0.0;
        for dev_m in [0.001, 0.005, 0.01, 0.02] {
            let pts = run(Vector3::new(1.0, 0.3, -0.1), dev_m);
            let prefix = Prefix::new(&pts);
            let window = prefix.window(0, pts.len() - 1).unwrap();
            let [l1, l2, l3] = sym3_eigenvalues(&window.scatter);
            let exact = (l2 + l3) / l1;
            let score = window.spread_ratio();
            // from the chord: within a part in a thousand of the eigenvalues' ratio
            assert!(
                (score - exact).abs() <= 1e-3 * exact,
                "dev {dev_m}: {score} against {exact}"
            );
            assert!(
                score > previous,
                "dev {dev_m}: {score} not above {previous}"
            );
            previous = score;
        }
        let single = Prefix::new(&[]);
        assert!(single.window(0, 0).is_none());
        let flat = Window::new(Matrix3::zeros(), Vector3::x());
        assert_eq!(flat.spread_ratio(), f64::INFINITY);
    }
}
