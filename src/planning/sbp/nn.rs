//! Nearest-neighbour queries of the planners' trees, behind one small trait.
//!
//! Why it is shaped this way: every planner asks the same three questions (the nearest
//! state, the `k` nearest, all within `r`), as OMPL's `NearestNeighbors<T>` does, so they
//! go through [`NearestNeighbors`] and the planners are generic over it. [`KdTree`] (the
//! `kiddo` crate's mutable kd-tree, the default) answers them for real; [`Linear`] is the
//! brute-force scan that tests it. Items are `u32` indices into the planner's own flat state
//! array; results are `(squared distance, index)` pairs sorted by distance and then by
//! index, so two implementations that agree on the set return identical vectors, and
//! results never depend on a kd-tree's internal order. The output vectors are the caller's,
//! reused across queries. Removal is by rebuilding (`clear` then `add`), which is how OMPL's
//! RRT* prunes its tree as well.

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

#[inline]
fn sort_results(out: &mut [(f64, u32)]) {
    out.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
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
        out.clear();
        if k == 0 {
            return;
        }
        out.extend(
            self.points
                .iter()
                .zip(&self.indices)
                .map(|(p, &i)| (dist2(p, q), i)),
        );
        sort_results(out);
        out.truncate(k);
    }

    fn nearest_r(&self, q: &[f64; D], r: f64, out: &mut Vec<(f64, u32)>) {
        out.clear();
        let r2 = r * r;
        out.extend(
            self.points
                .iter()
                .zip(&self.indices)
                .map(|(p, &i)| (dist2(p, q), i))
                .filter(|&(d, _)| d <= r2),
        );
        sort_results(out);
    }
}

/// The `kiddo` crate's mutable kd-tree (buckets of 32), plus a small linear overflow list
/// for the points kiddo refuses (a full bucket whose points all share one coordinate on the
/// split axis cannot be split), so that `add` never fails.
pub struct KdTree<const D: usize> {
    tree: MutableKdTree<f64, D>,
    overflow: Linear<D>,
    len: usize,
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
            overflow: Linear::new(),
            len: 0,
        }
    }
}

impl<const D: usize> NearestNeighbors<D> for KdTree<D> {
    fn clear(&mut self) {
        self.tree = MutableKdTree::default();
        self.overflow.clear();
        self.len = 0;
    }

    fn len(&self) -> usize {
        self.len
    }

    fn add(&mut self, p: &[f64; D], index: u32) {
        if self.tree.add(p, index).is_err() {
            self.overflow.add(p, index);
        }
        self.len += 1;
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
        out.clear();
        let Some(k) = NonZeroUsize::new(k) else {
            return;
        };
        if self.tree.size() > 0 {
            let found = self
                .tree
                .query(q)
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .execute();
            out.extend(found.iter().map(|r| (r.distance, r.item)));
        }
        if !self.overflow.is_empty() {
            let mut extra = Vec::new();
            self.overflow.nearest_k(q, k.get(), &mut extra);
            out.extend(extra);
        }
        sort_results(out);
        out.truncate(k.get());
    }

    fn nearest_r(&self, q: &[f64; D], r: f64, out: &mut Vec<(f64, u32)>) {
        out.clear();
        if self.tree.size() > 0 {
            let found = self
                .tree
                .query(q)
                .within::<SquaredEuclidean<f64>>(r * r)
                .execute();
            out.extend(found.iter().map(|r| (r.distance, r.item)));
        }
        if !self.overflow.is_empty() {
            let mut extra = Vec::new();
            self.overflow.nearest_r(q, r, &mut extra);
            out.extend(extra);
        }
        sort_results(out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn check_agree<const D: usize>(seed: u64, n: usize) {
        let mut rng = Rng::derive(seed, "nn-test", &[D as u64]);
        let mut kd = KdTree::<D>::new();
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
    fn kd_tree_agrees_with_the_linear_scan_on_random_points() {
        check_agree::<2>(1, 2000);
        check_agree::<3>(2, 1000);
        check_agree::<4>(3, 500);
    }

    #[test]
    fn duplicate_points_never_fail() {
        // Many identical points (an unsplittable bucket for kiddo) and ties on one axis.
        let mut kd = KdTree::<2>::new();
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
