//! The per-sweep pipeline, in the order of the paper's Fig. 2: split-and-merge sweeps, IMU
//! prediction, per-point deskew, feature extraction per LiDAR, bad-frame rejection and merge,
//! scan-to-map odometry, keyframes and maps. Every stage is one call; the math lives in the
//! stage modules.
//!
//! Five threads, each fed in order through a bounded queue: `reader` (decode and sync),
//! `front_end` (deskew, features, merge; with `[deskew] state_lag_sweeps > 0` one sweep ahead,
//! deskewing from a lagged state that the estimator corrects), the estimator here (prediction,
//! registration, sliding window, local map, whose rebuilds it may hand to the pool) and
//! `back_end` (global map) with its `loops` thread (loop closure). Only the motion state flows
//! back, to the front end, always the state after a fixed earlier sweep, and a rebuilt local
//! map serves from a fixed sweep on: the outputs do not depend on how the threads interleave.
//! The front end's and the estimator's per-sweep steps each run on a worker of the pool
//! (`rayon::scope`), where their parallel loops are forked rather than each handed over from a
//! thread outside the pool (about 20 us apiece here); the background threads' work stays off
//! the workers' own stacks (there it delayed the sweep-to-sweep chain: docs/benchmarks.md,
//! twenty-ninth session).

mod back_end;
mod front_end;
pub mod mapping;
pub mod motion;
mod reader;
pub mod report;

use crate::bag::SensorStream;
use crate::calib::{LidarCalib, Rig, SensorId};
use crate::config::Config;
use crate::decode::{self, ImuSample};
use crate::deskew::MotionTable;
use crate::error::{Error, Result};
use crate::features::FeatureSet;
use crate::geom::Pose;
use crate::graph::{LoopClosure, LoopReport};
use crate::imu::{ImuMeasurement, initialize};
use crate::keyframe::KeyframeSelector;
use crate::merge::MergedFrame;
use crate::odometry::{
    LocalMap, OdometryMode, ScanToMapResult, SlidingWindow, WindowReport, scan_to_map,
};
use crate::report::Reporter;
use crate::sync::Sweep;
use crate::time::Stamp;
use back_end::{BackEnd, KeyframeJob};
use front_end::{MotionStates, PreparedSweep};
use mapping::GlobalMap;
use motion::{MotionModel, Prediction};
use report::{FrameReport, RunStatus, StageTimings, Stopwatch};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError, channel, sync_channel};

/// What to run (CLI options, not tuning).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Names of the rig LiDARs to use (`None`: all).
    pub lidars: Option<Vec<String>>,
    /// Ignore the IMU even when the rig has one.
    pub no_imu: bool,
    /// Stop after this many sweeps.
    pub max_sweeps: Option<usize>,
    /// No loop closure (the paper's Table II setting), whatever `[loops] enabled` says.
    pub no_loops: bool,
}

/// Everything a run produces; `output` writes it.
#[derive(Debug)]
pub struct RunOutput {
    /// The rig actually used (after `RunOptions::lidars`), with `SensorId`s as in the map.
    pub rig: Rig,
    /// One body pose per sweep, stamped at the sweep end.
    pub trajectory: Vec<(Stamp, Pose)>,
    pub map: GlobalMap,
    pub frames: Vec<FrameReport>,
    /// Busy time per stage, summed over the run's threads.
    pub timings: StageTimings,
    /// Wall-clock seconds of the whole run (its threads overlap, so this is less than the sum
    /// of the stage times). Reported, never used.
    pub wall_s: f64,
    pub status: RunStatus,
    /// Loop closure (`None` when switched off); `trajectory` and `map` are already corrected.
    pub loops: Option<LoopReport>,
}

