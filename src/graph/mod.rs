//! Loop closure and the keyframe pose graph (issue 8; LiLi-OM's loop logic, anchors 3.B.5).
//!
//! The pipeline offers every keyframe ([`LoopClosure::add_keyframe`]): the keyframe becomes a
//! node chained to the previous one by its odometry increment, the closest old keyframe within a
//! radius is verified by registration ([`loops`]), and an accepted loop adds a robust loop edge
//! and re-optimizes the graph ([`optimize`]). The front end keeps running in its own odometry
//! frame; at the end the whole trajectory is re-expressed relative to the optimized keyframes
//! ([`LoopClosure::rerender`]) and the map is re-rendered from them.

pub mod loops;
pub mod optimize;
pub mod pose_graph;

#[cfg(test)]
mod tests;

use crate::error::Result;
use crate::geom::Pose;
use crate::geom::pose::interpolate;
use crate::io::spill::{SpillFile, codec};
use crate::registration::gicp::{GicpParams, Stage};
use crate::registration::voxel;
use crate::solver::{LmParams, Loss, SolveReport};
use crate::sync::BodyPoint;
use crate::time::Stamp;
use loops::{KeyframeClouds, LoopRecord, LoopRegistration, Measurement};
use nalgebra::Vector3;
use pose_graph::{Edge, PoseGraph, diagonal_sqrt_info};
use serde::{Deserialize, Serialize};

/// `[loops]`: detection and verification.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopParams {
    /// Switch (the CLI's `--no-loops` overrides it).
    pub enabled: bool,
    /// Candidates lie within this distance of the query keyframe (LiLi-OM `lc_search_radius`).
    pub search_radius_m: f64,
    /// ... and are at least this much older (LiLi-OM `global_lc_time_thres` is 25 s) ...
    pub min_time_gap_s: f64,
    /// ... and at least this much trajectory length away.
    pub min_travel_m: f64,
    /// After an accepted loop, this many keyframes are not queried (11: about 3.5 m at the
    /// default keyframe spacing). Loops every 6 keyframes along a revisit added nothing over
    /// every 12 or 18 on the four simulator scenarios, at twice or three times the
    /// verification cost (docs/loops.md, "How often to verify").
    pub cooldown_keyframes: usize,
    /// Keyframes on either side of the candidate in its submap (LiLi-OM `lc_map_width` 20).
    pub submap_half_width: usize,
    /// Voxel size of keyframe clouds and submaps (m).
    pub voxel_m: f64,
    /// Keyframe cloud points farther/closer than these from their LiDAR are dropped (m).
    pub max_range_m: f64,
    pub min_range_m: f64,
    pub method: LoopRegistration,
    pub registration: GicpParams,
    /// A query point overlaps when the submap has a point this close after alignment (m).
    pub overlap_distance_m: f64,
    /// Least overlap fraction to accept.
    pub min_overlap: f64,
    /// Largest RMSE of the overlapping distances to accept (m).
    pub max_rmse_m: f64,
    /// Largest change registration may make to the graph's guess (m, rad).
    pub max_correction_m: f64,
    pub max_correction_rad: f64,
    /// Largest disagreement between the submap registration and the registration to the
    /// candidate keyframe alone (m, rad).
    pub max_disagreement_m: f64,
    pub max_disagreement_rad: f64,
    /// The end-to-start closure of [`LoopClosure::finish`] (last keyframe against keyframe 0)
    /// is measured against keyframe 0 alone instead of its submap (docs/loops.md): the submap
    /// of the start also holds the first keyframes of motion, whose relative errors blur it.
    pub start_closure_on_first_keyframe: bool,
    /// After a rejected candidate, this many keyframes are not queried.
    pub retry_keyframes: usize,
}

