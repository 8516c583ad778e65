//! IMU measurement and state types. Accelerations are converted to m/s^2 exactly once, here
//! ([`accel_scale`], [`to_measurements`]), using the rig's `AccelUnit` and gravity magnitude.

use crate::calib::{AccelUnit, ImuCalib};
use crate::decode::ImuSample;
use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::time::Stamp;
use nalgebra::{UnitQuaternion, Vector3, Vector6};

/// Angular velocity in the body frame, rad/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gyro(pub Vector3<f64>);

/// Specific force (accelerometer reading) in the body frame, m/s^2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accel(pub Vector3<f64>);

/// One IMU measurement in SI units in the body frame, stamped in the reference (IMU) clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuMeasurement {
    pub t: Stamp,
    pub gyro: Gyro,
    pub accel: Accel,
}

/// Gyroscope and accelerometer biases; tangent order `[gyro; accel]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bias {
    /// rad/s
    pub gyro: Vector3<f64>,
    /// m/s^2
    pub accel: Vector3<f64>,
}

impl Bias {
    pub fn zero() -> Bias {
        Bias::default()
    }

    /// `[gyro; accel]` as a 6-vector (the tangent order used by the solver).
    pub fn to_vector(&self) -> Vector6<f64> {
        let mut v = Vector6::zeros();
        v.fixed_rows_mut::<3>(0).copy_from(&self.gyro);
        v.fixed_rows_mut::<3>(3).copy_from(&self.accel);
        v
    }

    pub fn from_vector(v: &Vector6<f64>) -> Bias {
        Bias {
            gyro: v.fixed_rows::<3>(0).into_owned(),
            accel: v.fixed_rows::<3>(3).into_owned(),
        }
    }
}

/// Navigation state of the body: the paper's X = [p, q, v, b_a, b_g] (solver tangent order
/// `[rotation, position, velocity, gyro bias, accel bias]`, see `docs/estimator.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuState {
    pub world_from_body: Pose,
    /// Velocity of the body origin in the world frame, m/s.
    pub v_world: Vector3<f64>,
    pub bias: Bias,
}

impl ImuState {
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.world_from_body.rotation
    }

    pub fn position(&self) -> Vector3<f64> {
        self.world_from_body.translation.vector
    }
}

/// Gravity vector in the world frame (world z up): `(0, 0, -magnitude)`.
pub fn gravity_world(magnitude_m_s2: f64) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -magnitude_m_s2)
}

/// The factor turning raw accelerometer values into m/s^2.
///
/// `AccelUnit::Auto` decides from `stationary_norm_raw` (the mean raw accelerometer norm of a
/// quiet stretch): a norm near 1 means the sensor reports g, near `gravity_m_s2` means m/s^2.
/// The decision boundary is the geometric mean sqrt(g), so anything implausible for both fails.
pub fn accel_scale(
    unit: AccelUnit,
    gravity_m_s2: f64,
    stationary_norm_raw: Option<f64>,
) -> Result<f64> {
    match unit {
        AccelUnit::G => Ok(gravity_m_s2),
        AccelUnit::MetersPerSecond2 => Ok(1.0),
        AccelUnit::Auto => {
            let n = stationary_norm_raw.ok_or_else(|| {
                Error::Input("accel_unit = auto needs a stationary stretch of IMU data".into())
            })?;
            auto_scale(n, gravity_m_s2)
        }
    }
}

fn auto_scale(norm_raw: f64, gravity_m_s2: f64) -> Result<f64> {
    let plausible_g = (0.5..2.0).contains(&norm_raw);
    let plausible_si = (0.5 * gravity_m_s2..2.0 * gravity_m_s2).contains(&norm_raw);
    match (plausible_g, plausible_si) {
        (true, false) => Ok(gravity_m_s2),
        (false, true) => Ok(1.0),
        _ => Err(Error::Input(format!(
            "cannot tell the accelerometer unit from a stationary norm of {norm_raw:.4} \
             (expected about 1 for g or about {gravity_m_s2:.3} for m/s^2); set accel_unit in the rig"
        ))),
    }
}

/// Converts decoded samples into SI body-frame measurements: acceleration scaled by `scale`
/// (see [`accel_scale`]), both vectors rotated by `body_from_imu` (identity when body = IMU, the
/// convention; a lever arm would need angular acceleration and is not compensated). Times are
/// kept: the samples must already be in the reference clock (`sync::Sweep::imu` is; the
/// synchronizer applies the rig's `time_offset_s`). Non-finite samples are skipped and counted
/// in the second return value.
pub fn to_measurements(
    samples: &[ImuSample],
    calib: &ImuCalib,
    scale: f64,
) -> (Vec<ImuMeasurement>, usize) {
    let rot = calib.body_from_imu.rotation;
    let mut out = Vec::with_capacity(samples.len());
    let mut skipped = 0;
    for s in samples {
        if !(s.gyro_rad_s.iter().all(|x| x.is_finite())
            && s.accel_raw.iter().all(|x| x.is_finite()))
        {
            skipped += 1;
            continue;
        }
        out.push(ImuMeasurement {
            t: s.t,
            gyro: Gyro(rot * s.gyro_rad_s),
            accel: Accel(rot * (s.accel_raw * scale)),
        });
    }
    (out, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_unit_detection() {
        let g = 9.80665;
        assert_eq!(accel_scale(AccelUnit::Auto, g, Some(1.01)).unwrap(), g);
        assert_eq!(accel_scale(AccelUnit::Auto, g, Some(9.79)).unwrap(), 1.0);
        assert!(accel_scale(AccelUnit::Auto, g, Some(3.0)).is_err());
        assert!(accel_scale(AccelUnit::Auto, g, None).is_err());
        assert_eq!(accel_scale(AccelUnit::G, g, None).unwrap(), g);
    }

    #[test]
    fn bias_vector_roundtrip() {
        let b = Bias {
            gyro: Vector3::new(1.0, 2.0, 3.0),
            accel: Vector3::new(4.0, 5.0, 6.0),
        };
        assert_eq!(Bias::from_vector(&b.to_vector()), b);
        assert_eq!(b.to_vector()[3], 4.0);
    }
}
