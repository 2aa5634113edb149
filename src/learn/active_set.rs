//! A primal-dual active-set method for the hinge on the Env design (phi(x)), for the regime
//! where the first-order methods are slow: small lambda, where nearly every pair's score sits
//! on the hinge's kink at the optimum (the fit interpolates).
//!
//! The dual of eq. (16a) is the box QP `max sum a - (1 / 2 lambda) tr(a^T K a C)` over
//! `0 <= a_ij <= l_ij`, `K = Z Z^T` the Gram matrix of the environments and `C` the centring
//! over elements. Its optimality conditions split the pairs in three: *free* pairs
//! (`0 < a_ij < l_ij`, score `s_ij = -1`), pairs at the *lower* bound (`a_ij = 0`,
//! `s_ij <= -1`; every zero-loss pair is fixed there) and at the *upper* one (`a_ij = l_ij`,
//! `s_ij >= -1`). For a guessed split, the conditions are a linear system (the dual's
//! optimum on that face of the box). Hintermüller, Ito and Kunisch 2002's primal-dual active
//! set (a semismooth Newton method) solves it, moves every pair whose value breaks its set's
//! sign condition, and repeats until no pair moves; the method here is the safeguarded form
//! below.
//!
//! Why it is cheap here: when K is invertible (r = n, as when d > n), the scores of each
//! element can be anything, and the system is best written over the unknowns that are *not*
//! known, which at small lambda are few: the scores `s_X` of the fixed pairs `X_j` of each
//! element j and the per-environment dual means `abar` (the free pairs' scores are -1 and
//! their duals follow). With `M = K^-1`, stationarity `lambda M S = -(a - abar 1^T)` on the
//! fixed rows of column j reads
//!   `lambda (G_j s_Xj - h_j) = abar_Xj - a_Xj`,  `G_j = M[X_j, X_j]`,  `h_j = (M 1_Fj)[X_j]`,
//! and the centring `sum_j s_ij = 0` closes the system for `abar` through an `n x n` Schur
//! complement `T = sum_j E_j^T G_j^-1 E_j` (E_j scatters the rows X_j). The free duals are
//! then `a_F = abar - lambda (M S)_F`. One iteration costs the inverses of the `G_j` (of the
//! size of `X_j`, a small fraction of n at small lambda), one `n x n` factorisation and one
//! product `M S`: a few products with the design, against about 600 for one interior-point
//! iteration at case C's size, which factors blocks of the size of the free sets.
//!
//! Plain PDAS (take every split's face optimum) cycles on these problems (on case D's
//! level-1 problem at lambda = 0.1, after its first steps, its dual value swung between
//! -1.5e4 and -2.8e4 for 40 iterations; the optimum is 342), because the face optimum ignores the box on the free
//! pairs and K is ill-conditioned. So each iteration here is a projected Newton step
//! (Bertsekas 1982): the split is read off the current feasible duals (a pair at a bound
//! whose gradient pushes out of the box stays there), the face optimum is the target, and
//! the step goes along the projection arc `clip(a + t (target - a))`, `t = 1, 1/2, ...`,
//! to the first point whose dual value rises. The dual value therefore rises at every
//! step, and once the split is the optimum's, the full step lands on the optimum exactly.
//!
//! It is used in two places in the certified chain (`solvers::hinge_fast`): as a periodic
//! jump inside dual block ascent (`solvers::bcd_hinge`), where the split of the ascent's
//! iterate is usually right long before the ascent converges, and alone
//! ([`active_set_hinge`]) first for a warm-started fit and for a cold one on a singular
//! Gram matrix. (Until `train_level` version 27 it also went first from `a = 0` on an
//! invertible one, certifying case D's level-1 fits at lambda <= 0.01 in about 200
//! products; block ascent from zero with its jumps now does that in fewer, see
//! `solvers::active_set_then`.) Every point is certified by the same duality gap as the
//! other solvers and the best is kept; it gives up when a step would cost more than
//! [`ACTIVE_SET_MAX_STEP`] products (large lambda: most pairs at their upper bound, the
//! `G_j` grow to n), after [`ACTIVE_SET_MAX_ITERS`] steps, or when the arc finds no ascent.
//!
//! When few pairs are free the same face optimum is cheaper over the free pairs
//! ([`free_side`], through `K_FF` and an `r x r` system); it is chosen by cost,
//! and it is the only solve when K is singular (r < n), which then needs at most r free
//! rows per element. Case C's features are such a case (at level 1, 546 dimensions for 564
//! active environments) while its splits keep about 96% of the pairs free, so neither
//! solve applies there: on C the chain runs as before.

