//! On-manifold IMU preintegration (Forster et al., "On-Manifold Preintegration for Real-Time
//! Visual-Inertial Odometry", T-RO 2017), the IMU term of the paper's eq. 9.
//!
//! Between times i and j the body-frame measurements are summarized as
//! `dR = R_i^T R_j`, `dv = R_i^T (v_j - v_i - g dt)`, `dp = R_i^T (p_j - p_i - v_i dt - g dt^2/2)`,
//! computed at a linearization bias `bias_lin`, with first-order Jacobians w.r.t. the biases
//! (Forster eq. 44-45 / appendix) so a small bias change is applied without re-integration
//! ([`Preintegration::correct`]), and the 9x9 covariance of `[dphi, dp, dv]` (tangent order
//! rotation, position, velocity) propagated from the rig's continuous noise densities.
//!
//! Integration scheme: the interval is cut at every sample time inside it and at its ends; on
//! each piece the measurement is the mean of the linearly interpolated readings at the piece's
//! ends (sample times need not coincide with sweep times), the rotation is integrated exactly
//! (`Exp(w dt)`) and the acceleration is rotated with the piece's midpoint rotation
//! `dR Exp(w dt/2)`, which makes the velocity and position second-order accurate in dt (the
//! first-order scheme of LIO-Livox, anchors 3.A.7, is not).

use super::types::{Accel, Bias, Gyro, ImuMeasurement, ImuState};
use crate::calib::ImuNoise;
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::lie::{exp_so3, hat, right_jacobian_so3};
use crate::time::Stamp;
use nalgebra::{Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// 9x9 matrix over `[rotation, position, velocity]`.
pub type Matrix9 = SMatrix<f64, 9, 9>;

/// When a bias estimate moved this far from the linearization bias, the first-order correction
/// is no longer trusted and the interval is re-integrated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreintParams {
    /// rad/s; VINS-Mono uses the same order of magnitude (0.01).
    pub max_gyro_bias_change_rad_s: f64,
    /// m/s^2; VINS-Mono uses 0.1.
    pub max_accel_bias_change_m_s2: f64,
}

impl Default for PreintParams {
    fn default() -> Self {
        PreintParams {
            max_gyro_bias_change_rad_s: 0.01,
            max_accel_bias_change_m_s2: 0.1,
        }
    }
}

/// A piece of the interval with a constant (raw, bias-uncorrected) measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub dt_s: f64,
    pub gyro: Gyro,
    pub accel: Accel,
}

/// Preintegrated mean `(dR, dv, dp)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Delta {
    pub rotation: UnitQuaternion<f64>,
    pub velocity: Vector3<f64>,
    pub position: Vector3<f64>,
}

impl Delta {
    pub fn identity() -> Delta {
        Delta {
            rotation: UnitQuaternion::identity(),
            velocity: Vector3::zeros(),
            position: Vector3::zeros(),
        }
    }

    /// Advances the mean by one piece with bias-corrected rates `w`, `a` (the scheme above).
    pub fn step(&mut self, w: &Vector3<f64>, a: &Vector3<f64>, dt: f64) {
        let mid = self.rotation * exp_so3(&(w * (0.5 * dt)));
        let acc = mid * a;
        self.position += self.velocity * dt + 0.5 * dt * dt * acc;
        self.velocity += acc * dt;
        self.rotation *= exp_so3(&(w * dt));
    }

    /// The state at the end of the interval from the state at its start (Forster eq. 33):
    /// `R_j = R_i dR`, `v_j = v_i + g dt + R_i dv`, `p_j = p_i + v_i dt + g dt^2/2 + R_i dp`.
    pub fn apply(&self, state_i: &ImuState, gravity: &Vector3<f64>, dt: f64) -> ImuState {
        let r_i = state_i.rotation();
        let p = state_i.position()
            + state_i.v_world * dt
            + 0.5 * dt * dt * gravity
            + r_i * self.position;
        ImuState {
            world_from_body: Pose::from_parts(Translation3::from(p), r_i * self.rotation),
            v_world: state_i.v_world + gravity * dt + r_i * self.velocity,
            bias: state_i.bias,
        }
    }
}