/// Runs the whole recording. `progress` receives the fraction of the bag's time span done.
///
/// The threads of the module docs, each seeing the sweeps in order, so the output does not
/// depend on how they interleave: the reader (decode and sync, [`reader`]), the front end
/// ([`front_end`]), the estimator (this thread: the per-sweep pipeline) and the back end (global
/// map and, on a thread of its own, loop closure: [`back_end`]).
pub fn run(
    stream: &SensorStream,
    config: &Config,
    options: &RunOptions,
    reporter: &mut Reporter,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput> {
    let mut wall = Stopwatch::start();
    let (rig, id_map) = select_lidars(stream.rig(), options)?;
    let motion = motion_model(stream, &rig, config, options, reporter)?;
    let loops = (config.loops.enabled && !options.no_loops)
        .then(|| LoopClosure::new(&config.loops, &config.graph));
    let back_end = BackEnd::new(GlobalMap::new(&config.map), loops);
    let mut pipeline = Pipeline::new(rig, config, motion);
    let span = stream_span(stream);
    let reader_rig = pipeline.rig.clone();
    let front_rig = pipeline.rig.clone();
    let back_rig = pipeline.rig.clone();
    let (state_tx, after_each_sweep) = channel();
    let states = MotionStates {
        initial: pipeline.motion.clone(),
        after_each_sweep,
    };
    let (read, front, back, estimated) = std::thread::scope(|scope| {
        let named = |name: &str| std::thread::Builder::new().name(format!("mmslam-{name}"));
        let (sweep_tx, sweeps) = sync_channel(reader::SWEEP_QUEUE);
        let reader = named("reader").spawn_scoped(scope, || {
            reader::read_sweeps(stream, &reader_rig, &id_map, config, sweep_tx)
        });
        let (frame_tx, frames) = sync_channel(front_end::FRAME_QUEUE);
        let front = named("front-end").spawn_scoped(scope, move || {
            front_end::prepare_sweeps(&front_rig, config, states, sweeps, frame_tx)
        });
        let (keyframe_tx, keyframes) = sync_channel(back_end::KEYFRAME_QUEUE);
        let back =
            named("back-end").spawn_scoped(scope, move || back_end.run(&back_rig, keyframes));
        let estimated = match (&reader, &front, &back) {
            (Ok(_), Ok(_), Ok(_)) => estimate(
                &mut pipeline,
                frames,
                &state_tx,
                &keyframe_tx,
                options,
                span,
                reporter,
                progress,
            ),
            _ => Err(Error::Internal("could not start the run's threads".into())),
        };
        drop(keyframe_tx);
        drop(state_tx);
        (
            joined(reader, "reader"),
            joined(front, "front-end"),
            joined(back, "back-end"),
            estimated,
        )
    });
    let read = read?;
    let front = front?;
    let back = back?;
    // An estimator error first: a front or back end that stopped early because of it says
    // less. A front-end error (a sweep's IMU) ended the estimator's input early.
    estimated?;
    let front = front?;
    let back = back?;
    reporter.extend(read.sync);
    reporter.extend(read.decode);
    reporter.extend(front.reporter);
    reporter.extend(back.reporter);
    for t in [&read.timings, &front.timings, &back.timings] {
        pipeline.timings.add(t);
    }
    let mut output = pipeline.finish(back.map, back.loops);
    output.wall_s = wall.lap();
    Ok(output)
}

/// The result of a run thread, or an error when it could not start or panicked.
fn joined<T>(
    handle: std::io::Result<std::thread::ScopedJoinHandle<'_, T>>,
    what: &str,
) -> Result<T> {
    handle
        .ok()
        .and_then(|h| h.join().ok())
        .ok_or_else(|| Error::Internal(format!("the {what} thread failed")))
}

/// The estimator's loop: every sweep from the reader through the per-sweep pipeline, keyframes
/// on to the back end. Returns when the reader is done, `max_sweeps` is reached or a stage
/// fails (dropping `sweeps` then stops the reader).
#[allow(clippy::too_many_arguments)]
fn estimate(
    pipeline: &mut Pipeline<'_>,
    prepared: Receiver<PreparedSweep>,
    states: &Sender<MotionModel>,
    keyframes: &SyncSender<KeyframeJob>,
    options: &RunOptions,
    span: Option<(Stamp, Stamp)>,
    reporter: &mut Reporter,
    progress: &mut dyn FnMut(f64),
) -> Result<()> {
    for p in prepared {
        if let Some((a, b)) = span {
            progress(p.sweep.end.secs_since(a) / b.secs_since(a).max(1e-9));
        }
        // The front end deskews later sweeps from the state after this one (it may have
        // stopped: ignored); `process` hands it over as soon as it is final. On a worker of
        // the pool (nothing in it blocks: the state's channel is unbounded), where its stages'
        // parallel loops are forked instead of each handed over from this thread.
        let job = rayon::scope(|_| {
            pipeline.process(p, reporter, |motion| {
                let _ = states.send(motion.clone());
            })
        })?;
        if let Some(job) = job
            && keyframes.send(job).is_err()
        {
            // The back end stopped: its error is reported by the caller.
            return Ok(());
        }
        if options
            .max_sweeps
            .is_some_and(|m| pipeline.frames.len() >= m)
        {
            break;
        }
    }
    if let Some(job) = pipeline.close_recording()? {
        // A back end that stopped reports its own error.
        let _ = keyframes.send(job);
    }
    Ok(())
}

/// The newest sweep when it was not a keyframe (kept until the next one arrives).
struct PendingSweep {
    sweep: Sweep,
    frame: MergedFrame,
    correction: Option<MotionTable>,
}

/// The result of a job given to `rayon::spawn`. On a worker of the pool (where `estimate` runs
/// each sweep's step, `rayon::scope`; with one thread the only worker) it runs the pool's
/// pending jobs meanwhile, the spawned one among them, instead of blocking the thread that may
/// be the one to run it; elsewhere, or once nothing is left to run here (the job then runs on
/// another worker), it blocks. `None` when the job died.
fn wait_in_pool<T>(result: &Receiver<T>) -> Option<T> {
    loop {
        match result.try_recv() {
            Ok(v) => return Some(v),
            Err(TryRecvError::Disconnected) => return None,
            Err(TryRecvError::Empty) => {}
        }
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            return result.recv().ok();
        }
    }
}

