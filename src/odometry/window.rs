//! Tightly-coupled LiDAR-inertial sliding window (the paper's eq. 9-12; LiLi-OM's back end,
//! `docs/anchors.md` 3.A.11): the last `size` keyframes with states `[R, p, v, b_g, b_a]`,
//! jointly optimized with
//! - IMU preintegration factors between consecutive keyframes ([`ImuFactor`], preintegrated at
//!   the older keyframe's bias and re-integrated when that bias estimate moves beyond
//!   [`PreintParams`]),
//! - bias random-walk factors ([`BiasRandomWalkFactor`]),
//! - one [`KeyframeLidarFactor`] per keyframe (its merged edges and planes against the map,
//!   correspondences re-found `rematch_rounds` times per solve at the current estimates and
//!   outlier-gated as in scan-to-map, `lidar_gate_sigmas`), each point weighted by its own
//!   sensor's range noise (the rig's `range_sigma_m`: a fused window does not weigh a VLP-16's
//!   3 cm points like a Horizon's 2 cm ones),
//! - the prior left by marginalizing the oldest keyframe (Schur complement, first-estimate
//!   Jacobians: [`MarginalPriorFactor`] keeps its linearization point), or, while the first
//!   keyframe is still in the window, priors on its pose (gauge), velocity (the start is still)
//!   and bias (the initializer's estimate),
//! - the world gravity vector as one more variable (`estimate_gravity`): its magnitude is the
//!   rig's ([`GravityMagnitudeFactor`]), its direction starts at the initializer's (world z)
//!   with a weak prior (`gravity_tilt_sigma_rad`). The initializer cannot tell a tilt from a
//!   horizontal accelerometer bias at rest; with gravity fixed, the 1.5 degree tilt of the
//!   simulator's office start leaves 0.26 m/s^2 that no body-frame bias explains once the
//!   platform turns, and the window drifted metres after the first U-turn. The world frame stays
//!   the first keyframe's pose (its prior); gravity need not be its -z.
//!
//! Which map the window matches against: a map of the keyframes that have *left* the window
//! (inserted at their final, marginalized estimate), plus the very first keyframe (fixed by its
//! prior). A window keyframe is never matched against its own points: in a map that contains
//! them, each keyframe's residuals would pull it back to the pose at which it was inserted
//! (zero residual there), and the window could not correct it. The price is a lag of `size`
//! keyframes (about 1.5 m at the default keyframe distance), well inside the sensors' range.
//!
//! Degenerate LiDAR geometry (a corridor's axis): the LiDAR factor's information is rank
//! deficient along that direction; the IMU factors and the prior carry it, so the solve stays
//! well posed (no remapping needed here, unlike the single-pose solve).

use super::lidar_factors::{
    KeyframeLidarFactor, LidarNoise, find_correspondences, gate_correspondences,
};
use super::local_map::{LocalMap, LocalMapParams};
use crate::calib::{ImuNoise, LidarKind, SensorId};
use crate::error::{Error, Result};
use crate::features::FeaturePoint;
use crate::imu::{ImuMeasurement, ImuState, PreintParams, Preintegration};
use crate::merge::MergedFrame;
use crate::solver::factors::{
    BiasRandomWalkFactor, GravityMagnitudeFactor, ImuFactor, MarginalPriorFactor, PriorFactor,
    imu::ImuKeys, sqrt_information,
};
use crate::solver::{
    Factor, LmParams, Loss, MarginalParams, Problem, SolveReport, Value, VarId, marginalize,
};
use crate::time::Stamp;
use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[odometry] mode`: which estimator turns sweeps into poses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdometryMode {
    /// Sliding window over keyframes (needs an IMU; falls back to `scan_to_map` without one).
    /// With the LiDAR outlier gate more accurate than `scan_to_map` on the office and hall
    /// scenarios and on par on the corridor, but worse on the street's end-to-end error and
    /// 1.4-4x the CPU (docs/estimator.md), so it is not the default.
    Window,
    /// Single-pose scan-to-map per sweep, IMU used for prediction and deskew. The default: the
    /// most accurate mode measured on the simulator scenarios (docs/benchmarks.md).
    #[default]
    ScanToMap,
}

/// `[odometry]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryParams {
    pub mode: OdometryMode,
}

