//! Point-to-plane residual (the paper's eq. 12): a body-frame point `p_b` mapped by
//! `world_from_body` against the world plane `n . x + d = 0` (unit `n`):
//! `r = w (n . (R p_b + t) + d)`, `w` the square-root weight (1 / sigma, times any
//! geometric weight the caller chooses). Jacobian w.r.t. `[dθ, dt]` (body-frame
//! perturbation, `docs/CONVENTIONS.md`): `[-w n^T R hat(p_b), w n^T R]`.

use crate::geom::lie::hat;
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct PointToPlaneFactor {
    keys: [VarId; 1],
    point_body: Vector3<f64>,
    normal: Vector3<f64>,
    offset: f64,
    weight: f64,
}

impl PointToPlaneFactor {
    /// `normal` is normalized here; `None` when it has no length or the inputs are not finite.
    pub fn new(
        pose: VarId,
        point_body: Vector3<f64>,
        normal: Vector3<f64>,
        offset: f64,
        weight: f64,
    ) -> Option<Self> {
        let len = normal.norm();
        let finite = point_body
            .iter()
            .chain(normal.iter())
            .all(|x| x.is_finite())
            && offset.is_finite()
            && weight.is_finite();
        (finite && len > 1e-12).then(|| PointToPlaneFactor {
            keys: [pose],
            point_body,
            normal: normal / len,
            offset: offset / len,
            weight,
        })
    }
}

impl Factor for PointToPlaneFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Pose]
    }
    fn dim(&self) -> usize {
        1
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let t = values.first()?.as_pose()?;
        let pw = t * nalgebra::Point3::from(self.point_body);
        let r = self.weight * (self.normal.dot(&pw.coords) + self.offset);
        let rot = t.rotation.to_rotation_matrix().into_inner();
        let j_rot = -(self.normal.transpose() * rot * hat(&self.point_body)) * self.weight;
        let j_t = self.normal.transpose() * rot * self.weight;
        let j = DMatrix::from_iterator(1, 6, j_rot.iter().chain(j_t.iter()).copied());
        Some(Linearization {
            residual: DVector::from_element(1, r),
            jacobians: vec![j],
        })
    }
    fn name(&self) -> &'static str {
        "point_to_plane"
    }
}
