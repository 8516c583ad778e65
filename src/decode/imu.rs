//! `sensor_msgs/Imu` and the accelerometer unit check.
//!
//! Layout: Header, `Quaternion orientation` (4 f64), `float64[9]` covariance, `Vector3
//! angular_velocity`, `float64[9]`, `Vector3 linear_acceleration`, `float64[9]`. Orientation is
//! ignored (the Livox IMU leaves it all zeros, anchors.md 1.4).

use super::ImuSample;
use super::wire::{DecodeError, DecodeResult, WireReader};
use crate::calib::AccelUnit;
use crate::calib::rig::STANDARD_GRAVITY_M_S2;
use nalgebra::Vector3;

/// Decode an Imu payload (acceleration kept in the recorded unit).
pub fn decode(mut r: WireReader<'_>) -> DecodeResult<ImuSample> {
    let (t, _frame) = r.header()?;
    for _ in 0..4 {
        r.f64("orientation")?;
    }
    skip_cov(&mut r, "orientation_covariance")?;
    let g = r.vec3("angular_velocity")?;
    skip_cov(&mut r, "angular_velocity_covariance")?;
    let a = r.vec3("linear_acceleration")?;
    skip_cov(&mut r, "linear_acceleration_covariance")?;
    Ok(ImuSample {
        t,
        gyro_rad_s: Vector3::from(g),
        accel_raw: Vector3::from(a),
    })
}

fn skip_cov(r: &mut WireReader<'_>, what: &str) -> DecodeResult<()> {
    for _ in 0..9 {
        r.f64(what)?;
    }
    Ok(())
}

/// Decide the accelerometer unit from the median acceleration norm: the median is robust to a
/// few samples taken while moving. About 1 (0.8..1.2) means g, about 9.8 (8..11.5) m/s^2.
/// Anything else is an error, so a wrong guess never silently scales gravity by 9.8.
pub fn detect_accel_unit(samples: &[ImuSample]) -> DecodeResult<AccelUnit> {
    let mut norms: Vec<f64> = samples
        .iter()
        .map(|s| s.accel_raw.norm())
        .filter(|n| n.is_finite())
        .collect();
    if norms.is_empty() {
        return Err(DecodeError::msg(
            "no IMU samples to detect the acceleration unit from",
        ));
    }
    norms.sort_by(f64::total_cmp);
    let median = norms[norms.len() / 2];
    if (0.8..=1.2).contains(&median) {
        Ok(AccelUnit::G)
    } else if (0.8 * STANDARD_GRAVITY_M_S2..=1.2 * STANDARD_GRAVITY_M_S2).contains(&median) {
        Ok(AccelUnit::MetersPerSecond2)
    } else {
        Err(DecodeError::msg(format!(
            "median |acceleration| {median:.3} is neither about 1 (g) nor about 9.8 (m/s^2); set accel_unit in the rig"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::Stamp;

    fn s(a: [f64; 3]) -> ImuSample {
        ImuSample {
            t: Stamp(0),
            gyro_rad_s: Vector3::zeros(),
            accel_raw: Vector3::from(a),
        }
    }

    #[test]
    fn detects_g_and_si_and_rejects_nonsense() {
        assert_eq!(
            detect_accel_unit(&[s([0.0, 0.01, 1.0]); 5]).unwrap(),
            AccelUnit::G
        );
        assert_eq!(
            detect_accel_unit(&[s([0.1, 0.0, 9.79]); 5]).unwrap(),
            AccelUnit::MetersPerSecond2
        );
        assert!(detect_accel_unit(&[s([0.0, 0.0, 4.0]); 5]).is_err());
        assert!(detect_accel_unit(&[]).is_err());
    }
}
