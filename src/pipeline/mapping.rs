//! The global map: each keyframe keeps its deskewed points (all LiDARs, body frame, thinned on a
//! voxel grid) so the map can be re-rendered from optimized keyframe poses (after loop closure).
//! Rendering transforms every keyframe cloud into the world and keeps one point per map voxel
//! (the first in keyframe order), so the output is deterministic.
//!
//! The keyframe clouds grow with the recording, so they are not kept in RAM: each is appended to
//! an anonymous temporary file ([`SpillFile`]) and read back, one keyframe at a time and in
//! keyframe order, while rendering. Memory is then the keyframe poses plus the map being
//! rendered (points and a bit per claimed voxel), not the recording's points.

use crate::error::Result;
use crate::geom::Pose;
use crate::io::spill::{SpillFile, codec};
use crate::output::MapCloud;
use crate::spatial::{first_per_voxel, voxel_key};
use crate::sync::BodyPoint;
use crate::time::Stamp;
use nalgebra::Point3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;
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

/// The map voxels claimed so far: a bit per voxel, in blocks of 16 x 16 x 16 voxels looked up by
/// block (successive points of a keyframe mostly fall in the block of the point before, and a
/// surface map fills few blocks, so the bits stay in cache where a set of voxel keys would
/// not). The blocks are split into shards so that a batch's points claim on all threads: a
/// block lives in one shard, and each shard takes the batch's points in order, so "first come,
/// first kept" holds whatever the number of shards.
struct VoxelClaims {
    shards: Vec<ClaimShard>,
}

/// Voxels per block edge, as a shift.
const BLOCK_SHIFT: u32 = 4;

/// Entries of a shard's cache of recently used blocks (a power of two).
const RECENT_BLOCKS: usize = 256;

struct ClaimShard {
    /// Block key -> index into `bits`.
    blocks: FxHashMap<[i64; 3], usize>,
    bits: Vec<[u64; 64]>,
    /// Direct-mapped cache of `blocks`: successive points of a keyframe jump between rings,
    /// so between a few blocks rather than staying in one.
    recent: Vec<([i64; 3], usize)>,
}

impl Default for ClaimShard {
    fn default() -> Self {
        ClaimShard {
            blocks: FxHashMap::default(),
            bits: Vec::new(),
            // no block has this key: block keys are voxel keys shifted right
            recent: vec![([i64::MAX; 3], 0); RECENT_BLOCKS],
        }
    }
}

impl ClaimShard {
    /// Claims voxel `key` of block `block`; true when it was free.
    fn claim(&mut self, block: [i64; 3], key: &[i64; 3]) -> bool {
        let slot = (block[0].wrapping_mul(73_856_093)
            ^ block[1].wrapping_mul(19_349_663)
            ^ block[2].wrapping_mul(83_492_791)) as usize
            & (RECENT_BLOCKS - 1);
        let at = match self.recent.get(slot) {
            Some(&(b, at)) if b == block => at,
            _ => {
                let next = self.bits.len();
                let at = *self.blocks.entry(block).or_insert(next);
                if at == next {
                    self.bits.push([0; 64]);
                }
                if let Some(r) = self.recent.get_mut(slot) {
                    *r = (block, at);
                }
                at
            }
        };
        let mask = (1 << BLOCK_SHIFT) - 1;
        let [x, y, z] = key.map(|v| (v & mask) as usize);
        let bit = x | y << BLOCK_SHIFT | z << (2 * BLOCK_SHIFT);
        let Some(word) = self.bits.get_mut(at).and_then(|w| w.get_mut(bit >> 6)) else {
            return false;
        };
        let fresh = *word & (1 << (bit & 63)) == 0;
        *word |= 1 << (bit & 63);
        fresh
    }
}

impl VoxelClaims {
    fn new(shards: usize) -> VoxelClaims {
        VoxelClaims {
            shards: (0..shards.max(1).next_power_of_two())
                .map(|_| ClaimShard::default())
                .collect(),
        }
    }

