//! `mmslam calibrate`: extrinsics and clock offsets of N LiDARs from one recording.
//!
//! 1. Find the longest still segment from the IMU ([`super::stationary`]) and confirm with each
//!    LiDAR that nothing moved (first vs last frames of the segment register to ~identity).
//! 2. Register every LiDAR to the reference LiDAR (the one housing the IMU, default: the first
//!    solid-state LiDAR) inside that segment ([`super::extrinsic`]) and compose with the
//!    reference's factory `body_from_reference`; refuse a calibration that fails the checks.
//! 3. Estimate each LiDAR's clock offset to the IMU from the motion part ([`super::time_offset`]).

use super::extrinsic::{self, ExtrinsicParams, ExtrinsicQuality};
use super::stationary::{self, Segment, StationaryParams};
use super::time_offset::{self, GyroTrack, ScanTimes, TimeOffsetEstimate, TimeOffsetParams};
use super::{AccelUnit, LidarKind, Rig};
use crate::decode::{ImuSample, LidarScan};
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::pose::{quat_xyzw, translation};
use crate::registration::gicp::{self, GicpParams};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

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

/// First and last point time of a scan, shifted into the IMU clock by `offset_s`.
fn span_imu(scan: &LidarScan, offset_s: f64) -> Option<(f64, f64)> {
    ScanTimes::of(scan).map(|t| t.span_imu_s(offset_s))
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

/// Calibrates `initial` from the recording: every LiDAR's `body_from_sensor` (except the
/// reference's) and, with motion, every LiDAR's `time_offset_s`. Errors (with the reason) instead
/// of returning a calibration that fails its checks.
pub fn calibrate(
    scans: &[LidarScan],
    imu: &[ImuSample],
    initial: &Rig,
    p: &CalibParams,
) -> Result<(Rig, CalibReport)> {
    if imu.len() < 10 {
        return Err(Error::Calib(format!(
            "calibration needs IMU data; got {} samples",
            imu.len()
        )));
    }
    let mut imu = imu.to_vec();
    imu.sort_by_key(|m| m.t);
    let scale = accel_scale(initial, &imu);
    let seg = longest_segment(&imu, scale, &p.stationary)?;
    let bias = mean_gyro(&imu, &seg);
    let ref_idx = pick_reference(initial, p)?;
    let per_lidar = group_scans(scans, initial);
    let mut rig = initial.clone();
    let mut reports = Vec::new();
    let still: Vec<Vec<&LidarScan>> = per_lidar
        .iter()
        .zip(&initial.lidars)
        .map(|(s, l)| still_frames(s, l.time_offset_s, &seg, p.segment_margin_s))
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
    let body_from_ref = initial.lidars[ref_idx].body_from_lidar;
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
    if p.estimate_time_offsets {
        let track = GyroTrack::new(&imu, &bias);
        for (k, l) in initial.lidars.iter().enumerate() {
            let body_from_lidar = rig.lidars[k].body_from_lidar;
            let off0 = l.time_offset_s;
            let moving = |s: &ScanTimes| !inside(&seg, s.span_imu_s(off0), -p.segment_margin_s);
            let est = time_offset::estimate(
                &l.name,
                &per_lidar[k],
                &body_from_lidar,
                &track,
                &moving,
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
        reference_lidar: initial.lidars[ref_idx].name.clone(),
        stationary_start_s: seg.start.as_secs_f64(),
        stationary_end_s: seg.end.as_secs_f64(),
        gyro_bias_rad_s: [bias.x, bias.y, bias.z],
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

/// Scans per rig LiDAR (by `SensorId` = index), sorted by first point time.
fn group_scans<'a>(scans: &'a [LidarScan], rig: &Rig) -> Vec<Vec<&'a LidarScan>> {
    let mut out: Vec<Vec<&LidarScan>> = vec![Vec::new(); rig.lidars.len()];
    for s in scans {
        if let Some(v) = out.get_mut(usize::from(s.sensor.0))
            && !s.points.is_empty()
        {
            v.push(s);
        }
    }
    for v in &mut out {
        v.sort_by_key(|s| s.points.first().map_or(s.header_stamp, |p| p.t));
    }
    out
}

fn still_frames<'a>(
    scans: &[&'a LidarScan],
    offset_s: f64,
    seg: &Segment,
    margin: f64,
) -> Vec<&'a LidarScan> {
    scans
        .iter()
        .filter(|s| span_imu(s, offset_s).is_some_and(|sp| inside(seg, sp, margin)))
        .copied()
        .collect()
}
