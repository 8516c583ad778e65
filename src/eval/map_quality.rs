//! No-reference map sharpness (issue 8): mean map entropy (MME, Droeschel & Behnke, ICRA 2018,
//! eq. 4: `h(p) = 1/2 ln det(2 pi e Sigma(p))` with `Sigma(p)` the covariance of the map points
//! within `radius_m` of `p`, averaged over points) and mean plane variance (MPV: the smallest
//! eigenvalue of the same covariance, i.e. the variance of the point-to-plane distances). Lower is
//! sharper. The wall residual is the RMS point-to-plane distance over planar, vertical
//! neighbourhoods, comparable with a LiDAR's range noise.
//!
//! Deterministic: points are evaluated in fixed chunks collected in order and summed sequentially.
//! The neighbourhoods come from a grid of half-radius cells (`Buckets`), not a kd-tree.

use crate::error::{Error, Result};
use crate::spatial::{VoxelOrder, scatter_eigen, scatter_of_sums, voxel_key};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;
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
    /// 50 000 strided queries give the means of 200 000 to within 0.007 nats (MME), 0.8 %
    /// (MPV) and 0.03 mm (wall residual) on the simulator's office and hall maps, at a
    /// quarter of the queries (docs/benchmarks.md, thirty-first session).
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
            max_points: 50_000,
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

/// The map bucketed on a grid of `radius / 2` cells: the points within `radius` of a query lie
/// in the 5 x 5 x 5 block of cells around the query's cell. Faster than a kd-tree radius search
/// here because every map point is a query: consecutive queries (sorted by cell) share the
/// block, and the neighbours are summed as they are found, never listed.
struct Buckets {
    cell_m: f64,
    /// The points' coordinates (one array per axis, for [`Lanes`]), grouped by cell.
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    /// The non-empty cells in key order (x, then y, then z): each one's z key and the end of
    /// its points in the coordinate arrays (they start where the cell before ends).
    cells: Vec<(i64, usize)>,
    /// Each column of cells (an x and y key): its range in `cells`. A block is 25 columns, each
    /// a short run of z keys: 25 lookups where a lookup per cell took 125.
    columns: FxHashMap<[i64; 2], (usize, usize)>,
}

/// Cells on each side of the query's cell that a radius query visits.
const REACH: i64 = 2;

impl Buckets {
    fn new<P: Copy + Into<Vector3<f64>> + Sync>(points: &[P], radius_m: f64) -> Buckets {
        let cell_m = radius_m / REACH as f64;
        let keys: Vec<[i64; 3]> = points
            .par_iter()
            .map(|&p| voxel_key(&p.into(), cell_m))
            .collect();
        // Grouped by sorting one packed u64 per point (cell, then index: the order a sort of
        // (key, index) pairs gives, at a quarter of the bytes); keys that do not pack sort the
        // pairs themselves. Each cell's points are then copied out in one pass (the points are
        // read in cell order, which jumps around the map: once, not once per axis).
        let mut buckets = Buckets {
            cell_m,
            xs: Vec::with_capacity(points.len()),
            ys: Vec::with_capacity(points.len()),
            zs: Vec::with_capacity(points.len()),
            cells: Vec::new(),
            columns: FxHashMap::default(),
        };
        match VoxelOrder::new(&keys) {
            Some(order) => {
                buckets.cells.reserve_exact(order.cells().count());
                for run in order.cells() {
                    if let Some(key) = run.first().and_then(|&e| keys.get(order.index(e))) {
                        buckets.push_cell(*key, points, run.iter().map(|&e| order.index(e)));
                    }
                }
            }
            None => {
                let mut keyed: Vec<([i64; 3], usize)> = keys.iter().copied().zip(0..).collect();
                // (key, index) pairs are distinct: any sort, parallel too, gives the one order
                keyed.par_sort_unstable();
                for run in keyed.chunk_by(|a, b| a.0 == b.0) {
                    if let Some(&(key, _)) = run.first() {
                        buckets.push_cell(key, points, run.iter().map(|&(_, i)| i));
                    }
                }
            }
        }
        buckets
    }

