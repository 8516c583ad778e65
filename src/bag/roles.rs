//! Which topic is which sensor. Detection goes by message type and, for PointCloud2, by the
//! field names of the topic's first message:
//! - `sensor_msgs/Imu` -> IMU;
//! - Livox `CustomMsg` -> solid-state LiDAR;
//! - PointCloud2 with `line` or `tag` fields (Livox's PointCloud2 layout) -> solid-state;
//! - PointCloud2 with a `ring` field (Velodyne, Ouster, Hesai layouts) -> spinning;
//! - any other PointCloud2 -> no role (say which with `--spinning` / `--solid-state`).
//!
//! A rig file, or the CLI flags, override detection; a topic that does not exist or has the
//! wrong type, and a role with several candidates, are errors listing the candidates. Without a
//! rig, [`resolve`] builds a *fallback* [`Rig`] (names `velodyne`, `livox`, `imu`; identity
//! extrinsics, zero time offsets, accelerometer unit `auto`, default noise): good enough to look
//! at data, not to trust extrinsic-dependent results.

use super::MessageSource;
use crate::calib::rig::{DEFAULT_IMU_NOISE, STANDARD_GRAVITY_M_S2};
use crate::calib::{AccelUnit, ImuCalib, LidarCalib, LidarKind, Rig, SensorId};
use crate::decode::{MsgKind, pointcloud2};
use crate::error::{Error, Result};
use crate::geom::Pose;

/// A sensor role.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Spinning,
    SolidState,
    Imu,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Spinning => "spinning LiDAR",
            Role::SolidState => "solid-state LiDAR",
            Role::Imu => "IMU",
        }
    }

    fn flag(self) -> &'static str {
        match self {
            Role::Spinning => "--spinning",
            Role::SolidState => "--solid-state",
            Role::Imu => "--imu",
        }
    }
}

/// What detection concluded for one topic.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Detection {
    pub topic: String,
    /// None: a sensor-like topic whose role could not be decided.
    pub role: Option<Role>,
    pub reason: String,
}

/// Topics named on the command line (each replaces detection for its role).
#[derive(Clone, Debug, Default)]
pub struct RoleOverrides {
    pub spinning: Vec<String>,
    pub solid_state: Vec<String>,
    pub imu: Option<String>,
}

/// The outcome: the rig to use and, per sensor, its topic index in the source.
#[derive(Clone, Debug)]
pub struct ResolvedTopics {
    pub rig: Rig,
    /// True when `rig` is the fallback built here (no rig file).
    pub rig_is_fallback: bool,
    pub imu_topic: Option<usize>,
    /// (sensor id, topic index, kind) for each LiDAR of the rig.
    pub lidar_topics: Vec<(SensorId, usize, LidarKind)>,
    pub detections: Vec<Detection>,
}

/// Detect roles of all sensor-typed topics (peeks at the first PointCloud2 message; a topic
/// whose first message cannot be read gets no role, with the error as its reason).
pub fn detect(source: &dyn MessageSource) -> Result<Vec<Detection>> {
    let mut out = Vec::new();
    for (i, t) in source.topics().iter().enumerate() {
        let (role, reason) = match MsgKind::from_type_name(&t.type_name) {
            Some(MsgKind::Imu) => (Some(Role::Imu), format!("type {}", t.type_name)),
            Some(MsgKind::LivoxCustom) => (Some(Role::SolidState), format!("type {}", t.type_name)),
            Some(MsgKind::PointCloud2) => pointcloud_role(source, i)
                .unwrap_or_else(|e| (None, format!("first message unreadable: {e}"))),
            None => continue,
        };
        out.push(Detection {
            topic: t.name.clone(),
            role,
            reason,
        });
    }
    Ok(out)
}

fn pointcloud_role(source: &dyn MessageSource, topic: usize) -> Result<(Option<Role>, String)> {
    let info = &source.topics()[topic];
    let Some(first) = source.messages(&[topic]).next().transpose()? else {
        return Ok((
            None,
            "PointCloud2 without messages: cannot read its fields".into(),
        ));
    };
    let names = info
        .encoding
        .reader(&first.data)
        .and_then(pointcloud2::field_names)
        .map_err(|e| e.into_error(source.path(), &info.name, first.log_time))?;
    let has = |n: &str| names.iter().any(|f| f == n);
    let list = names.join(",");
    Ok(if has("line") || has("tag") {
        (
            Some(Role::SolidState),
            format!("PointCloud2 with line/tag fields (Livox layout: {list})"),
        )
    } else if has("ring") {
        (
            Some(Role::Spinning),
            format!("PointCloud2 with a ring field (spinning layout: {list})"),
        )
    } else {
        (
            None,
            format!(
                "PointCloud2 without ring or line fields ({list}): pass --spinning or --solid-state"
            ),
        )
    })
}

/// Resolve the topic of every sensor: from the rig (with flags overriding), else from
/// detection (with flags overriding) into a fallback rig.
pub fn resolve(
    source: &dyn MessageSource,
    rig: Option<&Rig>,
    overrides: &RoleOverrides,
) -> Result<ResolvedTopics> {
    let detections = detect(source)?;
    let (rig, fallback) = match rig {
        Some(r) => (apply_overrides(r, overrides)?, false),
        None => (fallback_rig(source, &detections, overrides)?, true),
    };
    let imu_topic = match &rig.imu {
        Some(imu) => Some(check_topic(source, &imu.topic, Role::Imu)?),
        None => None,
    };
    let mut lidar_topics = Vec::new();
    for l in &rig.lidars {
        let role = match l.kind {
            LidarKind::Spinning => Role::Spinning,
            LidarKind::SolidState => Role::SolidState,
        };
        lidar_topics.push((l.id, check_topic(source, &l.topic, role)?, l.kind));
    }
    Ok(ResolvedTopics {
        rig,
        rig_is_fallback: fallback,
        imu_topic,
        lidar_topics,
        detections,
    })
}