use rayon::prelude::*;

use super::design::EnvDesign;
use super::linalg::{
    axpy, cholesky_blocked, cholesky_solve, dot, gemm_nt, matvec, spd_inverse, transpose,
};
use super::solvers::{dual_certificate, products, Solution};

/// Iterations before [`active_set_hinge`] gives up.
const ACTIVE_SET_MAX_ITERS: usize = 40;

/// The most products one iteration may cost; a split that would cost more (large lambda,
/// where most pairs sit at their upper bound and the `G_j` grow to n) ends the method.
pub(crate) const ACTIVE_SET_MAX_STEP: f64 = 60.0;

/// The free fraction below which the fit is not interpolating: [`active_set_hinge`] stops
/// there, and a cold fit's active set (`solvers::active_set_then`: since `train_level`
/// version 27 only on a singular Gram matrix) hands its duals to block ascent only above
/// it. Chosen with version 10 on case D's level-1 problem (56,727 positive-loss pairs),
/// whose cold fits now start with block ascent instead: the fraction at the optimum is 0.88
/// at lambda = 0.1 and 0.80 at 1, where block ascent from the active set's duals certified
/// in 76 and 130 products, and 0.65 at 10, where Newton-CG and ADMM were faster.
pub(crate) const ACTIVE_SET_INTERPOLATING: f64 = 0.75;

/// Accepted steps after which [`ActiveSetRun::free_fraction`] describes the split.
const ACTIVE_SET_SETTLED: usize = 3;

/// Halvings of the step along the projection arc before the method gives up.
const ACTIVE_SET_LINE_SEARCH: usize = 8;

/// One element's part of a face solve: its fixed rows `X_j`, `G_j^-1` and `c_j`.
type Block = (Vec<usize>, Vec<f64>, Vec<f64>);

const LOWER: u8 = 0;
const FREE: u8 = 1;
const UPPER: u8 = 2;

/// The split of the feasible duals `a` with scores `sc` (pairs at a bound whose gradient
/// pushes out of the box stay there, every other positive-loss pair is free) and the
/// optimum of the dual on that face, ignoring the box on the free pairs, into `target`.
/// Returns the multiply-adds spent and the fraction of the positive-loss pairs that are
/// free, or None (nothing spent) when there is no free pair, when the solve would cost
/// more than `max_work`, or when a factorisation fails.
pub(crate) fn face_target(
    d: &EnvDesign,
    lambda: f64,
    a: &[f64],
    sc: &[f64],
    max_work: f64,
    target: &mut [f64],
) -> Option<(f64, f64)> {
    let (n, l) = (d.n, d.l);
    let losses = &d.losses;
    let mut state = vec![LOWER; n * l];
    let mut free = 0usize;
    for k in 0..n * l {
        let (lk, u) = (losses[k], 1.0 + sc[k]);
        state[k] = if lk <= 0.0 || (a[k] <= 0.0 && u < 0.0) {
            LOWER
        } else if a[k] >= lk && u > 0.0 {
            UPPER
        } else {
            free += 1;
            FREE
        };
    }
    if free == 0 {
        return None;
    }
    let positive = losses.iter().filter(|&&v| v > 0.0).count();
    let free_fraction = free as f64 / positive as f64;
    // The cost, known from the split before anything is factored.
    let sizes: Vec<usize> = (0..l)
        .map(|j| (0..n).filter(|&i| state[i * l + j] != FREE).count())
        .collect();
    let work: f64 = sizes
        .iter()
        .map(|&k| 5.0 / 3.0 * (k as f64).powi(3))
        .sum::<f64>()
        + (n as f64).powi(3) / 3.0
        + (n * n * l) as f64;
    let rf = d.r as f64;
    let free_work: f64 = sizes
        .iter()
        .map(|&k| {
            let f = (n - k) as f64;
            f * f * f / 3.0 + f * f * rf / 2.0 + f * rf * rf + f * n as f64
        })
        .sum::<f64>()
        + rf * rf * rf / 3.0;
    let free_max = sizes.iter().map(|&k| n - k).max().unwrap_or(0);
    if free_work < work || d.inverse_gram().is_none() {
        // K_FF is singular with more free rows than K's rank.
        if free_work > max_work || free_max > d.r {
            return None;
        }
        free_side(d, lambda, &state, target)?;
        return Some((free_work, free_fraction));
    }
    if work > max_work {
        return None;
    }
    fixed_side(d, lambda, &state, target)?;
    Some((work, free_fraction))
}

