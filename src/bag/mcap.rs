//! MCAP files (`mcap` crate 0.26 for record parsing and chunk decompression).
//!
//! With an intact summary that has chunk indexes, blocks are the indexed chunks and topic
//! statistics come from the message index records (nothing is decompressed at open). Otherwise
//! (no summary, truncated file, unchunked file) the data section is walked record by record:
//! chunks become blocks, runs of unchunked messages become blocks, and a damaged tail ends the
//! walk with a warning, keeping every message before it.

use super::file::RandomAccess;
use super::merge::{Block, BlockLoader};
use super::topics::TopicTable;
use super::{BlockSource, Encoding, Payload, RawMessage, bag_err, read_claimed, stamp_u64};
use crate::error::Result;
use crate::time::Stamp;
use ::mcap::records::{ChunkHeader, Record};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_DATA_END: u8 = 0x0F;
/// Unchunked messages are grouped into blocks of at most this many.
const RUN_MESSAGES: usize = 4096;
/// A chunk may claim at most this uncompressed size (and at most 1024x its compressed size):
/// decompression allocates it up front, so an absurd header must not reach the decompressor.
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Open one MCAP file.
pub fn open(path: &Path) -> Result<BlockSource> {
    let mut table = TopicTable::default();
    let scan = scan(path, &mut table)?;
    let mut warnings = table.conflict_warnings();
    let (topics, remap) = table.finish();
    warnings.extend(scan.warnings.iter().cloned());
    let file = scan.file.clone();
    let blocks = scan.into_blocks(0, &remap);
    Ok(BlockSource {
        path: path.to_path_buf(),
        format: "mcap".into(),
        topics,
        warnings,
        blocks,
        file: Some(file),
        files: vec![path.to_path_buf()],
    })
}

#[derive(Clone, Copy, Debug)]
enum BlockKind {
    /// A chunk record spanning [key, end).
    Chunk { end: u64 },
    /// Top-level records in [key, end) holding unchunked messages.
    Plain { end: u64 },
}

struct PreBlock {
    start: Stamp,
    key: u64,
    kind: BlockKind,
    present: Vec<usize>,
}

/// Channel ids to interned topics, and schema ids to type names, as discovered.
#[derive(Default)]
struct Channels {
    schemas: BTreeMap<u16, String>,
    topics: BTreeMap<u16, usize>,
}

impl Channels {
    fn add_record(&mut self, rec: &Record<'_>, table: &mut TopicTable) {
        match rec {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(c) => {
                let ty = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let idx = table.intern(&c.topic, &ty, Encoding::from_name(&c.message_encoding));
                self.topics.insert(c.id, idx);
            }
            _ => {}
        }
    }
}

/// The result of scanning one file, before topic indices are final.
pub(crate) struct McapScan {
    file: Arc<RandomAccess>,
    channels: BTreeMap<u16, usize>,
    blocks: Vec<PreBlock>,
    pub warnings: Vec<String>,
}

impl McapScan {
    /// Blocks with final topic indices (`remap[interned] = final`), for file `file_no`.
    pub(crate) fn into_blocks(self, file_no: u32, remap: &[usize]) -> Vec<Block> {
        let channels = self
            .channels
            .iter()
            .filter_map(|(&c, &t)| remap.get(t).map(|&r| (c, r)))
            .collect();
        let kinds = self.blocks.iter().map(|b| (b.key, b.kind)).collect();
        let loader: Arc<dyn BlockLoader> = Arc::new(McapLoader {
            file: self.file,
            channels,
            kinds,
        });
        self.blocks
            .into_iter()
            .map(|b| Block {
                start: b.start,
                file: file_no,
                key: b.key,
                present: b
                    .present
                    .iter()
                    .filter_map(|&t| remap.get(t).copied())
                    .collect(),
                loader: loader.clone(),
            })
            .collect()
    }
}

