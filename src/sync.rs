//! Split-and-merge time alignment: every LiDAR's points, with their own absolute times moved
//! into the IMU clock by the rig's offsets, are cut into common sweep windows.
//!
//! The first spinning LiDAR defines the windows: window k is `[end_{k-1}, end_k)`, where `end_k`
//! is the latest point time of its k-th scan. Points of the other LiDARs (solid-state frames
//! that start and end anywhere) are queued and split into the window their time falls in.
//! Message stamps are never used to place a point in time (the anchor's defect, see
//! `docs/ARCHITECTURE.md`). IMU samples pass through unshifted (see [`Synchronizer::push_imu`]).
//! Without a spinning LiDAR, or while it is silent, windows of the
//! nominal sweep period are synthesized so the other sensors keep the run alive.
//!
//! A window is emitted once the data watermark (the latest time seen on any sensor) has passed
//! its end by `max_latency_s`, so memory stays bounded by a fraction of a second of data.

use crate::calib::{LidarKind, Rig, SensorId};
use crate::decode::{ImuSample, LidarPoint, LidarScan};
use crate::report::Reporter;
use crate::time::Stamp;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Tuning of the sweep cutter (`[sync]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyncParams {
    /// How long past a window's end (data time) to wait for late points before emitting it.
    pub max_latency_s: f64,
    /// Sweep period used when no spinning LiDAR defines the windows, or while it is silent.
    pub nominal_sweep_s: f64,
    /// After this long without a scan from the window-defining LiDAR, windows are synthesized.
    pub dropout_s: f64,
    /// Scans ending less than this after the previous window end do not open a new window.
    pub min_sweep_s: f64,
}

impl Default for SyncParams {
    fn default() -> Self {
        SyncParams {
            max_latency_s: 0.3,
            nominal_sweep_s: 0.1,
            dropout_s: 0.5,
            min_sweep_s: 0.02,
        }
    }
}

/// One LiDAR's points inside a sweep window: sensor frame, times in the IMU clock.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorPoints {
    pub sensor: SensorId,
    pub points: Vec<LidarPoint>,
}

/// All data of one sweep window `[start, end)` in the IMU clock.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub index: u64,
    pub start: Stamp,
    /// The sweep's reference time: deskew target and trajectory stamp.
    pub end: Stamp,
    /// One entry per rig LiDAR, in `SensorId` order (empty when a sensor had no points).
    pub lidars: Vec<SensorPoints>,
    /// IMU samples bracketing the window: the last one at or before `start` through the first
    /// one at or after `end`, where they exist.
    pub imu: Vec<ImuSample>,
}

impl Sweep {
    pub fn duration_s(&self) -> f64 {
        self.end.secs_since(self.start)
    }

    pub fn num_points(&self) -> usize {
        self.lidars.iter().map(|l| l.points.len()).sum()
    }

    /// Every point of the rig's LiDARs in the body frame, with its range from its LiDAR, in
    /// sweep order (LiDARs, then their points): what the global map and loop closure each take
    /// of a keyframe's sweep, transformed once for both.
    pub fn body_points(&self, rig: &Rig) -> Vec<BodyPoint<'_>> {
        let mut out = Vec::with_capacity(self.num_points());
        for sp in &self.lidars {
            let Some(lidar) = rig.lidar(sp.sensor) else {
                continue;
            };
            out.extend(sp.points.iter().map(|p| {
                let l = nalgebra::Point3::from(p.position());
                BodyPoint {
                    body: (lidar.body_from_lidar * l).coords,
                    range_m: l.coords.norm(),
                    point: p,
                    sensor: sp.sensor,
                }
            }));
        }
        out
    }
}

/// A sweep point in the body frame ([`Sweep::body_points`]).
#[derive(Clone, Copy, Debug)]
pub struct BodyPoint<'a> {
    pub body: nalgebra::Vector3<f64>,
    /// Distance from its LiDAR (m).
    pub range_m: f64,
    pub point: &'a LidarPoint,
    pub sensor: SensorId,
}

/// The stateful cutter. Feed it messages in log-time order, take sweeps as they become ready.
#[derive(Debug)]
pub struct Synchronizer {
    params: SyncParams,
    offsets_ns: Vec<i64>,
    names: Vec<String>,
    primary: Option<SensorId>,
    pending: Vec<PointQueue>,
    ends: VecDeque<Stamp>,
    imu: VecDeque<ImuSample>,
    last_end: Option<Stamp>,
    last_primary_end: Option<Stamp>,
    first_time: Option<Stamp>,
    watermark: Option<Stamp>,
    next_index: u64,
    late_points: Vec<u64>,
}

impl Synchronizer {
    pub fn new(rig: &Rig, params: &SyncParams) -> Self {
        let n = rig.lidars.len();
        Synchronizer {
            params: params.clone(),
            offsets_ns: rig
                .lidars
                .iter()
                .map(|l| secs_to_ns(l.time_offset_s))
                .collect(),
            names: rig.lidars.iter().map(|l| l.name.clone()).collect(),
            primary: rig
                .lidars
                .iter()
                .find(|l| l.kind == LidarKind::Spinning)
                .map(|l| l.id),
            pending: (0..n).map(|_| PointQueue::default()).collect(),
            ends: VecDeque::new(),
            imu: VecDeque::new(),
            last_end: None,
            last_primary_end: None,
            first_time: None,
            watermark: None,
            next_index: 0,
            late_points: vec![0; n],
        }
    }

    /// The LiDAR whose sweeps define the windows, if any.
    pub fn primary(&self) -> Option<SensorId> {
        self.primary
    }

    /// Queues one LiDAR message. Points before the last emitted window are dropped as late.
    pub fn push_lidar(&mut self, scan: LidarScan, reporter: &mut Reporter) {
        let idx = scan.sensor.0 as usize;
        let Some(offset) = self.offsets_ns.get(idx).copied() else {
            reporter.warn(
                "unknown_sensor",
                None,
                Some(scan.header_stamp),
                format!("scan from sensor id {idx}, which the rig does not list; ignored"),
            );
            return;
        };
        let mut kept = scan.points;
        let mut late = 0u64;
        let last_end = self.last_end;
        // the time span of the kept points, in the same pass
        let (mut lo, mut hi) = (Stamp(i64::MAX), Stamp(i64::MIN));
        kept.retain_mut(|p| {
            if !p.xyz.iter().all(|v| v.is_finite()) {
                return false;
            }
            p.t = Stamp(p.t.0.saturating_add(offset));
            if last_end.is_some_and(|e| p.t < e) {
                late += 1;
                return false;
            }
            lo = lo.min(p.t);
            hi = hi.max(p.t);
            true
        });
        if late > 0 {
            self.report_late(idx, late, scan.header_stamp, reporter);
        }
        if kept.is_empty() {
            return;
        }
        self.first_time = Some(self.first_time.map_or(lo, |f| f.min(lo)));
        self.advance_watermark(hi);
        if Some(scan.sensor) == self.primary {
            self.add_primary_end(hi);
        }
        if let Some(queue) = self.pending.get_mut(idx) {
            queue.push(kept, (lo, hi));
        }
    }

    /// Queues one IMU sample (stamps going backwards are dropped with a warning). IMU stamps are
    /// the reference clock; the IMU's own rig offset is applied where samples become
    /// measurements (`imu::to_measurements`), not here.
    pub fn push_imu(&mut self, sample: ImuSample, reporter: &mut Reporter) {
        if let Some(last) = self.imu.back().filter(|last| sample.t <= last.t) {
            reporter.warn(
                "time_backwards",
                Some("imu"),
                Some(sample.t),
                format!(
                    "IMU stamp {} is not after the previous one {}; sample dropped",
                    sample.t, last.t
                ),
            );
            return;
        }
        self.advance_watermark(sample.t);
        self.imu.push_back(sample);
    }

    /// The next sweep whose window has closed, if any.
    pub fn pop_ready(&mut self, reporter: &mut Reporter) -> Option<Sweep> {
        let watermark = self.watermark?;
        let latency = secs_to_ns(self.params.max_latency_s);
        self.synthesize_ends_during_dropout(watermark, reporter);
        let end = *self.ends.front()?;
        if watermark.0 < end.0.saturating_add(latency) {
            return None;
        }
        self.ends.pop_front();
        Some(self.cut(end))
    }

    /// Everything still queued, as sweeps, at the end of the input. A trailing partial window
    /// (no scan of the window-defining LiDAR closed it) is dropped.
    pub fn finish(&mut self, reporter: &mut Reporter) -> Vec<Sweep> {
        let mut out = Vec::new();
        if self.primary.is_none() {
            // Close windows up to the last data so that solid-state-only runs keep their tail.
            if let Some(w) = self.watermark {
                self.synthesize_ends_until(w);
            }
        }
        while let Some(end) = self.ends.pop_front() {
            out.push(self.cut(end));
        }
        let left: usize = self.pending.iter().map(PointQueue::len).sum();
        if left > 0 {
            reporter.warn(
                "trailing_points",
                None,
                self.watermark,
                format!("{left} points after the last complete sweep were not used"),
            );
        }
        out
    }

    fn cut(&mut self, end: Stamp) -> Sweep {
        let start = self.last_end.or(self.first_time).unwrap_or(end);
        let mut lidars = Vec::with_capacity(self.pending.len());
        for (i, queue) in self.pending.iter_mut().enumerate() {
            lidars.push(SensorPoints {
                sensor: SensorId(i as u8),
                points: queue.take_before(end),
            });
        }
        let imu = self.take_imu(start, end);
        self.last_end = Some(end);
        let index = self.next_index;
        self.next_index += 1;
        Sweep {
            index,
            start,
            end,
            lidars,
            imu,
        }
    }

    /// IMU samples bracketing `[start, end]`; keeps the last one before `end` for the next sweep.
    fn take_imu(&mut self, start: Stamp, end: Stamp) -> Vec<ImuSample> {
        while self.imu.len() >= 2 && self.imu.get(1).is_some_and(|s| s.t <= start) {
            self.imu.pop_front();
        }
        let mut out = Vec::new();
        for s in &self.imu {
            out.push(*s);
            if s.t >= end {
                break;
            }
        }
        out
    }

    fn add_primary_end(&mut self, hi: Stamp) {
        let min_gap = secs_to_ns(self.params.min_sweep_s);
        let after = self.ends.back().copied().or(self.last_end);
        if after.is_none_or(|a| hi.0 > a.0.saturating_add(min_gap)) {
            self.ends.push_back(hi);
        }
        self.last_primary_end = Some(hi);
    }

    /// While the window-defining LiDAR is silent (or absent), open windows at the nominal period.
    fn synthesize_ends_during_dropout(&mut self, watermark: Stamp, reporter: &mut Reporter) {
        if !self.ends.is_empty() {
            return;
        }
        let dropout = secs_to_ns(self.params.dropout_s);
        let reference = match self.primary {
            Some(_) => self.last_primary_end,
            None => self.first_time,
        };
        let Some(reference) = reference else {
            return;
        };
        let behind = watermark.0.saturating_sub(reference.0);
        let waiting = match self.primary {
            Some(_) => behind > dropout,
            None => true,
        };
        if !waiting {
            return;
        }
        if let Some(p) = self.primary {
            let name = self.names.get(p.0 as usize).cloned().unwrap_or_default();
            reporter.warn(
                "lidar_dropout",
                Some(&name),
                Some(reference),
                format!(
                    "no scan from {name} for {:.2} s; cutting sweeps at the nominal period",
                    behind as f64 * 1e-9
                ),
            );
            self.last_primary_end = Some(watermark);
        }
        let latency = secs_to_ns(self.params.max_latency_s);
        self.synthesize_ends_until(Stamp(watermark.0 - latency));
    }

    fn synthesize_ends_until(&mut self, limit: Stamp) {
        let period = secs_to_ns(self.params.nominal_sweep_s).max(1);
        let Some(mut t) = self
            .ends
            .back()
            .copied()
            .or(self.last_end)
            .or(self.first_time)
        else {
            return;
        };
        while t.0.saturating_add(period) <= limit.0 {
            t = Stamp(t.0 + period);
            self.ends.push_back(t);
        }
    }

    fn advance_watermark(&mut self, t: Stamp) {
        self.watermark = Some(self.watermark.map_or(t, |w| w.max(t)));
    }

    fn report_late(&mut self, idx: usize, late: u64, stamp: Stamp, reporter: &mut Reporter) {
        if let Some(c) = self.late_points.get_mut(idx) {
            *c += late;
        }
        let name = self.names.get(idx).map(String::as_str).unwrap_or("?");
        reporter.warn(
            "late_points",
            Some(name),
            Some(stamp),
            format!(
                "{late} points of a message stamped {stamp} lie before the last emitted sweep \
                 (time going backwards, or more than max_latency_s late); dropped"
            ),
        );
    }
}

/// One LiDAR's queued points as the messages they came in (arrival order), each with its time
/// span, so cutting a sweep moves whole messages and copies only the ones it splits.
#[derive(Debug, Default)]
struct PointQueue {
    /// (earliest, latest point time, points), never empty.
    chunks: VecDeque<(Stamp, Stamp, Vec<LidarPoint>)>,
    len: usize,
}

impl PointQueue {
    fn push(&mut self, points: Vec<LidarPoint>, (lo, hi): (Stamp, Stamp)) {
        if !points.is_empty() {
            self.len += points.len();
            self.chunks.push_back((lo, hi, points));
        }
    }

    fn len(&self) -> usize {
        self.len
    }

    /// Removes and returns the points before `end`, keeping the queue order of both parts.
    ///
    /// A message that `end` splits is cut at one index when its points are in time order (the
    /// usual case: the solid-state LiDAR's messages straddle sweep ends), with two block
    /// copies; otherwise point by point.
    fn take_before(&mut self, end: Stamp) -> Vec<LidarPoint> {
        // (how many points lie before `end`, whether they are the message's first ones)
        let inside = |(lo, hi, pts): &(Stamp, Stamp, Vec<LidarPoint>)| {
            if *hi < end {
                (pts.len(), true)
            } else if *lo >= end {
                (0, true)
            } else if pts.is_sorted_by_key(|p| p.t) {
                (pts.partition_point(|p| p.t < end), true)
            } else {
                (pts.iter().filter(|p| p.t < end).count(), false)
            }
        };
        let counts: Vec<(usize, bool)> = self.chunks.iter().map(inside).collect();
        let total: usize = counts.iter().map(|c| c.0).sum();
        let mut out = Vec::new();
        let mut rest = VecDeque::with_capacity(self.chunks.len());
        for ((lo, hi, mut pts), (n, leading)) in self.chunks.drain(..).zip(counts) {
            if n == 0 {
                rest.push_back((lo, hi, pts));
            } else if leading {
                let kept = pts.split_off(n);
                if out.is_empty() && n == total {
                    // the only contribution: moved, not copied
                    out = pts;
                } else {
                    out.reserve_exact(total - out.len());
                    out.extend_from_slice(&pts);
                }
                if let (Some(first), Some(last)) = (kept.first(), kept.last()) {
                    rest.push_back((first.t, last.t, kept));
                }
            } else {
                out.reserve_exact(total - out.len());
                let mut kept = Vec::with_capacity(pts.len() - n);
                for p in pts {
                    if p.t < end {
                        out.push(p);
                    } else {
                        kept.push(p);
                    }
                }
                if let Some((lo, hi)) = time_span(&kept) {
                    rest.push_back((lo, hi, kept));
                }
            }
        }
        self.len -= total;
        self.chunks = rest;
        out
    }
}

/// Earliest and latest point time.
fn time_span(points: &[LidarPoint]) -> Option<(Stamp, Stamp)> {
    points.iter().fold(None, |span, p| widen(span, p.t))
}

/// `span` grown to include `t`.
fn widen(span: Option<(Stamp, Stamp)>, t: Stamp) -> Option<(Stamp, Stamp)> {
    Some(span.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))))
}

fn secs_to_ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::Rig;
    use nalgebra::Vector3;

    fn rig(offset_velo_s: f64) -> Rig {
        let text = format!(
            r#"
[sensors.imu]
topic = "/imu"
kind = "imu"
body_from_sensor = {{ translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }}
[sensors.velodyne]
topic = "/v"
kind = "spinning"
time_offset_s = {offset_velo_s}
body_from_sensor = {{ translation = [0.0, 0.0, 0.1], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }}
[sensors.livox]
topic = "/l"
kind = "solid_state"
body_from_sensor = {{ translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }}
"#
        );
        Rig::from_toml_str(&text).unwrap()
    }

    /// Scan with `n` points evenly spaced over `[t0, t1]` (ns).
    fn scan(sensor: u8, t0: i64, t1: i64, n: i64) -> LidarScan {
        let points = (0..n)
            .map(|i| LidarPoint {
                xyz: [1.0, 0.0, 0.0],
                intensity: 0.0,
                t: Stamp(t0 + (t1 - t0) * i / (n - 1)),
                ring: 0,
            })
            .collect();
        LidarScan {
            sensor: SensorId(sensor),
            header_stamp: Stamp(t1),
            points,
        }
    }

    /// Cutting chunked queues equals a stable partition of the concatenated points, for
    /// messages that lie wholly before, wholly after or across the cut, and interleaved ones.
    #[test]
    fn point_queue_cut_is_a_stable_partition() {
        let mut seed = 0x1234_5678_9abc_def1_u64;
        let mut next = |m: i64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % m as u64) as i64
        };
        for round in 0..200 {
            let mut queue = PointQueue::default();
            let mut flat: Vec<LidarPoint> = Vec::new();
            for m in 0..(1 + round % 6) {
                let t0 = m * 40 + next(30);
                let n = 1 + next(20);
                let pts: Vec<LidarPoint> = (0..n)
                    .map(|k| LidarPoint {
                        xyz: [k as f32, m as f32, 0.0],
                        intensity: 0.0,
                        t: Stamp(if round % 3 == 0 {
                            t0 + next(80)
                        } else {
                            t0 + k
                        }),
                        ring: 0,
                    })
                    .collect();
                flat.extend_from_slice(&pts);
                if let Some(span) = time_span(&pts) {
                    queue.push(pts, span);
                }
            }
            for end in [next(300), next(300) + 100, 1000] {
                let end = Stamp(end);
                let want: Vec<LidarPoint> = flat.iter().filter(|p| p.t < end).copied().collect();
                flat.retain(|p| p.t >= end);
                assert_eq!(queue.take_before(end), want, "round {round}");
                assert_eq!(queue.len(), flat.len());
            }
        }
    }

    fn imu(t: i64) -> ImuSample {
        ImuSample {
            t: Stamp(t),
            gyro_rad_s: Vector3::zeros(),
            accel_raw: Vector3::new(0.0, 0.0, 1.0),
        }
    }

    const MS: i64 = 1_000_000;

    /// Feeds 1 s of data: velodyne (id 1) sweeps ending every 100 ms, livox (id 0) frames shifted
    /// by 37 ms, IMU at 200 Hz; returns all sweeps.
    fn run(rig: &Rig, velo_clock_shift: i64) -> Vec<Sweep> {
        let mut s = Synchronizer::new(rig, &SyncParams::default());
        let mut rep = Reporter::new();
        let mut out = Vec::new();
        for k in 0..10i64 {
            for j in 0..20 {
                s.push_imu(imu(k * 100 * MS + j * 5 * MS), &mut rep);
            }
            let t_end = (k + 1) * 100 * MS;
            s.push_lidar(
                scan(
                    1,
                    t_end - 100 * MS + 1 - velo_clock_shift,
                    t_end - velo_clock_shift,
                    101,
                ),
                &mut rep,
            );
            s.push_lidar(
                scan(0, k * 100 * MS + 37 * MS, k * 100 * MS + 137 * MS - 1, 100),
                &mut rep,
            );
            while let Some(sw) = s.pop_ready(&mut rep) {
                out.push(sw);
            }
        }
        out.extend(s.finish(&mut rep));
        out
    }

    #[test]
    fn windows_follow_the_spinning_lidar_and_split_solid_state_frames() {
        let sweeps = run(&rig(0.0), 0);
        assert_eq!(sweeps.len(), 10);
        for (k, sw) in sweeps.iter().enumerate().skip(1) {
            assert_eq!(sw.end, Stamp((k as i64 + 1) * 100 * MS));
            assert_eq!(sw.start, sweeps[k - 1].end);
            let livox = &sw.lidars[0].points;
            assert!(livox.iter().all(|p| p.t >= sw.start && p.t < sw.end));
            // 100 livox points per 100 ms, split across two windows.
            assert!(
                (95..=105).contains(&livox.len()),
                "livox points {}",
                livox.len()
            );
            assert_eq!(sw.lidars[1].points.len(), 101);
            assert!(sw.imu.first().is_some_and(|i| i.t <= sw.start));
        }
    }

    #[test]
    fn clock_offset_moves_points_into_the_imu_clock() {
        // The velodyne clock runs 23 ms behind; the rig says so.
        let sweeps = run(&rig(0.023), 23 * MS);
        assert_eq!(sweeps[3].end, Stamp(400 * MS));
    }

    #[test]
    fn points_before_an_emitted_window_are_dropped_and_reported() {
        let rig = rig(0.0);
        let mut s = Synchronizer::new(&rig, &SyncParams::default());
        let mut rep = Reporter::new();
        s.push_lidar(scan(1, 0, 100 * MS, 11), &mut rep);
        s.push_lidar(scan(1, 100 * MS + 1, 200 * MS, 11), &mut rep);
        s.push_imu(imu(700 * MS), &mut rep);
        assert!(s.pop_ready(&mut rep).is_some());
        s.push_lidar(scan(1, 50 * MS, 60 * MS, 11), &mut rep);
        assert_eq!(rep.count("late_points"), 1);
    }

    #[test]
    fn silent_spinning_lidar_gives_nominal_windows() {
        let rig = rig(0.0);
        let mut s = Synchronizer::new(&rig, &SyncParams::default());
        let mut rep = Reporter::new();
        let mut sweeps = Vec::new();
        s.push_lidar(scan(1, 0, 100 * MS, 11), &mut rep);
        for k in 0..20i64 {
            s.push_lidar(scan(0, k * 100 * MS, (k + 1) * 100 * MS - 1, 50), &mut rep);
            while let Some(sw) = s.pop_ready(&mut rep) {
                sweeps.push(sw);
            }
        }
        assert!(rep.count("lidar_dropout") >= 1);
        assert!(sweeps.len() >= 15, "{} sweeps", sweeps.len());
        assert!(
            sweeps
                .iter()
                .skip(1)
                .all(|sw| (sw.duration_s() - 0.1).abs() < 1e-6)
        );
    }
}
