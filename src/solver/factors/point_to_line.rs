//! Point-to-line residual (the paper's eq. 11): a body-frame point `p_b` mapped by
//! `world_from_body` against the world line through `a` and `b`. The paper's scalar distance
//! `|(p - a) x (p - b)| / |a - b|` is the norm of the 3-vector used here,
//! `r = w ((p - a) x (p - b)) / |a - b|`, which has the same squared cost but a smooth
//! Jacobian at zero distance: `dr/dp = w hat(b - a) / |a - b|`, `dp/d[theta, t] = [-R hat(p_b), R]`
//! (body-frame perturbation).

use super::dyn_mat;
use crate::geom::lie::hat;
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DVector, SMatrix, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct PointToLineFactor {
    keys: [VarId; 1],
    point_body: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    weight: f64,
}

impl PointToLineFactor {
    /// `None` when `a` and `b` (nearly) coincide or an input is not finite.
    pub fn new(
        pose: VarId,
        point_body: Vector3<f64>,
        a: Vector3<f64>,
        b: Vector3<f64>,
        weight: f64,
    ) -> Option<Self> {
        let finite = point_body
            .iter()
            .chain(a.iter())
            .chain(b.iter())
            .all(|x| x.is_finite())
            && weight.is_finite();
        (finite && (b - a).norm() > 1e-9).then_some(PointToLineFactor {
            keys: [pose],
            point_body,
            a,
            b,
            weight,
        })
    }
}

impl Factor for PointToLineFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Pose]
    }
    fn dim(&self) -> usize {
        3
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let t = values.first()?.as_pose()?;
        let pw = (t * nalgebra::Point3::from(self.point_body)).coords;
        let ab = self.b - self.a;
        let scale = self.weight / ab.norm();
        let r = (pw - self.a).cross(&(pw - self.b)) * scale;
        let dr_dp = hat(&ab) * scale;
        let rot = t.rotation.to_rotation_matrix().into_inner();
        let mut j = SMatrix::<f64, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-dr_dp * rot * hat(&self.point_body)));
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(dr_dp * rot));
        Some(Linearization {
            residual: DVector::from_column_slice(r.as_slice()),
            jacobians: vec![dyn_mat(&j)],
        })
    }
    fn name(&self) -> &'static str {
        "point_to_line"
    }
}