/// Which map window keyframes are matched against (see module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MatchMap {
    /// The window's own map of keyframes that left the window (plus the first keyframe).
    Marginalized,
    /// The pipeline's local map of recent keyframes (window keyframes included, the newest
    /// one not yet): denser, at the price of older window keyframes also matching their own
    /// points.
    #[default]
    Local,
}

/// `[window]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowParams {
    /// Keyframes in the window (tau).
    pub size: usize,
    pub match_map: MatchMap,
    /// Correspondence searches per window solve (each followed by an LM solve).
    pub rematch_rounds: usize,
    /// LM iterations per round.
    pub lm_iterations: usize,
    /// Correspondence search distance (m); the keyframe estimate is already scan-to-map refined.
    pub max_corr_dist_m: f64,
    /// Standard deviation of one point-to-plane / point-to-line residual at zero range (m), the
    /// same for every sensor; unset (the default), each point has its own sensor's range noise
    /// (the rig's `range_sigma_m`, `calib::LidarCalib`).
    pub lidar_sigma_m: Option<f64>,
    /// Attitude uncertainty that adds `lidar_bearing_sigma_rad x range` across the beam to a
    /// point's sigma, in the share that lies along its residual (`lidar_factors::LidarNoise`):
    /// far points at grazing incidence weigh less. 0 gives a constant sigma per sensor.
    pub lidar_bearing_sigma_rad: f64,
    /// Add each edge point's sampling uncertainty along its channel (`FeaturePoint::spread_m`,
    /// a fraction of the point spacing, so it grows with range) to its variance: far breaks
    /// and unrefined line edges weigh less.
    pub lidar_edge_spread: bool,
    /// Huber threshold on the whitened LiDAR residual (in sigmas).
    pub lidar_huber_sigmas: f64,
    /// Outlier gate on the correspondences of each LiDAR factor, as in scan-to-map: matches
    /// whose residual at the current estimate exceeds `lidar_gate_sigmas` robust standard
    /// deviations (1.4826 x the median residual of that frame's matches) are left out. Huber
    /// alone keeps a constant pull from wrong matches; on the corridor they turned the heading
    /// by 0.5 degrees over the 55 m leg (docs/estimator.md).
    pub lidar_gate_sigmas: f64,
    /// The gate never goes below this (m).
    pub lidar_gate_min_m: f64,
    /// Priors on the first keyframe (the world frame is the first body pose).
    pub first_rotation_sigma_rad: f64,
    pub first_position_sigma_m: f64,
    /// The start is still (the initializer checks it).
    pub first_velocity_sigma_m_s: f64,
    /// Uncertainty of the initializer's gyro bias and of the (unknown) accel bias.
    pub first_gyro_bias_sigma_rad_s: f64,
    pub first_accel_bias_sigma_m_s2: f64,
    /// Estimate the direction of gravity in the window (see module docs).
    pub estimate_gravity: bool,
    /// Prior on the gravity direction around the initializer's (rad, per axis).
    pub gravity_tilt_sigma_rad: f64,
    /// How closely the gravity variable keeps the rig's magnitude (m/s^2).
    pub gravity_magnitude_sigma_m_s2: f64,
    pub preint: PreintParams,
    pub marginal: MarginalParams,
}

impl Default for WindowParams {
    fn default() -> Self {
        WindowParams {
            size: 5,
            match_map: MatchMap::default(),
            rematch_rounds: 2,
            lm_iterations: 4,
            max_corr_dist_m: 1.0,
            lidar_sigma_m: None,
            lidar_bearing_sigma_rad: 0.0,
            lidar_edge_spread: false,
            lidar_huber_sigmas: 3.0,
            lidar_gate_sigmas: 3.0,
            lidar_gate_min_m: 0.01,
            first_rotation_sigma_rad: 1e-4,
            first_position_sigma_m: 1e-4,
            first_velocity_sigma_m_s: 0.02,
            first_gyro_bias_sigma_rad_s: 2e-3,
            first_accel_bias_sigma_m_s2: 0.1,
            estimate_gravity: true,
            gravity_tilt_sigma_rad: 0.05,
            gravity_magnitude_sigma_m_s2: 1e-3,
            preint: PreintParams::default(),
            marginal: MarginalParams::default(),
        }
    }
}

/// One keyframe in the window.
#[derive(Clone, Debug)]
struct Keyframe {
    seq: u64,
    t: Stamp,
    edges: Vec<FeaturePoint>,
    planes: Vec<FeaturePoint>,
    state: ImuState,
    /// Already part of the matching map (only the first keyframe).
    in_map: bool,
}

