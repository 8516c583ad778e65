//! No-reference map sharpness (issue 8): mean map entropy (MME, Droeschel & Behnke, ICRA 2018,
//! eq. 4: `h(p) = 1/2 ln det(2 pi e Sigma(p))` with `Sigma(p)` the covariance of the map points
//! within `radius_m` of `p`, averaged over points) and mean plane variance (MPV: the smallest
//! eigenvalue of the same covariance, i.e. the variance of the point-to-plane distances). Lower is
//! sharper. The wall residual is the RMS point-to-plane distance over planar, vertical
//! neighbourhoods, comparable with a LiDAR's range noise.
//!
//! Deterministic: points are evaluated in fixed chunks collected in order and summed sequentially.

use crate::error::{Error, Result};
use crate::registration::covariance::sorted_eigen;
use crate::registration::kdtree::KdTree;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;

/// `[map_quality]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapQualityParams {
    /// Neighbourhood radius (m).
    pub radius_m: f64,
    /// Points with fewer neighbours (itself included) are skipped.
    pub min_neighbors: usize,
    /// Evaluate at most this many points (an even stride over the map; all neighbours count).
    pub max_points: usize,
    /// A neighbourhood is planar when its middle eigenvalue exceeds this times the smallest.
    pub planarity_ratio: f64,
    /// ... and a wall when its normal's |z| is below this.
    pub wall_max_normal_z: f64,
}

impl Default for MapQualityParams {
    fn default() -> Self {
        MapQualityParams {
            radius_m: 0.3,
            min_neighbors: 10,
            max_points: 200_000,
            planarity_ratio: 25.0,
            wall_max_normal_z: 0.2,
        }
    }
}

/// Map-quality numbers (entropies in nats, variances in m^2).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapQuality {
    pub points: usize,
    /// Points with enough neighbours that entered the means.
    pub evaluated: usize,
    pub mean_map_entropy: f64,
    pub mean_plane_variance_m2: f64,
    pub wall_points: usize,
    /// RMS point-to-plane distance over wall neighbourhoods (m).
    pub wall_residual_m: f64,
}

/// One point's neighbourhood statistics: entropy, smallest eigenvalue, wall flag.
fn point_stats(
    tree: &KdTree,
    p: &Vector3<f64>,
    prm: &MapQualityParams,
) -> Option<(f64, f64, bool)> {
    let nb = tree.radius_unsorted(p, prm.radius_m);
    if nb.len() < prm.min_neighbors.max(4) {
        return None;
    }
    let pts = tree.points();
    let mean = nb
        .iter()
        .filter_map(|n| pts.get(n.index))
        .fold(Vector3::zeros(), |a, q| a + q)
        / nb.len() as f64;
    let cov = nb
        .iter()
        .filter_map(|n| pts.get(n.index))
        .fold(Matrix3::zeros(), |a, q| {
            a + (q - mean) * (q - mean).transpose()
        })
        / nb.len() as f64;
    let det = cov.determinant();
    if !(det > 0.0 && det.is_finite()) {
        return None;
    }
    let h = 0.5 * ((2.0 * std::f64::consts::PI * std::f64::consts::E).powi(3) * det).ln();
    let (eig, vecs) = sorted_eigen(&cov);
    let lmin = eig[0].max(0.0);
    let wall = eig[1] > prm.planarity_ratio * lmin && vecs[(2, 0)].abs() < prm.wall_max_normal_z;
    Some((h, lmin, wall))
}

/// MME, MPV and the wall residual of a point cloud.
pub fn map_quality(points: &[Vector3<f64>], prm: &MapQualityParams) -> Result<MapQuality> {
    let mut q = MapQuality {
        points: points.len(),
        ..MapQuality::default()
    };
    if points.is_empty() {
        return Ok(q);
    }
    let tree = KdTree::new(points)?;
    let stride = points.len().div_ceil(prm.max_points.max(1));
    let picked: Vec<&Vector3<f64>> = points.iter().step_by(stride.max(1)).collect();
    let stats: Vec<Option<(f64, f64, bool)>> = picked
        .par_chunks(1024)
        .flat_map_iter(|c| {
            c.iter()
                .map(|p| point_stats(&tree, p, prm))
                .collect::<Vec<_>>()
        })
        .collect();
    let (mut sh, mut sl, mut sw) = (0.0, 0.0, 0.0);
    for (h, l, wall) in stats.into_iter().flatten() {
        q.evaluated += 1;
        sh += h;
        sl += l;
        if wall {
            q.wall_points += 1;
            sw += l;
        }
    }
    if q.evaluated > 0 {
        q.mean_map_entropy = sh / q.evaluated as f64;
        q.mean_plane_variance_m2 = sl / q.evaluated as f64;
    }
    if q.wall_points > 0 {
        q.wall_residual_m = (sw / q.wall_points as f64).sqrt();
    }
    Ok(q)
}

