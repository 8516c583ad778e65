//! The keyframe pose graph: one pose node per keyframe, odometry edges between consecutive
//! keyframes and verified loop edges (LiLi-OM's graph, anchors 3.B.5, restricted to keyframes).
//!
//! Every node keeps two poses: the odometry pose (the frame the front end keeps working in, never
//! changed) and the graph estimate. A new keyframe's estimate chains its odometry increment onto
//! the previous keyframe's estimate, so corrections made by earlier loops carry forward.

use crate::geom::Pose;
use crate::time::Stamp;
use nalgebra::Matrix6;

/// One keyframe node.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub stamp: Stamp,
    /// The odometry's `world_from_body` when the keyframe was made.
    pub odometry: Pose,
    /// The current graph estimate of `world_from_body`.
    pub estimate: Pose,
    /// Trajectory length from the first keyframe (odometry, metres).
    pub travel_m: f64,
}

/// A relative-pose constraint `from_from_to` between two nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    pub from_from_to: Pose,
    /// Square-root information, 6x6, tangent order `[rotation, translation]`.
    pub sqrt_info: Matrix6<f64>,
}

/// Nodes, odometry edges (node k-1 -> k) and loop edges.
#[derive(Clone, Debug, Default)]
pub struct PoseGraph {
    pub nodes: Vec<Node>,
    pub odometry_edges: Vec<Edge>,
    pub loop_edges: Vec<Edge>,
}

impl PoseGraph {
    /// Appends a keyframe; its estimate chains the odometry increment onto the last estimate.
    /// Returns the node index and, from the second node on, the odometry increment.
    pub fn add_node(&mut self, stamp: Stamp, odometry: &Pose) -> (usize, Option<Pose>) {
        let (estimate, travel_m, increment) = match self.nodes.last() {
            None => (*odometry, 0.0, None),
            Some(prev) => {
                let inc = prev.odometry.inverse() * odometry;
                let travel = prev.travel_m + inc.translation.vector.norm();
                (prev.estimate * inc, travel, Some(inc))
            }
        };
        self.nodes.push(Node {
            stamp,
            odometry: *odometry,
            estimate,
            travel_m,
        });
        (self.nodes.len() - 1, increment)
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The graph estimates in node order.
    pub fn estimates(&self) -> Vec<Pose> {
        self.nodes.iter().map(|n| n.estimate).collect()
    }

    /// Replaces the estimates (node order; extra or missing entries are ignored).
    pub fn set_estimates(&mut self, poses: &[Pose]) {
        for (n, p) in self.nodes.iter_mut().zip(poses) {
            n.estimate = *p;
        }
    }
}

/// Diagonal square-root information from rotation (rad) and translation (m) standard deviations.
pub fn diagonal_sqrt_info(sigma_rot_rad: f64, sigma_trans_m: f64) -> Matrix6<f64> {
    let r = 1.0 / sigma_rot_rad.max(1e-12);
    let t = 1.0 / sigma_trans_m.max(1e-12);
    Matrix6::from_diagonal(&nalgebra::Vector6::new(r, r, r, t, t, t))
}
