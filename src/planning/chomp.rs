//! CHOMP (covariant gradient descent on a discretised trajectory) for a point robot in the
//! plane, exactly as the paper's equations (17)-(24) state it.
//!
//! A trajectory is `n` free waypoints `xi_1..xi_n` (rows of `xi`), with the start
//! `xi_0 = v` and goal `xi_{n+1} = w` fixed outside them. The objective is
//!
//! ```text
//! G(xi)        = G_smooth(xi) + lambda_obs * G_obs(xi)                          (17)
//! G_smooth(xi) = tr(0.5 xi^T A xi + xi^T B + C)                                 (18)
//!              = 0.5 * sum_{i=0..n} |xi_{i+1} - xi_i|^2   (start and goal segments included)
//! A = tridiag(-1, 2, -1) (n x n),  B = [-v, 0, .., 0, -w]^T,  C = 0.5 (v v^T + w w^T)   (19, 20)
//! G_obs(xi)    = sum_{i=1..n-1} w_obs(xi_i) |xi_{i+1} - xi_i|                   (21)
//! w_obs(x)     = 0                            if delta(x) > eps
//!              = 0.5 (eps - delta(x))^2 / eps  if 0 <= delta(x) <= eps
//!              = 0.5 eps - delta(x)            if delta(x) < 0                  (22)
//! xi <- xi - eta A^{-1} grad G(xi)                                              (23)
//! c(x, xi) = G(O(xi))                                                           (24)
//! ```
//!
//! Decisions, each a reading of the paper where it leaves a choice:
//! - **Eq. (21) literally**: the sum runs over the free waypoints 1..n-1, each weighted by its
//!   *outgoing* segment. The start segment (xi_0, xi_1) and the goal segment (xi_n, xi_{n+1})
//!   are not included, and the last free waypoint carries no obstacle cost. (The authors'
//!   MATLAB weighted every free waypoint by its incoming segment, start segment included; in
//!   case study A both readings agree wherever waypoints are evenly spaced, and the start and
//!   goal lie more than eps from every square, so the omitted terms are 0 or near it.)
//! - **The exact gradient** of that G, not Ratliff's functional gradient (which projects out
//!   the tangential part and adds a curvature term): with `l_i = |xi_{i+1} - xi_i|`,
//!   `u_i = (xi_{i+1} - xi_i) / l_i` (0 when l_i = 0) and `grad w_obs = w_obs'(delta) grad delta`,
//!   ```text
//!   dG/dxi_k = (A xi + B)_k + lambda_obs * ( [k <= n-1] (grad w_obs(xi_k) l_k - w_obs(xi_k) u_k)
//!                                           + [k >= 2]  w_obs(xi_{k-1}) u_{k-1} ).
//!   ```
//! - **Step size**: eq. (23) with Armijo backtracking along `d = -A^{-1} grad G`. Each
//!   iteration tries `eta` (first `step_size`, later twice the previous accepted eta, capped at
//!   `step_size`) and halves it until `G(xi + eta d) <= G(xi) + armijo * eta * grad G . d`; if
//!   `max_backtracks` halvings do not achieve that, the run stops (no descent left). So G never
//!   increases, and the authors' "lowest G seen during optimisation" is the final G. The
//!   default `step_size = 1` is the exact minimising step for G_smooth alone (A^{-1} is its
//!   inverse Hessian), the natural unit of the covariant update.
//! - **Termination** (section 5.4): after `max_iterations` accepted steps, or after a step whose
//!   relative improvement `(G_old - G_new) / G_old` is below `rel_improvement`.
//! - `A^{-1} g` is a tridiagonal (Thomas) solve in O(n); for this A its pivots are
//!   `(i+1)/i`, so no factorisation is stored.

/// Signed distance to obstacles, as CHOMP needs it: only where it is at most a cap.
pub trait DistanceField: Sync {
    /// `Some((delta(p), grad delta(p)))` when `delta(p) <= cap`; `None` when `delta(p) > cap`.
    fn within(&self, p: [f64; 2], cap: f64) -> Option<(f64, [f64; 2])>;
}

/// Why CHOMP cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChompError {
    #[error("the seed trajectory has no waypoints")]
    EmptySeed,
    #[error("seed waypoint {0} is not finite")]
    NonFinite(usize),
    #[error("invalid CHOMP parameter: {0}")]
    Param(String),
}

