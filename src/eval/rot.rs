//! Rotation helpers that reproduce evo's (and through it numpy's / scipy's) conventions exactly,
//! so that every error statistic agrees with `evo_ape` / `evo_rpe` to 1e-6 relative.
//!
//! evo builds rotation matrices from quaternions with `transformations.quaternion_matrix`
//! (normalising on the way) and measures rotation angles with
//! `scipy.spatial.transform.Rotation.from_matrix(m).as_rotvec()`: a matrix whose Gram matrix is
//! not within tolerance of the identity is first replaced by its nearest orthogonal matrix
//! (`U Vᵀ` of its SVD), then converted with Markley's largest-pivot method. KITTI poses carry
//! 9-digit matrices that are orthogonal only to ~1e-9, which is why the same steps are done here
//! rather than a plain quaternion angle.

use nalgebra::{Matrix3, Vector3};

/// Rotation matrix of a quaternion given as `[w, x, y, z]` (not necessarily unit).
/// A (near) zero quaternion gives the identity, as in evo.
pub fn quaternion_matrix(q_wxyz: [f64; 4]) -> Matrix3<f64> {
    let n: f64 = q_wxyz.iter().map(|v| v * v).sum();
    if n < f64::EPSILON * 4.0 {
        return Matrix3::identity();
    }
    let s = (2.0 / n).sqrt();
    let [w, x, y, z] = q_wxyz.map(|v| v * s);
    Matrix3::new(
        1.0 - y * y - z * z,
        x * y - z * w,
        x * z + y * w,
        x * y + z * w,
        1.0 - x * x - z * z,
        y * z - x * w,
        x * z - y * w,
        y * z + x * w,
        1.0 - x * x - y * y,
    )
}

/// `numpy.isclose(a, b, rtol=1e-5, atol=1e-12)`, the orthogonality test scipy applies.
fn is_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 + 1e-5 * b.abs()
}

/// The nearest orthogonal matrix when `m` is not orthogonal within scipy's tolerance.
fn orthogonalized(m: &Matrix3<f64>) -> Matrix3<f64> {
    let gram = m * m.transpose();
    let identity = Matrix3::<f64>::identity();
    if gram
        .iter()
        .zip(identity.iter())
        .all(|(a, b)| is_close(*a, *b))
    {
        return *m;
    }
    let svd = m.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => u * v_t,
        _ => *m,
    }
}

/// Unit quaternion `[x, y, z, w]` of an orthogonal matrix by Markley's method (largest of the
/// diagonal and the trace chooses the formula).
fn quat_from_orthogonal(m: &Matrix3<f64>) -> [f64; 4] {
    let tr = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    let decision = [m[(0, 0)], m[(1, 1)], m[(2, 2)], tr];
    // numpy argmax: first maximum wins.
    let mut choice = 0;
    for (i, d) in decision.iter().enumerate() {
        if *d > decision[choice] {
            choice = i;
        }
    }
    let q = match choice {
        0 => [
            1.0 - tr + 2.0 * m[(0, 0)],
            m[(1, 0)] + m[(0, 1)],
            m[(2, 0)] + m[(0, 2)],
            m[(2, 1)] - m[(1, 2)],
        ],
        1 => [
            m[(1, 0)] + m[(0, 1)],
            1.0 - tr + 2.0 * m[(1, 1)],
            m[(2, 1)] + m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
        ],
        2 => [
            m[(2, 0)] + m[(0, 2)],
            m[(2, 1)] + m[(1, 2)],
            1.0 - tr + 2.0 * m[(2, 2)],
            m[(1, 0)] - m[(0, 1)],
        ],
        _ => [
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
            1.0 + tr,
        ],
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// Rotation angle in radians, in [0, pi], of a (nearly) orthogonal matrix, computed as scipy's
/// `norm(Rotation.from_matrix(m).as_rotvec())`: `2 atan2(|q_xyz|, |q_w|)`.
pub fn rotation_angle_rad(m: &Matrix3<f64>) -> f64 {
    let q = quat_from_orthogonal(&orthogonalized(m));
    let v = Vector3::new(q[0], q[1], q[2]).norm();
    2.0 * v.atan2(q[3].abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_of_known_rotations() {
        let half = (std::f64::consts::FRAC_PI_8).sin();
        let m = quaternion_matrix([std::f64::consts::FRAC_PI_8.cos(), 0.0, 0.0, half]);
        assert!((rotation_angle_rad(&m) - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        let flip = quaternion_matrix([0.0, 1.0, 0.0, 0.0]);
        assert!((rotation_angle_rad(&flip) - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(rotation_angle_rad(&Matrix3::identity()), 0.0);
        // A non-unit quaternion is normalised first.
        let scaled = quaternion_matrix([
            2.0 * std::f64::consts::FRAC_PI_8.cos(),
            0.0,
            0.0,
            2.0 * half,
        ]);
        assert!((scaled - m).abs().max() < 1e-15);
    }

    #[test]
    fn slightly_non_orthogonal_matrix_is_projected() {
        let m = quaternion_matrix([0.9, 0.1, 0.2, 0.3]);
        // m · P with P symmetric positive definite has the polar factor m: after projection the
        // angle is m's exactly; without it, it would be off by ~1e-6.
        let p =
            Matrix3::identity() + 1e-6 * Matrix3::new(1.0, 2.0, 0.0, 2.0, -1.0, 3.0, 0.0, 3.0, 2.0);
        let noisy = m * p;
        assert!((rotation_angle_rad(&noisy) - rotation_angle_rad(&m)).abs() < 1e-12);
    }
}
