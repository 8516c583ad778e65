//! All LiDAR residuals of one window keyframe as one solver factor: the merged frame's edge and
//! plane points (body frame) against lines and planes of the local map (paper eq. 11-12),
//! correspondences found once per window solve at the keyframe's current estimate.
//!
//! Why one factor per keyframe instead of one per point: the solver's assembly then adds one
//! `6 x 6` block per keyframe (`J^T J` over the stacked rows) instead of thousands of `1 x 6`
//! factors, each with its own heap-allocated Jacobian; the window solve stays cheap (issue 9).
//! The robust kernel is applied per point inside the factor (IRLS: rows scaled by
//! `sqrt(rho'(s_i))`), and [`Factor::residual`] returns rows whose squared norms are `rho(s_i)`,
//! so the solver's cost `1/2 |r|^2` is exactly `1/2 sum_i rho(s_i)`.
//!
//! Outliers: before the factor is built, [`gate_correspondences`] drops matches beyond a robust
//! multiple of the frame's median distance (scan-to-map's adaptive gate), re-evaluated at every
//! correspondence search.
//!
//! Noise per point ([`LidarNoise`]): `sigma^2 = sigma_m^2 + (bearing_sigma_rad * r)^2 * g`, with
//! `sigma_m` the range noise of the point's own sensor ([`Correspondence`] carries it: a fused
//! window weighs a VLP-16's points by its 3 cm and a Horizon's by its 2 cm),
//! `r` the point's range from the body origin (the sensors sit a few centimetres from it) and
//! `g` the share of a bearing error that lies along the residual: `1 - (b . n)^2` for a plane
//! (`b` the beam, `n` the normal; zero for a wall seen head-on, one at grazing incidence) and
//! `(1 + (b . d)^2) / 2` per row for a line along `d`. An attitude error of the pose a map point
//! was inserted with moves it across the beam by `r` times that error, so far points on surfaces
//! seen at grazing incidence (the floor ahead of a forward-looking solid-state LiDAR) know less
//! about the pose than their range noise says; without this term they turn a small pitch error
//! into a height drift (docs/estimator.md). The weights are fixed when the factor is built, at
//! the estimate of the correspondence search, like the matches themselves.
//!
//! Residuals, with `p_w = R p_b + t` and the perturbation `R Exp(dθ)`, `t + R dt`
//! (`d p_w / d [dθ, dt] = [-R hat(p_b), R]`):
//! - plane (eq. 12, centroid/normal form): `r = (n . (p_w - c)) / sigma`, one row;
//! - line (eq. 11): `r = (I - d d^T)(p_w - a) / sigma`, three rows (rank 2): the distance
//!   vector to the line, which has a smooth Jacobian at zero distance (the scalar distance
//!   does not).

use super::local_map::LocalMap;
use crate::calib::SensorId;
use crate::features::FeaturePoint;
use crate::geom::Pose;
use crate::geom::lie::hat;
use crate::solver::factor::{Factor, Linearization, Loss};
use crate::solver::variable::{Value, VarId, VarKind};
use crate::spatial::Neighbour;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rayon::prelude::*;

/// One matched feature point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Correspondence {
    /// Body point against the world plane through `centroid` with unit `normal`.
    Plane {
        point_body: Vector3<f64>,
        centroid: Vector3<f64>,
        normal: Vector3<f64>,
        /// Range noise of the point's sensor, 1 sigma (m).
        sigma_m: f64,
    },
    /// Body point against the world line through `point` along unit `direction`;
    /// `spread_m` is the edge point's own sampling uncertainty (`FeaturePoint::spread_m`).
    Line {
        point_body: Vector3<f64>,
        point: Vector3<f64>,
        direction: Vector3<f64>,
        spread_m: f64,
        /// Range noise of the point's sensor, 1 sigma (m).
        sigma_m: f64,
    },
}

impl Correspondence {
    fn rows(&self) -> usize {
        match self {
            Correspondence::Plane { .. } => 1,
            Correspondence::Line { .. } => 3,
        }
    }