/// Scan `path`, interning its topics into `table`.
pub(crate) fn scan(path: &Path, table: &mut TopicTable) -> Result<McapScan> {
    let file = Arc::new(RandomAccess::open(path)?);
    let head = file.read(0, MAGIC.len().min(file.len() as usize) as u64, "magic")?;
    if head != MAGIC {
        return Err(bag_err(path, "not an MCAP file (bad magic at byte 0)"));
    }
    let mut warnings = Vec::new();
    match read_summary(&file) {
        Ok(Some(s)) if !s.chunk_indexes.is_empty() => {
            if let Some(scan) = indexed_scan(&file, &s, table, &mut warnings)? {
                return Ok(scan);
            }
        }
        Ok(Some(_)) => {}
        Ok(None) => warnings.push(
            "MCAP has no summary section: reading it linearly (slower, reordered in memory)".into(),
        ),
        Err(e) => warnings.push(format!(
            "MCAP summary unreadable ({e}); the file may be truncated: reading it linearly"
        )),
    }
    linear_scan(file, table, warnings)
}

/// The summary via the sans-io reader (positioned reads, no whole-file mapping).
fn read_summary(file: &RandomAccess) -> std::result::Result<Option<::mcap::Summary>, String> {
    use ::mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    check_summary_lengths(file)?;
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(file.len()));
    let mut pos = 0u64;
    while let Some(ev) = reader.next_event() {
        match ev.map_err(|e| e.to_string())? {
            SummaryReadEvent::ReadRequest(n) => {
                let n = (n as u64).min(file.len().saturating_sub(pos));
                let bytes = file.read(pos, n, "summary").map_err(|e| e.to_string())?;
                reader.insert(bytes.len()).copy_from_slice(&bytes);
                reader.notify_read(bytes.len());
                pos += n;
            }
            SummaryReadEvent::SeekRequest(to) => {
                pos = match to {
                    std::io::SeekFrom::Start(p) => p,
                    std::io::SeekFrom::End(d) => file.len().saturating_add_signed(d),
                    std::io::SeekFrom::Current(d) => pos.saturating_add_signed(d),
                };
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Walks the summary section (between the footer's `summary_start` and the footer) and checks
/// every record's length fields before the crate's summary reader parses them.
fn check_summary_lengths(file: &RandomAccess) -> std::result::Result<(), String> {
    // Footer record (opcode, u64 length 20, summary_start, summary_offset_start, crc) + magic.
    const FOOTER: u64 = 9 + 20;
    let Some(footer_at) = file.len().checked_sub(FOOTER + MAGIC.len() as u64) else {
        return Ok(());
    };
    let footer = file
        .read(footer_at, FOOTER, "footer")
        .map_err(|e| e.to_string())?;
    let Some(start) = footer.get(9..17).and_then(|b| b.try_into().ok()) else {
        return Ok(());
    };
    let mut pos = u64::from_le_bytes(start);
    if footer.first() != Some(&OP_FOOTER) || pos == 0 {
        return Ok(());
    }
    while pos < footer_at {
        let (op, len) = record_header(file, pos)
            .ok_or_else(|| format!("summary record at byte {pos} cut off"))?;
        let end = (pos + 9)
            .checked_add(len)
            .filter(|&e| e <= footer_at)
            .ok_or_else(|| format!("summary record at byte {pos} runs past the footer"))?;
        let body = file
            .read(pos + 9, len, "summary record")
            .map_err(|e| e.to_string())?;
        if !super::mcap_guard::fields_fit(op, &body) {
            return Err(format!(
                "summary record (opcode 0x{op:02x}) at byte {pos}: a length field runs past the record"
            ));
        }
        pos = end;
    }
    Ok(())
}

/// Blocks from the chunk indexes; `None` (linear fallback) when an index points outside the
/// file or a chunk has no message index to take statistics from.
fn indexed_scan(
    file: &Arc<RandomAccess>,
    s: &::mcap::Summary,
    table: &mut TopicTable,
    warnings: &mut Vec<String>,
) -> Result<Option<McapScan>> {
    let mut channels = BTreeMap::new();
    let mut ids: Vec<&u16> = s.channels.keys().collect();
    ids.sort();
    for id in ids {
        let c = &s.channels[id];
        let ty = c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let idx = table.intern(&c.topic, &ty, Encoding::from_name(&c.message_encoding));
        channels.insert(*id, idx);
    }
    if let Some(why) = unusable_index(file, s) {
        warnings.push(why);
        return Ok(None);
    }
    if s.chunk_indexes.iter().any(|ci| {
        ci.message_index_offsets
            .keys()
            .any(|c| !channels.contains_key(c))
    }) {
        // A summary without repeated channel records: the channels are only in the chunks.
        return Ok(None);
    }
    let mut blocks = Vec::new();
    for ci in &s.chunk_indexes {
        let mut present = Vec::new();
        for (chan, times) in chunk_index_times(file, ci)? {
            let Some(&topic) = channels.get(&chan) else {
                continue;
            };
            if let (Some(&a), Some(&b)) = (times.iter().min(), times.iter().max()) {
                table.add(topic, times.len() as u64, stamp_u64(a), stamp_u64(b));
                present.push(topic);
            }
        }
        present.sort_unstable();
        present.dedup();
        blocks.push(PreBlock {
            start: stamp_u64(ci.message_start_time),
            key: ci.chunk_start_offset,
            kind: BlockKind::Chunk {
                end: ci.chunk_start_offset + ci.chunk_length,
            },
            present,
        });
    }
    Ok(Some(McapScan {
        file: file.clone(),
        channels,
        blocks,
        warnings: std::mem::take(warnings),
    }))
}

/// Why the chunk indexes cannot be used (outside the file, or without message indexes).
fn unusable_index(file: &RandomAccess, s: &::mcap::Summary) -> Option<String> {
    s.chunk_indexes.iter().find_map(|ci| {
        let end = ci.chunk_start_offset.checked_add(ci.chunk_length);
        (end.is_none_or(|e| e > file.len()) || ci.message_index_offsets.is_empty()).then(|| {
            format!(
                "MCAP chunk index at byte {} is unusable (outside the file or without message index): reading linearly",
                ci.chunk_start_offset
            )
        })
    })
}

/// Log times per channel from a chunk's message index records, read in one go (they follow
/// the chunk back to back, `message_index_length` bytes in all).
fn chunk_index_times(
    file: &RandomAccess,
    ci: &::mcap::records::ChunkIndex,
) -> Result<BTreeMap<u16, Vec<u64>>> {
    let start = ci
        .message_index_offsets
        .values()
        .copied()
        .min()
        .unwrap_or(0);
    let region = file.read(start, ci.message_index_length, "message index records")?;
    let mut out = BTreeMap::new();
    for (&chan, &off) in &ci.message_index_offsets {
        let rel = usize::try_from(off - start).unwrap_or(usize::MAX);
        let bad = || {
            bag_err(
                file.path(),
                format!("byte {off}: malformed message index record"),
            )
        };
        let head = rel.checked_add(9).and_then(|e| region.get(rel..e));
        let head = head.ok_or_else(bad)?;
        let (op, len) = op_len(head);
        let body = usize::try_from(len)
            .ok()
            .and_then(|l| region.get(rel + 9..(rel + 9).checked_add(l)?));
        // (rel + 9 cannot overflow: `head` above proved rel + 9 <= region.len().)
        let body = body.filter(|_| op == OP_MESSAGE_INDEX).ok_or_else(bad)?;
        let times = body
            .get(6..)
            .unwrap_or(&[])
            .chunks_exact(16)
            .map(|e| {
                let mut t = [0u8; 8];
                t.copy_from_slice(&e[..8]);
                u64::from_le_bytes(t)
            })
            .collect();
        out.insert(chan, times);
    }
    Ok(out)
}

fn op_len(head: &[u8]) -> (u8, u64) {
    let mut l = [0u8; 8];
    if let Some(s) = head.get(1..9) {
        l.copy_from_slice(s);
    }
    (head.first().copied().unwrap_or(0), u64::from_le_bytes(l))
}

/// A run of unchunked messages being collected into one block.
#[derive(Default)]
struct Run {
    start_off: u64,
    end_off: u64,
    count: usize,
    first: Option<Stamp>,
    present: Vec<usize>,
}

/// Linear walk over the data section; stops at DataEnd/Footer or, with a warning, at damage.
fn linear_scan(
    file: Arc<RandomAccess>,
    table: &mut TopicTable,
    mut warnings: Vec<String>,
) -> Result<McapScan> {
    let mut ch = Channels::default();
    let mut blocks = Vec::new();
    let mut run = Run::default();
    let mut pos = MAGIC.len() as u64;
    let mut clean_end = false;
    while pos < file.len() {
        let Some((op, len)) = record_header(&file, pos) else {
            warnings.push(damaged(&file, pos, "record header cut off"));
            break;
        };
        let Some(end) = (pos + 9).checked_add(len).filter(|&e| e <= file.len()) else {
            warnings.push(damaged(&file, pos, "record runs past the end of the file"));
            break;
        };
        if op == OP_FOOTER || op == OP_DATA_END {
            clean_end = true;
            break;
        }
        if op == OP_CHUNK || run.count >= RUN_MESSAGES {
            close_run(&mut run, &mut blocks);
        }
        let body = file.read(pos + 9, len, "record")?;
        let rec = parse(&file, op, &body, pos)?;
        match &rec {
            Record::Chunk { header, data } => {
                let b = scan_chunk(&file, header, data, pos, end, &mut ch, table)?;
                blocks.extend(b);
            }
            Record::Message { header, .. } => {
                add_plain(&mut run, &ch, table, header, pos, end, &mut warnings);
            }
            other => ch.add_record(other, table),
        }
        pos = end;
    }
    close_run(&mut run, &mut blocks);
    if !clean_end && pos >= file.len() && !warnings.iter().any(|w| w.contains("damaged")) {
        warnings.push(damaged(&file, pos, "no data-end or footer record"));
    }
    Ok(McapScan {
        file,
        channels: ch.topics,
        blocks,
        warnings,
    })
}

fn damaged(file: &RandomAccess, pos: u64, why: &str) -> String {
    format!(
        "damaged MCAP tail at byte {pos} of {} ({why}); using the messages before it",
        file.len()
    )
}

fn record_header(file: &RandomAccess, pos: u64) -> Option<(u8, u64)> {
    if pos + 9 > file.len() {
        return None;
    }
    file.read(pos, 9, "record header").ok().map(|h| op_len(&h))
}

fn parse<'a>(file: &RandomAccess, op: u8, body: &'a [u8], pos: u64) -> Result<Record<'a>> {
    if !super::mcap_guard::fields_fit(op, body) {
        return Err(bag_err(
            file.path(),
            format!(
                "MCAP record (opcode 0x{op:02x}) at byte {pos}: a length field runs past the record"
            ),
        ));
    }
    ::mcap::parse_record(op, body).map_err(|e| {
        bag_err(
            file.path(),
            format!("MCAP record (opcode 0x{op:02x}) at byte {pos}: {e}"),
        )
    })
}

fn add_plain(
    run: &mut Run,
    ch: &Channels,
    table: &mut TopicTable,
    header: &::mcap::records::MessageHeader,
    pos: u64,
    end: u64,
    warnings: &mut Vec<String>,
) {
    let Some(&topic) = ch.topics.get(&header.channel_id) else {
        warnings.push(format!(
            "message at byte {pos} names unknown channel {}; skipped",
            header.channel_id
        ));
        return;
    };
    let t = stamp_u64(header.log_time);
    table.add(topic, 1, t, t);
    if run.count == 0 {
        run.start_off = pos;
    }
    run.end_off = end;
    run.count += 1;
    run.first = Some(run.first.map_or(t, |f| f.min(t)));
    if !run.present.contains(&topic) {
        run.present.push(topic);
    }
}

fn close_run(run: &mut Run, blocks: &mut Vec<PreBlock>) {
    if run.count > 0 {
        let mut present = std::mem::take(&mut run.present);
        present.sort_unstable();
        blocks.push(PreBlock {
            start: run.first.unwrap_or_default(),
            key: run.start_off,
            kind: BlockKind::Plain { end: run.end_off },
            present,
        });
    }
    *run = Run::default();
}

/// Refuse chunk headers whose sizes would make the decompressor allocate absurdly.
fn check_chunk(file: &RandomAccess, h: &ChunkHeader, pos: u64) -> Result<()> {
    let limit = MAX_CHUNK_BYTES.min(h.compressed_size.saturating_mul(1024) + (1 << 20));
    if h.uncompressed_size > limit {
        return Err(bag_err(
            file.path(),
            format!(
                "chunk at byte {pos} claims {} uncompressed bytes from {} compressed: refusing",
                h.uncompressed_size, h.compressed_size
            ),
        ));
    }
    if h.compression.is_empty() && h.uncompressed_size != h.compressed_size {
        return Err(bag_err(
            file.path(),
            format!("uncompressed chunk at byte {pos} has inconsistent sizes"),
        ));
    }
    Ok(())
}

/// Decompress a chunk at open to learn its channels, counts and times.
fn scan_chunk(
    file: &RandomAccess,
    header: &ChunkHeader,
    data: &[u8],
    pos: u64,
    end: u64,
    ch: &mut Channels,
    table: &mut TopicTable,
) -> Result<Option<PreBlock>> {
    let buf = chunk_bytes(file, header, data, pos)?;
    let mut first: Option<Stamp> = None;
    let mut present = Vec::new();
    walk_records(file, &buf, pos, |_, op, body| {
        let rec = parse(file, op, body, pos)?;
        if let Record::Message { header: m, .. } = &rec {
            if let Some(&topic) = ch.topics.get(&m.channel_id) {
                let t = stamp_u64(m.log_time);
                table.add(topic, 1, t, t);
                first = Some(first.map_or(t, |f| f.min(t)));
                if !present.contains(&topic) {
                    present.push(topic);
                }
            }
        } else {
            ch.add_record(&rec, table);
        }
        Ok(())
    })?;
    present.sort_unstable();
    Ok(first.map(|start| PreBlock {
        start,
        key: pos,
        kind: BlockKind::Chunk { end },
        present,
    }))
}

/// A chunk's records, decompressed and checked: what comes out must have the size the header
/// claims and, when the writer stored one (non-zero), its CRC-32, so flipped bytes inside a
/// chunk are an error naming the chunk rather than silently different points.
fn chunk_bytes<'d>(
    file: &RandomAccess,
    h: &ChunkHeader,
    data: &'d [u8],
    pos: u64,
) -> Result<Cow<'d, [u8]>> {
    check_chunk(file, h, pos)?;
    let corrupt = |why: String| {
        bag_err(
            file.path(),
            format!(
                "corrupt chunk at byte {pos} (compression {:?}): {why}",
                h.compression
            ),
        )
    };
    // `check_chunk` capped the claimed size at MAX_CHUNK_BYTES.
    let size = h.uncompressed_size as usize;
    let out = match h.compression.as_str() {
        "" => Cow::Borrowed(data),
        "zstd" => {
            Cow::Owned(zstd::bulk::decompress(data, size).map_err(|e| corrupt(e.to_string()))?)
        }
        "lz4" => Cow::Owned(
            lz4::Decoder::new(data)
                .and_then(|dec| read_claimed(dec, h.uncompressed_size))
                .map_err(|e| corrupt(e.to_string()))?,
        ),
        other => {
            return Err(bag_err(
                file.path(),
                format!(
                    "chunk at byte {pos} has unsupported compression {other:?} (expected none, zstd or lz4)"
                ),
            ));
        }
    };
    if out.len() as u64 != h.uncompressed_size {
        return Err(corrupt(format!(
            "decompressed to {} bytes but its header says {}",
            out.len(),
            h.uncompressed_size
        )));
    }
    if h.uncompressed_crc != 0 && crc32fast::hash(&out) != h.uncompressed_crc {
        return Err(corrupt(
            "CRC-32 mismatch: the chunk's bytes are damaged".into(),
        ));
    }
    Ok(out)
}