    /// Claims the voxels of `placed` (keyframes in order, points in order); true for each point
    /// that is the first of its voxel.
    fn claim(&mut self, placed: &[Vec<Placed>]) -> Vec<bool> {
        // a power of two
        let shard_mask = self.shards.len() as i64 - 1;
        let firsts: Vec<Vec<usize>> = self
            .shards
            .par_iter_mut()
            .enumerate()
            .map(|(s, shard)| {
                let mut firsts = Vec::new();
                for (i, (k, _, _)) in placed.iter().flatten().enumerate() {
                    let block = k.map(|v| v >> BLOCK_SHIFT);
                    let owner = block[0].wrapping_add(block[1]).wrapping_add(block[2]) & shard_mask;
                    if owner as usize == s && shard.claim(block, k) {
                        firsts.push(i);
                    }
                }
                firsts
            })
            .collect();
        let mut kept = vec![false; placed.iter().map(Vec::len).sum()];
        for i in firsts.into_iter().flatten() {
            if let Some(k) = kept.get_mut(i) {
                *k = true;
            }
        }
        kept
    }
}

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

    /// Adds a keyframe from its deskewed sweep's points in the body frame
    /// ([`crate::sync::Sweep::body_points`]; the sweep's points were in each LiDAR's frame at
    /// the sweep end). Fails only when the temporary file cannot be written.
    pub fn add_keyframe(&mut self, points: &[BodyPoint<'_>], world_from_body: &Pose) -> Result<()> {
        let (r_min, r_max) = (self.params.min_range_m, self.params.max_range_m);
        let points: Vec<&BodyPoint<'_>> = points
            .iter()
            .filter(|p| p.range_m >= r_min && p.range_m <= r_max)
            .collect();
        // the first point of each voxel, in input order
        let keys: Vec<[i64; 3]> = points
            .iter()
            .map(|p| voxel_key(&p.body, self.params.voxel_m))
            .collect();
        let kept = first_per_voxel(&keys);
        let mut record = Vec::with_capacity(kept.len() * KEYPOINT_LEN);
        for p in kept.iter().filter_map(|&i| points.get(i)) {
            KeyPoint {
                xyz: [p.body.x as f32, p.body.y as f32, p.body.z as f32],
                intensity: p.point.intensity,
                t: p.point.t,
                sensor: p.sensor.0,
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
    /// The claims of one batch run beside the transform of the next; the two batches' buffers
    /// are reused from batch to batch.
    pub fn render(&self, sensor: Option<u8>) -> Result<MapCloud> {
        // Two batches are held at a time (the one claiming, the next one placed): 8 keyframes
        // each keep the peak at what one batch of 16 was (the 2 GB-bag memory bound).
        const BATCH: usize = 8;
        // Half the threads claim, the others place the next batch.
        let mut claims = VoxelClaims::new(rayon::current_num_threads() / 2);
        let mut cloud = MapCloud::default();
        let batches: Vec<&[Pose]> = self.world_from_body.chunks(BATCH).collect();
        let place = |b: usize, out: &mut Batch| match batches.get(b) {
            Some(poses) => self.place_batch(b * BATCH, poses, sensor, out),
            None => Ok(()),
        };
        let (mut this, mut next) = (Batch::default(), Batch::default());
        place(0, &mut this)?;
        for b in 0..batches.len() {
            let claim = || {
                let kept = claims.claim(&this.placed);
                let placed = this.placed.iter().flatten();
                for ((_, w, p), kept) in placed.zip(kept) {
                    if kept {
                        cloud.push(*w, p.intensity, p.t, p.sensor);
                    }
                }
            };
            rayon::join(claim, || place(b + 1, &mut next)).1?;
            std::mem::swap(&mut this, &mut next);
        }
        Ok(cloud)
    }

    /// Places keyframes `first..first + poses.len()` in the world (points with voxel keys)
    /// into `out`, reusing its buffers.
    fn place_batch(
        &self,
        first: usize,
        poses: &[Pose],
        sensor: Option<u8>,
        out: &mut Batch,
    ) -> Result<()> {
        let voxel_m = self.params.voxel_m;
        out.records.resize_with(poses.len(), Vec::new);
        out.placed.resize_with(poses.len(), Vec::new);
        for (k, buf) in out.records.iter_mut().enumerate() {
            self.clouds.read_into(first + k, buf)?;
        }
        out.records
            .par_iter()
            .zip(out.placed.par_iter_mut())
            .zip(poses.par_iter())
            .for_each(|((buf, placed), world_from_body)| {
                placed.clear();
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
            });
        Ok(())
    }
}

/// One batch of keyframes being rendered: their spilled records and their placed points.
#[derive(Default)]
struct Batch {
    records: Vec<Vec<u8>>,
    placed: Vec<Vec<Placed>>,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// Points in keyframes, with voxel keys clustered (as a map's are), negative, and at the
    /// ends of the `i64` range.
    fn batches() -> Vec<Vec<Vec<Placed>>> {
        // uniform integers below `n`
        let mut u = crate::spatial::uniform(0x2545_f491_4f6c_dd1d);
        let mut next = move |n: u64| ((u() + 0.5) * n as f64) as u64;
        let point = KeyPoint {
            xyz: [0.0; 3],
            intensity: 0.0,
            t: Stamp(0),
            sensor: 0,
        };
        (0..5)
            .map(|_| {
                (0..6)
                    .map(|_| {
                        let centre = next(40) as i64 - 20;
                        (0..500)
                            .map(|_| {
                                let mut k = [0i64; 3].map(|_| centre + next(8) as i64 - 4);
                                match next(50) {
                                    0 => k[0] = i64::MIN + next(3) as i64,
                                    1 => k[2] = i64::MAX - next(3) as i64,
                                    _ => {}
                                }
                                (k, [0.0; 3], point)
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn claims_keep_the_first_point_of_each_voxel_in_order_for_any_shard_count() {
        let batches = batches();
        let mut seen = std::collections::HashSet::new();
        let expected: Vec<bool> = batches
            .iter()
            .flatten()
            .flatten()
            .map(|(k, _, _)| seen.insert(*k))
            .collect();
        let firsts = expected.iter().filter(|&&f| f).count();
        assert!(firsts > 1000 && firsts < expected.len() - 1000, "{firsts}");
        for shards in [1, 2, 3, 8] {
            let mut claims = VoxelClaims::new(shards);
            let kept: Vec<bool> = batches.iter().flat_map(|b| claims.claim(b)).collect();
            assert_eq!(kept, expected, "{shards} shards");
        }
    }
}
