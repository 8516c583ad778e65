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
/// `AccelUnit::Auto` is resolved from `stationary` (samples of a quiet stretch) by the one
/// detection rule of the code base, [`crate::decode::detect_accel_unit`] (median norm about 1
/// means g, about 9.8 means m/s^2, anything else is an error).
pub fn accel_scale(unit: AccelUnit, gravity_m_s2: f64, stationary: &[ImuSample]) -> Result<f64> {
    let resolved = match unit {
        AccelUnit::Auto => crate::decode::detect_accel_unit(stationary)
            .map_err(|e| Error::Input(format!("IMU accelerometer unit: {e}")))?,
        u => u,
    };
    Ok(match resolved {
        AccelUnit::MetersPerSecond2 => 1.0,
        _ => gravity_m_s2,
    })
}

/// Converts decoded samples into SI body-frame measurements: the IMU's rig offset applied
/// (`t_imu = t_sensor + time_offset_s`; this is the single place it is applied, the
/// synchronizer passes IMU stamps through), acceleration scaled by `scale` (see
/// [`accel_scale`]), both vectors rotated by `body_from_imu` (identity when body = IMU, the
/// convention; a lever arm would need angular acceleration and is not compensated).
/// Non-finite samples are skipped and counted in the second return value.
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
            t: s.t.offset_secs(calib.time_offset_s),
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
        let at = |norm: f64| {
            vec![
                ImuSample {
                    t: Stamp(0),
                    gyro_rad_s: Vector3::zeros(),
                    accel_raw: Vector3::new(0.0, 0.0, norm)
                };
                3
            ]
        };
        assert_eq!(accel_scale(AccelUnit::Auto, g, &at(1.01)).unwrap(), g);
        assert_eq!(accel_scale(AccelUnit::Auto, g, &at(9.79)).unwrap(), 1.0);
        assert!(accel_scale(AccelUnit::Auto, g, &at(3.0)).is_err());
        assert!(accel_scale(AccelUnit::Auto, g, &[]).is_err());
        assert_eq!(accel_scale(AccelUnit::G, g, &[]).unwrap(), g);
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