/// CHOMP settings (paper Table 1 as defaults, plus the step rule).
#[derive(Debug, Clone, PartialEq)]
pub struct ChompParams {
    /// lambda_obs, the obstacle cost weight (Table 1: 100).
    pub lambda_obs: f64,
    /// epsilon, the obstacle clearance of eq. (22) (Table 1: 0.05).
    pub epsilon: f64,
    /// Maximum number of accepted iterations (Table 1: 100).
    pub max_iterations: usize,
    /// Stop after a step with relative improvement below this (Table 1: 1e-5).
    pub rel_improvement: f64,
    /// The largest (and first) step size eta tried; 1 = the Newton step of G_smooth.
    pub step_size: f64,
    /// Armijo sufficient-decrease constant in (0, 1).
    pub armijo: f64,
    /// Halvings of eta tried in one iteration before declaring no descent.
    pub max_backtracks: u32,
}

impl Default for ChompParams {
    fn default() -> Self {
        ChompParams {
            lambda_obs: 100.0,
            epsilon: 0.05,
            max_iterations: 100,
            rel_improvement: 1e-5,
            step_size: 1.0,
            armijo: 1e-4,
            max_backtracks: 40,
        }
    }
}

impl ChompParams {
    pub fn validate(&self) -> Result<(), ChompError> {
        let bad = |m: &str| Err(ChompError::Param(m.to_string()));
        if !(self.lambda_obs.is_finite() && self.lambda_obs >= 0.0) {
            return bad("lambda_obs must be finite and >= 0");
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad("epsilon must be finite and > 0");
        }
        if !(self.rel_improvement.is_finite() && self.rel_improvement >= 0.0) {
            return bad("rel_improvement must be finite and >= 0");
        }
        if !(self.step_size.is_finite() && self.step_size > 0.0) {
            return bad("step_size must be finite and > 0");
        }
        if !(self.armijo > 0.0 && self.armijo < 1.0) {
            return bad("armijo must be in (0, 1)");
        }
        Ok(())
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    MaxIterations,
    RelativeImprovement,
    /// Backtracking found no decrease (or the gradient vanished).
    NoDescent,
}

/// The two terms of G at one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective {
    /// G_smooth, eq. (18).
    pub smooth: f64,
    /// G_obs, eq. (21), before the weight lambda_obs.
    pub obstacle: f64,
    /// G = smooth + lambda_obs * obstacle, eq. (17).
    pub total: f64,
}

/// The result of one CHOMP run.
#[derive(Debug, Clone, PartialEq)]
pub struct ChompResult {
    /// O(xi), the optimised free waypoints.
    pub trajectory: Vec<[f64; 2]>,
    /// c(x, xi) = G(O(xi)), eq. (24); also the lowest G seen (G never increases).
    pub cost: f64,
    /// G of the seed.
    pub initial_cost: f64,
    /// The terms of `cost`.
    pub objective: Objective,
    /// Accepted update steps.
    pub iterations: usize,
    pub termination: Termination,
}

/// w_obs(delta) of eq. (22) and its derivative dw/d delta (w is C^1 in delta).
#[inline]
pub fn w_obs(delta: f64, eps: f64) -> (f64, f64) {
    if delta > eps {
        (0.0, 0.0)
    } else if delta >= 0.0 {
        let r = eps - delta;
        (0.5 * r * r / eps, -r / eps)
    } else {
        (0.5 * eps - delta, -1.0)
    }
}

/// w_obs at a point of the field (0 beyond eps).
#[inline]
pub fn w_obs_at<F: DistanceField + ?Sized>(field: &F, p: [f64; 2], eps: f64) -> f64 {
    field.within(p, eps).map_or(0.0, |(d, _)| w_obs(d, eps).0)
}

#[inline]
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
fn norm(a: [f64; 2]) -> f64 {
    (a[0] * a[0] + a[1] * a[1]).sqrt()
}

/// G_smooth = 0.5 * sum_{i=0..n} |xi_{i+1} - xi_i|^2, the closed form of eq. (18)-(20).
pub fn smoothness(xi: &[[f64; 2]], start: [f64; 2], goal: [f64; 2]) -> f64 {
    let mut s = 0.0;
    let mut prev = start;
    for &p in xi.iter().chain(std::iter::once(&goal)) {
        let d = sub(p, prev);
        s += d[0] * d[0] + d[1] * d[1];
        prev = p;
    }
    0.5 * s
}

