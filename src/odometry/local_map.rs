//! Local map of recent keyframes' features in the world frame, with kd-tree correspondence
//! search (`docs/anchors.md` 3.A.8-3.A.9, with the plane fit fixed).
//!
//! Layout: a bounded queue of keyframes (each a world-frame copy of a merged frame's edges and
//! planes). On every insert the union of the kept keyframes is cropped to `max_distance_m`
//! around the newest keyframe, voxel-downsampled (separate leaves for edges and planes) and two
//! immutable kd-trees are rebuilt. Keyframes beyond `max_keyframes` or farther than
//! `max_distance_m` from the newest are dropped, so far-away content leaves the map.
//! Each keyframe's points sorted by voxel key (at both leaf sizes) and its reach from its own
//! position are computed once, on insert. A rebuild carries the voxel order of the
//! kept keyframes' points over from the last one (drops the keyframes that left, merges in the
//! new one's sorted points: linear passes where sorting the gathered points again took the
//! largest part of a rebuild) and crops point by point only the keyframes that reach beyond
//! `max_distance_m` (same clouds as cropping, keying and sorting every point every time; tests
//! `rebuild_is_the_crop_then_downsample_of_the_keyframes`,
//! `carried_voxel_order_equals_a_fresh_downsample`).
//! (A rebuilt kd-tree was chosen over an incremental voxel hash: see `docs/benchmarks.md`,
//! "Front end", for the measured build and query times.) A rebuild can run on another thread
//! while the map keeps answering queries ([`LocalMap::with_keyframe`]; the keyframes are shared
//! between the two maps): the run does so with `background_rebuild`.
//!
//! Correspondences (query point already in the world frame):
//! - edge: `edge_knn` nearest edge points, the farthest within `max_dist_m`; PCA of them must be
//!   a line, `l1 > edge_line_ratio * l2`, with no point farther than `edge_max_deviation_m` from
//!   it; the match is the centroid and the principal direction (paper eq. 11 uses two points on
//!   that line).
//! - plane: `plane_knn` nearest plane points, farthest within `max_dist_m`; PCA plane through the
//!   centroid with the smallest-eigenvalue axis as normal, accepted when the points are spread in
//!   two directions and none deviates from the plane by more than `plane_max_deviation_m`. This
//!   replaces the anchor's `A n = -1` least squares (eq. 12's `1/||n||` form), which cannot
//!   represent a plane through the origin.

use crate::geom::Pose;
use crate::merge::MergedFrame;
use crate::spatial::{KnnIndex, Neighbour, downsamples, scatter, voxel_key};
use crate::time::Stamp;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::Arc;

/// `[local_map]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalMapParams {
    /// Keyframes kept (LiLi-OM `local_map_width` 40, MM-LOAM ring of 50 frames).
    pub max_keyframes: usize,
    /// Keyframes and points farther than this from the newest keyframe are dropped (m).
    pub max_distance_m: f64,
    pub edge_leaf_m: f64,
    pub plane_leaf_m: f64,
    pub edge_knn: usize,
    pub plane_knn: usize,
    /// Edge neighbours must form a line: `l1 > edge_line_ratio * l2`.
    pub edge_line_ratio: f64,
    /// Max distance of any edge neighbour from the fitted line (m); rejects L-shaped
    /// neighbourhoods where two map edges meet, which pass the eigenvalue-ratio test.
    pub edge_max_deviation_m: f64,
    /// Max distance of any plane neighbour from the fitted plane (m).
    pub plane_max_deviation_m: f64,
    /// Plane neighbours must not be collinear: `l2 > plane_min_spread_ratio * l1`.
    pub plane_min_spread_ratio: f64,
    /// The run's scan-to-map map takes a new keyframe in the background: the sweep right after
    /// a keyframe is registered against the map without it, and the map with it serves from
    /// the second sweep on. Off by default: every sweep sees the newest keyframe and the
    /// estimator waits for each rebuild. On two cores it saves no time, and on sparse clouds
    /// (the 10 %-points street loop of the tests) it cost accuracy; with more cores it takes
    /// the rebuild off the estimator's path (docs/benchmarks.md, "Eighteenth session").
    pub background_rebuild: bool,
}

impl Default for LocalMapParams {
    fn default() -> Self {
        LocalMapParams {
            max_keyframes: 30,
            max_distance_m: 100.0,
            edge_leaf_m: 0.2,
            plane_leaf_m: 0.4,
            edge_knn: 5,
            plane_knn: 5,
            edge_line_ratio: 3.0,
            edge_max_deviation_m: 0.1,
            plane_max_deviation_m: 0.1,
            plane_min_spread_ratio: 0.01,
            background_rebuild: false,
        }
    }
}

/// A line through `point` along unit `direction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeMatch {
    pub point: Vector3<f64>,
    pub direction: Vector3<f64>,
    /// Distance from the query to the farthest neighbour used (m).
    pub reach_m: f64,
}

/// A plane through `centroid` with unit `normal`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneMatch {
    pub centroid: Vector3<f64>,
    pub normal: Vector3<f64>,
    /// Distance from the query to the farthest neighbour used (m).
    pub reach_m: f64,
}

