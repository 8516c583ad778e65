//! Reading a bag for calibration. [`super::estimate::calibrate_bag`] streams it twice:
//! [`read_metadata`] keeps the IMU and what choosing the scans needs of each LiDAR scan (its
//! [`ScanMeta`], not its points), [`read_selected`] then decodes only the chosen scans, so memory
//! does not grow with the length of the recording. [`read`] holds the whole bag (for
//! [`super::estimate::calibrate`] on short recordings and in tests).

use crate::bag::bag_err;
use crate::bag::roles::RoleOverrides;
use crate::bag::stream::{MsgKey, SensorMsg, SensorStream};
use crate::calib::Rig;
use crate::calib::estimate::ScanMeta;
use crate::decode::{ImuSample, LidarScan};
use crate::error::Result;
use crate::report::Reporter;
use std::collections::HashMap;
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

/// The first pass: every IMU sample, and every LiDAR scan as its place in the bag and its
/// [`ScanMeta`], in recording order (the order [`read`] gives the scans).
pub struct Metadata {
    pub imu: Vec<ImuSample>,
    pub scans: Vec<(MsgKey, ScanMeta)>,
}

/// Streams `stream` once, keeping the IMU and each scan's metadata; the points are dropped as
/// soon as the scan is decoded. Warnings go to `reporter`.
pub fn read_metadata(stream: &SensorStream, reporter: &mut Reporter) -> Result<Metadata> {
    let mut scans = Vec::new();
    let mut imu = Vec::new();
    for m in stream.iter_keyed(reporter, None) {
        match m? {
            (key, SensorMsg::Lidar(s)) => scans.push((key, ScanMeta::of(&s))),
            (_, SensorMsg::Imu(s)) => imu.push(s),
        }
    }
    Ok(Metadata { imu, scans })
}

/// The second pass: decodes only the scans `scans[i]` for `i` in `needed` (the other messages
/// are read but not decoded) and returns them by `i`. Each must decode to the metadata the
/// first pass saw, else the bag changed in between (an error naming the topic and message).
/// Warnings of this pass repeat the first pass's and are dropped.
pub fn read_selected(
    stream: &SensorStream,
    scans: &[(MsgKey, ScanMeta)],
    needed: &[usize],
) -> Result<HashMap<usize, LidarScan>> {
    let wanted: HashMap<MsgKey, usize> = needed
        .iter()
        .filter_map(|&i| Some((scans.get(i)?.0, i)))
        .collect();
    let keep = |k: MsgKey| wanted.contains_key(&k);
    let path = stream.source().path();
    let describe = |key: MsgKey| {
        let topic = stream
            .source()
            .topics()
            .get(key.topic)
            .map_or("?", |t| t.name.as_str());
        format!("topic {topic}, message {}", key.index)
    };
    let mut quiet = Reporter::new();
    let mut out = HashMap::with_capacity(wanted.len());
    for m in stream.iter_keyed(&mut quiet, Some(&keep)) {
        let (key, SensorMsg::Lidar(scan)) = m? else {
            continue;
        };
        let Some(&i) = wanted.get(&key) else {
            continue;
        };
        if scans.get(i).map(|s| s.1) != Some(ScanMeta::of(&scan)) {
            return Err(bag_err(
                path,
                format!(
                    "{}: the scan differs from the first read (was the bag changed during calibration?)",
                    describe(key)
                ),
            ));
        }
        out.insert(i, scan);
    }
    if let Some((key, meta)) = needed
        .iter()
        .filter(|i| !out.contains_key(i))
        .find_map(|&i| scans.get(i))
    {
        return Err(bag_err(
            path,
            format!(
                "{} (first point at {}): decoded on the first read but not on the second (was the bag changed during calibration?)",
                describe(*key),
                meta.sort_key
            ),
        ));
    }
    Ok(out)
}
