//! Recorded bags as one message source: MCAP files, ROS 1 `.bag` files, ROS 2 bag folders
//! (`metadata.yaml` with sqlite3 or MCAP storage, split files, zstd per file or per message) and
//! bare `.db3` files.
//!
//! Every container is reduced to a list of [`merge::Block`]s (an MCAP or ROS 1 chunk, a run of
//! unchunked MCAP messages, a key range of a sqlite table) with a time range. Iteration loads a
//! block only when the merge front reaches its start time and k-way merges the loaded blocks, so
//! messages come out in log-time order (ties in file order) while memory holds only the blocks
//! that overlap in time, not the bag. See `docs/formats.md` for what is and is not supported.

mod file;
pub mod mcap;
mod mcap_guard;
pub mod merge;
mod payload;
pub mod roles;
pub mod ros1;
pub mod ros2;
pub(crate) mod sqlite;
pub mod stream;
pub(crate) mod topics;

pub use crate::decode::Encoding;
pub use merge::Messages;
pub use payload::Payload;
pub use roles::{ResolvedTopics, Role, RoleOverrides};
pub use stream::{SensorMsg, SensorStream};

use crate::error::{Error, Result};
use crate::time::Stamp;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One topic of a bag, with statistics gathered when the bag was opened.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TopicInfo {
    pub name: String,
    /// Message type as recorded (`sensor_msgs/PointCloud2` or `sensor_msgs/msg/PointCloud2`).
    pub type_name: String,
    pub encoding: Encoding,
    pub message_count: u64,
    /// Log time of the first and last message (None when the topic has no messages).
    pub first_time: Option<Stamp>,
    pub last_time: Option<Stamp>,
}

impl TopicInfo {
    /// Mean message rate over the topic's time span, Hz (None with fewer than two messages).
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_time?, self.last_time?);
        let span = b.secs_since(a);
        (self.message_count >= 2 && span > 0.0).then(|| (self.message_count - 1) as f64 / span)
    }
}

/// One undecoded message.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Index into [`MessageSource::topics`].
    pub topic: usize,
    pub log_time: Stamp,
    /// The serialized message (shared with its chunk; derefs to `[u8]`).
    pub data: Payload,
}

/// A readable bag (shared with the reader thread of a run, hence `Send + Sync`).
pub trait MessageSource: Send + Sync {
    /// The path that was opened (file or bag folder).
    fn path(&self) -> &Path;
    /// Container format, e.g. `mcap`, `ros1 bag`, `rosbag2 (sqlite3)`.
    fn format(&self) -> &str;
    /// All topics, in a stable order (sorted by name).
    fn topics(&self) -> &[TopicInfo];
    /// Recoverable trouble found while opening (damaged tail, missing index, ...).
    fn warnings(&self) -> &[String];
    /// Messages of the selected topics (indices into `topics()`), in log-time order.
    fn messages(&self, topics: &[usize]) -> Messages<'_>;

    /// From now on, reading the messages also digests the file (a single-file bag): `false`
    /// when this source cannot ([`MessageSource::finish_digest`] then says `None`).
    fn start_digest(&self) -> Result<bool> {
        Ok(false)
    }

    /// The bag file's length and BLAKE3 digest (hex) after [`MessageSource::start_digest`]:
    /// what the reads did not cover is read now.
    fn finish_digest(&self) -> Result<Option<(u64, String)>> {
        Ok(None)
    }

    /// The files the bag consists of, in the order its input digest covers them
    /// ([`crate::output::run::input_digest`]): the opened file, or a rosbag2 folder's
    /// `metadata.yaml` (if it has one) and the storage files it reads, sorted by path. Other
    /// files in the folder are not part of the bag.
    fn files(&self) -> Vec<PathBuf> {
        vec![self.path().to_path_buf()]
    }

    /// Index of a topic by name.
    fn topic_index(&self, name: &str) -> Option<usize> {
        self.topics().iter().position(|t| t.name == name)
    }
}