/// One keyframe's features in the world frame.
#[derive(Clone, Debug)]
struct MapKeyframe {
    /// Insertion number: later keyframes have larger ones.
    seq: u64,
    t: Stamp,
    position: Vector3<f64>,
    edges: KeyframeCloud,
    planes: KeyframeCloud,
}

/// A keyframe's edge or plane points (world frame) with what every rebuild needs of them:
/// their voxel order at the cloud's leaf size and their reach from the keyframe's position.
#[derive(Clone, Debug)]
struct KeyframeCloud {
    /// The points, when the leaf does not downsample (a rebuild gathers them); else empty.
    points: Vec<Vector3<f64>>,
    /// The points in voxel order at the cloud's leaf size, when the leaf downsamples; else
    /// empty.
    order: Vec<Ordered>,
    /// The largest distance of a point from the keyframe's position (m); infinite when a
    /// point is not finite, so such a cloud always takes the per-point crop.
    reach_m: f64,
}

/// A keyframe whose every point is within `(1 - CROP_SLACK_REL) * max_distance_m` of the
/// newest keyframe by the triangle inequality skips the per-point crop: far below the slack,
/// rounding cannot put any of its points outside (the per-point test would keep them all).
const CROP_SLACK_REL: f64 = 1e-9;

/// A point of a keyframe cloud in voxel order: its voxel key, its keyframe's `seq` and the
/// point itself. Ordered by key, then `seq`, then (equal ranks, within one keyframe) by index
/// in the cloud: sorting a rebuild's gathered points (keyframes in order, each in index order)
/// by voxel key and gathering position gives the same order, which is what the downsample
/// visits (`spatial::voxel_downsample`).
///
/// The point is carried rather than looked up by index: a rebuild visits the entries in key
/// order, which jumps between the keyframes' clouds, and the lookups missed the cache (a
/// third of the rebuild's time on the hall, `perf record`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ordered {
    key: [i64; 3],
    seq: u64,
    point: Vector3<f64>,
}

impl Ordered {
    /// The sort rank: entries of different keyframes never tie.
    fn rank(&self) -> ([i64; 3], u64) {
        (self.key, self.seq)
    }
}

/// The points of one cloud of every kept keyframe in voxel order (before the crop): the next
/// rebuild drops the keyframes that left and merges in the new one (linear passes) instead of
/// sorting what it gathers.
#[derive(Clone, Debug, Default)]
struct VoxelRuns {
    /// The keyframes gathered, ascending.
    seqs: Vec<u64>,
    entries: Vec<Ordered>,
    /// The buffer the next update writes into.
    spare: Vec<Ordered>,
}

impl VoxelRuns {
    /// The voxel order of the clouds `pick` takes from `keyframes` (ascending `seq`): from
    /// `prev`, the order of an earlier rebuild, when the keyframes are `prev`'s, less any that
    /// left, plus a newer one; else sorted afresh.
    fn update(
        prev: Option<VoxelRuns>,
        keyframes: &VecDeque<Arc<MapKeyframe>>,
        pick: fn(&MapKeyframe) -> &KeyframeCloud,
    ) -> VoxelRuns {
        let seqs: Vec<u64> = keyframes.iter().map(|k| k.seq).collect();
        let (Some(newest), Some(&last)) = (keyframes.back(), seqs.last()) else {
            return VoxelRuns::default();
        };
        let older = seqs.get(..seqs.len() - 1).unwrap_or(&[]);
        let follows = |p: &VoxelRuns| {
            p.seqs.last().is_none_or(|&s| s < last)
                && older.iter().all(|s| p.seqs.binary_search(s).is_ok())
        };
        match prev {
            Some(mut prev) if follows(&prev) => {
                let newest = &pick(newest).order;
                // Entries of keyframes that left are skipped where the points are looked up
                // (`closest_to_centroids`), so they may stay a while: dropped once they are a
                // third of the entries. The new keyframe's points are merged in by galloping
                // search and block copies.
                let live: usize = keyframes.iter().map(|k| pick(k).order.len()).sum();
                let stale = (prev.entries.len() + newest.len()).saturating_sub(live);
                if 2 * stale > live {
                    prev.entries.retain(|e| older.binary_search(&e.seq).is_ok());
                }
                let mut out = std::mem::take(&mut prev.spare);
                out.clear();
                merge_into_runs(&mut out, &prev.entries, newest);
                VoxelRuns {
                    seqs,
                    entries: out,
                    spare: prev.entries,
                }
            }
            _ => {
                let mut entries: Vec<Ordered> = keyframes
                    .iter()
                    .flat_map(|k| pick(k).order.iter().copied())
                    .collect();
                // stable: a keyframe's entries of one voxel stay in index order
                entries.sort_by_key(Ordered::rank);
                VoxelRuns {
                    seqs,
                    entries,
                    spare: Vec::new(),
                }
            }
        }
    }

