//! Keyframe selection: a sweep becomes a keyframe when the body has moved or turned enough since
//! the last keyframe, or when too much time has passed (the paper, section III-C3, uses
//! orientation change or elapsed time; LiLi-OM adds distance). The first sweep is a keyframe.
//!
//! The distance depends on how well the scan-to-map registration constrains the pose: the
//! keyframes are the map the next sweeps register against, and where a direction is weakly
//! observed (a corridor's axis and roll) the drift along it between map updates is bounded only
//! by how often the map follows the platform, so keyframes come every `min_translation_m`.
//! Where every sweep since the last keyframe was well constrained (its smallest normalized
//! Hessian eigenvalue, `ScanToMapResult::min_eigenvalue`, at least
//! `constrained_min_eigenvalue`), a keyframe comes every `constrained_translation_m`: fewer
//! keyframes cost nothing in accuracy there and save their local-map rebuilds, global-map clouds
//! and loop queries (docs/estimator.md, "Keyframe thresholds").

use crate::geom::Pose;
use crate::time::Stamp;
use serde::{Deserialize, Serialize};

/// `[keyframes]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeParams {
    /// Distance travelled since the last keyframe that makes a new one (m).
    pub min_translation_m: f64,
    /// The distance instead when every sweep since the last keyframe was well constrained (m;
    /// at least `min_translation_m`, equal to it for a fixed spacing).
    pub constrained_translation_m: f64,
    /// Smallest normalized eigenvalue of a sweep's registration Hessian (the fraction of the
    /// information in its weakest direction) for the sweep to count as well constrained.
    pub constrained_min_eigenvalue: f64,
    /// Rotation since the last keyframe that makes a new one.
    pub min_rotation_rad: f64,
    /// Time since the last keyframe that makes a new one even when standing still.
    pub max_interval_s: f64,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        KeyframeParams {
            min_translation_m: 0.3,
            constrained_translation_m: 1.0,
            constrained_min_eigenvalue: 0.03,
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
    /// Smallest `min_eigenvalue` of the sweeps offered since the last keyframe.
    weakest_since_last: f64,
}

impl KeyframeSelector {
    pub fn new(params: &KeyframeParams) -> Self {
        KeyframeSelector {
            params: params.clone(),
            last: None,
            weakest_since_last: f64::INFINITY,
        }
    }

    /// Whether the sweep at `t` with pose `world_from_body`, registered with smallest
    /// normalized Hessian eigenvalue `min_eigenvalue`, is a keyframe (and then it becomes the
    /// reference for the next decisions).
    pub fn offer(
        &mut self,
        t: Stamp,
        world_from_body: &Pose,
        min_eigenvalue: f64,
    ) -> Option<KeyframeReason> {
        // NaN (no information) counts as weak
        let eigenvalue = if min_eigenvalue.is_nan() {
            0.0
        } else {
            min_eigenvalue
        };
        self.weakest_since_last = self.weakest_since_last.min(eigenvalue);
        let reason = match &self.last {
            None => Some(KeyframeReason::First),
            Some((t_last, last)) => {
                let delta = last.inverse() * world_from_body;
                if delta.translation.vector.norm() >= self.translation_m() {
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
            self.weakest_since_last = f64::INFINITY;
        }
        reason
    }

    /// The travel that makes the next keyframe: the longer spacing only while every sweep
    /// since the last keyframe was well constrained.
    fn translation_m(&self) -> f64 {
        if self.weakest_since_last >= self.params.constrained_min_eigenvalue {
            self.params.constrained_translation_m
        } else {
            self.params.min_translation_m
        }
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
        let weak = 0.01;
        assert_eq!(
            s.offer(sec(0.0), &pose(0.0, 0.0), weak),
            Some(KeyframeReason::First)
        );
        assert_eq!(s.offer(sec(0.1), &pose(0.2, 0.0), weak), None);
        assert_eq!(
            s.offer(sec(0.2), &pose(0.31, 0.0), weak),
            Some(KeyframeReason::Translation)
        );
        assert_eq!(s.offer(sec(0.3), &pose(0.31, 9.0), weak), None);
        assert_eq!(
            s.offer(sec(0.4), &pose(0.31, 10.5), weak),
            Some(KeyframeReason::Rotation)
        );
        assert_eq!(s.offer(sec(1.0), &pose(0.31, 10.5), weak), None);
        assert_eq!(
            s.offer(sec(1.4), &pose(0.31, 10.5), weak),
            Some(KeyframeReason::Interval)
        );
    }

    #[test]
    fn well_constrained_sweeps_space_keyframes_farther_until_one_is_weak() {
        let params = KeyframeParams::default();
        let strong = params.constrained_min_eigenvalue;
        let mut s = KeyframeSelector::new(&params);
        let sec = |x: f64| Stamp::from_secs_f64(x);
        assert!(s.offer(sec(0.0), &pose(0.0, 0.0), strong).is_some());
        // well constrained: 0.31 m and 0.99 m are not enough, 1.0 m is
        assert_eq!(s.offer(sec(0.1), &pose(0.31, 0.0), strong), None);
        assert_eq!(s.offer(sec(0.2), &pose(0.99, 0.0), strong), None);
        assert_eq!(
            s.offer(sec(0.3), &pose(1.0, 0.0), strong),
            Some(KeyframeReason::Translation)
        );
        // one weak sweep since the last keyframe brings back the short spacing, for the sweeps
        // after it too, until the next keyframe
        assert_eq!(s.offer(sec(0.4), &pose(1.2, 0.0), 0.5 * strong), None);
        assert_eq!(
            s.offer(sec(0.5), &pose(1.31, 0.0), strong),
            Some(KeyframeReason::Translation)
        );
        assert_eq!(s.offer(sec(0.6), &pose(1.62, 0.0), strong), None);
        // no information (NaN) is weak
        assert_eq!(
            s.offer(sec(0.7), &pose(1.62, 0.0), f64::NAN),
            Some(KeyframeReason::Translation)
        );
    }
}
