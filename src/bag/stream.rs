//! The one entry point the pipeline uses: open a bag, resolve its topics against a rig, and get
//! decoded LiDAR scans and IMU samples in log-time order. A message that fails to decode is
//! reported (`decode_failed`) and skipped; so are stamps going backwards on a topic
//! (`time_backwards`, reported, the message is kept) and clouds without per-point time
//! (`no_point_time`, reported once per topic).

use super::roles::{ResolvedTopics, RoleOverrides, resolve};
use super::{MessageSource, Messages, RawMessage};
use crate::calib::{AccelUnit, Rig, SensorId};
use crate::decode::{self, ImuSample, LidarScan, TimeSource};
use crate::error::{Error, Result};
use crate::report::Reporter;
use crate::time::Stamp;
use std::path::Path;

/// A decoded sensor message.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorMsg {
    Lidar(LidarScan),
    Imu(ImuSample),
}

/// Where a message sits in its bag: the topic (index into [`MessageSource::topics`]) and its
/// position among that topic's messages in log-time order, counting every message (also one
/// that fails to decode). Reading the same bag again gives every message the same key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MsgKey {
    pub topic: usize,
    pub index: u64,
}

/// Says which messages [`SensorStream::iter_keyed`] decodes.
pub type KeepFn<'a> = &'a (dyn Fn(MsgKey) -> bool + Sync);

/// What a topic is decoded as.
#[derive(Clone, Copy, Debug)]
enum Target {
    Lidar(SensorId),
    Imu,
}

/// An opened bag with resolved sensor topics.
pub struct SensorStream {
    source: Box<dyn MessageSource>,
    resolved: ResolvedTopics,
    /// targets[topic index]
    targets: Vec<Option<Target>>,
}

impl SensorStream {
    /// Open `path` and resolve topics (rig file topics, or detection into a fallback rig; flags
    /// override either). Warnings found while opening go to `reporter` (`bag`).
    pub fn open(
        path: &Path,
        rig: Option<&Rig>,
        overrides: &RoleOverrides,
        reporter: &mut Reporter,
    ) -> Result<SensorStream> {
        let source = super::open(path)?;
        for w in source.warnings() {
            reporter.warn("bag", None, None, format!("{}: {w}", path.display()));
        }
        let resolved = resolve(source.as_ref(), rig, overrides)?;
        if resolved.rig_is_fallback {
            reporter.warn(
                "fallback_rig",
                None,
                None,
                "no rig file: using detected topics with identity extrinsics and zero time offsets",
            );
        }
        let mut targets = vec![None; source.topics().len()];
        for &(id, t, _) in &resolved.lidar_topics {
            if let Some(slot) = targets.get_mut(t) {
                *slot = Some(Target::Lidar(id));
            }
        }
        if let Some(slot) = resolved.imu_topic.and_then(|t| targets.get_mut(t)) {
            *slot = Some(Target::Imu);
        }
        Ok(SensorStream {
            source,
            resolved,
            targets,
        })
    }

    pub fn rig(&self) -> &Rig {
        &self.resolved.rig
    }

    pub fn resolved(&self) -> &ResolvedTopics {
        &self.resolved
    }

    pub fn source(&self) -> &dyn MessageSource {
        self.source.as_ref()
    }

    /// All sensor messages in log-time order.
    pub fn iter<'a>(&'a self, reporter: &'a mut Reporter) -> SensorIter<'a> {
        self.iter_filtered(reporter, None)
    }

