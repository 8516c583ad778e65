//! Spatial helpers shared by feature extraction, merging and the local map: a k-nearest-neighbour
//! index over 3D points and deterministic voxel downsampling.
//!
//! Determinism: the kd-tree is built from a slice in a fixed order and queried read-only, so the
//! same inputs give the same neighbours; voxel downsampling sorts voxel keys before emitting, so
//! hash-map iteration order never reaches results.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;

pub mod knn;

/// Voxel downsampling of at least this many points runs on all threads (the same result).
const PARALLEL_MIN_POINTS: usize = 50_000;

/// [`VoxelOrder`] sorts fewer entries with radsort, more with rdst: where the two cross
/// (radsort is ahead at 28 000 entries and behind at 51 000, `benches/voxel.rs`).
const RADSORT_MAX_LEN: usize = 32_768;

/// One neighbour: its index in the slice the index was built from and the squared distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    pub index: usize,
    pub dist2: f64,
}

/// The local map's exact kNN index ([`knn::KdTree`]), rebuilt whenever the point set changes.
pub use knn::KdTree as KnnIndex;

/// Mean and scatter (covariance) eigen-decomposition of a small point set.
#[derive(Clone, Copy, Debug)]
pub struct Scatter {
    pub centroid: Vector3<f64>,
    /// Eigenvalues sorted descending: `lambda[0] >= lambda[1] >= lambda[2] >= 0`.
    pub lambda: [f64; 3],
    /// Unit eigenvectors matching `lambda` (column `i` belongs to `lambda[i]`).
    pub axes: [Vector3<f64>; 3],
}

/// PCA of points: centroid, and eigenvalues/vectors of the covariance `1/n Σ (p-c)(p-c)ᵀ`.
/// Returns `None` for fewer than 2 points.
pub fn scatter<I>(points: I) -> Option<Scatter>
where
    I: IntoIterator<Item = Vector3<f64>> + Clone,
{
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    for p in points.clone() {
        sum += p;
        n += 1;
    }
    if n < 2 {
        return None;
    }
    let c = sum / n as f64;
    // the six distinct entries of `sum (p - c)(p - c)^T` (the matrix is symmetric)
    let mut m = [0.0; 6];
    for p in points {
        let d = p - c;
        for (m, v) in m.iter_mut().zip([
            d.x * d.x,
            d.x * d.y,
            d.x * d.z,
            d.y * d.y,
            d.y * d.z,
            d.z * d.z,
        ]) {
            *m += v;
        }
    }
    let [xx, xy, xz, yy, yz, zz] = m.map(|v| v / n as f64);
    let cov = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    Some(Scatter {
        centroid: c,
        ..scatter_eigen(cov)
    })
}

/// The eigen-decomposition of a scatter (covariance) matrix, as [`scatter`] gives it (closed
/// form where the eigenvalues are separated); `centroid` is left at zero.
pub fn scatter_eigen(cov: Matrix3<f64>) -> Scatter {
    let c = Vector3::zeros();
    closed_form_eigen(c, cov).unwrap_or_else(|| sorted_eigen(c, cov))
}