/// Calls `f(offset, opcode, body)` for every record of decompressed chunk bytes, each length
/// checked against the chunk first (the mcap crate's chunk reader reserves whatever length a
/// record claims: a fuzzed 2^50-byte record aborted the process).
fn walk_records<'b>(
    file: &RandomAccess,
    buf: &'b [u8],
    pos: u64,
    mut f: impl FnMut(usize, u8, &'b [u8]) -> Result<()>,
) -> Result<()> {
    let mut p = 0usize;
    while p < buf.len() {
        let rec = buf.get(p..p + 9).map(op_len).and_then(|(op, len)| {
            let end = usize::try_from(len).ok()?.checked_add(p + 9)?;
            Some((op, buf.get(p + 9..end)?))
        });
        let Some((op, body)) = rec else {
            return Err(bag_err(
                file.path(),
                format!(
                    "corrupt chunk at byte {pos}: record at chunk offset {p} runs past the chunk"
                ),
            ));
        };
        f(p, op, body)?;
        p += 9 + body.len();
    }
    Ok(())
}

struct McapLoader {
    file: Arc<RandomAccess>,
    channels: BTreeMap<u16, usize>,
    kinds: BTreeMap<u64, BlockKind>,
}

impl McapLoader {
    fn keep(&self, chan: u16, wanted: &[bool]) -> Option<usize> {
        let t = *self.channels.get(&chan)?;
        wanted.get(t).copied().unwrap_or(false).then_some(t)
    }

