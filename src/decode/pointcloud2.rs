//! `sensor_msgs/PointCloud2` to a [`LidarScan`], by field *name* and offset (never assumed
//! offsets): the Velodyne layouts with and without `time`, Livox's PointCloud2, Ouster and Hesai.
//!
//! Per-point time, in order of preference:
//! - `t` (u32, Ouster): nanoseconds relative to the header stamp;
//! - `time` (f32/f64, Velodyne `PointcloudXYZIRT`): seconds relative to the header stamp, often
//!   negative because the driver stamps the *last* packet (anchors.md 1.2);
//! - `timestamp` (f64, Livox PointCloud2, Hesai, Robosense): absolute; values >= 1e12 are taken as
//!   nanoseconds, smaller ones as seconds (epoch seconds are ~1.7e9, epoch nanoseconds ~1.7e18);
//! - none of these: every point gets the header stamp, and [`TimeSource::HeaderStamp`] tells the
//!   caller to warn (deskewing is then impossible).

use super::wire::{DecodeError, DecodeResult, WireReader};
use super::{LidarPoint, LidarScan};
use crate::calib::SensorId;
use crate::time::Stamp;

/// How per-point times were obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeSource {
    /// `time` field, seconds relative to the header stamp.
    RelativeSeconds,
    /// `t` field, nanoseconds relative to the header stamp.
    RelativeNanos,
    /// `timestamp` field holding absolute seconds.
    AbsoluteSeconds,
    /// `timestamp` field holding absolute nanoseconds.
    AbsoluteNanos,
    /// Livox CustomMsg `timebase + offset_time`.
    LivoxOffset,
    /// No time field: all points carry the header stamp.
    HeaderStamp,
}

/// PointField datatypes (sensor_msgs/PointField constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Datatype {
    I8 = 1,
    U8 = 2,
    I16 = 3,
    U16 = 4,
    I32 = 5,
    U32 = 6,
    F32 = 7,
    F64 = 8,
}

impl Datatype {
    fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Datatype::I8,
            2 => Datatype::U8,
            3 => Datatype::I16,
            4 => Datatype::U16,
            5 => Datatype::I32,
            6 => Datatype::U32,
            7 => Datatype::F32,
            8 => Datatype::F64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            Datatype::I8 | Datatype::U8 => 1,
            Datatype::I16 | Datatype::U16 => 2,
            Datatype::I32 | Datatype::U32 | Datatype::F32 => 4,
            Datatype::F64 => 8,
        }
    }
}

/// One entry of the `fields` table.
#[derive(Clone, Debug, PartialEq)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

/// The PointCloud2 message with its data borrowed from the payload.
#[derive(Clone, Debug)]
pub struct PointCloud2<'a> {
    pub header_stamp: Stamp,
    pub frame_id: String,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: &'a [u8],
    pub is_dense: bool,
    /// Payload offset of `data`, for error messages.
    pub data_offset: usize,
}

