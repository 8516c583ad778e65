//! Time-ordered k-way merge over lazily loaded blocks.
//!
//! Blocks are visited in order of their start time; a block is loaded (decompressed, its
//! messages sorted stably by log time) only when no loaded message is earlier than its start, so
//! the output is globally sorted while memory holds just the blocks that overlap in time.
//! Equal log times come out in file order (file ordinal, block position, position in block).

use super::RawMessage;
use crate::error::Result;
use crate::time::Stamp;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::path::Path;
use std::sync::Arc;

/// Loads the messages of one block, keeping only wanted topics (`wanted[topic]`).
pub(crate) trait BlockLoader: Send + Sync {
    fn load(&self, key: u64, wanted: &[bool]) -> Result<Vec<RawMessage>>;
}

/// A unit of loading with its time range.
#[derive(Clone)]
pub(crate) struct Block {
    /// Earliest log time in the block (a lower bound is enough for correctness).
    pub start: Stamp,
    /// Which file of a split bag (file order).
    pub file: u32,
    /// Position in the file (byte offset or block number): file order and loader key.
    pub key: u64,
    /// Topics known to have messages here; empty when unknown (then always loaded).
    pub present: Vec<usize>,
    pub loader: Arc<dyn BlockLoader>,
}

struct Item {
    time: Stamp,
    file: u32,
    key: u64,
    idx: usize,
    msg: RawMessage,
}

impl Item {
    fn order(&self) -> (Stamp, u32, u64, usize) {
        (self.time, self.file, self.key, self.idx)
    }
}

impl PartialEq for Item {
    fn eq(&self, o: &Self) -> bool {
        self.order() == o.order()
    }
}
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        self.order().cmp(&o.order())
    }
}

/// Iterator over messages in log-time order. After an error it yields nothing more.
pub struct Messages<'a> {
    blocks: Vec<&'a Block>,
    next: usize,
    heap: BinaryHeap<Reverse<Item>>,
    wanted: Vec<bool>,
    failed: bool,
    path: &'a Path,
}

impl<'a> Messages<'a> {
    pub(crate) fn new(path: &'a Path, blocks: &'a [Block], topics: &[usize], n: usize) -> Self {
        let mut wanted = vec![false; n];
        for &t in topics {
            if let Some(w) = wanted.get_mut(t) {
                *w = true;
            }
        }
        let mut blocks: Vec<&Block> = blocks
            .iter()
            .filter(|b| {
                b.present.is_empty()
                    || b.present
                        .iter()
                        .any(|&t| wanted.get(t).copied().unwrap_or(false))
            })
            .collect();
        blocks.sort_by_key(|b| (b.start, b.file, b.key));
        if !wanted.iter().any(|w| *w) {
            blocks.clear();
        }
        Messages {
            blocks,
            next: 0,
            heap: BinaryHeap::new(),
            wanted,
            failed: false,
            path,
        }
    }

    /// The path of the bag being read (for error messages by callers).
    pub fn path(&self) -> &Path {
        self.path
    }

    fn load_next_block(&mut self) -> Result<()> {
        let Some(b) = self.blocks.get(self.next) else {
            return Ok(());
        };
        self.next += 1;
        let mut msgs = b.loader.load(b.key, &self.wanted)?;
        msgs.sort_by_key(|m| m.log_time);
        for (idx, msg) in msgs.into_iter().enumerate() {
            self.heap.push(Reverse(Item {
                time: msg.log_time,
                file: b.file,
                key: b.key,
                idx,
                msg,
            }));
        }
        Ok(())
    }

    /// Load blocks until the earliest loaded message cannot be preceded by an unloaded one.
    fn fill(&mut self) -> Result<()> {
        while let Some(b) = self.blocks.get(self.next) {
            let front = self.heap.peek().map(|r| r.0.time);
            match front {
                Some(t) if t < b.start => break,
                _ => self.load_next_block()?,
            }
        }
        Ok(())
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<RawMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Err(e) = self.fill() {
            self.failed = true;
            return Some(Err(e));
        }
        self.heap.pop().map(|r| Ok(r.0.msg))
    }
}