    fn load_chunk(&self, key: u64, end: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let len = end.saturating_sub(key + 9);
        let body = self.file.read(key + 9, len, "chunk")?;
        let Record::Chunk { header, data } = parse(&self.file, OP_CHUNK, &body, key)? else {
            return Err(bag_err(
                self.file.path(),
                format!("byte {key}: not a chunk"),
            ));
        };
        let records = Arc::new(chunk_bytes(&self.file, &header, &data, key)?.into_owned());
        let mut out = Vec::new();
        self.messages_in(&records, key, wanted, &mut out)?;
        Ok(out)
    }

    /// Message records of wanted topics in a decompressed chunk. A Message record body is
    /// channel u16, sequence u32, log_time u64, publish_time u64, then the payload.
    fn messages_in(
        &self,
        buf: &Arc<Vec<u8>>,
        key: u64,
        wanted: &[bool],
        out: &mut Vec<RawMessage>,
    ) -> Result<()> {
        walk_records(&self.file, buf, key, |p, op, body| {
            if op == OP_MESSAGE && body.len() >= 22 {
                let chan = u16::from_le_bytes([body[0], body[1]]);
                let mut t = [0u8; 8];
                t.copy_from_slice(&body[6..14]);
                if let Some(topic) = self.keep(chan, wanted) {
                    out.push(RawMessage {
                        topic,
                        log_time: stamp_u64(u64::from_le_bytes(t)),
                        data: Payload::shared(buf, p + 9 + 22..p + 9 + body.len()),
                    });
                }
            }
            Ok(())
        })
    }

    fn load_plain(&self, key: u64, end: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let buf = self.file.read(key, end.saturating_sub(key), "messages")?;
        let mut out = Vec::new();
        let mut p = 0usize;
        while p + 9 <= buf.len() {
            let (op, len) = op_len(&buf[p..]);
            let body_end = (p as u64 + 9).saturating_add(len).min(buf.len() as u64) as usize;
            if op == OP_MESSAGE {
                let rec = parse(&self.file, op, &buf[p + 9..body_end], key + p as u64)?;
                if let Record::Message { header: m, data } = rec
                    && let Some(topic) = self.keep(m.channel_id, wanted)
                {
                    out.push(RawMessage {
                        topic,
                        log_time: stamp_u64(m.log_time),
                        data: data.into_owned().into(),
                    });
                }
            }
            p = body_end;
        }
        Ok(out)
    }
}

impl BlockLoader for McapLoader {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        match self.kinds.get(&key) {
            Some(BlockKind::Chunk { end }) => self.load_chunk(key, *end, wanted),
            Some(BlockKind::Plain { end }) => self.load_plain(key, *end, wanted),
            None => Err(bag_err(self.file.path(), format!("no block at byte {key}"))),
        }
    }
}