    /// Per voxel, in key order, the point closest to the centroid of the voxel's points
    /// within `max_d` of `center` (ties: the first in gathering order), as
    /// `spatial::voxel_downsample` picks it from the points a rebuild gathers: the
    /// centroid summed in gathering order, and the same crop (every point of a keyframe wholly
    /// within `max_d`, else point by point).
    fn closest_to_centroids(
        &self,
        keyframes: &VecDeque<Arc<MapKeyframe>>,
        pick: fn(&MapKeyframe) -> &KeyframeCloud,
        center: &Vector3<f64>,
        max_d: f64,
        out: &mut Vec<[f64; 3]>,
    ) {
        let first = self.seqs.first().copied().unwrap_or(0);
        // whether each gathered keyframe's cloud (by `seq - first`) is taken whole; `None`
        // for keyframes that left
        let mut clouds: Vec<Option<bool>> =
            vec![None; self.seqs.last().map_or(0, |&s| s - first + 1) as usize];
        for k in keyframes {
            if let Some(slot) = k
                .seq
                .checked_sub(first)
                .and_then(|d| clouds.get_mut(d as usize))
            {
                *slot = Some(pick(k).wholly_within(&k.position, center, max_d));
            }
        }
        let max_d2 = max_d.powi(2);
        let point = |e: &Ordered| {
            let whole = (*clouds.get(e.seq.checked_sub(first)? as usize)?)?;
            let p = e.point;
            (whole || (p - center).norm_squared() <= max_d2).then_some(p)
        };
        for run in self.entries.chunk_by(|a, b| a.key == b.key) {
            let mut sum = Vector3::zeros();
            let mut n = 0usize;
            for p in run.iter().filter_map(point) {
                sum += p;
                n += 1;
            }
            if n == 0 {
                continue;
            }
            let mean = sum / n as f64;
            let mut best = (f64::INFINITY, None);
            for p in run.iter().filter_map(point) {
                let d = (p - mean).norm_squared();
                if d < best.0 {
                    best = (d, Some(p));
                }
            }
            if let Some(p) = best.1 {
                out.push([p.x, p.y, p.z]);
            }
        }
    }
}

/// `a` (sorted) and `b` (sorted, short) merged into `out`: each entry of `b` placed by a
/// galloping search from where the one before it went, the runs of `a` between them copied
/// whole. No entry of `a` equals one of `b`.
///
/// Galloping, not a binary search over the rest of `a`: the entries of `b` are spread over
/// `a` (a keyframe's points across the map), so each lands a few dozen entries past the last,
/// and a search that starts at the far end of a few MB missed the cache at every probe (a
/// tenth of a hall run's CPU time, `perf record`).
fn merge_into_runs(out: &mut Vec<Ordered>, a: &[Ordered], b: &[Ordered]) {
    out.reserve(a.len() + b.len());
    let mut rest = a;
    for y in b {
        let at = gallop(rest, y);
        let (before, after) = rest.split_at(at);
        out.extend_from_slice(before);
        out.push(*y);
        rest = after;
    }
    out.extend_from_slice(rest);
}

/// The number of entries of `sorted` ranked below `y` (a `partition_point` by
/// [`Ordered::rank`]), found by doubling a bound from the front, then a binary search between
/// the last two bounds: the probes stay near the front, where the answer usually is.
fn gallop(sorted: &[Ordered], y: &Ordered) -> usize {
    let mut bound = 1;
    let below = |x: &Ordered| x.rank() < y.rank();
    while sorted.get(bound - 1).is_some_and(below) {
        bound *= 2;
    }
    // every entry before `bound / 2` is below `y`; the answer is at most `bound - 1`
    let lo = bound / 2;
    let hi = bound.min(sorted.len());
    lo + sorted.get(lo..hi).map_or(0, |s| s.partition_point(below))
}

impl KeyframeCloud {
    fn new(
        points: Vec<Vector3<f64>>,
        position: &Vector3<f64>,
        leaf_m: f64,
        seq: u64,
    ) -> KeyframeCloud {
        let reach_m = points.iter().fold(0.0_f64, |reach, p| {
            let d = (p - position).norm();
            if d.is_finite() {
                reach.max(d)
            } else {
                f64::INFINITY
            }
        });
        if !downsamples(leaf_m) {
            return KeyframeCloud {
                points,
                order: Vec::new(),
                reach_m,
            };
        }
        let mut order: Vec<Ordered> = points
            .iter()
            .map(|p| Ordered {
                key: voxel_key(p, leaf_m),
                seq,
                point: *p,
            })
            .collect();
        // stable: the points of one voxel stay in index order
        order.sort_by_key(Ordered::rank);
        KeyframeCloud {
            points: Vec::new(),
            order,
            reach_m,
        }
    }

    /// Gathered whole by a rebuild around `center` (no per-point crop): the triangle
    /// inequality puts every point within `max_d`.
    fn wholly_within(&self, position: &Vector3<f64>, center: &Vector3<f64>, max_d: f64) -> bool {
        (position - center).norm() + self.reach_m <= max_d * (1.0 - CROP_SLACK_REL)
    }
}

