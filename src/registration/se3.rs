//! SE(3) exponential for right-perturbation updates `T <- T * Exp(xi)`, `xi = [rotation; translation]`.

use crate::geom::Pose;
use crate::geom::lie::{exp_so3, right_jacobian_so3};
use nalgebra::{Translation3, Vector3, Vector6};

/// `Exp(xi)` of SE(3) with `xi = [phi; rho]`: rotation `Exp(phi)`, translation `J_l(phi) rho`
/// (Barfoot, State Estimation for Robotics, eq. 7.86); `J_l(phi) = J_r(-phi)`.
pub fn exp_se3(xi: &Vector6<f64>) -> Pose {
    let phi = Vector3::new(xi[0], xi[1], xi[2]);
    let rho = Vector3::new(xi[3], xi[4], xi[5]);
    let t = right_jacobian_so3(&(-phi)) * rho;
    Pose::from_parts(Translation3::from(t), exp_so3(&phi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_of_pure_translation_and_rotation() {
        let p = exp_se3(&Vector6::new(0.0, 0.0, 0.0, 1.0, 2.0, 3.0));
        assert!((p.translation.vector - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-15);
        // A screw: rotating by pi/2 about z while translating along x ends on an arc.
        let q = exp_se3(&Vector6::new(
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            1.0,
            0.0,
            0.0,
        ));
        let two_over_pi = 2.0 / std::f64::consts::PI;
        assert!(
            (q.translation.vector - Vector3::new(two_over_pi, two_over_pi, 0.0)).norm() < 1e-12
        );
    }
}
