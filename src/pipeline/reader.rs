//! The reading stage of a run, on its own thread: container blocks, message decoding and
//! split-and-merge sweep synchronization, handing finished sweeps to the estimator in order
//! through a bounded queue (so the bag is still streamed: at most `SWEEP_QUEUE` sweeps wait).
//!
//! Nothing here depends on the estimator's results, so running it ahead of the estimator
//! changes no output: the sweeps are the same and arrive in the same order.

use super::report::{StageTimings, Stopwatch};
use crate::bag::{SensorMsg, SensorStream};
use crate::calib::{Rig, SensorId};
use crate::config::Config;
use crate::report::Reporter;
use crate::sync::{Sweep, Synchronizer};
use std::sync::mpsc::SyncSender;

/// Sweeps decoded ahead of the estimator (each a few MB).
pub(crate) const SWEEP_QUEUE: usize = 4;

/// What the reader leaves behind: its warnings (decoding first, then synchronization) and its
/// stage times (`decode_s`, `sync_s`).
pub(crate) struct ReaderReport {
    pub decode: Reporter,
    pub sync: Reporter,
    pub timings: StageTimings,
}

/// Reads the whole stream into `out`; stops early when the receiver hangs up (the estimator
/// finished or failed).
pub(crate) fn read_sweeps(
    stream: &SensorStream,
    rig: &Rig,
    id_map: &[Option<SensorId>],
    config: &Config,
    out: SyncSender<Sweep>,
) -> ReaderReport {
    let mut report = ReaderReport {
        decode: Reporter::new(),
        sync: Reporter::new(),
        timings: StageTimings::default(),
    };
    let mut sync = Synchronizer::new(rig, &config.sync);
    let mut clock = Stopwatch::start();
    let mut decode = Reporter::new();
    for msg in stream.iter(&mut decode) {
        report.timings.decode_s += clock.lap();
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                report.sync.warn(
                    "bag_read_error",
                    None,
                    None,
                    format!("{e}; the run continues with the messages read before it"),
                );
                break;
            }
        };
        match msg {
            SensorMsg::Imu(s) => sync.push_imu(s, &mut report.sync),
            SensorMsg::Lidar(mut scan) => {
                let Some(id) = id_map.get(scan.sensor.0 as usize).copied().flatten() else {
                    continue;
                };
                scan.sensor = id;
                sync.push_lidar(scan, &mut report.sync);
            }
        }
        while let Some(sweep) = sync.pop_ready(&mut report.sync) {
            report.timings.sync_s += clock.lap();
            if out.send(sweep).is_err() {
                report.decode = decode;
                return report;
            }
            clock.lap();
        }
        report.timings.sync_s += clock.lap();
    }
    report.decode = decode;
    for sweep in sync.finish(&mut report.sync) {
        if out.send(sweep).is_err() {
            break;
        }
    }
    report.timings.sync_s += clock.lap();
    report
}
