//! The rig: which sensors exist, where they are (`body_from_<sensor>`), their clock offsets and
//! the IMU's units and noise. Facts about hardware live here (`rig.toml`), never in code.
//!
//! [`estimate::calibrate_bag`] (streaming a bag) and [`estimate::calibrate`] (scans in memory)
//! estimate the LiDAR extrinsics and clock offsets from a recording.

pub mod estimate;
pub mod extrinsic;
pub mod recording;
pub mod rig;
pub mod stationary;
pub mod time_offset;

pub use rig::{AccelUnit, ImuCalib, ImuNoise, LidarCalib, LidarKind, Rig, SensorId};
