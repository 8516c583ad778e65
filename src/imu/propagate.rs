//! Dense IMU propagation: the body state at any time inside an interval, for deskew (the pose
//! of the body at each point's time relative to the sweep's reference time, issue 6).
//!
//! The track integrates the same pieces as [`super::preint`] (same interpolation and midpoint
//! scheme), stores the state at every piece boundary, and answers a query by integrating the
//! partial piece from the boundary before it. Outside `[start, end]` the nearest piece's reading
//! is held (a short extrapolation; deskew queries should stay inside).

use super::preint::{Delta, Segment, segments_between};
use super::types::{ImuMeasurement, ImuState};
use crate::error::Result;
use crate::geom::Pose;
use crate::time::Stamp;
use nalgebra::Vector3;

/// States at piece boundaries between `start` and `end`.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuTrack {
    times: Vec<Stamp>,
    states: Vec<ImuState>,
    segments: Vec<Segment>,
    gravity: Vector3<f64>,
}

impl ImuTrack {
    /// Integrates from `state_start` at `start` to `end` (world gravity vector `gravity`,
    /// biases from `state_start`).
    pub fn new(
        meas: &[ImuMeasurement],
        start: Stamp,
        end: Stamp,
        state_start: &ImuState,
        gravity: Vector3<f64>,
    ) -> Result<Self> {
        let (segments, _) = segments_between(meas, start, end)?;
        let mut times = vec![start];
        let mut states = vec![*state_start];
        let mut t = start;
        let mut s = *state_start;
        for seg in &segments {
            s = advance(&s, seg, &gravity, seg.dt_s);
            t = t.offset_secs(seg.dt_s);
            times.push(t);
            states.push(s);
        }
        if let Some(last) = times.last_mut() {
            *last = end;
        }
        Ok(ImuTrack {
            times,
            states,
            segments,
            gravity,
        })
    }

    /// The body state at `t`.
    pub fn state_at(&self, t: Stamp) -> ImuState {
        let k = self.times.partition_point(|&x| x <= t).saturating_sub(1);
        let (Some(&t_k), Some(s_k)) = (self.times.get(k), self.states.get(k)) else {
            return self.states.first().copied().unwrap_or_else(fallback_state);
        };
        let seg = self.segments.get(k).or(self.segments.last());
        match seg {
            Some(seg) => advance(s_k, seg, &self.gravity, t.secs_since(t_k)),
            None => *s_k,
        }
    }

    pub fn world_from_body(&self, t: Stamp) -> Pose {
        self.state_at(t).world_from_body
    }

    /// `body(t_ref)_from_body(t)`: maps a point measured at `t` into the body frame at `t_ref`.
    pub fn ref_from_body(&self, t_ref: Stamp, t: Stamp) -> Pose {
        self.world_from_body(t_ref).inverse() * self.world_from_body(t)
    }

    pub fn start(&self) -> Stamp {
        self.times.first().copied().unwrap_or_default()
    }

    pub fn end(&self) -> Stamp {
        self.times.last().copied().unwrap_or_default()
    }
}

fn fallback_state() -> ImuState {
    ImuState {
        world_from_body: Pose::identity(),
        v_world: Vector3::zeros(),
        bias: Default::default(),
    }
}

/// Integrates one piece's reading (bias-corrected with the state's bias) over `dt` seconds.
fn advance(s: &ImuState, seg: &Segment, gravity: &Vector3<f64>, dt: f64) -> ImuState {
    let mut d = Delta::identity();
    d.step(
        &(seg.gyro.0 - s.bias.gyro),
        &(seg.accel.0 - s.bias.accel),
        dt,
    );
    d.apply(s, gravity, dt)
}
