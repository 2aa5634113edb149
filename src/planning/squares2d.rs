//! Axis-aligned square obstacles in the plane: exact signed distance and its gradient.
//!
//! Case study A (paper section 5.2) places 21 squares of side 0.1 in the unit square, and
//! CHOMP's obstacle weight (eq. 22) needs delta(x), "the distance from the state to the
//! nearest obstacle boundary, negative inside". Squares overlap freely, so the usual
//! `min` over per-square signed distances is exact outside the union but wrong inside an
//! overlap (it measures to the boundary of one square, part of which lies inside another).
//! Instead the boundary of the union is computed once, as axis-aligned segments (each square
//! edge minus the open interiors of the other squares), and
//!
//!   delta(p) = s(p) * min_k dist(p, segment_k),   s(p) = -1 if p is in the open interior of
//!   some square, +1 otherwise,
//!   grad delta(p) = s(p) (p - q) / |p - q|,        q = the nearest boundary point,
//!
//! which is exact on both sides (on the boundary itself, where delta is not differentiable,
//! the gradient is the segment's outward normal). The sign comes from an explicit containment
//! test rather than from the nearest segment's normal, which is ambiguous at corners.
//!
//! CHOMP only needs delta where it is at most a cap (epsilon = 0.05: w_obs vanishes beyond),
//! and evaluates it ~10^8 times per case study, so [`Squares::near`] uses a uniform grid over
//! the union's bounding box padded by the cap: each cell keeps the segments that can be
//! nearest for some point of the cell (segment-to-cell distance <= the smallest
//! farthest-corner distance over all segments, and, for cells touching no square, <= cap)
//! and the squares that overlap it. A query is one cell lookup and a few segment distances;
//! it returns exactly what the brute-force [`Squares::signed_distance_grad`] returns whenever
//! delta <= cap, and `None` exactly when delta > cap.
//!
//! The unit square's boundary is not an obstacle: the paper lists only the 21 squares as
//! obstacles and calls CHOMP "unconstrained"; with squares centred in [0.1, 0.9]^2 the free
//! border strip keeps every environment solvable without it.

use crate::planning::chomp::DistanceField;

/// Why a set of squares cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SquaresError {
    #[error("square side must be positive and finite, got {0}")]
    Side(f64),
    #[error("square centre {index} is not finite: ({x}, {y})")]
    Centre { index: usize, x: f64, y: f64 },
    #[error("distance cap must be non-negative and finite, got {0}")]
    Cap(f64),
}

/// The union of axis-aligned squares of one side length, with its boundary segments and an
/// acceleration grid for distances up to `cap`.
#[derive(Debug, Clone)]
pub struct Squares {
    centres: Vec<[f64; 2]>,
    side: f64,
    /// Each square as `[x0, y0, x1, y1]`; containment compares against these exact bounds,
    /// so a point on an edge is never "inside" its own square by rounding.
    boxes: Vec<[f64; 4]>,
    /// Boundary segments of the union as degenerate boxes `[x0, y0, x1, y1]` (one extent 0).
    segs: Vec<[f64; 4]>,
    /// Outward unit normal of each segment (used only exactly on the boundary).
    normals: Vec<[f64; 2]>,
    cap: f64,
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    /// CSR lists per cell (row-major, `iy * nx + ix`): candidate segments and squares.
    seg_start: Vec<u32>,
    seg_idx: Vec<u32>,
    sq_start: Vec<u32>,
    sq_idx: Vec<u32>,
}

/// Squared distance from `p` to the axis-aligned box `b = [x0, y0, x1, y1]`, and the nearest point.
#[inline]
fn box_dist2(b: &[f64; 4], p: [f64; 2]) -> (f64, [f64; 2]) {
    let qx = p[0].clamp(b[0], b[2]);
    let qy = p[1].clamp(b[1], b[3]);
    let dx = p[0] - qx;
    let dy = p[1] - qy;
    (dx * dx + dy * dy, [qx, qy])
}

