//! The sweep-wide 3D neighbourhood of the solid-state plane and corner tests, as point moments
//! on voxel grids: one hash insert per point and a few lookups per test, instead of a kd-tree
//! build and a k-nearest-neighbour search per candidate (which cost more than everything else in
//! the front end together; `docs/benchmarks.md`, "Front end").
//!
//! Cells are `cell_m` wide up to 20 m range and twice as wide per range doubling beyond (a
//! Livox's point spacing grows with range), one grid per range band; a point lives in the grid
//! of its own band. For a query point:
//! - the **plane neighbourhood** is the aligned 2x2x2 block of cells containing it (a cube of
//!   `2 cell_m`, the point somewhere inside);
//! - the **corner neighbourhood** is the 2x2x2 block *centred* on it (the point's cell and the
//!   neighbour on the side of the point's half in each axis), so the point is at least half a
//!   cell from the block's faces.
//!
//! Moments are sums in the sensor frame (`n`, `sum p`, `sum p p^T`); the scatter of a block is
//! `E[p p^T] - E[p] E[p]^T`. Over at most 200 m of range the cancellation error of that form is
//! far below the squared range noise.

use crate::spatial::{scatter_of_sums, sym3_eigenvalues};
use nalgebra::{Matrix3, Vector3};
use rustc_hash::FxHashMap;
use std::hash::{Hash, Hasher};

/// Range below which cells are `cell_m`; each doubling beyond doubles the cell.
const FIRST_BAND_M: f64 = 20.0;
/// Bands: `cell_m` x 1, 2, 4, 8 (>= 160 m all go to the last one).
const BANDS: usize = 4;

#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    n: u32,
    s1: Vector3<f64>,
    /// The distinct entries of `sum p p^T`: xx, xy, xz, yy, yz, zz.
    s2: [f64; 6],
}

impl Moments {
    fn add_point(&mut self, p: &Vector3<f64>) {
        self.n += 1;
        self.s1 += p;
        let [x, y, z] = [p.x, p.y, p.z];
        for (s, v) in self
            .s2
            .iter_mut()
            .zip([x * x, x * y, x * z, y * y, y * z, z * z])
        {
            *s += v;
        }
    }

    fn add(&mut self, o: &Moments) {
        self.n += o.n;
        self.s1 += o.s1;
        for (s, v) in self.s2.iter_mut().zip(o.s2) {
            *s += v;
        }
    }

    /// `E[p p^T] - E[p] E[p]^T` (`n > 0`).
    fn scatter(&self) -> Matrix3<f64> {
        let [xx, xy, xz, yy, yz, zz] = self.s2;
        let s = &self.s1;
        scatter_of_sums(f64::from(self.n), [s.x, s.y, s.z, xx, xy, xz, yy, yz, zz])
    }
}

/// Voxel moments of one sweep (see the module docs).
pub(crate) struct MomentGrid {
    cell_m: f64,
    bands: Vec<Cells>,
}

/// A cell's integer coordinates, hashed as one word: the derived hash of a `[i32; 3]` hashes a
/// length and then a 12-byte slice, several times the work, for each of the grid's ~40 000
/// inserts and lookups per Livox sweep. Only the hash is cheaper: keys still compare whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct CellKey(pub [i32; 3]);

impl Hash for CellKey {
    fn hash<H: Hasher>(&self, state: &mut H) {
        let [x, y, z] = self.0.map(|c| u64::from(c as u32));
        state.write_u64(x ^ y.rotate_left(21) ^ z.rotate_left(42));
    }
}

/// The cells of one band: their moments in the order the cells were first seen, and where each
/// cell's are. Successive points of a line mostly fall in the cell of the point before, which
/// is then added to without a hash lookup ([`MomentGrid::new`]).
#[derive(Default)]
struct Cells {
    index: FxHashMap<CellKey, u32>,
    moments: Vec<Moments>,
}

impl Cells {
    fn clear(&mut self) {
        self.index.clear();
        self.moments.clear();
    }

    fn len(&self) -> usize {
        self.moments.len()
    }

    fn shrink_to(&mut self, n: usize) {
        self.index.shrink_to(n);
        self.moments.shrink_to(n);
    }

    fn capacity(&self) -> usize {
        self.index.capacity()
    }

    /// The slot of `key`'s moments, new (empty) if the cell was not seen yet; `None` only past
    /// `u32::MAX` cells.
    fn slot(&mut self, key: [i32; 3]) -> Option<usize> {
        let next = u32::try_from(self.moments.len()).ok()?;
        let slot = *self.index.entry(CellKey(key)).or_insert(next);
        if slot == next {
            self.moments.push(Moments::default());
        }
        Some(slot as usize)
    }

    fn get(&self, key: [i32; 3]) -> Option<&Moments> {
        self.moments.get(*self.index.get(&CellKey(key))? as usize)
    }
}

