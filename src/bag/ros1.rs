//! ROS 1 `.bag` files (format 2.0), read with bounds-checked positioned reads: the bag header,
//! chunk headers, index data, connections and chunk infos when the bag is opened, then one
//! chunk at a time (decompressed with `bzip2` / `lz4`, its message records walked here). Nothing
//! maps the file, so resident memory does not grow with the bag (the `rosbag` crate, used
//! before, kept the whole mapped file resident: 638 MB of a 662 MB office bag).

use super::file::RandomAccess;
use super::merge::{Block, BlockLoader};
use super::payload::Payload;
use super::topics::TopicTable;
use super::{BlockSource, Encoding, RawMessage, bag_err, read_claimed};
use crate::error::Result;
use crate::time::Stamp;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MSG_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;
/// Largest decompressed chunk accepted (the claimed size is allocated up front).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// One record: header fields and where its data lies.
struct Rec {
    fields: BTreeMap<String, Vec<u8>>,
    data_off: u64,
    data_len: u64,
    end: u64,
}

impl Rec {
    fn op(&self) -> Option<u8> {
        self.fields.get("op").and_then(|v| v.first().copied())
    }

    fn u32(&self, name: &str) -> Option<u32> {
        let v = self.fields.get(name)?;
        Some(u32::from_le_bytes(v.get(..4)?.try_into().ok()?))
    }

    fn u64(&self, name: &str) -> Option<u64> {
        let v = self.fields.get(name)?;
        Some(u64::from_le_bytes(v.get(..8)?.try_into().ok()?))
    }

    fn time(&self, name: &str) -> Option<Stamp> {
        let v = self.fields.get(name)?;
        Some(ros_time(v.get(..8)?))
    }

    fn str(&self, name: &str) -> Option<String> {
        Some(String::from_utf8_lossy(self.fields.get(name)?).into_owned())
    }
}

fn ros_time(b: &[u8]) -> Stamp {
    let sec = b
        .get(..4)
        .and_then(|s| s.try_into().ok())
        .map(u32::from_le_bytes);
    let nsec = b
        .get(4..8)
        .and_then(|s| s.try_into().ok())
        .map(u32::from_le_bytes);
    Stamp::from_sec_nsec(i64::from(sec.unwrap_or(0)), i64::from(nsec.unwrap_or(0)))
}

/// Calls `f(name, value)` for each `name=value` field of a record header (each prefixed by its
/// u32 length); `None` when the fields are malformed.
fn for_each_field<'h>(h: &'h [u8], mut f: impl FnMut(&'h [u8], &'h [u8])) -> Option<()> {
    let mut p = 0usize;
    while p < h.len() {
        let len = u32::from_le_bytes(h.get(p..p + 4)?.try_into().ok()?) as usize;
        let field = h.get(p + 4..(p + 4).checked_add(len)?)?;
        let eq = field.iter().position(|&c| c == b'=')?;
        f(&field[..eq], &field[eq + 1..]);
        p += 4 + len;
    }
    Some(())
}

/// The fields of a record header as a map.
fn parse_fields(h: &[u8]) -> Option<BTreeMap<String, Vec<u8>>> {
    let mut out = BTreeMap::new();
    for_each_field(h, |name, value| {
        out.insert(String::from_utf8_lossy(name).into_owned(), value.to_vec());
    })?;
    Some(out)
}

fn le_u32(b: &[u8]) -> u32 {
    b.get(..4)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u32::from_le_bytes)
}

/// The record at `pos`, all lengths checked against `limit` (end of its section).
fn record_at(file: &RandomAccess, pos: u64, limit: u64) -> Result<Rec> {
    let bad = |why: &str| bag_err(file.path(), format!("ROS 1 record at byte {pos}: {why}"));
    if pos + 4 > limit {
        return Err(bad("header length cut off"));
    }
    let hlen = u64::from(le_u32(&file.read(pos, 4, "record header length")?));
    if pos + 4 + hlen + 4 > limit {
        return Err(bad(&format!("header length {hlen} runs past byte {limit}")));
    }
    let header = file.read(pos + 4, hlen, "record header")?;
    let fields = parse_fields(&header).ok_or_else(|| bad("malformed header fields"))?;
    let data_len = u64::from(le_u32(&file.read(pos + 4 + hlen, 4, "data length")?));
    let data_off = pos + 8 + hlen;
    let end = data_off + data_len;
    if end > limit {
        return Err(bad(&format!(
            "data length {data_len} runs past byte {limit}"
        )));
    }
    Ok(Rec {
        fields,
        data_off,
        data_len,
        end,
    })
}

