//! The back end of a run, on two threads of its own: every keyframe's full deskewed sweep goes
//! into the global map (this thread) and, thinned to a loop-closure cloud, on to loop closure
//! (the `loops` thread). Neither feeds back into the odometry (the loop correction is applied to
//! the trajectory and the map at the end), so running them beside the estimator changes no
//! output: they see the same keyframes in the same order. Loop closure gets a thread of its own
//! because verifying a candidate takes tens of milliseconds: the estimator's queue of full
//! sweeps would fill meanwhile and stop the estimator, while the thinned clouds waiting for
//! loop closure are small.

use super::front_end::deskew_sweep;
use super::mapping::GlobalMap;
use super::report::{StageTimings, Stopwatch};
use crate::calib::Rig;
use crate::deskew::MotionTable;
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::graph::{LoopClosure, LoopParams};
use crate::report::Reporter;
use crate::sync::Sweep;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

/// Keyframes waiting for the back end (each holds its full sweep, a few MB).
pub(crate) const KEYFRAME_QUEUE: usize = 4;

/// Keyframe clouds waiting for loop closure (each a few thousand points, ~100 kB): room for
/// the keyframes of several candidate verifications in a row.
const LOOP_QUEUE: usize = 256;

/// A keyframe for loop closure: its time, odometry pose and thinned body-frame cloud.
struct LoopJob {
    stamp: crate::time::Stamp,
    world_from_body: Pose,
    cloud: Vec<nalgebra::Vector3<f64>>,
}

/// A keyframe for the back end: its deskewed sweep and its odometry pose.
pub(crate) struct KeyframeJob {
    pub sweep: Sweep,
    /// Body-frame correction of the sweep's deskew (`Pipeline::redeskew`), if any.
    pub correction: Option<MotionTable>,
    pub world_from_body: Pose,
}

/// The global map and loop closure after the last keyframe, with their warnings and stage
/// times (`mapping_s`, `loops_s`).
pub(crate) struct BackEnd {
    pub map: GlobalMap,
    pub loops: Option<LoopClosure>,
    pub reporter: Reporter,
    pub timings: StageTimings,
}

impl BackEnd {
    pub(crate) fn new(map: GlobalMap, loops: Option<LoopClosure>) -> BackEnd {
        BackEnd {
            map,
            loops,
            reporter: Reporter::new(),
            timings: StageTimings::default(),
        }
    }

    /// Processes keyframes until the sender hangs up. A map error (spilling keyframe clouds to
    /// disk) ends the run; a failed loop-closure solve is reported, not fatal.
    pub(crate) fn run(mut self, rig: &Rig, jobs: Receiver<KeyframeJob>) -> Result<BackEnd> {
        let Some(lc) = self.loops.take() else {
            self.add_to_map(rig, jobs, None)?;
            return Ok(self);
        };
        let params = lc.params().clone();
        let (loop_tx, loop_jobs) = sync_channel(LOOP_QUEUE);
        let (mapped, closed) = std::thread::scope(|scope| {
            let loops = std::thread::Builder::new()
                .name("mmslam-loops".into())
                .spawn_scoped(scope, move || close_loops(lc, loop_jobs));
            let mapped = match &loops {
                Ok(_) => self.add_to_map(rig, jobs, Some((&params, loop_tx))),
                Err(_) => Err(Error::Internal("could not start the loops thread".into())),
            };
            let closed = loops.ok().and_then(|h| h.join().ok());
            (mapped, closed)
        });
        mapped?;
        let (lc, reporter, loops_s) =
            closed.ok_or_else(|| Error::Internal("the loops thread failed".into()))?;
        self.loops = Some(lc);
        self.reporter.extend(reporter);
        self.timings.loops_s += loops_s;
        Ok(self)
    }

    /// Adds each keyframe to the global map and sends its loop-closure cloud on.
    fn add_to_map(
        &mut self,
        rig: &Rig,
        jobs: Receiver<KeyframeJob>,
        loops: Option<(&LoopParams, SyncSender<LoopJob>)>,
    ) -> Result<()> {
        for mut job in jobs {
            let mut clock = Stopwatch::start();
            if let Some(c) = &job.correction {
                deskew_sweep(&mut job.sweep, rig, c);
            }
            let points = job.sweep.body_points(rig);
            self.map.add_keyframe(&points, &job.world_from_body)?;
            self.timings.mapping_s += clock.lap();
            if let Some((params, tx)) = &loops {
                let next = LoopJob {
                    stamp: job.sweep.end,
                    world_from_body: job.world_from_body,
                    cloud: LoopClosure::keyframe_cloud(params, &points),
                };
                self.timings.loops_s += clock.lap();
                if tx.send(next).is_err() {
                    // the loops thread stopped (it cannot fail before the sender hangs up)
                    break;
                }
            }
        }
        Ok(())
    }
}

/// Offers each keyframe to loop closure until the sender hangs up, then makes the final
/// queries ([`LoopClosure::finish`]). Returns loop closure, its warnings and its time.
///
/// The verifications' parallel loops run on this thread alone (a one-thread pool of its own),
/// not on the run's pool: there their chunks queued in front of the estimator's and the front
/// end's, and the sweep-to-sweep chain waited behind background work. The results do not
/// change (fixed chunks, ordered sums); the hall ran 3 % faster (16.4 s against 16.9 s, mean of
/// four alternating runs), the office within its noise.
fn close_loops(lc: LoopClosure, jobs: Receiver<LoopJob>) -> (LoopClosure, Reporter, f64) {
    match rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build()
    {
        Ok(pool) => pool.install(move || close_loops_on(lc, jobs)),
        Err(_) => close_loops_on(lc, jobs),
    }
}

/// [`close_loops`] in whatever pool the caller runs in.
fn close_loops_on(mut lc: LoopClosure, jobs: Receiver<LoopJob>) -> (LoopClosure, Reporter, f64) {
    let mut reporter = Reporter::new();
    let mut loops_s = 0.0;
    for job in jobs {
        let mut clock = Stopwatch::start();
        match lc.add_keyframe(job.stamp, &job.world_from_body, job.cloud) {
            Ok(Some(rec)) if !rec.accepted => tracing::debug!(
                "loop {} -> {} rejected: {}",
                rec.query,
                rec.candidate,
                rec.reason.as_deref().unwrap_or("")
            ),
            Ok(_) => {}
            Err(e) => reporter.warn("loop_closure", None, Some(job.stamp), e.to_string()),
        }
        loops_s += clock.lap();
    }
    let mut clock = Stopwatch::start();
    if let Err(e) = lc.finish() {
        reporter.warn("loop_closure", None, None, format!("final loop query: {e}"));
    }
    loops_s += clock.lap();
    (lc, reporter, loops_s)
}