    /// Share of a bearing (attitude) error of variance 1 per axis across the beam that lies
    /// along one residual row (module docs), at `world_from_body`.
    fn bearing_gain(&self, world_from_body: &Pose) -> f64 {
        let pb = self.point_body();
        let r = pb.norm();
        if r <= 0.0 {
            return 0.0;
        }
        let beam = world_from_body.rotation * (pb / r);
        match self {
            Correspondence::Plane { normal, .. } => 1.0 - beam.dot(normal).powi(2),
            Correspondence::Line { direction, .. } => 0.5 * (1.0 + beam.dot(direction).powi(2)),
        }
    }

    fn sigma_m(&self) -> f64 {
        match self {
            Correspondence::Plane { sigma_m, .. } | Correspondence::Line { sigma_m, .. } => {
                *sigma_m
            }
        }
    }

    fn point_body(&self) -> &Vector3<f64> {
        match self {
            Correspondence::Plane { point_body, .. } | Correspondence::Line { point_body, .. } => {
                point_body
            }
        }
    }

    /// Distance of `p_w` from the plane or line (m): the norm of the unwhitened residual.
    fn distance_m(&self, p_w: &Vector3<f64>) -> f64 {
        match self {
            Correspondence::Plane {
                centroid, normal, ..
            } => normal.dot(&(p_w - centroid)).abs(),
            Correspondence::Line {
                point, direction, ..
            } => {
                let d = p_w - point;
                (d - direction * direction.dot(&d)).norm()
            }
        }
    }

    /// `(P, P (p_w - a))`: the projection onto the residual space and the unwhitened residual.
    fn project(&self, p_w: &Vector3<f64>) -> (DMatrix<f64>, DVector<f64>) {
        match self {
            Correspondence::Plane {
                centroid, normal, ..
            } => (
                DMatrix::from_row_slice(1, 3, normal.as_slice()),
                DVector::from_element(1, normal.dot(&(p_w - centroid))),
            ),
            Correspondence::Line {
                point, direction, ..
            } => {
                let p = Matrix3::identity() - direction * direction.transpose();
                let r = p * (p_w - point);
                (
                    DMatrix::from_column_slice(3, 3, p.as_slice()),
                    DVector::from_column_slice(r.as_slice()),
                )
            }
        }
    }
}

/// Finds the correspondences of a frame's features at `world_from_body` (fixed chunks in
/// parallel, collected in order: deterministic for any thread count); `sigma_m` gives each
/// point's range noise from its sensor.
pub fn find_correspondences(
    edges: &[FeaturePoint],
    planes: &[FeaturePoint],
    map: &LocalMap,
    world_from_body: &Pose,
    max_dist_m: f64,
    sigma_m: &(dyn Fn(SensorId) -> f64 + Sync),
) -> Vec<Correspondence> {
    const CHUNK: usize = 256;
    let edge_parts: Vec<Vec<Correspondence>> = edges
        .par_chunks(CHUNK)
        .map(|c| {
            let mut scratch: Vec<Neighbour> = Vec::new();
            c.iter()
                .filter_map(|f| {
                    let q = world_from_body.transform_point(&f.xyz.into()).coords;
                    let m = map.edge_match(&q, max_dist_m, &mut scratch)?;
                    Some(Correspondence::Line {
                        point_body: f.xyz,
                        point: m.point,
                        direction: m.direction,
                        spread_m: f64::from(f.spread_m),
                        sigma_m: sigma_m(f.sensor),
                    })
                })
                .collect()
        })
        .collect();
    let plane_parts: Vec<Vec<Correspondence>> = planes
        .par_chunks(CHUNK)
        .map(|c| {
            let mut scratch: Vec<Neighbour> = Vec::new();
            c.iter()
                .filter_map(|f| {
                    let q = world_from_body.transform_point(&f.xyz.into()).coords;
                    let m = map.plane_match(&q, max_dist_m, &mut scratch)?;
                    Some(Correspondence::Plane {
                        point_body: f.xyz,
                        centroid: m.centroid,
                        normal: m.normal,
                        sigma_m: sigma_m(f.sensor),
                    })
                })
                .collect()
        })
        .collect();
    edge_parts
        .into_iter()
        .chain(plane_parts)
        .flatten()
        .collect()
}