/// Distance between two closed axis-aligned boxes `[x0, y0, x1, y1]`.
fn box_box_dist(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let dx = (a[0] - b[2]).max(b[0] - a[2]).max(0.0);
    let dy = (a[1] - b[3]).max(b[1] - a[3]).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// Removes the open interval (u, v) from a list of closed intervals.
fn subtract(intervals: &mut Vec<(f64, f64)>, u: f64, v: f64) {
    let mut out = Vec::with_capacity(intervals.len() + 1);
    for &(l, r) in intervals.iter() {
        if v <= l || u >= r {
            out.push((l, r));
            continue;
        }
        if l < u {
            out.push((l, u));
        }
        if v < r {
            out.push((v, r));
        }
    }
    *intervals = out;
}

impl Squares {
    /// Squares of side `side` centred at `centres`; `near` is exact up to distance `cap`.
    pub fn new(centres: &[[f64; 2]], side: f64, cap: f64) -> Result<Squares, SquaresError> {
        if !(side.is_finite() && side > 0.0) {
            return Err(SquaresError::Side(side));
        }
        if !(cap.is_finite() && cap >= 0.0) {
            return Err(SquaresError::Cap(cap));
        }
        for (index, c) in centres.iter().enumerate() {
            if !(c[0].is_finite() && c[1].is_finite()) {
                return Err(SquaresError::Centre {
                    index,
                    x: c[0],
                    y: c[1],
                });
            }
        }
        let half = 0.5 * side;
        let boxes: Vec<[f64; 4]> = centres
            .iter()
            .map(|c| [c[0] - half, c[1] - half, c[0] + half, c[1] + half])
            .collect();
        let mut segs = Vec::new();
        let mut normals = Vec::new();
        for (s, b) in boxes.iter().enumerate() {
            // (horizontal?, fixed coordinate, lo, hi, outward normal)
            let edges = [
                (true, b[1], b[0], b[2], [0.0, -1.0]),
                (true, b[3], b[0], b[2], [0.0, 1.0]),
                (false, b[0], b[1], b[3], [-1.0, 0.0]),
                (false, b[2], b[1], b[3], [1.0, 0.0]),
            ];
            for (horizontal, c, lo, hi, n) in edges {
                let mut iv = vec![(lo, hi)];
                for (t, o) in boxes.iter().enumerate() {
                    if t == s {
                        continue;
                    }
                    // The other square's open interior covers the edge line iff the fixed
                    // coordinate lies strictly inside its extent across the edge.
                    let (across_lo, across_hi, along_lo, along_hi) = if horizontal {
                        (o[1], o[3], o[0], o[2])
                    } else {
                        (o[0], o[2], o[1], o[3])
                    };
                    if across_lo < c && c < across_hi {
                        subtract(&mut iv, along_lo, along_hi);
                    }
                }
                for (l, r) in iv {
                    if r > l {
                        segs.push(if horizontal {
                            [l, c, r, c]
                        } else {
                            [c, l, c, r]
                        });
                        normals.push(n);
                    }
                }
            }
        }
        let mut sq = Squares {
            centres: centres.to_vec(),
            side,
            boxes: boxes.clone(),
            segs,
            normals,
            cap,
            origin: [0.0, 0.0],
            cell: 1.0,
            nx: 0,
            ny: 0,
            seg_start: vec![0],
            seg_idx: Vec::new(),
            sq_start: vec![0],
            sq_idx: Vec::new(),
        };
        sq.build_grid(&boxes);
        Ok(sq)
    }

    fn build_grid(&mut self, boxes: &[[f64; 4]]) {
        if boxes.is_empty() {
            return;
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for b in boxes {
            lo = [lo[0].min(b[0]), lo[1].min(b[1])];
            hi = [hi[0].max(b[2]), hi[1].max(b[3])];
        }
        // A margin slightly above the cap: outside the padded box, delta > cap for sure.
        let margin = self.cap * (1.0 + 1e-9) + 1e-12;
        self.origin = [lo[0] - margin, lo[1] - margin];
        let extent = [hi[0] - lo[0] + 2.0 * margin, hi[1] - lo[1] + 2.0 * margin];
        // Cells of half a side (measured: the best trade of build time against query time
        // at the paper's sizes), but never more than 64 per axis.
        self.cell = (0.5 * self.side).max(extent[0].max(extent[1]) / 64.0);
        self.nx = ((extent[0] / self.cell).ceil() as usize).max(1);
        self.ny = ((extent[1] / self.cell).ceil() as usize).max(1);
        let mut seg_start = Vec::with_capacity(self.nx * self.ny + 1);
        let mut sq_start = Vec::with_capacity(self.nx * self.ny + 1);
        seg_start.push(0u32);
        sq_start.push(0u32);
        let mut seg_idx = Vec::new();
        let mut sq_idx = Vec::new();
        let mut mind = vec![0.0; self.segs.len()];
        let diag = self.cell * std::f64::consts::SQRT_2 * (1.0 + 1e-12);
        for iy in 0..self.ny {
            for ix in 0..self.nx {
                let x0 = self.origin[0] + ix as f64 * self.cell;
                let y0 = self.origin[1] + iy as f64 * self.cell;
                let cb = [x0, y0, x0 + self.cell, y0 + self.cell];
                let corners = [
                    [cb[0], cb[1]],
                    [cb[2], cb[1]],
                    [cb[0], cb[3]],
                    [cb[2], cb[3]],
                ];
                let mut touches_square = false;
                for (k, b) in boxes.iter().enumerate() {
                    if b[0] <= cb[2] && cb[0] <= b[2] && b[1] <= cb[3] && cb[1] <= b[3] {
                        sq_idx.push(k as u32);
                        touches_square = true;
                    }
                }
                // Upper bound on dist(p, boundary) over the cell: distance to a segment is
                // convex in p, so its maximum over the cell is at a corner. Only segments
                // within a cell diagonal of the nearest one can attain the minimum.
                let mut nearest = f64::INFINITY;
                for (k, s) in self.segs.iter().enumerate() {
                    mind[k] = box_box_dist(&cb, s);
                    nearest = nearest.min(mind[k]);
                }
                let reach = nearest + diag;
                let mut upper = f64::INFINITY;
                for (k, s) in self.segs.iter().enumerate() {
                    if mind[k] > reach {
                        continue;
                    }
                    let far = corners
                        .iter()
                        .map(|&c| box_dist2(s, c).0)
                        .fold(0.0, f64::max)
                        .sqrt();
                    upper = upper.min(far);
                }
                let limit = if touches_square {
                    upper
                } else {
                    upper.min(margin)
                };
                for (k, &m) in mind.iter().enumerate() {
                    if m <= limit {
                        seg_idx.push(k as u32);
                    }
                }
                seg_start.push(seg_idx.len() as u32);
                sq_start.push(sq_idx.len() as u32);
            }
        }
        self.seg_start = seg_start;
        self.seg_idx = seg_idx;
        self.sq_start = sq_start;
        self.sq_idx = sq_idx;
    }

    pub fn centres(&self) -> &[[f64; 2]] {
        &self.centres
    }

    pub fn side(&self) -> f64 {
        self.side
    }

    /// The distance up to which [`Squares::near`] is exact.
    pub fn cap(&self) -> f64 {
        self.cap
    }

    /// The boundary of the union as segments `[x0, y0, x1, y1]` (for plots and tests).
    pub fn boundary_segments(&self) -> &[[f64; 4]] {
        &self.segs
    }

    #[inline]
    fn square_contains(&self, k: usize, p: [f64; 2]) -> bool {
        let b = &self.boxes[k];
        b[0] < p[0] && p[0] < b[2] && b[1] < p[1] && p[1] < b[3]
    }

    /// Whether `p` lies in the open interior of some square.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (0..self.centres.len()).any(|k| self.square_contains(k, p))
    }

    /// delta(p) from the nearest of `candidates`, given whether p is inside.
    #[inline]
    fn finish(
        &self,
        p: [f64; 2],
        best: usize,
        d2: f64,
        q: [f64; 2],
        inside: bool,
    ) -> (f64, [f64; 2]) {
        let d = d2.sqrt();
        let s = if inside { -1.0 } else { 1.0 };
        if d > 0.0 {
            (s * d, [s * (p[0] - q[0]) / d, s * (p[1] - q[1]) / d])
        } else {
            (0.0, self.normals[best])
        }
    }

    /// Exact signed distance to the union (brute force over all boundary segments);
    /// `+inf` when there are no squares.
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        self.signed_distance_grad(p).0
    }

    /// Exact signed distance and its gradient (brute force; the reference for `near`).
    /// With no squares: `(+inf, [0, 0])`.
    pub fn signed_distance_grad(&self, p: [f64; 2]) -> (f64, [f64; 2]) {
        let mut best = usize::MAX;
        let mut bd2 = f64::INFINITY;
        let mut bq = p;
        for (k, s) in self.segs.iter().enumerate() {
            let (d2, q) = box_dist2(s, p);
            if d2 < bd2 {
                bd2 = d2;
                best = k;
                bq = q;
            }
        }
        if best == usize::MAX {
            return (f64::INFINITY, [0.0, 0.0]);
        }
        self.finish(p, best, bd2, bq, self.contains(p))
    }

    /// `Some((delta, grad delta))` exactly when delta(p) <= cap (grid-accelerated, same values
    /// as [`Squares::signed_distance_grad`]); `None` when delta(p) > cap or p is not finite.
    #[inline]
    pub fn near(&self, p: [f64; 2]) -> Option<(f64, [f64; 2])> {
        let fx = (p[0] - self.origin[0]) / self.cell;
        let fy = (p[1] - self.origin[1]) / self.cell;
        // Written so that NaN fails the test.
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64) {
            return None;
        }
        let c = (fy as usize) * self.nx + fx as usize;
        let segs = &self.seg_idx[self.seg_start[c] as usize..self.seg_start[c + 1] as usize];
        if segs.is_empty() {
            return None;
        }
        let mut best = 0usize;
        let mut bd2 = f64::INFINITY;
        let mut bq = p;
        for &k in segs {
            let (d2, q) = box_dist2(&self.segs[k as usize], p);
            if d2 < bd2 {
                bd2 = d2;
                best = k as usize;
                bq = q;
            }
        }
        let inside = self.sq_idx[self.sq_start[c] as usize..self.sq_start[c + 1] as usize]
            .iter()
            .any(|&k| self.square_contains(k as usize, p));
        if !inside && bd2 > self.cap * self.cap {
            return None;
        }
        Some(self.finish(p, best, bd2, bq, inside))
    }

    /// Whether the closed segment a-b meets the open interior of some square
    /// (slab clipping; touching an edge or a corner is not a collision).
    pub fn segment_collides(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let d = [b[0] - a[0], b[1] - a[1]];
        'squares: for b in &self.boxes {
            let mut t0 = 0.0f64;
            let mut t1 = 1.0f64;
            for axis in 0..2 {
                let lo = b[axis];
                let hi = b[axis + 2];
                if d[axis] == 0.0 {
                    if !(lo < a[axis] && a[axis] < hi) {
                        continue 'squares;
                    }
                } else {
                    let ta = (lo - a[axis]) / d[axis];
                    let tb = (hi - a[axis]) / d[axis];
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
            }
            if t0 < t1 {
                return true;
            }
        }
        false
    }

    /// Whether the polyline through `points` stays out of every square's interior.
    pub fn polyline_collision_free(&self, points: &[[f64; 2]]) -> bool {
        if points.len() == 1 {
            return !self.contains(points[0]);
        }
        points
            .windows(2)
            .all(|w| !self.segment_collides(w[0], w[1]))
    }
}

