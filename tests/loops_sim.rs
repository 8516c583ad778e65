//! Loop closure on the simulator's closed loops (issue 8 acceptance): every accepted loop must
//! match the ground truth (relative pose error < 10 cm / 1 degree), and loop closure must bring
//! the ATE to at most half of the `--no-loops` run or to at most 2 cm.
//!
//! - CI: `street_loop` of the `--ci` set (`bash scripts/gen_scenarios.sh --ci`: the full 200 m
//!   street block at 2x speed and 10 % points, which returns to its start), in
//!   `$MMSLAM_SIM_CI/street_loop/` or `data/sim-ci/street_loop/`. Skipped only when the CI set was
//!   not generated at all; a generated set without `street_loop` fails.
//! - Full scenarios (`bash scripts/gen_scenarios.sh`, `$MMSLAM_SIM_FULL/<name>/` or
//!   `data/sim/<name>/`): street and hall, `#[ignore]`d because each runs the full pipeline
//!   twice (minutes): `cargo test --release --test loops_sim -- --ignored`.

#![allow(clippy::unwrap_used)] // tests may unwrap (style.md)

mod common;

use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::Rig;
use mmslam::config::Config;
use mmslam::eval::read::read_tum;
use mmslam::eval::{EvalParams, evaluate};
use mmslam::geom::Pose;
use mmslam::geom::pose::pose_from_xyz_quat_xyzw;
use mmslam::graph::loops::measured;
use mmslam::pipeline::{RunOptions, RunOutput, run};
use mmslam::report::Reporter;
use std::path::PathBuf;

fn run_scenario(dir: &std::path::Path, name: &str, config: &Config, no_loops: bool) -> RunOutput {
    let rig = Rig::load(&dir.join("rig.toml")).unwrap();
    let mut rep = Reporter::new();
    let bag = dir.join(format!("{name}.bag"));
    let stream = SensorStream::open(&bag, Some(&rig), &RoleOverrides::default(), &mut rep).unwrap();
    let options = RunOptions {
        no_loops,
        ..RunOptions::default()
    };
    run(&stream, config, &options, &mut rep, &mut |_| {}).unwrap()
}

/// (ATE, end-to-end) of `out` against `gt_path`, metres.
fn ate_e2e_m(out: &RunOutput, gt_path: &std::path::Path, tag: &str) -> (f64, f64) {
    let dir = std::env::temp_dir().join(format!("mmslam_loops_{}_{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let est_path = dir.join("est.tum");
    mmslam::output::tum::write(&est_path, &out.trajectory).unwrap();
    let r = evaluate(
        &read_tum(gt_path).unwrap(),
        &read_tum(&est_path).unwrap(),
        &EvalParams::default(),
    )
    .unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    (r.ape_trans.rmse, r.end_to_end_m)
}

/// The GT body pose at `t_s`: translation interpolated linearly between the two GT samples
/// around it (at 7.2 m/s the 5 ms GT spacing alone is 3.6 cm), rotation of the nearer one.
fn gt_at(gt: &[(f64, Pose)], t_s: f64) -> Pose {
    let i = gt.partition_point(|(t, _)| *t < t_s).clamp(1, gt.len() - 1);
    let ((ta, a), (tb, b)) = (gt[i - 1], gt[i]);
    let s = ((t_s - ta) / (tb - ta).max(1e-12)).clamp(0.0, 1.0);
    let mut p = if s < 0.5 { a } else { b };
    p.translation.vector = a.translation.vector * (1.0 - s) + b.translation.vector * s;
    p
}

fn load_gt(path: &std::path::Path) -> Vec<(f64, Pose)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            (
                v[0],
                pose_from_xyz_quat_xyzw([v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]]),
            )
        })
        .collect()
}

/// Asserts that every accepted loop is true; returns the number accepted.
fn check_loops(out: &RunOutput, gt_path: &std::path::Path) -> usize {
    let gt = load_gt(gt_path);
    let report = out.loops.as_ref().unwrap();
    for l in report.loops.iter().filter(|l| l.accepted) {
        let truth = gt_at(&gt, l.candidate_stamp_s).inverse() * gt_at(&gt, l.query_stamp_s);
        let err = truth.inverse() * measured(l);
        let (e_m, e_deg) = (
            err.translation.vector.norm(),
            err.rotation.angle().to_degrees(),
        );
        eprintln!(
            "loop {} -> {}: {e_m:.3} m {e_deg:.3} deg",
            l.query, l.candidate
        );
        assert!(
            e_m < 0.10 && e_deg < 1.0,
            "false loop accepted: {l:?} ({e_m} m, {e_deg} deg)"
        );
    }
    report.accepted
}

/// With and without loops: ATE and end-to-end error (m) of each, and the accepted loops.
struct Acceptance {
    ate_with_m: f64,
    ate_without_m: f64,
    e2e_with_m: f64,
    e2e_without_m: f64,
    accepted: usize,
}

