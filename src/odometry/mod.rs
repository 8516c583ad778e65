//! LiDAR odometry against a local map: [`local_map`] keeps recent keyframes' features in the
//! world frame and finds correspondences; [`scan_to_map`] solves one body pose per sweep
//! (paper eq. 10-12) from the IMU prediction.
//!
//! Typical use per sweep (the pipeline owns keyframe selection):
//! ```ignore
//! let res = scan_to_map(&merged, &map, &imu_prediction, &params.scan_to_map);
//! if is_keyframe && !res.degenerate { map.insert(&res.world_from_body, &merged); }
//! ```

pub mod local_map;
pub mod scan_to_map;

pub use local_map::{EdgeMatch, LocalMap, LocalMapParams, PlaneMatch};
pub use scan_to_map::{RobustKernel, ScanToMapParams, ScanToMapResult, scan_to_map};
