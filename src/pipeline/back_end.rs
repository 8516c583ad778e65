//! The back end of a run, on its own thread: every keyframe's full deskewed sweep goes into the
//! global map and is offered to loop closure. Neither feeds back into the odometry (the loop
//! correction is applied to the trajectory and the map at the end), so running them beside the
//! estimator changes no output: they see the same keyframes in the same order.

use super::front_end::deskew_sweep;
use super::mapping::GlobalMap;
use super::report::{StageTimings, Stopwatch};
use crate::calib::Rig;
use crate::deskew::MotionTable;
use crate::error::Result;
use crate::geom::Pose;
use crate::graph::LoopClosure;
use crate::report::Reporter;
use crate::sync::Sweep;
use std::sync::mpsc::Receiver;

/// Keyframes waiting for the back end (each holds its full sweep, a few MB).
pub(crate) const KEYFRAME_QUEUE: usize = 4;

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
        for mut job in jobs {
            let mut clock = Stopwatch::start();
            if let Some(c) = &job.correction {
                deskew_sweep(&mut job.sweep, rig, c);
            }
            self.map
                .add_keyframe(&job.sweep, rig, &job.world_from_body)?;
            self.timings.mapping_s += clock.lap();
            self.close_loops(&job, rig);
            self.timings.loops_s += clock.lap();
        }
        let mut clock = Stopwatch::start();
        if let Some(lc) = self.loops.as_mut()
            && let Err(e) = lc.finish()
        {
            self.reporter
                .warn("loop_closure", None, None, format!("final loop query: {e}"));
        }
        self.timings.loops_s += clock.lap();
        Ok(self)
    }

    fn close_loops(&mut self, job: &KeyframeJob, rig: &Rig) {
        let Some(lc) = self.loops.as_mut() else {
            return;
        };
        let cloud = lc.keyframe_cloud(&job.sweep, rig);
        match lc.add_keyframe(job.sweep.end, &job.world_from_body, cloud) {
            Ok(Some(rec)) if !rec.accepted => tracing::debug!(
                "loop {} -> {} rejected: {}",
                rec.query,
                rec.candidate,
                rec.reason.as_deref().unwrap_or("")
            ),
            Ok(_) => {}
            Err(e) => self
                .reporter
                .warn("loop_closure", None, Some(job.sweep.end), e.to_string()),
        }
    }
}
