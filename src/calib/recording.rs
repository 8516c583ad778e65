//! Reads a whole bag into memory for calibration (a calibration recording is short: the still
//! segment plus some motion).

use crate::bag::roles::RoleOverrides;
use crate::bag::stream::{SensorMsg, SensorStream};
use crate::calib::Rig;
use crate::decode::{ImuSample, LidarScan};
use crate::error::Result;
use crate::report::Reporter;
use std::path::Path;

/// The decoded sensor data of a bag and the rig its topics were resolved against.
pub struct Recording {
    pub rig: Rig,
    pub scans: Vec<LidarScan>,
    pub imu: Vec<ImuSample>,
}

/// Opens `path`, resolves topics against `rig` (or detects them into a fallback rig with
/// identity extrinsics) and decodes every LiDAR and IMU message.
pub fn read(path: &Path, rig: Option<&Rig>, reporter: &mut Reporter) -> Result<Recording> {
    let stream = SensorStream::open(path, rig, &RoleOverrides::default(), reporter)?;
    let rig = stream.rig().clone();
    let mut scans = Vec::new();
    let mut imu = Vec::new();
    for m in stream.iter(reporter) {
        match m? {
            SensorMsg::Lidar(s) => scans.push(s),
            SensorMsg::Imu(s) => imu.push(s),
        }
    }
    Ok(Recording { rig, scans, imu })
}
