//! Unified channel-based feature extraction for spinning and solid-state LiDARs (paper section
//! III-C.1, after LIO-Livox's detector and LiLi-OM's scatter-matrix test; see
//! `docs/anchors.md` 3.A.5 and 3.B.1).
//!
//! # Input
//! One LiDAR's deskewed points of one sweep, **in that LiDAR's own frame** (never transform
//! before extraction: the anchor's ring-from-elevation in another frame misbins points), as
//! [`LidarPoint`]s. The `ring` field is the channel: the ring of a spinning LiDAR or the `line`
//! of a Livox. Points are grouped by channel and ordered by time within it here, so the caller
//! may pass them in any order. Non-finite points and points outside `[min_range_m, max_range_m]`
//! are dropped.
//!
//! # Per channel (both kinds)
//! 1. **Continuity**: consecutive points whose range differs by more than
//!    `depth_jump_m + depth_jump_ratio * r` are a depth jump; a spatial step larger than
//!    `gap_ratio * r` without a depth jump is a gap (missing returns). Both split the channel into
//!    continuous segments.
//! 2. **Breaks** (`F_Eb`): at a depth jump, the point on the near side is a break if the arm of
//!    points behind it is straight and not seen at grazing incidence. The far side is occluded:
//!    its first `occlusion_margin` points are not features (the surface continues behind the
//!    occluder, so its "end" there is not a real edge).
//! 3. **Scatter test** over the `2k + 1` neighbours along the channel (`k` adapted so each arm
//!    spans about `arm_length_m`, within `[min_half_window, max_half_window]`): with the
//!    eigenvalues `l1 >= l2` of the scatter matrix, a straight window (`l2 < plane_max_ratio * l1`)
//!    is a plane point (a plane cut by a scan line is locally straight); a bent window
//!    (`l2 > edge_min_ratio * l1`) whose left and right arms are each straight and meet at an
//!    angle (|cos| < `edge_max_cos`) is a line edge (`F_El`), kept only where the bend is a local
//!    maximum. Windows whose direction is nearly along the beam (`|cos| > grazing_max_cos`) are
//!    grazing and give neither.
//! 4. **Caps**: each channel is cut into `sectors` parts by index; each part keeps at most
//!    `max_edges_per_sector` edges (breaks first, then the sharpest lines) and
//!    `max_planes_per_sector` planes (the flattest).
//!
//! # Solid-state (Livox, non-repetitive)
//! A Livox line is the trace of one laser through a rosette-like pattern: neighbours in time are
//! spatially adjacent over short spans, so steps 1-2 and the line-edge search of step 3 run along
//! the line, but the trace itself curves at pattern turn-arounds, so "straight window" says
//! nothing about planarity. Planes are instead decided by a 3D scatter test over the points of
//! the whole sweep in a small block of voxels around the point (LiLi-OM's block idea without
//! its fixed 6-line grid; point moments per voxel, [`moments`]):
//! `l3 < plane_ratio * l2 + (1.5 noise)^2`. Line-edge candidates must also be non-planar
//! over a block centred on them (`l3 > corner_min_ratio * l2 + (1.5 noise)^2`), which removes
//! bends caused by the pattern on flat walls. Plane candidates are tested spread evenly over
//! each sector until its cap is reached.
//!
//! # Output
//! [`FeatureSet`] with edges and planes in the sensor frame, ordered by channel then time.
//! Deterministic: channels run in parallel with rayon, each independently, collected in order.

mod channel;
pub mod label;
mod moments;

pub use label::FeatureLabel;

use crate::calib::{LidarKind, SensorId};
use crate::decode::LidarPoint;
use crate::time::Stamp;
use channel::{ChannelConfig, ChannelEval, ChannelPt, PointEval};
use moments::MomentGrid;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One feature point. `xyz` is in the frame named by the container: the sensor frame in a
/// [`FeatureSet`], the body frame in a `merge::MergedFrame`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeaturePoint {
    pub xyz: Vector3<f64>,
    /// Absolute time of the return (reference clock after sync/deskew).
    pub t: Stamp,
    pub intensity: f32,
    pub sensor: SensorId,
    /// Ring or line the point came from.
    pub channel: u16,
    pub label: FeatureLabel,
    /// 1-sigma position uncertainty of an edge from the sampling along its channel (m; grows
    /// with range): 0 for planes and refined line edges (`features::channel::PointEval`).
    pub spread_m: f32,
}

