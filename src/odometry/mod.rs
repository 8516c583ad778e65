//! LiDAR odometry against a local map: [`local_map`] keeps recent keyframes' features in the
//! world frame and finds correspondences; [`scan_to_map`] solves one body pose per sweep
//! (paper eq. 10-12) from the IMU prediction; [`window`] is the tightly-coupled
//! LiDAR-inertial sliding window over keyframes (eq. 9) with its per-keyframe LiDAR factor in
//! [`lidar_factors`].
//!
//! Typical use per sweep (the pipeline owns keyframe selection):
//! ```ignore
//! let res = scan_to_map(&merged, &map, &imu_prediction, &params.scan_to_map);
//! if is_keyframe && !res.degenerate { map.insert(&res.world_from_body, &merged); }
//! ```

pub mod lidar_factors;
pub mod local_map;
pub mod scan_to_map;
pub mod window;

pub use lidar_factors::{Correspondence, KeyframeLidarFactor, find_correspondences};
pub use local_map::{EdgeMatch, LocalMap, LocalMapParams, PlaneMatch};
pub use scan_to_map::{RobustKernel, ScanToMapParams, ScanToMapResult, scan_to_map};
pub use window::{
    MatchMap, OdometryMode, OdometryParams, SlidingWindow, WindowParams, WindowReport,
};