/// Runs `name` with and without loops; checks every accepted loop against the ground truth.
fn acceptance(dir: &std::path::Path, name: &str, config: &Config) -> Acceptance {
    let gt = dir.join("gt.tum");
    let with = run_scenario(dir, name, config, false);
    let accepted = check_loops(&with, &gt);
    let without = run_scenario(dir, name, config, true);
    let (ate_with_m, e2e_with_m) = ate_e2e_m(&with, &gt, "with");
    let (ate_without_m, e2e_without_m) = ate_e2e_m(&without, &gt, "without");
    eprintln!(
        "{name}: ATE {ate_with_m:.4} m with loops, {ate_without_m:.4} m without; end-to-end \
         {e2e_with_m:.4} m with, {e2e_without_m:.4} m without ({accepted} loops)"
    );
    Acceptance {
        ate_with_m,
        ate_without_m,
        e2e_with_m,
        e2e_without_m,
        accepted,
    }
}

fn assert_halved_or_2cm(name: &str, a: Acceptance) {
    assert!(a.accepted >= 1, "{name}: no loop accepted");
    assert!(
        a.ate_with_m <= 0.5 * a.ate_without_m || a.ate_with_m <= 0.02,
        "{name}: ATE {} m with loops vs {} m without",
        a.ate_with_m,
        a.ate_without_m
    );
}

/// CI-sized: `street_loop` (see the module comment).
#[test]
fn street_loop_ci_loops_are_true_and_cut_the_ate() {
    let root = std::env::var("MMSLAM_SIM_CI")
        .map(PathBuf::from)
        .unwrap_or_else(|_| common::repo_dir().join("data/sim-ci"));
    if !root.join("timings.txt").is_file() {
        eprintln!(
            "notice: {} not generated (bash scripts/gen_scenarios.sh --ci); skipping",
            root.display()
        );
        return;
    }
    let dir = common::scenario_dir("MMSLAM_SIM_CI", "sim-ci", "street_loop")
        .expect("the --ci set was generated without street_loop (scripts/gen_scenarios.sh)");
    let a = acceptance(&dir, "street_loop", &street_loop_config());
    // A regression guard, not the acceptance (that is the full street and hall, the
    // ignored tests below). The loops come only at the end, where the block returns to its
    // start, so their direct effect is the end-to-end error; how much of the ATE they remove
    // depends on the shape of the drift, i.e. on the noise draw: on bags generated on an Intel
    // Xeon ATE 7.6 cm without loops, 4.3 cm with (3 loops); on an AMD EPYC (the simulator's
    // motion differs in the last bits across CPUs, docs/simulator.md) 6.08 -> 5.27 cm and
    // end-to-end 14.5 -> 0.54 cm (5 loops, all within 2 cm / 0.07 deg of the truth). Every
    // accepted loop is checked against the truth in `acceptance`.
    assert!(a.accepted >= 1, "street_loop: no loop accepted");
    assert!(
        a.e2e_with_m <= 0.2 * a.e2e_without_m,
        "street_loop: end-to-end {} m with loops vs {} m without",
        a.e2e_with_m,
        a.e2e_without_m
    );
    assert!(
        a.ate_with_m < a.ate_without_m && a.ate_with_m < 0.06,
        "street_loop: ATE {} m with loops vs {} m without",
        a.ate_with_m,
        a.ate_without_m
    );
}

/// The defaults, with the paper's bad-frame threshold (100 edges per Livox frame, tuned for
/// full frames) scaled to the 10 % points of `street_loop`, as `testdata/tiny/mmslam.toml` does.
fn street_loop_config() -> Config {
    let mut c = Config::default();
    c.merge.min_edges = 10;
    // At 10 % points the Livox returns are too sparse for the default 0.25 m moment cells
    // (8 points per 2x2x2 block): with them the odometry drifts by a metre here.
    c.features.solid_state.cell_m = 0.5;
    c.features.solid_state.min_cell_points = 4;
    c
}

#[test]
#[ignore = "full scenario, minutes: cargo test --release --test loops_sim -- --ignored"]
fn street_full_loops_are_true_and_halve_the_ate() {
    let Some(dir) = common::scenario_dir("MMSLAM_SIM_FULL", "sim", "street") else {
        return;
    };
    assert_halved_or_2cm("street", acceptance(&dir, "street", &Config::default()));
}

#[test]
#[ignore = "full scenario, minutes: cargo test --release --test loops_sim -- --ignored"]
fn hall_full_loops_are_true_and_halve_the_ate() {
    let Some(dir) = common::scenario_dir("MMSLAM_SIM_FULL", "sim", "hall") else {
        return;
    };
    assert_halved_or_2cm("hall", acceptance(&dir, "hall", &Config::default()));
}