/// Counts for diagnostics (`run.json`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FeatureStats {
    pub input_points: usize,
    /// After dropping non-finite and out-of-range points.
    pub valid_points: usize,
    pub channels: usize,
    pub grazing_points: usize,
    pub occluded_points: usize,
    pub lines: usize,
    pub breaks: usize,
}

/// Features of one LiDAR for one sweep, in that LiDAR's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureSet {
    pub sensor: SensorId,
    /// `F_E` = lines + breaks.
    pub edges: Vec<FeaturePoint>,
    /// `F_P`.
    pub planes: Vec<FeaturePoint>,
    pub stats: FeatureStats,
}

/// Sub-sample edge placement for both LiDAR kinds (`refine_edges`).
const DEFAULT_REFINE_EDGES: bool = false;
/// Breaks as edge features for both LiDAR kinds (`use_breaks`).
const DEFAULT_USE_BREAKS: bool = true;

/// `[features]`: one table per LiDAR kind.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    pub spinning: SpinningParams,
    pub solid_state: SolidStateParams,
}

/// `[features.spinning]` (VLP-16-like rings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpinningParams {
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Absolute part of the depth-jump threshold (the paper's d_th).
    pub depth_jump_m: f64,
    /// Range-proportional part of the depth-jump threshold.
    pub depth_jump_ratio: f64,
    /// A step longer than `gap_ratio * range` between neighbours splits a segment.
    pub gap_ratio: f64,
    /// Fewest neighbours on each side used by the scatter test.
    pub min_half_window: usize,
    /// Most neighbours on each side.
    pub max_half_window: usize,
    /// Target arm length of the scatter window (m): the neighbour count adapts to the spacing.
    pub arm_length_m: f64,
    pub plane_max_ratio: f64,
    /// Max `l2/l1` of each arm of a line edge (arms must be straight).
    pub arm_max_ratio: f64,
    pub edge_min_ratio: f64,
    /// Max |cos| between the two arms of a line edge (0.866: bend of at least 30 degrees).
    pub edge_max_cos: f64,
    /// Max |cos| between a local direction and the beam (0.966: incidence of at least 15 degrees).
    pub grazing_max_cos: f64,
    /// Range noise, 1 sigma (m; `LidarKind::default_range_sigma_m`, a VLP-16's 3 cm):
    /// "straight" allows 1.5 sigma of RMS deviation from a line, "bent" needs more than 2 sigma.
    pub noise_m: f64,
    pub occlusion_margin: usize,
    pub sectors: usize,
    pub max_edges_per_sector: usize,
    pub max_planes_per_sector: usize,
    /// Place edges between the samples: a line edge where its two arms' lines meet, a break
    /// half a spacing beyond the near surface's last sample. The raw samples lie up to a point
    /// spacing off the edge, an offset that grows with range (see `docs/estimator.md`).
    pub refine_edges: bool,
    /// Breaks (the near side of depth jumps) are edge features. Off, they still split the
    /// channel into segments; only line edges are kept.
    pub use_breaks: bool,
}

impl Default for SpinningParams {
    fn default() -> Self {
        SpinningParams {
            min_range_m: 1.0,
            max_range_m: 100.0,
            depth_jump_m: 0.3,
            depth_jump_ratio: 0.03,
            gap_ratio: 0.05,
            min_half_window: 5,
            max_half_window: 40,
            arm_length_m: 0.4,
            plane_max_ratio: 0.002,
            arm_max_ratio: 0.01,
            edge_min_ratio: 0.02,
            edge_max_cos: 0.866,
            grazing_max_cos: 0.966,
            noise_m: LidarKind::Spinning.default_range_sigma_m(),
            occlusion_margin: 3,
            sectors: 6,
            max_edges_per_sector: 20,
            max_planes_per_sector: 200,
            refine_edges: DEFAULT_REFINE_EDGES,
            use_breaks: DEFAULT_USE_BREAKS,
        }
    }
}

