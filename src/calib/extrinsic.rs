//! LiDAR-to-LiDAR extrinsic from a stationary segment (paper sec. III-B): accumulate the
//! reference LiDAR's frames (a non-repetitive solid-state pattern fills in over time), then
//! 1. coarse: register them (source) against the other LiDAR's sweeps (target) — as in the paper;
//!    a narrow-FOV source inside a 360-degree target has no edge effects, which gives a wide
//!    basin of convergence (30 cm / 10 deg guesses converge);
//! 2. fine: invert and register the other LiDAR's sweeps (source) against the dense reference
//!    stack (target), whose covariances are well estimated — sparse spinning rings give poor
//!    covariances as a target and bias the result by centimetres;
//! 3. compose with the reference's known `body_from_reference`:
//!    `body_from_lidar = body_from_reference * reference_from_lidar`.
//!
//! The released code registered the other way and inverted with `t' = -t`; the correct inverse
//! of `(R, t)` is `(R^T, -R^T t)`, which nalgebra's `Isometry3::inverse` computes and which a
//! test below checks.

use crate::decode::{LidarPoint, LidarScan};
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::registration::gicp::{
    self, GicpParams, PreparedCloud, RegistrationResult, RobustKernel, Stage,
};
use crate::registration::kdtree::KdTree;
use crate::registration::point_to_plane;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Which cost registers the LiDARs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Gicp,
    PointToPlane,
}

/// Parameters of [`estimate`] and its quality check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtrinsicParams {
    /// Reference (solid-state) frames accumulated into the target (the paper uses ~10).
    pub reference_frames: usize,
    /// Sweeps of the LiDAR being calibrated accumulated into the source.
    pub lidar_frames: usize,
    /// Points nearer than this are dropped (the rig itself), metres.
    pub min_range_m: f64,
    /// Points farther than this are dropped, metres.
    pub max_range_m: f64,
    pub method: Method,
    /// Coarse registration of the reference stack to the LiDAR's sweeps.
    pub coarse: GicpParams,
    /// Fine registration of the LiDAR's sweeps to the reference stack.
    pub gicp: GicpParams,
    /// Source points within this distance of a target point count as overlapping, metres.
    pub overlap_distance_m: f64,
    /// Refuse below this overlap fraction (of the source points after the finest voxel).
    pub min_overlap: f64,
    /// Refuse below this many overlapping source points.
    pub min_overlap_points: usize,
    /// Refuse above this inlier RMSE, metres.
    pub max_rmse_m: f64,
    /// Refuse above this Hessian condition number (a degenerate scene: corridor, one plane).
    pub max_condition_number: f64,
    /// Refuse when the Gauss-Newton one-sigma translation uncertainty of any axis exceeds this,
    /// metres (too few or too sparse common surfaces in some direction). The estimate assumes
    /// independent residuals, so it is optimistic: keep it well below the accuracy you need.
    pub max_translation_std_m: f64,
    /// The same for rotation, degrees.
    pub max_rotation_std_deg: f64,
}

impl Default for ExtrinsicParams {
    fn default() -> Self {
        Self {
            reference_frames: 10,
            lidar_frames: 5,
            min_range_m: 0.5,
            max_range_m: 60.0,
            method: Method::Gicp,
            coarse: GicpParams {
                stages: vec![
                    Stage {
                        voxel_size_m: 1.0,
                        max_correspondence_distance_m: 3.0,
                    },
                    Stage {
                        voxel_size_m: 0.5,
                        max_correspondence_distance_m: 1.0,
                    },
                    Stage {
                        voxel_size_m: 0.25,
                        max_correspondence_distance_m: 0.5,
                    },
                ],
                kernel: RobustKernel::Huber { scale_m: 0.3 },
                ..GicpParams::default()
            },
            gicp: GicpParams {
                stages: vec![
                    Stage {
                        voxel_size_m: 0.2,
                        max_correspondence_distance_m: 0.5,
                    },
                    Stage {
                        voxel_size_m: 0.1,
                        max_correspondence_distance_m: 0.25,
                    },
                    Stage {
                        voxel_size_m: 0.05,
                        max_correspondence_distance_m: 0.2,
                    },
                ],
                kernel: RobustKernel::Huber { scale_m: 0.1 },
                ..GicpParams::default()
            },
            overlap_distance_m: 0.2,
            min_overlap: 0.05,
            min_overlap_points: 300,
            max_rmse_m: 0.1,
            max_condition_number: 1e4,
            max_translation_std_m: 0.005,
            max_rotation_std_deg: 0.1,
        }
    }
}

