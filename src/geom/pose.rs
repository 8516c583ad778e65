//! Rigid transforms. A `Pose` named `a_from_b` maps coordinates in frame b to frame a:
//! `p_in_a = a_from_b * p_in_b`, and `a_from_c = a_from_b * b_from_c`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A rigid transform (rotation + translation in metres).
pub type Pose = Isometry3<f64>;

/// Builds a pose from a translation and a ROS-order quaternion `[x, y, z, w]` (normalized here).
pub fn pose_from_xyz_quat_xyzw(t: [f64; 3], q_xyzw: [f64; 4]) -> Pose {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2],
    ));
    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), q)
}

/// The quaternion of a pose in ROS order `[x, y, z, w]`, with w >= 0 for a unique form.
pub fn quat_xyzw(pose: &Pose) -> [f64; 4] {
    let q = pose.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

/// Translation of a pose as an array.
pub fn translation(pose: &Pose) -> [f64; 3] {
    let t = pose.translation.vector;
    [t.x, t.y, t.z]
}

/// Rotation angle of a pose in radians, in [0, pi].
pub fn rotation_angle_rad(pose: &Pose) -> f64 {
    pose.rotation.angle()
}

/// Interpolates between two poses: slerp for rotation, linear for translation; `s` in [0, 1].
pub fn interpolate(a: &Pose, b: &Pose, s: f64) -> Pose {
    let t: Vector3<f64> = a.translation.vector * (1.0 - s) + b.translation.vector * s;
    let q = a.rotation.slerp(&b.rotation, s);
    Isometry3::from_parts(Translation3::from(t), q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn quaternion_order_roundtrip() {
        let p = pose_from_xyz_quat_xyzw([1.0, 2.0, 3.0], [0.0, 0.0, 0.38268343, 0.92387953]);
        assert_relative_eq!(
            p.rotation.angle(),
            std::f64::consts::FRAC_PI_4,
            epsilon = 1e-7
        );
        let q = quat_xyzw(&p);
        assert_relative_eq!(q[2], 0.38268343, epsilon = 1e-7);
        assert_eq!(translation(&p), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn interpolation_midpoint() {
        let a = Pose::identity();
        let b = pose_from_xyz_quat_xyzw([2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]);
        let m = interpolate(&a, &b, 0.5);
        assert_relative_eq!(m.translation.vector.x, 1.0);
        assert_relative_eq!(
            m.rotation.angle(),
            std::f64::consts::FRAC_PI_2,
            epsilon = 1e-12
        );
    }
}