/// What one window update did (for `run.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowReport {
    pub keyframes: usize,
    pub rounds: usize,
    pub lm_iterations: usize,
    pub initial_cost: f64,
    pub final_cost: f64,
    /// LiDAR correspondences of the newest keyframe in the last round (within the gate).
    pub lidar_matches: usize,
    /// Correspondences of the newest keyframe left out by the outlier gate in the last round.
    pub lidar_gated: usize,
    /// Preintegrations re-integrated because the bias moved.
    pub repropagated: usize,
    pub marginalized: bool,
    /// Standard deviations of the newest keyframe's bias `[gyro (rad/s); accel (m/s^2)]`
    /// from the window's information (`None` when it is singular).
    pub bias_sigma: Option<[f64; 6]>,
    /// Angle between the estimated gravity and the initializer's (deg; 0 when not estimated).
    pub gravity_tilt_deg: f64,
}

/// The sliding window (see module docs).
pub struct SlidingWindow {
    params: WindowParams,
    /// Current estimate of the world gravity vector, and the initializer's.
    gravity: Vector3<f64>,
    gravity_initial: Vector3<f64>,
    noise: ImuNoise,
    /// Range noise of each LiDAR, by `SensorId` (m).
    range_sigma_m: Vec<f64>,
    keyframes: VecDeque<Keyframe>,
    /// `links[i]` preintegrates from `keyframes[i]` to `keyframes[i + 1]`.
    links: VecDeque<Preintegration>,
    prior: Option<MarginalPriorFactor>,
    /// The newest keyframe's state `[pose, velocity, bias]` as the window knows it after its
    /// last solve (a Gaussian at the estimate with the marginal information of the whole
    /// window): the IMU factor of a non-keyframe sweep starts from it.
    newest: Option<MarginalPriorFactor>,
    map: LocalMap,
    map_params: LocalMapParams,
    next_seq: u64,
}

fn pose_id(seq: u64) -> VarId {
    VarId(3 * seq)
}
fn vel_id(seq: u64) -> VarId {
    VarId(3 * seq + 1)
}
fn bias_id(seq: u64) -> VarId {
    VarId(3 * seq + 2)
}
/// The gravity variable (after every keyframe's, so it comes last in the solver's order).
const GRAVITY_ID: VarId = VarId(u64::MAX);

impl SlidingWindow {
    /// `range_sigma_m[id]`: the range noise of LiDAR `SensorId(id)` (`calib::LidarCalib`).
    pub fn new(
        params: &WindowParams,
        map: &LocalMapParams,
        gravity: Vector3<f64>,
        noise: ImuNoise,
        range_sigma_m: Vec<f64>,
    ) -> SlidingWindow {
        SlidingWindow {
            params: params.clone(),
            range_sigma_m,
            gravity,
            gravity_initial: gravity,
            noise,
            keyframes: VecDeque::new(),
            links: VecDeque::new(),
            prior: None,
            newest: None,
            map: LocalMap::new(map),
            map_params: map.clone(),
            next_seq: 0,
        }
    }

    /// The newest keyframe's time and state.
    pub fn latest(&self) -> Option<(Stamp, ImuState)> {
        self.keyframes.back().map(|k| (k.t, k.state))
    }

    /// States of the window keyframes, oldest first.
    pub fn states(&self) -> Vec<(Stamp, ImuState)> {
        self.keyframes.iter().map(|k| (k.t, k.state)).collect()
    }

    pub fn len(&self) -> usize {
        self.keyframes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keyframes.is_empty()
    }

    /// IMU propagation of the newest keyframe's state to `t` (the state of a non-keyframe sweep
    /// before its pose is refined), with the keyframe's bias; `None` before the first keyframe
    /// or without samples.
    pub fn propagate(&self, t: Stamp, imu: &[ImuMeasurement]) -> Option<ImuState> {
        let (t0, state) = self.latest()?;
        if t <= t0 {
            return Some(state);
        }
        let pre = Preintegration::from_measurements(imu, t0, t, state.bias, self.noise).ok()?;
        Some(pre.predict(&state, &self.gravity))
    }