/// A local map being built in the background with the keyframe of sweep `sweep`.
struct NextMap {
    sweep: usize,
    map: Receiver<LocalMap>,
}

/// The stateful per-sweep part of a run.
struct Pipeline<'a> {
    config: &'a Config,
    rig: Rig,
    motion: MotionModel,
    /// The map sweeps are registered against, and the one being built with the newest
    /// keyframe (`[local_map] background_rebuild`); a map replaced keeps its buffers for the
    /// next build.
    local_map: LocalMap,
    next_map: Option<NextMap>,
    spare_map: Option<LocalMap>,
    /// The sliding window (window mode with an IMU), and the IMU samples since its newest
    /// keyframe.
    window: Option<SlidingWindow>,
    imu_since_keyframe: Vec<ImuMeasurement>,
    keyframes: KeyframeSelector,
    trajectory: Vec<(Stamp, Pose)>,
    frames: Vec<FrameReport>,
    timings: StageTimings,
    /// The last sweep if it was not a keyframe: the end of the recording makes it one.
    pending: Option<PendingSweep>,
}

impl<'a> Pipeline<'a> {
    fn new(rig: Rig, config: &'a Config, motion: MotionModel) -> Self {
        let window = motion
            .imu_model()
            .filter(|_| config.odometry.mode == OdometryMode::Window)
            .map(|(g, noise)| {
                let range_sigma_m = rig.lidars.iter().map(|l| l.range_sigma_m).collect();
                SlidingWindow::new(&config.window, &config.local_map, g, noise, range_sigma_m)
            });
        Pipeline {
            config,
            motion,
            local_map: LocalMap::new(&config.local_map),
            next_map: None,
            spare_map: None,
            window,
            imu_since_keyframe: Vec::new(),
            keyframes: KeyframeSelector::new(&config.keyframes),
            trajectory: Vec::new(),
            frames: Vec::new(),
            timings: StageTimings::default(),
            pending: None,
            rig,
        }
    }