/// The face optimum of [`face_target`] over the fixed pairs (module doc), for
/// splits with few fixed pairs. None when K is singular or a factorisation fails.
pub(crate) fn fixed_side(
    d: &EnvDesign,
    lambda: f64,
    state: &[u8],
    target: &mut [f64],
) -> Option<()> {
    let (n, l) = (d.n, d.l);
    let losses = &d.losses;
    let (m, m1) = d.inverse_gram()?;
    // Per element: the fixed rows X_j, G_j^-1 and c_j = G_j^-1 (h_j - a_Xj / lambda).
    let blocks: Option<Vec<Block>> = (0..l)
        .into_par_iter()
        .map(|j| {
            let x: Vec<usize> = (0..n).filter(|&i| state[i * l + j] != FREE).collect();
            let nx = x.len();
            let mut g = vec![0.0; nx * nx];
            for (pi, &i) in x.iter().enumerate() {
                for (qi, &k) in x.iter().enumerate() {
                    g[pi * nx + qi] = m[i * n + k];
                }
            }
            let rhs: Vec<f64> = x
                .iter()
                .enumerate()
                .map(|(pi, &i)| {
                    let fixed = if state[i * l + j] == UPPER {
                        losses[i * l + j]
                    } else {
                        0.0
                    };
                    m1[i] - g[pi * nx..(pi + 1) * nx].iter().sum::<f64>() - fixed / lambda
                })
                .collect();
            let ginv = spd_inverse(&g, nx)?;
            let mut c = vec![0.0; nx];
            matvec(&ginv, nx, nx, &rhs, &mut c);
            Some((x, ginv, c))
        })
        .collect();
    let blocks = blocks?;
    // The Schur complement T abar = lambda (f - sum_j E_j^T c_j), f_i = free pairs of row i.
    let mut t = vec![0.0; n * n];
    let mut rhs = vec![0.0; n];
    for i in 0..n {
        rhs[i] = (0..l).filter(|&j| state[i * l + j] == FREE).count() as f64;
    }
    for (x, ginv, c) in &blocks {
        let nx = x.len();
        for (pi, &i) in x.iter().enumerate() {
            rhs[i] -= c[pi];
            let row = &ginv[pi * nx..(pi + 1) * nx];
            for (qi, &k) in x.iter().enumerate() {
                t[i * n + k] += row[qi];
            }
        }
    }
    if !cholesky_blocked(&mut t, n) {
        return None;
    }
    rhs.iter_mut().for_each(|v| *v *= lambda);
    cholesky_solve(&t, n, &mut rhs);
    let abar = rhs;
    // Scores: -1 on the free pairs, s_Xj = c_j + G_j^-1 abar_Xj / lambda on the fixed.
    let mut s = vec![-1.0; n * l];
    let mut ab = Vec::new();
    let mut sx = Vec::new();
    for (j, (x, ginv, c)) in blocks.iter().enumerate() {
        let nx = x.len();
        ab.clear();
        ab.extend(x.iter().map(|&i| abar[i]));
        sx.resize(nx, 0.0);
        matvec(ginv, nx, nx, &ab, &mut sx);
        for (pi, &i) in x.iter().enumerate() {
            s[i * l + j] = c[pi] + sx[pi] / lambda;
        }
    }
    // The face's optimum: a = abar - lambda (M S) on the free pairs, the fixed ones at
    // their bound.
    let mut st = vec![0.0; l * n];
    for i in 0..n {
        for j in 0..l {
            st[j * n + i] = s[i * l + j];
        }
    }
    let mut ms = vec![0.0; n * l];
    gemm_nt(m, n, &st, l, n, &mut ms);
    for (i, &ab_i) in abar.iter().enumerate() {
        for k in i * l..(i + 1) * l {
            target[k] = match state[k] {
                FREE => ab_i - lambda * ms[k],
                UPPER => losses[k],
                _ => 0.0,
            };
        }
    }
    Some(())
}