    /// A non-keyframe sweep: its pose and velocity solved against `map` (its LiDAR factor)
    /// and the IMU factor from the newest keyframe. That keyframe's state enters with what the
    /// window knows of it (its marginal: a velocity or accelerometer bias the window could not
    /// pin down stays free for the sweep's LiDAR factor to correct, instead of being integrated
    /// as exact; held fixed only when the marginal is singular). Starts from `pose`
    /// (scan-to-map) and the IMU-propagated velocity; `None` before the first keyframe or when
    /// the IMU interval is empty.
    pub fn refine_frame(
        &self,
        t: Stamp,
        frame: &MergedFrame,
        map: &LocalMap,
        pose: &crate::geom::Pose,
        imu: &[ImuMeasurement],
    ) -> Result<Option<ImuState>> {
        let Some(kf) = self.keyframes.back() else {
            return Ok(None);
        };
        let Some(mut state) = self.propagate(t, imu) else {
            return Ok(None);
        };
        state.world_from_body = *pose;
        if t <= kf.t || map.is_empty() {
            return Ok(Some(state));
        }
        let pre = Preintegration::from_measurements(imu, kf.t, t, kf.state.bias, self.noise)?;
        let (k, j) = (kf.seq, kf.seq + 1);
        let lm = LmParams {
            max_iterations: self.params.lm_iterations.max(1),
            ..LmParams::default()
        };
        for _ in 0..self.params.rematch_rounds.max(1) {
            let mut p = Problem::new();
            p.add_variable(pose_id(k), Value::Pose(kf.state.world_from_body));
            p.add_variable(vel_id(k), Value::Vec3(kf.state.v_world));
            p.add_variable(bias_id(k), Value::Bias(kf.state.bias));
            match &self.newest {
                Some(prior) => {
                    p.add_factor(Box::new(prior.clone()), None)?;
                }
                None => {
                    for id in [pose_id(k), vel_id(k), bias_id(k)] {
                        p.set_constant(id, true);
                    }
                }
            }
            p.add_variable(pose_id(j), Value::Pose(state.world_from_body));
            p.add_variable(vel_id(j), Value::Vec3(state.v_world));
            self.add_imu_factor(&mut p, kf, j, &pre, false)?;
            self.add_lidar_factor(
                &mut p,
                j,
                &frame.edges,
                &frame.planes,
                map,
                &state.world_from_body,
            )?;
            p.solve(&lm)?;
            if let (Some(Value::Pose(x)), Some(Value::Vec3(v))) =
                (p.value(pose_id(j)), p.value(vel_id(j)))
            {
                state.world_from_body = *x;
                state.v_world = *v;
            }
        }
        Ok(Some(state))
    }

    /// The current estimate of the world gravity vector (m/s^2).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// The map the window matches against (keyframes that left the window).
    pub fn map(&self) -> &LocalMap {
        &self.map
    }

    /// Adds a keyframe with its initial state (from IMU propagation refined by scan-to-map)
    /// and the IMU measurements since the previous keyframe (sorted; may extend beyond both
    /// ends), then solves the window and marginalizes the oldest keyframe if it is full.
    pub fn push(
        &mut self,
        t: Stamp,
        frame: &MergedFrame,
        initial: ImuState,
        imu: &[ImuMeasurement],
        local: &LocalMap,
    ) -> Result<WindowReport> {
        if let Some(prev) = self.keyframes.back() {
            if t <= prev.t {
                return Err(Error::Input(format!(
                    "window: keyframe at {t} is not after the previous one at {}",
                    prev.t
                )));
            }
            let pre =
                Preintegration::from_measurements(imu, prev.t, t, prev.state.bias, self.noise)?;
            self.links.push_back(pre);
        }
        let first = self.keyframes.is_empty();
        if first {
            self.map.insert(&initial.world_from_body, frame);
        }
        self.keyframes.push_back(Keyframe {
            seq: self.next_seq,
            t,
            edges: frame.edges.clone(),
            planes: frame.planes.clone(),
            state: initial,
            in_map: first,
        });
        self.next_seq += 1;
        // The window's own map is moved out while the window borrows it for matching.
        let mut own = std::mem::replace(&mut self.map, LocalMap::new(&self.map_params));
        let use_local = self.params.match_map == MatchMap::Local && !local.is_empty();
        let map = if use_local { local } else { &own };
        let full = self.keyframes.len() > self.params.size.max(2);
        let result = self.solve(map).and_then(|(mut report, problem)| {
            report.marginalized = full;
            let old = if full {
                self.marginalize_oldest(problem, map)?
            } else {
                None
            };
            Ok((report, old))
        });
        let result = result.map(|(report, old)| {
            if let Some((pose, frame)) = old {
                own.insert(&pose, &frame);
            }
            report
        });
        self.map = own;
        result
    }