/// `gate_sigmas` robust standard deviations of `distances_m` (1.4826 x their median), at least
/// `gate_min_m`; infinite (no gate) without distances. Reorders `distances_m`.
pub(crate) fn robust_gate_m(distances_m: &mut [f64], gate_sigmas: f64, gate_min_m: f64) -> f64 {
    if distances_m.is_empty() {
        return f64::INFINITY;
    }
    // the element a full sort would put at the middle, found in linear time
    let mid = distances_m.len() / 2;
    let (_, median_m, _) = distances_m.select_nth_unstable_by(mid, f64::total_cmp);
    (gate_sigmas * 1.4826 * *median_m).max(gate_min_m)
}

/// The outlier gate (scan-to-map's, `scan_to_map::ScanToMapParams::gate_sigmas`): keeps the
/// correspondences whose point-to-plane / point-to-line distance at `world_from_body` is at
/// most `gate_sigmas` robust standard deviations of this set's distances (1.4826 x their
/// median), and never gates below `gate_min_m`. Order is preserved (deterministic). A wrong
/// match (a neighbourhood straddling a corner, a plane fitted across a door frame) has a
/// residual of decimetres; the Huber kernel bounds its weight but keeps a constant pull, which
/// the window, unlike the single-pose solve, accumulates over keyframes.
pub fn gate_correspondences(
    matches: Vec<Correspondence>,
    world_from_body: &Pose,
    gate_sigmas: f64,
    gate_min_m: f64,
) -> Vec<Correspondence> {
    let distances_m: Vec<f64> = matches
        .iter()
        .map(|m| {
            let p_w = world_from_body.transform_point(&(*m.point_body()).into());
            m.distance_m(&p_w.coords)
        })
        .collect();
    let gate_m = robust_gate_m(&mut distances_m.clone(), gate_sigmas, gate_min_m);
    matches
        .into_iter()
        .zip(distances_m)
        .filter(|(_, d)| *d <= gate_m)
        .map(|(m, _)| m)
        .collect()
}

/// Noise model of one point residual (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarNoise {
    /// Attitude uncertainty that grows with range across the beam (rad); 0 for a constant sigma.
    pub bearing_sigma_rad: f64,
    /// Add each edge point's sampling spread (`Correspondence::Line::spread_m`) to its variance.
    pub edge_spread: bool,
}

impl LidarNoise {
    fn inv_sigma(&self, m: &Correspondence, world_from_body: &Pose) -> f64 {
        let across_m = self.bearing_sigma_rad * m.point_body().norm();
        let spread_m = match m {
            Correspondence::Line { spread_m, .. } if self.edge_spread => *spread_m,
            _ => 0.0,
        };
        let var = m.sigma_m().powi(2)
            + across_m.powi(2) * m.bearing_gain(world_from_body)
            + spread_m.powi(2);
        1.0 / var.sqrt()
    }
}

/// All LiDAR residuals of one keyframe pose (see module docs).
#[derive(Clone, Debug)]
pub struct KeyframeLidarFactor {
    keys: [VarId; 1],
    matches: Vec<Correspondence>,
    /// `1 / sigma` of each match's residual rows (m^-1).
    inv_sigma: Vec<f64>,
    loss: Loss,
    rows: usize,
}