/// The local map (see module docs).
pub struct LocalMap {
    params: LocalMapParams,
    /// Shared with the successor being built ([`LocalMap::with_keyframe`]).
    keyframes: VecDeque<Arc<MapKeyframe>>,
    edges: Vec<[f64; 3]>,
    planes: Vec<[f64; 3]>,
    edge_index: KnnIndex,
    plane_index: KnnIndex,
    /// The gathered edge and plane points of the last rebuild of a cloud whose leaf does not
    /// thin, kept for their capacity.
    scratch: [Vec<Vector3<f64>>; 2],
    /// The kept keyframes' edge and plane points in voxel order (`None` for a cloud whose
    /// leaf does not thin).
    runs: [Option<VoxelRuns>; 2],
}

impl LocalMap {
    pub fn new(params: &LocalMapParams) -> LocalMap {
        LocalMap {
            params: params.clone(),
            keyframes: VecDeque::new(),
            edges: Vec::new(),
            planes: Vec::new(),
            edge_index: KnnIndex::new(&[]),
            plane_index: KnnIndex::new(&[]),
            scratch: Default::default(),
            runs: Default::default(),
        }
    }

    /// Adds a keyframe observed at `world_from_body`, drops old/far keyframes, rebuilds.
    pub fn insert(&mut self, world_from_body: &Pose, frame: &MergedFrame) {
        let keyframe = self.keyframe(world_from_body, frame);
        self.add(keyframe);
    }

    /// The map after [`LocalMap::insert`], built by the returned closure (on any thread) while
    /// this one keeps answering queries. The keyframes are shared, not copied; the buffers of
    /// `spare` (a map no longer used) are reused.
    pub fn with_keyframe(
        &self,
        spare: Option<LocalMap>,
        world_from_body: &Pose,
        frame: &MergedFrame,
    ) -> impl FnOnce() -> LocalMap + Send + 'static {
        let keyframe = self.keyframe(world_from_body, frame);
        let spare = spare.unwrap_or_else(|| LocalMap::new(&self.params));
        let mut next = LocalMap {
            params: self.params.clone(),
            keyframes: self.keyframes.clone(),
            edges: spare.edges,
            planes: spare.planes,
            edge_index: KnnIndex::new(&[]),
            plane_index: KnnIndex::new(&[]),
            scratch: spare.scratch,
            runs: self.runs.clone(),
        };
        move || {
            next.add(keyframe);
            next
        }
    }

    /// A keyframe's features in the world frame, keyed at the leaf sizes.
    fn keyframe(&self, world_from_body: &Pose, frame: &MergedFrame) -> MapKeyframe {
        let to_world = |p: &crate::features::FeaturePoint| {
            world_from_body.transform_point(&p.xyz.into()).coords
        };
        let position = world_from_body.translation.vector;
        // (the newest keyframe is never dropped, so the numbers only grow)
        let seq = self.keyframes.back().map_or(0, |k| k.seq + 1);
        MapKeyframe {
            seq,
            t: frame.t_ref,
            position,
            edges: KeyframeCloud::new(
                frame.edges.iter().map(to_world).collect(),
                &position,
                self.params.edge_leaf_m,
                seq,
            ),
            planes: KeyframeCloud::new(
                frame.planes.iter().map(to_world).collect(),
                &position,
                self.params.plane_leaf_m,
                seq,
            ),
        }
    }

    fn add(&mut self, keyframe: MapKeyframe) {
        let position = keyframe.position;
        self.keyframes.push_back(Arc::new(keyframe));
        let max_d = self.params.max_distance_m;
        self.keyframes
            .retain(|k| (k.position - position).norm() <= max_d);
        while self.keyframes.len() > self.params.max_keyframes.max(1) {
            self.keyframes.pop_front();
        }
        self.rebuild(&position);
    }

    fn rebuild(&mut self, center: &Vector3<f64>) {
        let max_d = self.params.max_distance_m;
        let max_d2 = max_d.powi(2);
        let keyframes = &self.keyframes;
        // The points within `max_distance_m` of `center`, in keyframe order, into `buf` (kept
        // from the last rebuild: no allocation, regrowth or page faults).
        let gather = |pick: fn(&MapKeyframe) -> &KeyframeCloud, buf: &mut Vec<Vector3<f64>>| {
            buf.clear();
            for k in keyframes {
                let c = pick(k);
                if c.wholly_within(&k.position, center, max_d) {
                    buf.extend_from_slice(&c.points);
                } else {
                    buf.extend(
                        c.points
                            .iter()
                            .filter(|p| (*p - center).norm_squared() <= max_d2),
                    );
                }
            }
        };
        let build = |pick: fn(&MapKeyframe) -> &KeyframeCloud,
                     leaf_m: f64,
                     buf: &mut Vec<Vector3<f64>>,
                     runs: &mut Option<VoxelRuns>,
                     mut pts: Vec<[f64; 3]>| {
            pts.clear();
            if downsamples(leaf_m) {
                // The last rebuild's voxel order, updated, gives the downsample without
                // sorting (the same points in the same order).
                let next = VoxelRuns::update(runs.take(), keyframes, pick);
                next.closest_to_centroids(keyframes, pick, center, max_d, &mut pts);
                *runs = Some(next);
            } else {
                // a leaf that does not thin keeps every point within reach
                gather(pick, buf);
                pts.extend(buf.iter().map(|p| [p.x, p.y, p.z]));
            }
            let index = KnnIndex::new(&pts);
            (pts, index)
        };
        let (old_edges, old_planes) = (
            std::mem::take(&mut self.edges),
            std::mem::take(&mut self.planes),
        );
        let [edge_buf, plane_buf] = &mut self.scratch;
        let [edge_runs, plane_runs] = &mut self.runs;
        let (edge_leaf_m, plane_leaf_m) = (self.params.edge_leaf_m, self.params.plane_leaf_m);
        // The two clouds are independent: built side by side (each result is the same as alone).
        let ((edges, edge_index), (planes, plane_index)) = rayon::join(
            || build(|k| &k.edges, edge_leaf_m, edge_buf, edge_runs, old_edges),
            || {
                build(
                    |k| &k.planes,
                    plane_leaf_m,
                    plane_buf,
                    plane_runs,
                    old_planes,
                )
            },
        );
        self.edges = edges;
        self.planes = planes;
        self.edge_index = edge_index;
        self.plane_index = plane_index;
    }

    pub fn num_keyframes(&self) -> usize {
        self.keyframes.len()
    }

    /// Time of the newest keyframe.
    pub fn newest_keyframe_time(&self) -> Option<Stamp> {
        self.keyframes.back().map(|k| k.t)
    }

    pub fn num_edges(&self) -> usize {
        self.edges.len()
    }

    pub fn num_planes(&self) -> usize {
        self.planes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.edges.is_empty() && self.planes.is_empty()
    }

    /// World-frame map points (edges, planes), e.g. for output.
    pub fn points(&self) -> (&[[f64; 3]], &[[f64; 3]]) {
        (&self.edges, &self.planes)
    }

    /// Point-to-line correspondence for a world-frame edge point (see module docs).
    pub fn edge_match(
        &self,
        p_w: &Vector3<f64>,
        max_dist_m: f64,
        scratch: &mut Vec<Neighbour>,
    ) -> Option<EdgeMatch> {
        let reach_m = neighbours(
            &self.edge_index,
            &self.edges,
            p_w,
            self.params.edge_knn,
            max_dist_m,
            scratch,
        )?;
        let pts = found(&self.edges, scratch);
        let s = scatter(pts.clone())?;
        if s.lambda[0] <= self.params.edge_line_ratio * s.lambda[1] {
            return None;
        }
        let d = s.axes[0];
        let max_dev = pts
            .map(|p| {
                let v = p - s.centroid;
                (v - d * v.dot(&d)).norm()
            })
            .fold(0.0, f64::max);
        (max_dev <= self.params.edge_max_deviation_m).then_some(EdgeMatch {
            point: s.centroid,
            direction: d,
            reach_m,
        })
    }

    /// Point-to-plane correspondence for a world-frame plane point (see module docs).
    pub fn plane_match(
        &self,
        p_w: &Vector3<f64>,
        max_dist_m: f64,
        scratch: &mut Vec<Neighbour>,
    ) -> Option<PlaneMatch> {
        let reach_m = neighbours(
            &self.plane_index,
            &self.planes,
            p_w,
            self.params.plane_knn,
            max_dist_m,
            scratch,
        )?;
        let pts = found(&self.planes, scratch);
        let s = scatter(pts.clone())?;
        if s.lambda[1] <= self.params.plane_min_spread_ratio * s.lambda[0] {
            return None;
        }
        let normal = s.axes[2];
        let max_dev = pts
            .map(|p| (p - s.centroid).dot(&normal).abs())
            .fold(0.0, f64::max);
        (max_dev <= self.params.plane_max_deviation_m).then_some(PlaneMatch {
            centroid: s.centroid,
            normal,
            reach_m,
        })
    }
}