    /// Appends the cell `key` (after every cell before it in key order) with its member points
    /// (indices into `points`).
    fn push_cell<P: Copy + Into<Vector3<f64>>>(
        &mut self,
        key: [i64; 3],
        points: &[P],
        members: impl Iterator<Item = usize>,
    ) {
        for p in members.filter_map(|i| points.get(i)) {
            let p: Vector3<f64> = (*p).into();
            self.xs.push(p.x);
            self.ys.push(p.y);
            self.zs.push(p.z);
        }
        let at = self.cells.len();
        self.cells.push((key[2], self.xs.len()));
        // the cells of a column are consecutive in key order
        self.columns.entry([key[0], key[1]]).or_insert((at, at)).1 = at + 1;
    }

    /// The cells of the block around `key`: lower corner and point range, in key order.
    fn block(&self, key: [i64; 3], out: &mut Vec<BlockCell>) {
        out.clear();
        // saturating: a far-off (or corrupt) point's key may be at the i64 limit
        let reach = |k: i64| k.saturating_sub(REACH)..=k.saturating_add(REACH);
        let (z_lo, z_hi) = (key[2].saturating_sub(REACH), key[2].saturating_add(REACH));
        for x in reach(key[0]) {
            for y in reach(key[1]) {
                let Some(&(first, last)) = self.columns.get(&[x, y]) else {
                    continue;
                };
                let Some(column) = self.cells.get(first..last) else {
                    continue;
                };
                let from = column.partition_point(|&(z, _)| z < z_lo);
                for (i, &(z, end)) in column.iter().enumerate().skip(from) {
                    if z > z_hi {
                        break;
                    }
                    let at = first + i;
                    let start = match at.checked_sub(1) {
                        Some(before) => self.cells.get(before).map_or(0, |c| c.1),
                        None => 0,
                    };
                    out.push(BlockCell {
                        lo: [x, y, z].map(|c| c as f64 * self.cell_m),
                        range: (start, end),
                    });
                }
            }
        }
    }
}

/// A cell of a query's block: its lower corner (m) and its points' range in the `Buckets` arrays.
struct BlockCell {
    lo: [f64; 3],
    range: (usize, usize),
}

/// Slack on the distance from a query to a cell's box before the cell is skipped, relative to
/// the coordinate's magnitude (1 m at least): far above the rounding of the cell bounds
/// (`floor(x / cell_m)`, then `key * cell_m`) and of the distances, so a skipped cell never
/// holds a point the distance test would have taken, even at UTM-sized coordinates.
const CELL_SKIP_SLACK_REL: f64 = 1e-9;

/// Count and moments (about the query point) of the points within the radius.
#[derive(Default)]
struct Sums {
    n: usize,
    s1: Vector3<f64>,
    /// The distinct second moments: xx, xy, xz, yy, yz, zz.
    s2: [f64; 6],
}

impl Sums {
    /// Cells of the block farther than the radius from `q` are skipped (a sphere fills
    /// about a third of its 5 x 5 x 5 block): the sums equal those over the whole block.
    fn of(buckets: &Buckets, block: &[BlockCell], q: &Vector3<f64>, r2: f64) -> Sums {
        let mut lanes = Lanes::default();
        let cell_m = buckets.cell_m;
        for cell in block {
            let mut gap2 = 0.0;
            for (lo, x) in cell.lo.iter().zip(q.iter()) {
                let slack = CELL_SKIP_SLACK_REL * x.abs().max(1.0);
                let gap = (lo - x).max(x - (lo + cell_m)) - slack;
                if gap > 0.0 {
                    gap2 += gap * gap;
                }
            }
            if gap2 > r2 {
                continue;
            }
            let (a, b) = cell.range;
            if let (Some(xs), Some(ys), Some(zs)) = (
                buckets.xs.get(a..b),
                buckets.ys.get(a..b),
                buckets.zs.get(a..b),
            ) {
                lanes.add(xs, ys, zs, q, r2);
            }
        }
        lanes.total()
    }