/// G and its terms (no gradient).
pub fn objective<F: DistanceField + ?Sized>(
    field: &F,
    xi: &[[f64; 2]],
    start: [f64; 2],
    goal: [f64; 2],
    p: &ChompParams,
) -> Objective {
    let smooth = smoothness(xi, start, goal);
    let mut obstacle = 0.0;
    for k in 0..xi.len().saturating_sub(1) {
        if let Some((d, _)) = field.within(xi[k], p.epsilon) {
            obstacle += w_obs(d, p.epsilon).0 * norm(sub(xi[k + 1], xi[k]));
        }
    }
    Objective {
        smooth,
        obstacle,
        total: smooth + p.lambda_obs * obstacle,
    }
}

/// G and its exact gradient (written into `grad`, same length as `xi`); see the module doc.
pub fn objective_and_gradient<F: DistanceField + ?Sized>(
    field: &F,
    xi: &[[f64; 2]],
    start: [f64; 2],
    goal: [f64; 2],
    p: &ChompParams,
    grad: &mut [[f64; 2]],
) -> Objective {
    let n = xi.len();
    assert_eq!(grad.len(), n, "gradient buffer length");
    let smooth = smoothness(xi, start, goal);
    // Smoothness gradient (A xi + B)_k = 2 xi_k - xi_{k-1} - xi_{k+1}.
    for k in 0..n {
        let prev = if k == 0 { start } else { xi[k - 1] };
        let next = if k + 1 == n { goal } else { xi[k + 1] };
        for a in 0..2 {
            grad[k][a] = 2.0 * xi[k][a] - prev[a] - next[a];
        }
    }
    let lam = p.lambda_obs;
    let mut obstacle = 0.0;
    for k in 0..n.saturating_sub(1) {
        let Some((d, gd)) = field.within(xi[k], p.epsilon) else {
            continue;
        };
        let (w, dw) = w_obs(d, p.epsilon);
        let seg = sub(xi[k + 1], xi[k]);
        let l = norm(seg);
        obstacle += w * l;
        let u = if l > 0.0 {
            [seg[0] / l, seg[1] / l]
        } else {
            [0.0, 0.0]
        };
        for a in 0..2 {
            // d/dxi_k of w(xi_k) l_k, and d/dxi_{k+1} of the same term.
            grad[k][a] += lam * (dw * gd[a] * l - w * u[a]);
            grad[k + 1][a] += lam * w * u[a];
        }
    }
    Objective {
        smooth,
        obstacle,
        total: smooth + lam * obstacle,
    }
}

/// Solves `A x = rhs` in place for A = tridiag(-1, 2, -1) (Thomas algorithm, both columns).
///
/// Forward sweep: with pivots m_i = (i+1)/i (1-based), `d'_i = (d_i + d'_{i-1}) i/(i+1)`;
/// back substitution: `x_n = d'_n`, `x_i = d'_i + x_{i+1} i/(i+1)`.
pub fn solve_a(rhs: &mut [[f64; 2]]) {
    let n = rhs.len();
    let mut prev = [0.0, 0.0];
    for (k, r) in rhs.iter_mut().enumerate() {
        let f = (k + 1) as f64 / (k + 2) as f64;
        for a in 0..2 {
            r[a] = (r[a] + prev[a]) * f;
        }
        prev = *r;
    }
    for k in (0..n.saturating_sub(1)).rev() {
        let f = (k + 1) as f64 / (k + 2) as f64;
        let next = rhs[k + 1];
        for a in 0..2 {
            rhs[k][a] += next[a] * f;
        }
    }
}

/// O(xi): runs CHOMP from `seed` and returns the optimised trajectory and c = G(O(xi)).
pub fn optimise<F: DistanceField + ?Sized>(
    field: &F,
    seed: &[[f64; 2]],
    start: [f64; 2],
    goal: [f64; 2],
    p: &ChompParams,
) -> Result<ChompResult, ChompError> {
    optimise_traced(field, seed, start, goal, p, &mut |_, _| {})
}