/// Parse the message structure (no point extraction).
pub fn parse(mut r: WireReader<'_>) -> DecodeResult<PointCloud2<'_>> {
    let (header_stamp, frame_id) = r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    // A field is at least a 4-byte string length + offset + datatype + count.
    let n = r.seq_len(13, "fields")?;
    let mut fields = Vec::with_capacity(n);
    for _ in 0..n {
        fields.push(PointField {
            name: r.string("fields.name")?,
            offset: r.u32("fields.offset")?,
            datatype: r.u8("fields.datatype")?,
            count: r.u32("fields.count")?,
        });
    }
    let is_bigendian = r.bool("is_bigendian")?;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let len = r.seq_len(1, "data")?;
    let data_offset = r.position();
    let data = r.bytes(len, "data")?;
    let is_dense = r.bool("is_dense")?;
    Ok(PointCloud2 {
        header_stamp,
        frame_id,
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
        is_dense,
        data_offset,
    })
}

/// Reads one numeric field of a point record as f64.
#[derive(Clone, Copy, Debug)]
struct FieldReader {
    offset: usize,
    datatype: Datatype,
    big_endian: bool,
}

impl FieldReader {
    #[inline(always)]
    fn read<const N: usize>(&self, p: &[u8]) -> [u8; N] {
        let mut a = [0u8; N];
        if let Some(s) = p.get(self.offset..self.offset + N) {
            a.copy_from_slice(s);
        }
        if self.big_endian {
            a.reverse();
        }
        a
    }

    /// The value as f64 (range-checked against `point_step` when the table was read).
    #[inline(always)]
    fn get(&self, p: &[u8]) -> f64 {
        match self.datatype {
            Datatype::I8 => f64::from(i8::from_le_bytes(self.read(p))),
            Datatype::U8 => f64::from(u8::from_le_bytes(self.read(p))),
            Datatype::I16 => f64::from(i16::from_le_bytes(self.read(p))),
            Datatype::U16 => f64::from(u16::from_le_bytes(self.read(p))),
            Datatype::I32 => f64::from(i32::from_le_bytes(self.read(p))),
            Datatype::U32 => f64::from(u32::from_le_bytes(self.read(p))),
            Datatype::F32 => f64::from(f32::from_le_bytes(self.read(p))),
            Datatype::F64 => f64::from_le_bytes(self.read(p)),
        }
    }

    /// Fast path for the common little-endian f32 coordinates.
    #[inline(always)]
    fn get_f32(&self, p: &[u8]) -> f32 {
        if self.datatype == Datatype::F32 && !self.big_endian {
            f32::from_le_bytes(self.read(p))
        } else {
            self.get(p) as f32
        }
    }
}

/// How a point's fields are read: [`FieldReader`] for any datatype and byte order, or a reader
/// fixed at compile time to the one the common layouts use (the Velodyne driver's x, y, z,
/// intensity `f32`, ring `u16`, time `f32`, little-endian), which skips the per-point datatype
/// dispatch. Both give the same value for the same bytes.
trait Read: Copy {
    fn f64(self, p: &[u8]) -> f64;
    fn f32(self, p: &[u8]) -> f32;
}

impl Read for FieldReader {
    #[inline(always)]
    fn f64(self, p: &[u8]) -> f64 {
        self.get(p)
    }
    #[inline(always)]
    fn f32(self, p: &[u8]) -> f32 {
        self.get_f32(p)
    }
}

/// A little-endian `f32` at this offset.
#[derive(Clone, Copy, Debug)]
struct F32Le(usize);

impl Read for F32Le {
    #[inline(always)]
    fn f64(self, p: &[u8]) -> f64 {
        f64::from(self.f32(p))
    }
    #[inline(always)]
    fn f32(self, p: &[u8]) -> f32 {
        p.get(self.0..self.0 + 4)
            .and_then(|b| <[u8; 4]>::try_from(b).ok())
            .map_or(0.0, f32::from_le_bytes)
    }
}

/// A little-endian `u16` at this offset.
#[derive(Clone, Copy, Debug)]
struct U16Le(usize);

impl Read for U16Le {
    #[inline(always)]
    fn f64(self, p: &[u8]) -> f64 {
        f64::from(
            p.get(self.0..self.0 + 2)
                .and_then(|b| <[u8; 2]>::try_from(b).ok())
                .map_or(0, u16::from_le_bytes),
        )
    }
    #[inline(always)]
    fn f32(self, p: &[u8]) -> f32 {
        self.f64(p) as f32
    }
}

impl FieldReader {
    /// The fixed reader for this field when it is stored as `want` in little-endian order.
    fn fixed<R>(self, want: Datatype, make: impl Fn(usize) -> R) -> Option<R> {
        (self.datatype == want && !self.big_endian).then(|| make(self.offset))
    }
}

/// The fields of a point, each read by `C` (coordinates and intensity), `R` (ring) or `T` (time).
#[derive(Clone, Copy, Debug)]
struct Fields<C, R, T> {
    x: C,
    y: C,
    z: C,
    intensity: Option<C>,
    ring: Option<R>,
    time: Option<T>,
}

/// The fields this decoder uses, resolved against the message's table.
#[derive(Clone, Debug)]
pub struct Layout {
    x: FieldReader,
    y: FieldReader,
    z: FieldReader,
    intensity: Option<FieldReader>,
    ring: Option<FieldReader>,
    time: Option<(FieldReader, TimeField)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TimeField {
    /// `time`: relative seconds.
    Time,
    /// `t`: relative nanoseconds.
    T,
    /// `timestamp`: absolute, unit by magnitude.
    Timestamp,
}

fn field_reader(cloud: &PointCloud2<'_>, names: &[&str]) -> DecodeResult<Option<FieldReader>> {
    let Some(f) = names
        .iter()
        .find_map(|n| cloud.fields.iter().find(|f| f.name == *n))
    else {
        return Ok(None);
    };
    let datatype = Datatype::from_code(f.datatype).ok_or_else(|| {
        DecodeError::msg(format!(
            "field {:?} has unknown datatype {}",
            f.name, f.datatype
        ))
    })?;
    let end = f.offset as usize + datatype.size();
    if end > cloud.point_step as usize {
        return Err(DecodeError::msg(format!(
            "field {:?} (offset {}, {} bytes) lies outside point_step {}",
            f.name,
            f.offset,
            datatype.size(),
            cloud.point_step
        )));
    }
    Ok(Some(FieldReader {
        offset: f.offset as usize,
        datatype,
        big_endian: cloud.is_bigendian,
    }))
}

impl Layout {
    /// Resolve x/y/z (required), intensity/reflectivity, ring/line, and a time field.
    pub fn resolve(cloud: &PointCloud2<'_>) -> DecodeResult<Layout> {
        let req = |n: &str| -> DecodeResult<FieldReader> {
            field_reader(cloud, &[n])?
                .ok_or_else(|| DecodeError::msg(format!("PointCloud2 has no {n:?} field")))
        };
        let time = [
            ("t", TimeField::T),
            ("time", TimeField::Time),
            ("timestamp", TimeField::Timestamp),
        ]
        .iter()
        .find_map(|(n, k)| match field_reader(cloud, &[n]) {
            Ok(Some(f)) => Some(Ok((f, *k))),
            Ok(None) => None,
            Err(e) => Some(Err(e)),
        })
        .transpose()?;
        Ok(Layout {
            x: req("x")?,
            y: req("y")?,
            z: req("z")?,
            intensity: field_reader(cloud, &["intensity", "reflectivity"])?,
            ring: field_reader(cloud, &["ring", "line", "channel", "laser_id"])?,
            time,
        })
    }

    /// Every field read through [`FieldReader`].
    fn generic(&self) -> Fields<FieldReader, FieldReader, FieldReader> {
        Fields {
            x: self.x,
            y: self.y,
            z: self.z,
            intensity: self.intensity,
            ring: self.ring,
            time: self.time.map(|(f, _)| f),
        }
    }

    /// The fields with fixed readers, when every present one is stored as the Velodyne driver
    /// stores it (coordinates and intensity `f32`, ring `u16`, time `f32`, little-endian).
    fn fixed(&self) -> Option<Fields<F32Le, U16Le, F32Le>> {
        let c = |f: FieldReader| f.fixed(Datatype::F32, F32Le);
        // an absent field stays absent; a present one must have its fixed reader
        fn opt<R>(f: Option<Option<R>>) -> Option<Option<R>> {
            f.map_or(Some(None), |f| f.map(Some))
        }
        Some(Fields {
            x: c(self.x)?,
            y: c(self.y)?,
            z: c(self.z)?,
            intensity: opt(self.intensity.map(c))?,
            ring: opt(self.ring.map(|f| f.fixed(Datatype::U16, U16Le)))?,
            time: opt(self.time.map(|(f, _)| c(f)))?,
        })
    }

    /// Which time source a point of this layout gets (for `timestamp`, looks at a value).
    fn time_source(&self, sample: Option<&[u8]>) -> TimeSource {
        match self.time {
            None => TimeSource::HeaderStamp,
            Some((_, TimeField::T)) => TimeSource::RelativeNanos,
            Some((_, TimeField::Time)) => TimeSource::RelativeSeconds,
            Some((f, TimeField::Timestamp)) => match sample.map(|p| f.get(p)) {
                Some(v) if v.abs() >= 1e12 => TimeSource::AbsoluteNanos,
                _ => TimeSource::AbsoluteSeconds,
            },
        }
    }
}

/// Result of decoding one LiDAR message.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedScan {
    pub scan: LidarScan,
    pub time_source: TimeSource,
    /// Points dropped because a coordinate was NaN or infinite.
    pub skipped_non_finite: usize,
}

/// Check the geometry fields against the data length.
fn check_geometry(c: &PointCloud2<'_>) -> DecodeResult<()> {
    let step = c.point_step as u64;
    if step == 0 && c.width > 0 && c.height > 0 {
        return Err(DecodeError::msg("point_step is 0"));
    }
    if u64::from(c.width) * step > u64::from(c.row_step) {
        return Err(DecodeError::msg(format!(
            "row_step {} is smaller than width {} * point_step {}",
            c.row_step, c.width, c.point_step
        )));
    }
    let need = u64::from(c.row_step) * u64::from(c.height);
    if (c.data.len() as u64) < need {
        return Err(DecodeError::at(
            c.data_offset,
            format!(
                "data has {} bytes, shorter than row_step {} * height {} = {need}",
                c.data.len(),
                c.row_step,
                c.height
            ),
        ));
    }
    Ok(())
}

/// Decode a PointCloud2 payload already wrapped in a reader.
pub fn decode(r: WireReader<'_>, sensor: SensorId) -> DecodeResult<DecodedScan> {
    let cloud = parse(r)?;
    check_geometry(&cloud)?;
    let layout = Layout::resolve(&cloud)?;
    let step = cloud.point_step as usize;
    let row_bytes = step * cloud.width as usize;
    let rows = cloud
        .data
        .chunks(cloud.row_step.max(1) as usize)
        .take(cloud.height as usize)
        .map(|row| row.get(..row_bytes).unwrap_or(&[]));
    let first = cloud.data.get(..step);
    let time_source = layout.time_source(first);
    let n = cloud.width as usize * cloud.height as usize;
    let mut points = Vec::with_capacity(n);
    let stamp = cloud.header_stamp;
    let skipped = match layout.fixed() {
        Some(f) => decode_rows(rows, step, &f, stamp, time_source, &mut points),
        None => decode_rows(
            rows,
            step,
            &layout.generic(),
            stamp,
            time_source,
            &mut points,
        ),
    };
    Ok(DecodedScan {
        scan: LidarScan {
            sensor,
            header_stamp: stamp,
            points,
        },
        time_source,
        skipped_non_finite: skipped,
    })
}

/// Appends the points of `rows` to `points`; returns how many were skipped (not finite).
fn decode_rows<'a, C: Read, R: Read, T: Read>(
    rows: impl Iterator<Item = &'a [u8]>,
    step: usize,
    f: &Fields<C, R, T>,
    stamp: Stamp,
    src: TimeSource,
    points: &mut Vec<LidarPoint>,
) -> usize {
    let mut skipped = 0;
    for row in rows {
        for p in row.chunks_exact(step.max(1)) {
            match point(f, p, stamp, src) {
                Some(pt) => points.push(pt),
                None => skipped += 1,
            }
        }
    }
    skipped
}

