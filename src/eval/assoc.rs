//! Time association of ground truth and estimate, following evo's `sync.associate_trajectories`
//! with the nearest-time method:
//!
//! 1. the trajectory with fewer poses is the one iterated ("short"; ties: the estimate); the
//!    time offset is added to the estimate's stamps (`t_est + t_offset`), i.e. to the long
//!    side's stamps when the estimate is long, and subtracted from them otherwise;
//! 2. for each short stamp `t`, the long pose with the nearest stamp is taken if it is at most
//!    `max_diff_s` away. On sorted long stamps this is a binary search: with `ub` the first long
//!    stamp `> t` and `lb` the one before, the upper one wins only when strictly nearer; a tie goes
//!    to the lower one. Unsorted long stamps fall back to a linear arg-min (first minimum wins).
//!
//! A long pose may be matched by several short poses, as in evo.

use super::traj::Trajectory;
use crate::{Error, Result};

/// Index pairs `(short, long)` of matched stamps. `stamps_long` already carries the offset.
fn matching_indices(
    stamps_short: &[f64],
    stamps_long: &[f64],
    max_diff: f64,
) -> Vec<(usize, usize)> {
    let sorted = stamps_long.windows(2).all(|w| w[1] - w[0] >= 0.0);
    if !sorted {
        tracing::warn!("time stamps are not sorted; using linear matching");
        return matching_linear(stamps_short, stamps_long, max_diff);
    }
    let (Some(&first), Some(&last)) = (stamps_long.first(), stamps_long.last()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (i, &t) in stamps_short.iter().enumerate() {
        if t < first - max_diff || t > last + max_diff {
            continue;
        }
        let ub = stamps_long
            .partition_point(|&s| s <= t)
            .min(stamps_long.len() - 1);
        let diff_ub = stamps_long[ub] - t;
        let diff_lb = if ub > 0 {
            t - stamps_long[ub - 1]
        } else {
            f64::INFINITY
        };
        if diff_ub <= max_diff && diff_ub < diff_lb {
            out.push((i, ub));
        } else if diff_lb <= max_diff && diff_lb <= diff_ub {
            out.push((i, ub - 1));
        }
    }
    out
}

fn matching_linear(
    stamps_short: &[f64],
    stamps_long: &[f64],
    max_diff: f64,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, &t) in stamps_short.iter().enumerate() {
        let mut best: Option<(usize, f64)> = None;
        for (j, &s) in stamps_long.iter().enumerate() {
            let d = (s - t).abs();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((j, d));
            }
        }
        if let Some((j, d)) = best.filter(|(_, d)| *d <= max_diff) {
            let _ = d;
            out.push((i, j));
        }
    }
    out
}

/// Associates `gt` and `est` by time stamp; returns both reduced to the matched poses, in
/// matching order. Trajectories without stamps (KITTI) are paired by index and must have the
/// same number of poses.
pub fn associate(
    gt: &Trajectory,
    est: &Trajectory,
    max_diff_s: f64,
    t_offset_s: f64,
) -> Result<(Trajectory, Trajectory)> {
    let (Some(st_gt), Some(st_est)) = (&gt.stamps_s, &est.stamps_s) else {
        return pair_by_index(gt, est);
    };
    let est_longer = est.len() > gt.len();
    let (short, long) = if est_longer {
        (st_gt, st_est)
    } else {
        (st_est, st_gt)
    };
    let offset = if est_longer { t_offset_s } else { -t_offset_s };
    let long_shifted: Vec<f64> = long.iter().map(|t| t + offset).collect();
    let pairs = matching_indices(short, &long_shifted, max_diff_s);
    if pairs.is_empty() {
        return Err(Error::Eval(format!(
            "found no matching timestamps between {} and {} with max. time diff {max_diff_s} (s) \
             and time offset {t_offset_s} (s)",
            gt.name, est.name
        )));
    }
    let ids_short: Vec<usize> = pairs.iter().map(|p| p.0).collect();
    let ids_long: Vec<usize> = pairs.iter().map(|p| p.1).collect();
    Ok(if est_longer {
        (gt.select(&ids_short), est.select(&ids_long))
    } else {
        (gt.select(&ids_long), est.select(&ids_short))
    })
}

fn pair_by_index(gt: &Trajectory, est: &Trajectory) -> Result<(Trajectory, Trajectory)> {
    if gt.len() != est.len() {
        return Err(Error::Eval(format!(
            "{} has {} poses and {} has {}: without time stamps poses are paired by index, so the \
             counts must be equal",
            gt.name,
            gt.len(),
            est.name,
            est.len()
        )));
    }
    Ok((gt.clone(), est.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_with_ties_to_lower_and_bounds() {
        let long = [0.0, 1.0, 2.0, 3.0];
        let short = [0.5, 1.004, 1.996, 3.01, 3.02, -0.01];
        let got = matching_indices(&short, &long, 0.5);
        // 0.5 is a tie between 0 and 1: the lower wins.
        assert_eq!(got, vec![(0, 0), (1, 1), (2, 2), (3, 3), (4, 3), (5, 0)]);
        let tight = matching_indices(&short, &long, 0.005);
        assert_eq!(tight, vec![(1, 1), (2, 2)]);
        let unsorted = matching_indices(&[1.004], &[2.0, 1.0, 0.0], 0.01);
        assert_eq!(unsorted, vec![(0, 1)]);
    }
}