    /// One sweep (paper Fig. 2, left to right, from the merged frame on; the stages before it
    /// ran in `front_end`); a keyframe comes back for the back end (global map and loop
    /// closure). `state_final` receives the motion state after the sweep as soon as nothing
    /// changes it any more: before a keyframe enters the local map, so that the front end
    /// prepares the next sweep while the local map is rebuilt (the same state either way).
    fn process(
        &mut self,
        prepared: PreparedSweep,
        reporter: &mut Reporter,
        state_final: impl FnOnce(&MotionModel),
    ) -> Result<Option<KeyframeJob>> {
        // deskewed, features extracted and merged by `front_end`
        let PreparedSweep {
            sweep,
            features,
            mut frame,
            deskewed_with,
        } = prepared;
        let mut clock = Stopwatch::start();
        let prediction = self.motion.predict(&sweep)?;
        let correction = self.redeskew(&sweep, &mut frame, &deskewed_with)?;
        self.timings.deskew_s += clock.lap();
        // the map with the last keyframe serves from the second sweep after it
        let index = self.frames.len();
        let due = self.next_map.as_ref().is_some_and(|n| index >= n.sweep + 2);
        if due || self.local_map.is_empty() {
            self.settle_map()?;
        }
        self.timings.mapping_s += clock.lap();
        let mut estimate = self.register(&frame, &prediction);
        self.buffer_imu(&prediction);
        self.correct_motion(&sweep, &frame, &prediction, &mut estimate)?;
        self.timings.odometry_s += clock.lap();
        let (keyframe, window) = self.select_keyframe(&sweep, &frame, &mut estimate)?;
        state_final(&self.motion);
        if keyframe {
            self.settle_map()?;
            if self.config.local_map.background_rebuild {
                let build = self.local_map.with_keyframe(
                    self.spare_map.take(),
                    &estimate.world_from_body,
                    &frame,
                );
                let (tx, map) = channel();
                rayon::spawn(move || {
                    // the receiver is gone only when the run stopped
                    let _ = tx.send(build());
                });
                self.next_map = Some(NextMap {
                    sweep: self.frames.len(),
                    map,
                });
            } else {
                self.local_map.insert(&estimate.world_from_body, &frame);
            }
        }
        self.timings.mapping_s += clock.lap();
        self.record(&sweep, &features, &frame, &estimate, keyframe, reporter);
        self.record_state(window);
        if !keyframe {
            self.pending = Some(PendingSweep {
                sweep,
                frame,
                correction,
            });
            return Ok(None);
        }
        self.pending = None;
        Ok(Some(KeyframeJob {
            sweep,
            correction,
            world_from_body: estimate.world_from_body,
        }))
    }

    /// The end of the recording is a keyframe, like its start: the last sweep, when it was
    /// not one (and was matched), is refined in the sliding window (window mode) and goes to
    /// the back end, so that the final loop query (`LoopClosure::finish`) ties the end of the
    /// trajectory to the start instead of leaving it attached to an earlier keyframe by
    /// odometry.
    fn close_recording(&mut self) -> Result<Option<KeyframeJob>> {
        let Some(last) = self.pending.take() else {
            return Ok(None);
        };
        let matched = self.frames.last().is_some_and(|f| !f.lost && !f.keyframe);
        let Some(&(_, mut world_from_body)) = self.trajectory.last().filter(|_| matched) else {
            return Ok(None);
        };
        let window = self.refine_keyframe(&last.sweep, &last.frame, &mut world_from_body)?;
        if let Some(t) = self.trajectory.last_mut() {
            t.1 = world_from_body;
        }
        if let Some(f) = self.frames.last_mut() {
            f.keyframe = true;
        }
        if window.is_some() {
            self.record_state(window);
        }
        Ok(Some(KeyframeJob {
            sweep: last.sweep,
            correction: last.correction,
            world_from_body,
        }))
    }