/// The eigen-decomposition of a scatter matrix without iterations: eigenvalues from
/// [`sym3_eigenvalues`], the largest and smallest axes as the cross product of two rows of
/// `cov - lambda I` (the rows span the plane orthogonal to a simple eigenvalue's axis; the pair
/// with the longest product is the best conditioned), the middle axis orthogonal to both.
/// `None` when an eigenvalue is not separated from the others by a millionth of the spread
/// (two equal eigenvalues leave their axes undetermined): [`sorted_eigen`] decides those. The
/// local map fits one such matrix per correspondence (5 points), where nalgebra's iterative
/// solver cost 3 % of a whole run.
fn closed_form_eigen(centroid: Vector3<f64>, cov: Matrix3<f64>) -> Option<Scatter> {
    const MIN_GAP: f64 = 1e-6;
    let [l1, l2, l3] = sym3_eigenvalues(&cov);
    let spread = l1 - l3;
    if spread.is_nan()
        || spread <= 0.0
        || l1 - l2 <= MIN_GAP * spread
        || l2 - l3 <= MIN_GAP * spread
    {
        return None;
    }
    let axis = |l: f64, gap2: f64| -> Option<Vector3<f64>> {
        let a = cov - Matrix3::from_diagonal_element(l);
        let (r0, r1, r2) = (
            a.row(0).transpose(),
            a.row(1).transpose(),
            a.row(2).transpose(),
        );
        let best = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)]
            .into_iter()
            .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
        // |r_i x r_j| is at most the product of the other two gaps: far below it, rounding
        // dominates the direction.
        (best.norm_squared() > 1e-12 * gap2).then(|| best.normalize())
    };
    let first = axis(l1, ((l1 - l2) * (l1 - l3)).powi(2))?;
    let last = axis(l3, ((l1 - l3) * (l2 - l3)).powi(2))?;
    let middle = last.cross(&first).try_normalize(1e-12)?;
    Some(Scatter {
        centroid,
        lambda: [l1.max(0.0), l2.max(0.0), l3.max(0.0)],
        axes: [first, middle, last],
    })
}

/// The scatter (covariance) matrix `E[p p^T] - E[p] E[p]^T` of `n` points from the sums of
/// their coordinates and of their products, `[x, y, z, xx, xy, xz, yy, yz, zz]`: the form every
/// moment-sum structure (channel windows, voxel cells, radius neighbourhoods) ends in.
pub fn scatter_of_sums(n: f64, sums: [f64; 9]) -> Matrix3<f64> {
    // one division, not nine: this runs for every point of every sweep
    let inv_n = 1.0 / n;
    let [x, y, z, xx, xy, xz, yy, yz, zz] = sums.map(|v| v * inv_n);
    let (sxy, sxz, syz) = (xy - x * y, xz - x * z, yz - y * z);
    Matrix3::new(
        xx - x * x,
        sxy,
        sxz,
        sxy,
        yy - y * y,
        syz,
        sxz,
        syz,
        zz - z * z,
    )
}

/// Eigenvalues of a symmetric positive semi-definite 3x3 matrix (a scatter matrix), descending.
///
/// The largest root of the characteristic polynomial `l^3 - a l^2 + b l - c` by Newton's method
/// from the Laguerre-Samuelson bound `(a + 2 sqrt(a^2 - 3b)) / 3` (the mean of the roots plus
/// `sqrt(2)` times their spread: an upper bound, exact for a straight run and off by only the
/// second order for a nearly straight one; from the right of the largest root of a cubic with
/// real roots Newton converges monotonically), then the other two from the remaining
/// quadratic. No trigonometry: this runs once or more per point of every sweep, and from that
/// start Newton needs two or three steps. Accurate to about 1e-9 of the largest eigenvalue
/// (the determinant of a nearly straight run limits the two small ones), far below the
/// straightness thresholds.
pub fn sym3_eigenvalues(m: &Matrix3<f64>) -> [f64; 3] {
    let a = m.trace();
    let b = m[(0, 0)] * m[(1, 1)] + m[(0, 0)] * m[(2, 2)] + m[(1, 1)] * m[(2, 2)]
        - m[(0, 1)] * m[(1, 0)]
        - m[(0, 2)] * m[(2, 0)]
        - m[(1, 2)] * m[(2, 1)];
    let c = m.determinant();
    if a <= 0.0 {
        return [a.max(0.0), 0.0, 0.0];
    }
    let mut l = ((a + 2.0 * (a * a - 3.0 * b).max(0.0).sqrt()) / 3.0).min(a);
    for _ in 0..64 {
        let p = ((l - a) * l + b) * l - c;
        let dp = (3.0 * l - 2.0 * a) * l + b;
        if dp <= 0.0 {
            break;
        }
        let step = p / dp;
        l -= step;
        // after a step of `d` the error is about `d^2 / (l1 - l2)`: far below 1e-11 a
        if step.abs() <= 1e-11 * a {
            break;
        }
    }
    let rest = a - l;
    let prod = if l > 0.0 { c / l } else { 0.0 };
    let disc = (rest * rest - 4.0 * prod).max(0.0).sqrt();
    let l2 = 0.5 * (rest + disc);
    [l, l2, rest - l2]
}

