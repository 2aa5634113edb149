//! Nearest-neighbour queries of the planners' trees, behind one small trait.
//!
//! Why it is shaped this way: every planner asks the same three questions (the nearest
//! state, the `k` nearest, all within `r`), as OMPL's `NearestNeighbors<T>` does (plus two
//! unordered forms of the `k` nearest, for callers that order them themselves), so they
//! go through [`NearestNeighbors`] and the planners are generic over it. [`KdTree`] (the
//! `kiddo` crate's mutable kd-tree, the default) answers them for real; [`Linear`] is the
//! brute-force scan that tests it. (An incremental one-point-per-node kd-tree written for lp
//! was measured against kiddo on the Table 11 planners and was slower overall: 4.1 s against
//! 2.9 s of CPU for BIT* at a 50k-check budget, 0.99 s against 0.92 s for all 100 planners at
//! 10k; kiddo stayed.) Items are `u32` indices into the planner's own flat state
//! array; results are `(squared distance, index)` pairs sorted by distance and then by
//! index (the unordered forms: the same set in any order), so two implementations that
//! agree on the set return identical vectors, and results never depend on a kd-tree's
//! internal order. The output vectors are the caller's,
//! reused across queries. Removal is by rebuilding (`clear` then `add`), which is how OMPL's
//! RRT* prunes its tree as well.

use std::cell::Cell;
use std::num::NonZeroUsize;

use kiddo::{MutableKdTree, SquaredEuclidean};

/// Nearest-neighbour queries over points in R^D, each tagged with a `u32` index.
pub trait NearestNeighbors<const D: usize> {
    fn clear(&mut self);
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn add(&mut self, p: &[f64; D], index: u32);
    /// The nearest point as `(index, squared distance)`; `None` when empty.
    fn nearest(&self, q: &[f64; D]) -> Option<(u32, f64)>;
    /// The `k` nearest points (all of them when fewer), sorted by `(squared distance, index)`.
    fn nearest_k(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>);
    /// Every point within distance `r` (inclusive), sorted by `(squared distance, index)`.
    fn nearest_r(&self, q: &[f64; D], r: f64, out: &mut Vec<(f64, u32)>);
    /// The same set as [`NearestNeighbors::nearest_k`] (the `k` smallest
    /// `(squared distance, index)`), in no particular order: for callers that order
    /// it themselves (RRT* orders by cost), saving the sort.
    fn nearest_k_set(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) {
        self.nearest_k(q, k, out);
    }
    /// The points of [`NearestNeighbors::nearest_k_set`] within distance `r` (inclusive),
    /// in no order: for callers that drop the farther ones (RRT* never tries a neighbour
    /// beyond its range). A ball holds the points nearest its centre, so the `k` nearest of
    /// the ball are the `k` nearest overall when it holds more than `k`, and the ball lies
    /// inside the `k` nearest otherwise; either way a ball query plus a selection is exact.
    fn nearest_k_within(&self, q: &[f64; D], k: usize, r: f64, out: &mut Vec<(f64, u32)>) {
        self.nearest_k_set(q, k, out);
        let r2 = r * r;
        out.retain(|&(d, _)| d <= r2);
    }
}

#[inline]
fn dist2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for i in 0..D {
        let d = a[i] - b[i];
        s += d * d;
    }
    s
}

/// The order `(squared distance, index)` as one integer: for the non-negative
/// distances a query returns, the bits of an `f64` order as its value does, so an
/// integer sort gives exactly the order of `(total_cmp, then index)`, several
/// times faster (sorting was most of RRT*'s time with a large `rewire_factor`).
#[inline]
pub(crate) fn order_key(d: f64, i: u32) -> u128 {
    debug_assert!(d >= 0.0 || d.is_nan());
    ((d.to_bits() as u128) << 32) | i as u128
}

#[inline]
fn sort_results(out: &mut [(f64, u32)]) {
    out.sort_unstable_by_key(|&(d, i)| order_key(d, i));
}