    /// The front end deskewed from a lagged state (`front_end`): the merged frame's points
    /// move to where the deskew from the current state puts them, so the registration sees
    /// the same deskew as without the lag (the lagged one only chose the features). The
    /// correction comes back for the sweep's full points (applied by the back end, for
    /// keyframes). `None` without a lag: the front end used this state.
    fn redeskew(
        &self,
        sweep: &Sweep,
        frame: &mut MergedFrame,
        deskewed_with: &MotionTable,
    ) -> Result<Option<MotionTable>> {
        if self.config.deskew.state_lag_sweeps == 0 {
            return Ok(None);
        }
        let exact = self.motion.deskew_table(sweep, &[], &self.config.deskew)?;
        let correction = exact.relative_to(deskewed_with);
        for p in frame.edges.iter_mut().chain(frame.planes.iter_mut()) {
            p.xyz = correction
                .end_from_body_at(p.t)
                .transform_point(&p.xyz.into())
                .coords;
        }
        Ok(Some(correction))
    }

    /// Makes the map being built in the background (if any) the one sweeps are registered
    /// against, waiting for it.
    fn settle_map(&mut self) -> Result<()> {
        let Some(next) = self.next_map.take() else {
            return Ok(());
        };
        let map = wait_in_pool(&next.map)
            .ok_or_else(|| Error::Internal("the local-map rebuild failed".into()))?;
        self.spare_map = Some(std::mem::replace(&mut self.local_map, map));
        Ok(())
    }

    /// Scan-to-map against the local map; the first sweep only seeds the map.
    fn register(&self, frame: &MergedFrame, prediction: &Prediction) -> ScanToMapResult {
        if self.local_map.is_empty() {
            return unmatched(prediction.world_from_body);
        }
        scan_to_map(
            frame,
            &self.local_map,
            &prediction.world_from_body,
            &self.config.scan_to_map,
        )
    }

    /// Keyframe decision; a keyframe is refined in the sliding window (window mode). The
    /// caller then adds it to the local map (and, through the back end, the global map).
    fn select_keyframe(
        &mut self,
        sweep: &Sweep,
        frame: &MergedFrame,
        est: &mut ScanToMapResult,
    ) -> Result<(bool, Option<WindowReport>)> {
        let lost = !self.local_map.is_empty() && est.num_edge_matches + est.num_plane_matches == 0;
        if lost {
            return Ok((false, None));
        }
        let keyframe = self
            .keyframes
            .offer(sweep.end, &est.world_from_body, est.min_eigenvalue)
            .is_some();
        let mut window = None;
        if keyframe {
            window = self.refine_keyframe(sweep, frame, &mut est.world_from_body)?;
        }
        Ok((keyframe, window))
    }

    /// The state at the sweep end: in window mode the IMU-propagated velocity from the newest
    /// window keyframe with the refined pose (differencing two scan-to-map poses 0.1 s apart
    /// amplifies their centimetre noise into dm/s); otherwise the motion model's own update.
    fn correct_motion(
        &mut self,
        sweep: &Sweep,
        frame: &MergedFrame,
        prediction: &Prediction,
        est: &mut ScanToMapResult,
    ) -> Result<()> {
        let refined = match &self.window {
            Some(w) => w.refine_frame(
                sweep.end,
                frame,
                &self.local_map,
                &est.world_from_body,
                &self.imu_since_keyframe,
            )?,
            None => None,
        };
        match refined {
            Some(state) => {
                est.world_from_body = state.world_from_body;
                self.motion.set_state(sweep.end, state);
            }
            None => self.motion.correct(sweep, prediction, &est.world_from_body),
        }
        Ok(())
    }

    /// Keeps the IMU samples since the newest keyframe (sweeps' sample sets may overlap).
    fn buffer_imu(&mut self, prediction: &Prediction) {
        let last = self.imu_since_keyframe.last().map(|m| m.t);
        let newer = prediction
            .imu
            .iter()
            .filter(|m| last.is_none_or(|l| m.t > l));
        self.imu_since_keyframe.extend(newer.copied());
    }