fn sorted_eigen(centroid: Vector3<f64>, cov: Matrix3<f64>) -> Scatter {
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda = order.map(|i| eig.eigenvalues[i].max(0.0));
    let axes = order.map(|i| eig.eigenvectors.column(i).into_owned());
    Scatter {
        centroid,
        lambda,
        axes,
    }
}

/// `x.floor() as i64` for every input (NaN gives 0, out-of-range values saturate, as `as`
/// does), without the libm call that baseline x86-64 (no SSE4.1 rounding instruction) makes
/// for `floor`: voxel keys are computed for every point of every sweep.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `x.ceil() as i64` for every input, like [`floor_i64`].
#[inline]
pub fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// Integer voxel key of a point for leaf size `leaf_m` (> 0).
pub fn voxel_key(p: &Vector3<f64>, leaf_m: f64) -> [i64; 3] {
    [
        floor_i64(p.x / leaf_m),
        floor_i64(p.y / leaf_m),
        floor_i64(p.z / leaf_m),
    ]
}

/// Voxel downsampling that keeps one *real* point per voxel: the one closest to the voxel's
/// centroid (so its time, intensity and sensor id stay meaningful). Output is ordered by voxel
/// key, hence independent of input permutations within a voxel's tie-breaking (ties go to the
/// earlier input index). `leaf_m <= 0` returns the input unchanged.
///
/// The points are grouped by sorting one `u64` per point, the voxel key packed above the input
/// index ([`VoxelOrder`]), so each voxel's members come out together and in input order: the centroid sums add
/// in the same order as a pass over the input would. Keys that do not pack (a cloud spanning
/// more than 2^64 / n voxels) go through a hash map instead, with the same result.
pub fn voxel_downsample<T: Clone + Sync>(
    items: &[T],
    leaf_m: f64,
    pos: impl Fn(&T) -> Vector3<f64> + Sync,
) -> Vec<T> {
    if !downsamples(leaf_m) {
        return items.to_vec();
    }
    let keys: Vec<[i64; 3]> = if items.len() >= PARALLEL_MIN_POINTS {
        items
            .par_iter()
            .map(|it| voxel_key(&pos(it), leaf_m))
            .collect()
    } else {
        items.iter().map(|it| voxel_key(&pos(it), leaf_m)).collect()
    };
    voxel_downsample_keyed(items, &keys, pos)
}

/// [`voxel_downsample`] thins at this leaf size; a non-positive (or NaN) one keeps every point.
pub fn downsamples(leaf_m: f64) -> bool {
    leaf_m > 0.0
}

/// [`voxel_downsample`] of `items` with their voxel keys (`voxel_key` of each item's position
/// at the leaf size, one per item).
fn voxel_downsample_keyed<T: Clone + Sync>(
    items: &[T],
    keys: &[[i64; 3]],
    pos: impl Fn(&T) -> Vector3<f64> + Sync,
) -> Vec<T> {
    let kept = match VoxelOrder::new(keys) {
        Some(order) => closest_to_centroid_sorted(items, &order, &pos),
        None => closest_to_centroid_hashed(items, keys, &pos),
    };
    let mut out = Vec::with_capacity(kept.len());
    out.extend(kept.into_iter().filter_map(|i| items.get(i).cloned()));
    out
}

