//! Alignment of an estimate to the ground truth.
//!
//! Umeyama (IEEE PAMI 1991): for estimate positions `x_i` and ground-truth positions `y_i`
//! (i = 1..n), with means `μx`, `μy`, `σx² = 1/n Σ‖x_i − μx‖²` and
//! `Σxy = 1/n Σ (y_i − μy)(x_i − μx)ᵀ = U D Vᵀ`, the least-squares similarity is
//! `R = U S Vᵀ` with `S = diag(1, 1, det(U)det(V) < 0 ? −1 : 1)` (eq. 39–40),
//! `c = tr(D S) / σx²` (eq. 42; 1 for SE(3)), `t = μy − c R μx` (eq. 41).
//! As in evo, fewer than two singular values above machine epsilon (all positions on one line or
//! one point) make the problem degenerate, which is an error, not a silent number.
//!
//! Origin alignment maps the first estimated pose onto the first ground-truth pose:
//! `T = gt_0 ∘ est_0⁻¹`, applied on the left of every estimated pose.

use super::traj::{Se3, Trajectory};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};

/// How the estimate is aligned before errors are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Align {
    /// Rigid Umeyama alignment (evo `-a`).
    Se3,
    /// Similarity Umeyama alignment, scale included (evo `-as`).
    Sim3,
    /// First pose onto first pose (evo `--align_origin`).
    Origin,
    /// Compare as given.
    None,
}

/// A similarity `y = s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Sim3 {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub scale: f64,
}

impl Sim3 {
    fn new(r: &Matrix3<f64>, t: &Vector3<f64>, scale: f64) -> Self {
        Sim3 {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [t.x, t.y, t.z],
            scale,
        }
    }
}

fn mean(points: &[Vector3<f64>]) -> Vector3<f64> {
    points.iter().fold(Vector3::zeros(), |a, p| a + p) / points.len() as f64
}

/// Umeyama's least-squares `(R, t, c)` with `y ≈ c R x + t`.
pub fn umeyama(
    x: &[Vector3<f64>],
    y: &[Vector3<f64>],
    with_scale: bool,
) -> Result<(Matrix3<f64>, Vector3<f64>, f64)> {
    if x.len() != y.len() || x.is_empty() {
        return Err(Error::Eval(format!(
            "alignment needs equally many points on both sides, got {} and {}",
            x.len(),
            y.len()
        )));
    }
    let n = x.len() as f64;
    let (mx, my) = (mean(x), mean(y));
    let sigma_x = x.iter().map(|p| (p - mx).norm_squared()).sum::<f64>() / n;
    let outer = x.iter().zip(y).fold(Matrix3::zeros(), |a, (px, py)| {
        a + (py - my) * (px - mx).transpose()
    });
    let cov = outer * (1.0 / n);
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(degenerate());
    };
    let d = svd.singular_values;
    if d.iter().filter(|&&v| v > f64::EPSILON).count() < 2 {
        return Err(degenerate());
    }
    let mut s = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        // The sign flip goes on the smallest singular value (numpy sorts them descending).
        s[d.imin()] = -1.0;
    }
    let r = u * Matrix3::from_diagonal(&s) * v_t;
    let c = if with_scale { d.dot(&s) / sigma_x } else { 1.0 };
    if !c.is_finite() || c <= 0.0 {
        return Err(degenerate());
    }
    let t = my - c * (r * mx);
    Ok((r, t, c))
}

fn degenerate() -> Error {
    Error::Eval(
        "degenerate covariance rank, Umeyama alignment is not possible (the positions lie on a \
         line or at one point); use --align origin or --align none"
            .to_string(),
    )
}

/// Aligns `est` (in place) to `gt`, which must be associated pose by pose. Returns the applied
/// transform (`None` for [`Align::None`]).
pub fn align(est: &mut Trajectory, gt: &Trajectory, mode: Align) -> Result<Option<Sim3>> {
    match mode {
        Align::None => Ok(None),
        Align::Origin => align_origin(est, gt).map(Some),
        Align::Se3 | Align::Sim3 => {
            let x: Vec<Vector3<f64>> = est.positions().collect();
            let y: Vec<Vector3<f64>> = gt.positions().collect();
            let (r, t, c) = umeyama(&x, &y, mode == Align::Sim3)?;
            let tf = Se3 { r, t };
            for p in &mut est.poses {
                p.t *= c;
                *p = tf.compose(p);
            }
            Ok(Some(Sim3::new(&r, &t, c)))
        }
    }
}

fn align_origin(est: &mut Trajectory, gt: &Trajectory) -> Result<Sim3> {
    let (Some(e0), Some(g0)) = (est.poses.first(), gt.poses.first()) else {
        return Err(Error::Eval("can't align an empty trajectory".to_string()));
    };
    let tf = g0.compose(&e0.inverse());
    for p in &mut est.poses {
        *p = tf.compose(p);
    }
    Ok(Sim3::new(&tf.r, &tf.t, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::rot::quaternion_matrix;

    #[test]
    fn recovers_a_known_similarity() {
        let r = quaternion_matrix([0.9, 0.1, -0.3, 0.2]);
        let t = Vector3::new(1.0, -2.0, 0.5);
        let x: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let f = i as f64;
                Vector3::new(f.sin() * 3.0, f * 0.2, (f * 0.7).cos())
            })
            .collect();
        let y: Vec<Vector3<f64>> = x.iter().map(|p| 2.5 * (r * p) + t).collect();
        let (r2, t2, c2) = umeyama(&x, &y, true).unwrap();
        assert!((r2 - r).abs().max() < 1e-12);
        assert!((t2 - t).abs().max() < 1e-12);
        assert!((c2 - 2.5).abs() < 1e-12);
    }

    #[test]
    fn straight_line_is_degenerate() {
        let x: Vec<Vector3<f64>> = (0..10).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        let y: Vec<Vector3<f64>> = x.iter().map(|p| p * 2.0).collect();
        let err = umeyama(&x, &y, false).unwrap_err().to_string();
        assert!(err.contains("degenerate"), "{err}");
    }
}

#[cfg(test)]
mod origin_tests {
    use super::*;
    use crate::eval::rot::quaternion_matrix;

    #[test]
    fn origin_alignment_maps_first_pose_onto_first_pose() {
        let pose = |q: [f64; 4], t: [f64; 3]| Se3 {
            r: quaternion_matrix(q),
            t: Vector3::from(t),
        };
        let gt = Trajectory {
            poses: vec![pose([0.9, 0.1, 0.0, 0.3], [1.0, 2.0, 3.0]), Se3::identity()],
            ..Default::default()
        };
        let mut est = Trajectory {
            poses: vec![
                pose([0.5, 0.5, 0.5, 0.5], [-4.0, 0.0, 1.0]),
                Se3::identity(),
            ],
            ..Default::default()
        };
        let relative_before = est.poses[0].relative(&est.poses[1]);
        align(&mut est, &gt, Align::Origin).unwrap();
        assert!((est.poses[0].r - gt.poses[0].r).abs().max() < 1e-12);
        assert!((est.poses[0].t - gt.poses[0].t).norm() < 1e-12);
        // Relative motion is unchanged.
        let relative_after = est.poses[0].relative(&est.poses[1]);
        assert!((relative_after.t - relative_before.t).norm() < 1e-12);
    }
}
