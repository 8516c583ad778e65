//! Relative pose between two poses (pose graphs, non-keyframe refinement).
//!
//! With `T_a`, `T_b` the world-from-body poses and `M = a_from_b` measured:
//! `r_R = Log(R_M^T R_a^T R_b)`, `r_t = R_M^T (R_a^T (t_b - t_a) - t_M)`, i.e. the error of
//! `M^-1 T_a^-1 T_b` in the `[Log, translation]` chart, whitened by `sqrt_info` (6x6, `[rot, trans]`).

use super::dyn_mat;
use crate::geom::Pose;
use crate::geom::lie::{hat, log_so3, right_jacobian_inv_so3};
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector, SMatrix};

#[derive(Clone, Debug, PartialEq)]
pub struct BetweenFactor {
    keys: [VarId; 2],
    a_from_b: Pose,
    sqrt_info: DMatrix<f64>,
}

impl BetweenFactor {
    /// `None` when `sqrt_info` is not 6x6.
    pub fn new(a: VarId, b: VarId, a_from_b: Pose, sqrt_info: DMatrix<f64>) -> Option<Self> {
        (sqrt_info.shape() == (6, 6)).then_some(BetweenFactor {
            keys: [a, b],
            a_from_b,
            sqrt_info,
        })
    }
}

impl Factor for BetweenFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Pose, VarKind::Pose]
    }
    fn dim(&self) -> usize {
        6
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let (ta, tb) = (values.first()?.as_pose()?, values.get(1)?.as_pose()?);
        let ra = ta.rotation.to_rotation_matrix().into_inner();
        let rb = tb.rotation.to_rotation_matrix().into_inner();
        let rm_t = self
            .a_from_b
            .rotation
            .inverse()
            .to_rotation_matrix()
            .into_inner();
        let rel_t = ra.transpose() * (tb.translation.vector - ta.translation.vector);
        let r_rot =
            log_so3(&(self.a_from_b.rotation.inverse() * ta.rotation.inverse() * tb.rotation));
        let r_t = rm_t * (rel_t - self.a_from_b.translation.vector);
        let jri = right_jacobian_inv_so3(&r_rot);
        let mut ja = SMatrix::<f64, 6, 6>::zeros();
        ja.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-jri * rb.transpose() * ra));
        ja.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(rm_t * hat(&rel_t)));
        ja.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rm_t));
        let mut jb = SMatrix::<f64, 6, 6>::zeros();
        jb.fixed_view_mut::<3, 3>(0, 0).copy_from(&jri);
        jb.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(rm_t * ra.transpose() * rb));
        let r = DVector::from_iterator(6, r_rot.iter().chain(r_t.iter()).copied());
        Some(Linearization {
            residual: &self.sqrt_info * r,
            jacobians: vec![
                &self.sqrt_info * dyn_mat(&ja),
                &self.sqrt_info * dyn_mat(&jb),
            ],
        })
    }
    fn name(&self) -> &'static str {
        "between"
    }
}