/// Open a bag by what the path is: a directory with `metadata.yaml` (ROS 2), a `.mcap`, a
/// `.bag` (ROS 1) or a `.db3` file. Files with other extensions are recognised by their magic.
pub fn open(path: &Path) -> Result<Box<dyn MessageSource>> {
    if path.is_dir() {
        return Ok(Box::new(ros2::open_dir(path)?));
    }
    let kind = sniff(path)?;
    Ok(Box::new(match kind {
        Kind::Mcap => mcap::open(path)?,
        Kind::Ros1 => ros1::open(path)?,
        Kind::Sqlite => ros2::open_db3(path)?,
    }))
}

/// A path's extension, or "" (none, or not UTF-8).
pub(crate) fn extension(p: &Path) -> &str {
    p.extension().and_then(|e| e.to_str()).unwrap_or("")
}

enum Kind {
    Mcap,
    Ros1,
    Sqlite,
}

fn sniff(path: &Path) -> Result<Kind> {
    use std::io::Read;
    let mut head = [0u8; 16];
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let n = f.read(&mut head).map_err(|e| Error::io(path, e))?;
    let head = &head[..n];
    if head.starts_with(b"\x89MCAP") {
        return Ok(Kind::Mcap);
    }
    if head.starts_with(b"#ROSBAG") {
        return Ok(Kind::Ros1);
    }
    if head.starts_with(b"SQLite format 3") {
        return Ok(Kind::Sqlite);
    }
    let ext = extension(path);
    Err(bag_err(
        path,
        format!(
            "not a recognised bag: {} bytes, starts with {:02x?} (extension {ext:?}); expected MCAP, ROS 1 bag, sqlite3 or a rosbag2 folder",
            n, head
        ),
    ))
}

/// `Error::Bag` for `path`.
pub(crate) fn bag_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Bag {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Nanoseconds from an unsigned container time, saturating (no container writes times > 2262).
/// Everything a decompressor yields, reading at most one byte past the `claimed` size so that
/// a stream longer than its header says shows up as a size mismatch (the caller compares), and
/// reserving no more than the claim (which the caller has capped).
pub(crate) fn read_claimed(r: impl std::io::Read, claimed: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::with_capacity(usize::try_from(claimed).unwrap_or(0));
    r.take(claimed.saturating_add(1)).read_to_end(&mut out)?;
    Ok(out)
}

pub(crate) fn stamp_u64(t: u64) -> Stamp {
    Stamp(i64::try_from(t).unwrap_or(i64::MAX))
}

/// The generic source every container opens into.
pub struct BlockSource {
    pub(crate) path: PathBuf,
    pub(crate) format: String,
    pub(crate) topics: Vec<TopicInfo>,
    pub(crate) warnings: Vec<String>,
    pub(crate) blocks: Vec<merge::Block>,
    /// The handle the blocks are read through, when the source is one file.
    pub(crate) file: Option<Arc<file::RandomAccess>>,
    /// [`MessageSource::files`], sorted by path.
    pub(crate) files: Vec<PathBuf>,
}

impl MessageSource for BlockSource {
    fn path(&self) -> &Path {
        &self.path
    }
    fn format(&self) -> &str {
        &self.format
    }
    fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }
    fn warnings(&self) -> &[String] {
        &self.warnings
    }
    fn messages(&self, topics: &[usize]) -> Messages<'_> {
        Messages::new(&self.path, &self.blocks, topics, self.topics.len())
    }
    fn files(&self) -> Vec<PathBuf> {
        self.files.clone()
    }
    fn start_digest(&self) -> Result<bool> {
        match &self.file {
            Some(f) => f.start_digest().map(|()| true),
            None => Ok(false),
        }
    }
    fn finish_digest(&self) -> Result<Option<(u64, String)>> {
        match &self.file {
            Some(f) => f.finish_digest(),
            None => Ok(None),
        }
    }
}
