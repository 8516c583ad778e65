//! `mmslam calibrate`: extrinsics and clock offsets of N LiDARs from one recording.
//!
//! 1. Find the longest still segment from the IMU ([`super::stationary`]) and confirm with each
//!    LiDAR that nothing moved (first vs last frames of the segment register to ~identity).
//! 2. Register every LiDAR to the reference LiDAR (the one housing the IMU, default: the first
//!    solid-state LiDAR) inside that segment ([`super::extrinsic`]) and compose with the
//!    reference's factory `body_from_reference`; refuse a calibration that fails the checks.
//! 3. Estimate each LiDAR's clock offset to the IMU from the motion part ([`super::time_offset`]).
//!
//! Which scans these steps read is decided first, from per-scan metadata alone ([`select`]);
//! [`estimate_selected`] then reads only those. [`calibrate_bag`] streams a bag twice this way
//! (metadata, then the chosen scans) so memory does not grow with the recording;
//! [`calibrate`] does the same on scans already in memory.

use super::extrinsic::{self, ExtrinsicParams, ExtrinsicQuality};
use super::stationary::{self, Segment, StationaryParams};
use super::time_offset::{
    self, GyroTrack, PairPick, ScanTimes, TimeOffsetEstimate, TimeOffsetParams,
};
use super::{AccelUnit, LidarKind, Rig, SensorId, recording};
use crate::bag::roles::RoleOverrides;
use crate::bag::stream::SensorStream;
use crate::decode::{ImuSample, LidarScan};
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::pose::{quat_xyzw, translation};
use crate::registration::gicp::{self, GicpParams};
use crate::report::Reporter;
use crate::time::Stamp;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Parameters of [`calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibParams {
    /// Name of the LiDAR whose `body_from_sensor` is trusted (factory IMU-to-LiDAR); default:
    /// the first solid-state LiDAR in the rig, else the first LiDAR.
    pub reference_lidar: Option<String>,
    /// Estimate clock offsets (needs motion after the still segment).
    pub estimate_time_offsets: bool,
    /// An estimated clock offset replaces the initial one only when the two differ by more
    /// than this many standard deviations of the estimate: a difference the data cannot
    /// distinguish from noise would only move a correct offset (a LiDAR sharing the IMU's
    /// clock, a PTP-synced rig) by the estimator's noise. The estimate is always reported.
    pub min_offset_change_sigmas: f64,
    /// Seconds kept clear of each end of the still segment when picking frames (covers clock
    /// offsets up to this size).
    pub segment_margin_s: f64,
    /// A LiDAR whose first and last still frames differ by more than this moved, metres ...
    pub still_max_motion_m: f64,
    /// ... or degrees.
    pub still_max_motion_deg: f64,
    pub stationary: StationaryParams,
    pub extrinsic: ExtrinsicParams,
    pub time_offset: TimeOffsetParams,
}

impl Default for CalibParams {
    fn default() -> Self {
        Self {
            reference_lidar: None,
            estimate_time_offsets: true,
            min_offset_change_sigmas: 2.0,
            segment_margin_s: 0.25,
            still_max_motion_m: 0.03,
            still_max_motion_deg: 0.3,
            stationary: StationaryParams::default(),
            extrinsic: ExtrinsicParams::default(),
            time_offset: TimeOffsetParams::default(),
        }
    }
}

impl CalibParams {
    /// Reads parameters from a TOML file (unknown keys are errors; missing keys take defaults).
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text).map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }
}

/// A pose in report form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseReport {
    pub translation: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

impl From<&Pose> for PoseReport {
    fn from(p: &Pose) -> Self {
        Self {
            translation: translation(p),
            rotation_xyzw: quat_xyzw(p),
        }
    }
}

/// Per-LiDAR outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LidarReport {
    pub name: String,
    pub is_reference: bool,
    pub body_from_sensor: PoseReport,
    /// Change from the initial rig: translation metres, rotation degrees.
    pub change_from_initial_m: f64,
    pub change_from_initial_deg: f64,
    /// Motion seen by this LiDAR across the still segment (should be ~0).
    pub still_motion_m: Option<f64>,
    pub still_motion_deg: Option<f64>,
    /// Registration figures (absent for the reference).
    pub extrinsic: Option<ExtrinsicQuality>,
    pub time_offset: Option<TimeOffsetEstimate>,
    pub still_frames: usize,
}

/// What `mmslam calibrate` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibReport {
    pub verdict: String,
    pub reference_lidar: String,
    pub stationary_start_s: f64,
    pub stationary_end_s: f64,
    pub gyro_bias_rad_s: [f64; 3],
    pub lidars: Vec<LidarReport>,
}

/// m/s^2 per recorded accelerometer unit.
fn accel_scale(rig: &Rig, imu: &[ImuSample]) -> f64 {
    let g = rig
        .imu
        .as_ref()
        .map_or(super::rig::STANDARD_GRAVITY_M_S2, |i| i.gravity_m_s2);
    match rig.imu.as_ref().map_or(AccelUnit::Auto, |i| i.accel_unit) {
        AccelUnit::G => g,
        AccelUnit::MetersPerSecond2 => 1.0,
        AccelUnit::Auto => {
            let mut norms: Vec<f64> = imu.iter().take(2000).map(|m| m.accel_raw.norm()).collect();
            norms.sort_by(f64::total_cmp);
            let median = norms.get(norms.len() / 2).copied().unwrap_or(g);
            if median < 3.0 { g } else { 1.0 }
        }
    }
}

fn inside(seg: &Segment, span: (f64, f64), margin: f64) -> bool {
    span.0 >= seg.start.as_secs_f64() + margin && span.1 <= seg.end.as_secs_f64() - margin
}

fn pick_reference(rig: &Rig, p: &CalibParams) -> Result<usize> {
    if let Some(name) = &p.reference_lidar {
        return rig
            .lidars
            .iter()
            .position(|l| &l.name == name)
            .ok_or_else(|| Error::Calib(format!("reference LiDAR `{name}` is not in the rig")));
    }
    rig.lidars
        .iter()
        .position(|l| l.kind == LidarKind::SolidState)
        .or((!rig.lidars.is_empty()).then_some(0))
        .ok_or_else(|| Error::Calib("the rig has no LiDAR".into()))
}

fn longest_segment(imu: &[ImuSample], scale: f64, p: &StationaryParams) -> Result<Segment> {
    let segs = stationary::detect(imu, scale, p);
    segs.into_iter()
        .max_by_key(|s| s.end.0 - s.start.0)
        .ok_or_else(|| {
            Error::Calib(format!(
                "no stationary segment: the IMU never stays still for {} s (gyro std <= {} rad/s, accel std <= {} m/s^2); \
                 record the rig standing still for a few seconds (at the start) to calibrate",
                p.min_duration_s, p.gyro_std_max_rad_s, p.accel_std_max_m_s2
            ))
        })
}

/// Motion of one LiDAR across the still segment: its later half registered to its earlier half.
fn still_motion(frames: &[&LidarScan], p: &CalibParams) -> Result<Option<(f64, f64)>> {
    if frames.len() < 2 {
        return Ok(None);
    }
    let half = frames.len() / 2;
    let e = &p.extrinsic;
    let pts = |fs: &[&LidarScan]| -> Vec<Vector3<f64>> {
        fs.iter()
            .flat_map(|s| extrinsic::scan_points(s, e.min_range_m, e.max_range_m))
            .collect()
    };
    let (a, b) = (pts(&frames[..half]), pts(&frames[half..]));
    let params = GicpParams {
        stages: e.gicp.stages.iter().skip(1).cloned().collect(),
        ..e.gicp.clone()
    };
    let r = gicp::align(&a, &b, &Pose::identity(), &params)?;
    let t = r.target_from_source;
    Ok(Some((
        t.translation.vector.norm(),
        t.rotation.angle().to_degrees(),
    )))
}

/// What calibration needs of one LiDAR scan without its points: choosing the scans
/// ([`select`]) reads only these.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanMeta {
    pub sensor: SensorId,
    /// The per-LiDAR sort key: the first point's time, else the header stamp.
    pub sort_key: Stamp,
    /// `None` for a scan without points (such scans are not used).
    pub times: Option<ScanTimes>,
}

impl ScanMeta {
    pub fn of(scan: &LidarScan) -> Self {
        Self {
            sensor: scan.sensor,
            sort_key: scan.points.first().map_or(scan.header_stamp, |p| p.t),
            times: ScanTimes::of(scan),
        }
    }
}

/// The scans calibration reads, chosen from [`ScanMeta`]s alone; every scan is named by its
/// index in the metadata list given to [`select`].
pub struct Selection {
    seg: Segment,
    bias: Vector3<f64>,
    ref_idx: usize,
    /// Per rig LiDAR: its scans fully inside the still segment (in time order).
    still: Vec<Vec<usize>>,
    /// Per rig LiDAR: the sweep pairs for its clock offset (empty without
    /// `estimate_time_offsets`).
    pairs: Vec<Vec<PairPick>>,
    /// The integrated gyro (bias removed), only with `estimate_time_offsets`.
    track: Option<GyroTrack>,
}

impl Selection {
    /// Every scan [`estimate_selected`] reads: metadata indices, ascending, each once.
    pub fn needed(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .still
            .iter()
            .flatten()
            .copied()
            .chain(self.pairs.iter().flatten().flat_map(|&(a, b, _)| [a, b]))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// Calibrates `initial` from the recording: every LiDAR's `body_from_sensor` (except the
/// reference's) and, with motion, every LiDAR's `time_offset_s`. Errors (with the reason) instead
/// of returning a calibration that fails its checks. The in-memory form of [`calibrate_bag`]
/// (same [`select`] and [`estimate_selected`], same result).
pub fn calibrate(
    scans: &[LidarScan],
    imu: &[ImuSample],
    initial: &Rig,
    p: &CalibParams,
) -> Result<(Rig, CalibReport)> {
    let meta: Vec<ScanMeta> = scans.iter().map(ScanMeta::of).collect();
    let sel = select(&meta, imu.to_vec(), initial, p)?;
    estimate_selected(&sel, initial, p, |i| scans.get(i))
}

/// [`calibrate`] streaming the bag at `path` twice instead of holding it: the first pass keeps
/// the IMU and each scan's [`ScanMeta`] ([`recording::read_metadata`]), [`select`] picks the
/// scans, the second pass decodes only those ([`recording::read_selected`]). Topics resolve
/// against `rig` (or are detected into a fallback rig, see [`recording::read`]); warnings of the
/// first pass go to `reporter`.
pub fn calibrate_bag(
    path: &Path,
    rig: Option<&Rig>,
    p: &CalibParams,
    reporter: &mut Reporter,
) -> Result<(Rig, CalibReport)> {
    let clock = std::time::Instant::now();
    let stream = SensorStream::open(path, rig, &RoleOverrides::default(), reporter)?;
    let initial = stream.rig().clone();
    let meta = recording::read_metadata(&stream, reporter)?;
    let (n_scans, n_imu) = (meta.scans.len(), meta.imu.len());
    let scan_meta: Vec<ScanMeta> = meta.scans.iter().map(|(_, m)| *m).collect();
    let sel = select(&scan_meta, meta.imu, &initial, p)?;
    let needed = sel.needed();
    let t1 = clock.elapsed().as_secs_f64();
    tracing::debug!(
        "calibrate: first pass {t1:.2} s: {n_scans} scans, {n_imu} IMU samples; {} scans selected",
        needed.len()
    );
    let scans = recording::read_selected(&stream, &meta.scans, &needed)?;
    tracing::debug!(
        "calibrate: second pass {:.2} s",
        clock.elapsed().as_secs_f64() - t1
    );
    estimate_selected(&sel, &initial, p, |i| scans.get(&i))
}

/// Chooses the scans calibration reads from their metadata (`meta`, in recording order) and
/// the IMU: the longest still segment and the gyro bias in it, each LiDAR's scans inside it
/// (less `segment_margin_s`) and, with `estimate_time_offsets`, its sweep pairs in the motion.
pub fn select(
    meta: &[ScanMeta],
    mut imu: Vec<ImuSample>,
    initial: &Rig,
    p: &CalibParams,
) -> Result<Selection> {
    if imu.len() < 10 {
        return Err(Error::Calib(format!(
            "calibration needs IMU data; got {} samples",
            imu.len()
        )));
    }
    imu.sort_by_key(|m| m.t);
    let scale = accel_scale(initial, &imu);
    let seg = longest_segment(&imu, scale, &p.stationary)?;
    let bias = mean_gyro(&imu, &seg);
    let ref_idx = pick_reference(initial, p)?;
    let per_lidar = group_scans(meta, initial);
    let still: Vec<Vec<usize>> = per_lidar
        .iter()
        .zip(&initial.lidars)
        .map(|(s, l)| still_frames(meta, s, l.time_offset_s, &seg, p.segment_margin_s))
        .collect();
    for (k, l) in initial.lidars.iter().enumerate() {
        if still[k].is_empty() {
            return Err(Error::Calib(format!(
                "{}: no frame inside the stationary segment {:.2}..{:.2} s (IMU clock); does topic {} have data there?",
                l.name,
                seg.start.as_secs_f64(),
                seg.end.as_secs_f64(),
                l.topic
            )));
        }
    }
    let mut pairs = vec![Vec::new(); initial.lidars.len()];
    let mut track = None;
    if p.estimate_time_offsets {
        let tr = GyroTrack::new(&imu, &bias);
        for ((out, l), scans) in pairs.iter_mut().zip(&initial.lidars).zip(&per_lidar) {
            let off0 = l.time_offset_s;
            let moving = |s: &ScanTimes| !inside(&seg, s.span_imu_s(off0), -p.segment_margin_s);
            let times: Vec<Option<ScanTimes>> = scans
                .iter()
                .map(|&i| meta.get(i).and_then(|m| m.times))
                .collect();
            *out = time_offset::select_pairs(&times, &moving, &tr, off0, &p.time_offset)
                .into_iter()
                .filter_map(|(a, b, t)| Some((*scans.get(a)?, *scans.get(b)?, t)))
                .collect();
        }
        track = Some(tr);
    }
    Ok(Selection {
        seg,
        bias,
        ref_idx,
        still,
        pairs,
        track,
    })
}

/// Estimates the extrinsics and clock offsets from the scans `sel` chose (with the same
/// `initial` and `p`); `scan(i)` gives the scan of metadata index `i` (every index of
/// [`Selection::needed`] must resolve).
pub fn estimate_selected<'a>(
    sel: &Selection,
    initial: &Rig,
    p: &CalibParams,
    scan: impl Fn(usize) -> Option<&'a LidarScan>,
) -> Result<(Rig, CalibReport)> {
    let get = |i: usize| {
        scan(i).ok_or_else(|| Error::Calib(format!("scan {i} was selected but not provided")))
    };
    if sel.still.len() != initial.lidars.len() || sel.pairs.len() != initial.lidars.len() {
        return Err(Error::Calib(format!(
            "the scans were selected for {} LiDARs, the rig has {}",
            sel.still.len(),
            initial.lidars.len()
        )));
    }
    let seg = &sel.seg;
    let ref_idx = sel.ref_idx;
    let still: Vec<Vec<&LidarScan>> = sel
        .still
        .iter()
        .map(|v| v.iter().map(|&i| get(i)).collect::<Result<_>>())
        .collect::<Result<_>>()?;
    let mut rig = initial.clone();
    let mut reports = Vec::new();
    let reference = initial
        .lidars
        .get(ref_idx)
        .ok_or_else(|| Error::Calib("the rig has no LiDAR".into()))?;
    let body_from_ref = reference.body_from_lidar;
    for (k, l) in initial.lidars.iter().enumerate() {
        let motion = still_motion(&still[k], p)?;
        if let Some((m, deg)) = motion
            && (m > p.still_max_motion_m || deg > p.still_max_motion_deg)
        {
            {
                return Err(Error::Calib(format!(
                    "{}: the LiDAR moved by {:.3} m / {:.2} deg during the IMU-still segment {:.2}..{:.2} s; \
                     calibration needs a truly still rig",
                    l.name,
                    m,
                    deg,
                    seg.start.as_secs_f64(),
                    seg.end.as_secs_f64()
                )));
            }
        }
        let mut rep = LidarReport {
            name: l.name.clone(),
            is_reference: k == ref_idx,
            body_from_sensor: (&l.body_from_lidar).into(),
            change_from_initial_m: 0.0,
            change_from_initial_deg: 0.0,
            still_motion_m: motion.map(|m| m.0),
            still_motion_deg: motion.map(|m| m.1),
            extrinsic: None,
            time_offset: None,
            still_frames: still[k].len(),
        };
        if k != ref_idx {
            let init = body_from_ref.inverse() * l.body_from_lidar;
            let (ref_from_lidar, q) =
                extrinsic::estimate(&still[ref_idx], &still[k], &init, &p.extrinsic)?;
            extrinsic::check(&l.name, &q, &p.extrinsic)?;
            let body_from_lidar = body_from_ref * ref_from_lidar;
            let change = l.body_from_lidar.inverse() * body_from_lidar;
            rep.change_from_initial_m = change.translation.vector.norm();
            rep.change_from_initial_deg = change.rotation.angle().to_degrees();
            rep.body_from_sensor = (&body_from_lidar).into();
            rep.extrinsic = Some(q);
            if let Some(out) = rig.lidars.get_mut(k) {
                out.body_from_lidar = body_from_lidar;
            }
        }
        reports.push(rep);
    }
    if let Some(track) = &sel.track {
        for (k, l) in initial.lidars.iter().enumerate() {
            let body_from_lidar = rig.lidars[k].body_from_lidar;
            let off0 = l.time_offset_s;
            let pairs: Vec<(&LidarScan, &LidarScan, (f64, f64))> = sel.pairs[k]
                .iter()
                .map(|&(a, b, t)| Ok((get(a)?, get(b)?, t)))
                .collect::<Result<_>>()?;
            let est = time_offset::estimate_pairs(
                &l.name,
                &pairs,
                &body_from_lidar,
                track,
                off0,
                &p.time_offset,
            )?;
            let significant =
                (est.time_offset_s - off0).abs() > p.min_offset_change_sigmas * est.std_s;
            if let Some(out) = rig.lidars.get_mut(k).filter(|_| significant) {
                out.time_offset_s = est.time_offset_s;
            }
            if let Some(r) = reports.get_mut(k) {
                r.time_offset = Some(est);
            }
        }
    }
    let report = CalibReport {
        verdict: "ok".into(),
        reference_lidar: reference.name.clone(),
        stationary_start_s: seg.start.as_secs_f64(),
        stationary_end_s: seg.end.as_secs_f64(),
        gyro_bias_rad_s: [sel.bias.x, sel.bias.y, sel.bias.z],
        lidars: reports,
    };
    Ok((rig, report))
}

fn mean_gyro(imu: &[ImuSample], seg: &Segment) -> Vector3<f64> {
    let (s, n) = imu
        .iter()
        .filter(|m| seg.contains(m.t))
        .fold((Vector3::zeros(), 0.0), |(s, n), m| {
            (s + m.gyro_rad_s, n + 1.0)
        });
    if n > 0.0 { s / n } else { Vector3::zeros() }
}

/// Scans per rig LiDAR (by `SensorId` = index) as metadata indices, sorted by first point
/// time (stable: ties keep recording order); scans without points are left out.
fn group_scans(meta: &[ScanMeta], rig: &Rig) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); rig.lidars.len()];
    for (i, s) in meta.iter().enumerate() {
        if let Some(v) = out.get_mut(usize::from(s.sensor.0))
            && s.times.is_some()
        {
            v.push(i);
        }
    }
    for v in &mut out {
        v.sort_by_key(|&i| meta.get(i).map(|m| m.sort_key));
    }
    out
}

/// The scans of `scans` (metadata indices) whose points lie inside `seg` less `margin`.
fn still_frames(
    meta: &[ScanMeta],
    scans: &[usize],
    offset_s: f64,
    seg: &Segment,
    margin: f64,
) -> Vec<usize> {
    scans
        .iter()
        .filter(|&&i| {
            meta.get(i)
                .and_then(|m| m.times)
                .is_some_and(|t| inside(seg, t.span_imu_s(offset_s), margin))
        })
        .copied()
        .collect()
}
