//! The front end of a run, on its own thread: per sweep the deskew motion, the per-point
//! deskew, feature extraction per LiDAR and the merge (paper Fig. 2, up to the merged frame).
//!
//! The deskew needs the motion state the estimator corrected, which would serialize the two.
//! With `[deskew] state_lag_sweeps = lag > 0` the front end deskews sweep `j` from the state
//! after sweep `j - 1 - lag` carried forward with the IMU over the sweeps in between, so it
//! prepares sweep `j` while the estimator registers sweep `j - 1`. That deskew
//! only *chooses* the features: the estimator moves the merged frame's points to where the
//! deskew from the current state puts them (`Pipeline::redeskew`, and the back end does the
//! same for a keyframe's full sweep), so the registration sees the same deskew as without the
//! lag. (Registering points deskewed from the lagged state directly does not work: the
//! velocity is differenced from registered poses, and with the extra sweep of delay in that
//! loop it ran away, ATE 29 cm on the office.) A feature's label depends on its neighbours
//! along the channel, measured within a millisecond of it, or on the sweep's 3D neighbourhood
//! (solid-state planes), where the lagged deskew differs from the current one by the velocity
//! difference times at most one sweep (about a centimetre at 0.1 m/s). `state_lag_sweeps = 0`,
//! the default, waits for the previous sweep's state, outputs identical to a serial run; the
//! estimator hands that state over before it adds a keyframe to the local map, so the front
//! end prepares sweep `j + 1` while the local map takes keyframe `j` (the rebuild is the
//! largest part of a keyframe sweep on the hall). On this 2-core machine a lag of 1 saved about
//! 5 % of the office's wall time (not its CPU time) while its end-to-end error grew 0.65 ->
//! 2.02 cm (corridor and hall improved; docs/benchmarks.md, sixteenth session), so it stays an
//! option for larger machines.
//!
//! Determinism: the state a sweep is deskewed from is fixed by the sweep's index, never by
//! which thread is ahead, so the outputs do not depend on the interleaving.

use super::motion::MotionModel;
use super::report::{StageTimings, Stopwatch};
use crate::calib::Rig;
use crate::config::Config;
use crate::decode::ImuSample;
use crate::deskew::{MotionTable, deskew_points};
use crate::error::Result;
use crate::features::{FeatureSet, extract_features};
use crate::merge::{MergedFrame, merge_features, report_bad_frames};
use crate::report::Reporter;
use crate::sync::Sweep;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, SyncSender};

/// Prepared sweeps waiting for the estimator.
pub(crate) const FRAME_QUEUE: usize = 2;

/// A sweep ready for registration: the deskewed sweep, its features per LiDAR and the merged
/// frame.
pub(crate) struct PreparedSweep {
    pub sweep: Sweep,
    pub features: Vec<FeatureSet>,
    pub frame: MergedFrame,
    /// The motion table the sweep was deskewed with (from the lagged state).
    pub deskewed_with: MotionTable,
}

/// What the front end leaves behind: its warnings (bad frames) and stage times (`deskew_s`,
/// `features_s`, `merge_s`).
pub(crate) struct FrontEndReport {
    pub reporter: Reporter,
    pub timings: StageTimings,
}

/// The front end's inputs besides the sweeps: the estimator's motion model after each sweep
/// (one per sweep, in order) and the model before the first.
pub(crate) struct MotionStates {
    pub initial: MotionModel,
    pub after_each_sweep: Receiver<MotionModel>,
}

/// Prepares every sweep from `sweeps` into `out`; stops when either side hangs up (the reader
/// is done, or the estimator finished or failed). Fails when a sweep's IMU cannot be integrated.
pub(crate) fn prepare_sweeps(
    rig: &Rig,
    config: &Config,
    states: MotionStates,
    sweeps: Receiver<Sweep>,
    out: SyncSender<PreparedSweep>,
) -> Result<FrontEndReport> {
    let mut report = FrontEndReport {
        reporter: Reporter::new(),
        timings: StageTimings::default(),
    };
    let lag = config.deskew.state_lag_sweeps;
    let mut model = states.initial;
    // `model` is the state after sweep `received - 1` (`received` = 0: before the first).
    let mut received = 0usize;
    // IMU samples of the last `lag` sweeps, oldest first.
    let mut recent_imu: VecDeque<Vec<ImuSample>> = VecDeque::new();
    for (j, mut sweep) in sweeps.into_iter().enumerate() {
        // sweep j is deskewed from the state after sweep j - 1 - lag
        let wanted = j.saturating_sub(lag);
        while received < wanted {
            match states.after_each_sweep.recv() {
                Ok(m) => {
                    model = m;
                    received += 1;
                }
                Err(_) => return Ok(report),
            }
        }
        let mut clock = Stopwatch::start();
        let earlier: Vec<ImuSample> = if received == 0 {
            Vec::new()
        } else {
            // the sweeps after the state's: received .. j - 1, at most `lag` of them
            let skip = recent_imu.len().saturating_sub(j - received);
            recent_imu.iter().skip(skip).flatten().copied().collect()
        };
        let table = model.deskew_table(&sweep, &earlier, &config.deskew)?;
        // On a worker of the pool, where the stages' parallel loops are forked instead of each
        // handed over from this thread.
        let (features, frame, [features_s, merge_s]) = rayon::scope(|_| {
            let mut clock = Stopwatch::start();
            deskew_sweep(&mut sweep, rig, &table);
            clock.lap();
            let features = extract(rig, config, &sweep);
            let features_s = clock.lap();
            let frame = merge_features(&features, rig, sweep.end, &config.merge);
            (features, frame, [features_s, clock.lap()])
        });
        // (the deskew's share includes waiting for the worker)
        report.timings.deskew_s += clock.lap() - features_s - merge_s;
        report.timings.features_s += features_s;
        let frame = frame?;
        report_bad_frames(&frame, rig, &mut report.reporter);
        report.timings.merge_s += merge_s + clock.lap();
        if lag > 0 {
            if recent_imu.len() == lag {
                recent_imu.pop_front();
            }
            recent_imu.push_back(sweep.imu.clone());
        }
        let prepared = PreparedSweep {
            sweep,
            features,
            frame,
            deskewed_with: table,
        };
        if out.send(prepared).is_err() {
            break;
        }
    }
    Ok(report)
}

/// Moves every LiDAR's points of `sweep` by the body-frame motion `table` (each in its own
/// LiDAR frame); also the back end's correction of a keyframe's lagged deskew. The LiDARs in
/// one parallel loop (one hand-over to the pool, not one per LiDAR); every point on its own.
pub(super) fn deskew_sweep(sweep: &mut Sweep, rig: &Rig, table: &MotionTable) {
    sweep.lidars.par_iter_mut().for_each(|sp| {
        if let Some(lidar) = rig.lidar(sp.sensor) {
            deskew_points(&mut sp.points, &lidar.body_from_lidar, table);
        }
    });
}

/// Features of every LiDAR in its own frame (in parallel over LiDARs, collected in order).
fn extract(rig: &Rig, config: &Config, sweep: &Sweep) -> Vec<FeatureSet> {
    sweep
        .lidars
        .par_iter()
        .filter_map(|sp| {
            let lidar = rig.lidar(sp.sensor)?;
            Some(extract_features(
                sp.sensor,
                lidar.kind,
                &sp.points,
                &config.features,
            ))
        })
        .collect()
}
