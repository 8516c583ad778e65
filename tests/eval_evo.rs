//! Every reference case computed with evo 1.38.1 (`shared/realdata/evo/
//! expected_metrics_evo_1.38.1.json`) is recomputed with `mmslam::eval` and every statistic
//! (n, rmse, mean, median, std, min, max, sse) must agree to 1e-6 relative (1e-9 absolute near 0).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::eval::{self, Align, DeltaUnit, EvalParams, Stats, TrajFormat, Trajectory};
use std::path::Path;

/// A case's evo command, parsed.
struct Case {
    tool: String,
    format: String,
    args: Vec<String>,
    params: EvalParams,
    rotation: bool,
}

fn parse_command(command: &str) -> Case {
    let cmd = command.split("  (").next().unwrap();
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let mut params = EvalParams {
        align: Align::None,
        ..EvalParams::default()
    };
    let mut rotation = false;
    let mut args = Vec::new();
    let mut i = 2;
    while i < words.len() {
        match words[i] {
            "-a" => params.align = Align::Se3,
            "-as" => params.align = Align::Sim3,
            "-r" => {
                assert_eq!(words[i + 1], "angle_deg");
                rotation = true;
                i += 1;
            }
            "-d" => {
                params.rpe_delta = words[i + 1].parse().unwrap();
                i += 1;
            }
            "-u" => {
                assert_eq!(words[i + 1], "m");
                params.rpe_unit = DeltaUnit::M;
                i += 1;
            }
            w if w.starts_with('-') => panic!("unhandled flag {w}"),
            w => args.push(w.to_string()),
        }
        i += 1;
    }
    Case {
        tool: words[0].to_string(),
        format: words[1].to_string(),
        args,
        params,
        rotation,
    }
}

fn load(dir: &Path, case: &Case) -> (Trajectory, Trajectory) {
    let traj = dir.join("trajectories");
    match case.format.as_str() {
        "bag" => {
            let bag = dir.join("bags").join(&case.args[0]);
            (
                eval::bag::read_bag_topic(&bag, &case.args[1]).unwrap(),
                eval::bag::read_bag_topic(&bag, &case.args[2]).unwrap(),
            )
        }
        f => {
            let format = match f {
                "tum" => TrajFormat::Tum,
                "kitti" => TrajFormat::Kitti,
                "euroc" => TrajFormat::Euroc,
                _ => panic!("format {f}"),
            };
            (
                eval::read::read_gt(&traj.join(&case.args[0]), format, None).unwrap(),
                eval::read::read_est(&traj.join(&case.args[1]), format, None).unwrap(),
            )
        }
    }
}

fn check(name: &str, key: &str, got: f64, want: f64) -> Option<String> {
    let ok = if want.abs() < 1e-6 {
        (got - want).abs() <= 1e-9
    } else {
        ((got - want) / want).abs() <= 1e-6
    };
    (!ok).then(|| format!("{name}: {key} = {got:.12} but evo gives {want:.12}"))
}

fn compare(name: &str, s: &Stats, want: &serde_json::Value) -> Vec<String> {
    let mut bad = Vec::new();
    if s.n as u64 != want["n_values"].as_u64().unwrap() {
        bad.push(format!(
            "{name}: n = {} but evo has {}",
            s.n, want["n_values"]
        ));
    }
    let pairs = [
        ("rmse", s.rmse),
        ("mean", s.mean),
        ("median", s.median),
        ("std", s.std),
        ("min", s.min),
        ("max", s.max),
        ("sse", s.sse),
    ];
    for (k, v) in pairs {
        bad.extend(check(name, k, v, want[k].as_f64().unwrap()));
    }
    bad
}

#[test]
fn all_reference_cases_agree_with_evo() {
    let Some(dir) = common::realdata_file("evo") else {
        return;
    };
    let text = std::fs::read_to_string(dir.join("expected_metrics_evo_1.38.1.json")).unwrap();
    let cases: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    assert_eq!(cases.len(), 19);
    let mut bad = Vec::new();
    for want in &cases {
        let name = want["case"].as_str().unwrap();
        let case = parse_command(want["command"].as_str().unwrap());
        let (gt, est) = load(&dir, &case);
        let r = eval::evaluate(&gt, &est, &case.params).unwrap();
        let stats = match (case.tool.as_str(), case.rotation) {
            ("evo_ape", false) => r.ape_trans,
            ("evo_ape", true) => r.ape_rot_deg,
            ("evo_rpe", false) => r.rpe_trans,
            ("evo_rpe", true) => r.rpe_rot_deg,
            (t, _) => panic!("tool {t}"),
        };
        bad.extend(compare(name, &stats, want));
    }
    assert!(
        bad.is_empty(),
        "{} mismatches:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
