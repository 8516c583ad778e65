//! An exact k-nearest-neighbour kd-tree for the small `k` of scan-to-map matching (five
//! neighbours within a bound, a few thousand queries per iteration, a new tree per keyframe)
//! and of the loop-closure registrations (GICP's nearest point, its covariances' 20 nearest).
//!
//! Why not a crate's tree (kiddo served until the twenty-eighth session): the queries here
//! ask for a few neighbours within a distance bound, so the best `k` are kept sorted in the
//! caller's reused vector, the bound prunes from the first leaf on, and nothing is allocated
//! per query; the points sit in leaf order in three coordinate arrays the leaf loop reads
//! contiguously. `cargo bench --bench scan_to_map -- 5k` measures it against kiddo's
//! `ImmutableKdTree` on the same queries (docs/benchmarks.md).
//!
//! Layout: an implicit balanced tree over the points' permutation. Node `i` covers a range
//! `lo..hi` of the permuted points; an inner node splits it at `mid = lo + (hi - lo) / 2` on
//! the axis of the range's widest extent (left `lo..mid`, right `mid..hi`, children `2i + 1`
//! and `2i + 2`), so a node's range follows from its parent's and only the split axis and value
//! are stored. A range of at most [`LEAF_SIZE`] points is a leaf.
//!
//! Determinism: the build is a pure function of the input slice (selection by coordinate, ties
//! by input index), and a query returns the `k` smallest `(distance², index)` pairs, so equal
//! distances are broken by the input index, never by the traversal.

use super::Neighbour;

/// Points per leaf at most: the leaf loop is cheap, descending is not.
const LEAF_SIZE: usize = 16;

/// The split of an inner node: the axis (0, 1, 2) and the coordinate at the split point.
#[derive(Clone, Copy, Debug, Default)]
struct Split {
    axis: u8,
    value: f64,
}

/// The tree: points in leaf order (structure of arrays), their input indices, the splits.
#[derive(Clone, Debug, Default)]
pub struct KdTree {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    index: Vec<u32>,
    splits: Vec<Split>,
}

impl KdTree {
    /// Builds the tree over `points` (finite coordinates; at most `u32::MAX` points, more are
    /// not indexed).
    pub fn new(points: &[[f64; 3]]) -> KdTree {
        let n = points.len().min(u32::MAX as usize);
        let mut items: Vec<Item> = points
            .iter()
            .take(n)
            .zip(0u32..)
            .map(|(&p, index)| Item { p, index })
            .collect();
        let mut splits = vec![Split::default(); node_count(n)];
        build(&mut items, 0, &mut splits);
        KdTree {
            x: items.iter().map(|t| t.p[0]).collect(),
            y: items.iter().map(|t| t.p[1]).collect(),
            z: items.iter().map(|t| t.p[2]).collect(),
            index: items.iter().map(|t| t.index).collect(),
            splits,
        }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Up to `k` nearest points within `max_dist2` (squared, inclusive), ordered by
    /// (distance, index), into `out` (cleared first; kept sorted during the search, so a
    /// reused `out` allocates nothing).
    pub fn nearest_within(&self, q: &[f64; 3], k: usize, max_dist2: f64, out: &mut Vec<Neighbour>) {
        out.clear();
        if k == 0 || self.is_empty() || max_dist2.is_nan() {
            return;
        }
        let mut best = Best {
            found: out,
            k,
            bound: max_dist2,
        };
        self.search(q, 0, 0, self.len(), &mut best);
    }

    /// The nearest point (the smallest index among equally near ones), if any.
    pub fn nearest(&self, q: &[f64; 3]) -> Option<Neighbour> {
        let mut one = Nearest(None);
        self.search(q, 0, 0, self.len(), &mut one);
        one.0
    }

    fn search<C: Collector>(&self, q: &[f64; 3], node: usize, lo: usize, hi: usize, best: &mut C) {
        if hi - lo <= LEAF_SIZE {
            self.scan_leaf(q, lo, hi, best);
            return;
        }
        let Some(split) = self.splits.get(node) else {
            return;
        };
        let mid = lo + (hi - lo) / 2;
        let d = q[usize::from(split.axis).min(2)] - split.value;
        let (near, far) = if d < 0.0 {
            ((2 * node + 1, lo, mid), (2 * node + 2, mid, hi))
        } else {
            ((2 * node + 2, mid, hi), (2 * node + 1, lo, mid))
        };
        self.search(q, near.0, near.1, near.2, best);
        // `<=`, not `<`: a point on the far side exactly at the bound may still win its tie
        // by index
        if d * d <= best.bound() {
            self.search(q, far.0, far.1, far.2, best);
        }
    }

    fn scan_leaf<C: Collector>(&self, q: &[f64; 3], lo: usize, hi: usize, best: &mut C) {
        let (Some(x), Some(y), Some(z), Some(index)) = (
            self.x.get(lo..hi),
            self.y.get(lo..hi),
            self.z.get(lo..hi),
            self.index.get(lo..hi),
        ) else {
            return;
        };
        // the bound changes only when a point is taken
        let mut bound = best.bound();
        for (((&x, &y), &z), &i) in x.iter().zip(y).zip(z).zip(index) {
            let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
            let d2 = dx * dx + dy * dy + dz * dz;
            if d2 <= bound {
                best.offer(d2, i);
                bound = best.bound();
            }
        }
    }
}

/// What a search keeps of the points it meets.
trait Collector {
    /// The largest distance a point may have and still enter.
    fn bound(&self) -> f64;
    /// Takes point `index` at `dist2` if it is among the best (`dist2 <= bound()` already
    /// holds; an equal distance enters only with a smaller index).
    fn offer(&mut self, dist2: f64, index: u32);
}

/// The nearest point so far.
struct Nearest(Option<Neighbour>);

impl Collector for Nearest {
    fn bound(&self) -> f64 {
        self.0.map_or(f64::INFINITY, |n| n.dist2)
    }