/// [`optimise`], calling `trace(iteration, G)` for the seed (iteration 0) and after every
/// accepted step.
pub fn optimise_traced<F: DistanceField + ?Sized>(
    field: &F,
    seed: &[[f64; 2]],
    start: [f64; 2],
    goal: [f64; 2],
    p: &ChompParams,
    trace: &mut dyn FnMut(usize, f64),
) -> Result<ChompResult, ChompError> {
    p.validate()?;
    if seed.is_empty() {
        return Err(ChompError::EmptySeed);
    }
    if let Some(i) = seed
        .iter()
        .position(|q| !(q[0].is_finite() && q[1].is_finite()))
    {
        return Err(ChompError::NonFinite(i));
    }
    if !(start.iter().chain(goal.iter()).all(|v| v.is_finite())) {
        return Err(ChompError::Param("start and goal must be finite".into()));
    }
    let n = seed.len();
    let mut xi = seed.to_vec();
    let mut grad = vec![[0.0; 2]; n];
    let mut trial = vec![[0.0; 2]; n];
    let mut trial_grad = vec![[0.0; 2]; n];
    let mut dir = vec![[0.0; 2]; n];
    let mut obj = objective_and_gradient(field, &xi, start, goal, p, &mut grad);
    let initial_cost = obj.total;
    trace(0, obj.total);
    let mut eta_try = p.step_size;
    let mut iterations = 0;
    let termination = loop {
        if iterations >= p.max_iterations {
            break Termination::MaxIterations;
        }
        dir.copy_from_slice(&grad);
        solve_a(&mut dir);
        // slope = grad . d with d = -A^{-1} grad
        let slope: f64 = -grad
            .iter()
            .zip(&dir)
            .map(|(g, d)| g[0] * d[0] + g[1] * d[1])
            .sum::<f64>();
        if slope.is_nan() || slope >= 0.0 {
            break Termination::NoDescent;
        }
        let mut eta = eta_try;
        let mut accepted = None;
        for _ in 0..=p.max_backtracks {
            for k in 0..n {
                trial[k] = [xi[k][0] - eta * dir[k][0], xi[k][1] - eta * dir[k][1]];
            }
            let o = objective_and_gradient(field, &trial, start, goal, p, &mut trial_grad);
            if o.total <= obj.total + p.armijo * eta * slope {
                accepted = Some(o);
                break;
            }
            eta *= 0.5;
        }
        let Some(new) = accepted else {
            break Termination::NoDescent;
        };
        iterations += 1;
        let rel = (obj.total - new.total) / obj.total;
        std::mem::swap(&mut xi, &mut trial);
        std::mem::swap(&mut grad, &mut trial_grad);
        obj = new;
        trace(iterations, obj.total);
        eta_try = (2.0 * eta).min(p.step_size);
        if rel < p.rel_improvement {
            break Termination::RelativeImprovement;
        }
    };
    Ok(ChompResult {
        trajectory: xi,
        cost: obj.total,
        initial_cost,
        objective: obj,
        iterations,
        termination,
    })
}

