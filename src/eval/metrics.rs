//! Error metrics: APE, RPE and the end-to-end error, plus evo's summary statistics.
//!
//! With associated ground-truth poses `Q_i` and (aligned) estimated poses `P_i`:
//! - APE translation: `e_i = ‖t(P_i) − t(Q_i)‖` (metres);
//! - APE rotation: `e_i = ∠(R(P_i)ᵀ R(Q_i))` in degrees (evo `-r angle_deg`);
//! - RPE over a pair `(i, j)`: `E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)` (Sturm et al., TUM RGB-D, eq. 1),
//!   translation `‖t(E)‖`, rotation `∠R(E)` in degrees;
//! - end-to-end: `‖t(P_N) − t(P_1)‖`, the drift of a closed loop that the Multi-Modal LOAM paper
//!   reports in Table II, also as a percentage of the estimated path length.

use super::rot::rotation_angle_rad;
use super::traj::{Se3, Trajectory};
use crate::{Error, Result};

/// Summary statistics of an error array, as evo's `get_all_statistics`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Stats {
    pub n: usize,
    pub rmse: f64,
    pub mean: f64,
    pub median: f64,
    /// Population standard deviation (numpy `std`, ddof = 0).
    pub std: f64,
    pub min: f64,
    pub max: f64,
    /// Sum of squared errors.
    pub sse: f64,
}

impl Stats {
    /// Statistics of `errors`; an empty array is an error.
    pub fn of(errors: &[f64]) -> Result<Stats> {
        if errors.is_empty() {
            return Err(Error::Eval("no errors to summarise".to_string()));
        }
        let n = errors.len() as f64;
        let sse: f64 = errors.iter().map(|e| e * e).sum();
        let mean = errors.iter().sum::<f64>() / n;
        let var = errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            (sorted[mid - 1] + sorted[mid]) / 2.0
        };
        Ok(Stats {
            n: errors.len(),
            rmse: (sse / n).sqrt(),
            mean,
            median,
            std: var.sqrt(),
            min: sorted[0],
            max: sorted[sorted.len() - 1],
            sse,
        })
    }
}

/// APE translation errors in metres, pose by pose.
pub fn ape_trans(gt: &Trajectory, est: &Trajectory) -> Vec<f64> {
    gt.poses
        .iter()
        .zip(&est.poses)
        .map(|(q, p)| (p.t - q.t).norm())
        .collect()
}

/// APE rotation errors in degrees, pose by pose (angle of `R(P)ᵀ R(Q)`, evo's `ape_base`).
pub fn ape_rot_deg(gt: &Trajectory, est: &Trajectory) -> Vec<f64> {
    gt.poses
        .iter()
        .zip(&est.poses)
        .map(|(q, p)| rotation_angle_rad(&(p.r.transpose() * q.r)).to_degrees())
        .collect()
}

/// What the RPE delta counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeltaUnit {
    /// Poses: pairs `(0, d), (d, 2d), …`.
    Frames,
    /// Travelled path in metres.
    M,
    /// Elapsed time in seconds (needs stamps; not in evo).
    S,
}

/// Consecutive index pairs `(i, j)` over the estimate (evo's default, not `--all_pairs`, not
/// `--pairs_from_reference`).
///
/// - frames: `ids = 0, d, 2d, …`;
/// - metres: `ids` starts with 0; walking on, the path since the last id is accumulated
///   segment by segment and a pose becomes the next id once it reaches `d`, then the
///   accumulator restarts at 0 (evo ≥ 1.2x; evo of 2018 did not start with 0, see docs/eval.md);
/// - seconds: `ids` starts with 0; a pose becomes the next id once `t − t(last id) ≥ d`.
///
/// Pairs are consecutive ids.
pub fn rpe_pairs(est: &Trajectory, delta: f64, unit: DeltaUnit) -> Result<Vec<(usize, usize)>> {
    if delta.is_nan() || delta <= 0.0 || delta.is_infinite() {
        return Err(Error::Eval(format!(
            "RPE delta must be positive, got {delta}"
        )));
    }
    let ids: Vec<usize> = match unit {
        DeltaUnit::Frames => frame_ids(est.len(), delta)?,
        DeltaUnit::M => path_ids(&est.poses, delta),
        DeltaUnit::S => time_ids(est, delta)?,
    };
    let pairs: Vec<(usize, usize)> = ids.windows(2).map(|w| (w[0], w[1])).collect();
    if pairs.is_empty() {
        let u = match unit {
            DeltaUnit::Frames => "frames",
            DeltaUnit::M => "m",
            DeltaUnit::S => "s",
        };
        return Err(Error::Eval(format!(
            "RPE delta = {delta} ({u}) produced an empty index list - try lower values"
        )));
    }
    Ok(pairs)
}

