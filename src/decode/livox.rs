//! `livox_ros_driver/CustomMsg` (ROS 1) and `livox_ros_driver2/msg/CustomMsg` (ROS 2).
//!
//! Layout (anchors.md 1.3): Header, `uint64 timebase` (ns, first point), `uint32 point_num`,
//! `uint8 lidar_id`, `uint8[3] rsvd`, `CustomPoint[] points` with `uint32 offset_time` (ns after
//! `timebase`), `float32 x, y, z`, `uint8 reflectivity, tag, line`. A point is 19 bytes packed in
//! ROS 1 and 20 in CDR (the next point's `offset_time` re-aligns to 4). `point_num` must equal
//! the sequence length; a disagreement means a broken writer and is an error.

use super::pointcloud2::{DecodedScan, TimeSource};
use super::wire::{DecodeError, DecodeResult, Flavour, WireReader};
use super::{LidarPoint, LidarScan};
use crate::calib::SensorId;
use crate::time::Stamp;

/// Decode a CustomMsg payload.
pub fn decode(mut r: WireReader<'_>, sensor: SensorId) -> DecodeResult<DecodedScan> {
    let (header_stamp, _frame) = r.header()?;
    let timebase = r.u64("timebase")?;
    let point_num = r.u32("point_num")?;
    r.u8("lidar_id")?;
    r.bytes(3, "rsvd")?;
    let at = r.position();
    // The last CDR point needs only 19 bytes (no trailing padding), so 19 is the safe minimum.
    let n = r.seq_len(19, "points")?;
    if n != point_num as usize {
        return Err(DecodeError::at(
            at,
            format!("point_num {point_num} disagrees with the {n} points in the message"),
        ));
    }
    // Checked once here so that `base + offset_time` below cannot overflow for any point.
    let base = i64::try_from(timebase)
        .ok()
        .filter(|b| b.checked_add(i64::from(u32::MAX)).is_some())
        .ok_or_else(|| DecodeError::msg(format!("timebase {timebase} ns overflows")))?;
    let mut points = Vec::with_capacity(n);
    let mut skipped = 0;
    let big_endian = r.big_endian();
    for _ in 0..n {
        // offset_time is the record's first field: CDR aligns each record to 4 bytes.
        r.align(4);
        let rec = r.bytes(CUSTOM_POINT_BYTES, "points")?;
        let Some(rec) = rec.first_chunk::<CUSTOM_POINT_BYTES>() else {
            continue;
        };
        let p = custom_point(rec, big_endian, base);
        if p.xyz.iter().all(|v| v.is_finite()) {
            points.push(p);
        } else {
            skipped += 1;
        }
    }
    Ok(DecodedScan {
        scan: LidarScan {
            sensor,
            header_stamp,
            points,
        },
        time_source: TimeSource::LivoxOffset,
        skipped_non_finite: skipped,
    })
}

/// Bytes of one `livox_ros_driver/CustomPoint` without padding: offset_time u32, x y z f32,
/// reflectivity, tag, line u8.
const CUSTOM_POINT_BYTES: usize = 19;

/// One CustomPoint from its 19 bytes (the fields in order, no padding inside the record).
fn custom_point(rec: &[u8; CUSTOM_POINT_BYTES], big_endian: bool, base: i64) -> LidarPoint {
    let word = |o: usize| -> [u8; 4] {
        let mut w = [0u8; 4];
        if let Some(s) = rec.get(o..o + 4) {
            w.copy_from_slice(s);
        }
        if big_endian {
            w.reverse();
        }
        w
    };
    let off = u32::from_le_bytes(word(0));
    let xyz = [4, 8, 12].map(|o| f32::from_le_bytes(word(o)));
    let [.., reflectivity, _tag, line] = *rec;
    LidarPoint {
        xyz,
        intensity: f32::from(reflectivity),
        t: Stamp(base + i64::from(off)),
        ring: u16::from(line),
    }
}

/// Bytes per CustomPoint in this flavour (for benchmarks and documentation).
pub fn point_stride(flavour: Flavour) -> usize {
    match flavour {
        Flavour::Cdr => 20,
        Flavour::Ros1 => 19,
    }
}
