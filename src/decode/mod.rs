//! ROS message payloads to sensor data: `sensor_msgs/PointCloud2`, Livox `CustomMsg`,
//! `sensor_msgs/Imu`, in ROS 2 CDR and ROS 1 serialization.
//!
//! Every decoded point carries its own absolute time; no later stage places a point in time by
//! a message stamp. Times here are still in the sensor's own clock: `sync` applies the rig's
//! per-sensor offsets.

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
