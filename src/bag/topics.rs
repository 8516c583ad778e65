//! Builds the topic table while a container is scanned: topics are interned by name (several
//! channels or connections may share one), statistics accumulate, and the table is finally
//! sorted by name with the indices remapped, so topic order never depends on file layout.

use super::{Encoding, TopicInfo};
use crate::time::Stamp;
use std::collections::BTreeMap;

#[derive(Default)]
pub(crate) struct TopicTable {
    topics: Vec<TopicInfo>,
    by_name: BTreeMap<String, usize>,
    /// Topics recorded with two different types (reported once).
    pub conflicts: Vec<String>,
}

impl TopicTable {
    /// Index of `name`, creating it with this type and encoding on first sight.
    pub fn intern(&mut self, name: &str, type_name: &str, encoding: Encoding) -> usize {
        if let Some(&i) = self.by_name.get(name) {
            if self.topics[i].type_name != type_name && !self.conflicts.iter().any(|c| c == name) {
                self.conflicts.push(name.to_string());
            }
            return i;
        }
        let i = self.topics.len();
        self.topics.push(TopicInfo {
            name: name.to_string(),
            type_name: type_name.to_string(),
            encoding,
            message_count: 0,
            first_time: None,
            last_time: None,
        });
        self.by_name.insert(name.to_string(), i);
        i
    }

    /// Add `count` messages spanning [first, last].
    pub fn add(&mut self, topic: usize, count: u64, first: Stamp, last: Stamp) {
        let Some(t) = self.topics.get_mut(topic) else {
            return;
        };
        if count == 0 {
            return;
        }
        t.message_count += count;
        t.first_time = Some(t.first_time.map_or(first, |f| f.min(first)));
        t.last_time = Some(t.last_time.map_or(last, |l| l.max(last)));
    }

    /// The sorted table and `remap[old_index] = new_index`.
    pub fn finish(self) -> (Vec<TopicInfo>, Vec<usize>) {
        let mut order: Vec<usize> = (0..self.topics.len()).collect();
        order.sort_by(|&a, &b| self.topics[a].name.cmp(&self.topics[b].name));
        let mut remap = vec![0; order.len()];
        for (new, &old) in order.iter().enumerate() {
            remap[old] = new;
        }
        let mut slots: Vec<Option<TopicInfo>> = self.topics.into_iter().map(Some).collect();
        let topics = order.iter().filter_map(|&o| slots[o].take()).collect();
        (topics, remap)
    }

    pub fn conflict_warnings(&self) -> Vec<String> {
        self.conflicts
            .iter()
            .map(|c| {
                format!("topic {c} was recorded with more than one message type; using the first")
            })
            .collect()
    }
}
