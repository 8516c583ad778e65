//! `mmslam eval` end to end: the stable exit codes (0 ok, 1 error, 3 bound crossed), the error
//! messages, the JSON keys and values, and the plot file.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use common::mmslam_output as mmslam;
use std::path::{Path, PathBuf};
use std::process::Output;

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A fresh scratch directory under the system temp dir.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mmslam-eval-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// TUM file of `n` poses at 10 Hz from `pos(i)`, identity orientation.
fn write_tum(path: &Path, n: usize, t0: f64, pos: impl Fn(usize) -> [f64; 3]) {
    let mut s = String::new();
    for i in 0..n {
        let p = pos(i);
        s.push_str(&format!(
            "{:.9} {} {} {} 0 0 0 1\n",
            t0 + i as f64 * 0.1,
            p[0],
            p[1],
            p[2]
        ));
    }
    std::fs::write(path, s).unwrap();
}

fn circle(i: usize) -> [f64; 3] {
    let a = i as f64 * 0.05;
    [5.0 * a.cos(), 5.0 * a.sin(), 0.2 * a]
}

fn realdata(rel: &str) -> Option<PathBuf> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut c: Vec<PathBuf> = std::env::var("MMSLAM_REALDATA")
        .map(PathBuf::from)
        .into_iter()
        .collect();
    c.push(here.join("../../shared/realdata"));
    c.push(here.join("../../../shared/realdata"));
    let found = c.into_iter().find(|p| p.is_dir()).map(|d| d.join(rel));
    if found.is_none() {
        eprintln!("notice: shared/realdata not found; skipping real-data checks");
    }
    found
}

#[test]
fn offset_estimate_gives_exact_numbers_and_json_keys() {
    let dir = scratch("json");
    let (gt, est) = (dir.join("gt.tum"), dir.join("est.tum"));
    write_tum(&gt, 200, 100.0, circle);
    // Estimate shifted by (0.3, 0.4, 0) m: 0.5 m APE without alignment, 0 with SE(3).
    write_tum(&est, 200, 100.002, |i| {
        let p = circle(i);
        [p[0] + 0.3, p[1] + 0.4, p[2]]
    });
    let o = mmslam(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        est.to_str().unwrap(),
        "--align",
        "none",
        "--json",
    ]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = &v["results"][0];
    assert_eq!(r["n_matched"], 200);
    assert!((r["ape.trans.rmse"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    assert!((r["ape.trans.std"].as_f64().unwrap()).abs() < 1e-12);
    assert!(r["rpe.trans.rmse"].as_f64().unwrap() < 1e-12);
    assert_eq!(r["rpe.trans.n"], 199);
    for k in [
        "ape.rot.rmse",
        "rpe.rot.max",
        "end_to_end.m",
        "end_to_end.percent_of_path",
        "path_length_m",
    ] {
        assert!(r[k].is_number(), "missing {k}");
    }
    let aligned = mmslam(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        est.to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&text(&aligned).0).unwrap();
    assert!(v["results"][0]["ape.trans.rmse"].as_f64().unwrap() < 1e-9);
}

#[test]
fn crossed_bound_exits_3_and_names_it() {
    let dir = scratch("bound");
    let (gt, est) = (dir.join("gt.tum"), dir.join("est.tum"));
    write_tum(&gt, 100, 0.0, circle);
    write_tum(&est, 100, 0.0, |i| {
        let p = circle(i);
        [p[0], p[1], p[2] + 0.01 * (i as f64).sin()]
    });
    let (g, e) = (gt.to_str().unwrap(), est.to_str().unwrap());
    let ok = mmslam(&[
        "eval",
        "--gt",
        g,
        e,
        "--max-ape",
        "0.05",
        "--max-end-to-end",
        "30",
    ]);
    assert_eq!(ok.status.code(), Some(0), "{}", text(&ok).1);
    let bad = mmslam(&["eval", "--gt", g, e, "--max-ape", "0.001"]);
    assert_eq!(bad.status.code(), Some(3));
    let err = text(&bad).1;
    assert!(
        err.contains("ape.trans.rmse") && err.contains("0.001"),
        "{err}"
    );
    assert!(!err.contains("rpe.trans.rmse"), "{err}");
}

#[test]
fn errors_exit_1_and_say_why() {
    let dir = scratch("errors");
    let (gt, line, late) = (
        dir.join("gt.tum"),
        dir.join("line.tum"),
        dir.join("late.tum"),
    );
    write_tum(&gt, 100, 0.0, |i| [i as f64 * 0.1, 0.0, 0.0]);
    write_tum(&line, 100, 0.0, |i| [i as f64 * 0.2, 0.0, 0.0]);
    write_tum(&late, 100, 500.0, circle);
    let g = gt.to_str().unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&["eval", "--gt", g, line.to_str().unwrap()], "degenerate"),
        (
            &["eval", "--gt", g, late.to_str().unwrap()],
            "no matching timestamps",
        ),
        (
            &["eval", "--gt", "/nonexistent/gt.tum", g],
            "/nonexistent/gt.tum",
        ),
        (
            &[
                "eval",
                "--gt",
                g,
                g,
                "--rpe-delta",
                "1000",
                "--rpe-unit",
                "m",
                "--align",
                "none",
            ],
            "empty index list",
        ),
    ];
    for (args, needle) in cases {
        let o = mmslam(args);
        let err = text(&o).1;
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    std::fs::write(dir.join("bad.tum"), "1.0 2.0 3.0\n").unwrap();
    let o = mmslam(&["eval", "--gt", g, dir.join("bad.tum").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o).1.contains("bad.tum:1: TUM lines need 8 fields"),
        "{}",
        text(&o).1
    );
}

#[test]
fn tum_reference_case_and_plot() {
    let Some(dir) = realdata("evo/trajectories") else {
        return;
    };
    let out = scratch("plot").join("fr1.svg");
    let gt = dir.join("freiburg1_xyz-groundtruth.txt");
    let est = dir.join("freiburg1_xyz-rgbdslam.txt");
    let o = mmslam(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        est.to_str().unwrap(),
        "--json",
        "--plot",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    let v: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    // evo_ape tum ... -a: rmse 0.013470089, 785 values.
    let rmse = v["results"][0]["ape.trans.rmse"].as_f64().unwrap();
    assert!((rmse / 0.013470089 - 1.0).abs() < 1e-6, "{rmse}");
    assert_eq!(v["results"][0]["ape.trans.n"], 785);
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("top view") && svg.contains("<polyline"));
}