/// The straight line from start to goal as `n` evenly spaced free waypoints.
pub fn straight_line(start: [f64; 2], goal: [f64; 2], n: usize) -> Vec<[f64; 2]> {
    (1..=n)
        .map(|i| {
            let t = i as f64 / (n + 1) as f64;
            [
                start[0] + t * (goal[0] - start[0]),
                start[1] + t * (goal[1] - start[1]),
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::squares2d::Squares;
    use crate::rng::Rng;

    const S: [f64; 2] = [0.0, 0.0];
    const T: [f64; 2] = [1.0, 1.0];

    fn env(rng: &mut Rng) -> Squares {
        let mut c: Vec<[f64; 2]> = (0..20)
            .map(|_| [rng.range(0.1, 0.9), rng.range(0.1, 0.9)])
            .collect();
        c.push([0.5, 0.5]);
        Squares::new(&c, 0.1, 0.05).unwrap()
    }

    /// A wiggly random trajectory from start to goal.
    fn random_traj(rng: &mut Rng, n: usize) -> Vec<[f64; 2]> {
        let a = rng.range(-0.3, 0.3);
        let b = rng.range(-0.2, 0.2);
        straight_line(S, T, n)
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let t = (i + 1) as f64 / (n + 1) as f64;
                let s = (std::f64::consts::PI * t).sin();
                let off = a * s + b * (3.0 * std::f64::consts::PI * t).sin();
                [
                    p[0] - off + 0.003 * rng.normal(),
                    p[1] + off + 0.003 * rng.normal(),
                ]
            })
            .collect()
    }

    #[test]
    fn smoothness_equals_the_matrix_form_of_eq_18() {
        let mut rng = Rng::derive(5, "chomp-test", &[]);
        let n = 12;
        let xi = random_traj(&mut rng, n);
        let (v, w) = ([0.1, -0.2], [0.9, 1.3]);
        // tr(0.5 xi^T A xi + xi^T B + C) with dense A, B, C.
        let mut tr = 0.0;
        for a in 0..2 {
            for i in 0..n {
                for j in 0..n {
                    let aij = if i == j {
                        2.0
                    } else if i.abs_diff(j) == 1 {
                        -1.0
                    } else {
                        0.0
                    };
                    tr += 0.5 * xi[i][a] * aij * xi[j][a];
                }
            }
            tr += -xi[0][a] * v[a] - xi[n - 1][a] * w[a];
            tr += 0.5 * (v[a] * v[a] + w[a] * w[a]);
        }
        let s = smoothness(&xi, v, w);
        assert!((tr - s).abs() < 1e-12 * s.max(1.0), "{tr} vs {s}");
    }

    #[test]
    fn w_obs_is_eq_22_and_c1() {
        let e = 0.05;
        assert_eq!(w_obs(0.06, e), (0.0, 0.0));
        assert!((w_obs(0.0, e).0 - 0.025).abs() < 1e-15);
        assert!((w_obs(-0.01, e).0 - 0.035).abs() < 1e-15);
        assert!((w_obs(0.02, e).0 - 0.5 * 0.03 * 0.03 / 0.05).abs() < 1e-15);
        for &d in &[-0.03, 0.0, 0.01, 0.03, 0.049] {
            let h = 1e-7;
            let fd = (w_obs(d + h, e).0 - w_obs(d - h, e).0) / (2.0 * h);
            assert!((fd - w_obs(d, e).1).abs() < 1e-6, "{d}");
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // (waypoint, axis) indices are the maths
    fn gradient_matches_central_differences() {
        let mut rng = Rng::derive(6, "chomp-test", &[]);
        let p = ChompParams::default();
        let mut checked = 0;
        let mut skipped = 0;
        let mut obstacle_active = 0;
        for _ in 0..12 {
            let sq = env(&mut rng);
            let n = 30;
            let xi = random_traj(&mut rng, n);
            let mut g = vec![[0.0; 2]; n];
            let o = objective_and_gradient(&sq, &xi, S, T, &p, &mut g);
            assert!((o.total - objective(&sq, &xi, S, T, &p).total).abs() < 1e-14);
            obstacle_active += (o.obstacle > 0.0) as usize;
            let gnorm = g
                .iter()
                .map(|v| v[0].abs().max(v[1].abs()))
                .fold(0.0, f64::max);
            let fd = |k: usize, a: usize, h: f64| {
                let mut x = xi.clone();
                x[k][a] += h;
                let up = objective(&sq, &x, S, T, &p).total;
                x[k][a] -= 2.0 * h;
                let dn = objective(&sq, &x, S, T, &p).total;
                (up - dn) / (2.0 * h)
            };
            for k in 0..n {
                for a in 0..2 {
                    let f1 = fd(k, a, 1e-6);
                    let f2 = fd(k, a, 1e-5);
                    // A kink of delta (medial axis) within 1e-5: the two estimates disagree.
                    if (f1 - f2).abs() > 1e-5 * gnorm.max(1e-3) {
                        skipped += 1;
                        continue;
                    }
                    checked += 1;
                    assert!(
                        (g[k][a] - f1).abs() <= 1e-6 * gnorm.max(1e-3),
                        "waypoint {k} axis {a}: analytic {} vs fd {f1}",
                        g[k][a]
                    );
                }
            }
        }
        assert!(obstacle_active >= 8, "too few trajectories touch obstacles");
        assert!(skipped * 50 < checked, "{skipped} skipped of {checked}");
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // textbook elimination, by index
    fn thomas_solve_matches_dense_elimination() {
        let mut rng = Rng::derive(7, "chomp-test", &[]);
        for &n in &[1usize, 2, 3, 17, 100] {
            let rhs: Vec<[f64; 2]> = (0..n).map(|_| [rng.normal(), rng.normal()]).collect();
            let mut x = rhs.clone();
            solve_a(&mut x);
            for a in 0..2 {
                // Dense Gaussian elimination with partial pivoting on [A | b].
                let mut m = vec![vec![0.0; n + 1]; n];
                for i in 0..n {
                    m[i][i] = 2.0;
                    if i > 0 {
                        m[i][i - 1] = -1.0;
                    }
                    if i + 1 < n {
                        m[i][i + 1] = -1.0;
                    }
                    m[i][n] = rhs[i][a];
                }
                for c in 0..n {
                    let piv = (c..n)
                        .max_by(|&i, &j| m[i][c].abs().partial_cmp(&m[j][c].abs()).unwrap())
                        .unwrap();
                    m.swap(c, piv);
                    for r in 0..n {
                        if r != c {
                            let f = m[r][c] / m[c][c];
                            for k in c..=n {
                                m[r][k] -= f * m[c][k];
                            }
                        }
                    }
                }
                for i in 0..n {
                    let dense = m[i][n] / m[i][i];
                    assert!(
                        (dense - x[i][a]).abs() < 1e-9 * (1.0 + dense.abs()),
                        "n {n}"
                    );
                }
            }
        }
    }

    #[test]
    fn cost_never_increases_and_termination_is_reported() {
        let mut rng = Rng::derive(8, "chomp-test", &[]);
        let p = ChompParams::default();
        let mut reasons = Vec::new();
        for _ in 0..8 {
            let sq = env(&mut rng);
            let seed = random_traj(&mut rng, 100);
            let mut hist = Vec::new();
            let r = optimise_traced(&sq, &seed, S, T, &p, &mut |i, g| hist.push((i, g))).unwrap();
            assert_eq!(hist.len(), r.iterations + 1);
            for w in hist.windows(2) {
                assert!(w[1].1 <= w[0].1, "G rose: {:?}", w);
            }
            assert!(r.iterations <= p.max_iterations);
            assert_eq!(r.cost, hist.last().unwrap().1);
            assert!((r.cost - objective(&sq, &r.trajectory, S, T, &p).total).abs() < 1e-15);
            assert!(r.cost < r.initial_cost);
            if r.termination == Termination::RelativeImprovement {
                let k = hist.len();
                assert!((hist[k - 2].1 - hist[k - 1].1) / hist[k - 2].1 < p.rel_improvement);
            }
            reasons.push(r.termination);
        }
        // The relative-improvement rule was exercised (checked above when it fired).
        assert!(
            reasons.contains(&Termination::RelativeImprovement),
            "{reasons:?}"
        );
        let capped = ChompParams {
            max_iterations: 3,
            ..ChompParams::default()
        };
        let sq = env(&mut rng);
        let r = optimise(&sq, &straight_line(S, T, 100), S, T, &capped).unwrap();
        assert_eq!(
            (r.iterations, r.termination),
            (3, Termination::MaxIterations)
        );
    }

    #[test]
    fn straight_line_through_the_centre_square_is_pushed_out() {
        let sq = Squares::new(&[[0.5, 0.5]], 0.1, 0.05).unwrap();
        let p = ChompParams::default();
        let seed = straight_line(S, T, 100);
        let mut path = vec![S];
        path.extend_from_slice(&seed);
        path.push(T);
        assert!(!sq.polyline_collision_free(&path));
        let r = optimise(&sq, &seed, S, T, &p).unwrap();
        let mut path = vec![S];
        path.extend_from_slice(&r.trajectory);
        path.push(T);
        assert!(sq.polyline_collision_free(&path), "still in collision");
        assert!(
            r.cost < 0.1 * r.initial_cost,
            "{} -> {}",
            r.initial_cost,
            r.cost
        );
        // The optimum sits just outside the clearance band: G close to G_smooth.
        assert!(p.lambda_obs * r.objective.obstacle < 0.2 * r.objective.smooth);
    }

    #[test]
    fn obstacle_free_seed_converges_to_the_straight_line() {
        let sq = Squares::new(&[[5.0, 5.0]], 0.1, 0.05).unwrap();
        let mut rng = Rng::derive(9, "chomp-test", &[]);
        let seed = random_traj(&mut rng, 100);
        let r = optimise(&sq, &seed, S, T, &ChompParams::default()).unwrap();
        // One step of eta = 1 solves the quadratic exactly: G_min = |T - S|^2 / (2 (n + 1)).
        assert!((r.cost - 2.0 / (2.0 * 101.0)).abs() < 1e-12, "{}", r.cost);
    }

    #[test]
    fn bad_input_is_an_error() {
        let sq = Squares::new(&[[0.5, 0.5]], 0.1, 0.05).unwrap();
        let p = ChompParams::default();
        assert_eq!(
            optimise(&sq, &[], S, T, &p).unwrap_err(),
            ChompError::EmptySeed
        );
        assert_eq!(
            optimise(&sq, &[[0.1, f64::NAN]], S, T, &p).unwrap_err(),
            ChompError::NonFinite(0)
        );
        let bad = ChompParams {
            epsilon: 0.0,
            ..ChompParams::default()
        };
        assert!(matches!(
            optimise(&sq, &[[0.1, 0.1]], S, T, &bad),
            Err(ChompError::Param(_))
        ));
    }
}
