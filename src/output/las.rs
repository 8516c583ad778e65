//! LAS 1.4 / LAZ writer (point data format 6) through the `las` crate; the file extension
//! chooses compression (`.laz` → LAZ). Reruns are byte-identical: the header date is fixed
//! ([`CREATION_YEAR`], day 1), the GUID is zero, and scale/offset depend only on the data.
//!
//! Fields:
//! - x, y, z: millimetre scale ([`SCALE_M`]) around an offset that is the centre of the
//!   bounding box rounded to whole metres (so ±2147 km around it fit in i32);
//! - intensity: the f32 intensity rounded and clamped to 0..=65535 (Velodyne/Livox report 0..255);
//! - gps_time: **seconds of the recording clock** (`Stamp::as_secs_f64`, for ROS recordings
//!   Unix time), not GPS time: LAS has no Unix-time flag, so the global encoding keeps the
//!   default "GPS week time" bit, and `system_identifier` says `gps_time = recording clock s`;
//! - point_source_id and user_data: the sensor id; return 1 of 1, classification 0.

use super::{MapCloud, atomic};
use crate::{Error, Result};
use las::point::Format;
use las::{Builder, Point, PointDataBuilder, Transform, Vector, Version, Writer};
use std::io::BufWriter;
use std::path::Path;

/// Coordinate resolution, metres.
pub const SCALE_M: f64 = 0.001;
/// Points handed to the LAZ compressor at a time: 8 of its 50 000-point chunks.
const SLAB_POINTS: usize = 400_000;

/// The fixed creation year written to every header.
pub const CREATION_YEAR: u16 = 2024;

fn las_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Centre of the bounding box per axis, rounded to metres (0 for an empty cloud).
fn offsets(cloud: &MapCloud) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &cloud.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    std::array::from_fn(|k| {
        let c = ((lo[k] + hi[k]) / 2.0).round();
        if c.is_finite() { c } else { 0.0 }
    })
}

fn header(path: &Path, cloud: &MapCloud, compressed: bool) -> Result<las::Header> {
    let raw = las::raw::Header {
        file_creation_year: CREATION_YEAR,
        file_creation_day_of_year: 1,
        ..Default::default()
    };
    let mut b = Builder::new(raw).map_err(|e| las_error(path, e))?;
    b.version = Version::new(1, 4);
    let mut format = Format::new(6).map_err(|e| las_error(path, e))?;
    format.is_compressed = compressed;
    b.point_format = format;
    let [ox, oy, oz] = offsets(cloud);
    let t = |offset| Transform {
        scale: SCALE_M,
        offset,
    };
    b.transforms = Vector {
        x: t(ox),
        y: t(oy),
        z: t(oz),
    };
    b.generating_software = "mmslam".to_string();
    b.system_identifier = "gps_time = recording clock s".to_string();
    b.into_header().map_err(|e| las_error(path, e))
}

/// The LAS point for one map point.
fn point(p: [f64; 3], intensity: f32, time_s: f64, sensor: u8) -> Point {
    Point {
        x: p[0],
        y: p[1],
        z: p[2],
        intensity: intensity.round().clamp(0.0, 65535.0) as u16,
        return_number: 1,
        number_of_returns: 1,
        gps_time: Some(time_s),
        point_source_id: u16::from(sensor),
        user_data: sensor,
        ..Default::default()
    }
}

/// Writes `cloud` to `path` atomically as LAS, or LAZ when the extension is `.laz`.
pub fn write(path: &Path, cloud: &MapCloud) -> Result<()> {
    cloud.check(path)?;
    let compressed = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("laz"));
    let header = header(path, cloud, compressed)?;
    atomic::write_via_path(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| Error::io(tmp, e))?;
        let slab = PointDataBuilder::new().for_header(&header);
        let mut w = Writer::new(BufWriter::new(file), header).map_err(|e| las_error(path, e))?;
        // Slabs of whole LAZ chunks: the chunks of a slab are compressed on all threads (each
        // chunk on its own, written in order, so the file does not depend on the thread count),
        // and a slab stays small beside the map.
        let mut points = cloud
            .iter()
            .map(|(p, intensity, t, sensor)| point(p, intensity, t.as_secs_f64(), sensor))
            .peekable();
        while points.peek().is_some() {
            let data = slab
                .clone()
                .build_from_points(points.by_ref().take(SLAB_POINTS))
                .map_err(|e| las_error(path, e))?;
            w.write_points(&data).map_err(|e| las_error(path, e))?;
        }
        let mut inner = w.into_inner().map_err(|e| las_error(path, e))?;
        std::io::Write::flush(&mut inner).map_err(|e| Error::io(tmp, e))
    })
}