    /// The scatter matrix of the neighbours (`n > 0`).
    fn scatter(&self) -> Matrix3<f64> {
        let [xx, xy, xz, yy, yz, zz] = self.s2;
        let s = &self.s1;
        scatter_of_sums(self.n as f64, [s.x, s.y, s.z, xx, xy, xz, yy, yz, zz])
    }
}

/// Points summed side by side in [`LANES`] interleaved partial sums: point `i` of a cell goes
/// to lane `i % LANES`, the lanes are added in order at the end (a fixed order, so the result
/// does not depend on anything but the points). Branch-free: a point outside the radius adds
/// zeros (selected by a bit mask, so a non-finite point adds nothing) and the lanes stay in
/// vector registers; the per-point branch of a plain loop mispredicted about every other point
/// (`perf stat mmslam eval --map` of the office map: 383 -> 268 ms, docs/benchmarks.md).
const LANES: usize = 4;

/// The partial sums of [`Sums`] per lane: count, `x y z`, `xx xy xz yy yz zz`.
#[derive(Default)]
struct Lanes {
    acc: [[f64; LANES]; 10],
}

impl Lanes {
    fn add(&mut self, xs: &[f64], ys: &[f64], zs: &[f64], q: &Vector3<f64>, r2: f64) {
        let (cx, cy, cz) = (
            xs.chunks_exact(LANES),
            ys.chunks_exact(LANES),
            zs.chunks_exact(LANES),
        );
        let (rx, ry, rz) = (cx.remainder(), cy.remainder(), cz.remainder());
        for ((x4, y4), z4) in cx.zip(cy).zip(cz) {
            let (Ok(x4), Ok(y4), Ok(z4)) = (
                <&[f64; LANES]>::try_from(x4),
                <&[f64; LANES]>::try_from(y4),
                <&[f64; LANES]>::try_from(z4),
            ) else {
                continue;
            };
            self.add4(x4, y4, z4, q, r2);
        }
        // the remainder, padded with a point that is never inside (NaN fails the test)
        let pad = |r: &[f64]| std::array::from_fn(|l| r.get(l).copied().unwrap_or(f64::NAN));
        if !rx.is_empty() {
            self.add4(&pad(rx), &pad(ry), &pad(rz), q, r2);
        }
    }

    #[inline(always)]
    fn add4(
        &mut self,
        x: &[f64; LANES],
        y: &[f64; LANES],
        z: &[f64; LANES],
        q: &Vector3<f64>,
        r2: f64,
    ) {
        let [n, sx, sy, sz, xx, xy, xz, yy, yz, zz] = &mut self.acc;
        for l in 0..LANES {
            let (dx, dy, dz) = (x[l] - q.x, y[l] - q.y, z[l] - q.z);
            let inside = dx * dx + dy * dy + dz * dz <= r2;
            // all ones inside, zero outside: `v` or +0.0 by bits (a select that the compiler
            // cannot turn back into a branch; NaN and infinities of an outside point vanish)
            let mask = 0u64.wrapping_sub(u64::from(inside));
            let pick = |v: f64| f64::from_bits(v.to_bits() & mask);
            n[l] += pick(1.0);
            sx[l] += pick(dx);
            sy[l] += pick(dy);
            sz[l] += pick(dz);
            xx[l] += pick(dx * dx);
            xy[l] += pick(dx * dy);
            xz[l] += pick(dx * dz);
            yy[l] += pick(dy * dy);
            yz[l] += pick(dy * dz);
            zz[l] += pick(dz * dz);
        }
    }

    fn total(&self) -> Sums {
        let [n, sx, sy, sz, s2 @ ..] = self.acc.map(|lanes| lanes.iter().sum::<f64>());
        Sums {
            n: n as usize,
            s1: Vector3::new(sx, sy, sz),
            s2,
        }
    }
}