/// First-order Jacobians of the preintegrated mean w.r.t. the biases.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BiasJacobians {
    pub r_bg: Matrix3<f64>,
    pub v_bg: Matrix3<f64>,
    pub v_ba: Matrix3<f64>,
    pub p_bg: Matrix3<f64>,
    pub p_ba: Matrix3<f64>,
}

impl BiasJacobians {
    fn zero() -> Self {
        let z = Matrix3::zeros();
        BiasJacobians {
            r_bg: z,
            v_bg: z,
            v_ba: z,
            p_bg: z,
            p_ba: z,
        }
    }
}

/// The preintegrated IMU measurement of one interval.
#[derive(Clone, Debug, PartialEq)]
pub struct Preintegration {
    start: Stamp,
    end: Stamp,
    dt_s: f64,
    bias_lin: Bias,
    noise: ImuNoise,
    segments: Vec<Segment>,
    delta: Delta,
    jac: BiasJacobians,
    cov: Matrix9,
    extrapolated_s: f64,
}

impl Preintegration {
    /// An empty preintegration (identity delta, zero covariance) starting at `start`.
    pub fn new(start: Stamp, bias_lin: Bias, noise: ImuNoise) -> Self {
        Preintegration {
            start,
            end: start,
            dt_s: 0.0,
            bias_lin,
            noise,
            segments: Vec::new(),
            delta: Delta::identity(),
            jac: BiasJacobians::zero(),
            cov: Matrix9::zeros(),
            extrapolated_s: 0.0,
        }
    }

    /// Preintegrates the measurements over `[start, end]`, interpolating at the ends. Samples
    /// must be sorted by time; where they do not cover the interval the nearest reading is held
    /// and the uncovered duration is reported by [`Preintegration::extrapolated_s`].
    pub fn from_measurements(
        meas: &[ImuMeasurement],
        start: Stamp,
        end: Stamp,
        bias_lin: Bias,
        noise: ImuNoise,
    ) -> Result<Self> {
        let (segments, extrapolated_s) = segments_between(meas, start, end)?;
        let mut pre = Preintegration::new(start, bias_lin, noise);
        for s in &segments {
            pre.integrate(s);
        }
        pre.end = end;
        pre.extrapolated_s = extrapolated_s;
        Ok(pre)
    }

    /// Appends one piece with a constant measurement (Forster eq. 37-38 for the mean,
    /// appendix A for the Jacobians, eq. 62-63 for the covariance).
    pub fn integrate(&mut self, seg: &Segment) {
        let dt = seg.dt_s;
        if dt <= 0.0 {
            return;
        }
        let w = seg.gyro.0 - self.bias_lin.gyro;
        let a = seg.accel.0 - self.bias_lin.accel;
        self.propagate_covariance(&w, &a, dt);
        self.propagate_jacobians(&w, &a, dt);
        self.delta.step(&w, &a, dt);
        self.segments.push(*seg);
        self.dt_s += dt;
        self.end = self.end.offset_secs(dt);
    }

    fn propagate_jacobians(&mut self, w: &Vector3<f64>, a: &Vector3<f64>, dt: f64) {
        let half = exp_so3(&(w * (0.5 * dt)));
        let mid = (self.delta.rotation * half)
            .to_rotation_matrix()
            .into_inner();
        let j = &mut self.jac;
        // Jacobian of the midpoint rotation w.r.t. bg (right perturbation).
        let j_mid = half.inverse().to_rotation_matrix().into_inner() * j.r_bg
            - right_jacobian_so3(&(w * (0.5 * dt))) * (0.5 * dt);
        let ma = mid * hat(a);
        j.p_ba += j.v_ba * dt - 0.5 * dt * dt * mid;
        j.p_bg += j.v_bg * dt - 0.5 * dt * dt * ma * j_mid;
        j.v_ba -= mid * dt;
        j.v_bg -= ma * j_mid * dt;
        let inc = exp_so3(&(w * dt))
            .inverse()
            .to_rotation_matrix()
            .into_inner();
        j.r_bg = inc * j.r_bg - right_jacobian_so3(&(w * dt)) * dt;
    }