/// Points ordered by voxel: one `u64` per point, `(voxel key - min key) << index_bits | index`,
/// sorted. The key's three fields are packed in `[i64; 3]` order, so the entries sort by key,
/// then by input index: a voxel's members are a run, in input order.
pub(crate) struct VoxelOrder {
    entries: Vec<u64>,
    index_bits: u32,
}

impl VoxelOrder {
    /// `None` when key offsets and index together need more than 64 bits.
    pub(crate) fn new(keys: &[[i64; 3]]) -> Option<VoxelOrder> {
        let index_bits = (u64::BITS - (keys.len() as u64).leading_zeros()).max(1);
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for k in keys {
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
        }
        // bits per axis for the span of keys (0 for an axis with one value)
        let mut bits = [0u32; 3];
        for a in 0..3 {
            let span = u64::try_from(hi[a].checked_sub(lo[a])?).ok()?;
            bits[a] = u64::BITS - span.leading_zeros();
        }
        if bits.iter().sum::<u32>() + index_bits > u64::BITS {
            return None;
        }
        let pack = |(i, k): (usize, &[i64; 3])| {
            // fits: each offset is below 2^bits[a] and the index below 2^index_bits
            let off = |a: usize| (k[a] - lo[a]) as u64;
            let key = (((off(0) << bits[1]) | off(1)) << bits[2]) | off(2);
            (key << index_bits) | i as u64
        };
        let mut entries: Vec<u64> = if keys.len() >= PARALLEL_MIN_POINTS {
            keys.par_iter().enumerate().map(pack).collect()
        } else {
            keys.iter().enumerate().map(pack).collect()
        };
        // The entries are distinct, so any sort gives the one order: a radix sort does a few
        // linear passes over the bytes where a comparison sort does ~log2(n). Small inputs
        // take radsort (sequential, the fastest there), larger ones (keyframe clouds, the
        // local map, the written map) rdst, whose passes stay in cache and use the rayon pool
        // (`cargo bench --bench voxel`, docs/benchmarks.md, seventeenth session).
        if entries.len() >= RADSORT_MAX_LEN {
            rdst::RadixSort::radix_sort_unstable(&mut entries);
        } else {
            radsort::sort(&mut entries);
        }
        Some(VoxelOrder {
            entries,
            index_bits,
        })
    }

    fn same_voxel(&self) -> impl Fn(&u64, &u64) -> bool + Sync + '_ {
        move |a, b| a >> self.index_bits == b >> self.index_bits
    }

    /// The voxels in key order: runs of entries.
    pub(crate) fn cells(&self) -> impl Iterator<Item = &[u64]> {
        self.entries.chunk_by(self.same_voxel())
    }

    /// [`Self::cells`] for rayon (`collect` into a `Vec` keeps key order).
    pub(crate) fn par_cells(&self) -> impl ParallelIterator<Item = &[u64]> + '_ {
        self.entries.par_chunk_by(self.same_voxel())
    }

    /// The input index of an entry.
    pub(crate) fn index(&self, entry: u64) -> usize {
        (entry & ((1u64 << self.index_bits) - 1)) as usize
    }

    pub(crate) fn len(&self) -> usize {
        self.entries.len()
    }

    /// The input index of each voxel's first point, ascending ([`first_per_voxel`]): marked,
    /// then read off in input order (no second sort).
    fn first_of_each(&self) -> Vec<usize> {
        let mut is_first = vec![false; self.entries.len()];
        let mut cells = 0;
        for c in self.cells() {
            if let Some(f) = c.first().and_then(|e| is_first.get_mut(self.index(*e))) {
                *f = true;
                cells += 1;
            }
        }
        let mut first = Vec::with_capacity(cells);
        first.extend(
            is_first
                .iter()
                .enumerate()
                .filter_map(|(i, &f)| f.then_some(i)),
        );
        first
    }
}

