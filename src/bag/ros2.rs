//! rosbag2 folders: `metadata.yaml` names the storage (`sqlite3` or `mcap`), the files
//! (`relative_file_paths`, several when the bag was split) and the compression (`zstd` per
//! `file` or per `message`). Files are merged into one time-ordered stream (ties in the order
//! the metadata lists the files). Topics listed in the metadata but absent from the files are
//! kept with zero messages. An empty `serialization_format` is read as CDR (the nebula VLS-128
//! bag has one).

use super::merge::{Block, BlockLoader};
use super::topics::TopicTable;
use super::{BlockSource, Encoding, RawMessage, bag_err, extension};
use crate::error::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: Metadata,
}

#[derive(Deserialize, Default)]
struct Metadata {
    #[serde(default)]
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
    #[serde(default)]
    topics_with_message_count: Vec<TopicCount>,
}

#[derive(Deserialize)]
struct TopicCount {
    topic_metadata: TopicMeta,
}

#[derive(Deserialize)]
struct TopicMeta {
    name: String,
    #[serde(rename = "type", default)]
    type_name: String,
    #[serde(default)]
    serialization_format: String,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Storage {
    Sqlite,
    Mcap,
}

enum FileScan {
    Db(super::sqlite::DbScan),
    Mcap(super::mcap::McapScan),
}

/// Open a bare `.db3` file (no metadata.yaml).
pub fn open_db3(path: &Path) -> Result<BlockSource> {
    let mut table = TopicTable::default();
    let scan = super::sqlite::scan(path, &mut table)?;
    let warnings = table.conflict_warnings();
    let (topics, remap) = table.finish();
    Ok(BlockSource {
        path: path.to_path_buf(),
        format: "rosbag2 (sqlite3)".into(),
        topics,
        warnings,
        blocks: scan.into_blocks(0, &remap),
        file: None,
        files: vec![path.to_path_buf()],
    })
}

/// Open a rosbag2 folder.
pub fn open_dir(dir: &Path) -> Result<BlockSource> {
    let meta_path = dir.join("metadata.yaml");
    if !meta_path.is_file() {
        return open_dir_without_metadata(dir);
    }
    let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::io(&meta_path, e))?;
    let meta: MetadataFile = serde_saphyr::from_str(&text)
        .map_err(|e| bag_err(&meta_path, format!("cannot parse metadata.yaml: {e}")))?;
    let meta = meta.rosbag2_bagfile_information;
    let storage = match meta.storage_identifier.as_str() {
        "sqlite3" | "" => Storage::Sqlite,
        "mcap" => Storage::Mcap,
        other => {
            return Err(bag_err(
                &meta_path,
                format!("storage_identifier {other:?} is not supported (sqlite3 or mcap)"),
            ));
        }
    };
    let compression = Compression::from_meta(&meta_path, &meta)?;
    let files = meta
        .relative_file_paths
        .iter()
        .map(|p| resolve_file(dir, p))
        .collect::<Result<Vec<_>>>()?;
    let mut source = open_files(dir, storage, compression, &files, &meta)?;
    // (the listed order is the bag's; the digest's is by name)
    source.files.push(meta_path);
    source.files.sort();
    source.files.dedup();
    Ok(source)
}

/// A folder without metadata.yaml: its `.db3` or `.mcap` files, sorted by name, read as the
/// parts of one bag; the storage is the first file's, and files of the other storage are left
/// out. A warning names the files read and the bag-like files left out (rosbag2 always writes
/// metadata.yaml, so its absence means an interrupted recording or a folder put together by
/// hand, where two unrelated recordings would be read as one).
fn open_dir_without_metadata(dir: &Path) -> Result<BlockSource> {
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| matches!(extension(p), "db3" | "mcap" | "bag"))
        .collect();
    candidates.sort();
    let Some(first) = candidates.iter().find(|p| extension(p) != "bag") else {
        return Err(bag_err(
            dir,
            "folder has no metadata.yaml and no .db3 or .mcap files",
        ));
    };
    let (storage, ext) = if extension(first) == "mcap" {
        (Storage::Mcap, "mcap")
    } else {
        (Storage::Sqlite, "db3")
    };
    let (files, skipped): (Vec<PathBuf>, Vec<PathBuf>) =
        candidates.into_iter().partition(|p| extension(p) == ext);
    let mut source = open_files(
        dir,
        storage,
        Compression::None,
        &files,
        &Metadata::default(),
    )?;
    let names = |v: &[PathBuf]| -> String {
        v.iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut warning = format!(
        "no metadata.yaml: read as one rosbag2 from its {} .{ext} file(s) in name order ({})",
        files.len(),
        names(&files)
    );
    if !skipped.is_empty() {
        warning.push_str(&format!("; not read: {}", names(&skipped)));
    }
    source.warnings.insert(0, warning);
    Ok(source)
}

