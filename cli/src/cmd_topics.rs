//! `mmslam topics BAG`: what is in a bag and which topic plays which role.

use anyhow::Result;
use mmslam::bag::roles::{self, Detection};
use mmslam::bag::{MessageSource, TopicInfo};
use std::fmt::Write as _;
use std::path::Path;

/// Print the topic table (or JSON) for `path`.
pub fn run(path: &Path, json: bool) -> Result<()> {
    let source = mmslam::bag::open(path)?;
    let detections = roles::detect(source.as_ref())?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&to_json(source.as_ref(), &detections))?
        );
    } else {
        print!("{}", table(source.as_ref(), &detections));
    }
    for w in source.warnings() {
        tracing::warn!("{}: {w}", path.display());
    }
    Ok(())
}

fn to_json(source: &dyn MessageSource, detections: &[Detection]) -> serde_json::Value {
    let topics: Vec<serde_json::Value> = source
        .topics()
        .iter()
        .map(|t| {
            serde_json::json!({
                "name": t.name,
                "type": t.type_name,
                "encoding": t.encoding.name(),
                "message_count": t.message_count,
                "rate_hz": t.rate_hz(),
                "first_time": t.first_time,
                "last_time": t.last_time,
            })
        })
        .collect();
    serde_json::json!({
        "path": source.path().display().to_string(),
        "format": source.format(),
        "topics": topics,
        "roles": detections,
        "warnings": source.warnings(),
    })
}

fn span(topics: &[TopicInfo]) -> Option<(mmslam::time::Stamp, mmslam::time::Stamp)> {
    let a = topics.iter().filter_map(|t| t.first_time).min()?;
    let b = topics.iter().filter_map(|t| t.last_time).max()?;
    Some((a, b))
}

fn table(source: &dyn MessageSource, detections: &[Detection]) -> String {
    let topics = source.topics();
    let mut s = format!("{} ({})\n", source.path().display(), source.format());
    match span(topics) {
        Some((a, b)) => {
            let _ = writeln!(s, "time span: {a} .. {b} ({:.3} s)", b.secs_since(a));
        }
        None => s.push_str("time span: (no messages)\n"),
    }
    let w = topics
        .iter()
        .map(|t| t.name.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let tw = topics
        .iter()
        .map(|t| t.type_name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(
        s,
        "{:<w$}  {:<tw$}  {:<8}  {:>9}  {:>9}",
        "topic", "type", "encoding", "messages", "rate Hz"
    );
    for t in topics {
        let rate = t.rate_hz().map_or("-".to_string(), |r| format!("{r:.2}"));
        let _ = writeln!(
            s,
            "{:<w$}  {:<tw$}  {:<8}  {:>9}  {:>9}",
            t.name,
            t.type_name,
            t.encoding.name(),
            t.message_count,
            rate
        );
    }
    s.push_str("\nroles:\n");
    if detections.is_empty() {
        s.push_str("  (no LiDAR or IMU topics)\n");
    }
    for d in detections {
        let role = d.role.map_or("unassigned", |r| r.name());
        let _ = writeln!(s, "  {:<w$}  {role}: {}", d.topic, d.reason);
    }
    s
}
