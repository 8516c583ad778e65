//! The IMU preintegration factor between states i and j (Forster eq. 45; the IMU term of the
//! paper's eq. 9; LIO-Livox `Cost_NavState_PRV_Bias` without its bias part, anchors 3.A.8).
//!
//! Keys `[pose_i, vel_i, bias_i, pose_j, vel_j]`; the bias random walk is a separate
//! [`super::BiasRandomWalkFactor`]. With the preintegrated mean corrected to `bias_i`
//! (`dR, dv, dp`), residual order `[rotation, position, velocity]`:
//! - `r_R = Log(dR^T R_i^T R_j)`
//! - `r_p = R_i^T (p_j - p_i - v_i dt - g dt^2 / 2) - dp`
//! - `r_v = R_i^T (v_j - v_i - g dt) - dv`
//!
//! whitened by `L^-1` with `L L^T` the preintegration covariance (same order).
//!
//! Gravity `g` (world frame) is either a constant ([`ImuFactor::new`]) or a sixth variable
//! ([`ImuFactor::with_gravity`], a `Vec3`): the sliding window estimates it, because the
//! initializer cannot tell a tilt from a horizontal accelerometer bias at rest, and a world
//! frame tilted by 1.5 degrees leaves 0.26 m/s^2 of gravity that no body-frame bias explains once
//! the platform turns.

use super::{dyn_mat, sqrt_information};
use crate::geom::lie::{exp_so3, hat, log_so3, right_jacobian_inv_so3, right_jacobian_so3};
use crate::imu::Preintegration;
use crate::solver::factor::{Factor, Linearization};
use crate::solver::variable::{Value, VarId, VarKind};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct ImuFactor {
    /// `[pose_i, vel_i, bias_i, pose_j, vel_j]`, then `gravity` when it is a variable.
    keys: Vec<VarId>,
    preint: Preintegration,
    gravity: Vector3<f64>,
    sqrt_info: DMatrix<f64>,
}

/// The keys of one IMU factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImuKeys {
    pub pose_i: VarId,
    pub vel_i: VarId,
    pub bias_i: VarId,
    pub pose_j: VarId,
    pub vel_j: VarId,
}

impl ImuFactor {
    /// `None` when the preintegration covariance is not positive definite (an empty interval).
    pub fn new(keys: ImuKeys, preint: Preintegration, gravity: Vector3<f64>) -> Option<Self> {
        let sqrt_info = sqrt_information(&dyn_mat(preint.covariance()))?;
        let k = vec![
            keys.pose_i,
            keys.vel_i,
            keys.bias_i,
            keys.pose_j,
            keys.vel_j,
        ];
        Some(ImuFactor {
            keys: k,
            preint,
            gravity,
            sqrt_info,
        })
    }

    /// Like [`ImuFactor::new`], with the world gravity vector the variable `gravity` (`Vec3`).
    pub fn with_gravity(keys: ImuKeys, preint: Preintegration, gravity: VarId) -> Option<Self> {
        let mut f = Self::new(keys, preint, Vector3::zeros())?;
        f.keys.push(gravity);
        Some(f)
    }

    fn gravity_is_variable(&self) -> bool {
        self.keys.len() == 6
    }

    pub fn preintegration(&self) -> &Preintegration {
        &self.preint
    }

    /// Replaces the preintegration (after `repropagate`), recomputing the whitening.
    pub fn set_preintegration(&mut self, preint: Preintegration) -> Option<()> {
        self.sqrt_info = sqrt_information(&dyn_mat(preint.covariance()))?;
        self.preint = preint;
        Some(())
    }
}

impl Factor for ImuFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        let mut k = vec![
            VarKind::Pose,
            VarKind::Vec3,
            VarKind::Bias,
            VarKind::Pose,
            VarKind::Vec3,
        ];
        if self.gravity_is_variable() {
            k.push(VarKind::Vec3);
        }
        k
    }
    fn dim(&self) -> usize {
        9
    }
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let st = self.errors(values)?;
        let s = &self.sqrt_info;
        let (j_pose_i, j_vel_i) = self.jacobians_i(&st);
        let (j_pose_j, j_vel_j) = jacobians_j(&st);
        let mut jacobians = vec![
            s * dyn_mat(&j_pose_i),
            s * dyn_mat(&j_vel_i),
            s * dyn_mat(&self.jacobian_bias(&st)),
            s * dyn_mat(&j_pose_j),
            s * dyn_mat(&j_vel_j),
        ];
        if self.gravity_is_variable() {
            // d e_p / d g = -R_i^T dt^2 / 2, d e_v / d g = -R_i^T dt.
            let dt = self.preint.dt_s();
            let mut jg = SMatrix::<f64, 9, 3>::zeros();
            jg.fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&(-0.5 * dt * dt * st.ri_t));
            jg.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-dt * st.ri_t));
            jacobians.push(s * dyn_mat(&jg));
        }
        Some(Linearization {
            residual: s * DVector::from_column_slice(st.residual.as_slice()),
            jacobians,
        })
    }
    fn name(&self) -> &'static str {
        "imu"
    }
}