/// The input index of each voxel's first point, ascending: what a pass in input order keeping
/// each point whose voxel it has not seen keeps ([`VoxelOrder`], or that pass through a hash
/// set for keys that do not pack).
pub(crate) fn first_per_voxel(keys: &[[i64; 3]]) -> Vec<usize> {
    match VoxelOrder::new(keys) {
        Some(order) => order.first_of_each(),
        None => {
            let mut seen = rustc_hash::FxHashSet::default();
            (0..keys.len())
                .filter(|&i| keys.get(i).is_some_and(|k| seen.insert(*k)))
                .collect()
        }
    }
}

/// Per voxel (a run of equal keys in `sorted`, members in input order) the index of the member
/// closest to the voxel's mean, ties to the earlier; in key order.
fn closest_to_centroid_sorted<T: Sync>(
    items: &[T],
    order: &VoxelOrder,
    pos: &(impl Fn(&T) -> Vector3<f64> + Sync),
) -> Vec<usize> {
    let closest = |cell: &[u64]| -> Option<usize> {
        let at = |v: &u64| items.get(order.index(*v)).map(pos);
        let mut sum = Vector3::zeros();
        for p in cell.iter().filter_map(at) {
            sum += p;
        }
        let mean = sum / cell.len().max(1) as f64;
        let mut best = (f64::INFINITY, None);
        for v in cell {
            if let Some(p) = at(v) {
                let d = (p - mean).norm_squared();
                if d < best.0 {
                    best = (d, Some(order.index(*v)));
                }
            }
        }
        best.1
    };
    if order.len() >= PARALLEL_MIN_POINTS {
        // each voxel on its own, collected in key order
        order.par_cells().filter_map(closest).collect()
    } else {
        order.cells().filter_map(closest).collect()
    }
}

/// The same as [`closest_to_centroid_sorted`] through a hash map of voxel cells (two passes in
/// input order: the sums, then the member closest to the mean), for keys that do not pack.
fn closest_to_centroid_hashed<T>(
    items: &[T],
    keys: &[[i64; 3]],
    pos: &impl Fn(&T) -> Vector3<f64>,
) -> Vec<usize> {
    struct Cell {
        sum: Vector3<f64>,
        n: usize,
        best: (f64, usize),
    }
    let mut cells: FxHashMap<[i64; 3], Cell> =
        FxHashMap::with_capacity_and_hasher(items.len() / 4, rustc_hash::FxBuildHasher);
    for (it, key) in items.iter().zip(keys) {
        let c = cells.entry(*key).or_insert(Cell {
            sum: Vector3::zeros(),
            n: 0,
            best: (f64::INFINITY, usize::MAX),
        });
        c.sum += pos(it);
        c.n += 1;
    }
    for (i, (it, key)) in items.iter().zip(keys).enumerate() {
        if let Some(c) = cells.get_mut(key) {
            let d = (pos(it) - c.sum / c.n.max(1) as f64).norm_squared();
            if d < c.best.0 {
                c.best = (d, i);
            }
        }
    }
    let mut kept: Vec<([i64; 3], usize)> = cells.into_iter().map(|(k, c)| (k, c.best.1)).collect();
    kept.sort_unstable_by_key(|(key, _)| *key);
    kept.into_iter().map(|(_, i)| i).collect()
}

