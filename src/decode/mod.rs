//! ROS message payloads to sensor data: `sensor_msgs/PointCloud2`, Livox `CustomMsg`,
//! `sensor_msgs/Imu`, in ROS 2 CDR and ROS 1 serialization.
//!
//! Every decoded point carries its own absolute time; no later stage places a point in time by
//! a message stamp. Times here are still in the sensor's own clock: `sync` applies the rig's
//! per-sensor offsets.

pub mod imu;
pub mod livox;
pub mod pointcloud2;
pub mod wire;

pub use imu::detect_accel_unit;
pub use pointcloud2::{DecodedScan, TimeSource};
pub use wire::{DecodeError, DecodeResult, Flavour, WireReader};

use crate::calib::SensorId;
use crate::time::Stamp;
use nalgebra::Vector3;

/// One LiDAR return in the sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarPoint {
    /// Position in the LiDAR frame, metres.
    pub xyz: [f32; 3],
    /// Intensity or reflectivity as recorded (0-255 for Velodyne and Livox).
    pub intensity: f32,
    /// Absolute time of this return, sensor clock.
    pub t: Stamp,
    /// Ring (spinning) or line (solid-state) index.
    pub ring: u16,
}

impl LidarPoint {
    /// The position in the LiDAR frame in double precision (m), as every stage computes with it.
    pub fn position(&self) -> Vector3<f64> {
        Vector3::from(self.xyz.map(f64::from))
    }
}

/// All points of one LiDAR message.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarScan {
    pub sensor: SensorId,
    /// Header stamp of the message, sensor clock (kept for diagnostics only).
    pub header_stamp: Stamp,
    pub points: Vec<LidarPoint>,
}

/// One IMU sample as recorded (acceleration still in the recorded unit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Header stamp, IMU clock.
    pub t: Stamp,
    /// Angular velocity, rad/s.
    pub gyro_rad_s: Vector3<f64>,
    /// Linear acceleration in the unit the sensor publishes (see `calib::AccelUnit`).
    pub accel_raw: Vector3<f64>,
}

/// Message serialization of a topic.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// ROS 2 CDR (MCAP `cdr`, rosbag2 `cdr`).
    Cdr,
    /// ROS 1 serialization (ROS 1 bags, MCAP `ros1`).
    Ros1,
    /// Anything else (e.g. `json`, `protobuf` in MCAP); listed but never decoded.
    Other(String),
}

impl Encoding {
    /// From an MCAP channel `message_encoding` or a rosbag2 `serialization_format`. An empty
    /// string is CDR: some rosbag2 writers (the nebula VLS-128 bag) leave it empty.
    pub fn from_name(name: &str) -> Encoding {
        match name {
            "cdr" | "" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            other => Encoding::Other(other.to_string()),
        }
    }

    pub fn name(&self) -> &str {
        match self {
            Encoding::Cdr => "cdr",
            Encoding::Ros1 => "ros1",
            Encoding::Other(s) => s,
        }
    }

    /// A reader over a payload of this encoding.
    pub fn reader<'a>(&self, data: &'a [u8]) -> DecodeResult<WireReader<'a>> {
        match self {
            Encoding::Cdr => WireReader::cdr(data),
            Encoding::Ros1 => Ok(WireReader::ros1(data)),
            Encoding::Other(s) => Err(DecodeError::msg(format!(
                "message encoding {s:?} is not supported (only cdr and ros1)"
            ))),
        }
    }
}

/// The message types mmslam decodes, from a ROS 1 (`pkg/Type`) or ROS 2 (`pkg/msg/Type`) name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MsgKind {
    PointCloud2,
    LivoxCustom,
    Imu,
}

impl MsgKind {
    pub fn from_type_name(type_name: &str) -> Option<MsgKind> {
        match type_name {
            "sensor_msgs/PointCloud2" | "sensor_msgs/msg/PointCloud2" => Some(MsgKind::PointCloud2),
            "livox_ros_driver/CustomMsg"
            | "livox_ros_driver/msg/CustomMsg"
            | "livox_ros_driver2/CustomMsg"
            | "livox_ros_driver2/msg/CustomMsg" => Some(MsgKind::LivoxCustom),
            "sensor_msgs/Imu" | "sensor_msgs/msg/Imu" => Some(MsgKind::Imu),
            _ => None,
        }
    }
}

/// Decode a LiDAR message (PointCloud2 or Livox CustomMsg) into a scan of `sensor`.
pub fn decode_lidar(
    data: &[u8],
    type_name: &str,
    encoding: &Encoding,
    sensor: SensorId,
) -> DecodeResult<DecodedScan> {
    let r = encoding.reader(data)?;
    match MsgKind::from_type_name(type_name) {
        Some(MsgKind::PointCloud2) => pointcloud2::decode(r, sensor),
        Some(MsgKind::LivoxCustom) => livox::decode(r, sensor),
        _ => Err(DecodeError::msg(format!(
            "type {type_name:?} is not a LiDAR message mmslam decodes"
        ))),
    }
}

/// Decode a `sensor_msgs/Imu` message.
pub fn decode_imu(data: &[u8], type_name: &str, encoding: &Encoding) -> DecodeResult<ImuSample> {
    if MsgKind::from_type_name(type_name) != Some(MsgKind::Imu) {
        return Err(DecodeError::msg(format!(
            "type {type_name:?} is not sensor_msgs/Imu"
        )));
    }
    imu::decode(encoding.reader(data)?)
}