    /// Rematch + LM rounds at the current estimates; returns the last round's problem (at the
    /// final values).
    fn solve(&mut self, map: &LocalMap) -> Result<(WindowReport, Option<Problem>)> {
        let mut report = WindowReport {
            keyframes: self.keyframes.len(),
            rounds: 0,
            lm_iterations: 0,
            initial_cost: 0.0,
            final_cost: 0.0,
            lidar_matches: 0,
            lidar_gated: 0,
            repropagated: 0,
            marginalized: false,
            bias_sigma: None,
            gravity_tilt_deg: 0.0,
        };
        if self.keyframes.len() < 2 {
            let (problem, _) = self.build(map)?;
            self.newest = self.newest_marginal(&problem)?.map(|m| m.0);
            return Ok((report, None));
        }
        let lm = LmParams {
            max_iterations: self.params.lm_iterations.max(1),
            ..LmParams::default()
        };
        let mut last = None;
        for round in 0..self.params.rematch_rounds.max(1) {
            report.repropagated += self.repropagate();
            let (mut problem, (matches, gated)) = self.build(map)?;
            let s: SolveReport = problem.solve(&lm)?;
            self.read_back(&problem);
            last = Some(problem);
            if round == 0 {
                report.initial_cost = s.initial_cost;
            }
            report.final_cost = s.final_cost;
            report.lm_iterations += s.iterations;
            report.lidar_matches = matches;
            report.lidar_gated = gated;
            report.rounds += 1;
        }
        self.newest = None;
        if let Some(p) = &last
            && let Some((prior, bias_sigma)) = self.newest_marginal(p)?
        {
            self.newest = Some(prior);
            report.bias_sigma = Some(bias_sigma);
        }
        report.gravity_tilt_deg = self.gravity.angle(&self.gravity_initial).to_degrees();
        Ok((report, last))
    }

    /// Re-integrates links whose start bias estimate moved too far; returns how many.
    fn repropagate(&mut self) -> usize {
        let mut n = 0;
        for (pre, kf) in self.links.iter_mut().zip(&self.keyframes) {
            if pre.needs_repropagation(&kf.state.bias, &self.params.preint) {
                pre.repropagate(kf.state.bias);
                n += 1;
            }
        }
        n
    }

    /// The window problem at the current estimates; also returns the newest keyframe's
    /// LiDAR match counts (kept, gated).
    fn build(&self, map: &LocalMap) -> Result<(Problem, (usize, usize))> {
        let mut p = Problem::new();
        for kf in &self.keyframes {
            p.add_variable(pose_id(kf.seq), Value::Pose(kf.state.world_from_body));
            p.add_variable(vel_id(kf.seq), Value::Vec3(kf.state.v_world));
            p.add_variable(bias_id(kf.seq), Value::Bias(kf.state.bias));
        }
        if self.params.estimate_gravity {
            self.add_gravity(&mut p)?;
        }
        self.add_priors(&mut p)?;
        self.add_imu(&mut p)?;
        let matches = self.add_lidar(&mut p, map)?;
        Ok((p, matches))
    }

    /// The gravity variable, its magnitude factor and the weak prior on its direction. Neither
    /// factor touches a keyframe, so marginalization never folds them into the marginal prior:
    /// each is counted once in every solve.
    fn add_gravity(&self, p: &mut Problem) -> Result<()> {
        let w = &self.params;
        let g0 = self.gravity_initial.norm();
        let bad = || Error::Config("window: gravity sigmas must be positive".into());
        p.add_variable(GRAVITY_ID, Value::Vec3(self.gravity));
        let magnitude = GravityMagnitudeFactor::new(GRAVITY_ID, g0, w.gravity_magnitude_sigma_m_s2)
            .ok_or_else(bad)?;
        let direction = PriorFactor::vec3(
            GRAVITY_ID,
            self.gravity_initial,
            g0 * w.gravity_tilt_sigma_rad,
        )
        .ok_or_else(bad)?;
        p.add_factor(Box::new(magnitude), None)?;
        p.add_factor(Box::new(direction), None)?;
        Ok(())
    }

