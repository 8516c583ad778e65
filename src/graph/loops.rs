//! Loop candidates and their verification (LiLi-OM's scheme, anchors 3.B.5, with our GICP).
//!
//! Candidates: earlier keyframes within `search_radius_m` of the query keyframe (graph
//! estimates) that are at least `min_time_gap_s` older and `min_travel_m` of trajectory away;
//! the closest one is verified. Verification registers the query keyframe's cloud to a submap of
//! the candidate's `submap_half_width` neighbours (expressed in the candidate's body frame),
//! starting from the graph's relative pose, then checks convergence, overlap (fraction of query
//! points with a submap point within `overlap_distance_m`), the RMSE of those distances, the
//! size of the correction and the agreement with a registration to the candidate keyframe
//! alone. The loop's measurement is the submap registration, or the candidate-alone one where
//! the caller asks for it ([`Measurement`]). Every verified candidate is recorded, accepted or
//! with its reason.

use super::LoopParams;
use super::pose_graph::PoseGraph;
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::pose::quat_xyzw;
use crate::registration::kdtree::KdTree;
use crate::registration::{RegistrationResult, gicp, point_to_plane, voxel};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Registration used to verify a loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopRegistration {
    Gicp,
    PointToPlane,
}

/// Which registration a loop's measurement comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measurement {
    /// The query registered to the candidate's submap.
    #[default]
    Submap,
    /// The query registered to the candidate keyframe alone (the cross-check), used when it
    /// agrees with the submap registration.
    CandidateKeyframe,
}

/// One verified candidate, as written to run.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopRecord {
    /// Keyframe indices (order of creation) of the query (newer) and the candidate (older).
    pub query: usize,
    pub candidate: usize,
    pub query_stamp_s: f64,
    pub candidate_stamp_s: f64,
    /// Distance between the two keyframes before verification (graph estimates), metres.
    pub distance_m: f64,
    pub accepted: bool,
    /// Why it was rejected (`None` when accepted).
    pub reason: Option<String>,
    /// Fraction of query points within `overlap_distance_m` of the submap after alignment.
    pub overlap: f64,
    /// RMSE of those distances, metres.
    pub rmse_m: f64,
    /// GICP inlier fraction of the last stage.
    pub fitness: f64,
    pub iterations: usize,
    /// How far the registration moved the query away from the graph's guess (m, rad).
    pub correction_m: f64,
    pub correction_rad: f64,
    /// The measured `candidate_from_query` (translation, quaternion x y z w).
    pub candidate_from_query_xyz: [f64; 3],
    pub candidate_from_query_quat_xyzw: [f64; 4],
    /// Which registration `candidate_from_query` comes from.
    #[serde(default)]
    pub measurement: Measurement,
    /// The cross-check (registration to the candidate keyframe alone): fraction of query
    /// points within `overlap_distance_m` of the candidate's cloud after it, and its
    /// `candidate_from_query`; zeros (identity) when it did not run.
    #[serde(default)]
    pub cross_check_overlap: f64,
    #[serde(default)]
    pub cross_check_xyz: [f64; 3],
    #[serde(default = "identity_quat_xyzw")]
    pub cross_check_quat_xyzw: [f64; 4],
}

fn identity_quat_xyzw() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

/// Where verification gets the body-frame clouds of earlier keyframes (by keyframe index):
/// [`super::SpilledClouds`] in a run, a slice of clouds in tests.
pub trait KeyframeClouds {
    /// The cloud of keyframe `k`, `None` when there is none.
    fn cloud(&self, k: usize) -> Result<Option<Vec<Vector3<f64>>>>;
}

impl KeyframeClouds for [Vec<Vector3<f64>>] {
    fn cloud(&self, k: usize) -> Result<Option<Vec<Vector3<f64>>>> {
        Ok(self.get(k).cloned())
    }
}

/// A candidate found by the radius search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    pub index: usize,
    pub distance_m: f64,
}

/// The closest old-enough keyframe within the search radius of keyframe `query`.
pub fn find_candidate(graph: &PoseGraph, query: usize, p: &LoopParams) -> Option<Candidate> {
    let mut best: Option<Candidate> = None;
    for k in 0..query {
        if let Some(c) = candidate_at(graph, query, k, p)
            && best.is_none_or(|b| c.distance_m < b.distance_m)
        {
            best = Some(c);
        }
    }
    best
}

