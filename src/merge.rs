//! Bad-frame rejection and merging of per-LiDAR features into one body-frame frame (paper
//! section III-C.2, eq. 7; `docs/anchors.md` 3.A.6).
//!
//! Input: one [`FeatureSet`] per LiDAR for the same sweep window, each in its own sensor frame
//! and already deskewed to the sweep's reference time `t_ref`. Output: a [`MergedFrame`] whose
//! points are in the **body (IMU) frame**, `p_body = body_from_lidar * p_lidar`, each keeping its
//! sensor id, time, intensity and label; edges and planes voxel-downsampled with separate leaves.
//!
//! Bad frames (paper: a solid-state LiDAR facing a close wall sees one plane and too few edges):
//! after removing features closer than `near_points_m` to their sensor, a solid-state frame
//! with fewer than `min_edges` edges is dropped from the merge and listed in
//! [`MergedFrame::bad_frames`]. The near cut applies to every LiDAR (the anchor cuts both). The
//! anchor's extra gate on the IMU yaw rate is not applied here: deskew handles fast rotation.

use crate::calib::{LidarCalib, LidarKind, Rig, SensorId};
use crate::error::{Error, Result};
use crate::features::{FeaturePoint, FeatureSet};
use crate::report::Reporter;
use crate::spatial::voxel_downsample;
use crate::time::Stamp;
use serde::{Deserialize, Serialize};

/// `[merge]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeParams {
    /// Features closer than this to their sensor are removed (anchor `near_points_threshold`).
    pub near_points_m: f64,
    /// A solid-state frame with fewer edges (after the near cut) is a bad frame (paper tau_e).
    pub min_edges: usize,
    /// Turn bad-frame rejection off (the frame is then always merged).
    pub reject_bad_frames: bool,
    /// Voxel leaf for edges in the merged frame (m); 0 disables.
    pub edge_leaf_m: f64,
    /// Voxel leaf for planes in the merged frame (m); 0 disables.
    pub plane_leaf_m: f64,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams {
            near_points_m: 2.0,
            min_edges: 100,
            reject_bad_frames: true,
            edge_leaf_m: 0.2,
            plane_leaf_m: 0.4,
        }
    }
}

/// A LiDAR frame left out of the merge.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct BadFrame {
    pub sensor: SensorId,
    /// Edges beyond `near_points_m`.
    pub edges: usize,
    pub min_edges: usize,
}

/// Per-LiDAR counts of one merged frame (after the near cut, before downsampling).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct SensorCounts {
    pub sensor: SensorId,
    pub edges: usize,
    pub planes: usize,
    /// False when the frame was rejected as bad.
    pub merged: bool,
}

/// All LiDARs' features of one sweep in the body frame at `t_ref`.
#[derive(Clone, Debug, PartialEq)]
pub struct MergedFrame {
    /// The sweep's reference time (all points were deskewed to it).
    pub t_ref: Stamp,
    /// Body-frame edges (lines + breaks), voxel-downsampled.
    pub edges: Vec<FeaturePoint>,
    /// Body-frame planes, voxel-downsampled.
    pub planes: Vec<FeaturePoint>,
    pub per_sensor: Vec<SensorCounts>,
    pub bad_frames: Vec<BadFrame>,
}

/// Rejects bad frames, transforms into the body frame and merges (see module docs).
/// Errors if a feature set names a LiDAR that is not in the rig.
pub fn merge_features(
    sets: &[FeatureSet],
    rig: &Rig,
    t_ref: Stamp,
    params: &MergeParams,
) -> Result<MergedFrame> {
    let mut frame = MergedFrame {
        t_ref,
        edges: Vec::with_capacity(sets.iter().map(|s| s.edges.len()).sum()),
        planes: Vec::with_capacity(sets.iter().map(|s| s.planes.len()).sum()),
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    };
    for set in sets {
        let lidar = rig.lidar(set.sensor).ok_or_else(|| {
            Error::Input(format!(
                "features of LiDAR id {} at {t_ref}, but the rig has {} LiDARs",
                set.sensor.0,
                rig.lidars.len()
            ))
        })?;
        add_sensor(&mut frame, set, lidar, params);
    }
    frame.edges = voxel_downsample(&frame.edges, params.edge_leaf_m, |p| p.xyz);
    frame.planes = voxel_downsample(&frame.planes, params.plane_leaf_m, |p| p.xyz);
    Ok(frame)
}

/// Near cut, bad-frame check and body-frame transform of one LiDAR's features, in one pass
/// over each list (the kept features go straight into the frame, transformed).
fn add_sensor(frame: &mut MergedFrame, set: &FeatureSet, lidar: &LidarCalib, params: &MergeParams) {
    let beyond = |p: &&FeaturePoint| p.xyz.norm() >= params.near_points_m;
    let edges = set.edges.iter().filter(beyond).count();
    let bad =
        params.reject_bad_frames && lidar.kind == LidarKind::SolidState && edges < params.min_edges;
    let planes = if bad {
        set.planes.iter().filter(beyond).count()
    } else {
        let to_body = |p: &FeaturePoint| FeaturePoint {
            xyz: lidar.body_from_lidar.transform_point(&p.xyz.into()).coords,
            ..*p
        };
        frame
            .edges
            .extend(set.edges.iter().filter(beyond).map(to_body));
        let before = frame.planes.len();
        frame
            .planes
            .extend(set.planes.iter().filter(beyond).map(to_body));
        frame.planes.len() - before
    };
    frame.per_sensor.push(SensorCounts {
        sensor: set.sensor,
        edges,
        planes,
        merged: !bad,
    });
    if bad {
        frame.bad_frames.push(BadFrame {
            sensor: set.sensor,
            edges,
            min_edges: params.min_edges,
        });
    }
}