/// Candidate topics for a role by type (LiDAR roles accept either LiDAR type).
fn type_candidates(source: &dyn MessageSource, role: Role) -> Vec<String> {
    source
        .topics()
        .iter()
        .filter(|t| {
            let k = MsgKind::from_type_name(&t.type_name);
            match role {
                Role::Imu => k == Some(MsgKind::Imu),
                _ => matches!(k, Some(MsgKind::PointCloud2 | MsgKind::LivoxCustom)),
            }
        })
        .map(|t| format!("{} ({})", t.name, t.type_name))
        .collect()
}

/// The topic's index, checking that it exists and has a type fit for the role.
fn check_topic(source: &dyn MessageSource, name: &str, role: Role) -> Result<usize> {
    let cands = || {
        let c = type_candidates(source, role);
        if c.is_empty() {
            "none".to_string()
        } else {
            c.join(", ")
        }
    };
    let Some(i) = source.topic_index(name) else {
        return Err(Error::Input(format!(
            "{}: no topic {name:?} for the {}; candidates: {}",
            source.path().display(),
            role.name(),
            cands()
        )));
    };
    let k = MsgKind::from_type_name(&source.topics()[i].type_name);
    let ok = match role {
        Role::Imu => k == Some(MsgKind::Imu),
        _ => matches!(k, Some(MsgKind::PointCloud2 | MsgKind::LivoxCustom)),
    };
    if !ok {
        return Err(Error::Input(format!(
            "{}: topic {name:?} has type {}, not usable as the {}; candidates: {}",
            source.path().display(),
            source.topics()[i].type_name,
            role.name(),
            cands()
        )));
    }
    Ok(i)
}

/// A rig with the CLI flags applied: a flag replaces the topic of the rig's only sensor of
/// that kind (several sensors of that kind make the flag ambiguous).
fn apply_overrides(rig: &Rig, o: &RoleOverrides) -> Result<Rig> {
    let mut rig = rig.clone();
    if let Some(t) = &o.imu {
        match rig.imu.as_mut() {
            Some(imu) => imu.topic = t.clone(),
            None => return Err(Error::Input("--imu given but the rig has no IMU".into())),
        }
    }
    for (kind, topics, role) in [
        (LidarKind::Spinning, &o.spinning, Role::Spinning),
        (LidarKind::SolidState, &o.solid_state, Role::SolidState),
    ] {
        if topics.is_empty() {
            continue;
        }
        let mut of_kind: Vec<&mut LidarCalib> =
            rig.lidars.iter_mut().filter(|l| l.kind == kind).collect();
        if of_kind.len() != 1 || topics.len() != 1 {
            return Err(Error::Input(format!(
                "{} can override a rig topic only when the rig has exactly one {} and one flag is given",
                role.flag(),
                role.name()
            )));
        }
        of_kind[0].topic = topics[0].clone();
    }
    Ok(rig)
}

/// Topics for a role: the flags if given, else the detected ones (an error if several).
fn pick(
    source: &dyn MessageSource,
    dets: &[Detection],
    role: Role,
    flags: &[String],
) -> Result<Vec<String>> {
    if !flags.is_empty() {
        return Ok(flags.to_vec());
    }
    let found: Vec<&Detection> = dets.iter().filter(|d| d.role == Some(role)).collect();
    if found.len() > 1 {
        let list: Vec<String> = found
            .iter()
            .map(|d| format!("{} ({})", d.topic, d.reason))
            .collect();
        return Err(Error::Input(format!(
            "{}: several topics look like the {}: {}; choose with {} TOPIC",
            source.path().display(),
            role.name(),
            list.join("; "),
            role.flag()
        )));
    }
    Ok(found.iter().map(|d| d.topic.clone()).collect())
}

fn fallback_rig(source: &dyn MessageSource, dets: &[Detection], o: &RoleOverrides) -> Result<Rig> {
    let imu_flag: Vec<String> = o.imu.iter().cloned().collect();
    let imu = pick(source, dets, Role::Imu, &imu_flag)?.into_iter().next();
    let mut named = Vec::new();
    for (kind, role, base) in [
        (LidarKind::Spinning, Role::Spinning, "velodyne"),
        (LidarKind::SolidState, Role::SolidState, "livox"),
    ] {
        let flags = if kind == LidarKind::Spinning {
            &o.spinning
        } else {
            &o.solid_state
        };
        for (n, topic) in pick(source, dets, role, flags)?.into_iter().enumerate() {
            let name = if n == 0 {
                base.to_string()
            } else {
                format!("{base}_{}", n + 1)
            };
            named.push((name, topic, kind));
        }
    }
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let lidars = named
        .into_iter()
        .enumerate()
        .map(|(i, (name, topic, kind))| {
            let id = u8::try_from(i).map_err(|_| Error::Input("more than 255 LiDARs".into()))?;
            Ok(LidarCalib {
                id: SensorId(id),
                name,
                topic,
                kind,
                time_offset_s: 0.0,
                body_from_lidar: Pose::identity(),
                range_sigma_m: kind.default_range_sigma_m(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let imu = imu.map(|topic| {
        let rate = source
            .topic_index(&topic)
            .and_then(|i| source.topics()[i].rate_hz())
            .unwrap_or(200.0);
        ImuCalib {
            name: "imu".into(),
            topic,
            time_offset_s: 0.0,
            body_from_imu: Pose::identity(),
            accel_unit: AccelUnit::Auto,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
            noise: DEFAULT_IMU_NOISE,
            rate_hz: rate,
        }
    });
    Ok(Rig { imu, lidars })
}