    fn offer(&mut self, dist2: f64, index: u32) {
        let index = index as usize;
        if self.0.is_none_or(|n| (dist2, index) < (n.dist2, n.index)) {
            self.0 = Some(Neighbour { index, dist2 });
        }
    }
}

/// The best `k` so far, sorted by (distance, index).
struct Best<'a> {
    found: &'a mut Vec<Neighbour>,
    k: usize,
    /// The `k`-th distance once `k` are found, the caller's bound before (kept by `offer`: the
    /// search reads it at every node and leaf point).
    bound: f64,
}

impl Collector for Best<'_> {
    fn bound(&self) -> f64 {
        self.bound
    }

    fn offer(&mut self, dist2: f64, index: u32) {
        let new = Neighbour {
            index: index as usize,
            dist2,
        };
        let after = |n: &Neighbour| (n.dist2, n.index) > (new.dist2, new.index);
        // the new pair goes in at the end (the last one dropped when full), then moves down
        // past the pairs after it: an insertion sort step, no `memmove` for a handful
        if self.found.len() < self.k {
            self.found.push(new);
        } else {
            match self.found.last_mut() {
                Some(last) if after(last) => *last = new,
                _ => return,
            }
        }
        let mut at = self.found.len() - 1;
        while at > 0 && self.found.get(at - 1).is_some_and(after) {
            self.found.swap(at - 1, at);
            at -= 1;
        }
        if let Some(last) = self.found.get(self.k - 1) {
            self.bound = last.dist2;
        }
    }
}

/// Slots for the splits of a tree over `n` points: every node index an inner node can get.
fn node_count(n: usize) -> usize {
    // a node of `m > LEAF_SIZE` points has children of at most `ceil(m / 2)`
    let mut levels = 0u32;
    let mut m = n;
    while m > LEAF_SIZE {
        m = m.div_ceil(2);
        levels += 1;
    }
    (1usize << levels) - 1
}

/// A point and its input index, as the build moves them.
#[derive(Clone, Copy)]
struct Item {
    p: [f64; 3],
    index: u32,
}

/// The bounding box of `items`.
fn bounds(items: &[Item]) -> Bounds {
    let mut b = Bounds {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };
    for t in items {
        for axis in 0..3 {
            b.lo[axis] = b.lo[axis].min(t.p[axis]);
            b.hi[axis] = b.hi[axis].max(t.p[axis]);
        }
    }
    b
}

struct Bounds {
    lo: [f64; 3],
    hi: [f64; 3],
}