/// Spare band tables of grids already dropped, emptied: a new sweep's grid fills a set of
/// them instead of growing new tables from empty (several rehashes per sweep, each on freshly
/// faulted pages). Shared by all threads: a grid is often built on one pool thread and dropped
/// on another (it is built beside the channel analysis, `rayon::join`), so spares kept per
/// thread were mostly on the wrong one. Only lookups read a grid, so its tables' capacity
/// changes nothing but time.
static SPARE_BANDS: std::sync::Mutex<Vec<Vec<Cells>>> = std::sync::Mutex::new(Vec::new());

/// Sets of spare tables kept at most (one per grid alive at a time: one per solid-state
/// LiDAR whose sweeps are extracted side by side).
const MAX_SPARE_SETS: usize = 4;

/// Emptied band tables for a new grid: a spare set when there is one.
fn take_spare_bands() -> Vec<Cells> {
    let mut bands = SPARE_BANDS
        .lock()
        .ok()
        .and_then(|mut spares| spares.pop())
        .unwrap_or_default();
    bands.truncate(BANDS);
    for b in &mut bands {
        b.clear();
    }
    bands.resize_with(BANDS, Cells::default);
    bands
}

impl Drop for MomentGrid {
    fn drop(&mut self) {
        let mut bands = std::mem::take(&mut self.bands);
        // a table much larger than its last use (one huge sweep) is not kept at that size
        for b in &mut bands {
            if b.capacity() > 4 * b.len() {
                b.shrink_to(2 * b.len());
            }
        }
        if let Ok(mut spares) = SPARE_BANDS.lock()
            && spares.len() < MAX_SPARE_SETS
        {
            spares.push(bands);
        }
    }
}

fn band_of(range_m: f64) -> usize {
    let mut band = 0;
    let mut limit = FIRST_BAND_M;
    while band + 1 < BANDS && range_m >= limit {
        band += 1;
        limit *= 2.0;
    }
    band
}

impl MomentGrid {
    /// Builds the grids from sensor-frame points and their ranges.
    pub(crate) fn new<'a>(
        points: impl Iterator<Item = (&'a Vector3<f64>, f64)>,
        cell_m: f64,
    ) -> MomentGrid {
        let mut grid = MomentGrid {
            cell_m: cell_m.max(1e-3),
            bands: take_spare_bands(),
        };
        // the cell the last point went to: (band, key, slot)
        let mut last: Option<(usize, [i32; 3], usize)> = None;
        for (p, range) in points {
            let band = band_of(range);
            let key = grid.key(p, band);
            let Some(cells) = grid.bands.get_mut(band) else {
                continue;
            };
            let slot = match last {
                Some((b, k, slot)) if b == band && k == key => Some(slot),
                _ => cells.slot(key),
            };
            let Some(slot) = slot else { continue };
            if let Some(m) = cells.moments.get_mut(slot) {
                m.add_point(p);
            }
            last = Some((band, key, slot));
        }
        grid
    }

    fn leaf(&self, band: usize) -> f64 {
        self.cell_m * (1u32 << band) as f64
    }

    fn key(&self, p: &Vector3<f64>, band: usize) -> [i32; 3] {
        let leaf = self.leaf(band);
        [p.x, p.y, p.z].map(|c| {
            crate::spatial::floor_i64(c / leaf).clamp(i32::MIN.into(), i32::MAX.into()) as i32
        })
    }

    #[cfg(test)]
    /// Scatter eigenvalues (descending) of the plane neighbourhood of `p`, if it holds at least
    /// `min_points` points.
    pub(crate) fn plane_eigenvalues(
        &self,
        p: &Vector3<f64>,
        range_m: f64,
        min_points: u32,
    ) -> Option<[f64; 3]> {
        let (band, base) = self.plane_block(p, range_m);
        self.block_eigenvalues(band, base, min_points)
    }

    /// The plane neighbourhood of `p` (band and first cell of the aligned 2x2x2 block): the
    /// same for every point of the block, so a caller may cache [`Self::block_eigenvalues`].
    pub(crate) fn plane_block(&self, p: &Vector3<f64>, range_m: f64) -> (usize, [i32; 3]) {
        let band = band_of(range_m);
        let k = self.key(p, band);
        // the aligned 2x2x2 block: cells [2 floor(k/2), 2 floor(k/2) + 1] per axis
        (band, k.map(|c| c.div_euclid(2) * 2))
    }

    /// Scatter eigenvalues (descending) of the corner neighbourhood of `p` (centred block).
    pub(crate) fn corner_eigenvalues(
        &self,
        p: &Vector3<f64>,
        range_m: f64,
        min_points: u32,
    ) -> Option<[f64; 3]> {
        let band = band_of(range_m);
        let leaf = self.leaf(band);
        let k = self.key(p, band);
        let coords = [p.x, p.y, p.z];
        let mut base = k;
        for ((b, &c), &ki) in base.iter_mut().zip(&coords).zip(&k) {
            let frac = c / leaf - ki as f64;
            if frac < 0.5 {
                *b = ki - 1;
            }
        }
        self.block_eigenvalues(band, base, min_points)
    }

