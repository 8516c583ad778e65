//! A 3-D kNN index for registration: the exact kd-tree of [`crate::spatial::knn`] plus the
//! points it was built from. Distances are squared; results are sorted by (distance, index),
//! so equal-distance ties never depend on the traversal.

use crate::error::{Error, Result};
use crate::spatial::{Neighbour, knn};
use nalgebra::Vector3;

/// One neighbour: index into the points the tree was built from, squared distance in m^2.
pub type Neighbor = Neighbour;

/// An immutable kd-tree over a point set.
pub struct KdTree {
    tree: knn::KdTree,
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
        Ok(Self {
            tree: knn::KdTree::new(&arr),
            points: points.to_vec(),
        })
    }

    /// The indexed points.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The nearest point, if any (the smallest index among equally near ones).
    pub fn nearest(&self, q: &Vector3<f64>) -> Option<Neighbor> {
        self.tree.nearest(&[q.x, q.y, q.z])
    }

    /// The `k` nearest points (fewer when the set is smaller), sorted by (distance, index).
    pub fn knn(&self, q: &Vector3<f64>, k: usize) -> Vec<Neighbor> {
        let mut out = Vec::with_capacity(k.min(self.points.len()));
        self.tree
            .nearest_within(&[q.x, q.y, q.z], k, f64::INFINITY, &mut out);
        out
    }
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
        assert_eq!(t.nearest(&Vector3::new(9.2, 0.1, 0.0)).unwrap().index, 90);
        assert!(KdTree::new(&[]).is_err());
    }
}