/// Keeps the `k` smallest `(distance, index)` of `out`, in any order (none for `k = 0`).
#[inline]
fn select_k(k: usize, out: &mut Vec<(f64, u32)>) {
    if k == 0 {
        out.clear();
    } else if k < out.len() {
        out.select_nth_unstable_by_key(k - 1, |&(d, i)| order_key(d, i));
        out.truncate(k);
    }
}

/// Brute force over a flat array of points: the oracle for [`KdTree`].
#[derive(Debug, Clone, Default)]
pub struct Linear<const D: usize> {
    points: Vec<[f64; D]>,
    indices: Vec<u32>,
}

impl<const D: usize> Linear<D> {
    pub fn new() -> Self {
        Linear {
            points: Vec::new(),
            indices: Vec::new(),
        }
    }

    /// The points within squared distance `r2` (inclusive), appended to `out` unsorted.
    fn within(&self, q: &[f64; D], r2: f64, out: &mut Vec<(f64, u32)>) {
        out.extend(
            self.points
                .iter()
                .zip(&self.indices)
                .map(|(p, &i)| (dist2(p, q), i))
                .filter(|&(d, _)| d <= r2),
        );
    }

    /// Every point's `(squared distance to q, index)`, appended to `out`.
    fn distances(&self, q: &[f64; D], out: &mut Vec<(f64, u32)>) {
        out.extend(
            self.points
                .iter()
                .zip(&self.indices)
                .map(|(p, &i)| (dist2(p, q), i)),
        );
    }
}

impl<const D: usize> NearestNeighbors<D> for Linear<D> {
    fn clear(&mut self) {
        self.points.clear();
        self.indices.clear();
    }

    fn len(&self) -> usize {
        self.points.len()
    }

    fn add(&mut self, p: &[f64; D], index: u32) {
        self.points.push(*p);
        self.indices.push(index);
    }

    fn nearest(&self, q: &[f64; D]) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        for (p, &i) in self.points.iter().zip(&self.indices) {
            let d = dist2(p, q);
            match best {
                Some((bi, bd)) if d > bd || (d == bd && i >= bi) => {}
                _ => best = Some((i, d)),
            }
        }
        best
    }

    fn nearest_k(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) {
        self.nearest_k_set(q, k, out);
        sort_results(out);
    }

    fn nearest_k_set(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) {
        out.clear();
        if k == 0 {
            return;
        }
        self.distances(q, out);
        select_k(k, out);
    }

    fn nearest_r(&self, q: &[f64; D], r: f64, out: &mut Vec<(f64, u32)>) {
        out.clear();
        self.within(q, r * r, out);
        sort_results(out);
    }
}

/// The expected share of extra points in [`KdTree::nearest_k_set`]'s first radius query
/// (the count grows as the radius to the power D).
const RADIUS_SLACK: f64 = 1.5;

/// The `kiddo` crate's mutable kd-tree (buckets of 32), plus a flat copy of the points for
/// the queries that want a large share of them (`4 k >= len`, as RRT*'s neighbourhoods soon
/// do with a large rewire factor), and a small linear overflow list for the points kiddo refuses (a full
/// bucket whose points all share one coordinate on the split axis cannot be split), so that
/// `add` never fails.
pub struct KdTree<const D: usize> {
    tree: MutableKdTree<f64, D>,
    all: Linear<D>,
    overflow: Linear<D>,
    /// The squared radius the next `k`-nearest query tries first (0: none yet), from the
    /// last query's `k`-th distance (set by [`KdTree::nearest_k_set`] and
    /// `nearest_k_within`, which also reads it to choose its path). Only a hint: every
    /// query is exact whatever it holds.
    radius2: Cell<f64>,
}

impl<const D: usize> Default for KdTree<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize> KdTree<D> {
    pub fn new() -> Self {
        KdTree {
            tree: MutableKdTree::default(),
            all: Linear::new(),
            overflow: Linear::new(),
            radius2: Cell::new(0.0),
        }
    }

    /// Every point within squared distance `r2` (inclusive), unsorted, appended to `out`.
    fn within(&self, q: &[f64; D], r2: f64, out: &mut Vec<(f64, u32)>) {
        if self.tree.size() > 0 {
            self.tree
                .query(q)
                .within::<SquaredEuclidean<f64>>(r2)
                .unsorted()
                .visit(|r| out.push((r.distance, r.item)));
        }
        self.overflow.within(q, r2, out);
    }

