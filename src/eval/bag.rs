//! Pose topics from ROS 1 bags, as `evo_ape bag`: `geometry_msgs/PoseStamped`,
//! `PoseWithCovarianceStamped`, `TransformStamped` and `nav_msgs/Odometry`, stamped with the
//! message header (`sec + nsec · 1e-9`), in bag (receive-time) order.

use super::rot::quaternion_matrix;
use super::traj::{Se3, Trajectory};
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

/// How to find the pose inside a message of one of the supported types.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// Header, then the pose (PoseStamped, PoseWithCovarianceStamped).
    PoseAfterHeader,
    /// Header, child_frame_id string, then the pose (Odometry, TransformStamped).
    PoseAfterChildFrame,
}

fn layout_of(msg_type: &str) -> Option<Layout> {
    match msg_type {
        "geometry_msgs/PoseStamped" | "geometry_msgs/PoseWithCovarianceStamped" => {
            Some(Layout::PoseAfterHeader)
        }
        "nav_msgs/Odometry" | "geometry_msgs/TransformStamped" => Some(Layout::PoseAfterChildFrame),
        _ => None,
    }
}

/// A little-endian reader over one message that reports truncation instead of panicking.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.data.get(self.pos..self.pos.checked_add(n)?)?;
        self.pos += n;
        Some(s)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn f64(&mut self) -> Option<f64> {
        Some(f64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn skip_string(&mut self) -> Option<()> {
        let n = self.u32()? as usize;
        self.take(n).map(|_| ())
    }
}

/// Decodes `(stamp_s, pose)` from one serialized message.
fn decode(data: &[u8], layout: Layout) -> Option<(f64, Se3)> {
    let mut c = Cursor { data, pos: 0 };
    let _seq = c.u32()?;
    let (sec, nsec) = (c.u32()?, c.u32()?);
    c.skip_string()?;
    if layout == Layout::PoseAfterChildFrame {
        c.skip_string()?;
    }
    let t = Vector3::new(c.f64()?, c.f64()?, c.f64()?);
    let (x, y, z, w) = (c.f64()?, c.f64()?, c.f64()?, c.f64()?);
    let stamp = f64::from(sec) + f64::from(nsec) * 1e-9;
    Some((
        stamp,
        Se3 {
            r: quaternion_matrix([w, x, y, z]),
            t,
        },
    ))
}

fn bag_error(path: &Path, message: String) -> Error {
    Error::Bag {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads the poses on `topic` of a ROS 1 bag. The bag goes through [`crate::bag::open`], whose
/// structure checks (index position, chunk sizes) come before any chunk is decompressed, so a
/// truncated or corrupt bag is an error naming the file, never a panic.
pub fn read_bag_topic(path: &Path, topic: &str) -> Result<Trajectory> {
    let source = crate::bag::open(path)?;
    let Some(index) = source.topic_index(topic) else {
        return Err(bag_error(
            path,
            format!("no messages for topic '{topic}' in bag"),
        ));
    };
    let info = &source.topics()[index];
    let layout = layout_of(&info.type_name).ok_or_else(|| {
        bag_error(
            path,
            format!("topic {topic}: unsupported message type {}", info.type_name),
        )
    })?;
    // Messages come in receive-time order (ties in file order), as bag readers replay.
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for m in source.messages(&[index]) {
        let m = m?;
        let (stamp, pose) = decode(&m.data, layout).ok_or_else(|| Error::Decode {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            time: m.log_time,
            message: "truncated pose message".to_string(),
        })?;
        stamps.push(stamp);
        poses.push(pose);
    }
    if poses.is_empty() {
        return Err(bag_error(
            path,
            format!("no messages for topic '{topic}' in bag"),
        ));
    }
    Ok(Trajectory {
        name: format!("{}:{topic}", path.display()),
        stamps_s: Some(stamps),
        poses,
    })
}
