//! rosbag2 sqlite3 storage (`.db3`), read through `rusqlite` (system libsqlite3 unless the
//! `bundled-sqlite` feature is on). Only the `topics(id, name, type, serialization_format)` and
//! `messages(id, topic_id, timestamp, data)` columns are used, which every rosbag2 version
//! since Foxy has. Blocks are key ranges of `(timestamp, id)` holding at most
//! [`BLOCK_ROWS`] rows or [`BLOCK_BYTES`] bytes, so a bag of large clouds streams.

use super::merge::{Block, BlockLoader};
use super::topics::TopicTable;
use super::{Encoding, RawMessage, bag_err};
use crate::error::Result;
use crate::time::Stamp;
use rusqlite::{Connection, OpenFlags};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

const BLOCK_ROWS: usize = 2048;
const BLOCK_BYTES: i64 = 16 << 20;

pub(crate) struct DbScan {
    path: PathBuf,
    conn: Connection,
    /// db topic id -> interned topic
    topics: BTreeMap<i64, usize>,
    /// First (timestamp, id) of each block.
    bounds: Vec<(i64, i64)>,
}

fn sql_err(path: &Path, what: &str) -> impl Fn(rusqlite::Error) -> crate::Error {
    let path = path.to_path_buf();
    let what = what.to_string();
    move |e| bag_err(&path, format!("sqlite3 {what}: {e}"))
}

/// Scan one `.db3` file, interning its topics.
pub(crate) fn scan(path: &Path, table: &mut TopicTable) -> Result<DbScan> {
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let conn = Connection::open_with_flags(path, flags).map_err(sql_err(path, "open"))?;
    let topics = read_topics(path, &conn, table)?;
    add_stats(path, &conn, &topics, table)?;
    let bounds = block_bounds(path, &conn)?;
    Ok(DbScan {
        path: path.to_path_buf(),
        conn,
        topics,
        bounds,
    })
}

fn read_topics(
    path: &Path,
    conn: &Connection,
    table: &mut TopicTable,
) -> Result<BTreeMap<i64, usize>> {
    let e = sql_err(path, "reading topics");
    let mut st = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(&e)?;
    let rows = st
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, Option<String>>(3)?.unwrap_or_default(),
            ))
        })
        .map_err(&e)?;
    let mut out = BTreeMap::new();
    for row in rows {
        let (id, name, ty, fmt) = row.map_err(&e)?;
        out.insert(id, table.intern(&name, &ty, Encoding::from_name(&fmt)));
    }
    Ok(out)
}

fn add_stats(
    path: &Path,
    conn: &Connection,
    topics: &BTreeMap<i64, usize>,
    table: &mut TopicTable,
) -> Result<()> {
    let e = sql_err(path, "counting messages");
    let mut st = conn
        .prepare("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id ORDER BY topic_id")
        .map_err(&e)?;
    let rows = st
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, i64>(2)?,
                r.get::<_, i64>(3)?,
            ))
        })
        .map_err(&e)?;
    for row in rows {
        let (id, n, a, b) = row.map_err(&e)?;
        if let Some(&t) = topics.get(&id) {
            table.add(t, n.max(0) as u64, Stamp(a), Stamp(b));
        }
    }
    Ok(())
}

fn block_bounds(path: &Path, conn: &Connection) -> Result<Vec<(i64, i64)>> {
    let e = sql_err(path, "indexing messages");
    let mut st = conn
        .prepare("SELECT timestamp, id, length(data) FROM messages ORDER BY timestamp, id")
        .map_err(&e)?;
    let mut rows = st.query([]).map_err(&e)?;
    let (mut bounds, mut n, mut bytes) = (Vec::new(), 0usize, 0i64);
    while let Some(r) = rows.next().map_err(&e)? {
        let key: (i64, i64) = (r.get(0).map_err(&e)?, r.get(1).map_err(&e)?);
        let len: i64 = r.get::<_, Option<i64>>(2).map_err(&e)?.unwrap_or(0);
        if bounds.is_empty() || n >= BLOCK_ROWS || bytes >= BLOCK_BYTES {
            bounds.push(key);
            (n, bytes) = (0, 0);
        }
        n += 1;
        bytes += len;
    }
    Ok(bounds)
}

impl DbScan {
    pub(crate) fn into_blocks(self, file_no: u32, remap: &[usize]) -> Vec<Block> {
        let topics: BTreeMap<i64, usize> = self
            .topics
            .iter()
            .filter_map(|(&id, &t)| remap.get(t).map(|&r| (id, r)))
            .collect();
        let starts: Vec<Stamp> = self.bounds.iter().map(|b| Stamp(b.0)).collect();
        let loader: Arc<dyn BlockLoader> = Arc::new(DbLoader {
            path: self.path,
            conn: Mutex::new(self.conn),
            topics,
            bounds: self.bounds,
        });
        starts
            .into_iter()
            .enumerate()
            .map(|(i, start)| Block {
                start,
                file: file_no,
                key: i as u64,
                present: Vec::new(),
                loader: loader.clone(),
            })
            .collect()
    }
}

struct DbLoader {
    path: PathBuf,
    conn: Mutex<Connection>,
    topics: BTreeMap<i64, usize>,
    bounds: Vec<(i64, i64)>,
}

impl BlockLoader for DbLoader {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>> {
        let ids: Vec<String> = self
            .topics
            .iter()
            .filter(|(_, t)| wanted.get(**t).copied().unwrap_or(false))
            .map(|(id, _)| id.to_string())
            .collect();
        let i = key as usize;
        let (Some(&lo), false) = (self.bounds.get(i), ids.is_empty()) else {
            return Ok(Vec::new());
        };
        let hi = self
            .bounds
            .get(i + 1)
            .copied()
            .unwrap_or((i64::MAX, i64::MAX));
        // The IN list holds integers we formatted ourselves, so building it into the SQL is safe.
        let sql = format!(
            "SELECT topic_id, timestamp, data FROM messages WHERE (timestamp, id) >= (?1, ?2) AND (timestamp, id) < (?3, ?4) AND topic_id IN ({}) ORDER BY timestamp, id",
            ids.join(",")
        );
        let e = sql_err(&self.path, "reading messages");
        let conn = self
            .conn
            .lock()
            .map_err(|_| bag_err(&self.path, "sqlite handle poisoned"))?;
        let mut st = conn.prepare_cached(&sql).map_err(&e)?;
        let rows = st
            .query_map([lo.0, lo.1, hi.0, hi.1], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, i64>(1)?,
                    r.get::<_, Vec<u8>>(2)?,
                ))
            })
            .map_err(&e)?;
        let mut out = Vec::new();
        for row in rows {
            let (id, ts, data) = row.map_err(&e)?;
            if let Some(&topic) = self.topics.get(&id) {
                out.push(RawMessage {
                    topic,
                    log_time: Stamp(ts),
                    data: data.into(),
                });
            }
        }
        Ok(out)
    }
}