impl Default for LoopParams {
    fn default() -> Self {
        let stage = |v: f64, d: f64| Stage {
            voxel_size_m: v,
            max_correspondence_distance_m: d,
        };
        LoopParams {
            enabled: true,
            search_radius_m: 10.0,
            min_time_gap_s: 25.0,
            min_travel_m: 15.0,
            cooldown_keyframes: 11,
            submap_half_width: 10,
            voxel_m: 0.2,
            max_range_m: 40.0,
            min_range_m: 1.0,
            method: LoopRegistration::Gicp,
            registration: GicpParams {
                stages: vec![stage(1.0, 3.0), stage(0.5, 1.5), stage(0.25, 0.75)],
                ..GicpParams::default()
            },
            overlap_distance_m: 0.3,
            min_overlap: 0.75,
            max_rmse_m: 0.15,
            max_correction_m: 3.0,
            max_correction_rad: 0.35,
            max_disagreement_m: 0.05,
            max_disagreement_rad: 0.01,
            start_closure_on_first_keyframe: true,
            retry_keyframes: 1,
        }
    }
}

/// `[graph]`: edge weights and the solver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphParams {
    /// Standard deviations of one odometry edge (LiLi-OM: variances 1e-6 rad^2, 1e-4 m^2).
    pub odometry_sigma_rot_rad: f64,
    pub odometry_sigma_trans_m: f64,
    /// Standard deviations of a loop edge before the robust kernel.
    pub loop_sigma_rot_rad: f64,
    pub loop_sigma_trans_m: f64,
    /// Robust kernel of loop edges (on the whitened residual), applied in a second solve that
    /// starts from the plain least-squares optimum (see [`optimize`]). Huber (convex) by default:
    /// a redescending Cauchy at scale ~1 mutes a correct loop whose residual at the least-squares
    /// optimum is a few sigma (the drift spread over the chain), and the graph slides back.
    pub loop_loss: Option<Loss>,
    pub lm: LmParams,
}

impl Default for GraphParams {
    fn default() -> Self {
        GraphParams {
            odometry_sigma_rot_rad: 1e-3,
            odometry_sigma_trans_m: 1e-2,
            loop_sigma_rot_rad: 1e-3,
            loop_sigma_trans_m: 1e-2,
            loop_loss: Some(Loss::Huber { delta: 5.0 }),
            lm: LmParams::default(),
        }
    }
}

/// What loop closure did, for run.json.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopReport {
    pub keyframes: usize,
    pub candidates: usize,
    pub accepted: usize,
    pub rejected: usize,
    /// Every verified candidate in order.
    pub loops: Vec<LoopRecord>,
    /// Largest and mean change of a keyframe position by the optimization (m).
    pub max_keyframe_correction_m: f64,
    pub mean_keyframe_correction_m: f64,
    /// The last graph solve.
    pub last_solve: Option<SolveReport>,
}

/// Keyframe clouds for loop verification, spilled to an anonymous temporary file (they grow
/// with the recording; a verification reads back only the candidate's submap). Exact: f64
/// coordinates are stored bit for bit.
#[derive(Debug, Default)]
pub struct SpilledClouds {
    file: SpillFile,
}

impl SpilledClouds {
    /// Appends the cloud of the next keyframe.
    pub fn push(&mut self, cloud: &[Vector3<f64>]) -> Result<()> {
        let mut rec = Vec::with_capacity(cloud.len() * 24);
        for v in cloud {
            for x in v.iter() {
                codec::put_f64(&mut rec, *x);
            }
        }
        self.file.push(&rec).map(|_| ())
    }
}

impl KeyframeClouds for SpilledClouds {
    fn cloud(&self, k: usize) -> Result<Option<Vec<Vector3<f64>>>> {
        if k >= self.file.len() {
            return Ok(None);
        }
        let mut buf = Vec::new();
        self.file.read_into(k, &mut buf)?;
        Ok(Some(
            buf.chunks_exact(24)
                .map(|b| {
                    let mut r = codec::Reader::new(b);
                    Vector3::new(r.f64(), r.f64(), r.f64())
                })
                .collect(),
        ))
    }
}