/// `[features.solid_state]` (Livox Horizon-like lines).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolidStateParams {
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub depth_jump_m: f64,
    pub depth_jump_ratio: f64,
    pub gap_ratio: f64,
    pub min_half_window: usize,
    pub max_half_window: usize,
    pub arm_length_m: f64,
    pub arm_max_ratio: f64,
    pub edge_min_ratio: f64,
    pub edge_max_cos: f64,
    pub grazing_max_cos: f64,
    /// As for spinning LiDARs (Livox Horizon: about 2 cm).
    pub noise_m: f64,
    pub occlusion_margin: usize,
    pub sectors: usize,
    pub max_edges_per_sector: usize,
    pub max_planes_per_sector: usize,
    /// As for spinning LiDARs.
    pub refine_edges: bool,
    /// As for spinning LiDARs.
    pub use_breaks: bool,
    /// Cell size (m) of the sweep-wide 3D neighbourhood (`features::moments`) within 20 m
    /// range, doubling per range doubling beyond: planes are tested over a 2x2x2 block of
    /// cells, corners over a block centred on the point.
    pub cell_m: f64,
    /// Fewest points in a neighbourhood for either test.
    pub min_cell_points: u32,
    /// Plane if `l3 < plane_ratio * l2 + (1.5 noise)^2` over the plane neighbourhood.
    pub plane_ratio: f64,
    /// A line edge needs `l3 > corner_min_ratio * l2 + (1.5 noise)^2` over the corner
    /// neighbourhood.
    pub corner_min_ratio: f64,
}

impl Default for SolidStateParams {
    fn default() -> Self {
        SolidStateParams {
            min_range_m: 1.0,
            max_range_m: 200.0,
            depth_jump_m: 0.3,
            depth_jump_ratio: 0.03,
            gap_ratio: 0.05,
            min_half_window: 4,
            max_half_window: 40,
            arm_length_m: 0.3,
            arm_max_ratio: 0.01,
            edge_min_ratio: 0.02,
            edge_max_cos: 0.866,
            grazing_max_cos: 0.966,
            noise_m: LidarKind::SolidState.default_range_sigma_m(),
            occlusion_margin: 3,
            sectors: 40,
            max_edges_per_sector: 10,
            max_planes_per_sector: 20,
            refine_edges: DEFAULT_REFINE_EDGES,
            use_breaks: DEFAULT_USE_BREAKS,
            cell_m: 0.25,
            min_cell_points: 8,
            plane_ratio: 0.05,
            corner_min_ratio: 0.02,
        }
    }
}

impl SpinningParams {
    fn channel(&self) -> ChannelConfig {
        ChannelConfig {
            min_range_m: self.min_range_m,
            max_range_m: self.max_range_m,
            depth_jump_m: self.depth_jump_m,
            depth_jump_ratio: self.depth_jump_ratio,
            gap_ratio: self.gap_ratio,
            min_half_window: self.min_half_window,
            max_half_window: self.max_half_window,
            arm_length_m: self.arm_length_m,
            plane_max_ratio: self.plane_max_ratio,
            arm_max_ratio: self.arm_max_ratio,
            edge_min_ratio: self.edge_min_ratio,
            edge_max_cos: self.edge_max_cos,
            grazing_max_cos: self.grazing_max_cos,
            noise_m: self.noise_m,
            occlusion_margin: self.occlusion_margin,
            sectors: self.sectors.max(1),
            max_edges_per_sector: self.max_edges_per_sector,
            max_planes_per_sector: self.max_planes_per_sector,
            refine_lines: self.refine_edges,
            refine_breaks: self.refine_edges,
            use_breaks: self.use_breaks,
        }
    }
}

impl SolidStateParams {
    fn channel(&self) -> ChannelConfig {
        ChannelConfig {
            min_range_m: self.min_range_m,
            max_range_m: self.max_range_m,
            depth_jump_m: self.depth_jump_m,
            depth_jump_ratio: self.depth_jump_ratio,
            gap_ratio: self.gap_ratio,
            min_half_window: self.min_half_window,
            max_half_window: self.max_half_window,
            arm_length_m: self.arm_length_m,
            // Along-line straightness says nothing about planarity for a Livox trace.
            plane_max_ratio: f64::INFINITY,
            arm_max_ratio: self.arm_max_ratio,
            edge_min_ratio: self.edge_min_ratio,
            edge_max_cos: self.edge_max_cos,
            grazing_max_cos: self.grazing_max_cos,
            noise_m: self.noise_m,
            occlusion_margin: self.occlusion_margin,
            sectors: self.sectors.max(1),
            max_edges_per_sector: self.max_edges_per_sector,
            max_planes_per_sector: self.max_planes_per_sector,
            refine_lines: self.refine_edges,
            refine_breaks: self.refine_edges,
            use_breaks: self.use_breaks,
        }
    }
}

