//! The global map: each keyframe keeps its deskewed points (all LiDARs, body frame, thinned on a
//! voxel grid) so the map can be re-rendered from optimized keyframe poses (after loop closure).
//! Rendering transforms every keyframe cloud into the world and keeps one point per map voxel
//! (the first in keyframe order), so the output is deterministic.

use crate::calib::Rig;
use crate::geom::Pose;
use crate::output::MapCloud;
use crate::sync::Sweep;
use crate::time::Stamp;
use nalgebra::Point3;
use rustc_hash::FxHashSet;
use serde::{Deserialize, Serialize};

/// `[map]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// Voxel size of the written map (m).
    pub voxel_m: f64,
    /// Points farther than this from their LiDAR are left out of the map (m).
    pub max_range_m: f64,
    /// Points closer than this to their LiDAR are left out of the map (m; the platform itself).
    pub min_range_m: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            voxel_m: 0.05,
            max_range_m: 60.0,
            min_range_m: 1.0,
        }
    }
}

/// One map point in a keyframe's body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct KeyPoint {
    xyz: [f32; 3],
    intensity: f32,
    t: Stamp,
    sensor: u8,
}

#[derive(Clone, Debug)]
struct KeyframeCloud {
    world_from_body: Pose,
    points: Vec<KeyPoint>,
}

/// Keyframe clouds, re-renderable from new poses.
#[derive(Clone, Debug, Default)]
pub struct GlobalMap {
    params: MapParams,
    keyframes: Vec<KeyframeCloud>,
}

fn voxel_of(p: &[f64; 3], voxel_m: f64) -> [i64; 3] {
    [
        (p[0] / voxel_m).floor() as i64,
        (p[1] / voxel_m).floor() as i64,
        (p[2] / voxel_m).floor() as i64,
    ]
}

impl GlobalMap {
    pub fn new(params: &MapParams) -> GlobalMap {
        GlobalMap {
            params: params.clone(),
            keyframes: Vec::new(),
        }
    }

    pub fn num_keyframes(&self) -> usize {
        self.keyframes.len()
    }

    /// Adds a keyframe from a deskewed sweep (points in each LiDAR's frame at the sweep end).
    pub fn add_keyframe(&mut self, sweep: &Sweep, rig: &Rig, world_from_body: &Pose) {
        let mut seen = FxHashSet::default();
        let mut points = Vec::new();
        let (r_min, r_max) = (self.params.min_range_m, self.params.max_range_m);
        for sp in &sweep.lidars {
            let Some(lidar) = rig.lidar(sp.sensor) else {
                continue;
            };
            for p in &sp.points {
                let l = Point3::new(p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64);
                let r = l.coords.norm();
                if !(r >= r_min && r <= r_max) {
                    continue;
                }
                let b = lidar.body_from_lidar * l;
                let b = [b.x, b.y, b.z];
                if seen.insert(voxel_of(&b, self.params.voxel_m)) {
                    points.push(KeyPoint {
                        xyz: [b[0] as f32, b[1] as f32, b[2] as f32],
                        intensity: p.intensity,
                        t: p.t,
                        sensor: sp.sensor.0,
                    });
                }
            }
        }
        self.keyframes.push(KeyframeCloud {
            world_from_body: *world_from_body,
            points,
        });
    }

    /// Replaces keyframe poses (e.g. after pose-graph optimization), in keyframe order.
    pub fn set_poses(&mut self, poses: &[Pose]) {
        for (k, p) in self.keyframes.iter_mut().zip(poses) {
            k.world_from_body = *p;
        }
    }

    /// The world-frame map, one point per voxel.
    pub fn render(&self) -> MapCloud {
        let mut seen = FxHashSet::default();
        let mut cloud = MapCloud::default();
        for k in &self.keyframes {
            for p in &k.points {
                let b = Point3::new(p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64);
                let w = k.world_from_body * b;
                let w = [w.x, w.y, w.z];
                if seen.insert(voxel_of(&w, self.params.voxel_m)) {
                    cloud.push(w, p.intensity, p.t, p.sensor);
                }
            }
        }
        cloud
    }
}