    /// Sensor messages in log-time order with their [`MsgKey`]. With `keep`, a message whose
    /// key it rejects is skipped before decoding (reading it costs only the container's I/O and
    /// decompression); the bookkeeping warnings then cover the kept messages only.
    pub fn iter_keyed<'a>(
        &'a self,
        reporter: &'a mut Reporter,
        keep: Option<KeepFn<'a>>,
    ) -> KeyedSensorIter<'a> {
        KeyedSensorIter(self.iter_filtered(reporter, keep))
    }

    fn iter_filtered<'a>(
        &'a self,
        reporter: &'a mut Reporter,
        keep: Option<KeepFn<'a>>,
    ) -> SensorIter<'a> {
        let topics: Vec<usize> = (0..self.targets.len())
            .filter(|&i| self.targets[i].is_some())
            .collect();
        SensorIter {
            stream: self,
            messages: self.source.messages(&topics),
            reporter,
            last: vec![None; self.targets.len()],
            warned_time: vec![false; self.targets.len()],
            ready: std::collections::VecDeque::new(),
            pending_error: None,
            counts: vec![0; self.targets.len()],
            keep,
        }
    }

    /// The accelerometer unit: the rig's, or detected from the median norm of the first
    /// `samples` IMU messages when the rig says `auto`.
    pub fn accel_unit(&self, samples: usize) -> Result<AccelUnit> {
        let Some(imu) = &self.resolved.rig.imu else {
            return Err(Error::Input("no IMU topic".into()));
        };
        if imu.accel_unit != AccelUnit::Auto {
            return Ok(imu.accel_unit);
        }
        let info = self
            .resolved
            .imu_topic
            .and_then(|t| Some((t, self.source.topics().get(t)?)));
        let Some((topic, info)) = info else {
            return Err(Error::Input(format!(
                "{}: the rig's IMU topic {} is not in the bag",
                self.source.path().display(),
                imu.topic
            )));
        };
        let mut got = Vec::new();
        for m in self.source.messages(&[topic]).take(samples) {
            let m = m?;
            if let Ok(s) = decode::decode_imu(&m.data, &info.type_name, &info.encoding) {
                got.push(s);
            }
        }
        decode::detect_accel_unit(&got).map_err(|e| {
            Error::Input(format!(
                "{}: topic {}: {e}",
                self.source.path().display(),
                info.name
            ))
        })
    }
}

/// Messages decoded per batch, in parallel; results are then taken in order, so the output
/// (and every warning) is the same for any thread count.
const DECODE_BATCH: usize = 16;

/// One decoded message, or why it failed (library error text), before bookkeeping.
struct Decoded {
    key: MsgKey,
    log_time: Stamp,
    out: std::result::Result<(SensorMsg, Stamp, Option<TimeSource>), String>,
}

/// Iterator of [`SensorMsg`]; see [`SensorStream::iter`].
pub struct SensorIter<'a> {
    stream: &'a SensorStream,
    messages: Messages<'a>,
    reporter: &'a mut Reporter,
    last: Vec<Option<Stamp>>,
    warned_time: Vec<bool>,
    ready: std::collections::VecDeque<Decoded>,
    /// A read error met while filling a batch, returned after the batch's messages.
    pending_error: Option<Error>,
    /// Messages read so far per topic (the next message's [`MsgKey::index`]).
    counts: Vec<u64>,
    keep: Option<KeepFn<'a>>,
}

/// Iterator of [`SensorMsg`] with its [`MsgKey`]; see [`SensorStream::iter_keyed`].
pub struct KeyedSensorIter<'a>(SensorIter<'a>);

/// Decodes one message (no shared state, so batches decode in parallel).
fn decode_one(
    topics: &[super::TopicInfo],
    targets: &[Option<Target>],
    path: &Path,
    m: &RawMessage,
    key: MsgKey,
) -> Option<Decoded> {
    let info = topics.get(m.topic)?;
    let target = targets.get(m.topic).copied().flatten()?;
    let out = match target {
        Target::Imu => decode::decode_imu(&m.data, &info.type_name, &info.encoding)
            .map(|s| (SensorMsg::Imu(s), s.t, None)),
        Target::Lidar(id) => decode::decode_lidar(&m.data, &info.type_name, &info.encoding, id)
            .map(|d| {
                let t = d.scan.header_stamp;
                (SensorMsg::Lidar(d.scan), t, Some(d.time_source))
            }),
    };
    let out = out.map_err(|e| e.into_error(path, &info.name, m.log_time).to_string());
    Some(Decoded {
        key,
        log_time: m.log_time,
        out,
    })
}