/// Uniform numbers in [-0.5, 0.5) from an xorshift generator (reproducible test fixtures).
#[cfg(test)]
pub(crate) fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_ceil_match_std_everywhere() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1e-300,
            2.5e15 + 0.5,
            -2.5e15 - 0.5,
            9.2e18,
            -9.2e18,
            1e19,
            -1e19,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            (1u64 << 63) as f64,
            -((1u64 << 63) as f64),
        ];
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..10_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            xs.push(((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2000.0);
        }
        for x in xs {
            assert_eq!(floor_i64(x), x.floor() as i64, "floor {x}");
            assert_eq!(ceil_i64(x), x.ceil() as i64, "ceil {x}");
        }
    }

    #[test]
    fn knn_returns_nearest_first() {
        let pts: Vec<[f64; 3]> = (0..100).map(|i| [i as f64, 0.0, 0.0]).collect();
        let idx = KnnIndex::new(&pts);
        let mut out = Vec::new();
        idx.nearest_within(&[10.2, 0.0, 0.0], 3, f64::INFINITY, &mut out);
        let got: Vec<usize> = out.iter().map(|n| n.index).collect();
        assert_eq!(got, vec![10, 11, 9]);
        assert!((out[0].dist2 - 0.04).abs() < 1e-12);
    }

    #[test]
    fn scatter_of_a_line_has_one_large_eigenvalue() {
        let s = scatter((0..10).map(|i| Vector3::new(i as f64, 2.0 * i as f64, 0.0))).unwrap();
        assert!(s.lambda[0] > 1.0 && s.lambda[1] < 1e-12);
        let d = s.axes[0];
        assert!((d.y / d.x - 2.0).abs() < 1e-9);
    }

    #[test]
    fn voxel_downsample_keeps_one_point_per_voxel_sorted() {
        let pts: Vec<Vector3<f64>> = (0..1000)
            .map(|i| {
                Vector3::new(
                    (i % 10) as f64 * 0.1,
                    (i / 10 % 10) as f64 * 0.1,
                    (i / 100) as f64 * 0.1,
                )
            })
            .collect();
        let down = voxel_downsample(&pts, 0.5, |p| *p);
        assert_eq!(down.len(), 8);
        let again = voxel_downsample(&pts.iter().rev().cloned().collect::<Vec<_>>(), 0.5, |p| *p);
        assert_eq!(down.len(), again.len());
    }

    /// The sorted grouping picks exactly the points the hash-map grouping picks, in the same
    /// order, for clouds that pack (dense, negative coordinates, one voxel, one axis flat) and
    /// for one that does not (a far outlier makes the keys span more than 64 bits with the index).
    #[test]
    fn sorted_and_hashed_voxel_grouping_agree() {
        let mut u = uniform(0x5eed);
        // above PARALLEL_MIN_POINTS: the parallel keys, sort and selection
        let mut cloud: Vec<Vector3<f64>> = (0..60_000)
            .map(|_| Vector3::new(40.0 * u(), 30.0 * u(), 3.0 * u()))
            .collect();
        // exact duplicates and ties
        cloud.extend_from_within(0..500);
        let flat: Vec<Vector3<f64>> = (0..300)
            .map(|i| Vector3::new(0.01 * i as f64, -2.0, 0.0))
            .collect();
        let one = vec![Vector3::new(0.1, 0.1, 0.1); 7];
        let mut far = cloud.clone();
        far.push(Vector3::new(1e15, -1e15, 5e14));
        for (name, pts, leaf, packs) in [
            ("dense", &cloud, 0.4, true),
            ("fine", &cloud, 0.05, true),
            ("flat", &flat, 0.2, true),
            ("one voxel", &one, 0.5, true),
            ("far outlier", &far, 0.4, false),
        ] {
            let keys: Vec<[i64; 3]> = pts.iter().map(|p| voxel_key(p, leaf)).collect();
            let order = VoxelOrder::new(&keys);
            assert_eq!(order.is_some(), packs, "{name}");
            let hashed = closest_to_centroid_hashed(pts, &keys, &|p: &Vector3<f64>| *p);
            if let Some(order) = order {
                let by_sort = closest_to_centroid_sorted(pts, &order, &|p: &Vector3<f64>| *p);
                assert_eq!(by_sort, hashed, "{name}");
            }
            // first come, first kept, in input order (either path)
            let mut seen = std::collections::HashSet::new();
            let first: Vec<usize> = (0..keys.len()).filter(|&i| seen.insert(keys[i])).collect();
            assert_eq!(first_per_voxel(&keys), first, "{name}");
            let down = voxel_downsample(pts, leaf, |p| *p);
            assert_eq!(down.len(), hashed.len(), "{name}");
            let mut cells: Vec<[i64; 3]> = keys.clone();
            cells.sort_unstable();
            cells.dedup();
            assert_eq!(
                down.len(),
                cells.len(),
                "{name}: one point per occupied voxel"
            );
        }
    }

    /// nalgebra's eigenvalues of `m`, descending (the reference).
    fn reference_eigenvalues(m: &Matrix3<f64>) -> Vec<f64> {
        let mut want: Vec<f64> = nalgebra::SymmetricEigen::new(*m)
            .eigenvalues
            .iter()
            .copied()
            .collect();
        want.sort_by(|a, b| b.total_cmp(a));
        want
    }

    /// The closed-form axes agree with nalgebra's (up to sign) on scatter matrices of every
    /// shape, and the eigenvalues stay those of `sym3_eigenvalues`.
    #[test]
    fn closed_form_axes_match_nalgebra() {
        let mut unit = uniform(0x9e37_79b9_7f4a_7c15);
        let mut checked = 0;
        for k in 0..3000 {
            let scale = [1.0, 1e-1, 1e-2][k % 3];
            let v =
                Matrix3::from_fn(|i, j| unit() * if j == 0 { 1.0 } else { scale * (i + 1) as f64 });
            let cov = v * v.transpose();
            let Some(got) = closed_form_eigen(Vector3::zeros(), cov) else {
                continue;
            };
            checked += 1;
            let want = sorted_eigen(Vector3::zeros(), cov);
            for i in 0..3 {
                assert!((got.lambda[i] - want.lambda[i]).abs() < 1e-8 * want.lambda[0]);
                // the axis error is about the eigenvalue error over the gap to the others
                let gap = (0..3)
                    .filter(|&j| j != i)
                    .map(|j| (want.lambda[i] - want.lambda[j]).abs())
                    .fold(f64::INFINITY, f64::min);
                let tol = 1e-9 + 1e-7 * want.lambda[0] / gap;
                let cos = got.axes[i].dot(&want.axes[i]).abs();
                assert!(
                    1.0 - cos < tol,
                    "k {k} axis {i}: cos {cos}, tol {tol}, {cov:?}"
                );
            }
        }
        assert!(checked > 2900, "only {checked} matrices had a closed form");
        // repeated eigenvalues: no closed form, scatter() falls back to nalgebra
        assert!(closed_form_eigen(Vector3::zeros(), Matrix3::identity()).is_none());
        let disc = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1e-4));
        assert!(closed_form_eigen(Vector3::zeros(), disc).is_none());
        let pts = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ];
        let s = scatter(pts.iter().map(|p| Vector3::new(p[0], p[1], p[2]))).unwrap();
        assert!((s.axes[2].z.abs() - 1.0).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn closed_form_eigenvalues_match_nalgebra() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 0.01);
        let want = reference_eigenvalues(&m);
        let got = sym3_eigenvalues(&m);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-12, "{got:?} vs {want:?}");
        }
        // scatter matrices of every shape (line, plane, blob, near-degenerate), PSD
        let mut unit = uniform(0x2545_f491_4f6c_dd1d);
        for k in 0..2000 {
            let scale = [1.0, 1e-2, 1e-4][k % 3];
            let v =
                Matrix3::from_fn(|i, j| unit() * if j == 0 { 1.0 } else { scale * (i + 1) as f64 });
            let m = v * v.transpose();
            let want = reference_eigenvalues(&m);
            let got = sym3_eigenvalues(&m);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-8 * want[0], "{m:?}: {got:?} vs {want:?}");
            }
        }
        // a straight run: one eigenvalue, two (near) zeros
        let line = Vector3::new(1.0, 2.0, 3.0);
        let e = sym3_eigenvalues(&(line * line.transpose()));
        assert!(
            (e[0] - 14.0).abs() < 1e-9 && e[1].abs() < 1e-6 && e[2].abs() < 1e-6,
            "{e:?}"
        );
    }
}
