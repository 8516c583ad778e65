//! Keyframe selection: a sweep becomes a keyframe when the body has moved or turned enough since
//! the last keyframe, or when too much time has passed (the paper, section III-C3, uses
//! orientation change or elapsed time; LiLi-OM adds distance). The first sweep is a keyframe.

use crate::geom::Pose;
use crate::time::Stamp;
use serde::{Deserialize, Serialize};

/// `[keyframes]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeParams {
    /// Distance travelled since the last keyframe that makes a new one.
    pub min_translation_m: f64,
    /// Rotation since the last keyframe that makes a new one.
    pub min_rotation_rad: f64,
    /// Time since the last keyframe that makes a new one even when standing still.
    pub max_interval_s: f64,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        KeyframeParams {
            min_translation_m: 0.3,
            min_rotation_rad: 10f64.to_radians(),
            max_interval_s: 1.0,
        }
    }
}

/// Why a sweep was made a keyframe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KeyframeReason {
    First,
    Translation,
    Rotation,
    Interval,
}

/// Remembers the last keyframe and decides on each new pose.
#[derive(Clone, Debug)]
pub struct KeyframeSelector {
    params: KeyframeParams,
    last: Option<(Stamp, Pose)>,
}

impl KeyframeSelector {
    pub fn new(params: &KeyframeParams) -> Self {
        KeyframeSelector {
            params: params.clone(),
            last: None,
        }
    }

    /// Whether the sweep at `t` with pose `world_from_body` is a keyframe (and then it becomes
    /// the reference for the next decisions).
    pub fn offer(&mut self, t: Stamp, world_from_body: &Pose) -> Option<KeyframeReason> {
        let reason = match &self.last {
            None => Some(KeyframeReason::First),
            Some((t_last, last)) => {
                let delta = last.inverse() * world_from_body;
                if delta.translation.vector.norm() >= self.params.min_translation_m {
                    Some(KeyframeReason::Translation)
                } else if delta.rotation.angle() >= self.params.min_rotation_rad {
                    Some(KeyframeReason::Rotation)
                } else if t.secs_since(*t_last) >= self.params.max_interval_s {
                    Some(KeyframeReason::Interval)
                } else {
                    None
                }
            }
        };
        if reason.is_some() {
            self.last = Some((t, *world_from_body));
        }
        reason
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn pose(x: f64, yaw_deg: f64) -> Pose {
        Pose::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, yaw_deg.to_radians())),
        )
    }

    #[test]
    fn selects_on_distance_rotation_and_time() {
        let mut s = KeyframeSelector::new(&KeyframeParams::default());
        let sec = |x: f64| Stamp::from_secs_f64(x);
        assert_eq!(
            s.offer(sec(0.0), &pose(0.0, 0.0)),
            Some(KeyframeReason::First)
        );
        assert_eq!(s.offer(sec(0.1), &pose(0.2, 0.0)), None);
        assert_eq!(
            s.offer(sec(0.2), &pose(0.31, 0.0)),
            Some(KeyframeReason::Translation)
        );
        assert_eq!(s.offer(sec(0.3), &pose(0.31, 9.0)), None);
        assert_eq!(
            s.offer(sec(0.4), &pose(0.31, 10.5)),
            Some(KeyframeReason::Rotation)
        );
        assert_eq!(s.offer(sec(1.0), &pose(0.31, 10.5)), None);
        assert_eq!(
            s.offer(sec(1.4), &pose(0.31, 10.5)),
            Some(KeyframeReason::Interval)
        );
    }
}