/// Keyframe `k` as a candidate for `query`: at least `min_time_gap_s` older, `min_travel_m`
/// of trajectory away and within `search_radius_m` (graph estimates).
pub fn candidate_at(
    graph: &PoseGraph,
    query: usize,
    k: usize,
    p: &LoopParams,
) -> Option<Candidate> {
    let (q, n) = (graph.nodes.get(query)?, graph.nodes.get(k)?);
    let old = q.stamp.secs_since(n.stamp) >= p.min_time_gap_s
        && q.travel_m - n.travel_m >= p.min_travel_m;
    let d = (n.estimate.translation.vector - q.estimate.translation.vector).norm();
    (k < query && old && d <= p.search_radius_m).then_some(Candidate {
        index: k,
        distance_m: d,
    })
}

/// The candidate's neighbours (not newer than `newest`) in the candidate's body frame,
/// voxel-downsampled.
fn submap<C: KeyframeClouds + ?Sized>(
    graph: &PoseGraph,
    clouds: &C,
    candidate: usize,
    newest: usize,
    p: &LoopParams,
) -> Result<Vec<Vector3<f64>>> {
    let lo = candidate.saturating_sub(p.submap_half_width);
    let hi = (candidate + p.submap_half_width).min(newest);
    let Some(c) = graph.nodes.get(candidate) else {
        return Ok(Vec::new());
    };
    let c_inv = c.estimate.inverse();
    let mut pts = Vec::new();
    for j in lo..=hi {
        let (Some(n), Some(cloud)) = (graph.nodes.get(j), clouds.cloud(j)?) else {
            continue;
        };
        let c_from_j = c_inv * n.estimate;
        pts.extend(cloud.iter().map(|v| (c_from_j * Point3::from(*v)).coords));
    }
    Ok(voxel::downsample(&pts, p.voxel_m))
}

/// Overlap fraction and RMSE of the query points within `overlap_distance_m` of the target.
/// Zeros when the target is empty (no tree).
fn overlap(target: &[Vector3<f64>], source: &[Vector3<f64>], t: &Pose, max_d: f64) -> (f64, f64) {
    let Ok(target) = KdTree::new(target) else {
        return (0.0, 0.0);
    };
    let (mut n, mut ss) = (0usize, 0.0);
    for s in source {
        let w = (t * Point3::from(*s)).coords;
        if let Some(nn) = target.nearest(&w).filter(|nn| nn.dist2 <= max_d * max_d) {
            n += 1;
            ss += nn.dist2;
        }
    }
    if n == 0 || source.is_empty() {
        return (0.0, 0.0);
    }
    (n as f64 / source.len() as f64, (ss / n as f64).sqrt())
}

fn empty_record(graph: &PoseGraph, query: usize, c: &Candidate) -> LoopRecord {
    let stamp = |k: usize| graph.nodes.get(k).map_or(0.0, |n| n.stamp.as_secs_f64());
    LoopRecord {
        query,
        candidate: c.index,
        query_stamp_s: stamp(query),
        candidate_stamp_s: stamp(c.index),
        distance_m: c.distance_m,
        accepted: false,
        reason: None,
        overlap: 0.0,
        rmse_m: 0.0,
        fitness: 0.0,
        iterations: 0,
        correction_m: 0.0,
        correction_rad: 0.0,
        candidate_from_query_xyz: [0.0; 3],
        candidate_from_query_quat_xyzw: identity_quat_xyzw(),
        measurement: Measurement::Submap,
        cross_check_overlap: 0.0,
        cross_check_xyz: [0.0; 3],
        cross_check_quat_xyzw: identity_quat_xyzw(),
    }
}

/// The first failed check, if any.
fn rejection(r: &LoopRecord, converged: bool, p: &LoopParams) -> Option<String> {
    if !converged {
        return Some("registration did not converge".into());
    }
    if r.overlap < p.min_overlap {
        return Some(format!("overlap {:.2} < {:.2}", r.overlap, p.min_overlap));
    }
    if r.rmse_m > p.max_rmse_m {
        return Some(format!("rmse {:.3} m > {:.3} m", r.rmse_m, p.max_rmse_m));
    }
    if r.correction_m > p.max_correction_m || r.correction_rad > p.max_correction_rad {
        return Some(format!(
            "correction {:.2} m / {:.3} rad exceeds {:.2} m / {:.3} rad",
            r.correction_m, r.correction_rad, p.max_correction_m, p.max_correction_rad
        ));
    }
    None
}

/// The query keyframe's cloud, registered to the submap and then to the candidate alone: for
/// GICP prepared once per stage (downsampling and covariances) for both.
struct Registration<'a> {
    source: &'a [Vector3<f64>],
    gicp_source: Option<Result<Vec<gicp::PreparedCloud>>>,
    p: &'a LoopParams,
}

