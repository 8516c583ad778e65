//! Front end end to end on a synthetic hall: VLP-16 + Livox sweeps from a known trajectory
//! (non-trivial extrinsics) -> features -> merge -> scan-to-map against the growing local map,
//! with a constant-velocity prediction. Realistic range noise (3 cm / 2 cm sigma) but no motion
//! distortion (each sweep is taken at one pose): this checks the modules fit together and that
//! drift stays small, not deskew.

mod synthetic_scene;

use mmslam::calib::{LidarKind, Rig};
use mmslam::features::{FeatureParams, extract_features};
use mmslam::geom::Pose;
use mmslam::merge::{MergeParams, merge_features};
use mmslam::odometry::{LocalMap, LocalMapParams, ScanToMapParams, scan_to_map};
use mmslam::time::Stamp;
use nalgebra::{Translation3, UnitQuaternion};
use synthetic_scene as scene;

/// Range noise of the simulated sensors (the figures of the real ones and of `mmsim`).
const SIGMA_VLP16_M: f64 = 0.03;
const SIGMA_LIVOX_M: f64 = 0.02;

const RIG: &str = r#"
[sensors.imu]
topic = "/imu"
kind = "imu"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
body_from_sensor = { translation = [0.15, 0.02, -0.05], rotation_xyzw = [0.0, 0.0871557, 0.0, 0.9961947] }
[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
body_from_sensor = { translation = [0.0, 0.0, 0.3], rotation_xyzw = [0.0, 0.0, 0.3826834, 0.9238795] }
"#;

/// Body pose k: 0.25 m forward per sweep along a gentle arc (1.5 deg yaw per sweep).
fn truth(k: usize) -> Pose {
    let yaw = (1.5 * k as f64).to_radians();
    let (x, y) = (-12.0 + 0.25 * k as f64, -4.0 + 0.02 * (k * k) as f64);
    Pose::from_parts(
        Translation3::new(x, y, 0.2),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

#[test]
fn two_lidar_odometry_with_sensor_noise_stays_within_15_mm_over_20_sweeps() {
    let rig = Rig::from_toml_str(RIG).unwrap();
    let hall = scene::hall();
    let fp = FeatureParams::default();
    let mut map = LocalMap::new(&LocalMapParams::default());
    let params = ScanToMapParams::default();
    let (mut prev, mut last) = (truth(0), truth(0));
    for k in 0..20 {
        let t = Stamp(k as i64 * 100_000_000);
        let sets: Vec<_> = rig
            .lidars
            .iter()
            .map(|l| {
                let world_from_lidar = truth(k) * l.body_from_lidar;
                let pts = match l.kind {
                    LidarKind::Spinning => scene::vlp16(&hall, &world_from_lidar, SIGMA_VLP16_M),
                    LidarKind::SolidState => scene::livox(&hall, &world_from_lidar, SIGMA_LIVOX_M),
                };
                extract_features(l.id, l.kind, &pts, &fp)
            })
            .collect();
        let frame = merge_features(&sets, &rig, t, &MergeParams::default()).unwrap();
        assert!(
            frame.bad_frames.is_empty(),
            "sweep {k}: {:?}",
            frame.bad_frames
        );
        if k == 0 {
            map.insert(&truth(0), &frame);
            continue;
        }
        let prediction = last * (prev.inverse() * last);
        let res = scan_to_map(&frame, &map, &prediction, &params);
        assert!(!res.degenerate && res.converged, "sweep {k}: {res:?}");
        let err = truth(k).inverse() * res.world_from_body;
        assert!(
            // 0.3 deg: with the voxel-moment solid-state features (8527315) the worst sweep
            // went from 0.10 to 0.21 deg on this synthetic hall while the simulator scenarios
            // got more accurate (docs/benchmarks.md); a real regression shows as a multiple.
            err.translation.vector.norm() < 0.015 && err.rotation.angle().to_degrees() < 0.3,
            "sweep {k}: error {:.4} m, {:.4} deg",
            err.translation.vector.norm(),
            err.rotation.angle().to_degrees()
        );
        (prev, last) = (last, res.world_from_body);
        if k % 3 == 0 {
            map.insert(&res.world_from_body, &frame);
        }
    }
    let err = truth(19).inverse() * last;
    eprintln!(
        "final error {:.5} m, {:.5} deg; map {} edges + {} planes",
        err.translation.vector.norm(),
        err.rotation.angle().to_degrees(),
        map.num_edges(),
        map.num_planes()
    );
}

#[test]
fn livox_facing_a_close_wall_is_a_bad_frame_and_the_velodyne_alone_is_merged() {
    let rig = Rig::from_toml_str(RIG).unwrap();
    // a wall 1.5 m ahead of the Livox, filling its field of view, inside the hall
    let mut hall = scene::hall();
    hall.extend(scene::boxed([-9.0, -8.0, -1.5], [-8.8, 0.0, 6.5]));
    let body = Pose::from_parts(
        Translation3::new(-10.6, -4.0, 0.2),
        UnitQuaternion::identity(),
    );
    let fp = FeatureParams::default();
    let sets: Vec<_> = rig
        .lidars
        .iter()
        .map(|l| {
            let w = body * l.body_from_lidar;
            let pts = match l.kind {
                LidarKind::Spinning => scene::vlp16(&hall, &w, SIGMA_VLP16_M),
                LidarKind::SolidState => scene::livox(&hall, &w, SIGMA_LIVOX_M),
            };
            extract_features(l.id, l.kind, &pts, &fp)
        })
        .collect();
    let livox = rig.lidar_by_name("livox").unwrap().id;
    let frame = merge_features(&sets, &rig, Stamp(0), &MergeParams::default()).unwrap();
    assert_eq!(frame.bad_frames.len(), 1, "{:?}", frame.per_sensor);
    assert_eq!(frame.bad_frames[0].sensor, livox);
    assert!(
        frame
            .edges
            .iter()
            .chain(&frame.planes)
            .all(|p| p.sensor != livox)
    );
    assert!(frame.planes.len() > 500, "{} planes", frame.planes.len());
}