/// One point, or `None` when a coordinate is not finite (non-dense clouds pad with NaN).
#[inline(always)]
fn point<C: Read, R: Read, T: Read>(
    l: &Fields<C, R, T>,
    p: &[u8],
    stamp: Stamp,
    src: TimeSource,
) -> Option<LidarPoint> {
    let xyz = [l.x.f32(p), l.y.f32(p), l.z.f32(p)];
    if !xyz.iter().all(|v| v.is_finite()) {
        return None;
    }
    let t = match (l.time, src) {
        // Saturating: a garbage time field gives an absurd time (caught by sync), not a panic.
        (Some(f), TimeSource::RelativeNanos) => Stamp(stamp.0.saturating_add(f.f64(p) as i64)),
        (Some(f), TimeSource::RelativeSeconds) => {
            Stamp(stamp.0.saturating_add(round_ns(f.f64(p) * 1e9)))
        }
        (Some(f), TimeSource::AbsoluteNanos) => Stamp(round_ns(f.f64(p))),
        (Some(f), TimeSource::AbsoluteSeconds) => abs_secs_to_stamp(f.f64(p)),
        _ => stamp,
    };
    Some(LidarPoint {
        xyz,
        intensity: l.intensity.map_or(0.0, |f| f.f32(p)),
        t,
        ring: l.ring.map_or(0, |f| f.f64(p).clamp(0.0, 65535.0) as u16),
    })
}