fn frame_ids(n: usize, delta: f64) -> Result<Vec<usize>> {
    if delta.fract() != 0.0 {
        return Err(Error::Eval(format!(
            "RPE delta must be an integer for unit frames, got {delta}"
        )));
    }
    Ok((0..n).step_by(delta as usize).collect())
}

fn path_ids(poses: &[Se3], delta: f64) -> Vec<usize> {
    let mut ids = vec![0];
    let mut path = 0.0;
    for (i, w) in poses.windows(2).enumerate() {
        path += (w[1].t - w[0].t).norm();
        if path >= delta {
            ids.push(i + 1);
            path = 0.0;
        }
    }
    ids
}

fn time_ids(est: &Trajectory, delta: f64) -> Result<Vec<usize>> {
    let Some(stamps) = &est.stamps_s else {
        return Err(Error::Eval(format!(
            "{} has no time stamps: RPE in seconds needs them (KITTI: pass --gt-times)",
            est.name
        )));
    };
    let mut ids = vec![0];
    let mut start = stamps.first().copied().unwrap_or(0.0);
    for (i, &t) in stamps.iter().enumerate().skip(1) {
        if t - start >= delta {
            ids.push(i);
            start = t;
        }
    }
    Ok(ids)
}

/// RPE errors over `pairs`: translation (m) and rotation (deg), pair by pair.
pub fn rpe_errors(
    gt: &Trajectory,
    est: &Trajectory,
    pairs: &[(usize, usize)],
) -> (Vec<f64>, Vec<f64>) {
    pairs
        .iter()
        .filter_map(|&(i, j)| {
            let (qi, qj) = (gt.poses.get(i)?, gt.poses.get(j)?);
            let (pi, pj) = (est.poses.get(i)?, est.poses.get(j)?);
            let e = qi.relative(qj).relative(&pi.relative(pj));
            Some((e.t.norm(), rotation_angle_rad(&e.r).to_degrees()))
        })
        .unzip()
}

/// End-to-end error: distance between the first and last estimated positions, metres.
pub fn end_to_end_m(est: &Trajectory) -> f64 {
    match (est.poses.first(), est.poses.last()) {
        (Some(a), Some(b)) => (b.t - a.t).norm(),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn line(n: usize, step_m: f64, dt_s: f64) -> Trajectory {
        Trajectory {
            name: "line".into(),
            stamps_s: Some((0..n).map(|i| i as f64 * dt_s).collect()),
            poses: (0..n)
                .map(|i| Se3 {
                    t: Vector3::new(i as f64 * step_m, 0.0, 0.0),
                    ..Se3::identity()
                })
                .collect(),
        }
    }

    #[test]
    fn pair_selection_in_frames_metres_and_seconds() {
        let t = line(11, 0.4, 0.25);
        let f = rpe_pairs(&t, 3.0, DeltaUnit::Frames).unwrap();
        assert_eq!(f, vec![(0, 3), (3, 6), (6, 9)]);
        // 0.4 m steps: 1 m is reached after 3 steps (1.2 m), then the path restarts at 0.
        let m = rpe_pairs(&t, 1.0, DeltaUnit::M).unwrap();
        assert_eq!(m, vec![(0, 3), (3, 6), (6, 9)]);
        let s = rpe_pairs(&t, 0.5, DeltaUnit::S).unwrap();
        assert_eq!(s, vec![(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]);
        assert!(rpe_pairs(&t, 100.0, DeltaUnit::M).is_err());
        assert!(rpe_pairs(&t, 1.5, DeltaUnit::Frames).is_err());
    }

    #[test]
    fn statistics_match_numpy_conventions() {
        let s = Stats::of(&[3.0, 1.0, 2.0, 10.0]).unwrap();
        assert_eq!(
            (s.n, s.median, s.min, s.max, s.mean),
            (4, 2.5, 1.0, 10.0, 4.0)
        );
        assert_eq!(s.sse, 114.0);
        assert!((s.rmse - 28.5f64.sqrt()).abs() < 1e-15);
        // Population std (ddof = 0): variance 12.5.
        assert!((s.std - 12.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(Stats::of(&[5.0, 1.0, 3.0]).unwrap().median, 3.0);
        assert!(Stats::of(&[]).is_err());
    }

    #[test]
    fn end_to_end_and_rpe_of_a_scaled_estimate() {
        let gt = line(5, 1.0, 0.1);
        let est = line(5, 1.1, 0.1);
        assert!((end_to_end_m(&est) - 4.4).abs() < 1e-12);
        let pairs = rpe_pairs(&est, 1.0, DeltaUnit::Frames).unwrap();
        let (t, r) = rpe_errors(&gt, &est, &pairs);
        assert!(t.iter().all(|e| (e - 0.1).abs() < 1e-12));
        assert!(r.iter().all(|e| *e == 0.0));
    }
}