/// The `k` nearest points if there are `k` (at least 3) and the farthest is within
/// `max_dist_m`: returns the distance to the farthest; the points are `scratch`'s indices into
/// `pts` (all valid). No allocation: this runs for every feature point of every iteration.
fn neighbours(
    index: &KnnIndex,
    pts: &[[f64; 3]],
    q: &Vector3<f64>,
    k: usize,
    max_dist_m: f64,
    scratch: &mut Vec<Neighbour>,
) -> Option<f64> {
    let k = k.max(3);
    index.nearest_within(&[q.x, q.y, q.z], k, max_dist_m * max_dist_m, scratch);
    let last = scratch.last()?;
    if scratch.len() < k
        || last.dist2 > max_dist_m * max_dist_m
        || scratch.iter().any(|n| n.index >= pts.len())
    {
        return None;
    }
    Some(last.dist2.sqrt())
}

/// The points `neighbours` found.
fn found<'a>(
    pts: &'a [[f64; 3]],
    scratch: &'a [Neighbour],
) -> impl Iterator<Item = Vector3<f64>> + Clone + 'a {
    scratch
        .iter()
        .filter_map(|n| pts.get(n.index))
        .map(|a| Vector3::new(a[0], a[1], a[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::SensorId;
    use crate::features::{FeatureLabel, FeaturePoint};
    use nalgebra::{Translation3, UnitQuaternion};

    fn fp(p: Vector3<f64>, label: FeatureLabel) -> FeaturePoint {
        FeaturePoint {
            xyz: p,
            t: Stamp(0),
            intensity: 0.0,
            sensor: SensorId(0),
            channel: 0,
            label,
            spread_m: 0.0,
        }
    }

    fn frame(edges: Vec<Vector3<f64>>, planes: Vec<Vector3<f64>>) -> MergedFrame {
        MergedFrame {
            t_ref: Stamp(0),
            edges: edges
                .into_iter()
                .map(|p| fp(p, FeatureLabel::Line))
                .collect(),
            planes: planes
                .into_iter()
                .map(|p| fp(p, FeatureLabel::Plane))
                .collect(),
            per_sensor: Vec::new(),
            bad_frames: Vec::new(),
        }
    }

    #[test]
    fn plane_through_the_origin_is_fitted_exactly() {
        // plane x + y + z = 0, sampled on a 0.25 m grid around the origin
        let mut planes = Vec::new();
        for i in -8..=8 {
            for j in -8..=8 {
                let (a, b) = (i as f64 * 0.25, j as f64 * 0.25);
                planes.push(Vector3::new(a, b, -a - b));
            }
        }
        let mut map = LocalMap::new(&LocalMapParams {
            plane_leaf_m: 0.0,
            ..Default::default()
        });
        map.insert(&Pose::identity(), &frame(Vec::new(), planes));
        let mut s = Vec::new();
        let m = map
            .plane_match(&Vector3::new(0.1, 0.05, 0.02), 1.0, &mut s)
            .unwrap();
        let n = Vector3::new(1.0, 1.0, 1.0).normalize();
        assert!(
            m.normal.dot(&n).abs() > 1.0 - 1e-12,
            "normal {:?}",
            m.normal
        );
        assert!(m.centroid.dot(&n).abs() < 1e-12);
        // too far from any map point: no match
        assert!(
            map.plane_match(&Vector3::new(10.0, 10.0, 10.0), 1.0, &mut s)
                .is_none()
        );
    }

    #[test]
    fn edge_match_needs_a_line_and_rejects_a_blob() {
        let line: Vec<_> = (0..40)
            .map(|i| Vector3::new(2.0, 1.0, i as f64 * 0.05))
            .collect();
        // a compact 3D blob around (10, 0, 0)
        let blob: Vec<_> = (0..27)
            .map(|i| {
                Vector3::new(
                    10.0 + (i % 3) as f64 * 0.1,
                    (i / 3 % 3) as f64 * 0.1,
                    (i / 9) as f64 * 0.1,
                )
            })
            .collect();
        let edges = line.into_iter().chain(blob).collect();
        let mut map = LocalMap::new(&LocalMapParams {
            edge_leaf_m: 0.0,
            ..Default::default()
        });
        map.insert(&Pose::identity(), &frame(edges, Vec::new()));
        let mut s = Vec::new();
        let m = map
            .edge_match(&Vector3::new(2.1, 1.0, 1.0), 1.0, &mut s)
            .unwrap();
        assert!(m.direction.z.abs() > 1.0 - 1e-12);
        assert!((m.point.x - 2.0).abs() < 1e-12 && (m.point.y - 1.0).abs() < 1e-12);
        assert!(
            map.edge_match(&Vector3::new(10.1, 0.1, 0.1), 1.0, &mut s)
                .is_none()
        );
    }

    #[test]
    fn keyframes_are_transformed_and_far_ones_are_dropped() {
        let params = LocalMapParams {
            max_distance_m: 80.0,
            max_keyframes: 100,
            ..Default::default()
        };
        let mut map = LocalMap::new(&params);
        let planes: Vec<_> = (0..100)
            .map(|i| Vector3::new((i % 10) as f64, (i / 10) as f64, -1.0))
            .collect();
        for k in 0..6 {
            let pose = Pose::from_parts(
                Translation3::new(30.0 * k as f64, 0.0, 0.0),
                UnitQuaternion::identity(),
            );
            map.insert(&pose, &frame(Vec::new(), planes.clone()));
        }
        // keyframes at 150, 120, 90 (60 m would be 90 m away: dropped)
        assert_eq!(map.num_keyframes(), 3);
        let (_, pts) = map.points();
        assert!(
            pts.iter()
                .all(|p| p[0] >= 90.0 - 1e-9 && p[0] <= 159.0 + 1e-9)
        );
        assert!(pts.iter().all(|p| (p[2] + 1.0).abs() < 1e-12));
    }

    /// A keyframe's pose and world-frame edges and planes.
    type Inserted = (Pose, Vec<Vector3<f64>>, Vec<Vector3<f64>>);

    /// The keyframe `pose` with body-frame `edges` and `planes`, in the world.
    fn in_world(pose: Pose, edges: &[Vector3<f64>], planes: &[Vector3<f64>]) -> Inserted {
        let to_world = |v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
            v.iter()
                .map(|p| pose.transform_point(&(*p).into()).coords)
                .collect()
        };
        (pose, to_world(edges), to_world(planes))
    }

    /// The reference map cloud: the points `pick` takes from `kept`, cropped to `max_d` of
    /// `newest`, then a plain downsample.
    fn crop_then_downsample(
        kept: &[&Inserted],
        pick: fn(&Inserted) -> &Vec<Vector3<f64>>,
        newest: &Vector3<f64>,
        max_d: f64,
        leaf_m: f64,
    ) -> Vec<[f64; 3]> {
        let cropped: Vec<Vector3<f64>> = kept
            .iter()
            .flat_map(|k| pick(k).iter())
            .filter(|p| (*p - newest).norm_squared() <= max_d.powi(2))
            .copied()
            .collect();
        let down = crate::spatial::voxel_downsample(&cropped, leaf_m, |p| *p);
        down.iter().map(|p| [p.x, p.y, p.z]).collect()
    }

    /// The rebuilt clouds are exactly the crop-then-downsample of the kept keyframes' points
    /// (the per-keyframe keys and the whole-keyframe crop shortcut change nothing), with
    /// keyframes wholly inside the radius, straddling it (points on both sides, some within
    /// rounding of it) and holding non-finite points.
    #[test]
    fn rebuild_is_the_crop_then_downsample_of_the_keyframes() {
        let params = LocalMapParams {
            max_distance_m: 12.0,
            max_keyframes: 5,
            ..Default::default()
        };
        let mut map = LocalMap::new(&params);
        // uniform in [-0.5, 0.5)
        let mut u = crate::spatial::uniform(0x2545_f491_4f6c_dd1d);
        let mut inserted: Vec<Inserted> = Vec::new();
        for k in 0..8 {
            let pose = Pose::from_parts(
                Translation3::new(1.5 * k as f64, 0.3 * k as f64, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2 * k as f64),
            );
            // body-frame boxes of 3, 6 and 16 m: wholly inside the crop, straddling it by a
            // little (a wrong shortcut would keep points beyond it) and by a lot
            let reach = [3.0, 6.0, 16.0][k % 3];
            let mut cloud = |n: usize| -> Vec<Vector3<f64>> {
                (0..n)
                    .map(|_| Vector3::new(reach * 2.0 * u(), reach * 2.0 * u(), u() + 0.5))
                    .collect()
            };
            let (mut edges, mut planes) = (cloud(400), cloud(1500));
            if k == 5 {
                edges.push(Vector3::new(f64::NAN, 0.0, 0.0));
                planes.push(Vector3::new(0.0, f64::INFINITY, 0.0));
            }
            map.insert(&pose, &frame(edges.clone(), planes.clone()));
            inserted.push(in_world(pose, &edges, &planes));
        }
        // the reference: the same keyframe selection, then a plain crop and downsample
        let newest = inserted[inserted.len() - 1].0.translation.vector;
        let kept: Vec<_> = inserted
            .iter()
            .filter(|(p, _, _)| (p.translation.vector - newest).norm() <= params.max_distance_m)
            .collect();
        let kept = &kept[kept.len().saturating_sub(params.max_keyframes)..];
        assert_eq!(map.num_keyframes(), kept.len());
        let reference = |pick: fn(&Inserted) -> &Vec<Vector3<f64>>, leaf_m: f64| {
            crop_then_downsample(kept, pick, &newest, params.max_distance_m, leaf_m)
        };
        let (edges, planes) = map.points();
        let want_edges = reference(|k| &k.1, params.edge_leaf_m);
        let want_planes = reference(|k| &k.2, params.plane_leaf_m);
        assert!(want_planes.len() > 100 && want_edges.len() > 100);
        assert_eq!(edges, want_edges.as_slice());
        assert_eq!(planes, want_planes.as_slice());
    }

    /// After every insert of a long walk that leaves and comes back (keyframes dropped by
    /// count, and in the middle of the queue by distance; clouds cropped), the map is the
    /// crop-then-downsample of the kept keyframes' points: the voxel order carried from
    /// rebuild to rebuild (`VoxelRuns::update`) and sorting everything afresh give the same
    /// clouds.
    #[test]
    fn carried_voxel_order_equals_a_fresh_downsample() {
        let params = LocalMapParams {
            max_distance_m: 20.0,
            max_keyframes: 6,
            ..Default::default()
        };
        let mut map = LocalMap::new(&params);
        let mut u = crate::spatial::uniform(0x51_7cc1_b727_220a);
        let mut kept: Vec<Inserted> = Vec::new();
        let (mut dropped_inside, mut carried_stale) = (false, false);
        for k in 0..24 {
            // out along x and back, with a detour far along y at k = 8 and 9
            let x = 3.0 * (12.0 - (k as f64 - 12.0).abs());
            let y = if (8..10).contains(&k) { 40.0 } else { 0.0 };
            let pose = Pose::from_parts(
                Translation3::new(x, y, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1 * k as f64),
            );
            let mut cloud = |n: usize| -> Vec<Vector3<f64>> {
                (0..n)
                    .map(|_| Vector3::new(8.0 * u(), 8.0 * u(), 0.5 * u()))
                    .collect()
            };
            let (edges, planes) = (cloud(200), cloud(900));
            map.insert(&pose, &frame(edges.clone(), planes.clone()));
            // the reference keyframe selection: at each insert, those within reach of the
            // newest, then the newest few
            let newest = pose.translation.vector;
            kept.push(in_world(pose, &edges, &planes));
            kept.retain(|(p, _, _)| (p.translation.vector - newest).norm() <= 20.0);
            while kept.len() > params.max_keyframes {
                kept.remove(0);
            }
            dropped_inside |= k > 10 && kept.len() < params.max_keyframes;
            assert_eq!(map.num_keyframes(), kept.len(), "keyframe {k}");
            let kept_refs: Vec<&Inserted> = kept.iter().collect();
            let reference = |pick: fn(&Inserted) -> &Vec<Vector3<f64>>, leaf_m: f64| {
                crop_then_downsample(&kept_refs, pick, &newest, params.max_distance_m, leaf_m)
            };
            let (edges, planes) = map.points();
            assert_eq!(
                edges,
                reference(|k| &k.1, params.edge_leaf_m).as_slice(),
                "{k}"
            );
            assert_eq!(
                planes,
                reference(|k| &k.2, params.plane_leaf_m).as_slice(),
                "{k}"
            );
            // the carried order holds the kept keyframes' points, and at most half as many
            // again of keyframes that left
            let live: usize = kept.iter().map(|k| k.2.len()).sum();
            let carried = map.runs[1].as_ref().map_or(0, |r| r.entries.len());
            assert!(carried >= live && 2 * (carried - live) <= live, "{k}");
            carried_stale |= carried > live;
        }
        assert!(dropped_inside, "no keyframe was dropped by distance");
        assert!(
            carried_stale,
            "the carried order never held a keyframe that left"
        );
    }

    /// The galloping merge gives the sorted union: runs of equal keys across the two inputs,
    /// `b` entries before, between and after all of `a`, clusters and long gaps (the doubling
    /// overshooting the end), and an empty side.
    #[test]
    fn galloping_merge_is_the_sorted_union() {
        let entry = |k: i64, seq: u64| Ordered {
            key: [k / 7, k % 7, 0],
            seq,
            point: Vector3::new(k as f64, seq as f64, 0.0),
        };
        let mut u = crate::spatial::uniform(0x9e37_79b9_7f4a_7c15);
        let mut keys = |n: usize, span: f64| -> Vec<i64> {
            let mut k: Vec<i64> = (0..n).map(|_| ((u() + 0.5) * span) as i64).collect();
            k.sort_unstable();
            k
        };
        let cases = [(0, 5), (5, 0), (1000, 3), (1000, 40), (3, 1000), (200, 200)];
        for (case, &(na, nb)) in cases.iter().enumerate() {
            let a: Vec<Ordered> = keys(na, 300.0).into_iter().map(|k| entry(k, 1)).collect();
            let mut b: Vec<Ordered> = keys(nb, 300.0).into_iter().map(|k| entry(k, 2)).collect();
            if case == 2 {
                // before the first and after the last entry of `a`
                b = vec![entry(-5, 2), entry(150, 2), entry(10_000, 2)];
            }
            let mut out = Vec::new();
            merge_into_runs(&mut out, &a, &b);
            let mut reference: Vec<Ordered> = a.iter().chain(&b).copied().collect();
            reference.sort_by_key(Ordered::rank);
            assert_eq!(out, reference, "case {case}");
            for y in &b {
                let below = a.iter().filter(|x| x.rank() < y.rank()).count();
                assert_eq!(gallop(&a, y), below, "case {case}");
            }
        }
    }

    /// A map built by `with_keyframe` (the keyframes shared, a spare map's buffers reused) is
    /// the map `insert` gives, and the map it came from is left as it was.
    #[test]
    fn background_builds_equal_inserts() {
        let params = LocalMapParams {
            max_distance_m: 12.0,
            max_keyframes: 4,
            ..Default::default()
        };
        let (mut synced, mut current) = (LocalMap::new(&params), LocalMap::new(&params));
        let mut spare = None;
        let mut u = crate::spatial::uniform(0x9e37_79b9_7f4a_7c15);
        for k in 0..7 {
            let pose = Pose::from_parts(
                Translation3::new(2.0 * k as f64, 0.5 * k as f64, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3 * k as f64),
            );
            let mut cloud = |n: usize| -> Vec<Vector3<f64>> {
                (0..n)
                    .map(|_| Vector3::new(16.0 * u(), 16.0 * u(), u()))
                    .collect()
            };
            let f = frame(cloud(300), cloud(1200));
            synced.insert(&pose, &f);
            let before = (current.points().0.to_vec(), current.points().1.to_vec());
            let build = current.with_keyframe(spare.take(), &pose, &f);
            let next = std::thread::spawn(build).join().unwrap();
            assert_eq!(
                (current.points().0, current.points().1),
                (&before.0[..], &before.1[..])
            );
            spare = Some(std::mem::replace(&mut current, next));
            assert_eq!(current.points(), synced.points(), "keyframe {k}");
            assert_eq!(current.num_keyframes(), synced.num_keyframes());
            assert!(current.num_planes() > 100);
        }
    }
}