    /// The `k` nearest (`k < len`), unsorted, as a radius query plus a selection: the
    /// radius is the last query's `k`-th distance with some slack (planners ask about
    /// nearby states in turn, at a slowly changing density), doubled until it holds
    /// `k` points. Exact: all points within the radius include the `k` nearest. This
    /// replaces a bounded heap over the candidates, which was most of RRT*'s time with
    /// its large neighbourhoods (`k = k_rrt log n`, hundreds).
    fn radius_k(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) -> bool {
        let mut r2 = self.radius2.get();
        if !(r2 > 0.0 && r2.is_finite()) {
            return false;
        }
        loop {
            out.clear();
            self.within(q, r2, out);
            if out.len() >= k {
                break;
            }
            r2 *= 4.0;
            if !r2.is_finite() {
                return false;
            }
        }
        select_k(k, out);
        self.remember_radius(out);
        true
    }

    /// The next `k`-nearest query's first radius: this one's `k`-th distance, with slack.
    fn remember_radius(&self, nearest: &[(f64, u32)]) {
        if nearest.is_empty() {
            return; // nothing learnt (k = 0 or no points): keep the last hint
        }
        let kth = nearest.iter().fold(0.0_f64, |m, &(d, _)| m.max(d));
        self.radius2.set(kth * RADIUS_SLACK.powf(2.0 / D as f64));
    }

    /// The `k` nearest of the tree plus the overflow's, unsorted (up to 2k items).
    fn tree_k(&self, q: &[f64; D], k: NonZeroUsize, out: &mut Vec<(f64, u32)>) {
        if self.tree.size() > 0 {
            let found = self
                .tree
                .query(q)
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .unsorted()
                .execute();
            out.extend(found.iter().map(|r| (r.distance, r.item)));
        }
        if !self.overflow.is_empty() {
            let mut extra = Vec::new();
            self.overflow.nearest_k_set(q, k.get(), &mut extra);
            out.extend(extra);
        }
    }
}

impl<const D: usize> NearestNeighbors<D> for KdTree<D> {
    fn clear(&mut self) {
        self.tree = MutableKdTree::default();
        self.all.clear();
        self.overflow.clear();
        self.radius2.set(0.0);
    }

    fn len(&self) -> usize {
        self.all.len()
    }

    fn add(&mut self, p: &[f64; D], index: u32) {
        if self.tree.add(p, index).is_err() {
            self.overflow.add(p, index);
        }
        self.all.add(p, index);
    }

    fn nearest(&self, q: &[f64; D]) -> Option<(u32, f64)> {
        let mut best = if self.tree.size() > 0 {
            let r = self
                .tree
                .query(q)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            Some((r.item, r.distance))
        } else {
            None
        };
        if let Some((i, d)) = self.overflow.nearest(q) {
            match best {
                Some((bi, bd)) if d > bd || (d == bd && i >= bi) => {}
                _ => best = Some((i, d)),
            }
        }
        best
    }

    fn nearest_k(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) {
        self.nearest_k_set(q, k, out);
        sort_results(out);
    }

    fn nearest_k_set(&self, q: &[f64; D], k: usize, out: &mut Vec<(f64, u32)>) {
        out.clear();
        let Some(k) = NonZeroUsize::new(k) else {
            return;
        };
        // Large neighbourhoods: one pass over the flat copy and a selection beat the tree.
        if k.get().saturating_mul(4) >= self.all.len() {
            self.all.nearest_k_set(q, k.get(), out);
            return;
        }
        if self.radius_k(q, k.get(), out) {
            return;
        }
        self.tree_k(q, k, out);
        select_k(k.get(), out);
        self.remember_radius(out);
    }

    fn nearest_r(&self, q: &[f64; D], r: f64, out: &mut Vec<(f64, u32)>) {
        out.clear();
        self.within(q, r * r, out);
        sort_results(out);
    }