/// Per-chunk facts from the chunk section.
#[derive(Default)]
struct ChunkFacts {
    first: Option<Stamp>,
    /// conn id -> (count, first, last)
    conns: BTreeMap<u32, (u64, Stamp, Stamp)>,
}

struct Conn {
    topic: String,
    type_name: String,
}

/// Open one ROS 1 bag.
pub fn open(path: &Path) -> Result<BlockSource> {
    let file = RandomAccess::open(path)?;
    let (start, index_pos) = bag_header(&file)?;
    let chunks = chunk_section(&file, start, index_pos)?;
    let (conns, infos) = index_section(&file, index_pos)?;
    let mut table = TopicTable::default();
    let conn_topic: BTreeMap<u32, usize> = conns
        .iter()
        .map(|(&id, c)| (id, table.intern(&c.topic, &c.type_name, Encoding::Ros1)))
        .collect();
    for facts in chunks.values() {
        for (conn, &(n, a, b)) in &facts.conns {
            if let Some(&t) = conn_topic.get(conn) {
                table.add(t, n, a, b);
            }
        }
    }
    let mut warnings = table.conflict_warnings();
    let (topics, remap) = table.finish();
    let conn_final: BTreeMap<u32, usize> = conn_topic
        .iter()
        .filter_map(|(&c, &t)| remap.get(t).map(|&r| (c, r)))
        .collect();
    // the blocks' own handle: only they read through it, in block order (the digest)
    let block_file = Arc::new(RandomAccess::open(path)?);
    let loader: Arc<dyn BlockLoader> = Arc::new(Ros1Loader {
        file: block_file.clone(),
        conns: conn_final.clone(),
    });
    let blocks = chunks
        .iter()
        .map(|(&pos, f)| {
            let mut present: Vec<usize> = f
                .conns
                .keys()
                .filter_map(|c| conn_final.get(c).copied())
                .collect();
            present.sort_unstable();
            present.dedup();
            Block {
                start: f.first.or(infos.get(&pos).copied()).unwrap_or_default(),
                file: 0,
                key: pos,
                present,
                loader: loader.clone(),
            }
        })
        .collect();
    if chunks.values().any(|f| f.conns.is_empty()) {
        warnings
            .push("some chunks have no index data; they are read to find their messages".into());
    }
    Ok(BlockSource {
        path: path.to_path_buf(),
        format: "ros1 bag".into(),
        topics,
        warnings,
        blocks,
        file: Some(block_file),
        files: vec![path.to_path_buf()],
    })
}

/// Check the magic and bag header; returns (first record after it, index position).
fn bag_header(file: &RandomAccess) -> Result<(u64, u64)> {
    let n = (MAGIC.len() as u64).min(file.len());
    if file.read(0, n, "magic")? != MAGIC {
        return Err(bag_err(
            file.path(),
            "not a ROS 1 bag (no `#ROSBAG V2.0` line)",
        ));
    }
    let rec = record_at(file, MAGIC.len() as u64, file.len())?;
    if rec.op() != Some(OP_BAG_HEADER) {
        return Err(bag_err(file.path(), "first record is not a bag header"));
    }
    let index_pos = rec.u64("index_pos").unwrap_or(0);
    if index_pos == 0 {
        return Err(bag_err(
            file.path(),
            "bag has no index (index_pos 0: recording was interrupted); run `rosbag reindex` on it",
        ));
    }
    if index_pos < rec.end || index_pos > file.len() {
        return Err(bag_err(
            file.path(),
            format!(
                "bag header says the index starts at byte {index_pos}, but the file has {} bytes (truncated?); run `rosbag reindex` on it",
                file.len()
            ),
        ));
    }
    Ok((rec.end, index_pos))
}