impl KeyframeLidarFactor {
    /// `None` without correspondences, with a match whose `sigma_m` is not positive or a
    /// negative `noise.bearing_sigma_rad`. The per-point weights are evaluated at `world_from_body`.
    pub fn new(
        pose: VarId,
        matches: Vec<Correspondence>,
        noise: LidarNoise,
        world_from_body: &Pose,
        loss: Loss,
    ) -> Option<KeyframeLidarFactor> {
        let ok = !matches.is_empty()
            && matches
                .iter()
                .all(|m| m.sigma_m().is_finite() && m.sigma_m() > 0.0)
            && noise.bearing_sigma_rad.is_finite()
            && noise.bearing_sigma_rad >= 0.0;
        let rows = matches.iter().map(Correspondence::rows).sum();
        let inv_sigma = matches
            .iter()
            .map(|m| noise.inv_sigma(m, world_from_body))
            .collect();
        ok.then_some(KeyframeLidarFactor {
            keys: [pose],
            matches,
            inv_sigma,
            loss,
            rows,
        })
    }

    pub fn num_matches(&self) -> usize {
        self.matches.len()
    }

    /// Whitened per-point residuals and Jacobians at `pose`, with `f(s)` scaling each point's
    /// rows (`s` its squared whitened residual).
    fn stacked(&self, pose: &Pose, jac: bool, f: impl Fn(f64) -> f64) -> Linearization {
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        let mut r = DVector::zeros(self.rows);
        let mut j = DMatrix::zeros(if jac { self.rows } else { 0 }, 6);
        let mut row = 0;
        for (m, &inv_sigma) in self.matches.iter().zip(&self.inv_sigma) {
            let pb = m.point_body();
            let p_w = rot * pb + pose.translation.vector;
            let (proj, res) = m.project(&p_w);
            let res = res * inv_sigma;
            let k = f(res.norm_squared());
            r.rows_mut(row, res.len()).copy_from(&(&res * k));
            if jac {
                let d_rot = -(rot * hat(pb));
                let scale = inv_sigma * k;
                let jr = &proj * DMatrix::from_column_slice(3, 3, d_rot.as_slice()) * scale;
                let jt = &proj * DMatrix::from_column_slice(3, 3, rot.as_slice()) * scale;
                j.view_mut((row, 0), (res.len(), 3)).copy_from(&jr);
                j.view_mut((row, 3), (res.len(), 3)).copy_from(&jt);
            }
            row += res.len();
        }
        Linearization {
            residual: r,
            jacobians: vec![j],
        }
    }
}

impl Factor for KeyframeLidarFactor {
    fn keys(&self) -> &[VarId] {
        &self.keys
    }
    fn kinds(&self) -> Vec<VarKind> {
        vec![VarKind::Pose]
    }
    fn dim(&self) -> usize {
        self.rows
    }
    /// IRLS rows: residual and Jacobian scaled by `sqrt(rho'(s))`.
    fn linearize(&self, values: &[&Value]) -> Option<Linearization> {
        let pose = values.first()?.as_pose()?;
        Some(self.stacked(pose, true, |s| self.loss.evaluate(s).1.max(0.0).sqrt()))
    }
    /// Rows with squared norm `rho(s)` (the exact robust cost).
    fn residual(&self, values: &[&Value]) -> Option<DVector<f64>> {
        let pose = values.first()?.as_pose()?;
        let scale = |s: f64| {
            if s > 1e-300 {
                (self.loss.evaluate(s).0 / s).max(0.0).sqrt()
            } else {
                1.0
            }
        };
        Some(self.stacked(pose, false, scale).residual)
    }
    fn name(&self) -> &'static str {
        "keyframe_lidar"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::numeric::check_jacobians;
    use nalgebra::{Translation3, UnitQuaternion};

    fn factor(delta: f64) -> KeyframeLidarFactor {
        let matches = vec![
            Correspondence::Plane {
                point_body: Vector3::new(2.0, -1.0, 0.5),
                centroid: Vector3::new(3.0, 0.0, 0.0),
                normal: Vector3::new(1.0, 0.2, -0.1).normalize(),
                sigma_m: 0.05,
            },
            Correspondence::Line {
                point_body: Vector3::new(-1.0, 4.0, 1.0),
                point: Vector3::new(0.0, 3.0, 0.0),
                direction: Vector3::new(0.1, 0.3, 1.0).normalize(),
                spread_m: 0.0,
                sigma_m: 0.05,
            },
        ];
        let noise = LidarNoise {
            bearing_sigma_rad: 0.002,
            edge_spread: false,
        };
        let at = Pose::identity();
        KeyframeLidarFactor::new(VarId(0), matches, noise, &at, Loss::Huber { delta }).unwrap()
    }

