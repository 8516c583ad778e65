//! The motion model between sweeps: the IMU-propagated prediction of the next body pose (the
//! paper's eq. 8) and the per-point motion table used to deskew the sweep. Without an IMU it
//! falls back to constant velocity.
//!
//! After each sweep the model is told the corrected pose; the velocity at the sweep end is then
//! recovered from the two corrected positions and the preintegrated IMU deltas:
//! `v_i = (p_j - p_i - g dt^2 / 2 - R_i dp) / dt`, `v_j = v_i + g dt + R_i dv`.

use crate::calib::ImuCalib;
use crate::decode::ImuSample;
use crate::deskew::{DeskewMode, DeskewParams, MotionTable};
use crate::error::Result;
use crate::geom::Pose;
use crate::imu::{
    Bias, ImuInit, ImuMeasurement, ImuState, ImuTrack, Preintegration, gravity_world,
    to_measurements,
};
use crate::sync::Sweep;
use crate::time::Stamp;
use nalgebra::Vector3;

/// The prediction for one sweep.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// Predicted body pose at the sweep end.
    pub world_from_body: Pose,
    /// IMU samples converted to SI body-frame measurements for this sweep.
    pub imu: Vec<ImuMeasurement>,
}

/// Inertial or constant-velocity motion model.
#[derive(Clone, Debug)]
pub enum MotionModel {
    Inertial(Box<Inertial>),
    ConstantVelocity(ConstantVelocity),
}

#[derive(Clone, Debug)]
pub struct Inertial {
    calib: ImuCalib,
    accel_scale: f64,
    gravity: Vector3<f64>,
    /// State at the end of the previous sweep (None before the first sweep).
    state: Option<(Stamp, ImuState)>,
    initial: ImuState,
}

#[derive(Clone, Debug, Default)]
pub struct ConstantVelocity {
    /// (time, pose) of the last two sweeps.
    last: Option<(Stamp, Pose)>,
    /// Body motion per second, as (rotation vector, translation) in the previous body frame.
    rate: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl MotionModel {
    /// IMU model from an initialization (gravity-aligned start, biases, unit scale).
    pub fn inertial(calib: &ImuCalib, init: &ImuInit) -> MotionModel {
        let initial = ImuState {
            world_from_body: Pose::from_parts(Default::default(), init.world_from_body),
            v_world: Vector3::zeros(),
            bias: init.bias,
        };
        MotionModel::Inertial(Box::new(Inertial {
            calib: calib.clone(),
            accel_scale: init.accel_scale,
            gravity: gravity_world(calib.gravity_m_s2),
            state: None,
            initial,
        }))
    }

    pub fn constant_velocity() -> MotionModel {
        MotionModel::ConstantVelocity(ConstantVelocity::default())
    }

    /// Predicts the pose at the sweep end (the registration's initial guess).
    pub fn predict(&self, sweep: &Sweep) -> Result<Prediction> {
        match self {
            MotionModel::Inertial(m) => m.predict(sweep),
            MotionModel::ConstantVelocity(m) => Ok(m.predict(sweep)),
        }
    }

    /// The deskew table of `sweep`: `end_from_body(t)` over the sweep. The model's state may
    /// be older than the previous sweep (`pipeline::front_end`); `earlier_imu` then holds the
    /// IMU samples of the sweeps in between, in time order (samples at or after the first of
    /// `sweep.imu` are ignored), and the IMU carries the state across them.
    pub fn deskew_table(
        &self,
        sweep: &Sweep,
        earlier_imu: &[ImuSample],
        params: &DeskewParams,
    ) -> Result<MotionTable> {
        if params.mode == DeskewMode::Off {
            return Ok(MotionTable::identity(sweep.end));
        }
        match self {
            MotionModel::Inertial(m) => m.deskew_table(sweep, earlier_imu, params),
            MotionModel::ConstantVelocity(m) => Ok(m.deskew_table(sweep, params)),
        }
    }

    /// Takes the corrected pose of the sweep that was just predicted.
    pub fn correct(&mut self, sweep: &Sweep, prediction: &Prediction, world_from_body: &Pose) {
        match self {
            MotionModel::Inertial(m) => m.correct(sweep, prediction, world_from_body),
            MotionModel::ConstantVelocity(m) => m.correct(sweep.end, world_from_body),
        }
    }

    /// Current velocity estimate (world frame), when the model has one.
    pub fn velocity(&self) -> Option<Vector3<f64>> {
        match self {
            MotionModel::Inertial(m) => m.state.map(|(_, s)| s.v_world),
            MotionModel::ConstantVelocity(_) => None,
        }
    }

    /// Replaces the state at `t` (after the sliding window refined pose, velocity and bias);
    /// the next prediction starts from it. No effect without an IMU.
    pub fn set_state(&mut self, t: Stamp, state: ImuState) {
        if let MotionModel::Inertial(m) = self {
            m.state = Some((t, state));
        }
    }

    /// Replaces the world gravity vector (the sliding window estimates its direction).
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) {
        if let MotionModel::Inertial(m) = self {
            m.gravity = gravity;
        }
    }

    /// The state at the end of the last corrected sweep (inertial model only).
    pub fn state(&self) -> Option<(Stamp, ImuState)> {
        match self {
            MotionModel::Inertial(m) => m.state,
            MotionModel::ConstantVelocity(_) => None,
        }
    }