/// Result and quality figures of one extrinsic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtrinsicQuality {
    pub fitness: f64,
    pub overlap: f64,
    pub overlap_points: usize,
    pub rmse_m: f64,
    pub condition_number: f64,
    pub min_eigenvalue: f64,
    /// Largest one-sigma translation uncertainty over the axes (Gauss-Newton), metres.
    pub translation_std_m: f64,
    /// Largest one-sigma rotation uncertainty over the axes (Gauss-Newton), degrees.
    pub rotation_std_deg: f64,
    pub iterations: usize,
    pub converged: bool,
    pub reference_points: usize,
    pub lidar_points: usize,
}

/// Points of a scan as f64 within the range gate.
pub fn scan_points(scan: &LidarScan, min_range_m: f64, max_range_m: f64) -> Vec<Vector3<f64>> {
    scan.points
        .iter()
        .map(LidarPoint::position)
        .filter(|v| {
            let r = v.norm();
            r.is_finite() && r >= min_range_m && r <= max_range_m
        })
        .collect()
}

fn stack(scans: &[&LidarScan], n: usize, p: &ExtrinsicParams) -> Vec<Vector3<f64>> {
    scans
        .iter()
        .take(n.max(1))
        .flat_map(|s| scan_points(s, p.min_range_m, p.max_range_m))
        .collect()
}

/// Fraction and count of `source` points (mapped by `t`) within `d` of a `target` point.
fn overlap(target: &KdTree, source: &[Vector3<f64>], t: &Pose, d: f64) -> (f64, usize) {
    let n = source
        .iter()
        .filter(|p| {
            target
                .nearest(&(t * Point3::from(**p)).coords)
                .is_some_and(|nn| nn.dist2 <= d * d)
        })
        .count();
    (n as f64 / source.len().max(1) as f64, n)
}

/// Registers the stacked `lidar` sweeps to the stacked `reference` frames from
/// `init_reference_from_lidar`; returns `reference_from_lidar` and its quality figures (not yet
/// checked, see [`check`]).
pub fn estimate(
    reference: &[&LidarScan],
    lidar: &[&LidarScan],
    init_reference_from_lidar: &Pose,
    p: &ExtrinsicParams,
) -> Result<(Pose, ExtrinsicQuality)> {
    let target = stack(reference, p.reference_frames, p);
    let source = stack(lidar, p.lidar_frames, p);
    if target.len() < p.min_overlap_points || source.len() < p.min_overlap_points {
        return Err(Error::Calib(format!(
            "too few points in the stationary segment: {} reference, {} to calibrate (need {} each)",
            target.len(),
            source.len(),
            p.min_overlap_points
        )));
    }
    let no_overlap = |e: Error| {
        Error::Calib(format!(
            "too little overlap with the reference LiDAR ({e}); the sensors must see the same surfaces while standing still"
        ))
    };
    let coarse = gicp::align(
        &source,
        &target,
        &init_reference_from_lidar.inverse(),
        &p.coarse,
    )
    .map_err(no_overlap)?;
    let init = coarse.target_from_source.inverse();
    let r: RegistrationResult = match p.method {
        Method::Gicp => gicp::align(&target, &source, &init, &p.gicp),
        Method::PointToPlane => point_to_plane::align(&target, &source, &init, &p.gicp),
    }
    .map_err(no_overlap)?;
    let finest = p.gicp.stages.last().map_or(0.0, |s| s.voxel_size_m);
    let t = PreparedCloud::new(&target, finest, &p.gicp.covariance)?;
    let s = crate::registration::voxel::downsample(&source, finest);
    let (ov, ov_n) = overlap(&t.tree, &s, &r.target_from_source, p.overlap_distance_m);
    let std = gicp::pose_std(&r).unwrap_or([f64::INFINITY; 6]);
    let q = ExtrinsicQuality {
        fitness: r.fitness,
        overlap: ov,
        overlap_points: ov_n,
        rmse_m: r.rmse_m,
        condition_number: r.condition_number,
        min_eigenvalue: r.min_eigenvalue,
        translation_std_m: std[3..].iter().fold(0.0, |a: f64, b| a.max(*b)),
        rotation_std_deg: std[..3]
            .iter()
            .fold(0.0, |a: f64, b| a.max(*b))
            .to_degrees(),
        iterations: r.iterations,
        converged: r.converged,
        reference_points: target.len(),
        lidar_points: source.len(),
    };
    Ok((r.target_from_source, q))
}