    /// Scatter eigenvalues (descending) of the 2x2x2 block of cells from `base` in `band`, if
    /// it holds at least `min_points` points.
    pub(crate) fn block_eigenvalues(
        &self,
        band: usize,
        base: [i32; 3],
        min_points: u32,
    ) -> Option<[f64; 3]> {
        let cells = self.bands.get(band)?;
        let mut m = Moments::default();
        for dx in 0..2 {
            for dy in 0..2 {
                for dz in 0..2 {
                    let key = [base[0] + dx, base[1] + dy, base[2] + dz];
                    if let Some(c) = cells.get(key) {
                        m.add(c);
                    }
                }
            }
        }
        if m.n < min_points.max(3) {
            return None;
        }
        Some(sym3_eigenvalues(&m.scatter()).map(|l| l.max(0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_points(f: impl Fn(f64, f64) -> Vector3<f64>) -> Vec<Vector3<f64>> {
        let mut v = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                v.push(f(i as f64 * 0.02, j as f64 * 0.02));
            }
        }
        v
    }

    #[test]
    fn a_plane_is_flat_and_a_corner_is_not() {
        // wall x = 5 (y, z in [0, 1.2)); the eigenvalues of a plane: two spreads, no thickness
        let wall = grid_points(|a, b| Vector3::new(5.0, a, b));
        let g = MomentGrid::new(wall.iter().map(|p| (p, p.norm())), 0.25);
        let q = Vector3::new(5.0, 0.6, 0.6);
        let [l1, l2, l3] = g.plane_eigenvalues(&q, q.norm(), 8).unwrap();
        assert!(l1 > 0.01 && l2 > 0.01 && l3 < 1e-9, "{l1} {l2} {l3}");
        let [_, c2, c3] = g.corner_eigenvalues(&q, q.norm(), 8).unwrap();
        assert!(c2 > 0.01 && c3 < 1e-9);
        // add a perpendicular face y = 0.6 behind the query: the centred block sees both
        let mut corner = wall.clone();
        corner.extend(grid_points(|a, b| Vector3::new(5.0 + a, 0.6, b)));
        let g = MomentGrid::new(corner.iter().map(|p| (p, p.norm())), 0.25);
        let [_, c2, c3] = g.corner_eigenvalues(&q, q.norm(), 8).unwrap();
        assert!(c3 > 0.05 * c2, "{c2} {c3}");
        // far from the corner the wall is still flat
        let far = Vector3::new(5.0, 0.05, 0.6);
        let [_, f2, f3] = g.corner_eigenvalues(&far, far.norm(), 8).unwrap();
        assert!(f3 < 1e-9 && f2 > 0.0);
    }

    #[test]
    fn points_that_return_to_a_cell_add_to_it_whatever_their_order() {
        // a wall crossed back and forth: runs of points in one cell, then in another, then back
        let wall = grid_points(|a, b| Vector3::new(5.0, a, b));
        let mut zigzag: Vec<Vector3<f64>> = Vec::new();
        for chunk in wall.chunks(7) {
            zigzag.extend(chunk.iter().rev());
        }
        zigzag.rotate_left(1000);
        let ordered = MomentGrid::new(wall.iter().map(|p| (p, p.norm())), 0.25);
        let mixed = MomentGrid::new(zigzag.iter().map(|p| (p, p.norm())), 0.25);
        for band in 0..BANDS {
            assert_eq!(ordered.bands[band].len(), mixed.bands[band].len());
        }
        for q in wall.iter().step_by(37) {
            let a = ordered.plane_eigenvalues(q, q.norm(), 1).unwrap();
            let b = mixed.plane_eigenvalues(q, q.norm(), 1).unwrap();
            // (the wall's two spreads are equal, so only their sum is well conditioned)
            let (sa, sb) = (a[0] + a[1], b[0] + b[1]);
            assert!((sa - sb).abs() <= 1e-12 * sa, "{a:?} against {b:?}");
            assert!(a[2] < 1e-9 && b[2] < 1e-9, "{a:?} against {b:?}");
        }
        // every point counted once: the whole wall is 3 600 points in its cells
        let count: u32 = ordered.bands[0].moments.iter().map(|m| m.n).sum();
        let mixed_count: u32 = mixed.bands[0].moments.iter().map(|m| m.n).sum();
        assert_eq!((count, mixed_count), (3600, 3600));
    }

    #[test]
    fn far_points_use_wider_cells_and_sparse_cells_give_none() {
        assert_eq!(band_of(5.0), 0);
        assert_eq!(band_of(25.0), 1);
        assert_eq!(band_of(50.0), 2);
        assert_eq!(band_of(1000.0), BANDS - 1);
        let few = [Vector3::new(5.0, 0.1, 0.1), Vector3::new(5.0, 0.12, 0.1)];
        let g = MomentGrid::new(few.iter().map(|p| (p, p.norm())), 0.25);
        assert!(g.plane_eigenvalues(&few[0], 5.0, 8).is_none());
    }
}