/// The loop-closure state of a run.
#[derive(Debug)]
pub struct LoopClosure {
    params: LoopParams,
    graph_params: GraphParams,
    graph: PoseGraph,
    clouds: SpilledClouds,
    next_query: usize,
    report: LoopReport,
}

impl LoopClosure {
    pub fn new(params: &LoopParams, graph_params: &GraphParams) -> Self {
        LoopClosure {
            params: params.clone(),
            graph_params: graph_params.clone(),
            graph: PoseGraph::default(),
            clouds: SpilledClouds::default(),
            next_query: 0,
            report: LoopReport::default(),
        }
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    pub fn params(&self) -> &LoopParams {
        &self.params
    }

    /// The deskewed points of a sweep in the body frame
    /// ([`crate::sync::Sweep::body_points`]), range-gated and voxel-downsampled (`[loops]`
    /// `min_range_m`, `max_range_m`, `voxel_m`): the cloud a keyframe is offered with.
    pub fn keyframe_cloud(p: &LoopParams, points: &[BodyPoint<'_>]) -> Vec<Vector3<f64>> {
        let pts: Vec<Vector3<f64>> = points
            .iter()
            .filter(|q| q.range_m >= p.min_range_m && q.range_m <= p.max_range_m)
            .map(|q| q.body)
            .collect();
        voxel::downsample(&pts, p.voxel_m)
    }

    /// Offers a keyframe (odometry pose and body-frame cloud); may detect, verify and close a
    /// loop. Returns the record of the verified candidate, if one was verified.
    pub fn add_keyframe(
        &mut self,
        stamp: Stamp,
        odometry: &Pose,
        cloud: Vec<Vector3<f64>>,
    ) -> Result<Option<LoopRecord>> {
        let (k, inc) = self.graph.add_node(stamp, odometry);
        if let Some(inc) = inc {
            self.graph.odometry_edges.push(Edge {
                from: k - 1,
                to: k,
                from_from_to: inc,
                sqrt_info: diagonal_sqrt_info(
                    self.graph_params.odometry_sigma_rot_rad,
                    self.graph_params.odometry_sigma_trans_m,
                ),
            });
        }
        let candidate = if k < self.next_query {
            None
        } else {
            loops::find_candidate(&self.graph, k, &self.params)
        };
        let rec = match candidate {
            Some(c) => Some(loops::verify(
                &self.graph,
                &self.clouds,
                &cloud,
                k,
                &c,
                &self.params,
                Measurement::Submap,
            )?),
            None => None,
        };
        self.clouds.push(&cloud)?;
        let Some(rec) = rec else {
            return Ok(None);
        };
        self.report.candidates += 1;
        if rec.accepted {
            self.close(&rec)?;
        } else {
            self.report.rejected += 1;
            self.next_query = k + 1 + self.params.retry_keyframes;
        }
        self.report.loops.push(rec.clone());
        Ok(Some(rec))
    }

    /// The end of the recording: the newest keyframe is verified even while a cooldown holds
    /// (the last keyframes after an accepted loop would otherwise never be queried), and, when
    /// the recording has come back to where it started (keyframe 0 is a candidate), also
    /// against its start: the closest candidate is often a later pass over the same place,
    /// whose own loops chain centimetres of error back to the start. Returns the records of the
    /// candidates verified here.
    pub fn finish(&mut self) -> Result<Vec<LoopRecord>> {
        let Some(k) = self.graph.len().checked_sub(1) else {
            return Ok(Vec::new());
        };
        let verified = |c: usize| {
            self.report
                .loops
                .iter()
                .any(|r| r.query == k && r.candidate == c)
        };
        let queried = self.report.loops.last().is_some_and(|r| r.query == k);
        let mut candidates = Vec::new();
        if !queried && k < self.next_query {
            // `k >= next_query`: it was offered without a cooldown and had no candidate.
            candidates.extend(loops::find_candidate(&self.graph, k, &self.params));
        }
        if let Some(start) = loops::candidate_at(&self.graph, k, 0, &self.params)
            && !verified(0)
            && candidates.iter().all(|c| c.index != 0)
        {
            candidates.push(start);
        }
        let mut out = Vec::new();
        if candidates.is_empty() {
            return Ok(out);
        }
        let Some(cloud) = self.clouds.cloud(k)? else {
            return Ok(out);
        };
        for c in candidates {
            let measure = if c.index == 0 && self.params.start_closure_on_first_keyframe {
                Measurement::CandidateKeyframe
            } else {
                Measurement::Submap
            };
            let rec = loops::verify(
                &self.graph,
                &self.clouds,
                &cloud,
                k,
                &c,
                &self.params,
                measure,
            )?;
            self.report.candidates += 1;
            if rec.accepted {
                self.close(&rec)?;
            } else {
                self.report.rejected += 1;
            }
            self.report.loops.push(rec.clone());
            out.push(rec);
        }
        Ok(out)
    }

    /// Adds the loop edge and re-optimizes.
    fn close(&mut self, rec: &LoopRecord) -> Result<()> {
        self.graph.loop_edges.push(Edge {
            from: rec.candidate,
            to: rec.query,
            from_from_to: loops::measured(rec),
            sqrt_info: diagonal_sqrt_info(
                self.graph_params.loop_sigma_rot_rad,
                self.graph_params.loop_sigma_trans_m,
            ),
        });
        self.report.accepted += 1;
        self.next_query = rec.query + 1 + self.params.cooldown_keyframes;
        self.report.last_solve = optimize::optimize(&mut self.graph, &self.graph_params)?;
        Ok(())
    }

    /// The optimized keyframe poses (keyframe order).
    pub fn poses(&self) -> Vec<Pose> {
        self.graph.estimates()
    }

    /// Final report with the per-keyframe corrections.
    pub fn report(&self) -> LoopReport {
        let mut r = self.report.clone();
        r.keyframes = self.graph.len();
        let d: Vec<f64> = self
            .graph
            .nodes
            .iter()
            .map(|n| (n.estimate.translation.vector - n.odometry.translation.vector).norm())
            .collect();
        r.max_keyframe_correction_m = d.iter().copied().fold(0.0, f64::max);
        r.mean_keyframe_correction_m = d.iter().sum::<f64>() / d.len().max(1) as f64;
        r
    }

    /// Re-expresses odometry poses relative to the keyframes around them: a pose between
    /// keyframes `a` and `b` becomes the time-weighted interpolation of `E_a O_a^-1 O` and
    /// `E_b O_b^-1 O` (`E` graph estimate, `O` odometry); keyframes get their estimate exactly.
    pub fn rerender(&self, trajectory: &[(Stamp, Pose)]) -> Vec<(Stamp, Pose)> {
        trajectory
            .iter()
            .map(|(t, pose)| (*t, self.rerender_pose(*t, pose)))
            .collect()
    }

    fn rerender_pose(&self, t: Stamp, pose: &Pose) -> Pose {
        let nodes = &self.graph.nodes;
        let b = nodes.partition_point(|n| n.stamp < t);
        let anchored = |k: usize| {
            nodes
                .get(k)
                .map(|n| n.estimate * n.odometry.inverse() * pose)
        };
        let (pa, pb) = (b.checked_sub(1).and_then(anchored), anchored(b));
        match (
            pa,
            pb,
            b.checked_sub(1).and_then(|a| nodes.get(a)),
            nodes.get(b),
        ) {
            (Some(pa), Some(pb), Some(na), Some(nb)) => {
                let span = nb.stamp.secs_since(na.stamp);
                let s = if span > 0.0 {
                    (t.secs_since(na.stamp) / span).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                interpolate(&pa, &pb, s)
            }
            (Some(p), None, ..) | (None, Some(p), ..) => p,
            _ => *pose,
        }
    }
}