impl<'a> Registration<'a> {
    fn new(source: &'a [Vector3<f64>], p: &'a LoopParams) -> Self {
        let gicp_source = (p.method == LoopRegistration::Gicp)
            .then(|| gicp::prepare_stages(source, &p.registration));
        Registration {
            source,
            gicp_source,
            p,
        }
    }

    fn align(&self, target: &[Vector3<f64>], init: &Pose) -> Result<RegistrationResult> {
        match &self.gicp_source {
            Some(Ok(s)) => gicp::align_prepared_source(target, s, init, &self.p.registration),
            Some(Err(e)) => Err(Error::Input(e.to_string())),
            None => point_to_plane::align(target, self.source, init, &self.p.registration),
        }
    }
}

/// Verifies `candidate` for keyframe `query` (whose body-frame cloud is `source`; the clouds of
/// earlier keyframes come from `clouds`); the record says whether it holds and why not, and
/// carries the measurement from the registration `measure` names. Fails only when a stored
/// cloud cannot be read.
pub fn verify<C: KeyframeClouds + ?Sized>(
    graph: &PoseGraph,
    clouds: &C,
    source: &[Vector3<f64>],
    query: usize,
    c: &Candidate,
    p: &LoopParams,
    measure: Measurement,
) -> Result<LoopRecord> {
    let mut rec = empty_record(graph, query, c);
    let (Some(qn), Some(cn)) = (graph.nodes.get(query), graph.nodes.get(c.index)) else {
        rec.reason = Some("missing keyframe".into());
        return Ok(rec);
    };
    let guess = cn.estimate.inverse() * qn.estimate;
    let newest = query.saturating_sub(1);
    let target = submap(graph, clouds, c.index, newest, p)?;
    let registration = Registration::new(source, p);
    let r = match registration.align(&target, &guess) {
        Ok(r) => r,
        Err(e) => {
            rec.reason = Some(format!("registration failed: {e}"));
            return Ok(rec);
        }
    };
    let m = r.target_from_source;
    let source_ds = voxel::downsample(source, p.voxel_m);
    let (ov, rmse) = overlap(&target, &source_ds, &m, p.overlap_distance_m);
    let corr = guess.inverse() * m;
    rec.overlap = ov;
    rec.rmse_m = rmse;
    rec.fitness = r.fitness;
    rec.iterations = r.iterations;
    rec.correction_m = corr.translation.vector.norm();
    rec.correction_rad = corr.rotation.angle();
    rec.candidate_from_query_xyz = m.translation.vector.into();
    rec.candidate_from_query_quat_xyzw = quat_xyzw(&m);
    rec.reason = rejection(&rec, r.converged, p);
    if rec.reason.is_none()
        && let Some(cloud) = clouds.cloud(c.index)?
    {
        match registration.align(&cloud, &m) {
            Err(e) => rec.reason = Some(format!("single-keyframe cross-check failed: {e}")),
            Ok(single) => {
                let single = single.target_from_source;
                rec.cross_check_overlap =
                    overlap(&cloud, &source_ds, &single, p.overlap_distance_m).0;
                rec.cross_check_xyz = single.translation.vector.into();
                rec.cross_check_quat_xyzw = quat_xyzw(&single);
                rec.reason = disagreement(&m, &single, p);
                if rec.reason.is_none() && measure == Measurement::CandidateKeyframe {
                    rec.measurement = measure;
                    rec.candidate_from_query_xyz = rec.cross_check_xyz;
                    rec.candidate_from_query_quat_xyzw = rec.cross_check_quat_xyzw;
                }
            }
        }
    }
    rec.accepted = rec.reason.is_none();
    Ok(rec)
}

/// The cross-check against the candidate keyframe alone (`single`, registered from the submap
/// result): a submap whose keyframes are mutually inconsistent (e.g. odometry that slid during
/// a static start) is blurred and pulls the registration off; the single keyframe's own cloud
/// is not. The reason to reject, `None` when both agree.
fn disagreement(submap_result: &Pose, single: &Pose, p: &LoopParams) -> Option<String> {
    let d = submap_result.inverse() * single;
    let (dt, dr) = (d.translation.vector.norm(), d.rotation.angle());
    (dt > p.max_disagreement_m || dr > p.max_disagreement_rad).then(|| {
        format!(
            "submap and single-keyframe registrations disagree by {dt:.3} m / {dr:.4} rad \
             (limits {:.3} m / {:.4} rad)",
            p.max_disagreement_m, p.max_disagreement_rad
        )
    })
}

/// The measured `candidate_from_query` of a record.
pub fn measured(r: &LoopRecord) -> Pose {
    crate::geom::pose::pose_from_xyz_quat_xyzw(
        r.candidate_from_query_xyz,
        r.candidate_from_query_quat_xyzw,
    )
}
