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
        let key = (kind.to_string(), source.unwrap_or("").to_string());
        let shown = self
            .warnings
            .iter()
            .filter(|w| w.kind == key.0 && w.source.as_deref().unwrap_or("") == key.1)
            .count();
        if self.max_per_kind > 0 && shown >= self.max_per_kind {
            *self.suppressed.entry(key).or_insert(0) += 1;
            return;
        }
        let w = Warning {
            kind: kind.to_string(),
            source: source.map(str::to_string),
            time,
            message: message.into(),
        };
        tracing::warn!(
            "{}{}: {}",
            w.kind,
            w.source
                .as_deref()
                .map(|s| format!(" [{s}]"))
                .unwrap_or_default(),
            w.message
        );
        self.warnings.push(w);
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