    fn add_priors(&self, p: &mut Problem) -> Result<()> {
        if let Some(prior) = &self.prior {
            p.add_factor(Box::new(prior.clone()), None)?;
            return Ok(());
        }
        let Some(kf) = self.keyframes.front() else {
            return Ok(());
        };
        let w = &self.params;
        let bad = || Error::Config("window: first-keyframe prior sigmas must be positive".into());
        let pose = PriorFactor::pose(
            pose_id(kf.seq),
            kf.state.world_from_body,
            w.first_rotation_sigma_rad,
            w.first_position_sigma_m,
        )
        .ok_or_else(bad)?;
        let vel = PriorFactor::vec3(vel_id(kf.seq), kf.state.v_world, w.first_velocity_sigma_m_s)
            .ok_or_else(bad)?;
        let bias = PriorFactor::bias(
            bias_id(kf.seq),
            kf.state.bias,
            w.first_gyro_bias_sigma_rad_s,
            w.first_accel_bias_sigma_m_s2,
        )
        .ok_or_else(bad)?;
        let factors: [Box<dyn Factor>; 3] = [Box::new(pose), Box::new(vel), Box::new(bias)];
        for f in factors {
            p.add_factor(f, None)?;
        }
        Ok(())
    }

    fn add_imu(&self, p: &mut Problem) -> Result<()> {
        let pairs = self.keyframes.iter().zip(self.keyframes.iter().skip(1));
        for ((a, b), pre) in pairs.zip(&self.links) {
            self.add_imu_factor(p, a, b.seq, pre, self.params.estimate_gravity)?;
            let rw =
                BiasRandomWalkFactor::new(bias_id(a.seq), bias_id(b.seq), &self.noise, pre.dt_s())
                    .ok_or_else(|| {
                        Error::Input("window: the rig's IMU random walks must be positive".into())
                    })?;
            p.add_factor(Box::new(rw), None)?;
        }
        Ok(())
    }

    /// The IMU factor from keyframe `a` to the state with sequence number `j`, with gravity the
    /// window's variable or held at the current estimate.
    fn add_imu_factor(
        &self,
        p: &mut Problem,
        a: &Keyframe,
        j: u64,
        pre: &Preintegration,
        gravity_variable: bool,
    ) -> Result<()> {
        let keys = ImuKeys {
            pose_i: pose_id(a.seq),
            vel_i: vel_id(a.seq),
            bias_i: bias_id(a.seq),
            pose_j: pose_id(j),
            vel_j: vel_id(j),
        };
        let imu = if gravity_variable {
            ImuFactor::with_gravity(keys, pre.clone(), GRAVITY_ID)
        } else {
            ImuFactor::new(keys, pre.clone(), self.gravity)
        };
        let imu = imu.ok_or_else(|| {
            Error::Input(format!(
                "window: empty IMU interval from the keyframe at {} to {}",
                a.t,
                pre.end()
            ))
        })?;
        p.add_factor(Box::new(imu), None)?;
        Ok(())
    }

    /// The LiDAR factor of features at `pose` (variable `seq`) against `map`, outlier-gated;
    /// returns the numbers of correspondences kept and gated.
    fn add_lidar_factor(
        &self,
        p: &mut Problem,
        seq: u64,
        edges: &[FeaturePoint],
        planes: &[FeaturePoint],
        map: &LocalMap,
        pose: &crate::geom::Pose,
    ) -> Result<(usize, usize)> {
        let w = &self.params;
        let loss = Loss::Huber {
            delta: w.lidar_huber_sigmas,
        };
        let sigma_m = |id: SensorId| {
            w.lidar_sigma_m.unwrap_or_else(|| {
                // (an id outside the rig is not produced by the pipeline: the larger default)
                let fallback = LidarKind::Spinning.default_range_sigma_m();
                self.range_sigma_m
                    .get(usize::from(id.0))
                    .copied()
                    .unwrap_or(fallback)
            })
        };
        let found = find_correspondences(edges, planes, map, pose, w.max_corr_dist_m, &sigma_m);
        let total = found.len();
        let m = gate_correspondences(found, pose, w.lidar_gate_sigmas, w.lidar_gate_min_m);
        let n = m.len();
        let noise = LidarNoise {
            bearing_sigma_rad: w.lidar_bearing_sigma_rad,
            edge_spread: w.lidar_edge_spread,
        };
        if let Some(f) = KeyframeLidarFactor::new(pose_id(seq), m, noise, pose, loss) {
            p.add_factor(Box::new(f), None)?;
        }
        Ok((n, total - n))
    }