/// Extracts edge and plane features of one LiDAR sweep (see the module docs).
pub fn extract_features(
    sensor: SensorId,
    kind: LidarKind,
    points: &[LidarPoint],
    params: &FeatureParams,
) -> FeatureSet {
    let cfg = match kind {
        LidarKind::Spinning => params.spinning.channel(),
        LidarKind::SolidState => params.solid_state.channel(),
    };
    let channels = group_channels(points, &cfg);
    let analyze = || -> Vec<ChannelEval> {
        channels
            .par_iter()
            .map(|(_, pts)| channel::analyze(pts, &cfg))
            .collect()
    };
    let evals = match kind {
        LidarKind::Spinning => analyze(),
        LidarKind::SolidState => {
            // the sweep's 3D neighbourhood does not depend on the channel analysis: built
            // alongside it
            let (mut evals, grid) = rayon::join(analyze, || {
                moment_grid(&channels, params.solid_state.cell_m)
            });
            confirm_in_3d(&channels, &mut evals, &grid, &params.solid_state, &cfg);
            evals
        }
    };
    assemble(sensor, points, &channels, &evals, &cfg)
}

/// The voxel moments of every valid point of the sweep (`features::moments`).
fn moment_grid(channels: &[(u16, Vec<ChannelPt>)], cell_m: f64) -> MomentGrid {
    let all = channels
        .iter()
        .flat_map(|(_, pts)| pts.iter().map(|c| (&c.p, c.range)));
    MomentGrid::new(all, cell_m)
}

/// Points per part of [`group_channels`]'s parallel pass.
const GROUP_CHUNK: usize = 4096;

/// Groups valid points by channel (ascending), each channel in time order (ties: input order).
/// Fixed-size parts of the input are grouped in parallel and each channel's parts joined in
/// input order: the same channels whatever the thread count.
fn group_channels(points: &[LidarPoint], cfg: &ChannelConfig) -> Vec<(u16, Vec<ChannelPt>)> {
    let valid = |lp: &LidarPoint| {
        let p = lp.position();
        let range = p.norm();
        (range.is_finite() && range >= cfg.min_range_m && range <= cfg.max_range_m)
            .then_some((p, range))
    };
    // Sized by the largest channel number (at most 65 536 slots, whatever the input says).
    let slots = points
        .iter()
        .map(|lp| usize::from(lp.ring) + 1)
        .max()
        .unwrap_or(0);
    let parts: Vec<Vec<ChannelPart>> = points
        .par_chunks(GROUP_CHUNK)
        .enumerate()
        .map(|(part, chunk)| {
            let mut counts = vec![0usize; slots];
            for lp in chunk {
                if let Some(c) = counts.get_mut(usize::from(lp.ring)) {
                    *c += 1;
                }
            }
            let mut by_ring: Vec<ChannelPart> = counts
                .iter()
                .map(|&n| ChannelPart::with_capacity(n))
                .collect();
            for (j, lp) in chunk.iter().enumerate() {
                if let (Some((p, range)), Some(ch)) =
                    (valid(lp), by_ring.get_mut(usize::from(lp.ring)))
                {
                    let src = part * GROUP_CHUNK + j;
                    ch.push(ChannelPt { p, range, src }, lp.t);
                }
            }
            by_ring
        })
        .collect();
    let time = |c: &ChannelPt| (points.get(c.src).map(|lp| lp.t), c.src);
    (0..slots)
        .into_par_iter()
        .filter_map(|ring| {
            let of_ring = || {
                parts
                    .iter()
                    .filter_map(move |p| p.get(ring))
                    .filter(|p| !p.pts.is_empty())
            };
            let n: usize = of_ring().map(|p| p.pts.len()).sum();
            if n == 0 {
                return None;
            }
            let mut pts = Vec::with_capacity(n);
            let mut in_order = true;
            let mut last_t = None;
            for p in of_ring() {
                pts.extend_from_slice(&p.pts);
                // (input order within a part, and parts in input order: the ties are in order)
                in_order &= p.in_order && last_t.is_none_or(|t| t <= p.first_t);
                last_t = Some(p.last_t);
            }
            if !in_order {
                pts.sort_by_key(time);
            }
            Some((ring as u16, pts))
        })
        .collect()
}