fn ply_error(path: &Path, msg: impl std::fmt::Display) -> Error {
    Error::Input(format!("{}: {msg}", path.display()))
}

/// Byte size of a PLY scalar type.
fn ply_size(t: &str) -> Option<usize> {
    Some(match t {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// The vertex positions of a binary little-endian PLY (ours or any with float/double x, y, z
/// and scalar vertex properties as the first element).
pub fn read_ply_positions(path: &Path) -> Result<Vec<Vector3<f64>>> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| Error::io(path, e))?;
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or_else(|| ply_error(path, "no PLY header (end_header missing)"))?;
    let header = String::from_utf8_lossy(&bytes[..end]).into_owned();
    let body = bytes.get(end + 11..).unwrap_or(&[]);
    let (n, props) = parse_header(path, &header)?;
    let rec: usize = props.iter().map(|p| p.1).sum();
    let field = |name: &str| -> Result<(usize, usize)> {
        let mut off = 0;
        for (nm, sz) in &props {
            if nm == name {
                return Ok((off, *sz));
            }
            off += sz;
        }
        Err(ply_error(path, format!("vertex has no `{name}` property")))
    };
    let (fx, fy, fz) = (field("x")?, field("y")?, field("z")?);
    if body.len() < n * rec {
        return Err(ply_error(
            path,
            format!("{n} vertices announced, file is truncated"),
        ));
    }
    let read = |r: &[u8], (o, s): (usize, usize)| -> f64 {
        match (s, r.get(o..o + s)) {
            (8, Some(b)) => f64::from_le_bytes(b.try_into().unwrap_or([0; 8])),
            (4, Some(b)) => f32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as f64,
            _ => f64::NAN,
        }
    };
    Ok(body
        .chunks_exact(rec.max(1))
        .take(n)
        .map(|r| Vector3::new(read(r, fx), read(r, fy), read(r, fz)))
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .collect())
}

/// Vertex count and `(name, size)` of the vertex properties.
fn parse_header(path: &Path, header: &str) -> Result<(usize, Vec<(String, usize)>)> {
    if !header.contains("format binary_little_endian") {
        return Err(ply_error(
            path,
            "only binary_little_endian PLY is supported",
        ));
    }
    let (mut n, mut props, mut in_vertex) = (None, Vec::new(), false);
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", c] => {
                if n.is_some() || !props.is_empty() {
                    return Err(ply_error(path, "vertex must be the first element"));
                }
                n = Some(c.parse::<usize>().map_err(|e| ply_error(path, e))?);
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", t, name] if in_vertex => {
                let s = ply_size(t).ok_or_else(|| ply_error(path, format!("type `{t}`")))?;
                props.push((name.to_string(), s));
            }
            ["property", "list", ..] if in_vertex => {
                return Err(ply_error(
                    path,
                    "list properties in vertices are not supported",
                ));
            }
            _ => {}
        }
    }
    Ok((
        n.ok_or_else(|| ply_error(path, "no vertex element"))?,
        props,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noisy wall (x = 0 plane, Gaussian-ish noise of std sigma via a fixed LCG).
    fn wall(sigma: f64) -> Vec<Vector3<f64>> {
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut out = Vec::new();
        for i in 0..80 {
            for j in 0..80 {
                // Sum of 12 uniforms - 6: approx. N(0, 1).
                let n: f64 = (0..12).map(|_| rnd()).sum::<f64>() - 6.0;
                out.push(Vector3::new(sigma * n, i as f64 * 0.05, j as f64 * 0.05));
            }
        }
        out
    }

    #[test]
    fn wall_residual_matches_noise_and_sharper_is_lower() {
        let p = MapQualityParams::default();
        let sharp = map_quality(&wall(0.01), &p).unwrap();
        let blurry = map_quality(&wall(0.03), &p).unwrap();
        assert!(sharp.wall_points > 5000, "{sharp:?}");
        assert!((sharp.wall_residual_m - 0.01).abs() < 0.002, "{sharp:?}");
        assert!((blurry.wall_residual_m - 0.03).abs() < 0.005, "{blurry:?}");
        assert!(sharp.mean_map_entropy < blurry.mean_map_entropy - 0.9);
        assert!(sharp.mean_plane_variance_m2 < blurry.mean_plane_variance_m2 / 5.0);
    }

    #[test]
    fn ply_roundtrip_through_our_writer() {
        let dir = std::env::temp_dir().join(format!("mmslam_mq_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.ply");
        let mut cloud = crate::output::MapCloud::default();
        cloud.push(
            [1.0, 2.0, 3.0],
            5.0,
            crate::time::Stamp::from_secs_f64(1.0),
            1,
        );
        cloud.push(
            [-1.5, 0.25, 9.0],
            7.0,
            crate::time::Stamp::from_secs_f64(2.0),
            0,
        );
        crate::output::ply::write(&path, &cloud).unwrap();
        let pts = read_ply_positions(&path).unwrap();
        assert_eq!(
            pts,
            vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.5, 0.25, 9.0)]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
