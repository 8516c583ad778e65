//! # mmslam
//!
//! Multi-modal multi-LiDAR-inertial odometry and mapping from recorded bags.
//!
//! Data flow (each stage's output type lives in the module that produces it):
//!
//! ```text
//! bag::RawMessage -> decode::{LidarScan, ImuSample} -> sync::Sweep -> deskew -> features::FeatureSet
//!   -> merge::MergedFrame -> odometry::OdomEstimate -> keyframe -> graph::PoseGraph -> output
//! ```
//!
//! Conventions (see `docs/CONVENTIONS.md`):
//! - the body frame is the IMU frame; transforms are named `a_from_b` (`world_from_body`
//!   maps body coordinates into world coordinates);
//! - times are [`time::Stamp`] (i64 nanoseconds in the IMU clock) in every interface;
//! - units are SI and carried in names where ambiguous (`max_range_m`, `time_offset_s`).

pub mod bag;
pub mod calib;
pub mod config;
pub mod decode;
pub mod deskew;
pub mod error;
pub mod eval;
pub mod features;
pub mod geom;
pub mod graph;
pub mod imu;
pub mod io;
pub mod keyframe;
pub mod merge;
pub mod odometry;
pub mod output;
pub mod pipeline;
pub mod registration;
pub mod report;
pub mod solver;
pub mod spatial;
pub mod sync;
pub mod time;

pub use error::{Error, Result};