    /// One LiDAR factor per keyframe not already in the map; returns the newest's match
    /// counts (kept, gated).
    fn add_lidar(&self, p: &mut Problem, map: &LocalMap) -> Result<(usize, usize)> {
        let mut newest = (0, 0);
        if map.is_empty() {
            return Ok(newest);
        }
        for kf in self.keyframes.iter().filter(|k| !k.in_map) {
            let pose = kf.state.world_from_body;
            newest = self.add_lidar_factor(p, kf.seq, &kf.edges, &kf.planes, map, &pose)?;
        }
        Ok(newest)
    }

    fn read_back(&mut self, p: &Problem) {
        if let Some(Value::Vec3(g)) = p.value(GRAVITY_ID) {
            self.gravity = *g;
        }
        for kf in &mut self.keyframes {
            if let Some(Value::Pose(x)) = p.value(pose_id(kf.seq)) {
                kf.state.world_from_body = *x;
            }
            if let Some(Value::Vec3(v)) = p.value(vel_id(kf.seq)) {
                kf.state.v_world = *v;
            }
            if let Some(Value::Bias(b)) = p.value(bias_id(kf.seq)) {
                kf.state.bias = *b;
            }
        }
    }

    /// The newest keyframe's marginal after a solve of `p`: a prior at its current state
    /// `[pose, velocity, bias]` with the marginal information, and the bias standard
    /// deviations `[gyro (rad/s); accel (m/s^2)]`. `None` when the information is singular.
    fn newest_marginal(&self, p: &Problem) -> Result<Option<(MarginalPriorFactor, [f64; 6])>> {
        let Some(kf) = self.keyframes.back() else {
            return Ok(None);
        };
        let keys = vec![pose_id(kf.seq), vel_id(kf.seq), bias_id(kf.seq)];
        let Some(cov) = marginal_covariance(p, &keys)? else {
            return Ok(None);
        };
        let n = cov.nrows();
        let mut bias_sigma = [0.0; 6];
        for (k, s) in bias_sigma.iter_mut().enumerate() {
            *s = cov[(n - 6 + k, n - 6 + k)].max(0.0).sqrt();
        }
        let x0 = vec![
            Value::Pose(kf.state.world_from_body),
            Value::Vec3(kf.state.v_world),
            Value::Bias(kf.state.bias),
        ];
        let prior = sqrt_information(&cov)
            .and_then(|l_inv| MarginalPriorFactor::new(keys, x0, l_inv, DVector::zeros(n)));
        Ok(prior.map(|f| (f, bias_sigma)))
    }

    /// Folds the oldest keyframe (its priors, IMU link and LiDAR factor) into a prior on the
    /// next one, and moves it into the matching map at its final estimate.
    fn marginalize_oldest(
        &mut self,
        problem: Option<Problem>,
        map: &LocalMap,
    ) -> Result<Option<(crate::geom::Pose, MergedFrame)>> {
        let problem = match problem {
            Some(p) => p,
            None => self.build(map)?.0,
        };
        let Some(old) = self.keyframes.front() else {
            return Ok(None);
        };
        let drop = [pose_id(old.seq), vel_id(old.seq), bias_id(old.seq)];
        let m = marginalize(&problem, &drop, &self.params.marginal)?;
        self.prior = m.prior;
        self.links.pop_front();
        let Some(old) = self.keyframes.pop_front().filter(|k| !k.in_map) else {
            return Ok(None);
        };
        let frame = MergedFrame {
            t_ref: old.t,
            edges: old.edges,
            planes: old.planes,
            per_sensor: Vec::new(),
            bad_frames: Vec::new(),
        };
        Ok(Some((old.state.world_from_body, frame)))
    }
}

/// The marginal covariance of `ids` (their blocks of `H^-1`, in that order; `H` the
/// Gauss-Newton information of the whole problem, robust-weighted). `None` when `H` is
/// singular or a variable is not free.
fn marginal_covariance(p: &Problem, ids: &[VarId]) -> Result<Option<DMatrix<f64>>> {
    let (layout, h) = p.information()?;
    let mut index = Vec::new();
    for &id in ids {
        let Some((off, dim)) = layout.find(id) else {
            return Ok(None);
        };
        index.extend(off..off + dim);
    }
    let Some(chol) = h.cholesky() else {
        return Ok(None);
    };
    let cov = chol.inverse();
    Ok(Some(DMatrix::from_fn(index.len(), index.len(), |r, c| {
        cov[(index[r], index[c])]
    })))
}