/// Splits `items` (a node's range) at the median of its widest axis and recurses. (The axis
/// from the parent's box cut at the split instead of each node's own bounding box builds a
/// quarter faster and queries half again slower: `benches/scan_to_map.rs`.)
fn build(items: &mut [Item], node: usize, splits: &mut [Split]) {
    if items.len() <= LEAF_SIZE {
        return;
    }
    let Bounds { lo, hi } = bounds(items);
    let extent = |a: usize| hi[a] - lo[a];
    let axis = if extent(0) >= extent(1) && extent(0) >= extent(2) {
        0
    } else if extent(1) >= extent(2) {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    // one comparator per axis, so the coordinate is read at a fixed offset
    fn by<const A: usize>(a: &Item, b: &Item) -> std::cmp::Ordering {
        a.p[A].total_cmp(&b.p[A]).then(a.index.cmp(&b.index))
    }
    match axis {
        0 => items.select_nth_unstable_by(mid, by::<0>),
        1 => items.select_nth_unstable_by(mid, by::<1>),
        _ => items.select_nth_unstable_by(mid, by::<2>),
    };
    let value = items.get(mid).map_or(0.0, |t| t.p[axis]);
    if let Some(s) = splits.get_mut(node) {
        *s = Split {
            axis: axis as u8,
            value,
        };
    }
    let (left, right) = items.split_at_mut(mid);
    build(left, 2 * node + 1, splits);
    build(right, 2 * node + 2, splits);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic scatter of points with many exact duplicates and equal distances.
    fn cloud(n: usize) -> Vec<[f64; 3]> {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 1000) as f64 / 100.0
        };
        (0..n)
            .map(|_| [next(), next(), (next() * 0.3).floor()])
            .collect()
    }

    fn brute(pts: &[[f64; 3]], q: &[f64; 3], k: usize, max_dist2: f64) -> Vec<Neighbour> {
        let mut all: Vec<Neighbour> = pts
            .iter()
            .enumerate()
            .map(|(index, p)| Neighbour {
                index,
                dist2: (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2),
            })
            .filter(|n| n.dist2 <= max_dist2)
            .collect();
        all.sort_by(|a, b| a.dist2.total_cmp(&b.dist2).then(a.index.cmp(&b.index)));
        all.truncate(k);
        all
    }

    #[test]
    fn equals_brute_force_with_ties_by_index() {
        for n in [0, 1, 7, 8, 9, 100, 2_000] {
            let pts = cloud(n);
            let tree = KdTree::new(&pts);
            assert_eq!(tree.len(), n);
            let mut out = Vec::new();
            for (j, q) in cloud(200).iter().enumerate() {
                let k = 1 + j % 25;
                for max_dist2 in [f64::INFINITY, 4.0, 0.25, 0.0] {
                    tree.nearest_within(q, k, max_dist2, &mut out);
                    assert_eq!(out, brute(&pts, q, k, max_dist2), "n {n} q {q:?} k {k}");
                }
                assert_eq!(
                    tree.nearest(q),
                    brute(&pts, q, 1, f64::INFINITY).first().copied()
                );
            }
        }
    }

    #[test]
    fn non_finite_points_and_queries_do_not_panic() {
        let mut pts = cloud(300);
        for i in (0..300).step_by(7) {
            pts[i] = [f64::NAN, f64::INFINITY, 1.0];
        }
        let tree = KdTree::new(&pts);
        let mut out = Vec::new();
        for q in cloud(50) {
            tree.nearest_within(&q, 5, f64::INFINITY, &mut out);
            assert!(out.iter().all(|n| n.dist2.is_finite()), "{out:?}");
        }
        tree.nearest_within(&[f64::NAN, 0.0, 0.0], 5, f64::INFINITY, &mut out);
        assert!(out.is_empty());
        assert_eq!(tree.nearest(&[f64::NAN, 0.0, 0.0]), None);
    }

    #[test]
    fn large_k_finds_all_and_nan_bounds_find_nothing() {
        let pts = cloud(100);
        let tree = KdTree::new(&pts);
        let mut out = Vec::new();
        tree.nearest_within(&[5.0, 5.0, 1.0], 1000, f64::INFINITY, &mut out);
        assert_eq!(out, brute(&pts, &[5.0, 5.0, 1.0], 1000, f64::INFINITY));
        assert_eq!(out.len(), 100);
        tree.nearest_within(&[5.0, 5.0, 1.0], 5, f64::NAN, &mut out);
        assert!(out.is_empty());
        tree.nearest_within(&[5.0, 5.0, 1.0], 0, 1.0, &mut out);
        assert!(out.is_empty());
    }
}
