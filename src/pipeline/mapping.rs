//! The global map: each keyframe keeps its deskewed points (all LiDARs, body frame, thinned on a
//! voxel grid) so the map can be re-rendered from optimized keyframe poses (after loop closure).
//! Rendering transforms every keyframe cloud into the world and keeps one point per map voxel
//! (the first in keyframe order), so the output is deterministic.
//!
//! The keyframe clouds grow with the recording, so they are not kept in RAM: each is appended to
//! an anonymous temporary file ([`SpillFile`]) and read back, one keyframe at a time and in
//! keyframe order, while rendering. Memory is then the keyframe poses plus the map being
//! rendered (points and its voxel set), not the recording's points.

use crate::calib::Rig;
use crate::error::Result;
use crate::geom::Pose;
use crate::io::spill::{SpillFile, codec};
use crate::output::MapCloud;
use crate::spatial::{first_per_voxel, voxel_key};
use crate::sync::Sweep;
use crate::time::Stamp;
use nalgebra::Point3;
use rayon::prelude::*;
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
    /// Also write one map per LiDAR (`map_<sensor>.ply` / `.laz`), each voxelized on its own.
    pub per_sensor: bool,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            voxel_m: 0.05,
            max_range_m: 60.0,
            min_range_m: 1.0,
            per_sensor: false,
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

/// Bytes of one [`KeyPoint`] in the spill file.
const KEYPOINT_LEN: usize = 3 * 4 + 4 + 8 + 1;

impl KeyPoint {
    fn encode(&self, out: &mut Vec<u8>) {
        for v in self.xyz {
            codec::put_f32(out, v);
        }
        codec::put_f32(out, self.intensity);
        codec::put_i64(out, self.t.0);
        out.push(self.sensor);
    }

    fn decode(r: &mut codec::Reader<'_>) -> KeyPoint {
        let xyz = [r.f32(), r.f32(), r.f32()];
        KeyPoint {
            xyz,
            intensity: r.f32(),
            t: Stamp(r.i64()),
            sensor: r.u8(),
        }
    }
}

/// Keyframe clouds (spilled to a temporary file), re-renderable from new poses.
#[derive(Debug, Default)]
pub struct GlobalMap {
    params: MapParams,
    /// Pose of keyframe k; its cloud is record k of `clouds`.
    world_from_body: Vec<Pose>,
    clouds: SpillFile,
}

/// A keyframe point placed in the world: its voxel, world position and record.
type Placed = ([i64; 3], [f64; 3], KeyPoint);

impl GlobalMap {
    pub fn new(params: &MapParams) -> GlobalMap {
        GlobalMap {
            params: params.clone(),
            world_from_body: Vec::new(),
            clouds: SpillFile::new(),
        }
    }

    pub fn params(&self) -> &MapParams {
        &self.params
    }

    pub fn num_keyframes(&self) -> usize {
        self.world_from_body.len()
    }

    /// Bytes of keyframe clouds held in the temporary file.
    pub fn spilled_bytes(&self) -> u64 {
        self.clouds.bytes()
    }

    /// Adds a keyframe from a deskewed sweep (points in each LiDAR's frame at the sweep end).
    /// Fails only when the temporary file cannot be written.
    pub fn add_keyframe(&mut self, sweep: &Sweep, rig: &Rig, world_from_body: &Pose) -> Result<()> {
        let (r_min, r_max) = (self.params.min_range_m, self.params.max_range_m);
        let mut points = Vec::with_capacity(sweep.num_points());
        for sp in &sweep.lidars {
            let Some(lidar) = rig.lidar(sp.sensor) else {
                continue;
            };
            for p in &sp.points {
                let l = Point3::new(p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64);
                let r = l.coords.norm();
                if r >= r_min && r <= r_max {
                    let b = lidar.body_from_lidar * l;
                    points.push((b.coords, p, sp.sensor.0));
                }
            }
        }
        // the first point of each voxel, in input order
        let keys: Vec<[i64; 3]> = points
            .iter()
            .map(|(b, _, _)| voxel_key(b, self.params.voxel_m))
            .collect();
        let kept = first_per_voxel(&keys);
        let mut record = Vec::with_capacity(kept.len() * KEYPOINT_LEN);
        for (b, p, sensor) in kept.iter().filter_map(|&i| points.get(i)) {
            KeyPoint {
                xyz: [b.x as f32, b.y as f32, b.z as f32],
                intensity: p.intensity,
                t: p.t,
                sensor: *sensor,
            }
            .encode(&mut record);
        }
        self.clouds.push(&record)?;
        self.world_from_body.push(*world_from_body);
        Ok(())
    }

    /// Replaces keyframe poses (e.g. after pose-graph optimization), in keyframe order.
    pub fn set_poses(&mut self, poses: &[Pose]) {
        for (k, p) in self.world_from_body.iter_mut().zip(poses) {
            *k = *p;
        }
    }

    /// The world-frame map, one point per voxel: of all LiDARs (`sensor` `None`) or of one
    /// (`Some(SensorId.0)`, voxelized on its own). Reads the keyframe clouds back in order, a
    /// batch at a time; a batch is transformed on all threads, then its points claim voxels in
    /// keyframe order (first come, first kept), so the map does not depend on the thread count.
    /// The claims of one batch run beside the transform of the next.
    pub fn render(&self, sensor: Option<u8>) -> Result<MapCloud> {
        // Two batches are held at a time (the one claiming, the next one placed): 8 keyframes
        // each keep the peak at what one batch of 16 was (the 2 GB-bag memory bound).
        const BATCH: usize = 8;
        let mut seen = FxHashSet::default();
        let mut cloud = MapCloud::default();
        let batches: Vec<&[Pose]> = self.world_from_body.chunks(BATCH).collect();
        let place = |b: usize| {
            batches
                .get(b)
                .map(|poses| self.place_batch(b * BATCH, poses, sensor))
                .transpose()
        };
        let mut next = place(0)?;
        for b in 0..batches.len() {
            let Some(placed) = next.take() else { break };
            let claim = || {
                for (key, w, p) in placed.into_iter().flatten() {
                    if seen.insert(key) {
                        cloud.push(w, p.intensity, p.t, p.sensor);
                    }
                }
            };
            next = rayon::join(claim, || place(b + 1)).1?;
        }
        Ok(cloud)
    }

    /// The world-frame points (with voxel keys) of keyframes `first..first + poses.len()`.
    fn place_batch(
        &self,
        first: usize,
        poses: &[Pose],
        sensor: Option<u8>,
    ) -> Result<Vec<Vec<Placed>>> {
        let voxel_m = self.params.voxel_m;
        let mut records = Vec::with_capacity(poses.len());
        for k in 0..poses.len() {
            let mut buf = Vec::new();
            self.clouds.read_into(first + k, &mut buf)?;
            records.push(buf);
        }
        Ok(records
            .par_iter()
            .zip(poses.par_iter())
            .map(|(buf, world_from_body)| {
                let mut placed = Vec::with_capacity(buf.len() / KEYPOINT_LEN);
                placed.extend(
                    buf.chunks_exact(KEYPOINT_LEN)
                        .map(|rec| KeyPoint::decode(&mut codec::Reader::new(rec)))
                        .filter(|p| sensor.is_none_or(|s| s == p.sensor))
                        .map(|p| {
                            let b = Point3::new(p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64);
                            let w = world_from_body * b;
                            let w = [w.x, w.y, w.z];
                            (voxel_key(&w.into(), voxel_m), w, p)
                        }),
                );
                placed
            })
            .collect())
    }
}
