//! ROS 1 `.bag` files (format 2.0). The `rosbag` crate decompresses chunks (bz2, lz4) and walks
//! their message records; the file structure (bag header, chunk headers, index data,
//! connections, chunk infos) is checked here first with bounds-checked reads, because the crate
//! trusts it: an index position past the end of a truncated file, or an absurd chunk `size`,
//! would otherwise panic or allocate gigabytes inside the crate.

use super::file::RandomAccess;
use super::merge::{Block, BlockLoader};
use super::topics::TopicTable;
use super::{BlockSource, Encoding, RawMessage, bag_err};
use crate::error::Result;
use crate::time::Stamp;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;
/// Largest decompressed chunk accepted (the crate allocates the claimed size up front).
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

/// `name=value` fields of a record header (each prefixed by its u32 length).
fn parse_fields(h: &[u8]) -> Option<BTreeMap<String, Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut p = 0usize;
    while p < h.len() {
        let len = u32::from_le_bytes(h.get(p..p + 4)?.try_into().ok()?) as usize;
        let f = h.get(p + 4..(p + 4).checked_add(len)?)?;
        let eq = f.iter().position(|&c| c == b'=')?;
        out.insert(
            String::from_utf8_lossy(&f[..eq]).into_owned(),
            f[eq + 1..].to_vec(),
        );
        p += 4 + len;
    }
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
    let bag = rosbag::RosBag::new(path).map_err(|e| bag_err(path, e.to_string()))?;
    let loader: Arc<dyn BlockLoader> = Arc::new(Ros1Loader {
        path: path.to_path_buf(),
        bag,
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
    path: std::path::PathBuf,
    bag: rosbag::RosBag,
    conns: BTreeMap<u32, usize>,
}

impl BlockLoader for Ros1Loader {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let err = |e: rosbag::Error| bag_err(&self.path, format!("chunk at byte {key}: {e}"));
        let mut it = self.bag.chunk_records();
        it.seek(key).map_err(err)?;
        let chunk = match it.next() {
            Some(Ok(rosbag::ChunkRecord::Chunk(c))) => c,
            Some(Err(e)) => return Err(err(e)),
            _ => return Err(bag_err(&self.path, format!("byte {key}: not a chunk"))),
        };
        let mut out = Vec::new();
        for m in chunk.messages() {
            if let rosbag::MessageRecord::MessageData(d) = m.map_err(err)? {
                let Some(&topic) = self.conns.get(&d.conn_id) else {
                    continue;
                };
                if wanted.get(topic).copied().unwrap_or(false) {
                    out.push(RawMessage {
                        topic,
                        log_time: super::stamp_u64(d.time),
                        data: d.data.to_vec().into(),
                    });
                }
            }
        }
        Ok(out)
    }
}
