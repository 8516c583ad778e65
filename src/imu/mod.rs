//! IMU: unit conversion, initialization, on-manifold preintegration and dense propagation.
//!
//! Public API (see `docs/estimator.md` for the math conventions):
//! - [`types`]: [`Gyro`], [`Accel`] (m/s^2), [`ImuMeasurement`], [`Bias`] (`[gyro; accel]`),
//!   [`ImuState`] (`world_from_body`, `v_world`, `bias`); [`accel_scale`] resolves the rig's
//!   `AccelUnit` (once), [`to_measurements`] converts decoded `ImuSample`s;
//!   [`gravity_world`] is `(0, 0, -g)` (world z up).
//! - [`init::initialize`]`(samples, &ImuCalib, &ImuInitParams) -> ImuInit`: quietest-window
//!   gravity alignment (yaw 0), gyro bias, accel scale and how still the start was.
//! - [`preint::Preintegration`]: `from_measurements(meas, start, end, bias_lin, noise)`,
//!   `correct(&bias) -> Delta`, `needs_repropagation(&bias, &PreintParams)`,
//!   `repropagate(bias)`, `predict(&state_i, &gravity) -> ImuState`, `covariance()` (9x9 over
//!   `[rotation, position, velocity]`), `jacobians()` (bias Jacobians).
//! - [`propagate::ImuTrack`]: `new(meas, start, end, &state_start, gravity)`,
//!   `world_from_body(t)`, `ref_from_body(t_ref, t)` for deskew.
//!
//! Typical use: `let init = initialize(&raw, calib, &p)?; let (meas, _) =
//! to_measurements(&raw, calib, init.accel_scale);` then preintegrate between sweep times.

pub mod init;
pub mod preint;
pub mod propagate;
pub mod types;

#[cfg(test)]
pub(crate) mod tests;

pub use init::{ImuInit, ImuInitParams, initialize};
pub use preint::{Delta, PreintParams, Preintegration};
pub use propagate::ImuTrack;
pub use types::{
    Accel, Bias, Gyro, ImuMeasurement, ImuState, accel_scale, gravity_world, to_measurements,
};