    fn propagate_covariance(&mut self, w: &Vector3<f64>, a: &Vector3<f64>, dt: f64) {
        let half = exp_so3(&(w * (0.5 * dt)));
        let half_t = half.inverse().to_rotation_matrix().into_inner();
        let mid = (self.delta.rotation * half)
            .to_rotation_matrix()
            .into_inner();
        let ma = mid * hat(a);
        let mut f = Matrix9::identity();
        let inc_t = exp_so3(&(w * dt))
            .inverse()
            .to_rotation_matrix()
            .into_inner();
        f.fixed_view_mut::<3, 3>(0, 0).copy_from(&inc_t);
        f.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(-0.5 * dt * dt * ma * half_t));
        f.fixed_view_mut::<3, 3>(3, 6)
            .copy_from(&(Matrix3::identity() * dt));
        f.fixed_view_mut::<3, 3>(6, 0)
            .copy_from(&(-dt * ma * half_t));
        // Noise input matrices: a discrete white sample held over dt has variance sigma^2 / dt.
        let mut g = SMatrix::<f64, 9, 3>::zeros();
        let jh = right_jacobian_so3(&(w * (0.5 * dt))) * (0.5 * dt);
        g.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-right_jacobian_so3(&(w * dt)) * dt));
        g.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(0.5 * dt * dt * ma * jh));
        g.fixed_view_mut::<3, 3>(6, 0).copy_from(&(dt * ma * jh));
        let mut b = SMatrix::<f64, 9, 3>::zeros();
        b.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(-0.5 * dt * dt * mid));
        b.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-dt * mid));
        let var_g = self.noise.gyro_noise_density.powi(2) / dt;
        let var_a = self.noise.accel_noise_density.powi(2) / dt;
        self.cov =
            f * self.cov * f.transpose() + g * g.transpose() * var_g + b * b.transpose() * var_a;
    }

    /// Re-integrates the stored pieces at a new linearization bias (when
    /// [`Preintegration::needs_repropagation`] says the first-order correction is too coarse).
    pub fn repropagate(&mut self, bias_lin: Bias) {
        let segments = std::mem::take(&mut self.segments);
        let mut fresh = Preintegration::new(self.start, bias_lin, self.noise);
        for s in &segments {
            fresh.integrate(s);
        }
        fresh.end = self.end;
        fresh.extrapolated_s = self.extrapolated_s;
        *self = fresh;
    }

    /// The mean corrected to `bias` to first order (Forster eq. 44).
    pub fn correct(&self, bias: &Bias) -> Delta {
        let dbg = bias.gyro - self.bias_lin.gyro;
        let dba = bias.accel - self.bias_lin.accel;
        let j = &self.jac;
        Delta {
            rotation: self.delta.rotation * exp_so3(&(j.r_bg * dbg)),
            velocity: self.delta.velocity + j.v_bg * dbg + j.v_ba * dba,
            position: self.delta.position + j.p_bg * dbg + j.p_ba * dba,
        }
    }

    /// True when `bias` is too far from the linearization bias for [`Preintegration::correct`].
    pub fn needs_repropagation(&self, bias: &Bias, params: &PreintParams) -> bool {
        (bias.gyro - self.bias_lin.gyro).norm() > params.max_gyro_bias_change_rad_s
            || (bias.accel - self.bias_lin.accel).norm() > params.max_accel_bias_change_m_s2
    }

    /// Predicts the state at the interval end from `state_i`, using `state_i.bias`.
    pub fn predict(&self, state_i: &ImuState, gravity: &Vector3<f64>) -> ImuState {
        self.correct(&state_i.bias)
            .apply(state_i, gravity, self.dt_s)
    }

    pub fn start(&self) -> Stamp {
        self.start
    }
    pub fn end(&self) -> Stamp {
        self.end
    }
    /// Interval length in seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    pub fn bias_lin(&self) -> &Bias {
        &self.bias_lin
    }
    pub fn noise(&self) -> &ImuNoise {
        &self.noise
    }
    /// The mean at the linearization bias.
    pub fn delta(&self) -> &Delta {
        &self.delta
    }
    pub fn jacobians(&self) -> &BiasJacobians {
        &self.jac
    }
    /// Covariance of `[dphi, dp, dv]`.
    pub fn covariance(&self) -> &Matrix9 {
        &self.cov
    }
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }
    /// Seconds of the interval not covered by samples (readings held constant there).
    pub fn extrapolated_s(&self) -> f64 {
        self.extrapolated_s
    }
}