/// One part's points of one channel (in input order) and what tells, without reading the input
/// again, whether they are in time order: the times of the first and last, and whether each
/// came no earlier than the one before.
struct ChannelPart {
    pts: Vec<ChannelPt>,
    first_t: Stamp,
    last_t: Stamp,
    in_order: bool,
}

impl ChannelPart {
    fn with_capacity(n: usize) -> ChannelPart {
        ChannelPart {
            pts: Vec::with_capacity(n),
            first_t: Stamp(0),
            last_t: Stamp(0),
            in_order: true,
        }
    }

    fn push(&mut self, c: ChannelPt, t: Stamp) {
        if self.pts.is_empty() {
            self.first_t = t;
        } else if t < self.last_t {
            self.in_order = false;
        }
        self.last_t = t;
        self.pts.push(c);
    }
}

/// Solid-state plane and line-edge decisions from a 3D neighbourhood over the whole sweep.
fn confirm_in_3d(
    channels: &[(u16, Vec<ChannelPt>)],
    evals: &mut [ChannelEval],
    grid: &MomentGrid,
    params: &SolidStateParams,
    cfg: &ChannelConfig,
) {
    let nb = Neighbourhood { grid, params };
    channels
        .par_iter()
        .zip(evals.par_iter_mut())
        .for_each(|((_, pts), ev)| nb.channel(pts, &mut ev.points, cfg));
}

/// A solid-state sector tests its plane candidates at a stride that leaves about this many
/// per place of its plane cap (`Neighbourhood::sector_planes`).
const PLANE_TESTS_PER_CAP: usize = 2;

/// Plane-block eigenvalues already computed for one channel, by (band, first cell).
type PlaneBlocks = rustc_hash::FxHashMap<(usize, moments::CellKey), Option<[f64; 3]>>;

/// The sweep-wide 3D neighbourhood used by the solid-state tests.
struct Neighbourhood<'a> {
    grid: &'a MomentGrid,
    params: &'a SolidStateParams,
}

impl Neighbourhood<'_> {
    fn channel(&self, pts: &[ChannelPt], ev: &mut [PointEval], cfg: &ChannelConfig) {
        for (c, e) in pts.iter().zip(ev.iter_mut()) {
            e.plane_score = None;
            if e.label == Some(FeatureLabel::Line) && !self.is_non_planar(c) {
                e.label = None;
            }
        }
        // A line's trace crosses the same plane block many times: its eigenvalues once each.
        // Sized for the candidates the sectors test (about `PLANE_TESTS_PER_CAP` per place
        // each), so the table seldom grows while it fills (grown from empty it rehashed about
        // nine times per channel). Only lookups read it: its size changes nothing but time.
        let cap = cfg.max_planes_per_sector;
        let tested = cfg
            .sectors
            .saturating_mul(cap.saturating_mul(PLANE_TESTS_PER_CAP).saturating_add(1));
        let mut blocks =
            PlaneBlocks::with_capacity_and_hasher(tested.min(pts.len()), Default::default());
        let mut cands = Vec::new();
        for (lo, hi) in cfg.sector_ranges(pts.len()) {
            self.sector_planes(pts, ev, (lo, hi), cap, &mut blocks, &mut cands);
        }
    }

    /// Tests plane candidates spread evenly over the sector `lo..hi` until `cap` are accepted
    /// (so the accepted planes are spread over the sector, not clustered on its flattest
    /// wall). `cands`: a vector to hold the candidates, reused across sectors.
    fn sector_planes(
        &self,
        pts: &[ChannelPt],
        ev: &mut [PointEval],
        (lo, hi): (usize, usize),
        cap: usize,
        blocks: &mut PlaneBlocks,
        cands: &mut Vec<usize>,
    ) {
        cands.clear();
        cands
            .extend((lo..hi).filter(|&i| ev.get(i).is_some_and(|e| e.usable && e.label.is_none())));
        let step = (cands.len() / (PLANE_TESTS_PER_CAP * cap).max(1)).max(1);
        let mut accepted = 0;
        let noise2 = (1.5 * self.params.noise_m).powi(2);
        for &i in cands.iter().step_by(step) {
            if accepted >= cap {
                break;
            }
            let (Some(c), Some(e)) = (pts.get(i), ev.get_mut(i)) else {
                continue;
            };
            let min = self.params.min_cell_points;
            let block = self.grid.plane_block(&c.p, c.range);
            let eig = *blocks
                .entry((block.0, moments::CellKey(block.1)))
                .or_insert_with(|| self.grid.block_eigenvalues(block.0, block.1, min));
            let Some([_, l2, l3]) = eig else {
                continue;
            };
            if l2 > noise2 && l3 < self.params.plane_ratio * l2 + noise2 {
                e.plane_score = Some(l3 / l2);
                accepted += 1;
            }
        }
    }

    /// A real corner spans two faces: its neighbourhood leaves the plane by clearly more than
    /// the noise (a pattern turn-around on a flat wall does not).
    fn is_non_planar(&self, c: &ChannelPt) -> bool {
        let noise2 = (1.5 * self.params.noise_m).powi(2);
        self.grid
            .corner_eigenvalues(&c.p, c.range, self.params.min_cell_points)
            .is_some_and(|[_, l2, l3]| l3 > self.params.corner_min_ratio * l2 + noise2)
    }
}