    /// The range term: a wall seen head-on keeps the range sigma at any distance, the floor
    /// at grazing incidence 10 m away gets `sqrt(sigma^2 + (10 m * bearing)^2)`, and a zero
    /// bearing sigma is the constant model.
    #[test]
    fn noise_grows_with_range_across_the_beam_only() {
        let noise = LidarNoise {
            bearing_sigma_rad: 0.002,
            edge_spread: false,
        };
        let at = Pose::identity();
        // a plane point 10 m ahead, its normal and its sensor's range noise
        let plane_ahead = |normal: Vector3<f64>, sigma_m: f64| Correspondence::Plane {
            point_body: Vector3::new(10.0, 0.0, 0.0),
            centroid: Vector3::new(10.0, 0.0, 0.0),
            normal,
            sigma_m,
        };
        let head_on = plane_ahead(Vector3::x(), 0.02);
        let grazing = plane_ahead(Vector3::z(), 0.02);
        assert!((1.0 / noise.inv_sigma(&head_on, &at) - 0.02).abs() < 1e-12);
        // Each match keeps its own sensor's range noise (a VLP-16 point beside a Horizon's).
        let spinning = plane_ahead(Vector3::x(), 0.03);
        assert!((1.0 / noise.inv_sigma(&spinning, &at) - 0.03).abs() < 1e-12);
        let no_noise = plane_ahead(Vector3::x(), 0.0);
        let huber = Loss::Huber { delta: 3.0 };
        assert!(
            KeyframeLidarFactor::new(VarId(0), vec![head_on, no_noise], noise, &at, huber)
                .is_none()
        );
        let expect = (0.02f64.powi(2) + 0.02f64.powi(2)).sqrt();
        assert!((1.0 / noise.inv_sigma(&grazing, &at) - expect).abs() < 1e-12);
        // The weights follow the pose: yawed by 90 degrees the head-on wall is grazing.
        let yawed = Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        assert!((1.0 / noise.inv_sigma(&head_on, &yawed) - expect).abs() < 1e-12);
        // A line along the beam: both residual rows are across it (gain 1); across the beam,
        // one of the two (gain 1/2).
        let along = Correspondence::Line {
            point_body: Vector3::new(10.0, 0.0, 0.0),
            point: Vector3::zeros(),
            direction: Vector3::x(),
            spread_m: 0.0,
            sigma_m: 0.02,
        };
        assert!((1.0 / noise.inv_sigma(&along, &at) - expect).abs() < 1e-12);
        let constant = LidarNoise {
            bearing_sigma_rad: 0.0,
            ..noise
        };
        assert_eq!(1.0 / constant.inv_sigma(&grazing, &at), 0.02);
        // An edge point's own sampling spread adds to its variance only when asked for.
        let spread = Correspondence::Line {
            point_body: Vector3::new(10.0, 0.0, 0.0),
            point: Vector3::zeros(),
            direction: Vector3::x(),
            spread_m: 0.03,
            sigma_m: 0.02,
        };
        assert_eq!(1.0 / constant.inv_sigma(&spread, &at), 0.02);
        let with_spread = LidarNoise {
            edge_spread: true,
            ..constant
        };
        let expect_spread = (0.02f64.powi(2) + 0.03f64.powi(2)).sqrt();
        assert!((1.0 / with_spread.inv_sigma(&spread, &at) - expect_spread).abs() < 1e-12);
        assert_eq!(1.0 / with_spread.inv_sigma(&grazing, &at), 0.02);
        let neg = LidarNoise {
            bearing_sigma_rad: -1.0,
            ..noise
        };
        assert!(
            KeyframeLidarFactor::new(
                VarId(0),
                vec![head_on],
                neg,
                &at,
                Loss::Huber { delta: 3.0 }
            )
            .is_none()
        );
    }

