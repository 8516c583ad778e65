//! What a run reports about itself: per-sweep facts (`run.json` `frames`), the overall status,
//! and per-stage wall-clock timings (the only part of a run that is not deterministic; it is
//! kept apart so the rest of `run.json` can be compared byte for byte).

use crate::features::FeatureSet;
use crate::merge::MergedFrame;
use crate::odometry::{ScanToMapResult, WindowReport};
use crate::sync::Sweep;
use crate::time::Stamp;
use serde::Serialize;
use std::time::Instant;

/// Per-LiDAR counts of one sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SensorFrame {
    pub sensor: u8,
    pub points: usize,
    pub edges: usize,
    pub planes: usize,
    /// False when the frame was rejected as bad (solid-state near wall).
    pub merged: bool,
}

/// One sweep's facts.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameReport {
    pub index: u64,
    pub t: Stamp,
    pub duration_s: f64,
    pub sensors: Vec<SensorFrame>,
    pub merged_edges: usize,
    pub merged_planes: usize,
    pub edge_matches: usize,
    pub plane_matches: usize,
    pub iterations: usize,
    pub converged: bool,
    pub rmse_m: f64,
    pub degenerate: bool,
    pub degenerate_directions: usize,
    pub min_eigenvalue: f64,
    /// No correspondences at all: the pose is the prediction.
    pub lost: bool,
    pub keyframe: bool,
    /// Estimated world-frame velocity at the sweep end (m/s), with an IMU.
    pub velocity: Option<[f64; 3]>,
    /// Estimated gyro (rad/s) and accel (m/s^2) biases, with an IMU.
    pub bias_gyro: Option<[f64; 3]>,
    pub bias_accel: Option<[f64; 3]>,
    /// The sliding-window update this keyframe triggered (window mode only).
    pub window: Option<WindowReport>,
}

impl FrameReport {
    pub fn new(
        sweep: &Sweep,
        features: &[FeatureSet],
        frame: &MergedFrame,
        est: &ScanToMapResult,
        keyframe: bool,
        first: bool,
    ) -> FrameReport {
        let sensors = sweep
            .lidars
            .iter()
            .map(|sp| {
                let fs = features.iter().find(|f| f.sensor == sp.sensor);
                let merged = frame
                    .per_sensor
                    .iter()
                    .find(|c| c.sensor == sp.sensor)
                    .is_none_or(|c| c.merged);
                SensorFrame {
                    sensor: sp.sensor.0,
                    points: sp.points.len(),
                    edges: fs.map_or(0, |f| f.edges.len()),
                    planes: fs.map_or(0, |f| f.planes.len()),
                    merged,
                }
            })
            .collect();
        let matches = est.num_edge_matches + est.num_plane_matches;
        FrameReport {
            index: sweep.index,
            t: sweep.end,
            duration_s: sweep.duration_s(),
            sensors,
            merged_edges: frame.edges.len(),
            merged_planes: frame.planes.len(),
            edge_matches: est.num_edge_matches,
            plane_matches: est.num_plane_matches,
            iterations: est.iterations,
            converged: est.converged,
            rmse_m: est.rmse_m,
            degenerate: est.degenerate,
            degenerate_directions: est.degenerate_directions,
            min_eigenvalue: est.min_eigenvalue,
            lost: !first && matches == 0,
            keyframe,
            velocity: None,
            bias_gyro: None,
            bias_accel: None,
            window: None,
        }
    }
}

/// Overall verdict of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunStatus {
    pub sweeps: usize,
    pub keyframes: usize,
    pub degenerate_sweeps: usize,
    pub lost_sweeps: usize,
    pub bad_frames: usize,
    /// `ok`, `degraded` (some degenerate or lost sweeps) or `lost` (more than a quarter of
    /// the sweeps had no correspondences: the trajectory is not trustworthy).
    pub verdict: String,
}

impl RunStatus {
    pub fn from_frames(frames: &[FrameReport]) -> RunStatus {
        let n = frames.len();
        let degenerate = frames.iter().filter(|f| f.degenerate).count();
        let lost = frames.iter().filter(|f| f.lost).count();
        let bad = frames
            .iter()
            .map(|f| f.sensors.iter().filter(|s| !s.merged).count())
            .sum();
        let verdict = if n == 0 || lost * 4 > n {
            "lost"
        } else if degenerate > 0 || lost > 0 {
            "degraded"
        } else {
            "ok"
        };
        RunStatus {
            sweeps: n,
            keyframes: frames.iter().filter(|f| f.keyframe).count(),
            degenerate_sweeps: degenerate,
            lost_sweeps: lost,
            bad_frames: bad,
            verdict: verdict.to_string(),
        }
    }
}

/// Wall-clock seconds per stage, summed over the run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageTimings {
    pub decode_s: f64,
    pub sync_s: f64,
    pub deskew_s: f64,
    pub features_s: f64,
    pub merge_s: f64,
    pub odometry_s: f64,
    /// Sliding-window solves and marginalization (part of the odometry).
    pub window_s: f64,
    pub mapping_s: f64,
    pub loops_s: f64,
    pub output_s: f64,
}

impl StageTimings {
    /// The stage times summed (`window_s` is not added: the window runs inside the odometry
    /// and mapping stages).
    pub fn busy_s(&self) -> f64 {
        self.decode_s
            + self.sync_s
            + self.deskew_s
            + self.features_s
            + self.merge_s
            + self.odometry_s
            + self.mapping_s
            + self.loops_s
            + self.output_s
    }

    /// Adds another thread's stage times.
    pub fn add(&mut self, other: &StageTimings) {
        self.decode_s += other.decode_s;
        self.sync_s += other.sync_s;
        self.deskew_s += other.deskew_s;
        self.features_s += other.features_s;
        self.merge_s += other.merge_s;
        self.odometry_s += other.odometry_s;
        self.window_s += other.window_s;
        self.mapping_s += other.mapping_s;
        self.loops_s += other.loops_s;
        self.output_s += other.output_s;
    }
}

/// Lap timer for [`StageTimings`]. The only wall-clock use in the library: timings are
/// reported, never used to decide anything.
pub struct Stopwatch(Instant);

impl Stopwatch {
    pub fn start() -> Stopwatch {
        Stopwatch(Instant::now())
    }

    /// Seconds since the last lap (or start), and restart.
    pub fn lap(&mut self) -> f64 {
        let now = Instant::now();
        let s = now.duration_since(self.0).as_secs_f64();
        self.0 = now;
        s
    }
}
