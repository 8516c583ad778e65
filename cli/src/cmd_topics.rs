//! `mmslam topics BAG`: what is in a bag and which topic plays which role.

use anyhow::Result;
use mmslam::bag::roles::{self, Detection, ResolvedTopics, RoleOverrides};
use mmslam::bag::{MessageSource, TopicInfo};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Topic-role flags shared by every subcommand that reads a bag (`#[command(flatten)]`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RoleArgs {
    /// Rig file (rig.toml): names the sensor topics, extrinsics and time offsets.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Use TOPIC as a spinning LiDAR (repeatable; replaces auto-detection).
    #[arg(long, value_name = "TOPIC")]
    pub spinning: Vec<String>,
    /// Use TOPIC as a solid-state LiDAR (repeatable; replaces auto-detection).
    #[arg(long = "solid-state", value_name = "TOPIC")]
    pub solid_state: Vec<String>,
    /// Use TOPIC as the IMU (replaces auto-detection).
    #[arg(long, value_name = "TOPIC")]
    pub imu: Option<String>,
}

impl RoleArgs {
    pub fn overrides(&self) -> RoleOverrides {
        RoleOverrides {
            spinning: self.spinning.clone(),
            solid_state: self.solid_state.clone(),
            imu: self.imu.clone(),
        }
    }

    pub fn rig(&self) -> Result<Option<mmslam::calib::Rig>> {
        Ok(match &self.rig {
            Some(p) => Some(mmslam::calib::Rig::load(p)?),
            None => None,
        })
    }

    fn given(&self) -> bool {
        self.rig.is_some()
            || !self.spinning.is_empty()
            || !self.solid_state.is_empty()
            || self.imu.is_some()
    }
}

#[derive(clap::Args, Debug)]
pub struct TopicsArgs {
    /// MCAP file, ROS 1 .bag, ROS 2 bag folder or .db3 file.
    pub bag: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub roles: RoleArgs,
}

/// Print the topic table (or JSON) for the bag; with a rig or role flags, also the resolved
/// sensor topics (an error, exit 1, when they do not resolve).
pub fn run(args: &TopicsArgs) -> Result<()> {
    let source = mmslam::bag::open(&args.bag)?;
    let detections = roles::detect(source.as_ref())?;
    let resolved = if args.roles.given() {
        let rig = args.roles.rig()?;
        Some(roles::resolve(
            source.as_ref(),
            rig.as_ref(),
            &args.roles.overrides(),
        )?)
    } else {
        None
    };
    if args.json {
        let mut v = to_json(source.as_ref(), &detections);
        if let Some(r) = &resolved {
            v["resolved"] = resolved_json(source.as_ref(), r);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", table(source.as_ref(), &detections));
        if let Some(r) = &resolved {
            print!("{}", resolved_table(source.as_ref(), r));
        }
    }
    for w in source.warnings() {
        tracing::warn!("{}: {w}", args.bag.display());
    }
    Ok(())
}

fn resolved_json(source: &dyn MessageSource, r: &ResolvedTopics) -> serde_json::Value {
    let name = |i: usize| source.topics()[i].name.clone();
    let lidars: Vec<serde_json::Value> = r
        .lidar_topics
        .iter()
        .map(|&(id, t, kind)| {
            let sensor = r.rig.lidar(id).map(|c| c.name.clone());
            serde_json::json!({"sensor": sensor, "id": id.0, "topic": name(t), "kind": kind})
        })
        .collect();
    serde_json::json!({
        "fallback_rig": r.rig_is_fallback,
        "imu": r.imu_topic.map(name),
        "lidars": lidars,
    })
}

fn resolved_table(source: &dyn MessageSource, r: &ResolvedTopics) -> String {
    let mut s = String::from("\nresolved sensors");
    s.push_str(if r.rig_is_fallback {
        " (fallback rig: identity extrinsics):\n"
    } else {
        " (rig):\n"
    });
    if let Some(t) = r.imu_topic {
        let _ = writeln!(s, "  imu: {}", source.topics()[t].name);
    }
    for &(id, t, kind) in &r.lidar_topics {
        let n = r.rig.lidar(id).map_or("?", |c| c.name.as_str());
        let _ = writeln!(
            s,
            "  {n} (sensor {}, {kind:?}): {}",
            id.0,
            source.topics()[t].name
        );
    }
    s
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