/// Walk chunks and their index data in [start, end).
fn chunk_section(file: &RandomAccess, start: u64, end: u64) -> Result<BTreeMap<u64, ChunkFacts>> {
    let mut chunks: BTreeMap<u64, ChunkFacts> = BTreeMap::new();
    let mut last_chunk = None;
    let mut pos = start;
    while pos < end {
        let rec = record_at(file, pos, end)?;
        match rec.op() {
            Some(OP_CHUNK) => {
                check_chunk(file, &rec, pos)?;
                chunks.insert(pos, ChunkFacts::default());
                last_chunk = Some(pos);
            }
            Some(OP_INDEX_DATA) => {
                if let Some(f) = last_chunk.and_then(|c| chunks.get_mut(&c)) {
                    index_data(file, &rec, f)?;
                }
            }
            _ => {}
        }
        pos = rec.end;
    }
    Ok(chunks)
}

fn check_chunk(file: &RandomAccess, rec: &Rec, pos: u64) -> Result<()> {
    let comp = rec.str("compression").unwrap_or_default();
    if !matches!(comp.as_str(), "none" | "bz2" | "lz4") {
        return Err(bag_err(
            file.path(),
            format!(
                "chunk at byte {pos} has unknown compression {comp:?} (expected none, bz2 or lz4)"
            ),
        ));
    }
    let size = u64::from(rec.u32("size").unwrap_or(0));
    let limit = MAX_CHUNK_BYTES.min(rec.data_len.saturating_mul(1024) + (1 << 20));
    let bad_plain = comp == "none" && size != rec.data_len;
    if size > limit || bad_plain {
        return Err(bag_err(
            file.path(),
            format!(
                "chunk at byte {pos} claims {size} uncompressed bytes from {} stored ({comp}): refusing",
                rec.data_len
            ),
        ));
    }
    Ok(())
}

/// IndexData (version 1): `count` entries of (time, offset) for one connection.
fn index_data(file: &RandomAccess, rec: &Rec, f: &mut ChunkFacts) -> Result<()> {
    let conn = rec.u32("conn").unwrap_or(u32::MAX);
    let data = file.read(rec.data_off, rec.data_len, "index data")?;
    let times: Vec<Stamp> = data.chunks_exact(12).map(ros_time).collect();
    if let (Some(&a), Some(&b)) = (times.iter().min(), times.iter().max()) {
        let e = f.conns.entry(conn).or_insert((0, a, b));
        *e = (e.0 + times.len() as u64, e.1.min(a), e.2.max(b));
        f.first = Some(f.first.map_or(a, |x| x.min(a)));
    }
    Ok(())
}

/// Connections and chunk start times from the index section.
fn index_section(
    file: &RandomAccess,
    index_pos: u64,
) -> Result<(BTreeMap<u32, Conn>, BTreeMap<u64, Stamp>)> {
    let mut conns = BTreeMap::new();
    let mut infos = BTreeMap::new();
    let mut pos = index_pos;
    while pos < file.len() {
        let rec = record_at(file, pos, file.len())?;
        match rec.op() {
            Some(OP_CONNECTION) => {
                let data = file.read(rec.data_off, rec.data_len, "connection")?;
                let d = parse_fields(&data).unwrap_or_default();
                let s = |k: &str| d.get(k).map(|v| String::from_utf8_lossy(v).into_owned());
                let topic = rec.str("topic").or_else(|| s("topic")).unwrap_or_default();
                let type_name = s("type").unwrap_or_default();
                conns.insert(
                    rec.u32("conn").unwrap_or(u32::MAX),
                    Conn { topic, type_name },
                );
            }
            Some(OP_CHUNK_INFO) => {
                if let (Some(p), Some(t)) = (rec.u64("chunk_pos"), rec.time("start_time")) {
                    infos.insert(p, t);
                }
            }
            _ => {}
        }
        pos = rec.end;
    }
    Ok((conns, infos))
}