/// The unwhitened residual and the intermediate terms its Jacobians need.
struct ImuErrors {
    residual: SMatrix<f64, 9, 1>,
    /// `R_i^T (p_j - p_i - v_i dt - g dt^2/2)` and `R_i^T (v_j - v_i - g dt)`.
    e_p: Vector3<f64>,
    e_v: Vector3<f64>,
    r_rot: Vector3<f64>,
    jr_inv: Matrix3<f64>,
    ri_t: Matrix3<f64>,
    rj: Matrix3<f64>,
    dbg: Vector3<f64>,
}

impl ImuFactor {
    fn errors(&self, values: &[&Value]) -> Option<ImuErrors> {
        let ti = values.first()?.as_pose()?;
        let vi = values.get(1)?.as_vec3()?;
        let bi = values.get(2)?.as_bias()?;
        let tj = values.get(3)?.as_pose()?;
        let vj = values.get(4)?.as_vec3()?;
        let g = if self.gravity_is_variable() {
            values.get(5)?.as_vec3()?
        } else {
            &self.gravity
        };
        let dt = self.preint.dt_s();
        let d = self.preint.correct(bi);
        let ri_t = ti.rotation.inverse().to_rotation_matrix().into_inner();
        let (pi, pj) = (ti.translation.vector, tj.translation.vector);
        let e_p = ri_t * (pj - pi - vi * dt - 0.5 * dt * dt * g);
        let e_v = ri_t * (vj - vi - g * dt);
        let r_rot = log_so3(&(d.rotation.inverse() * ti.rotation.inverse() * tj.rotation));
        let mut residual = SMatrix::<f64, 9, 1>::zeros();
        residual.fixed_rows_mut::<3>(0).copy_from(&r_rot);
        residual
            .fixed_rows_mut::<3>(3)
            .copy_from(&(e_p - d.position));
        residual
            .fixed_rows_mut::<3>(6)
            .copy_from(&(e_v - d.velocity));
        Some(ImuErrors {
            residual,
            e_p,
            e_v,
            r_rot,
            jr_inv: right_jacobian_inv_so3(&r_rot),
            ri_t,
            rj: tj.rotation.to_rotation_matrix().into_inner(),
            dbg: bi.gyro - self.preint.bias_lin().gyro,
        })
    }

    /// W.r.t. `[dθ_i, dp_i]` and `v_i`.
    fn jacobians_i(&self, st: &ImuErrors) -> (SMatrix<f64, 9, 6>, SMatrix<f64, 9, 3>) {
        let dt = self.preint.dt_s();
        let mut jp = SMatrix::<f64, 9, 6>::zeros();
        let rot = -st.jr_inv * st.rj.transpose() * st.ri_t.transpose();
        jp.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
        jp.fixed_view_mut::<3, 3>(3, 0).copy_from(&hat(&st.e_p));
        jp.fixed_view_mut::<3, 3>(6, 0).copy_from(&hat(&st.e_v));
        jp.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(-Matrix3::identity()));
        let mut jv = SMatrix::<f64, 9, 3>::zeros();
        jv.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-st.ri_t * dt));
        jv.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-st.ri_t));
        (jp, jv)
    }

    /// W.r.t. `[dbg_i, dba_i]` through the first-order bias correction (Forster eq. 44).
    fn jacobian_bias(&self, st: &ImuErrors) -> SMatrix<f64, 9, 6> {
        let jac = self.preint.jacobians();
        let exp_r_t = exp_so3(&st.r_rot)
            .inverse()
            .to_rotation_matrix()
            .into_inner();
        let j_rot_bg = -st.jr_inv * exp_r_t * right_jacobian_so3(&(jac.r_bg * st.dbg)) * jac.r_bg;
        let mut j = SMatrix::<f64, 9, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&j_rot_bg);
        j.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-jac.p_bg));
        j.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-jac.p_ba));
        j.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-jac.v_bg));
        j.fixed_view_mut::<3, 3>(6, 3).copy_from(&(-jac.v_ba));
        j
    }
}

/// W.r.t. `[dθ_j, dp_j]` and `v_j`.
fn jacobians_j(st: &ImuErrors) -> (SMatrix<f64, 9, 6>, SMatrix<f64, 9, 3>) {
    let mut jp = SMatrix::<f64, 9, 6>::zeros();
    jp.fixed_view_mut::<3, 3>(0, 0).copy_from(&st.jr_inv);
    jp.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(st.ri_t * st.rj));
    let mut jv = SMatrix::<f64, 9, 3>::zeros();
    jv.fixed_view_mut::<3, 3>(6, 0).copy_from(&st.ri_t);
    (jp, jv)
}