impl SensorIter<'_> {
    /// Reads up to [`DECODE_BATCH`] messages and decodes them in parallel. `false` at the end.
    fn refill(&mut self) -> bool {
        use rayon::prelude::*;
        let mut raw = Vec::with_capacity(DECODE_BATCH);
        while raw.len() < DECODE_BATCH {
            match self.messages.next() {
                Some(Ok(m)) => {
                    let Some(count) = self.counts.get_mut(m.topic) else {
                        continue;
                    };
                    let key = MsgKey {
                        topic: m.topic,
                        index: *count,
                    };
                    *count += 1;
                    if self.keep.is_none_or(|keep| keep(key)) {
                        raw.push((m, key));
                    }
                }
                Some(Err(e)) => {
                    self.pending_error = Some(e);
                    break;
                }
                None => break,
            }
        }
        let (topics, targets) = (self.stream.source.topics(), &self.stream.targets[..]);
        let path = self.stream.source.path();
        let decoded: Vec<Option<Decoded>> = raw
            .par_iter()
            .map(|(m, key)| decode_one(topics, targets, path, m, *key))
            .collect();
        self.ready.extend(decoded.into_iter().flatten());
        !raw.is_empty()
    }

    /// Bookkeeping in message order: stamps going backwards, missing point times, decode
    /// failures.
    fn finish(&mut self, d: Decoded) -> Option<(MsgKey, SensorMsg)> {
        // Through the stream reference (not `self`), so the name is borrowed, not copied.
        let stream = self.stream;
        let name = &stream.source.topics().get(d.key.topic)?.name;
        match d.out {
            Ok((msg, stamp, src)) => {
                self.check(d.key.topic, name, stamp, src);
                Some((d.key, msg))
            }
            Err(err) => {
                self.reporter
                    .warn("decode_failed", Some(name), Some(d.log_time), err);
                None
            }
        }
    }

    fn check(&mut self, topic: usize, name: &str, stamp: Stamp, src: Option<TimeSource>) {
        let (Some(last), Some(warned)) =
            (self.last.get_mut(topic), self.warned_time.get_mut(topic))
        else {
            return;
        };
        if let Some(prev) = last.filter(|&p| stamp < p) {
            self.reporter.warn(
                "time_backwards",
                Some(name),
                Some(stamp),
                format!("header stamp {stamp} is earlier than the previous {prev}"),
            );
        }
        *last = Some(stamp);
        if src == Some(TimeSource::HeaderStamp) && !*warned {
            *warned = true;
            self.reporter.warn(
                "no_point_time",
                Some(name),
                Some(stamp),
                "PointCloud2 has no per-point time field: all points get the header stamp (no deskew possible)",
            );
        }
    }
}

impl Iterator for SensorIter<'_> {
    type Item = Result<SensorMsg>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_keyed().map(|r| r.map(|(_, m)| m))
    }
}

impl Iterator for KeyedSensorIter<'_> {
    type Item = Result<(MsgKey, SensorMsg)>;

    fn next(&mut self) -> Option<Self::Item> {
        self.0.next_keyed()
    }
}

impl SensorIter<'_> {
    fn next_keyed(&mut self) -> Option<Result<(MsgKey, SensorMsg)>> {
        loop {
            if let Some(d) = self.ready.pop_front() {
                if let Some(out) = self.finish(d) {
                    return Some(Ok(out));
                }
                continue;
            }
            if let Some(e) = self.pending_error.take() {
                return Some(Err(e));
            }
            if !self.refill() && self.pending_error.is_none() {
                return None;
            }
        }
    }
}
