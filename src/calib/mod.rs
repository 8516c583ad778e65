//! The rig: which sensors exist, where they are (`body_from_<sensor>`), their clock offsets and
//! the IMU's units and noise. Facts about hardware live here (`rig.toml`), never in code.

pub mod rig;

pub use rig::{AccelUnit, ImuCalib, ImuNoise, LidarCalib, LidarKind, Rig, SensorId};