/// One point's neighbourhood statistics: entropy, smallest eigenvalue, wall flag.
fn point_stats(sums: &Sums, prm: &MapQualityParams) -> Option<(f64, f64, bool)> {
    if sums.n < prm.min_neighbors.max(4) {
        return None;
    }
    let cov = sums.scatter();
    let det = cov.determinant();
    if !(det > 0.0 && det.is_finite()) {
        return None;
    }
    let h = 0.5 * ((2.0 * std::f64::consts::PI * std::f64::consts::E).powi(3) * det).ln();
    let e = scatter_eigen(cov);
    let [_, l2, lmin] = e.lambda;
    let wall = l2 > prm.planarity_ratio * lmin && e.axes[2].z.abs() < prm.wall_max_normal_z;
    Some((h, lmin, wall))
}

/// Queries per parallel work item (fixed, so the result does not depend on the thread count).
const CHUNK: usize = 1024;

/// MME, MPV and the wall residual of a point cloud.
pub fn map_quality<P: Copy + Into<Vector3<f64>> + Sync>(
    points: &[P],
    prm: &MapQualityParams,
) -> Result<MapQuality> {
    let mut q = MapQuality {
        points: points.len(),
        ..MapQuality::default()
    };
    // No neighbourhood without a positive radius: nothing is evaluated.
    if points.is_empty() || !(prm.radius_m > 0.0 && prm.radius_m.is_finite()) {
        return Ok(q);
    }
    let buckets = Buckets::new(points, prm.radius_m);
    let r2 = prm.radius_m * prm.radius_m;
    let stride = points.len().div_ceil(prm.max_points.max(1));
    // The evaluated points (an even stride over the map), in cell order.
    let mut picked: Vec<([i64; 3], Vector3<f64>)> = points
        .iter()
        .step_by(stride.max(1))
        .map(|&p| {
            let p = p.into();
            (voxel_key(&p, buckets.cell_m), p)
        })
        .collect();
    // stable: equal keys keep the stride order
    picked.par_sort_by_key(|&(k, _)| k);
    let stats: Vec<Option<(f64, f64, bool)>> = picked
        .par_chunks(CHUNK)
        .flat_map_iter(|chunk| {
            let mut block = Vec::new();
            let mut block_key = None;
            chunk
                .iter()
                .map(|&(k, p)| {
                    if block_key != Some(k) {
                        buckets.block(k, &mut block);
                        block_key = Some(k);
                    }
                    point_stats(&Sums::of(&buckets, &block, &p, r2), prm)
                })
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

    /// The buckets group points by cell in (cell, input index) order, whether the keys pack
    /// into the sorted u64 entries or (a far outlier) the pairs are sorted themselves.
    #[test]
    fn buckets_group_by_cell_in_input_order() {
        let mut cloud = wall(0.02);
        cloud.reverse();
        let mut far = cloud.clone();
        far.push(Vector3::new(1e15, -1e15, 5e14));
        for (name, pts, packs) in [("wall", &cloud, true), ("far outlier", &far, false)] {
            let b = Buckets::new(pts, 0.3);
            let keys: Vec<[i64; 3]> = pts.iter().map(|p| voxel_key(p, b.cell_m)).collect();
            assert_eq!(VoxelOrder::new(&keys).is_some(), packs, "{name}");
            let mut keyed: Vec<([i64; 3], usize)> = keys.iter().copied().zip(0..).collect();
            keyed.sort();
            let want: Vec<Vector3<f64>> = keyed.iter().map(|&(_, i)| pts[i]).collect();
            let got: Vec<Vector3<f64>> = (0..b.xs.len())
                .map(|i| Vector3::new(b.xs[i], b.ys[i], b.zs[i]))
                .collect();
            assert_eq!(got, want, "{name}");
            // the cells in key order, each with its points' end, found through its column
            let mut start = 0;
            let runs: Vec<([i64; 3], (usize, usize))> = keyed
                .chunk_by(|a, c| a.0 == c.0)
                .map(|run| {
                    let range = (start, start + run.len());
                    start += run.len();
                    (run[0].0, range)
                })
                .collect();
            assert_eq!(b.cells.len(), runs.len(), "{name}");
            for (i, (key, (_, end))) in runs.iter().enumerate() {
                assert_eq!(b.cells[i], (key[2], *end), "{name}");
                let (first, last) = b.columns[&[key[0], key[1]]];
                assert!((first..last).contains(&i), "{name}");
            }
            // a block: the existing cells of the 5 x 5 x 5 around a key, in key order
            let mut block = Vec::new();
            for (key, _) in runs.iter().step_by(7) {
                b.block(*key, &mut block);
                let want: Vec<(usize, usize)> = runs
                    .iter()
                    .filter(|(k, _)| (0..3).all(|a| (k[a] - key[a]).abs() <= REACH))
                    .map(|&(_, range)| range)
                    .collect();
                let got: Vec<(usize, usize)> = block.iter().map(|c| c.range).collect();
                assert_eq!(got, want, "{name}");
            }
        }
    }

    /// The lane-wise sums count exactly the points within the radius (boundary included, NaN
    /// and far points never) and sum their offsets, for cells of every remainder length.
    #[test]
    fn lane_sums_equal_the_points_within_the_radius() {
        let mut unit = crate::spatial::uniform(7);
        let mut pts: Vec<Vector3<f64>> = (0..3000)
            .map(|_| Vector3::new(unit() + 0.5, unit() + 0.5, 0.5 * unit() + 0.25))
            .collect();
        let q = Vector3::new(0.5, 0.5, 0.25);
        pts.push(q + Vector3::new(0.3, 0.0, 0.0)); // exactly on the radius
        pts.push(Vector3::new(f64::NAN, 0.5, 0.25));
        pts.push(Vector3::new(0.5, f64::INFINITY, 0.25));
        let b = Buckets::new(&pts, 0.3);
        let mut block = Vec::new();
        let mut remainders = 0;
        for q in std::iter::once(&q).chain(pts.iter().step_by(15)) {
            b.block(voxel_key(q, b.cell_m), &mut block);
            let got = Sums::of(&b, &block, q, 0.09);
            let inside: Vec<Vector3<f64>> = pts
                .iter()
                .map(|p| p - q)
                .filter(|d| d.norm_squared() <= 0.09)
                .collect();
            assert_eq!(got.n, inside.len(), "{q:?}");
            let s1: Vector3<f64> = inside.iter().sum();
            assert!((got.s1 - s1).norm() < 1e-9, "{:?} vs {s1:?}", got.s1);
            let xx: f64 = inside.iter().map(|d| d.x * d.x).sum();
            let yz: f64 = inside.iter().map(|d| d.y * d.z).sum();
            assert!((got.s2[0] - xx).abs() < 1e-9 && (got.s2[4] - yz).abs() < 1e-9);
            remainders += block
                .iter()
                .filter(|c| (c.range.1 - c.range.0) % LANES != 0)
                .count();
        }
        assert!(remainders > 0);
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
    fn far_off_and_non_finite_points_are_skipped() {
        let p = MapQualityParams::default();
        let clean = map_quality(&wall(0.01), &p).unwrap();
        let mut bad = wall(0.01);
        bad.push(Vector3::new(1e30, -1e300, 0.0));
        bad.push(Vector3::new(f64::NAN, 0.1, 0.1));
        bad.push(Vector3::new(f64::INFINITY, 0.0, f64::NEG_INFINITY));
        let q = map_quality(&bad, &p).unwrap();
        assert_eq!(q.points, clean.points + 3);
        assert_eq!(q.evaluated, clean.evaluated);
        assert!((q.mean_map_entropy - clean.mean_map_entropy).abs() < 1e-12);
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