/// Refuses a calibration whose figures show too little overlap, a poor fit or a degenerate scene;
/// the message says which figure failed and what would help.
pub fn check(name: &str, q: &ExtrinsicQuality, p: &ExtrinsicParams) -> Result<()> {
    let fail = |what: String| {
        Err(Error::Calib(format!(
            "{name}: refusing the extrinsic: {what}"
        )))
    };
    if q.overlap < p.min_overlap || q.overlap_points < p.min_overlap_points {
        return fail(format!(
            "too little overlap with the reference LiDAR: {:.1} % ({} points) within {} m, need {:.1} % and {} points; \
             the sensors must see the same surfaces while standing still",
            q.overlap * 100.0,
            q.overlap_points,
            p.overlap_distance_m,
            p.min_overlap * 100.0,
            p.min_overlap_points
        ));
    }
    if q.rmse_m > p.max_rmse_m {
        return fail(format!(
            "poor fit: inlier RMSE {:.3} m > {} m (wrong initial guess, motion during the segment, or no common structure)",
            q.rmse_m, p.max_rmse_m
        ));
    }
    if q.condition_number.is_nan() || q.condition_number > p.max_condition_number {
        return fail(format!(
            "degenerate geometry: Hessian condition number {:.3e} > {:.1e} (the common view lacks planes in three directions)",
            q.condition_number, p.max_condition_number
        ));
    }
    if q.translation_std_m > p.max_translation_std_m || q.rotation_std_deg > p.max_rotation_std_deg
    {
        return fail(format!(
            "poorly constrained: 1-sigma uncertainty {:.1} mm / {:.3} deg exceeds {:.1} mm / {:.3} deg (too few common points, or surfaces in too few directions; record longer still, closer to structure)",
            q.translation_std_m * 1e3,
            q.rotation_std_deg,
            p.max_translation_std_m * 1e3,
            p.max_rotation_std_deg
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn inverse_is_minus_rt_t_not_minus_t() {
        let r = UnitQuaternion::from_euler_angles(0.0, 0.0, 3f64.to_radians());
        let a_from_b = crate::geom::Pose::from_parts(Translation3::new(0.1, 0.0, 0.0), r);
        let b_from_a = a_from_b.inverse();
        let expected = -(r.inverse() * Vector3::new(0.1, 0.0, 0.0));
        assert!((b_from_a.translation.vector - expected).norm() < 1e-15);
        // The anchor's t' = -t differs by |(I - R^T) t| ~ 5 mm here.
        let wrong = Vector3::new(-0.1, 0.0, 0.0);
        assert!((b_from_a.translation.vector - wrong).norm() > 5e-3);
    }
}
