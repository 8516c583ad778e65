//! A 3-D kNN / radius index: `kiddo::ImmutableKdTree<f64, 3>` plus the points it was built from.
//!
//! Distances are squared (kiddo's `SquaredEuclidean`). Results are sorted by (distance, index),
//! so equal-distance ties never depend on kiddo's traversal order.

use crate::error::{Error, Result};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use std::num::NonZero;

/// One neighbour: index into the points the tree was built from, squared distance in m^2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbor {
    pub index: usize,
    pub dist2: f64,
}

/// An immutable kd-tree over a point set.
pub struct KdTree {
    tree: ImmutableKdTree<f64, 3>,
    points: Vec<Vector3<f64>>,
}

impl KdTree {
    /// Builds the index. Errors when `points` is empty or has more than `u32::MAX` points.
    pub fn new(points: &[Vector3<f64>]) -> Result<Self> {
        if points.is_empty() || u32::try_from(points.len()).is_err() {
            return Err(Error::Input(format!(
                "cannot build a kd-tree over {} points",
                points.len()
            )));
        }
        let arr: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&arr)
            .map_err(|e| Error::Input(format!("kd-tree construction failed: {e:?}")))?;
        Ok(Self {
            tree,
            points: points.to_vec(),
        })
    }

    /// The indexed points.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The nearest point, if any.
    pub fn nearest(&self, q: &Vector3<f64>) -> Option<Neighbor> {
        let r = self
            .tree
            .query(&[q.x, q.y, q.z])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let index = r.item as usize;
        (index < self.points.len()).then_some(Neighbor {
            index,
            dist2: r.distance,
        })
    }

    /// The `k` nearest points (fewer when the set is smaller), sorted by (distance, index).
    pub fn knn(&self, q: &Vector3<f64>, k: usize) -> Vec<Neighbor> {
        let Some(k) = NonZero::new(k) else {
            return Vec::new();
        };
        let r = self
            .tree
            .query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute();
        sorted(r.into_iter().map(|n| (n.item, n.distance)))
    }

    /// All points within `radius_m` (inclusive), sorted by (distance, index).
    pub fn radius(&self, q: &Vector3<f64>, radius_m: f64) -> Vec<Neighbor> {
        let r = self
            .tree
            .query(&[q.x, q.y, q.z])
            .within::<SquaredEuclidean<f64>>(radius_m * radius_m)
            .execute();
        sorted(r.into_iter().map(|n| (n.item, n.distance)))
    }

    /// All points within `radius_m` (inclusive) in kiddo's traversal order: deterministic for a
    /// given tree and query, but not sorted. For sums over a neighbourhood, where the order
    /// only matters to rounding (sorting was a third of the map-quality measure's time).
    pub fn radius_unsorted(&self, q: &Vector3<f64>, radius_m: f64) -> Vec<Neighbor> {
        let r = self
            .tree
            .query(&[q.x, q.y, q.z])
            .within::<SquaredEuclidean<f64>>(radius_m * radius_m)
            .unsorted()
            .execute();
        neighbors(r.into_iter().map(|n| (n.item, n.distance)))
    }
}

fn neighbors(it: impl Iterator<Item = (u32, f64)>) -> Vec<Neighbor> {
    it.map(|(i, d)| Neighbor {
        index: i as usize,
        dist2: d,
    })
    .collect()
}

fn sorted(it: impl Iterator<Item = (u32, f64)>) -> Vec<Neighbor> {
    let mut v = neighbors(it);
    let order =
        |a: &Neighbor, b: &Neighbor| a.dist2.total_cmp(&b.dist2).then(a.index.cmp(&b.index));
    // kiddo's kNN results come nearest first already; sort only when a tie (or a radius
    // query's unordered result) needs it.
    if !v.is_sorted_by(|a, b| order(a, b).is_le()) {
        v.sort_by(order);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knn_matches_brute_force_with_index_ties() {
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                pts.push(Vector3::new(f64::from(i), f64::from(j), 0.0));
            }
        }
        let t = KdTree::new(&pts).unwrap();
        let q = Vector3::new(4.5, 4.5, 0.0);
        let n = t.knn(&q, 4);
        let idx: Vec<usize> = n.iter().map(|x| x.index).collect();
        assert_eq!(idx, vec![44, 45, 54, 55]);
        assert!((n[0].dist2 - 0.5).abs() < 1e-12);
        assert_eq!(t.radius(&Vector3::new(0.0, 0.0, 0.0), 1.0).len(), 3);
        assert_eq!(t.nearest(&Vector3::new(9.2, 0.1, 0.0)).unwrap().index, 90);
        assert!(KdTree::new(&[]).is_err());
    }
}
