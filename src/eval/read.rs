//! Trajectory readers: TUM, KITTI (+ optional times file), EuRoC ground-truth CSV, and ROS 1
//! bags with `geometry_msgs/PoseStamped` topics. Parsing follows evo's `file_interface` (same
//! column meanings and unit conversions) so that values enter the computation bit-identically;
//! unlike evo, blank lines and runs of whitespace are accepted.

use super::rot::quaternion_matrix;
use super::traj::{Se3, Trajectory};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// The trajectory file layouts `mmslam eval` understands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrajFormat {
    /// `stamp_s tx ty tz qx qy qz qw` per line, `#` comments.
    Tum,
    /// 12 numbers per line: the first three rows of `world_from_body`, row-major.
    Kitti,
    /// Ground truth: EuRoC `state_groundtruth_estimate0/data.csv` (ns, p xyz, q wxyz, ...);
    /// estimates: TUM (as `evo_ape euroc`).
    Euroc,
}

fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = String::from_utf8(bytes)
        .map_err(|e| Error::Input(format!("{}: not UTF-8 text: {e}", path.display())))?;
    Ok(text.strip_prefix('\u{feff}').unwrap_or(&text).to_string())
}

/// Data lines with their 1-based line numbers: no blank lines, no `#` comments.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn parse_fields(path: &Path, line_no: usize, fields: &[&str]) -> Result<Vec<f64>> {
    fields
        .iter()
        .map(|f| {
            f.trim().parse::<f64>().map_err(|_| {
                Error::Input(format!(
                    "{}:{line_no}: '{}' is not a number",
                    path.display(),
                    f.trim()
                ))
            })
        })
        .collect()
}

fn field_count_error(path: &Path, line_no: usize, what: &str, got: usize) -> Error {
    Error::Input(format!(
        "{}:{line_no}: {what}, found {got} fields",
        path.display()
    ))
}

fn no_poses(path: &Path) -> Error {
    Error::Input(format!("{}: no poses in file", path.display()))
}

fn name_of(path: &Path) -> String {
    path.display().to_string()
}

/// Pose from position and quaternion `[w, x, y, z]` (evo's order after reading).
fn pose_from_xyz_wxyz(xyz: &[f64], q_wxyz: [f64; 4]) -> Se3 {
    Se3 {
        r: quaternion_matrix(q_wxyz),
        t: Vector3::new(xyz[0], xyz[1], xyz[2]),
    }
}

/// Reads a TUM trajectory: `stamp_s tx ty tz qx qy qz qw`.
pub fn read_tum(path: &Path) -> Result<Trajectory> {
    let text = read_text(path)?;
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for (line_no, line) in data_lines(&text) {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 8 {
            let what = "TUM lines need 8 fields (stamp tx ty tz qx qy qz qw)";
            return Err(field_count_error(path, line_no, what, fields.len()));
        }
        let v = parse_fields(path, line_no, &fields)?;
        stamps.push(v[0]);
        poses.push(pose_from_xyz_wxyz(&v[1..4], [v[7], v[4], v[5], v[6]]));
    }
    if poses.is_empty() {
        return Err(no_poses(path));
    }
    Ok(Trajectory {
        name: name_of(path),
        stamps_s: Some(stamps),
        poses,
    })
}

/// Reads a KITTI pose file (12 numbers per line), with stamps from `times` (one number per
/// line, as KITTI's `times.txt`) when given; the counts must agree.
pub fn read_kitti(path: &Path, times: Option<&Path>) -> Result<Trajectory> {
    let text = read_text(path)?;
    let mut poses = Vec::new();
    for (line_no, line) in data_lines(&text) {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 12 {
            let what = "KITTI lines need 12 fields (3x4 matrix, row-major)";
            return Err(field_count_error(path, line_no, what, fields.len()));
        }
        let v = parse_fields(path, line_no, &fields)?;
        poses.push(Se3 {
            r: Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]),
            t: Vector3::new(v[3], v[7], v[11]),
        });
    }
    if poses.is_empty() {
        return Err(no_poses(path));
    }
    let stamps_s = times.map(|t| read_times(t, poses.len())).transpose()?;
    Ok(Trajectory {
        name: name_of(path),
        stamps_s,
        poses,
    })
}

/// Reads a times file (first number of each line, seconds) and checks its length.
pub fn read_times(path: &Path, expected: usize) -> Result<Vec<f64>> {
    let text = read_text(path)?;
    let mut stamps = Vec::new();
    for (line_no, line) in data_lines(&text) {
        let first: Vec<&str> = line.split_whitespace().take(1).collect();
        stamps.extend(parse_fields(path, line_no, &first)?);
    }
    if stamps.len() != expected {
        return Err(Error::Input(format!(
            "{}: {} time stamps for {expected} poses",
            path.display(),
            stamps.len()
        )));
    }
    Ok(stamps)
}

/// Reads a EuRoC ground-truth CSV: `t_ns, px, py, pz, qw, qx, qy, qz, ...` (extra columns
/// ignored); stamps become `t_ns / 1e9` seconds as in evo.
pub fn read_euroc_csv(path: &Path) -> Result<Trajectory> {
    let text = read_text(path)?;
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for (line_no, line) in data_lines(&text) {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() < 8 {
            let what = "EuRoC CSV lines need at least 8 comma-separated fields";
            return Err(field_count_error(path, line_no, what, fields.len()));
        }
        let v = parse_fields(path, line_no, &fields[..8])?;
        stamps.push(v[0] / 1e9);
        poses.push(pose_from_xyz_wxyz(&v[1..4], [v[4], v[5], v[6], v[7]]));
    }
    if poses.is_empty() {
        return Err(no_poses(path));
    }
    Ok(Trajectory {
        name: name_of(path),
        stamps_s: Some(stamps),
        poses,
    })
}

/// Reads the ground truth in `format` (EuRoC means the CSV layout).
pub fn read_gt(path: &Path, format: TrajFormat, times: Option<&Path>) -> Result<Trajectory> {
    match format {
        TrajFormat::Tum => read_tum(path),
        TrajFormat::Kitti => read_kitti(path, times),
        TrajFormat::Euroc => read_euroc_csv(path),
    }
}

/// Reads an estimate in `format` (EuRoC estimates are TUM files, as in `evo_ape euroc`).
pub fn read_est(path: &Path, format: TrajFormat, times: Option<&Path>) -> Result<Trajectory> {
    match format {
        TrajFormat::Tum | TrajFormat::Euroc => read_tum(path),
        TrajFormat::Kitti => read_kitti(path, times),
    }
}
