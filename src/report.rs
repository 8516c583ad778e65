//! Recoverable trouble is reported, not printed: stages push [`Warning`]s into a [`Reporter`],
//! which the pipeline writes into `run.json` and the CLI shows on stderr.

use crate::time::Stamp;
use serde::Serialize;

/// One recoverable problem, with where and when it happened.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Warning {
    /// Stable machine-readable kind, e.g. `imu_gap`, `dropped_scan`, `degenerate`.
    pub kind: String,
    /// Topic or sensor name, where it applies.
    pub source: Option<String>,
    /// Time (reference clock) where it applies.
    pub time: Option<Stamp>,
    pub message: String,
}

/// Collects warnings in the order they happen (deterministic: stages run in a fixed order).
/// Repeated warnings of one kind from one source are counted after the first `max_per_kind`.
#[derive(Debug, Default)]
pub struct Reporter {
    warnings: Vec<Warning>,
    suppressed: std::collections::BTreeMap<(String, String), usize>,
    max_per_kind: usize,
}

impl Reporter {
    pub fn new() -> Self {
        Reporter {
            max_per_kind: 20,
            ..Default::default()
        }
    }

    pub fn warn(
        &mut self,
        kind: &str,
        source: Option<&str>,
        time: Option<Stamp>,
        message: impl Into<String>,
    ) {
        let w = Warning {
            kind: kind.to_string(),
            source: source.map(str::to_string),
            time,
            message: message.into(),
        };
        if let Some(w) = self.store(w) {
            let src = w
                .source
                .as_deref()
                .map(|s| format!(" [{s}]"))
                .unwrap_or_default();
            tracing::warn!("{}{}: {}", w.kind, src, w.message);
        }
    }

    /// Stores a warning unless its (kind, source) already has `max_per_kind` stored ones, in
    /// which case it is only counted. Returns the stored warning.
    fn store(&mut self, w: Warning) -> Option<&Warning> {
        let source = w.source.clone().unwrap_or_default();
        let shown = self
            .warnings
            .iter()
            .filter(|x| x.kind == w.kind && x.source.as_deref().unwrap_or("") == source)
            .count();
        if self.max_per_kind > 0 && shown >= self.max_per_kind {
            *self.suppressed.entry((w.kind, source)).or_insert(0) += 1;
            return None;
        }
        self.warnings.push(w);
        self.warnings.last()
    }

    /// Appends another reporter's warnings (and suppressed counts) after this one's.
    pub fn extend(&mut self, other: Reporter) {
        for w in other.warnings {
            self.store(w);
        }
        for (k, n) in other.suppressed {
            *self.suppressed.entry(k).or_insert(0) += n;
        }
    }

    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// Count of warnings not stored individually, per (kind, source).
    pub fn suppressed(&self) -> &std::collections::BTreeMap<(String, String), usize> {
        &self.suppressed
    }

    pub fn count(&self, kind: &str) -> usize {
        self.warnings.iter().filter(|w| w.kind == kind).count()
            + self
                .suppressed
                .iter()
                .filter(|((k, _), _)| k == kind)
                .map(|(_, n)| n)
                .sum::<usize>()
    }
}
