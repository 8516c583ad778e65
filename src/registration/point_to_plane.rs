//! Point-to-plane ICP (Chen & Medioni 1992): residual `n_q^T (q - T p)` with the target normal
//! `n_q`, i.e. the solver's information matrix `n n^T`. Same stages and optimizer as GICP.

use super::gicp::{GicpParams, PreparedCloud, RegistrationResult, nearest_within, to_result};
use super::solver::{self, Correspondence, CorrespondenceCost};
use crate::error::{Error, Result};
use crate::geom::Pose;
use nalgebra::Vector3;

/// Point-to-plane uses the GICP parameter set (stages, normals from `covariance`, kernel, solver).
pub type PointToPlaneParams = GicpParams;

struct PlaneCost<'a> {
    target: &'a PreparedCloud,
    source: &'a PreparedCloud,
    max_dist2: f64,
}

impl CorrespondenceCost for PlaneCost<'_> {
    fn len(&self) -> usize {
        self.source.points().len()
    }

    fn associate(&self, t: &Pose, i: usize) -> Option<usize> {
        nearest_within(self.target, self.source, t, i, self.max_dist2)
    }

    fn residual(&self, t: &Pose, i: usize, j: usize) -> Option<Correspondence> {
        let p = self.source.points().get(i)?;
        let tp = t * nalgebra::Point3::from(*p);
        let n = self.target.normal(j)?;
        if n.norm_squared() < 0.5 {
            return None;
        }
        let q = self.target.points().get(j)?;
        Some(Correspondence {
            residual: q - tp.coords,
            information: n * n.transpose(),
            source_point: *p,
        })
    }
}

/// Registers `source` to `target` from `init` through every stage of `params`.
pub fn align(
    target: &[Vector3<f64>],
    source: &[Vector3<f64>],
    init: &Pose,
    params: &PointToPlaneParams,
) -> Result<RegistrationResult> {
    let mut pose = *init;
    let mut iterations = 0;
    let mut last = None;
    for stage in &params.stages {
        let t = PreparedCloud::new(target, stage.voxel_size_m, &params.covariance)?;
        let s = PreparedCloud::new(source, stage.voxel_size_m, &params.covariance)?;
        let d2 = stage.max_correspondence_distance_m.powi(2);
        let cost = PlaneCost {
            target: &t,
            source: &s,
            max_dist2: d2,
        };
        let o = solver::optimize(&cost, &pose, &params.kernel, &params.solver);
        if o.last.num_inliers == 0 {
            return Err(Error::Input(format!(
                "point-to-plane stage (voxel {} m): no correspondences",
                stage.voxel_size_m
            )));
        }
        iterations += o.iterations;
        pose = o.target_from_source;
        last = Some(to_result(&o, iterations, s.points().len()));
    }
    last.ok_or_else(|| Error::Config("point-to-plane needs at least one stage".into()))
}