/// The reading at time `t`: linear interpolation between neighbours, the nearest reading
/// outside the covered span.
pub fn reading_at(meas: &[ImuMeasurement], t: Stamp) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let idx = meas.partition_point(|m| m.t <= t);
    let last = meas.last()?;
    if idx == 0 {
        let m = meas.first()?;
        return Some((m.gyro.0, m.accel.0));
    }
    let (Some(a), Some(b)) = (meas.get(idx - 1), meas.get(idx)) else {
        return Some((last.gyro.0, last.accel.0));
    };
    let span = (b.t.0 - a.t.0) as f64;
    let s = if span > 0.0 {
        (t.0 - a.t.0) as f64 / span
    } else {
        1.0
    };
    Some((a.gyro.0.lerp(&b.gyro.0, s), a.accel.0.lerp(&b.accel.0, s)))
}

/// Cuts `[start, end]` at the sample times inside it; each piece gets the mean of the
/// interpolated readings at its ends. Returns the pieces and the uncovered duration.
pub fn segments_between(
    meas: &[ImuMeasurement],
    start: Stamp,
    end: Stamp,
) -> Result<(Vec<Segment>, f64)> {
    check_input(meas, start, end)?;
    let mut knots = vec![start];
    knots.extend(meas.iter().map(|m| m.t).filter(|&t| t > start && t < end));
    knots.push(end);
    knots.dedup();
    let mut segs = Vec::with_capacity(knots.len());
    for pair in knots.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if let (Some(ra), Some(rb)) = (reading_at(meas, a), reading_at(meas, b)) {
            segs.push(Segment {
                dt_s: b.secs_since(a),
                gyro: Gyro(0.5 * (ra.0 + rb.0)),
                accel: Accel(0.5 * (ra.1 + rb.1)),
            });
        }
    }
    Ok((segs, uncovered_s(meas, start, end)))
}

fn check_input(meas: &[ImuMeasurement], start: Stamp, end: Stamp) -> Result<()> {
    if meas.is_empty() {
        return Err(Error::Input(format!(
            "no IMU samples to preintegrate over [{start}, {end}]"
        )));
    }
    if end < start {
        return Err(Error::Input(format!(
            "preintegration interval ends ({end}) before it starts ({start})"
        )));
    }
    if let Some(w) = meas.windows(2).find(|w| w[1].t < w[0].t) {
        return Err(Error::Input(format!(
            "IMU samples out of order at {} (after {})",
            w[1].t, w[0].t
        )));
    }
    Ok(())
}

fn uncovered_s(meas: &[ImuMeasurement], start: Stamp, end: Stamp) -> f64 {
    let (Some(first), Some(last)) = (meas.first(), meas.last()) else {
        return end.secs_since(start);
    };
    let before = first.t.min(end).secs_since(start).max(0.0);
    let after = end.secs_since(last.t.max(start)).max(0.0);
    before + after
}