fn assemble(
    sensor: SensorId,
    points: &[LidarPoint],
    channels: &[(u16, Vec<ChannelPt>)],
    evals: &[ChannelEval],
    cfg: &ChannelConfig,
) -> FeatureSet {
    let mut set = FeatureSet {
        sensor,
        edges: Vec::new(),
        planes: Vec::new(),
        stats: FeatureStats {
            input_points: points.len(),
            channels: channels.len(),
            ..Default::default()
        },
    };
    // Each channel's selection and feature points in parallel, then joined in channel order.
    let per_channel: Vec<ChannelFeatures> = channels
        .par_iter()
        .zip(evals.par_iter())
        .map(|((ring, pts), ev)| {
            let (edges, planes) = channel::select(&ev.points, cfg);
            let make = |i: usize, label| feature_point(sensor, *ring, points, pts, ev, i, label);
            let mut out = ChannelFeatures {
                edges: Vec::with_capacity(edges.len()),
                planes: Vec::with_capacity(planes.len()),
                grazing: 0,
                occluded: 0,
            };
            out.edges
                .extend(edges.into_iter().filter_map(|(i, l)| make(i, l)));
            out.planes.extend(
                planes
                    .into_iter()
                    .filter_map(|i| make(i, FeatureLabel::Plane)),
            );
            for e in &ev.points {
                out.grazing += usize::from(e.grazing);
                out.occluded += usize::from(e.occluded);
            }
            out
        })
        .collect();
    set.edges
        .reserve(per_channel.iter().map(|c| c.edges.len()).sum());
    set.planes
        .reserve(per_channel.iter().map(|c| c.planes.len()).sum());
    for ((_, pts), c) in channels.iter().zip(&per_channel) {
        set.stats.valid_points += pts.len();
        set.stats.grazing_points += c.grazing;
        set.stats.occluded_points += c.occluded;
        set.edges.extend_from_slice(&c.edges);
        set.planes.extend_from_slice(&c.planes);
    }
    set.stats.lines = count(&set.edges, FeatureLabel::Line);
    set.stats.breaks = count(&set.edges, FeatureLabel::Break);
    set
}

/// One channel's share of a [`FeatureSet`].
struct ChannelFeatures {
    edges: Vec<FeaturePoint>,
    planes: Vec<FeaturePoint>,
    grazing: usize,
    occluded: usize,
}

fn count(points: &[FeaturePoint], label: FeatureLabel) -> usize {
    points.iter().filter(|p| p.label == label).count()
}

#[inline(always)]
fn feature_point(
    sensor: SensorId,
    ring: u16,
    points: &[LidarPoint],
    pts: &[ChannelPt],
    ev: &ChannelEval,
    i: usize,
    label: FeatureLabel,
) -> Option<FeaturePoint> {
    let c = pts.get(i)?;
    let lp = points.get(c.src)?;
    let e = ev.points.get(i)?;
    Some(FeaturePoint {
        xyz: ev.refined(e).unwrap_or(c.p),
        t: lp.t,
        intensity: lp.intensity,
        sensor,
        channel: ring,
        label,
        spread_m: if label == FeatureLabel::Plane {
            0.0
        } else {
            e.spread_m
        },
    })
}

#[cfg(test)]
mod tests;