/// Pushes one `bad_frame` warning per rejected LiDAR frame.
pub fn report_bad_frames(frame: &MergedFrame, rig: &Rig, reporter: &mut Reporter) {
    for b in &frame.bad_frames {
        let name = rig.lidar(b.sensor).map(|l| l.name.as_str());
        reporter.warn(
            "bad_frame",
            name,
            Some(frame.t_ref),
            format!(
                "solid-state frame left out of the merge: {} edges beyond the near cut, fewer than {}",
                b.edges, b.min_edges
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureLabel;
    use nalgebra::Vector3;

    const RIG: &str = r#"
[sensors.imu]
topic = "/imu"
kind = "imu"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
body_from_sensor = { translation = [1.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
body_from_sensor = { translation = [0.0, 0.0, 0.5], rotation_xyzw = [0.0, 0.0, 0.70710678, 0.70710678] }
"#;

    fn fp(sensor: u8, xyz: [f64; 3], label: FeatureLabel) -> FeaturePoint {
        FeaturePoint {
            xyz: Vector3::from(xyz),
            t: Stamp(5),
            intensity: 1.0,
            sensor: SensorId(sensor),
            channel: 0,
            label,
            spread_m: 0.0,
        }
    }

    /// `n` edges spaced 0.5 m along y at x = `x`, plus the same number of planes at z = -1.
    fn set(sensor: u8, n: usize, x: f64) -> FeatureSet {
        let edges = (0..n)
            .map(|i| fp(sensor, [x, i as f64 * 0.5, 0.0], FeatureLabel::Line))
            .collect();
        let planes = (0..n)
            .map(|i| fp(sensor, [x, i as f64 * 0.5, -1.0], FeatureLabel::Plane))
            .collect();
        FeatureSet {
            sensor: SensorId(sensor),
            edges,
            planes,
            stats: Default::default(),
        }
    }

    #[test]
    fn good_frames_are_transformed_into_the_body_frame_and_merged() {
        let rig = Rig::from_toml_str(RIG).unwrap();
        let frame = merge_features(
            &[set(0, 150, 5.0), set(1, 10, 5.0)],
            &rig,
            Stamp(5),
            &MergeParams::default(),
        )
        .unwrap();
        assert!(frame.bad_frames.is_empty());
        let livox: Vec<_> = frame
            .edges
            .iter()
            .filter(|p| p.sensor == SensorId(0))
            .collect();
        let velo: Vec<_> = frame
            .edges
            .iter()
            .filter(|p| p.sensor == SensorId(1))
            .collect();
        assert_eq!((livox.len(), velo.len()), (150, 10));
        // livox: +1 m in x; velodyne: yaw +90 deg (x -> y) and +0.5 m in z
        assert!(livox.iter().all(|p| (p.xyz.x - 6.0).abs() < 1e-9));
        assert!(
            velo.iter()
                .all(|p| (p.xyz.y - 5.0).abs() < 1e-6 && (p.xyz.z - 0.5).abs() < 1e-9)
        );
        assert!(
            frame
                .edges
                .iter()
                .all(|p| p.label == FeatureLabel::Line && p.t == Stamp(5))
        );
    }

    #[test]
    fn solid_state_frame_with_few_far_edges_is_rejected_and_reported() {
        let rig = Rig::from_toml_str(RIG).unwrap();
        // 150 edges but 120 of them within 2 m of the sensor (a close wall): 30 remain < 100
        let mut close = set(0, 150, 1.0);
        for (i, e) in close.edges.iter_mut().enumerate() {
            let close = i < 120;
            let y = if close {
                (i % 10) as f64 * 0.1
            } else {
                i as f64 * 0.5
            };
            e.xyz = Vector3::new(if close { 1.0 } else { 5.0 }, y, 0.0);
        }
        let params = MergeParams {
            plane_leaf_m: 0.0,
            edge_leaf_m: 0.0,
            ..Default::default()
        };
        let frame = merge_features(&[close, set(1, 10, 5.0)], &rig, Stamp(5), &params).unwrap();
        assert_eq!(
            frame.bad_frames,
            vec![BadFrame {
                sensor: SensorId(0),
                edges: 30,
                min_edges: 100
            }]
        );
        assert!(
            frame
                .edges
                .iter()
                .chain(&frame.planes)
                .all(|p| p.sensor == SensorId(1))
        );
        assert_eq!(frame.edges.len(), 10);
        // the spinning LiDAR is never rejected, however few edges it has
        assert!(
            frame
                .per_sensor
                .iter()
                .any(|c| c.sensor == SensorId(1) && c.merged)
        );
        let mut rep = Reporter::new();
        report_bad_frames(&frame, &rig, &mut rep);
        assert_eq!(rep.count("bad_frame"), 1);
        assert_eq!(rep.warnings()[0].source.as_deref(), Some("livox"));
    }

    #[test]
    fn downsampling_uses_separate_leaves_and_unknown_sensors_fail() {
        let rig = Rig::from_toml_str(RIG).unwrap();
        // 400 points 0.01 m apart along y: 4 m -> 20 edge voxels of 0.2 m, 10 plane voxels of 0.4 m
        let mut s = set(1, 400, 5.0);
        for (i, p) in s.edges.iter_mut().chain(s.planes.iter_mut()).enumerate() {
            p.xyz.y = (i % 400) as f64 * 0.01 + 0.001;
        }
        let frame = merge_features(&[s], &rig, Stamp(5), &MergeParams::default()).unwrap();
        assert_eq!(frame.edges.len(), 20);
        assert_eq!(frame.planes.len(), 10);
        let err = merge_features(&[set(7, 1, 5.0)], &rig, Stamp(5), &MergeParams::default());
        assert!(err.is_err());
    }
}