    /// The sliding-window update for a new keyframe (paper eq. 9): its state enters the
    /// window, the window is solved, and the refined newest state becomes both this sweep's
    /// pose and the start of the next IMU prediction.
    fn refine_keyframe(
        &mut self,
        sweep: &Sweep,
        frame: &MergedFrame,
        world_from_body: &mut Pose,
    ) -> Result<Option<WindowReport>> {
        let (Some(window), Some((t, initial))) = (self.window.as_mut(), self.motion.state()) else {
            return Ok(None);
        };
        let mut clock = Stopwatch::start();
        let report = window.push(
            t.max(sweep.end),
            frame,
            initial,
            &self.imu_since_keyframe,
            &self.local_map,
        )?;
        if let Some((t, state)) = window.latest() {
            self.motion.set_state(t, state);
            self.motion.set_gravity(window.gravity());
            *world_from_body = state.world_from_body;
            let keep_from = self.imu_since_keyframe.partition_point(|m| m.t < t);
            self.imu_since_keyframe.drain(..keep_from.saturating_sub(1));
        }
        self.timings.window_s += clock.lap();
        Ok(Some(report))
    }

    fn record(
        &mut self,
        sweep: &Sweep,
        features: &[FeatureSet],
        frame: &MergedFrame,
        est: &ScanToMapResult,
        keyframe: bool,
        reporter: &mut Reporter,
    ) {
        let first = self.frames.is_empty();
        let report = FrameReport::new(sweep, features, frame, est, keyframe, first);
        if report.degenerate {
            reporter.warn(
                "degenerate",
                None,
                Some(sweep.end),
                format!(
                    "LiDAR constraints are degenerate in {} direction(s) (min eigenvalue {:.2e}); \
                     those directions follow the motion prediction",
                    est.degenerate_directions, est.min_eigenvalue
                ),
            );
        }
        if report.lost {
            reporter.warn(
                "lost",
                None,
                Some(sweep.end),
                "no map correspondences: the pose is the motion prediction only",
            );
        }
        self.trajectory.push((sweep.end, est.world_from_body));
        self.frames.push(report);
    }

    /// Velocity and bias estimates (and the window update) into the newest frame report.
    fn record_state(&mut self, window: Option<WindowReport>) {
        let state = self.motion.state();
        if let Some(f) = self.frames.last_mut() {
            f.velocity = state.map(|(_, s)| s.v_world.into());
            f.bias_gyro = state.map(|(_, s)| s.bias.gyro.into());
            f.bias_accel = state.map(|(_, s)| s.bias.accel.into());
            f.window = window;
        }
    }

    /// The run's output, with the loop correction applied to the trajectory and the map.
    fn finish(mut self, mut map: GlobalMap, loops: Option<LoopClosure>) -> RunOutput {
        let status = RunStatus::from_frames(&self.frames);
        let loops = loops.map(|lc| {
            self.trajectory = lc.rerender(&self.trajectory);
            map.set_poses(&lc.poses());
            lc.report()
        });
        RunOutput {
            loops,
            rig: self.rig,
            trajectory: self.trajectory,
            map,
            frames: self.frames,
            timings: self.timings,
            wall_s: 0.0,
            status,
        }
    }
}

/// The rig restricted to `options.lidars`, and the map from stream sensor ids to the new ids.
fn select_lidars(rig: &Rig, options: &RunOptions) -> Result<(Rig, Vec<Option<SensorId>>)> {
    if let Some(names) = &options.lidars {
        for n in names {
            if rig.lidar_by_name(n).is_none() {
                let known: Vec<&str> = rig.lidars.iter().map(|l| l.name.as_str()).collect();
                return Err(Error::Input(format!(
                    "--lidars names `{n}`, which is not a LiDAR of the rig (known: {})",
                    known.join(", ")
                )));
            }
        }
    }
    let keep = |l: &LidarCalib| options.lidars.as_ref().is_none_or(|n| n.contains(&l.name));
    let mut out = rig.clone();
    out.lidars.clear();
    let mut id_map = vec![None; rig.lidars.len()];
    for l in rig.lidars.iter().filter(|l| keep(l)) {
        let id = SensorId(out.lidars.len() as u8);
        if let Some(slot) = id_map.get_mut(l.id.0 as usize) {
            *slot = Some(id);
        }
        out.lidars.push(LidarCalib { id, ..l.clone() });
    }
    if out.lidars.is_empty() {
        return Err(Error::Input("no LiDAR to run with".into()));
    }
    if options.no_imu {
        out.imu = None;
    }
    Ok((out, id_map))
}

