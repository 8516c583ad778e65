//! Deterministic voxel downsampling: one centroid per occupied voxel, output sorted by voxel key.
//!
//! Points are summed in input order, so the centroids do not depend on hash-map iteration order;
//! the output order is the lexicographic order of the integer voxel keys.

use nalgebra::Vector3;
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// Parameters of [`downsample`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoxelParams {
    /// Edge length of a cubic voxel, metres.
    pub voxel_size_m: f64,
}

impl Default for VoxelParams {
    fn default() -> Self {
        Self { voxel_size_m: 0.25 }
    }
}

/// Running sum and count of the points in one voxel.
type Cell = (Vector3<f64>, u32);

/// Integer key of the voxel containing `p`, or `None` when outside the i32 range (or non-finite).
pub fn voxel_key(p: &Vector3<f64>, inv_size: f64) -> Option<[i32; 3]> {
    let f = |x: f64| {
        let v = x * inv_size;
        let k = crate::spatial::floor_i64(v);
        (v.is_finite() && k >= i64::from(i32::MIN) && k <= i64::from(i32::MAX)).then_some(k as i32)
    };
    Some([f(p.x)?, f(p.y)?, f(p.z)?])
}

/// Centroid per voxel of `voxel_size_m`, sorted by voxel key. A non-positive size returns the
/// finite input points unchanged.
pub fn downsample(points: &[Vector3<f64>], voxel_size_m: f64) -> Vec<Vector3<f64>> {
    if voxel_size_m <= 0.0 || !voxel_size_m.is_finite() {
        return points
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .copied()
            .collect();
    }
    let inv = 1.0 / voxel_size_m;
    // sized up front: `unzip` of a `filter_map` grows both vectors step by step
    let mut keys: Vec<[i64; 3]> = Vec::with_capacity(points.len());
    let mut kept: Vec<Vector3<f64>> = Vec::with_capacity(points.len());
    for p in points {
        if let Some(k) = voxel_key(p, inv) {
            keys.push(k.map(i64::from));
            kept.push(*p);
        }
    }
    match crate::spatial::VoxelOrder::new(&keys) {
        // members of a voxel come out in input order: the same sums as the hash map's
        Some(order) => order
            .cells()
            .map(|cell| {
                let mut sum = Vector3::zeros();
                for v in cell {
                    if let Some(p) = kept.get(order.index(*v)) {
                        sum += p;
                    }
                }
                sum / cell.len().max(1) as f64
            })
            .collect(),
        None => centroids_hashed(&keys, &kept),
    }
}

/// The centroids of `points` (voxel `keys` alongside) through a hash map of voxel cells, for
/// keys [`crate::spatial::VoxelOrder`] cannot pack.
fn centroids_hashed(keys: &[[i64; 3]], points: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let mut map: FxHashMap<[i64; 3], Cell> = FxHashMap::default();
    for (k, p) in keys.iter().zip(points) {
        let e = map.entry(*k).or_insert((Vector3::zeros(), 0));
        e.0 += p;
        e.1 += 1;
    }
    let mut cells: Vec<([i64; 3], Cell)> = map.into_iter().collect();
    cells.sort_unstable_by_key(|(k, _)| *k);
    cells
        .into_iter()
        .map(|(_, (s, n))| s / f64::from(n))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_sorted_and_order_independent() {
        let pts = vec![
            Vector3::new(0.1, 0.1, 0.1),
            Vector3::new(0.3, 0.1, 0.1),
            Vector3::new(1.2, 0.0, 0.0),
            Vector3::new(-0.2, 0.0, 0.0),
            Vector3::new(f64::NAN, 0.0, 0.0),
        ];
        let d = downsample(&pts, 0.5);
        assert_eq!(d.len(), 3);
        assert!((d[0].x + 0.2).abs() < 1e-12);
        assert!((d[1].x - 0.2).abs() < 1e-12);
        assert!((d[2].x - 1.2).abs() < 1e-12);
        let mut rev = pts.clone();
        rev.reverse();
        let d2 = downsample(&rev, 0.5);
        assert_eq!(d.len(), d2.len());
        for (a, b) in d.iter().zip(&d2) {
            assert!((a - b).norm() < 1e-15);
        }
    }

    /// The sorted grouping gives bit-identical centroids, in the same order, as the hash map.
    #[test]
    fn sorted_centroids_equal_hashed_ones() {
        let mut u = crate::spatial::uniform(0x9e37_79b9_7f4a_7c15);
        let pts: Vec<Vector3<f64>> = (0..30_000)
            .map(|_| Vector3::new(30.0 * u(), 20.0 * u(), 4.0 * u()))
            .collect();
        let inv = 1.0 / 0.25;
        let (keys, kept): (Vec<[i64; 3]>, Vec<Vector3<f64>>) = pts
            .iter()
            .filter_map(|p| voxel_key(p, inv).map(|k| (k.map(i64::from), *p)))
            .unzip();
        let want = centroids_hashed(&keys, &kept);
        let got = downsample(&pts, 0.25);
        assert!(want.len() > 10_000);
        assert_eq!(got, want);
    }
}