impl DistanceField for Squares {
    /// Uses the grid when `cap` is within the grid's cap, the brute-force path otherwise.
    #[inline]
    fn within(&self, p: [f64; 2], cap: f64) -> Option<(f64, [f64; 2])> {
        let r = if cap <= self.cap {
            self.near(p)
        } else {
            Some(self.signed_distance_grad(p))
        };
        r.filter(|(d, _)| *d <= cap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn random_squares(rng: &mut Rng, n: usize, side: f64, cap: f64) -> Squares {
        let mut c: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.range(0.1, 0.9), rng.range(0.1, 0.9)])
            .collect();
        c.push([0.5, 0.5]);
        Squares::new(&c, side, cap).unwrap()
    }

    /// Independent reference: dense samples of every square's edges, keeping those not
    /// inside another square (the union's boundary, sampled).
    fn boundary_samples(sq: &Squares, per_edge: usize) -> Vec<[f64; 2]> {
        let h = 0.5 * sq.side();
        let mut out = Vec::new();
        for c in sq.centres() {
            let b = [c[0] - h, c[1] - h, c[0] + h, c[1] + h];
            for k in 0..=per_edge {
                let t = k as f64 / per_edge as f64;
                let x = b[0] + t * (b[2] - b[0]);
                let y = b[1] + t * (b[3] - b[1]);
                for q in [[x, b[1]], [x, b[3]], [b[0], y], [b[2], y]] {
                    if !sq.contains(q) {
                        out.push(q);
                    }
                }
            }
        }
        out
    }