/// IMU model from the quiet start of the recording, or constant velocity without an IMU.
fn motion_model(
    stream: &SensorStream,
    rig: &Rig,
    config: &Config,
    options: &RunOptions,
    reporter: &mut Reporter,
) -> Result<MotionModel> {
    let Some(calib) = rig.imu.as_ref().filter(|_| !options.no_imu) else {
        if !options.no_imu {
            reporter.warn(
                "no_imu",
                None,
                None,
                "no IMU topic: running LiDAR-only with a constant-velocity motion model",
            );
        }
        return Ok(MotionModel::constant_velocity());
    };
    let samples = leading_imu(stream, config.imu_init.search_s, reporter)?;
    if samples.is_empty() {
        reporter.warn(
            "no_imu",
            Some(&calib.topic),
            None,
            "the IMU topic has no valid samples: running LiDAR-only (constant velocity)",
        );
        return Ok(MotionModel::constant_velocity());
    }
    let init = initialize(&samples, calib, &config.imu_init).map_err(|e| {
        Error::Input(format!(
            "{}: topic {}: IMU initialization failed: {e}",
            stream.source().path().display(),
            calib.topic
        ))
    })?;
    if !init.still {
        reporter.warn(
            "imu_init_not_still",
            Some(&calib.topic),
            Some(init.window_start),
            format!(
                "the quietest second of the start moves (gyro std {:.4} rad/s, accel std {:.3} \
                 m/s^2): gravity and gyro bias may be off",
                init.gyro_std_rad_s, init.accel_std_m_s2
            ),
        );
    }
    Ok(MotionModel::inertial(calib, &init))
}

/// The IMU samples of the first `search_s` seconds (a separate pass over the IMU topic only).
fn leading_imu(
    stream: &SensorStream,
    search_s: f64,
    reporter: &mut Reporter,
) -> Result<Vec<ImuSample>> {
    let mut out: Vec<ImuSample> = Vec::new();
    let Some(topic) = stream.resolved().imu_topic else {
        return Ok(out);
    };
    let Some(info) = stream.source().topics().get(topic) else {
        return Ok(out);
    };
    for m in stream.source().messages(&[topic]) {
        let m = m?;
        let s = match decode::decode_imu(&m.data, &info.type_name, &info.encoding) {
            Ok(s) => s,
            Err(e) => {
                reporter.warn(
                    "decode_failed",
                    Some(&info.name),
                    Some(m.log_time),
                    e.to_string(),
                );
                continue;
            }
        };
        if out.first().is_some_and(|f| s.t.secs_since(f.t) > search_s) {
            break;
        }
        if out.last().is_none_or(|l| s.t > l.t) {
            out.push(s);
        }
    }
    Ok(out)
}

/// The result of a sweep that had nothing to match against: the prediction, unmatched.
fn unmatched(world_from_body: Pose) -> ScanToMapResult {
    ScanToMapResult {
        world_from_body,
        iterations: 0,
        converged: false,
        num_edge_matches: 0,
        num_plane_matches: 0,
        num_gated: 0,
        gate_m: 0.0,
        rmse_m: 0.0,
        degenerate: false,
        min_eigenvalue: 0.0,
        degenerate_directions: 0,
        hessian: nalgebra::Matrix6::zeros(),
    }
}

/// First and last log time over all topics.
fn stream_span(stream: &SensorStream) -> Option<(Stamp, Stamp)> {
    let topics = stream.source().topics();
    let a = topics.iter().filter_map(|t| t.first_time).min()?;
    let b = topics.iter().filter_map(|t| t.last_time).max()?;
    Some((a, b))
}