/// The face optimum of [`face_target`] over the free pairs instead, for splits
/// with few free pairs (case C, where most pairs end at a bound): with `y = Z^T abar`,
/// the free rows `F_j` of element j satisfy `K_FF a_F = lambda 1 - K_FX a_X + Z_F y`, so
/// `a_F = p_j + K_FF^-1 Z_F y`, and the centring `l y = sum_j Z^T a_j` becomes the
/// `r x r` system `(l I - sum_j W_j^T W_j) y = sum_j (Z_F^T p_j + Z_X^T a_X)`,
/// `W_j = L_j^-1 Z_F` with `K_FF = L_j L_j^T`. Costs about `sum_j (f^3 / 3 + f^2 r / 2
/// + f r^2) + r^3 / 3` multiply-adds for `f = |F_j|`. None when a factorisation fails.
pub(crate) fn free_side(
    d: &EnvDesign,
    lambda: f64,
    state: &[u8],
    target: &mut [f64],
) -> Option<()> {
    let (n, l, r) = (d.n, d.l, d.r);
    let losses = &d.losses;
    let gram = &d.gram;
    // Per element: F_j, the Cholesky factor of K_FF, p_j, and its parts of the system.
    type Part = (Vec<usize>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);
    let parts: Option<Vec<Part>> = (0..l)
        .into_par_iter()
        .map(|j| {
            let f: Vec<usize> = (0..n).filter(|&i| state[i * l + j] == FREE).collect();
            let up: Vec<usize> = (0..n).filter(|&i| state[i * l + j] == UPPER).collect();
            let nf = f.len();
            let mut kff = vec![0.0; nf * nf];
            for (p, &i) in f.iter().enumerate() {
                for (q, &k) in f.iter().enumerate() {
                    kff[p * nf + q] = gram[i * n + k];
                }
            }
            if !cholesky_blocked(&mut kff, nf) {
                return None;
            }
            // p_j = K_FF^-1 (lambda 1 - K_FX a_X); only upper pairs have a_X != 0.
            let mut pj: Vec<f64> = f
                .iter()
                .map(|&i| {
                    let row = &gram[i * n..(i + 1) * n];
                    lambda - up.iter().map(|&k| row[k] * losses[k * l + j]).sum::<f64>()
                })
                .collect();
            cholesky_solve(&kff, nf, &mut pj);
            // W = L^-1 Z_F by rows (forward substitution), then W^T W.
            let mut wm = vec![0.0; nf * r];
            for p in 0..nf {
                let (done, rest) = wm.split_at_mut(p * r);
                let row = &mut rest[..r];
                row.copy_from_slice(&d.z[f[p] * r..(f[p] + 1) * r]);
                for q in 0..p {
                    let c = kff[p * nf + q];
                    if c != 0.0 {
                        axpy(-c, &done[q * r..(q + 1) * r], row);
                    }
                }
                let piv = kff[p * nf + p];
                row.iter_mut().for_each(|v| *v /= piv);
            }
            let wt = transpose(&wm, nf, r);
            let mut wtw = vec![0.0; r * r];
            gemm_nt(&wt, r, &wt, r, nf, &mut wtw);
            // Z_F^T p_j + Z_X^T a_X.
            let mut b = vec![0.0; r];
            for (p, &i) in f.iter().enumerate() {
                axpy(pj[p], &d.z[i * r..(i + 1) * r], &mut b);
            }
            for &i in &up {
                axpy(losses[i * l + j], &d.z[i * r..(i + 1) * r], &mut b);
            }
            Some((f, kff, pj, wtw, b))
        })
        .collect();
    let parts = parts?;
    let mut sys = vec![0.0; r * r];
    for k in 0..r {
        sys[k * r + k] = l as f64;
    }
    let mut y = vec![0.0; r];
    for (_, _, _, wtw, b) in &parts {
        axpy(-1.0, wtw, &mut sys);
        axpy(1.0, b, &mut y);
    }
    if !cholesky_blocked(&mut sys, r) {
        return None;
    }
    cholesky_solve(&sys, r, &mut y);
    for k in 0..n * l {
        target[k] = if state[k] == UPPER { losses[k] } else { 0.0 };
    }
    for (j, (f, kff, pj, _, _)) in parts.iter().enumerate() {
        let nf = f.len();
        let mut v: Vec<f64> = f
            .iter()
            .map(|&i| dot(&d.z[i * r..(i + 1) * r], &y))
            .collect();
        cholesky_solve(kff, nf, &mut v);
        for (p, &i) in f.iter().enumerate() {
            target[i * l + j] = pj[p] + v[p];
        }
    }
    Some(())
}