    /// Gravity (world) and the rig's IMU noise, for estimators that use the IMU directly.
    pub fn imu_model(&self) -> Option<(Vector3<f64>, crate::calib::ImuNoise)> {
        match self {
            MotionModel::Inertial(m) => Some((m.gravity, m.calib.noise)),
            MotionModel::ConstantVelocity(_) => None,
        }
    }

    /// Current bias estimate, when the model has one.
    pub fn bias(&self) -> Option<Bias> {
        match self {
            MotionModel::Inertial(m) => Some(m.state.map_or(m.initial.bias, |(_, s)| s.bias)),
            MotionModel::ConstantVelocity(_) => None,
        }
    }
}

impl Inertial {
    fn start_state(&self, sweep: &Sweep) -> (Stamp, ImuState) {
        self.state.unwrap_or((sweep.start, self.initial))
    }

    fn measurements(&self, samples: &[ImuSample]) -> Vec<ImuMeasurement> {
        to_measurements(samples, &self.calib, self.accel_scale).0
    }

    fn predict(&self, sweep: &Sweep) -> Result<Prediction> {
        let imu = self.measurements(&sweep.imu);
        let (t0, state) = self.start_state(sweep);
        let track = ImuTrack::new(&imu, t0, sweep.end, &state, self.gravity)?;
        Ok(Prediction {
            world_from_body: track.world_from_body(sweep.end),
            imu,
        })
    }

    fn deskew_table(
        &self,
        sweep: &Sweep,
        earlier_imu: &[ImuSample],
        params: &DeskewParams,
    ) -> Result<MotionTable> {
        // Consecutive sweeps share their bracketing samples: the earlier ones are kept in
        // strictly increasing time and before this sweep's first.
        let first = sweep.imu.first().map(|s| s.t);
        let mut samples: Vec<ImuSample> = Vec::with_capacity(earlier_imu.len() + sweep.imu.len());
        for s in earlier_imu {
            if first.is_none_or(|f| s.t < f) && samples.last().is_none_or(|l| s.t > l.t) {
                samples.push(*s);
            }
        }
        samples.extend_from_slice(&sweep.imu);
        let imu = self.measurements(&samples);
        let (t0, state) = self.start_state(sweep);
        let track = ImuTrack::new(&imu, t0, sweep.end, &state, self.gravity)?;
        let world_from_end = track.world_from_body(sweep.end);
        // From the state's time when it is earlier than the sweep start (a lagged state's
        // table also covers the sweeps in between; unused, but the grid stays the same).
        let t_begin = t0.min(sweep.start);
        Ok(MotionTable::from_fn(
            t_begin,
            sweep.end,
            params.table_step_s,
            |t| world_from_end.inverse() * track.world_from_body(t),
        ))
    }

    fn correct(&mut self, sweep: &Sweep, prediction: &Prediction, corrected: &Pose) {
        let (t0, prev) = self.start_state(sweep);
        let dt = sweep.end.secs_since(t0);
        let pre = Preintegration::from_measurements(
            &prediction.imu,
            t0,
            sweep.end,
            prev.bias,
            self.calib.noise,
        );
        let v_end = match pre {
            Ok(pre) if dt > 1e-3 && self.state.is_some() => {
                let d = pre.delta();
                let r_i = prev.world_from_body.rotation;
                let p_i = prev.world_from_body.translation.vector;
                let p_j = corrected.translation.vector;
                let v_i = (p_j - p_i - 0.5 * self.gravity * dt * dt - r_i * d.position) / dt;
                v_i + self.gravity * dt + r_i * d.velocity
            }
            // First sweep: the platform starts at rest (the initializer checked it).
            _ => prev.v_world,
        };
        self.state = Some((
            sweep.end,
            ImuState {
                world_from_body: *corrected,
                v_world: v_end,
                bias: prev.bias,
            },
        ));
    }
}

impl ConstantVelocity {
    /// The body motion over `secs` at the current rate.
    fn delta(&self, secs: f64) -> Pose {
        let (w, v) = self.rate.unwrap_or_default();
        Pose::from_parts(
            (v * secs).into(),
            nalgebra::UnitQuaternion::from_scaled_axis(w * secs),
        )
    }

    fn predict(&self, sweep: &Sweep) -> Prediction {
        let world_from_body = match self.last {
            Some((t_last, last)) => last * self.delta(sweep.end.secs_since(t_last)),
            None => Pose::identity(),
        };
        Prediction {
            world_from_body,
            imu: Vec::new(),
        }
    }

    fn deskew_table(&self, sweep: &Sweep, params: &DeskewParams) -> MotionTable {
        if self.last.is_none() {
            return MotionTable::identity(sweep.end);
        }
        MotionTable::constant_velocity(
            sweep.start,
            sweep.end,
            &self.delta(sweep.duration_s()),
            params.table_step_s,
        )
    }

    fn correct(&mut self, t: Stamp, corrected: &Pose) {
        if let Some((t_last, last)) = self.last {
            let dt = t.secs_since(t_last);
            if dt > 1e-4 {
                let d = last.inverse() * corrected;
                self.rate = Some((d.rotation.scaled_axis() / dt, d.translation.vector / dt));
            }
        }
        self.last = Some((t, *corrected));
    }
}
