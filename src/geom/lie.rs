//! SO(3) and SE(3) helpers nalgebra does not provide: hat, exp/log with Jacobians.
//!
//! Convention: tangent vectors are `[rotation; translation]` where both appear (6-vectors), and
//! perturbations are applied on the right (`R * Exp(dtheta)`) unless a function says otherwise.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Skew-symmetric matrix: `hat(a) * b == a.cross(&b)`.
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Exp map of SO(3) as a unit quaternion.
pub fn exp_so3(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}

/// Log map of SO(3): the rotation vector (angle in [0, pi]).
pub fn log_so3(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// Right Jacobian of SO(3): `Exp(phi + d) ≈ Exp(phi) * Exp(Jr(phi) * d)`.
pub fn right_jacobian_so3(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let w = hat(phi);
    if theta2 < 1e-10 {
        return Matrix3::identity() - 0.5 * w + (1.0 / 6.0) * w * w;
    }
    let theta = theta2.sqrt();
    Matrix3::identity() - (1.0 - theta.cos()) / theta2 * w
        + (theta - theta.sin()) / (theta2 * theta) * w * w
}

/// Inverse of the right Jacobian of SO(3).
pub fn right_jacobian_inv_so3(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let w = hat(phi);
    if theta2 < 1e-10 {
        return Matrix3::identity() + 0.5 * w + (1.0 / 12.0) * w * w;
    }
    let theta = theta2.sqrt();
    Matrix3::identity()
        + 0.5 * w
        + (1.0 / theta2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())) * w * w
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn exp_log_roundtrip() {
        for v in [
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(1e-9, 0.0, 0.0),
            Vector3::new(3.0, 0.1, 0.0),
        ] {
            assert_relative_eq!(log_so3(&exp_so3(&v)), v, epsilon = 1e-9);
        }
    }

    #[test]
    fn right_jacobian_matches_numeric_and_inverse() {
        let phi = Vector3::new(0.4, -0.3, 0.8);
        let jr = right_jacobian_so3(&phi);
        let eps = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = eps;
            // Exp(phi)^-1 * Exp(phi + d) = Exp(Jr d)
            let lhs = log_so3(&(exp_so3(&phi).inverse() * exp_so3(&(phi + d)))) / eps;
            assert_relative_eq!(lhs, jr.column(k).into_owned(), epsilon = 1e-5);
        }
        assert_relative_eq!(
            jr * right_jacobian_inv_so3(&phi),
            Matrix3::identity(),
            epsilon = 1e-9
        );
    }
}
