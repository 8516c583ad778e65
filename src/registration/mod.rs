//! Point-cloud registration shared by calibration, odometry and loop closure.
//!
//! - [`voxel`]: deterministic voxel downsampling (centroid per voxel, sorted by voxel key);
//! - [`kdtree`]: a kNN index (`spatial::knn`) with ties broken by index;
//! - [`covariance`]: per-point covariances from k neighbours with GICP plane regularization;
//! - [`gicp`]: Generalized-ICP (Segal et al. 2009) by Levenberg-Marquardt on SE(3), coarse to fine;
//! - [`point_to_plane`]: plain point-to-plane ICP on the same optimizer.
//!
//! Every reduction over points runs in fixed-size chunks whose partial sums are folded in chunk
//! order, so results are byte-identical whatever the rayon thread count.

pub mod covariance;
pub mod gicp;
pub mod kdtree;
pub mod point_to_plane;
pub mod se3;
pub mod solver;
pub mod voxel;

pub use gicp::{GicpParams, RegistrationResult, RobustKernel, Stage};