    fn sampled_distance(sq: &Squares, samples: &[[f64; 2]], p: [f64; 2]) -> f64 {
        let best = samples
            .iter()
            .map(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2))
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        if sq.contains(p) {
            -best
        } else {
            best
        }
    }

    #[test]
    fn boundary_segments_lie_on_the_union_boundary() {
        let mut rng = Rng::derive(1, "squares-test", &[]);
        for _ in 0..5 {
            let sq = random_squares(&mut rng, 20, 0.1, 0.05);
            for s in sq.boundary_segments() {
                for k in 1..20 {
                    let t = k as f64 / 20.0;
                    let q = [s[0] + t * (s[2] - s[0]), s[1] + t * (s[3] - s[1])];
                    assert!(!sq.contains(q), "segment {s:?} has an inside point {q:?}");
                }
            }
        }
    }

    #[test]
    fn exact_distance_matches_dense_boundary_sampling() {
        let mut rng = Rng::derive(1, "squares-test", &[]);
        for _ in 0..4 {
            let sq = random_squares(&mut rng, 20, 0.1, 0.05);
            let samples = boundary_samples(&sq, 400);
            for _ in 0..300 {
                let p = [rng.range(-0.1, 1.1), rng.range(-0.1, 1.1)];
                let exact = sq.signed_distance(p);
                let sampled = sampled_distance(&sq, &samples, p);
                // Sampling overestimates |delta| by at most one spacing (2.5e-4): the nearest
                // boundary point may be a clipped end, up to a spacing from the last sample.
                assert!(
                    (exact - sampled).abs() <= 2.6e-4 && exact.abs() <= sampled.abs() + 1e-12,
                    "p = {p:?}: exact {exact}, sampled {sampled}"
                );
            }
        }
    }

    #[test]
    fn overlap_interior_is_deeper_than_either_square() {
        // Two squares overlapping by half: the point in the middle of the union is 0.05
        // from the union boundary, but only 0.025 from the boundary of either square.
        let sq = Squares::new(&[[0.5, 0.5], [0.55, 0.5]], 0.1, 0.05).unwrap();
        let d = sq.signed_distance([0.525, 0.5]);
        assert!((d + 0.05).abs() < 1e-12, "{d}");
        assert!((sq.signed_distance([0.7, 0.5]) - 0.1).abs() < 1e-12);
        assert!(sq.signed_distance([0.6, 0.5]).abs() < 1e-12);
    }

    #[test]
    fn grid_query_equals_brute_force_within_cap() {
        let mut rng = Rng::derive(2, "squares-test", &[]);
        let mut inside = 0;
        let mut within = 0;
        for env in 0..20 {
            let sq = random_squares(&mut rng, 20 + env, 0.1, 0.05);
            for _ in 0..5000 {
                let p = [rng.range(-0.2, 1.2), rng.range(-0.2, 1.2)];
                let (d, g) = sq.signed_distance_grad(p);
                match sq.near(p) {
                    Some((dn, gn)) => {
                        assert!(d <= 0.05, "near returned a value beyond the cap: {d}");
                        assert_eq!((d, g), (dn, gn), "p = {p:?}");
                        within += 1;
                        inside += (d < 0.0) as usize;
                    }
                    None => assert!(d > 0.05, "near missed p = {p:?} with delta {d}"),
                }
            }
        }
        assert!(inside > 1000 && within > inside + 1000, "{inside} {within}");
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = Rng::derive(3, "squares-test", &[]);
        let sq = random_squares(&mut rng, 20, 0.1, 0.05);
        let h = 1e-7;
        let mut checked = 0;
        for _ in 0..3000 {
            let p = [rng.range(0.0, 1.0), rng.range(0.0, 1.0)];
            let (_, g) = sq.signed_distance_grad(p);
            let fd = [
                (sq.signed_distance([p[0] + h, p[1]]) - sq.signed_distance([p[0] - h, p[1]]))
                    / (2.0 * h),
                (sq.signed_distance([p[0], p[1] + h]) - sq.signed_distance([p[0], p[1] - h]))
                    / (2.0 * h),
            ];
            // Skip points within 1e-5 of a kink (medial axis): there the one-sided
            // differences at two step sizes disagree.
            let fd2 = [
                (sq.signed_distance([p[0] + 1e-5, p[1]]) - sq.signed_distance([p[0] - 1e-5, p[1]]))
                    / 2e-5,
                (sq.signed_distance([p[0], p[1] + 1e-5]) - sq.signed_distance([p[0], p[1] - 1e-5]))
                    / 2e-5,
            ];
            if (fd[0] - fd2[0]).abs() + (fd[1] - fd2[1]).abs() > 1e-3 {
                continue;
            }
            checked += 1;
            assert!(
                (g[0] - fd[0]).abs() < 1e-6 && (g[1] - fd[1]).abs() < 1e-6,
                "p = {p:?}: {g:?} vs {fd:?}"
            );
            assert!(((g[0] * g[0] + g[1] * g[1]).sqrt() - 1.0).abs() < 1e-12);
        }
        assert!(checked > 2900, "only {checked} points checked");
    }

    #[test]
    fn segment_collision_matches_dense_sampling() {
        let mut rng = Rng::derive(4, "squares-test", &[]);
        let sq = random_squares(&mut rng, 20, 0.1, 0.05);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..1000 {
            let a = [rng.range(0.0, 1.0), rng.range(0.0, 1.0)];
            let len = rng.range(0.0, 0.2);
            let ang = rng.range(0.0, std::f64::consts::TAU);
            let b = [a[0] + len * ang.cos(), a[1] + len * ang.sin()];
            let sampled = (0..=4000).any(|k| {
                let t = k as f64 / 4000.0;
                sq.contains([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
            });
            let exact = sq.segment_collides(a, b);
            // Sampling can only miss a graze shorter than its spacing.
            if sampled {
                assert!(exact, "{a:?} {b:?}");
                hits += 1;
            } else if exact {
                // a graze: the segment's inside part must be shorter than the spacing
                let depth = (0..=200)
                    .map(|k| {
                        let t = k as f64 / 200.0;
                        sq.signed_distance([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(depth > -2e-4, "{a:?} {b:?} depth {depth}");
            } else {
                misses += 1;
            }
        }
        assert!(hits > 100 && misses > 100);
        assert!(!sq.segment_collides([-1.0, -1.0], [-0.5, -1.0]));
    }

    #[test]
    fn bad_input_is_an_error() {
        assert_eq!(
            Squares::new(&[[0.5, 0.5]], 0.0, 0.05).unwrap_err(),
            SquaresError::Side(0.0)
        );
        assert!(matches!(
            Squares::new(&[[0.5, f64::NAN]], 0.1, 0.05),
            Err(SquaresError::Centre { index: 0, .. })
        ));
        assert!(matches!(
            Squares::new(&[[0.5, 0.5]], 0.1, -1.0),
            Err(SquaresError::Cap(_))
        ));
        let empty = Squares::new(&[], 0.1, 0.05).unwrap();
        assert_eq!(empty.signed_distance([0.0, 0.0]), f64::INFINITY);
        assert!(empty.near([0.0, 0.0]).is_none());
    }
}