struct Ros1Loader {
    file: Arc<RandomAccess>,
    conns: BTreeMap<u32, usize>,
}

/// A chunk's records start with their header fields; only `op`, `conn` and `time` matter for
/// a message (no per-record map).
struct MsgHeader {
    op: Option<u8>,
    conn: Option<u32>,
    time: Option<Stamp>,
}

fn msg_header(h: &[u8]) -> Option<MsgHeader> {
    let mut out = MsgHeader {
        op: None,
        conn: None,
        time: None,
    };
    for_each_field(h, |name, value| match name {
        b"op" => out.op = value.first().copied(),
        b"conn" if value.len() >= 4 => out.conn = Some(le_u32(value)),
        b"time" if value.len() >= 8 => out.time = Some(ros_time(value)),
        _ => {}
    })?;
    Some(out)
}

impl Ros1Loader {
    /// The chunk record at `key`, decompressed (its structure was checked by `check_chunk`
    /// when the bag was opened; the claimed size is checked again against what came out).
    fn chunk_bytes(&self, key: u64) -> Result<Vec<u8>> {
        let rec = record_at(&self.file, key, self.file.len())?;
        let bad = |why: String| bag_err(self.file.path(), format!("chunk at byte {key}: {why}"));
        if rec.op() != Some(OP_CHUNK) {
            return Err(bad("not a chunk".into()));
        }
        check_chunk(&self.file, &rec, key)?;
        let comp = rec.str("compression").unwrap_or_default();
        let size = rec.u32("size").unwrap_or(0) as usize;
        let stored = self.file.read(rec.data_off, rec.data_len, "chunk data")?;
        let out = match comp.as_str() {
            "none" => stored,
            "bz2" => read_claimed(bzip2::read::BzDecoder::new(stored.as_slice()), size as u64)
                .map_err(|e| bad(format!("corrupt bz2 data: {e}")))?,
            "lz4" => lz4::Decoder::new(stored.as_slice())
                .and_then(|dec| read_claimed(dec, size as u64))
                .map_err(|e| bad(format!("corrupt lz4 data: {e}")))?,
            other => return Err(bad(format!("unknown compression {other:?}"))),
        };
        if out.len() != size {
            return Err(bad(format!(
                "decompressed to {} bytes but its header says {size} ({comp})",
                out.len()
            )));
        }
        Ok(out)
    }
}

impl BlockLoader for Ros1Loader {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let buf = Arc::new(self.chunk_bytes(key)?);
        let corrupt = |p: usize, why: &str| {
            bag_err(
                self.file.path(),
                format!("corrupt chunk at byte {key}: record at chunk offset {p}: {why}"),
            )
        };
        let mut out = Vec::new();
        let mut p = 0usize;
        while p < buf.len() {
            let hlen = le_u32(buf.get(p..).unwrap_or(&[])) as usize;
            let header = p
                .checked_add(4 + hlen)
                .and_then(|e| buf.get(p + 4..e))
                .ok_or_else(|| corrupt(p, "header runs past the chunk"))?;
            let data_at = p + 4 + hlen;
            let dlen = le_u32(buf.get(data_at..).unwrap_or(&[])) as usize;
            let data = data_at
                .checked_add(4 + dlen)
                .filter(|&e| e <= buf.len())
                .map(|e| data_at + 4..e)
                .ok_or_else(|| corrupt(p, "data runs past the chunk"))?;
            let h = msg_header(header).ok_or_else(|| corrupt(p, "malformed header fields"))?;
            if h.op == Some(OP_MSG_DATA) {
                let topic = h.conn.and_then(|c| self.conns.get(&c).copied());
                if let Some(topic) = topic.filter(|&t| wanted.get(t).copied().unwrap_or(false)) {
                    out.push(RawMessage {
                        topic,
                        log_time: h.time.ok_or_else(|| corrupt(p, "message without time"))?,
                        data: Payload::shared(&buf, data.clone()),
                    });
                }
            }
            p = data.end;
        }
        Ok(out)
    }
}