/// Along the projection arc `clip(a + t (target - a))`, `t = 1, 1/2, ...` (at most
/// `halvings + 1` points, one certificate each): the first point whose dual value is above
/// `dual`. On success `a`, `w` and `sc` hold that point, its weights and scores, and its
/// primal value and gap are returned; on failure all three are unchanged. Adds the
/// certificates' multiply-adds to `work`.
pub(crate) fn projected_search(
    d: &EnvDesign,
    lambda: f64,
    (a, w, sc): (&mut [f64], &mut [f64], &mut [f64]),
    target: &[f64],
    dual: f64,
    halvings: usize,
    work: &mut f64,
) -> Option<(f64, f64)> {
    let unit = 2.0 * (d.n * d.l * d.r) as f64;
    let mut trial = vec![0.0; a.len()];
    let (mut ga, mut tw, mut ts) = (vec![0.0; w.len()], vec![0.0; w.len()], vec![0.0; sc.len()]);
    let mut t = 1.0;
    for _ in 0..=halvings {
        for k in 0..a.len() {
            let v = a[k] + t * (target[k] - a[k]);
            trial[k] = v.clamp(0.0, d.losses[k].max(0.0));
        }
        let (primal, gap) = dual_certificate(d, lambda, &trial, &mut ga, &mut tw, &mut ts);
        *work += unit;
        if primal - gap > dual {
            a.copy_from_slice(&trial);
            w.copy_from_slice(&tw);
            sc.copy_from_slice(&ts);
            return Some((primal, gap));
        }
        t *= 0.5;
    }
    None
}

/// The active-set method alone (module doc), from `a = 0` or the feasible duals `start`,
/// within `budget` products, stopping when the relative duality gap is at most `tol`.
/// `iterations` counts products (one product with A and one with `A^T` each).
pub(crate) fn active_set_hinge(
    d: &EnvDesign,
    lambda: f64,
    tol: f64,
    budget: usize,
    start: Option<&[f64]>,
) -> ActiveSetRun {
    let (n, l, r) = (d.n, d.l, d.r);
    let p = l * r;
    let mut out = Solution {
        w: vec![0.0; p],
        objective: f64::INFINITY,
        iterations: 0,
        converged: false,
        dual: Vec::new(),
    };
    if n == 0 || r == 0 || lambda.is_nan() || lambda <= 0.0 {
        return ActiveSetRun::none(out, n * l);
    }
    let (mut free_fraction, mut accepted) = (0.0, 0usize);
    let unit = 2.0 * (n * l * r) as f64;
    let mut work = 0.0;
    let mut target = vec![0.0; n * l];
    let (mut ga, mut w, mut sc) = (vec![0.0; p], vec![0.0; p], vec![0.0; n * l]);
    let mut a = start.map_or_else(|| vec![0.0; n * l], <[f64]>::to_vec);
    let (mut primal, mut gap) = dual_certificate(d, lambda, &a, &mut ga, &mut w, &mut sc);
    work += unit;
    out.objective = primal;
    out.w.copy_from_slice(&w);
    for _ in 0..ACTIVE_SET_MAX_ITERS {
        if gap <= tol * primal.abs().max(f64::MIN_POSITIVE) {
            out.converged = true;
            break;
        }
        let left = (budget as f64 * unit - work - unit).min(ACTIVE_SET_MAX_STEP * unit);
        let Some((spent, free)) = face_target(d, lambda, &a, &sc, left, &mut target) else {
            break;
        };
        work += spent;
        let point = (&mut a[..], &mut w[..], &mut sc[..]);
        let dual = primal - gap;
        let halvings = ACTIVE_SET_LINE_SEARCH;
        let Some((p2, g2)) = projected_search(d, lambda, point, &target, dual, halvings, &mut work)
        else {
            break;
        };
        (primal, gap) = (p2, g2);
        accepted += 1;
        if accepted >= ACTIVE_SET_SETTLED {
            free_fraction = free;
        }
        let certified = gap <= tol * primal.abs().max(f64::MIN_POSITIVE);
        if primal < out.objective || certified {
            out.objective = primal;
            out.w.copy_from_slice(&w);
        }
        if certified {
            out.converged = true;
            break;
        }
        if accepted >= ACTIVE_SET_SETTLED && free < ACTIVE_SET_INTERPOLATING {
            break; // not the interpolating regime this method is for
        }
    }
    out.iterations = products(work, unit);
    if out.converged {
        out.dual = a.clone();
    }
    ActiveSetRun {
        solution: out,
        a,
        free_fraction,
    }
}

/// What [`active_set_hinge`] ends with.
pub(crate) struct ActiveSetRun {
    pub solution: Solution,
    /// The last feasible duals (a start for block ascent when it did not certify).
    pub a: Vec<f64>,
    /// The fraction of the positive-loss pairs free in its last accepted split (0 before
    /// [`ACTIVE_SET_SETTLED`] accepted steps: the first splits, from `a = 0`, free everything):
    /// near 1 when the fit interpolates (small lambda), where block ascent with active-set
    /// jumps finishes quickly from `a`.
    pub free_fraction: f64,
}

impl ActiveSetRun {
    fn none(solution: Solution, pairs: usize) -> ActiveSetRun {
        ActiveSetRun {
            solution,
            a: vec![0.0; pairs],
            free_fraction: 0.0,
        }
    }
}