/// Field names of a PointCloud2 payload (role detection peeks at these).
pub fn field_names(r: WireReader<'_>) -> DecodeResult<Vec<String>> {
    Ok(parse(r)?.fields.into_iter().map(|f| f.name).collect())
}

/// Round half away from zero to i64, like `f64::round` (exact for |x| < 2^52) but without the
/// libm call that `round` becomes on baseline x86-64, which dominated per-point time decoding.
/// Out-of-range values saturate to `i64::MIN`/`i64::MAX` and NaN gives 0, as `f64 as i64`.
#[inline(always)]
pub fn round_ns(x: f64) -> i64 {
    let t = x as i64;
    let f = x - t as f64;
    if f >= 0.5 {
        t.saturating_add(1)
    } else if f <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// Absolute seconds (f64) to nanoseconds, splitting off the whole seconds first so the
/// fraction keeps all the precision the f64 has (a plain `secs * 1e9` loses ~100 ns at epoch
/// scale).
pub fn abs_secs_to_stamp(secs: f64) -> Stamp {
    if !secs.is_finite() {
        return Stamp(0);
    }
    let whole = secs.floor();
    let frac_ns = round_ns((secs - whole) * 1e9);
    Stamp(
        (whole as i64)
            .saturating_mul(1_000_000_000)
            .saturating_add(frac_ns),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_ns_matches_f64_round() {
        for x in [
            0.0,
            0.4999,
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            -2.4,
            -2.6,
            1e15 + 0.5,
            -1e15 - 0.5,
            123.456,
        ] {
            assert_eq!(round_ns(x), x.round() as i64, "{x}");
        }
    }

    /// The ROS 1 bytes of a PointCloud2 up to its data length: stamp `sec`, `height` x `width`
    /// points, `fields` (name, offset, datatype), little-endian; the caller appends `data_len`
    /// bytes of data and the `is_dense` byte.
    fn ros1_cloud_head(
        sec: u32,
        (height, width): (u32, u32),
        fields: &[(&str, u32, u8)],
        (point_step, row_step, data_len): (u32, u32, u32),
    ) -> Vec<u8> {
        let mut b = Vec::new();
        let u32le = |b: &mut Vec<u8>, v: u32| b.extend_from_slice(&v.to_le_bytes());
        u32le(&mut b, 1); // seq
        u32le(&mut b, sec);
        u32le(&mut b, 0); // nsec
        u32le(&mut b, 0); // frame_id ""
        u32le(&mut b, height);
        u32le(&mut b, width);
        u32le(&mut b, fields.len() as u32);
        for (name, off, dt) in fields {
            u32le(&mut b, name.len() as u32);
            b.extend_from_slice(name.as_bytes());
            u32le(&mut b, *off);
            b.push(*dt);
            u32le(&mut b, 1);
        }
        b.push(0); // little-endian
        u32le(&mut b, point_step);
        u32le(&mut b, row_step);
        u32le(&mut b, data_len);
        b
    }

    /// The Velodyne layout's fixed readers give what the generic ones give, point for point
    /// (times negative and positive, NaN padding, odd values in every field).
    #[test]
    fn fixed_readers_match_generic_ones() {
        let n = 257u32;
        let fields = [
            ("x", 0, 7),
            ("y", 4, 7),
            ("z", 8, 7),
            ("intensity", 16, 7),
            ("ring", 20, 4),
            ("time", 24, 7),
        ];
        let mut b = ros1_cloud_head(1_700_000_000, (1, n), &fields, (32, 32 * n, 32 * n));
        let mut rnd = crate::spatial::uniform(7);
        for i in 0..n {
            let mut p = [0u8; 32];
            let mut put = |at: usize, v: &[u8]| p[at..at + v.len()].copy_from_slice(v);
            let x = if i % 17 == 3 {
                f32::NAN
            } else {
                (rnd() * 200.0) as f32
            };
            put(0, &x.to_le_bytes());
            put(4, &((rnd() * 1e-3) as f32).to_le_bytes());
            put(8, &((rnd() * 7e4) as f32).to_le_bytes());
            put(16, &(((rnd() + 0.5) * 255.0) as f32).to_le_bytes());
            put(20, &((i * 977) as u16).to_le_bytes());
            put(24, &((rnd() * 0.2 - 0.05) as f32).to_le_bytes());
            b.extend_from_slice(&p);
        }
        b.push(1);
        let cloud = parse(WireReader::ros1(&b)).unwrap();
        let layout = Layout::resolve(&cloud).unwrap();
        let fixed = layout
            .fixed()
            .expect("the Velodyne layout has fixed readers");
        let src = layout.time_source(cloud.data.get(..32));
        assert_eq!(src, TimeSource::RelativeSeconds);
        let rows = || std::iter::once(cloud.data);
        let (mut a, mut g) = (Vec::new(), Vec::new());
        let skipped = decode_rows(rows(), 32, &fixed, cloud.header_stamp, src, &mut a);
        assert_eq!(
            skipped,
            decode_rows(
                rows(),
                32,
                &layout.generic(),
                cloud.header_stamp,
                src,
                &mut g
            )
        );
        assert_eq!(skipped, 15); // i = 3, 20, ..., 241
        assert_eq!(a.len(), 242);
        for (p, q) in a.iter().zip(&g) {
            assert_eq!(p.xyz.map(f32::to_bits), q.xyz.map(f32::to_bits));
            assert_eq!(
                (p.intensity.to_bits(), p.t, p.ring),
                (q.intensity.to_bits(), q.t, q.ring)
            );
        }
        // a big-endian or differently typed field takes the generic readers
        let mut other = layout.clone();
        other.ring = other.ring.map(|f| FieldReader {
            datatype: Datatype::U8,
            ..f
        });
        assert!(other.fixed().is_none());
        other.ring = None;
        assert!(other.fixed().is_some());
        other.x.big_endian = true;
        assert!(other.fixed().is_none());
    }

    /// A hand-built ROS 1 cloud with the integer datatypes the fixtures do not cover.
    #[test]
    fn every_datatype_and_organized_rows() {
        let fields = [
            ("x", 0, 1),
            ("y", 1, 3),
            ("z", 3, 5),
            ("intensity", 7, 6),
            ("ring", 11, 2),
            ("t", 12, 6),
        ];
        // row_step 20: 4 bytes of row padding
        let mut b = ros1_cloud_head(100, (2, 1), &fields, (16, 20, 40));
        for row in 0..2i32 {
            let mut p = Vec::new();
            p.push((-3 - row) as i8 as u8);
            p.extend_from_slice(&(-300i16 - row as i16).to_le_bytes());
            p.extend_from_slice(&(-70_000i32 - row).to_le_bytes());
            p.extend_from_slice(&(4_000_000_000u32).to_le_bytes());
            p.push(7 + row as u8);
            p.extend_from_slice(&(1000u32 + row as u32).to_le_bytes());
            p.extend_from_slice(&[9, 9, 9, 9]);
            b.extend_from_slice(&p);
        }
        b.push(1);
        let d = decode(WireReader::ros1(&b), SensorId(2)).unwrap();
        assert_eq!(d.time_source, TimeSource::RelativeNanos);
        let p = &d.scan.points;
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].xyz, [-4.0, -301.0, -70_001.0]);
        assert_eq!(p[0].intensity, 4e9);
        assert_eq!((p[0].ring, p[1].ring), (7, 8));
        assert_eq!(p[1].t, Stamp(100_000_001_001));
        // data one byte shorter than row_step * height
        let mut short = b.clone();
        let at = short.len() - 1 - 40 - 4;
        short[at..at + 4].copy_from_slice(&39u32.to_le_bytes());
        short.remove(short.len() - 2);
        let e = decode(WireReader::ros1(&short), SensorId(2)).unwrap_err();
        assert!(
            e.message.contains("shorter than row_step 20 * height 2"),
            "{e}"
        );
    }
}