    fn nearest_k_within(&self, q: &[f64; D], k: usize, r: f64, out: &mut Vec<(f64, u32)>) {
        let r2 = r * r;
        // Whether the ball is likely smaller than the k nearest's (from the last query's
        // k-th distance): then it is cut first and the selection has less to do.
        let last = self.radius2.get();
        let small_ball = last > 0.0 && r2 < last;
        if k.saturating_mul(4) >= self.all.len() {
            // The flat copy, as `nearest_k_set` reads it for large neighbourhoods.
            out.clear();
            self.all.distances(q, out);
            if small_ball {
                out.retain(|&(d, _)| d <= r2);
                select_k(k, out);
                if out.len() == k {
                    self.remember_radius(out);
                }
            } else {
                select_k(k, out);
                self.remember_radius(out);
                out.retain(|&(d, _)| d <= r2);
            }
            return;
        }
        if !small_ball {
            self.nearest_k_set(q, k, out);
            out.retain(|&(d, _)| d <= r2);
            return;
        }
        out.clear();
        self.within(q, r2, out);
        if out.len() > k {
            select_k(k, out);
            // The k nearest lie inside the ball now: the next query starts from them.
            self.remember_radius(out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn check_agree<const D: usize, T: NearestNeighbors<D> + Default>(seed: u64, n: usize) {
        let mut rng = Rng::derive(seed, "nn-test", &[D as u64]);
        let mut kd = T::default();
        let mut lin = Linear::<D>::new();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for i in 0..n {
            let mut p = [0.0; D];
            for v in p.iter_mut() {
                *v = rng.range(0.0, 2000.0);
            }
            kd.add(&p, i as u32);
            lin.add(&p, i as u32);
            if i % 37 == 0 {
                let mut q = [0.0; D];
                for v in q.iter_mut() {
                    *v = rng.range(-100.0, 2100.0);
                }
                assert_eq!(kd.nearest(&q), lin.nearest(&q));
                for k in [1, 5, 40, n + 3] {
                    kd.nearest_k(&q, k, &mut a);
                    lin.nearest_k(&q, k, &mut b);
                    assert_eq!(a, b, "k = {k}");
                }
                for r in [0.0, 50.0, 300.0, 5000.0] {
                    kd.nearest_r(&q, r, &mut a);
                    lin.nearest_r(&q, r, &mut b);
                    assert_eq!(a, b, "r = {r}");
                }
            }
        }
        assert_eq!(kd.len(), n);
    }

    #[test]
    fn kd_trees_agree_with_the_linear_scan_on_random_points() {
        check_agree::<2, KdTree<2>>(1, 3000);
        check_agree::<3, KdTree<3>>(2, 1000);
        check_agree::<7, KdTree<7>>(3, 500);
    }

    /// Grows a kd-tree and a linear scan on the same `n` random points of `[0, 2000]^2` (from
    /// the stream `(seed, name)`), and every `every` points calls `check` with both and a
    /// random query point.
    fn grow_and_query(
        (seed, name): (u64, &str),
        n: u32,
        every: u32,
        mut check: impl FnMut(u32, &KdTree<2>, &Linear<2>, [f64; 2]),
    ) {
        let mut rng = Rng::derive(seed, name, &[]);
        let (mut kd, mut lin) = (KdTree::<2>::new(), Linear::<2>::new());
        for i in 0..n {
            let p = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
            kd.add(&p, i);
            lin.add(&p, i);
            if i % every == 0 {
                let q = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
                check(i, &kd, &lin, q);
            }
        }
    }

    #[test]
    fn selection_keeps_the_k_smallest_with_ties_broken_by_index() {
        // Against a full sort by (distance, index), with many exact ties (distances from a
        // few values) in random order, and every k from 0 to past the length.
        let mut rng = Rng::derive(12, "select-k", &[]);
        for trial in 0..300 {
            let n = 1 + (trial % 70);
            let values = 1 + trial % 5;
            let mut items: Vec<(f64, u32)> = (0..n as u32)
                .map(|i| ((rng.below(values as u64) as f64) * 2.5, i * 7 % 101))
                .collect();
            for i in (1..items.len()).rev() {
                items.swap(i, rng.below(i as u64 + 1) as usize);
            }
            let mut sorted = items.clone();
            sort_results(&mut sorted);
            for k in 0..=n + 1 {
                let mut got = items.clone();
                select_k(k, &mut got);
                sort_results(&mut got);
                assert_eq!(got, sorted[..k.min(n)], "trial {trial}, k = {k}");
            }
        }
    }

    #[test]
    fn unordered_sets_are_the_ordered_results() {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        grow_and_query((8, "nn-set"), 2000, 50, |_, kd, lin, q| {
            for k in [1, 7, 60, 600] {
                lin.nearest_k(&q, k, &mut a);
                for nn in [kd as &dyn NearestNeighbors<2>, lin] {
                    nn.nearest_k_set(&q, k, &mut b);
                    sort_results(&mut b);
                    assert_eq!(a, b, "k = {k}");
                }
            }
        });
    }

    #[test]
    fn the_k_nearest_within_a_ball_are_the_k_nearest_cut_to_it() {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        grow_and_query((10, "nn-within"), 3000, 23, |i, kd, lin, q| {
            // Balls inside and outside the k-th distance, in turns (the kd-tree picks its
            // path from the last query's k-th distance), and both of its paths (a quarter
            // of the points or more: the flat copy).
            for k in [1, 9, 60, 250, 900] {
                for r in [0.0, 25.0, 120.0, 400.0, 3000.0] {
                    lin.nearest_k(&q, k, &mut a);
                    a.retain(|&(d, _)| d <= r * r);
                    for nn in [kd as &dyn NearestNeighbors<2>, lin] {
                        nn.nearest_k_within(&q, k, r, &mut b);
                        sort_results(&mut b);
                        assert_eq!(a, b, "point {i}, k = {k}, r = {r}");
                    }
                }
            }
        });
    }

    #[test]
    fn chains_and_mixed_points_stay_exact() {
        // Points along a line (RRT-Connect's connect steps) make a degenerate insertion order.
        let mut kd = KdTree::<2>::new();
        let mut lin = Linear::<2>::new();
        let mut rng = Rng::derive(9, "nn-chain", &[]);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for i in 0..3000u32 {
            let t = i as f64;
            let p = if i % 3 == 0 {
                [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)]
            } else {
                [t * 0.5, 1000.0 + t * 0.25]
            };
            kd.add(&p, i);
            lin.add(&p, i);
            if i % 97 == 0 {
                let q = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
                assert_eq!(kd.nearest(&q), lin.nearest(&q));
                kd.nearest_k(&q, 17, &mut a);
                lin.nearest_k(&q, 17, &mut b);
                assert_eq!(a, b);
                kd.nearest_r(&q, 120.0, &mut a);
                lin.nearest_r(&q, 120.0, &mut b);
                assert_eq!(a, b);
            }
        }
    }

    #[test]
    fn duplicate_points_never_fail() {
        duplicates::<KdTree<2>>();
        duplicates::<Linear<2>>();
    }

    fn duplicates<T: NearestNeighbors<2> + Default>() {
        // Many identical points (an unsplittable bucket for kiddo) and ties on one axis.
        let mut kd = T::default();
        let mut lin = Linear::<2>::new();
        for i in 0..200u32 {
            let p = [5.0, if i % 2 == 0 { 1.0 } else { i as f64 + 0.5 }];
            kd.add(&p, i);
            lin.add(&p, i);
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        kd.nearest_r(&[5.0, 1.0], 0.0, &mut a);
        lin.nearest_r(&[5.0, 1.0], 0.0, &mut b);
        assert_eq!(a, b);
        assert_eq!(a.len(), 100);
        kd.nearest_k(&[5.0, 50.2], 7, &mut a);
        lin.nearest_k(&[5.0, 50.2], 7, &mut b);
        assert_eq!(a, b);
        assert_eq!(kd.nearest(&[5.0, 50.2]), lin.nearest(&[5.0, 50.2]));
        kd.clear();
        assert!(kd.is_empty());
        assert_eq!(kd.nearest(&[0.0, 0.0]), None);
    }
}