    fn pose() -> Value {
        Value::Pose(Pose::from_parts(
            Translation3::new(0.3, -0.2, 0.1),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.4),
        ))
    }

    /// The gate keeps matches within `gate_sigmas` robust sigmas of the median distance, in
    /// order, and uses the distance of the transformed point (plane: signed distance's
    /// magnitude, line: perpendicular distance).
    #[test]
    fn gate_drops_far_matches_and_keeps_order() {
        let plane = |x: f64| Correspondence::Plane {
            point_body: Vector3::new(x, 0.0, 0.0),
            centroid: Vector3::zeros(),
            normal: Vector3::x(),
            sigma_m: 0.02,
        };
        // Distances 0.01, -0.02, 0.015, 0.5 (outlier), 0.012 and a line at 0.3 m.
        let line = Correspondence::Line {
            point_body: Vector3::new(0.0, 0.3, 5.0),
            point: Vector3::zeros(),
            direction: Vector3::z(),
            spread_m: 0.0,
            sigma_m: 0.02,
        };
        let all = vec![
            plane(0.01),
            plane(-0.02),
            plane(0.015),
            plane(0.5),
            line,
            plane(0.012),
        ];
        let kept = gate_correspondences(all.clone(), &Pose::identity(), 3.0, 0.01);
        // Median distance 0.015 -> gate 3 * 1.4826 * 0.015 = 0.0667 m.
        assert_eq!(kept, vec![all[0], all[1], all[2], all[5]]);
        // The floor: with a tiny median the gate is gate_min_m.
        let tight = vec![
            plane(1e-4),
            plane(2e-4),
            plane(3e-4),
            plane(0.009),
            plane(0.02),
        ];
        let kept = gate_correspondences(tight.clone(), &Pose::identity(), 3.0, 0.01);
        assert_eq!(kept, tight[..4].to_vec());
        // A pose moves the points before the distances are taken: shifted by -0.3 m in y the
        // line point lies on its line and is kept.
        let shifted = Pose::from_parts(
            Translation3::new(0.0, -0.3, 0.0),
            UnitQuaternion::identity(),
        );
        let kept = gate_correspondences(all.clone(), &shifted, 3.0, 0.01);
        assert_eq!(kept, vec![all[0], all[1], all[2], all[4], all[5]]);
        assert!(gate_correspondences(Vec::new(), &shifted, 3.0, 0.01).is_empty());
    }

    /// In the quadratic region of the kernel the IRLS rows are the plain whitened residuals,
    /// so the analytic Jacobian must match central differences of `residual`.
    #[test]
    fn jacobians_match_numeric_differentiation() {
        let worst = check_jacobians(&factor(1e6), &[pose()], 1e-6).unwrap();
        assert!(worst < 1e-6, "worst relative Jacobian error {worst}");
    }

    /// The residual rows carry the exact robust cost: `|r|^2 = sum rho(s_i)`.
    #[test]
    fn residual_norm_is_the_robust_cost() {
        let f = factor(0.5);
        let v = pose();
        let lin_plain = factor(1e6).residual(&[&v]).unwrap();
        let mut expected = 0.0;
        let (a, b) = (
            lin_plain.rows(0, 1).norm_squared(),
            lin_plain.rows(1, 3).norm_squared(),
        );
        for s in [a, b] {
            expected += Loss::Huber { delta: 0.5 }.evaluate(s).0;
        }
        let got = f.residual(&[&v]).unwrap().norm_squared();
        assert!(
            (got - expected).abs() < 1e-9 * expected.max(1.0),
            "{got} vs {expected}"
        );
        assert!(
            a > 0.25 && b > 0.25,
            "both points must be in the linear part of the kernel"
        );
    }
}