fn resolve_file(dir: &Path, rel: &str) -> Result<PathBuf> {
    let direct = dir.join(rel);
    if direct.is_file() {
        return Ok(direct);
    }
    // Old rosbag2 versions listed "<bag>/<file>"; fall back to the file name.
    let by_name = Path::new(rel).file_name().map(|n| dir.join(n));
    by_name.filter(|p| p.is_file()).ok_or_else(|| {
        bag_err(
            dir,
            format!("metadata.yaml lists {rel:?}, which does not exist"),
        )
    })
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Compression {
    None,
    File,
    Message,
}

impl Compression {
    fn from_meta(path: &Path, m: &Metadata) -> Result<Self> {
        let mode = m.compression_mode.to_ascii_lowercase();
        if matches!(mode.as_str(), "" | "none") {
            return Ok(Compression::None);
        }
        if m.compression_format != "zstd" {
            return Err(bag_err(
                path,
                format!(
                    "compression_format {:?} is not supported (only zstd)",
                    m.compression_format
                ),
            ));
        }
        match mode.as_str() {
            "file" => Ok(Compression::File),
            "message" => Ok(Compression::Message),
            other => Err(bag_err(
                path,
                format!("compression_mode {other:?} is not supported"),
            )),
        }
    }
}

fn open_files(
    dir: &Path,
    storage: Storage,
    compression: Compression,
    files: &[PathBuf],
    meta: &Metadata,
) -> Result<BlockSource> {
    let mut table = TopicTable::default();
    let mut scans = Vec::new();
    let mut warnings = Vec::new();
    for f in files {
        let path = match compression {
            Compression::File => decompress_to_temp(f)?,
            _ => f.clone(),
        };
        let scan = match storage {
            Storage::Sqlite => FileScan::Db(super::sqlite::scan(&path, &mut table)?),
            Storage::Mcap => {
                let s = super::mcap::scan(&path, &mut table)?;
                warnings.extend(s.warnings.iter().map(|w| format!("{}: {w}", f.display())));
                FileScan::Mcap(s)
            }
        };
        if compression == Compression::File {
            // The open handle keeps the data readable; the name is no longer needed.
            let _ = std::fs::remove_file(&path);
        }
        scans.push(scan);
    }
    for t in &meta.topics_with_message_count {
        let m = &t.topic_metadata;
        table.intern(
            &m.name,
            &m.type_name,
            Encoding::from_name(&m.serialization_format),
        );
    }
    warnings.splice(0..0, table.conflict_warnings());
    let (topics, remap) = table.finish();
    let mut blocks = Vec::new();
    for (i, scan) in scans.into_iter().enumerate() {
        let b = match scan {
            FileScan::Db(s) => s.into_blocks(i as u32, &remap),
            FileScan::Mcap(s) => s.into_blocks(i as u32, &remap),
        };
        blocks.extend(b);
    }
    if compression == Compression::Message {
        blocks = wrap_zstd(dir, blocks);
    }
    let format = match storage {
        Storage::Sqlite => "rosbag2 (sqlite3)",
        Storage::Mcap => "rosbag2 (mcap)",
    };
    Ok(BlockSource {
        path: dir.to_path_buf(),
        format: format.into(),
        topics,
        warnings,
        blocks,
        file: None,
        files: files.to_vec(),
    })
}

/// Stream-decompress a `.zstd` file into the temp folder (bounded memory).
fn decompress_to_temp(src: &Path) -> Result<PathBuf> {
    let name = src
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".zstd").to_string())
        .unwrap_or_default();
    let dst = std::env::temp_dir().join(format!("mmslam-{}-{name}", std::process::id()));
    let input = std::fs::File::open(src).map_err(|e| Error::io(src, e))?;
    let mut out = std::fs::File::create(&dst).map_err(|e| Error::io(&dst, e))?;
    zstd::stream::copy_decode(input, &mut out)
        .map_err(|e| bag_err(src, format!("zstd file decompression failed: {e}")))?;
    Ok(dst)
}

/// Per-message compression: each payload is a zstd frame.
struct ZstdMessages {
    path: PathBuf,
    inner: Arc<dyn BlockLoader>,
}

impl BlockLoader for ZstdMessages {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let mut msgs = self.inner.load(key, wanted)?;
        for m in &mut msgs {
            m.data = zstd::stream::decode_all(&m.data[..])
                .map(Into::into)
                .map_err(|e| {
                    bag_err(
                        &self.path,
                        format!("zstd message at {} (topic #{}): {e}", m.log_time, m.topic),
                    )
                })?;
        }
        Ok(msgs)
    }
}

fn wrap_zstd(dir: &Path, blocks: Vec<Block>) -> Vec<Block> {
    blocks
        .into_iter()
        .map(|mut b| {
            b.loader = Arc::new(ZstdMessages {
                path: dir.to_path_buf(),
                inner: b.loader,
            });
            b
        })
        .collect()
}
