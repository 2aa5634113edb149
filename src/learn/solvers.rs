//! Solvers for the level objective `J(w) = sum_ij l_ij psi(s_ij) + lambda/2 ||w||^2`
//! (eq. 15 / 16; a sum over pairs, not a mean) on a reduced [`Design`].
//!
//! Two families, because the paper's method and a method that provably finishes are both
//! wanted:
//! - [`SolverKind::Subgradient`]: the paper's primal subgradient method. From `w = 0`, step
//!   `w <- w - eta_t g_t / ||g_t||` with `eta_t = eta_0 / sqrt(t + 1)` and
//!   `eta_0 = sqrt(2 J(0) / lambda)` (a bound on `||w*||`, since `lambda/2 ||w*||^2 <= J(w*)
//!   <= J(0)`) unless [`SolverOpts::step0`] overrides it; the best iterate is kept. Its
//!   iterates are combinations of training features, so running it in the reduced space is
//!   the same method as in the full space. It has no stopping test: `converged` is false
//!   unless the subgradient vanishes.
//! - [`SolverKind::Fast`]: a certified stop at relative accuracy [`SolverOpts::tol`].
//!   Square surrogate -> preconditioned conjugate gradients on the quadratic, with the
//!   design's preconditioner (see `design.rs`: score-space or weight-space diagonal, both
//!   respecting the centring for Env); since the Hessian is `>= lambda I`, `J(w) - J* <= ||grad J(w)||^2 / (2 lambda)`,
//!   and CG stops when that bound is below `tol * J(w)`. Hinge surrogate -> Newton-CG on the
//!   Huber-smoothed hinge `h_mu` (quadratic on `0 < 1 + t < mu`), with continuation
//!   `mu = 0.1, 0.01, ...` and warm starts; the dual point
//!   `a_ij = l_ij h_mu'(1 + s_ij) in [0, l_ij]` gives a lower bound
//!   `D(a) = sum a_ij - ||A^T a||^2 / (2 lambda)` on the hinge optimum, and the solver stops
//!   when the duality gap `J(w) - D(a) <= tol * J(w)`. When Newton-CG has not met that
//!   test within [`NEWTON_BUDGET`] products (or gives up after [`NEWTON_PROBE`]), ADMM takes
//!   over from its best point and stops
//!   on the same gap (see [`hinge_fast`]: at large lambda most pairs sit on the hinge's kink
//!   and the smoothed Newton systems become ill-conditioned). On phi(x) (the Env design),
//!   dual block coordinate ascent per environment ([`bcd_hinge`]) comes next, and the
//!   interior-point method (`ipm_hinge`) last, each on the same certificate; on phi(x)
//!   an active-set method (`active_set.rs`) goes before all of them and, when it leaves
//!   most pairs at the kink, hands its duals straight to block ascent, which jumps to
//!   active-set face optima as it goes; square falls
//!   back to a direct KKT solve ([`kkt_square`]). Pairs with `l_ij = 0`
//!   contribute nothing and are skipped throughout; inactive environments never enter the
//!   design.
//!
//! A level fits its lambdas on phi(x) with a singular Gram matrix as a path, largest
//! first ([`solve_from_path`]): each hinge fit's interior-point method starts from the
//! [`Central`] point the fit before it left, not cold, and a fold fit from its full fit's.
//!
//! The optimum of either objective is unique (strictly convex), so all solvers aim at the
//! same point and their objectives can be compared directly (see the tests).

use super::active_set::{
    active_set_hinge, face_target, projected_search, ACTIVE_SET_INTERPOLATING, ACTIVE_SET_MAX_STEP,
};
use super::design::{Design, EnvDesign};
use super::gemm::{gemm_nt_acc_op, packed_add_nn, Operand, PackedB};
use super::linalg::dot;
use super::metrics::SplitMix64;

crate::named_enum! {
    /// The convex surrogate `psi` of eq. (7).
    pub enum Surrogate: "surrogate" {
        /// `psi(t) = (1 + t)_+` (eq. 15a / 16a).
        Hinge = "hinge",
        /// `psi(t) = (1 + t)^2` (eq. 15b / 16b).
        Square = "square",
    }
}

impl Surrogate {
    /// `psi(t)`.
    pub fn psi(self, t: f64) -> f64 {
        match self {
            Surrogate::Hinge => (1.0 + t).max(0.0),
            Surrogate::Square => (1.0 + t) * (1.0 + t),
        }
    }

    /// A (sub)derivative of `psi` at t (hinge: 1 for `t > -1`, else 0).
    pub fn dpsi(self, t: f64) -> f64 {
        match self {
            Surrogate::Hinge => {
                if 1.0 + t > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Surrogate::Square => 2.0 * (1.0 + t),
        }
    }
}

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SolverKind {
    /// The paper's primal subgradient method (fidelity).
    Subgradient,
    /// Conjugate gradients (square) / Newton-CG on the smoothed hinge, then ADMM if needed,
    /// with a duality-gap stop.
    Fast,
}

/// Solver options. `SolverOpts::default()` is the fast solver at relative accuracy 1e-5.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverOpts {
    pub kind: SolverKind,
    /// Iteration cap: for Fast, products with the design (CG steps, Newton-CG's inner steps,
    /// ADMM steps, each a product with A and one with `A^T`); steps for Subgradient.
    pub max_iter: usize,
    /// Fast: certified relative accuracy of the objective (see the module doc).
    pub tol: f64,
    /// Subgradient: the initial step `eta_0` (default `sqrt(2 J(0) / lambda)`).
    pub step0: Option<f64>,
}

impl Default for SolverOpts {
    fn default() -> Self {
        SolverOpts {
            kind: SolverKind::Fast,
            max_iter: 3000,
            tol: 1e-5,
            step0: None,
        }
    }
}

impl SolverOpts {
    /// The paper's subgradient method for `iters` steps.
    pub fn subgradient(iters: usize) -> Self {
        SolverOpts {
            kind: SolverKind::Subgradient,
            max_iter: iters,
            ..Default::default()
        }
    }
}

/// What a solver returns, in reduced coordinates.
pub(crate) struct Solution {
    pub w: Vec<f64>,
    pub objective: f64,
    pub iterations: usize,
    pub converged: bool,
    /// The hinge solver's final feasible dual point (`rows x l`, `0 <= a <= l`; for a
    /// certified fit of block ascent, the active-set or the interior-point method, the
    /// certificate's), a start for a related fit (`solve_from`); empty for the square
    /// surrogate, the subgradient method, and Newton-CG and the active-set method when they
    /// did not certify.
    pub dual: Vec<f64>,
}

/// `J(w)` and, when asked, the scores it used.
pub(crate) fn objective<D: Design>(
    d: &D,
    sur: Surrogate,
    lambda: f64,
    w: &[f64],
    s: &mut [f64],
) -> f64 {
    d.scores(w, s);
    let loss: f64 = d
        .losses()
        .iter()
        .zip(s.iter())
        .filter(|(&l, _)| l != 0.0)
        .map(|(&l, &t)| l * sur.psi(t))
        .sum();
    loss + 0.5 * lambda * dot(w, w)
}

/// `J(w)` and a (sub)gradient `g`.
fn objective_grad<D: Design>(
    d: &D,
    sur: Surrogate,
    lambda: f64,
    w: &[f64],
    s: &mut [f64],
    gs: &mut [f64],
    g: &mut [f64],
) -> f64 {
    let j = objective(d, sur, lambda, w, s);
    for ((gi, &l), &t) in gs.iter_mut().zip(d.losses()).zip(s.iter()) {
        *gi = if l != 0.0 { l * sur.dpsi(t) } else { 0.0 };
    }
    d.adjoint(gs, g);
    for (gk, wk) in g.iter_mut().zip(w) {
        *gk += lambda * wk;
    }
    j
}

/// Dispatches to the solver `opts` names.
#[cfg(test)]
pub(crate) fn solve<D: Design>(d: &D, sur: Surrogate, lambda: f64, opts: &SolverOpts) -> Solution {
    solve_from(d, sur, lambda, opts, None)
}

/// A point near the central path of a cold interior-point run (`ipm_hinge_from`): its
/// duals and both slacks at the first iterate whose certified relative gap was at most
/// [`IPM_CENTRAL_GAP`], and the lambda it was fitted at. On the same design at a smaller
/// lambda `lambda'`, the duals scaled by `lambda' / lambda` with the same slacks give the
/// same primal point `w = -A^T a / lambda`, the same scores, so the same dual residual, and
/// the lower complementarity products `a zl` scaled by the ratio (the upper ones, `(l - a)
/// zh`, are not: a pair near its upper bound starts off centre): a point nearly as well
/// centred as the original, at a smaller `mu`, where the cold start spends most of its
/// iterations getting there (on case C's level 1, the relative gap stays above 1 for the
/// first 15 of 27 iterations at lambda = 0.1 and the first 28 of 41 at 0.001).
#[derive(Clone)]
pub(crate) struct Central {
    lambda: f64,
    a: Vec<f64>,
    zl: Vec<f64>,
    zh: Vec<f64>,
}

/// What a fit along a lambda path passes to the next one: the last [`Central`] point its
/// interior-point method left ([`solve_from_path`]).
#[derive(Default)]
pub(crate) struct LambdaPath {
    central: Option<Central>,
}

impl LambdaPath {
    /// The central point kept, if any.
    pub(crate) fn central(&self) -> Option<&Central> {
        self.central.as_ref()
    }

    /// A path that starts from `central`.
    pub(crate) fn from_central(central: Option<Central>) -> LambdaPath {
        LambdaPath { central }
    }

    /// The point that can start a fit of `d` at `lambda` ([`Central::fits`]), if any.
    fn start_for<D: Design>(&self, d: &D, lambda: f64) -> Option<&Central> {
        self.central.as_ref().filter(|c| c.fits(d, lambda))
    }

    /// Keeps a run's point, where it left one, for the next fit.
    fn keep(&mut self, central: Option<Central>) {
        if central.is_some() {
            self.central = central;
        }
    }

    /// Whether a central point is kept (for tests).
    #[cfg(test)]
    pub(crate) fn has_central(&self) -> bool {
        self.central.is_some()
    }
}

/// [`solve`] warm-started from the feasible hinge duals `start` (`rows x l`, each in
/// `[0, l_ij]`) of a related problem, such as the same pairs' duals in a fit on more
/// environments: the fast hinge solver on phi(x) then starts its dual methods from them
/// ([`hinge_warm`]). Ignored by the other solvers, and when its length is not the
/// design's pairs'. The optimum is unique, so the start changes only the path (and the
/// certified point within the tolerance).
#[cfg(test)]
pub(crate) fn solve_from<D: Design>(
    d: &D,
    sur: Surrogate,
    lambda: f64,
    opts: &SolverOpts,
    start: Option<&[f64]>,
) -> Solution {
    solve_from_path(d, sur, lambda, opts, start, None)
}

/// `solve_from` as one fit of a lambda path on one design (`path`; the lambdas fitted
/// largest first): a hinge fit whose interior-point method would start cold starts from the
/// path's [`Central`] point instead, scaled to this lambda, and so does a warm-started fit
/// (a fold's, whose path holds its full fit's point) in place of its start's duals; every
/// cold or central-started run leaves its own point for the next fit. The optimum is
/// unique, so the path changes only the route (and the certified point within the
/// tolerance). Without `path`, `solve_from`.
pub(crate) fn solve_from_path<D: Design>(
    d: &D,
    sur: Surrogate,
    lambda: f64,
    opts: &SolverOpts,
    start: Option<&[f64]>,
    path: Option<&mut LambdaPath>,
) -> Solution {
    if d.dim() == 0 || d.rows() == 0 {
        let w = vec![0.0; d.dim()];
        let mut s = vec![0.0; d.rows() * d.l()];
        let objective = objective(d, sur, lambda, &w, &mut s);
        return Solution {
            w,
            objective,
            iterations: 0,
            converged: true,
            dual: Vec::new(),
        };
    }
    let m = d.rows() * d.l();
    let warm = start
        .filter(|a| a.len() == m)
        .and_then(|a| d.as_env().map(|env| (env, a)));
    match (opts.kind, sur, warm) {
        (SolverKind::Subgradient, _, _) => subgradient(d, sur, lambda, opts),
        (SolverKind::Fast, Surrogate::Square, _) => pcg_square(d, lambda, opts),
        (SolverKind::Fast, Surrogate::Hinge, Some((env, a))) => {
            hinge_warm(d, env, lambda, opts, a, path)
        }
        (SolverKind::Fast, Surrogate::Hinge, None) => hinge_fast(d, lambda, opts, path),
    }
}

/// The paper's primal subgradient method (see the module doc for the schedule).
fn subgradient<D: Design>(d: &D, sur: Surrogate, lambda: f64, opts: &SolverOpts) -> Solution {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let mut w = vec![0.0; p];
    let mut s = vec![0.0; m];
    let mut gs = vec![0.0; m];
    let mut g = vec![0.0; p];
    let j0 = objective_grad(d, sur, lambda, &w, &mut s, &mut gs, &mut g);
    let eta0 = opts.step0.unwrap_or_else(|| (2.0 * j0 / lambda).sqrt());
    let mut best_w = w.clone();
    let mut best = j0;
    let mut converged = false;
    let mut it = 0;
    while it < opts.max_iter {
        let gn = dot(&g, &g).sqrt();
        if gn == 0.0 {
            converged = true;
            break;
        }
        let eta = eta0 / ((it + 1) as f64).sqrt();
        for (wk, gk) in w.iter_mut().zip(&g) {
            *wk -= eta * gk / gn;
        }
        it += 1;
        let j = objective_grad(d, sur, lambda, &w, &mut s, &mut gs, &mut g);
        if j < best {
            best = j;
            best_w.copy_from_slice(&w);
        }
    }
    Solution {
        w: best_w,
        objective: best,
        iterations: it,
        converged,
        dual: Vec::new(),
    }
}

/// Preconditioned conjugate gradients on `(A^T C A + lambda I) x = b` from `x = 0`, with the
/// design's preconditioner. `stop(iterations, ||r||^2, decrease)` is
/// asked after every step, where `decrease = q(0) - q(x)` for the quadratic
/// `q(x) = x^T H x / 2 - b^T x` (for PCG each step lowers q by `alpha r.z / 2`).
/// Returns `(x, iterations, stopped)`.
fn pcg<D: Design>(
    d: &D,
    c: &[f64],
    lambda: f64,
    b: &[f64],
    max_iter: usize,
    mut stop: impl FnMut(usize, f64, f64) -> bool,
) -> (Vec<f64>, usize, bool) {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let h = d.preconditioner(c, lambda);
    let mut x = vec![0.0; p];
    let mut r = b.to_vec();
    if dot(&r, &r) == 0.0 {
        return (x, 0, true);
    }
    let mut z = vec![0.0; p];
    d.precondition(&h, &r, &mut z);
    let mut dir = z.clone();
    let mut rz = dot(&r, &z);
    let mut s = vec![0.0; m];
    let mut hd = vec![0.0; p];
    let mut decrease = 0.0;
    let mut it = 0;
    while it < max_iter {
        d.scores(&dir, &mut s);
        for (si, &ci) in s.iter_mut().zip(c) {
            *si *= ci;
        }
        d.adjoint(&s, &mut hd);
        for (hk, dk) in hd.iter_mut().zip(&dir) {
            *hk += lambda * dk;
        }
        let curv = dot(&dir, &hd);
        if curv.is_nan() || curv <= 0.0 || rz.is_nan() || rz <= 0.0 {
            return (x, it, true);
        }
        let alpha = rz / curv;
        for k in 0..p {
            x[k] += alpha * dir[k];
            r[k] -= alpha * hd[k];
        }
        decrease += 0.5 * alpha * rz;
        it += 1;
        if stop(it, dot(&r, &r), decrease) {
            return (x, it, true);
        }
        d.precondition(&h, &r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..p {
            dir[k] = z[k] + beta * dir[k];
        }
    }
    (x, it, false)
}

/// The square objective `J(w) = sum l (1 + s)^2 + lambda/2 ||w||^2` is the quadratic
/// `J(0) + b.w + w^T H w / 2` with `H = A^T 2L A + lambda I`, `b = A^T 2l`: one PCG solve.
fn pcg_square<D: Design>(d: &D, lambda: f64, opts: &SolverOpts) -> Solution {
    let m = d.rows() * d.l();
    let two_l: Vec<f64> = d.losses().iter().map(|&l| 2.0 * l).collect();
    let j0: f64 = d.losses().iter().sum();
    let mut b = vec![0.0; d.dim()];
    d.adjoint(&two_l, &mut b);
    b.iter_mut().for_each(|v| *v = -*v);
    let tol = opts.tol;
    let cap = opts.max_iter.min(SQUARE_CG_BUDGET);
    let (w, iterations, stopped) = pcg(d, &two_l, lambda, &b, cap, |_, rr, dec| {
        rr / (2.0 * lambda) <= tol * (j0 - dec).max(0.0)
    });
    // CG's recursive residual can drift below the true one on ill-conditioned problems:
    // the certificate is re-evaluated from the true gradient at w (one more product).
    let mut s = vec![0.0; m];
    let (mut gs, mut g) = (vec![0.0; m], vec![0.0; d.dim()]);
    let objective = objective_grad(d, Surrogate::Square, lambda, &w, &mut s, &mut gs, &mut g);
    let converged = stopped && dot(&g, &g) / (2.0 * lambda) <= tol * objective;
    let cg = Solution {
        w,
        objective,
        iterations: iterations + 1,
        converged,
        dual: Vec::new(),
    };
    if cg.converged || cg.iterations >= opts.max_iter {
        return cg;
    }
    let budget = opts.max_iter - cg.iterations;
    hand_over(cg, kkt_square(d, lambda, tol, budget))
}

/// Refinement steps [`kkt_square`] may take against the exact operator.
const SQUARE_REFINE: usize = 5;

/// Products conjugate gradients get on the square objective before the direct solve
/// ([`kkt_square`]) takes over: CG certifies within a few dozen products at large lambda,
/// and at small lambda (case C's features, lambda <= 1) does not certify within thousands,
/// where one factorisation costs a few hundred.
const SQUARE_CG_BUDGET: usize = 300;

/// The square objective's optimum from its dual, in one factorisation: with
/// `l (1 + s)^2 = max_a a (1 + s) - a^2 / (4 l)`, the dual optimum solves
/// `(A A^T / lambda + diag(1 / (2 l))) a = 1` on the pairs with a positive loss, and
/// `w = -A^T a / lambda`. [`Design::kkt`] factors that matrix directly (its cost does not
/// depend on the conditioning that slows conjugate gradients at small lambda); iterative
/// refinement against the exact operator then polishes `a`, and the stop is the same
/// certificate as CG's, `||grad J(w)||^2 / (2 lambda) <= tol J(w)`, evaluated at `w`.
pub(crate) fn kkt_square<D: Design>(d: &D, lambda: f64, tol: f64, budget: usize) -> Solution {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let losses = d.losses();
    let (factor_work, solve_work, unit) = d.kkt_work();
    if products(factor_work + solve_work + 2.0 * unit, unit) > budget {
        let w = vec![0.0; p];
        let mut s = vec![0.0; m];
        return Solution {
            objective: objective(d, Surrogate::Square, lambda, &w, &mut s),
            w,
            iterations: 0,
            converged: false,
            dual: Vec::new(),
        };
    }
    let dg: Vec<f64> = losses
        .iter()
        .map(|&l| if l > 0.0 { 0.5 / l } else { 1.0 })
        .collect();
    let ones: Vec<f64> = losses
        .iter()
        .map(|&l| if l > 0.0 { 1.0 } else { 0.0 })
        .collect();
    let mut w = vec![0.0; p];
    let mut s = vec![0.0; m];
    let Some(kkt) = d.kkt(&dg, lambda, None) else {
        let objective = objective(d, Surrogate::Square, lambda, &w, &mut s);
        return Solution {
            w,
            objective,
            iterations: products(factor_work, unit),
            converged: false,
            dual: Vec::new(),
        };
    };
    let mut work = factor_work;
    let mut a = vec![0.0; m];
    d.kkt_solve(&kkt, &ones, &mut a);
    work += solve_work;
    let (mut ga, mut res, mut da, mut g, mut gs) = (
        vec![0.0; p],
        vec![0.0; m],
        vec![0.0; m],
        vec![0.0; p],
        vec![0.0; m],
    );
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut converged = false;
    for step in 0..=SQUARE_REFINE {
        // w(a), J(w), and the gradient certificate.
        d.adjoint(&a, &mut ga);
        for k in 0..p {
            w[k] = -ga[k] / lambda;
        }
        let j = objective_grad(d, Surrogate::Square, lambda, &w, &mut s, &mut gs, &mut g);
        work += 2.0 * unit;
        if best.as_ref().is_none_or(|(bj, _)| j < *bj) {
            best = Some((j, w.clone()));
        }
        if dot(&g, &g) / (2.0 * lambda) <= tol * j {
            best = Some((j, w.clone()));
            converged = true;
            break;
        }
        if step == SQUARE_REFINE || products(work + solve_work + 2.0 * unit, unit) > budget {
            break;
        }
        // Refinement: res = 1 - N a, where A A^T a / lambda = -s.
        for k in 0..m {
            res[k] = if losses[k] > 0.0 {
                1.0 + s[k] - dg[k] * a[k]
            } else {
                0.0
            };
        }
        d.kkt_solve(&kkt, &res, &mut da);
        work += solve_work;
        for (ak, dk) in a.iter_mut().zip(&da) {
            *ak += dk;
        }
    }
    let (objective, w) = best.unwrap_or((f64::INFINITY, w));
    Solution {
        w,
        objective,
        iterations: products(work, unit),
        converged,
        dual: Vec::new(),
    }
}

/// Huber-smoothed hinge: `h_mu(u) = 0 (u <= 0), u^2 / (2 mu) (0 < u < mu), u - mu/2 (u >= mu)`
/// at `u = 1 + t`; its derivative is `clip(u / mu, 0, 1)`.
#[inline]
fn huber_d(u: f64, mu: f64) -> f64 {
    (u / mu).clamp(0.0, 1.0)
}

/// Newton-CG with continuation on the smoothed hinge, stopped by the hinge duality gap.
///
/// At the current `w` with `a = l h_mu'(1 + s)` and `g = lambda w + A^T a` (the smoothed
/// gradient), the hinge gap splits exactly as
/// `J(w) - D(a) = sum_ij [l_ij (1 + s_ij)_+ - a_ij (1 + s_ij)] + ||g||^2 / (2 lambda)`:
/// the first part is the smoothing bias, the second the distance to the smoothed optimum.
/// When the bias dominates, `mu` is divided by 10; otherwise a Newton step is taken (inner
/// PCG to relative residual 0.1, then an exact line search on the piecewise-quadratic
/// objective along the step). It starts from a rough square-surrogate solution at
/// `mu = 0.1`, and gives up (not converged) after 10 steps without progress in the hinge
/// objective, which is where rounding puts a floor under the gap, or after
/// [`NEWTON_PROBE`] products when its gap has never been below the objective.
/// The second value says whether it gave up by that last rule (ADMM then takes over, as
/// from a run that used its budget).
fn newton_hinge<D: Design>(d: &D, lambda: f64, opts: &SolverOpts) -> (Solution, bool) {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let losses = d.losses();
    // Start from the square-surrogate solution (a few CG steps): it already pushes the
    // scores of lossy pairs towards -1, where the hinge wants them.
    let mut w = pcg_square(
        d,
        lambda,
        &SolverOpts {
            tol: 1e-2,
            max_iter: 50,
            ..*opts
        },
    )
    .w;
    let mut s = vec![0.0; m];
    d.scores(&w, &mut s);
    let mut a = vec![0.0; m];
    let mut ga = vec![0.0; p];
    let mut g = vec![0.0; p];
    let mut c = vec![0.0; m];
    let mut q = vec![0.0; m];
    let mut mu: f64 = 0.1;
    let mut best_w = w.clone();
    let mut best = f64::INFINITY;
    let mut hv = 0;
    let mut converged = false;
    let mut stall = 0;
    // The lowest gap so far relative to the objective (see NEWTON_PROBE).
    let mut lowest = f64::INFINITY;
    let mut hopeless = false;
    loop {
        // Dual point, gradient, objective and gap at w.
        let mut hinge = 0.0;
        let mut bias = 0.0;
        for k in 0..m {
            let l = losses[k];
            if l == 0.0 {
                a[k] = 0.0;
                continue;
            }
            let u = 1.0 + s[k];
            a[k] = l * huber_d(u, mu);
            hinge += l * u.max(0.0);
            bias += l * u.max(0.0) - a[k] * u;
        }
        d.adjoint(&a, &mut ga);
        for k in 0..p {
            g[k] = ga[k] + lambda * w[k];
        }
        let primal = hinge + 0.5 * lambda * dot(&w, &w);
        if primal < best * (1.0 - 1e-10) {
            best = primal;
            best_w.copy_from_slice(&w);
            stall = 0;
        } else {
            stall += 1;
        }
        // The gap J(w) - D(a) in its cancellation-free split (see `hinge_gap`).
        let opt_part = dot(&g, &g) / (2.0 * lambda);
        let gap = bias + opt_part;
        if gap <= opts.tol * primal.abs().max(f64::MIN_POSITIVE) {
            converged = true;
            break;
        }
        lowest = lowest.min(gap / primal.abs().max(f64::MIN_POSITIVE));
        if hv >= opts.max_iter || stall > 10 {
            break;
        }
        if hv >= NEWTON_PROBE && lowest > 1.0 {
            hopeless = true;
            break;
        }
        if bias >= opt_part && mu > 1e-12 {
            mu /= 10.0;
            stall = 0;
            continue;
        }
        // Newton step: (A^T C A + lambda I) step = -g, C = l / mu on the quadratic band.
        for k in 0..m {
            let u = 1.0 + s[k];
            c[k] = if losses[k] != 0.0 && u > 0.0 && u < mu {
                losses[k] / mu
            } else {
                0.0
            };
        }
        let minus_g: Vec<f64> = g.iter().map(|v| -v).collect();
        let target = 0.01 * dot(&g, &g);
        let budget = (opts.max_iter - hv).clamp(1, 50);
        let (step, used, _) = pcg(d, &c, lambda, &minus_g, budget, |_, rr, _| rr <= target);
        hv += used.max(1);
        d.scores(&step, &mut q);
        let t = line_search(
            losses,
            &s,
            &q,
            mu,
            lambda,
            dot(&w, &step),
            dot(&step, &step),
        );
        if t <= 0.0 {
            if mu <= 1e-12 {
                break;
            }
            mu /= 10.0;
            continue;
        }
        for k in 0..p {
            w[k] += t * step[k];
        }
        // Recompute scores exactly rather than accumulating s += t q.
        d.scores(&w, &mut s);
    }
    let objective = objective(d, Surrogate::Hinge, lambda, &best_w, &mut s);
    let solution = Solution {
        w: best_w,
        objective,
        iterations: hv,
        converged,
        dual: if converged { a } else { Vec::new() },
    };
    (solution, hopeless)
}

/// Products [`active_set_then`] gives the active-set method ([`active_set_hinge`], phi(x):
/// warm-started fits, and cold ones on a singular Gram matrix) before block ascent takes
/// over from its duals or the rest of the chain from scratch.
pub(crate) const ACTIVE_SET_BUDGET: usize = 250;

/// Hessian-vector products Newton-CG gets before [`hinge_fast`] hands over to ADMM.
const NEWTON_BUDGET: usize = 300;

/// Hessian-vector products after which Newton-CG gives up when its gap has never fallen
/// below the objective itself: it has not found the smoothed optimum's basin. Where it
/// certifies (cases A and B, traced) the gap is below the objective within 40 products; on
/// cases C and D, where it never certifies, the gap stays far above it through all 300
/// (385-453 times on D at lambda >= 10, about 2,000 times on C at lambda = 1), and ADMM,
/// block ascent or the interior-point method certify instead. (It also fires on some fits
/// of A and B where Newton-CG did not certify either.) Version 17 probed at 100; 50 keeps
/// a margin over the 40 and cut D's level 1 from 33.4 to 30.5 s (version 20).
const NEWTON_PROBE: usize = 50;

/// Products ADMM gets before [`hinge_fast`] hands over to block ascent (phi(x)) or the
/// interior-point method: ADMM certifies quickly at large lambda or not at all (on case C's
/// features at lambda <= 1 it does not within thousands), while one interior-point
/// iteration at case C's size costs a few hundred products.
const ADMM_BUDGET: usize = 700;

/// The fast hinge solver, a chain of methods that all stop on the same certified duality
/// gap, each taking over when the one before runs out of its budget or gives up early
/// (Newton-CG after [`NEWTON_PROBE`] products without finding its basin, ADMM when stalled
/// or when its rate cannot reach the tolerance in its budget, block ascent when its rate is
/// hopeless). On phi(x) the first stage is block ascent from zero when the Gram matrix is
/// invertible, and otherwise the primal-dual active-set method ([`active_set_hinge`], up to
/// [`ACTIVE_SET_BUDGET`] products), exact in a few cheap iterations when most pairs end at
/// the hinge's kink (small lambda); see [`active_set_then`] for what follows each. The
/// chain proper is Newton-CG
/// ([`newton_hinge`], up to [`NEWTON_BUDGET`] products), ADMM ([`admm_hinge`]) from
/// Newton's best point (up to [`ADMM_BUDGET`]), on phi(x) dual block coordinate ascent
/// ([`bcd_hinge`], up to [`BCD_BUDGET`]), and the interior-point method (`ipm_hinge`)
/// with the rest of `opts.max_iter`. Newton is quick when few pairs sit on the hinge's
/// kink at the optimum; when most do (large lambda), the smoothed Newton systems grow
/// ill-conditioned as `mu -> 0`, while ADMM's steps stay exact and cheap; block ascent's
/// passes cost the same however many pairs end at the kink (small lambda); the
/// interior-point method's cost does not depend on the conditioning at all.
/// With `path` (a fit of [`solve_from_path`]), a cold interior-point start becomes the
/// path's central point.
fn hinge_fast<D: Design>(
    d: &D,
    lambda: f64,
    opts: &SolverOpts,
    path: Option<&mut LambdaPath>,
) -> Solution {
    let Some(env) = d.as_env() else {
        return hinge_chain(d, lambda, opts, true, path);
    };
    active_set_then(d, env, lambda, opts, None, path)
}

/// The fast hinge solver on phi(x) from the feasible duals `start` of a related problem
/// (`solve_from`): the active-set method from them first (from a start whose split is
/// the optimum's it lands on the optimum in one step; it stops at once where its steps
/// would cost too much), then the end of the cold chain from its duals (`bcd_then_ipm`:
/// dual block ascent, which gives up early when its rate is hopeless, then the
/// interior-point method from the best duals so far, `ipm_hinge_from`). Newton-CG and
/// ADMM, which start from primal points, are left out: a good dual start is what they
/// would lack.
fn hinge_warm<D: Design>(
    d: &D,
    env: &EnvDesign,
    lambda: f64,
    opts: &SolverOpts,
    start: &[f64],
    path: Option<&mut LambdaPath>,
) -> Solution {
    // Clipped into the box (a start from other losses, or rounding, could leave it).
    let losses = d.losses();
    let start: Vec<f64> = start
        .iter()
        .zip(losses)
        .map(|(&a, &l)| if l > 0.0 { a.clamp(0.0, l) } else { 0.0 })
        .collect();
    active_set_then(d, env, lambda, opts, Some(&start), path)
}

/// The hinge solver on phi(x) from `start` (a warm start) or from 0 (cold).
///
/// A cold fit on an invertible Gram matrix starts with block ascent from zero, for up to
/// [`BCD_FIRST_BUDGET`] products: its periodic active-set jumps do what the active set's
/// first steps would. When it does not certify, the Newton-CG chain ([`hinge_chain`])
/// follows without a second block ascent.
///
/// Otherwise the active-set method runs first ([`active_set_hinge`]). When it does not
/// certify, what follows depends on the start:
/// - a warm start, or a cold one that left most pairs at the kink: block ascent from its
///   duals, then the interior-point method (`bcd_then_ipm`; a warm fit's from the best
///   duals so far);
/// - any other cold start (a singular Gram matrix, where only the active set's free-pair
///   face solve exists): the chain ([`hinge_chain`]).
///
/// Measured on the paper-size artifacts (hinge products of the lambdas tables, levels
/// 1 / 2 / 3; every fit certified, the same reports except product counts):
///
/// | case | what followed the active set | products |
/// |---|---|---|
/// | D | the chain (version 25) | 6,828 / 10,843 / 9,791 |
/// | D | block ascent from the active set's duals, then the chain (version 26) | 6,272 / 6,692 / 6,054 |
/// | D | no active set: block ascent from zero first (version 27) | 5,107 / 4,710 / 3,820 |
///
/// On C, levels 2 and 3 (level 1, with a singular Gram matrix, unchanged) took 26,321 /
/// 16,413 with version 25, 28,003 / 17,973 with version 26 and 27,538 / 19,944 with
/// version 27; they are cheap products there (levels 2 and 3 took 17-19 and 6-7 s).
///
/// A fit whose `path` holds a [`Central`] point it can start from (a larger lambda's on a
/// level's path, or a fold's full fit's) goes from the active set straight to the
/// interior-point method from that point: the point is there only because an earlier fit
/// of the path ended in the interior-point method from its cold or central start, after
/// the first-order stages had failed, and at a smaller lambda (or on a fifth fewer
/// environments) they fail again. On C's level 1 (traced with `train_level` version 32,
/// before this rule) they did at every such fit, in 0.64-0.75 s each along the path
/// (Newton-CG, ADMM and block ascent, about 260 products) and 0.43-0.51 s in each fold
/// fit (block ascent, about 210), and the interior-point method then started from the
/// same point.
fn active_set_then<D: Design>(
    d: &D,
    env: &EnvDesign,
    lambda: f64,
    opts: &SolverOpts,
    start: Option<&[f64]>,
    path: Option<&mut LambdaPath>,
) -> Solution {
    let to_ipm = path
        .as_ref()
        .is_some_and(|p| p.start_for(d, lambda).is_some());
    if !to_ipm && start.is_none() && env.inverse_gram().is_some() {
        let budget = opts.max_iter.min(BCD_FIRST_BUDGET);
        let bcd = bcd_hinge(env, lambda, opts.tol, budget, None);
        if bcd.converged || bcd.iterations >= opts.max_iter {
            return bcd;
        }
        let rest = SolverOpts {
            max_iter: opts.max_iter - bcd.iterations,
            ..*opts
        };
        return hand_over(bcd, hinge_chain(d, lambda, &rest, false, path));
    }
    let budget = opts.max_iter.min(ACTIVE_SET_BUDGET);
    let run = active_set_hinge(env, lambda, opts.tol, budget, start);
    let act = run.solution;
    if act.converged || act.iterations >= opts.max_iter {
        return act;
    }
    let warm = start.is_some();
    if to_ipm {
        return then_ipm(d, lambda, opts, act, warm, path);
    }
    if warm || run.free_fraction >= ACTIVE_SET_INTERPOLATING {
        // Most pairs at the kink (cold): block ascent with jumps from the active set's duals.
        return bcd_then_ipm_path(d, lambda, opts, act, (Some(&run.a), warm), path);
    }
    let rest = SolverOpts {
        max_iter: opts.max_iter - act.iterations,
        ..*opts
    };
    hand_over(act, hinge_chain(d, lambda, &rest, true, path))
}

/// [`hinge_fast`] without its active-set stage: Newton-CG, ADMM, block ascent (phi(x); left
/// out without `with_bcd`) and the interior-point method, each from the best point of the
/// ones before.
fn hinge_chain<D: Design>(
    d: &D,
    lambda: f64,
    opts: &SolverOpts,
    with_bcd: bool,
    path: Option<&mut LambdaPath>,
) -> Solution {
    let (newton, hopeless) = newton_hinge(
        d,
        lambda,
        &SolverOpts {
            max_iter: opts.max_iter.min(NEWTON_BUDGET),
            ..*opts
        },
    );
    if newton.converged {
        return newton;
    }
    let mut best = newton;
    // ADMM keeps the best point it has seen, starting from Newton's, so it is never worse.
    // Newton also stops early when rounding puts a floor under its gap (tiny lambda); ADMM
    // cannot do better there, so it takes over only from a Newton run that used its budget
    // or gave up as hopeless.
    if (best.iterations >= NEWTON_BUDGET || hopeless) && best.iterations < opts.max_iter {
        let mut admm = admm_hinge(
            d,
            lambda,
            opts.tol,
            (opts.max_iter - best.iterations).min(ADMM_BUDGET),
            &best.w,
        );
        admm.iterations += best.iterations;
        best = admm;
        if best.converged {
            return best;
        }
    }
    if with_bcd {
        bcd_then_ipm_path(d, lambda, opts, best, (None, false), path)
    } else {
        then_ipm(d, lambda, opts, best, false, path)
    }
}

/// The end of both hinge chains, after `best`: on the Env design dual block coordinate
/// ascent (cheap passes, whatever the number of pairs at the kink; from `start` when
/// given), then the interior-point method, which certifies where the first-order methods
/// ran out, within the rest of the budget (and at most IPM_MAX_ITERS iterations), from
/// the best stage's duals with `warm_ipm` (a warm-started fit, [`hinge_warm`]) or when
/// their certificate is already within [`IPM_WARM_GAP`] ([`close_duals`]), else from its
/// cold start.
#[cfg(test)]
pub(crate) fn bcd_then_ipm<D: Design>(
    d: &D,
    lambda: f64,
    opts: &SolverOpts,
    best: Solution,
    start: Option<&[f64]>,
    warm_ipm: bool,
) -> Solution {
    bcd_then_ipm_path(d, lambda, opts, best, (start, warm_ipm), None)
}

/// `bcd_then_ipm` in a fit of [`solve_from_path`].
fn bcd_then_ipm_path<D: Design>(
    d: &D,
    lambda: f64,
    opts: &SolverOpts,
    mut best: Solution,
    (start, warm_ipm): (Option<&[f64]>, bool),
    path: Option<&mut LambdaPath>,
) -> Solution {
    if let Some(env) = d.as_env() {
        if best.iterations < opts.max_iter {
            let budget = (opts.max_iter - best.iterations).min(BCD_BUDGET);
            best = hand_over(best, bcd_hinge(env, lambda, opts.tol, budget, start));
            if best.converged {
                return best;
            }
        }
    }
    then_ipm(d, lambda, opts, best, warm_ipm, path)
}

/// The interior-point end of `bcd_then_ipm`, after `best`. A start that would be cold
/// is the central point of `path` when it has one from a larger lambda, and a cold or
/// central-started run leaves its own there.
fn then_ipm<D: Design>(
    d: &D,
    lambda: f64,
    opts: &SolverOpts,
    mut best: Solution,
    warm_ipm: bool,
    path: Option<&mut LambdaPath>,
) -> Solution {
    if best.iterations >= opts.max_iter {
        return best;
    }
    let central = path.as_ref().and_then(|p| p.start_for(d, lambda));
    // A warm-started fit (a fold's) takes the central point over its start's duals; a
    // cold one takes its stages' duals when they are close, else the central point.
    let start = match central {
        Some(c) if warm_ipm => IpmStart::Central(c),
        _ if !best.dual.is_empty() && (warm_ipm || close_duals(d, lambda, &mut best)) => {
            IpmStart::Duals(&best.dual)
        }
        Some(c) => IpmStart::Central(c),
        None => IpmStart::Cold,
    };
    let budget = opts.max_iter.saturating_sub(best.iterations);
    let (ipm, central) = ipm_run(d, lambda, opts.tol, budget, start);
    if let Some(p) = path {
        p.keep(central);
    }
    hand_over(best, ipm)
}

/// The relative duality gap below which a cold fit's interior-point method starts from the
/// duals of the stages before it (`ipm_hinge_from`) instead of its cold start. Chosen on
/// case C's level-1 hinge fits (`train_levels` on C's paper-size artifacts): there the
/// duals that block ascent hands over have a relative gap of 0.996-1.009 at lambda <= 1,
/// 0.099 at 10 and 0.002 at 100, and starting from them took 7,519, 3,995 and 4,417
/// interior-point-chain products at lambda = 1, 10 and 100 against 8,955, 7,233 and 6,961
/// from the cold start, but 20,881, 16,912 and 13,657 against 17,207, 13,984 and 11,490 at
/// lambda = 0.001, 0.01 and 0.1. A gap of half the objective separates the two. (Those
/// cold figures are the old cold start's; against [`IPM_COLD_SHIFT`]'s, which took 15,178,
/// 12,612, 10,095, 7,905, 5,824 and 4,843 at lambda = 0.001 .. 100, the rule still picks
/// the cheaper start everywhere but at lambda = 1, where the warm one is 5% cheaper.)
const IPM_WARM_GAP: f64 = 0.5;

/// Whether `best`'s duals are certified within [`IPM_WARM_GAP`] of its primal point `w(a)`
/// (one product pair, counted in `best.iterations`).
pub(crate) fn close_duals<D: Design>(d: &D, lambda: f64, best: &mut Solution) -> bool {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let (mut ga, mut w, mut s) = (vec![0.0; p], vec![0.0; p], vec![0.0; m]);
    let (primal, gap) = dual_certificate(d, lambda, &best.dual, &mut ga, &mut w, &mut s);
    best.iterations += 1;
    gap <= IPM_WARM_GAP * primal
}

/// The primal point of a dual-feasible `a` (`0 <= a <= l`): `w = -A^T a / lambda` (into `w`,
/// with `ga = A^T a`), its scores (into `s`), `J(w)` and the certified gap
/// `sum_k [l_k (1 + s_k)_+ - a_k (1 + s_k)]` over the pairs with a positive loss, which is
/// exactly `J(w) - D(a)` here (`lambda w + A^T a = 0`, see [`hinge_gap`]). One product pair.
pub(crate) fn dual_certificate<D: Design>(
    d: &D,
    lambda: f64,
    a: &[f64],
    ga: &mut [f64],
    w: &mut [f64],
    s: &mut [f64],
) -> (f64, f64) {
    d.adjoint(a, ga);
    for (wk, gk) in w.iter_mut().zip(ga.iter()) {
        *wk = -gk / lambda;
    }
    d.scores(w, s);
    let losses = d.losses();
    let (mut hinge, mut gap) = (0.0, 0.0);
    for k in 0..s.len() {
        if losses[k] > 0.0 {
            let u = 1.0 + s[k];
            hinge += losses[k] * u.max(0.0);
            gap += losses[k] * u.max(0.0) - a[k] * u;
        }
    }
    (hinge + 0.5 * lambda * dot(w, w), gap)
}

/// The next stage of a solver chain, started after `best` used `best.iterations` products:
/// its iterations count on from there, and it replaces `best` when it certifies or does
/// better (every stage keeps its best point, so the chain never gets worse).
fn hand_over(best: Solution, mut next: Solution) -> Solution {
    next.iterations += best.iterations;
    if next.converged || next.objective < best.objective {
        next
    } else {
        Solution {
            iterations: next.iterations,
            ..best
        }
    }
}

/// Epochs between two active-set jumps of [`bcd_hinge`] (a multiple of [`BCD_CHECK`]).
const BCD_JUMP_EVERY: usize = 20;

/// Epochs between two certificates of [`bcd_hinge`] (each costs one product pair).
const BCD_CHECK: usize = 10;

/// Products [`hinge_fast`] gives [`bcd_hinge`] before the interior-point method takes over
/// with what is left of the cap. On case D's level-1 problem every fit it takes over
/// certifies within 2,695 products in all (Newton-CG's and ADMM's included); on case C's
/// it had not certified after 10,000 of its own at lambda <= 100.
const BCD_BUDGET: usize = 10_000;

/// Products a cold fit's block ascent gets on an invertible Gram matrix before the
/// Newton-CG chain takes over ([`active_set_then`]). Where block ascent converges it
/// finishes well within it (on case D at paper size, `train_level` version 26, all 43
/// such fits after the active set certified within 875 products in all), and where it
/// crawls (case C's levels 2 and 3 at lambda = 1 to 100, up to 1,839) the chain, which
/// certifies those in a few hundred, takes over sooner. With version 26's order (after the
/// active set), C's level-2 and level-3 hinge products were 28,003 and 17,973 with 1,000,
/// against 29,068 and 18,332 with [`BCD_BUDGET`]; 500 cut one of D's level-1 fits, which
/// the chain then took to 35,205 products for the level (6,272 with 1,000).
pub(crate) const BCD_FIRST_BUDGET: usize = 1000;

/// Passes after which [`bcd_hinge`] extrapolates its gap's linear rate over the last half of
/// them (at most a quarter of its budget) and stops when the target is out of the budget's
/// reach. Early passes are slow while the bounds settle: on case D (bias 42, lambda 0.001)
/// a probe at 200 passes handed to the interior-point method (24,138 products in all) a
/// fit that block ascent certifies in 2,355 products in all with the probe at 1,000.
const BCD_PROBE: usize = 1000;

/// Passes after which [`bcd_hinge`] also stops, before [`BCD_PROBE`], when its gap's linear
/// rate over about the last half of the passes so far needs more than [`BCD_HOPELESS`] times the
/// passes already spent to reach the target. Measured (train_level version 13): on case D's
/// paper-size run (80 hinge fits, both biases and the fold fits) that ratio never exceeded
/// 2.61 from pass 100 on, and every fit certified within 862 products of block ascent; on
/// case C's level-1 problem at lambda = 1 it was 8.3 at pass 100 and 7.5 at pass 200, and
/// block ascent spent 1,100-2,431 products (16-35 s) without certifying at every lambda
/// <= 100 before the interior-point method certified.
const BCD_EARLY: usize = 100;

/// See [`BCD_EARLY`].
const BCD_HOPELESS: f64 = 4.0;

/// Dual block coordinate ascent for the hinge on the Env design: the per-example
/// decomposition of multi-class SVM duals (Keerthi et al. 2008's sequential dual method),
/// with the centring over elements solved exactly inside each block.
///
/// The dual of eq. (16a) is `max D(a) = sum a - lambda/2 ||U(a)||^2` over `0 <= a_ij <= l_ij`
/// with `u_j(a) = -(1/lambda) sum_i (a_ij - abar_i) z_i` (`abar_i` the mean over elements).
/// Changing only environment i's duals by `delta` changes D by exactly
///   `sum_j delta_j (1 + s_ij) - (q/2) sum_j (delta_j - mean(delta))^2`,  `q = ||z_i||^2 / lambda`
/// (the scores `s_ij = u_j . z_i` sum to zero over j). Its maximiser over the box is
/// `delta_j = clip(t + (1 + s_ij) / q, -a_ij, l_ij - a_ij)` where `t = mean_j delta_j`, a
/// monotone one-dimensional equation ([`bcd_block`]). One pass over all environments (in a
/// fresh seeded random order each time) costs one product pair (`s_i = U z_i` and the
/// rank-one update of U), computed in batches of [`BCD_BATCH`] environments
/// ([`bcd_batch`]) with the same scores a one-by-one pass sees. The
/// ascent is monotone and converges linearly (Luo and Tseng 1992); unlike the interior-point
/// method its cost per pass does not grow with the number of pairs at the hinge's kink,
/// which is what makes small lambda cheap. Every [`BCD_CHECK`] passes, U is recomputed
/// from `a` (no drift) and the certified gap `sum_k [l_k (1 + s_k)_+ - a_k (1 + s_k)]`
/// (exact, as `lambda U + A^T a = 0`) is compared with `tol * J(U)`. Every
/// [`BCD_JUMP_EVERY`] passes the ascent also tries the active-set jump (`active_set.rs`):
/// the dual's optimum on the face of the current split, taken along the projection arc
/// when it raises the dual (in a development trace on case D's level-1 problem at lambda =
/// 0.1, block ascent after Newton-CG and ADMM, the jump at pass 40 took the relative gap
/// from 9.0e-3 to 1.1e-10). `start` is a feasible dual point to start from (default 0).
pub(crate) fn bcd_hinge(
    d: &EnvDesign,
    lambda: f64,
    tol: f64,
    budget: usize,
    start: Option<&[f64]>,
) -> Solution {
    let (n, l, r) = (d.n, d.l, d.r);
    let (m, p) = (n * l, l * r);
    let unit = 2.0 * (n * l * r) as f64;
    let (mut ga, mut w, mut sc) = (vec![0.0; p], vec![0.0; p], vec![0.0; m]);
    // From the given feasible duals (their U costs one product pair), or from 0.
    let mut a = vec![0.0; m];
    let mut work = 0.0;
    if let Some(a0) = start {
        a.copy_from_slice(a0);
        let (primal, gap) = dual_certificate(d, lambda, &a, &mut ga, &mut w, &mut sc);
        work += unit;
        if gap <= tol * primal.abs().max(f64::MIN_POSITIVE) {
            // The start is already certified (a warm start from a nearby optimum).
            return Solution {
                w,
                objective: primal,
                iterations: products(work, unit),
                converged: true,
                dual: a,
            };
        }
    }
    // U (`l x r`) kept packed for the product kernel (as the B of the batches' scores
    // `Z_b U^T`, and updated in that layout), so that no batch packs it again.
    let mut u = PackedB::new(&w, l, r, r);
    let mut best_w = vec![0.0; p];
    let mut best = objective(d, Surrogate::Hinge, lambda, &best_w, &mut sc);
    let mut scratch = BatchScratch::new(l, r);
    // Environments with a zero feature vector cannot move their duals' scores: left out.
    let mut order: Vec<usize> = (0..n).filter(|&i| d.gram[i * n + i] > 0.0).collect();
    let mut rng = SplitMix64::new(0x6c70_6263_6400_0001);
    let mut face = vec![0.0; m];
    let mut converged = false;
    let mut epoch = 0usize;
    // The lowest gap seen at each certificate, and when to start extrapolating it: after
    // BCD_PROBE passes, or a quarter of a smaller budget (so that the interior-point method
    // keeps most of a small cap).
    let mut gaps: Vec<f64> = Vec::new();
    let probe = (BCD_PROBE.min(budget / 4) / (2 * BCD_CHECK)).max(1) * 2 * BCD_CHECK;
    while products(work + 2.0 * unit, unit) <= budget && !order.is_empty() {
        for k in (1..order.len()).rev() {
            let j = (rng.next_u64() % (k as u64 + 1)) as usize;
            order.swap(k, j);
        }
        for batch in order.chunks(BCD_BATCH) {
            bcd_batch(d, lambda, batch, &mut a, &mut u, &mut scratch);
        }
        epoch += 1;
        work += unit;
        if epoch.is_multiple_of(BCD_CHECK) {
            // U from a exactly (A^T is centred, so no drift), J(U) and the gap.
            let (mut primal, mut gap) = dual_certificate(d, lambda, &a, &mut ga, &mut w, &mut sc);
            work += unit;
            // The active-set jump: the dual's optimum on the face of the current split,
            // taken when it raises the dual (see active_set.rs).
            if epoch.is_multiple_of(BCD_JUMP_EVERY) {
                let max = ACTIVE_SET_MAX_STEP * unit;
                if let Some((spent, _)) = face_target(d, lambda, &a, &sc, max, &mut face) {
                    work += spent;
                    let point = (&mut a[..], &mut w[..], &mut sc[..]);
                    let dual = primal - gap;
                    if let Some(pg) = projected_search(d, lambda, point, &face, dual, 1, &mut work)
                    {
                        (primal, gap) = pg;
                    }
                }
            }
            if primal < best {
                best = primal;
                best_w.copy_from_slice(&w);
            }
            u.repack(&w, r);
            let target = tol * primal.abs().max(f64::MIN_POSITIVE);
            if gap <= target {
                best = primal;
                best_w.copy_from_slice(&w);
                converged = true;
                break;
            }
            // Give up early when the gap's recent linear rate would not reach the target
            // within the budget (the interior-point method then takes over).
            let low = gaps.last().map_or(gap, |&g: &f64| g.min(gap));
            gaps.push(low);
            // Passes still needed at the gap's linear rate over the last `back` checks.
            let needed = |back: usize| {
                steps_to_reach(gaps[gaps.len() - 1 - back], low, back * BCD_CHECK, target)
            };
            // Early: out of reach when that rate, over about the last half of the passes,
            // needs many more passes than were spent.
            if epoch >= BCD_EARLY
                && epoch < probe
                && needed(epoch / 2 / BCD_CHECK) > BCD_HOPELESS * epoch as f64
            {
                break;
            }
            if epoch >= probe {
                let per_epoch = 1.0 + 1.0 / BCD_CHECK as f64;
                let rest = needed(probe / 2 / BCD_CHECK) * per_epoch;
                if products(work + rest * unit, unit) > budget {
                    break;
                }
            }
        }
    }
    Solution {
        w: best_w,
        objective: best,
        iterations: products(work, unit),
        converged,
        dual: a,
    }
}

/// Environments [`bcd_hinge`] visits per batch: their blocks are solved one after the
/// other exactly as in a plain pass, but `U` is read for all their scores at once and
/// updated once per batch (two products through the register-tiled kernel instead of a
/// matrix-vector pass and a rank-one update per environment, which read and write all of
/// `U` each time).
const BCD_BATCH: usize = 16;

/// Buffers of [`bcd_batch`].
struct BatchScratch {
    /// The batch's feature rows, `b x r`.
    zb: Vec<f64>,
    /// `z_q . u_j` for the batch at its start, `b x l` (row q: environment q's scores).
    gb: Vec<f64>,
    /// The batch's updates of `U`, `l x b` (column q: environment q's centred step / -lambda).
    cb: Vec<f64>,
    /// One environment's `z_q . z_i` for the earlier environments q of the batch.
    kq: Vec<f64>,
    g: Vec<f64>,
    delta: Vec<f64>,
}

impl BatchScratch {
    fn new(l: usize, r: usize) -> Self {
        let b = BCD_BATCH;
        BatchScratch {
            zb: vec![0.0; b * r],
            gb: vec![0.0; b * l],
            cb: vec![0.0; l * b],
            kq: vec![0.0; b],
            g: vec![0.0; l],
            delta: vec![0.0; l],
        }
    }
}

/// One batch of [`bcd_hinge`]'s pass: for each environment of `batch` in turn, its block's
/// exact maximiser ([`bcd_block`]) at the scores `U z_i` that every earlier environment's
/// update has moved, then `U += C Z_b` for the whole batch. The scores are exact: those of
/// `U` at the batch's start plus, for each earlier environment q of the batch, its update
/// column times `z_q . z_i` (the design's Gram matrix). `U` stays packed throughout
/// ([`packed_add_nn`]); its values are those a row-major `U` would hold, bit for bit.
fn bcd_batch(
    d: &EnvDesign,
    lambda: f64,
    batch: &[usize],
    a: &mut [f64],
    u: &mut PackedB,
    s: &mut BatchScratch,
) {
    let (l, r, b) = (d.l, d.r, batch.len());
    for (q, &i) in batch.iter().enumerate() {
        s.zb[q * r..(q + 1) * r].copy_from_slice(&d.z[i * r..(i + 1) * r]);
    }
    let zb = &s.zb[..b * r];
    let gb = &mut s.gb[..b * l];
    gb.fill(0.0);
    gemm_nt_acc_op(
        (b, l, r),
        1.0,
        Operand::Rows(zb, r),
        Operand::Packed(u, 0),
        (gb, l),
    );
    let cb = &mut s.cb[..l * b];
    let mut moved_any = false;
    for (q, &i) in batch.iter().enumerate() {
        let gram_i = &d.gram[i * d.n..(i + 1) * d.n];
        for (k, &e) in s.kq.iter_mut().zip(&batch[..q]) {
            *k = gram_i[e];
        }
        let kq = &s.kq[..q];
        let gq = &gb[q * l..(q + 1) * l];
        for j in 0..l {
            let row = &cb[j * b..j * b + q];
            s.g[j] = 1.0 + gq[j] + dot(row, kq);
        }
        let qi = gram_i[i] / lambda;
        let ai = &mut a[i * l..(i + 1) * l];
        let losses = &d.losses[i * l..(i + 1) * l];
        if bcd_block(&s.g, ai, losses, qi, &mut s.delta) {
            moved_any = true;
            let mean = s.delta.iter().sum::<f64>() / l as f64;
            for j in 0..l {
                ai[j] += s.delta[j];
                cb[j * b + q] = -(s.delta[j] - mean) / lambda;
            }
        } else {
            for j in 0..l {
                cb[j * b + q] = 0.0;
            }
        }
    }
    if moved_any {
        packed_add_nn(u, b, (cb, b), (zb, r));
    }
}

/// The exact maximiser of one environment's block of [`bcd_hinge`]: with `g_j = 1 + s_ij`,
/// `delta_j = clip(t + g_j / q, -a_j, l_j - a_j)` and `t = mean_j delta_j`. The sum of the
/// clipped values minus `l t` is piecewise linear, non-increasing in t and changes sign on
/// `[mean(-a), mean(l - a)]`; Newton steps on its pieces, safeguarded by that bracket,
/// find the root. Returns false when nothing moves.
fn bcd_block(g: &[f64], a: &[f64], losses: &[f64], q: f64, delta: &mut [f64]) -> bool {
    let l = g.len();
    let lf = l as f64;
    let clip = |t: f64, j: usize| -> f64 {
        if losses[j] > 0.0 {
            (t + g[j] / q).clamp(-a[j], losses[j] - a[j])
        } else {
            0.0
        }
    };
    // h(t) = sum_j clip_j(t) - l t and its slope (free count - l) on the piece through t.
    let h = |t: f64| -> (f64, f64) {
        let (mut sum, mut free) = (0.0, 0.0);
        for j in 0..l {
            if losses[j] > 0.0 {
                let v = t + g[j] / q;
                if v <= -a[j] {
                    sum -= a[j];
                } else if v >= losses[j] - a[j] {
                    sum += losses[j] - a[j];
                } else {
                    sum += v;
                    free += 1.0;
                }
            }
        }
        (sum - lf * t, free - lf)
    };
    let (mut lo, mut hi) = (0.0, 0.0);
    for j in 0..l {
        if losses[j] > 0.0 {
            lo -= a[j];
            hi += losses[j] - a[j];
        }
    }
    // The root lies in [mean(-a), mean(l - a)]; h is piecewise linear and non-increasing,
    // so Newton steps on its pieces, kept inside the bracket (else bisection), end on the
    // root's piece after a few steps.
    let (mut lo, mut hi) = (lo / lf, hi / lf);
    let mut t = 0.0_f64.clamp(lo, hi);
    for _ in 0..200 {
        let (ht, slope) = h(t);
        if ht == 0.0 {
            break;
        }
        if ht > 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let newton = if slope < 0.0 {
            t - ht / slope
        } else {
            f64::NAN
        };
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if next == t || hi - lo <= 1e-15 * hi.abs().max(lo.abs()).max(1e-300) {
            t = next;
            break;
        }
        t = next;
    }
    let mut moved = false;
    for (j, dj) in delta.iter_mut().enumerate() {
        *dj = clip(t, j);
        moved |= *dj != 0.0;
    }
    moved
}

/// ADMM's initial penalty is `rho = ADMM_RHO sqrt(lambda lbar)`, `lbar` the mean positive
/// loss. This respects the problem's scaling (`(c l, c lambda)` is `(l, lambda)` with the
/// objective times c, so rho must scale by c too). The constant comes from sweeps of rho
/// per lambda on the benchmark's problem, where the best rho grew about as the square root
/// of lambda from 10 to 1000; it sets the speed, never the answer, which the gap certifies.
/// (A rule linear in lambda did better on case C at lambda <= 0.01 but failed to certify
/// small test problems, so it was dropped.)
const ADMM_RHO: f64 = 0.013;

/// Steps still needed for a gap that fell from `earlier` to `low` over `span` steps to
/// reach `target` at that linear rate (infinite when it did not fall): the extrapolation
/// behind block ascent's and ADMM's early stops.
fn steps_to_reach(earlier: f64, low: f64, span: usize, target: f64) -> f64 {
    let rate = (low / earlier).powf(1.0 / span as f64);
    if rate < 1.0 {
        (target / low).ln() / rate.ln()
    } else {
        f64::INFINITY
    }
}

/// Products after which [`admm_hinge`] may stop as stalled or out of reach (see there).
const ADMM_PROBE: usize = 100;

/// [`admm_hinge`] is stalled when its lowest relative gap over the second half of its
/// products is above this share of the lowest over the first half. (Halving was tried
/// first and stopped a slow but steady run that certifies later, on a test problem.)
const ADMM_STALL: f64 = 0.99;

/// ADMM's over-relaxation factor (Boyd et al. 2011, section 3.4.3).
const ADMM_ALPHA: f64 = 1.6;

/// ADMM (Boyd et al. 2011, scaled form) on the split `min_{s, w} sum l (1 + s)_+ + lambda/2
/// ||w||^2` subject to `s = A w`:
/// - `s <- prox(A w - y)`: per pair, the prox of `l (1 + .)_+ / rho`, in closed form;
/// - `w <- argmin lambda/2 ||w||^2 + rho/2 ||s + y - A w||^2 = rho (lambda + rho G)^-1 A^T (s + y)`,
///   exact and elementwise because `A^T A = G` is diagonal in the design's basis
///   ([`Design::gram_diag`]); for Env the centring commutes with it;
/// - `y <- y + s - A w`.
///
/// The s-step's optimality gives `a = rho (A w - y - s)`, which lies in `[0, l]` exactly, so
/// every iterate yields a dual-feasible point and the certified gap `J(w) - D(a)` of
/// [`newton_hinge`]. Every 10 steps the gap is measured (at `w` and at the dual's primal
/// point `-A^T a / lambda`), and `rho` is rebalanced (doubled or halved when the primal and
/// dual residuals differ tenfold). It stops uncertified when the gap has stalled or when
/// its recent rate would not reach the tolerance within the budget (see the loop).
/// Iterations count products with A or `A^T` in pairs, as a Hessian-vector product does.
pub(crate) fn admm_hinge<D: Design>(
    d: &D,
    lambda: f64,
    tol: f64,
    budget: usize,
    start: &[f64],
) -> Solution {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let losses = d.losses();
    let (count, total) = losses
        .iter()
        .filter(|&&l| l > 0.0)
        .fold((0usize, 0.0), |(c, t), &l| (c + 1, t + l));
    let mut rho = ADMM_RHO * (lambda * total / count.max(1) as f64).sqrt();
    let gd = d.gram_diag();
    let hinge_at = |t: &[f64]| -> f64 {
        losses
            .iter()
            .zip(t)
            .filter(|(&l, _)| l > 0.0)
            .map(|(&l, &v)| l * (1.0 + v).max(0.0))
            .sum()
    };
    let mut w = start.to_vec();
    let mut t = vec![0.0; m];
    d.scores(&w, &mut t);
    let mut best = hinge_at(&t) + 0.5 * lambda * dot(&w, &w);
    let mut best_w = w.clone();
    // The scaled dual y = -a / rho, started from the hinge subgradient at the start.
    let mut y: Vec<f64> = (0..m)
        .map(|k| {
            if losses[k] > 0.0 && 1.0 + t[k] > 0.0 {
                -losses[k] / rho
            } else {
                0.0
            }
        })
        .collect();
    let (mut s, mut a, mut sy) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let (mut t_old, mut ga, mut wa) = (vec![0.0; m], vec![0.0; p], vec![0.0; p]);
    let mut used = 0;
    let mut converged = false;
    // The lowest relative gap so far, and its value at every check.
    let mut low = f64::INFINITY;
    let mut lows: Vec<(usize, f64)> = Vec::new();
    while used < budget {
        for k in 0..m {
            let (l, v) = (losses[k], t[k] - y[k]);
            s[k] = if l <= 0.0 || 1.0 + v < 0.0 {
                v
            } else if 1.0 + v > l / rho {
                v - l / rho
            } else {
                -1.0
            };
            a[k] = rho * (v - s[k]);
            // Over-relaxed: s_hat + y with s_hat = alpha s + (1 - alpha) A w.
            sy[k] = ADMM_ALPHA * s[k] + (1.0 - ADMM_ALPHA) * t[k] + y[k];
        }
        d.adjoint(&sy, &mut w);
        for (wk, &g) in w.iter_mut().zip(&gd) {
            *wk *= rho / (lambda + rho * g);
        }
        std::mem::swap(&mut t, &mut t_old);
        d.scores(&w, &mut t);
        for k in 0..m {
            y[k] = sy[k] - t[k];
        }
        used += 1;
        if used % 10 != 0 && used < budget {
            continue;
        }
        // Certified gaps against the dual point a, at w (t = A w) and at w_a = -A^T a / lambda.
        d.adjoint(&a, &mut ga);
        for k in 0..p {
            wa[k] = -ga[k] / lambda;
        }
        d.scores(&wa, &mut sy);
        used += 1;
        let candidates = [
            (&w, &t, hinge_gap(losses, &a, &t, lambda, &w, &ga)),
            (&wa, &sy, hinge_gap(losses, &a, &sy, lambda, &wa, &ga)),
        ];
        // A certified candidate x bounds the best point too: J(best) <= J(x).
        let mut certified = false;
        for (x, sx, gap) in candidates {
            let j = hinge_at(sx) + 0.5 * lambda * dot(x, x);
            if j < best {
                best = j;
                best_w.copy_from_slice(x);
            }
            certified |= gap <= tol * j.abs().max(f64::MIN_POSITIVE);
            low = low.min(gap / j.abs().max(f64::MIN_POSITIVE));
        }
        if certified {
            converged = true;
            break;
        }
        // Stalled: the lowest relative gap has not fallen by 1% over the second half of
        // the products so far (after ADMM_PROBE). Where ADMM certifies its gap keeps
        // falling; where it does not (case D at lambda = 0.1: between 1 and 4.6 for all
        // of its products) the rest of its budget would be wasted.
        // Out of reach: at the rate of that second half, the lowest gap would not reach
        // the tolerance within the budget (on case D at lambda = 1000 with bias 42, runs
        // that ended uncertified after all 700 products projected more than their budget
        // from 250-550 products on; the runs that certified never did).
        lows.push((used, low));
        if used >= ADMM_PROBE {
            let half = lows.iter().rev().find(|&&(u, _)| 2 * u <= used).copied();
            if let Some((half_used, half_low)) = half {
                if low > ADMM_STALL * half_low {
                    break;
                }
                let needed = steps_to_reach(half_low, low, used - half_used, tol);
                if needed.is_finite() && used as f64 + needed > budget as f64 {
                    break;
                }
            }
        }
        // Residual balancing.
        let (mut rp, mut rd) = (0.0, 0.0);
        for k in 0..m {
            rp += (s[k] - t[k]).powi(2);
            rd += (t[k] - t_old[k]).powi(2);
        }
        let (rp, rd) = (rp.sqrt(), rho * rd.sqrt());
        if rp > 10.0 * rd {
            rho *= 2.0;
            y.iter_mut().for_each(|v| *v /= 2.0);
        } else if rd > 10.0 * rp {
            rho /= 2.0;
            y.iter_mut().for_each(|v| *v *= 2.0);
        }
    }
    Solution {
        w: best_w,
        objective: best,
        iterations: used,
        converged,
        dual: a,
    }
}

/// Interior-point iterations `ipm_hinge` may take (it needs 20-40 on every problem seen).
pub(crate) const IPM_MAX_ITERS: usize = 80;

/// The cold interior-point start (see `ipm_hinge_from`): every dual in the middle of its
/// box, `a = l / 2`, and both slacks shifted by this fraction of the largest gradient
/// `|1 + s_k|` there, so that no complementarity product starts near zero. It replaces a
/// start at `a = theta l` with `theta` scaled so that the largest score of `w(a)` was 100
/// and slacks shifted by 1: at small lambda `theta` was tiny, the slacks' directions
/// (`dz = (r - z da) / a`) huge, and the first 26 of 47 iterations at lambda = 0.001 on case
/// C's level 1 took steps below 0.07 (21,769 slacks and 2,696 duals blocking a step of
/// 0.01 at the first). Products of whole level-1 hinge fits on C (`train_levels` with C's
/// artifacts) at lambda = 0.001, 0.01, 0.1 and 1 ("-": not run; measured while the old
/// start's scaling product was still computed, 2 more than the final 15,178, 12,612, 10,095
/// and 7,905 at a shift of 0.1): the old start
/// 17,208, 13,985, 11,491, 8,956; this one with a shift of 0.01: 15,864, -, -, -; 0.03: -,
/// 12,668, 11,541, 7,911; 0.1: 15,180, 12,614, 10,097, 7,907; 0.3: -, 12,990, 11,161,
/// 8,595; 1: 15,225, 13,008, 11,514, 8,626.
const IPM_COLD_SHIFT: f64 = 0.1;

/// Work in units of one product with A and one with `A^T` (how `iterations` counts).
pub(crate) fn products(work: f64, unit: f64) -> usize {
    (work / unit.max(1.0)).ceil() as usize
}

/// `x -> N x = A A^T x / lambda + dg x` on the pairs with a positive loss (the exact
/// operator whose inverse [`Design::kkt`] factors; used for iterative refinement).
pub(crate) fn kkt_apply<D: Design>(
    d: &D,
    dg: &[f64],
    lambda: f64,
    x: &[f64],
    ga: &mut [f64],
    out: &mut [f64],
) {
    d.adjoint(x, ga);
    d.scores(ga, out);
    let losses = d.losses();
    for k in 0..out.len() {
        out[k] = if losses[k] > 0.0 {
            out[k] / lambda + dg[k] * x[k]
        } else {
            0.0
        };
    }
}

/// Relative residual `||b - N x|| / ||b||` of [`kkt_solve_refined`]'s solve at or below
/// which it is not refined. On case C's level-1 hinge fit at lambda = 0.1 (`train_level`
/// version 27) the unrefined solves' residuals were 1e-15 to 3e-10 at every interior-point
/// iteration, so the refinement step bought nothing there; it costs a second solve, whose
/// passes over all the per-element inverses are memory-bound (the solves' `symv_lower` was
/// 23% of the first 70 s of C's retrain in a profile, half of it refinement).
pub(crate) const KKT_REFINE_TOL: f64 = 1e-8;

/// `N^-1 b` from the factorisation, with one step of iterative refinement against the
/// exact operator when the solve's residual is above [`KKT_REFINE_TOL`] `||b||`. Returns
/// the work in multiply-adds (`work` is [`Design::kkt_work`]'s solve and product-pair
/// counts): one solve and the residual's product pair, and one more solve when refined.
pub(crate) fn kkt_solve_refined<D: Design>(
    d: &D,
    k: &D::Kkt,
    (dg, lambda): (&[f64], f64),
    b: &[f64],
    x: &mut [f64],
    (solve_work, unit): (f64, f64),
) -> f64 {
    let (m, p) = (d.rows() * d.l(), d.dim());
    d.kkt_solve(k, b, x);
    let (mut res, mut ga) = (vec![0.0; m], vec![0.0; p]);
    kkt_apply(d, dg, lambda, x, &mut ga, &mut res);
    for (rk, bk) in res.iter_mut().zip(b) {
        *rk = bk - *rk;
    }
    if dot(&res, &res).sqrt() <= KKT_REFINE_TOL * dot(b, b).sqrt() {
        return solve_work + unit;
    }
    let mut dx = vec![0.0; m];
    d.kkt_solve(k, &res, &mut dx);
    for (xk, dk) in x.iter_mut().zip(&dx) {
        *xk += dk;
    }
    2.0 * solve_work + unit
}

/// A primal-dual interior-point method (Mehrotra's predictor-corrector, with Gondzio's
/// centrality correctors: [`gondzio_correctors`]) on the hinge dual,
/// the box-constrained QP
///   `max_a D(a) = sum a - ||A^T a||^2 / (2 lambda)`  subject to `0 <= a <= l`
/// (pairs with `l = 0` have `a = 0` and are left out). Each iteration factors the dual Newton
/// matrix `A A^T / lambda + diag(z_lo / a + z_hi / (l - a))` once ([`Design::kkt`]: per element
/// on its rows plus an `r x r` centring system for Env, `r x r` in weight space for Pair)
/// and solves with it twice, so its cost does not depend on the conditioning of the features
/// or on lambda; it needs 20-40 iterations where first-order methods need thousands of
/// products. Every iterate is strictly inside the box, so `w(a) = -A^T a / lambda` and `a`
/// give the certified gap of [`hinge_gap`], which here is exactly
/// `sum_k [l_k (1 + s_k)_+ - a_k (1 + s_k)]` (`lambda w + A^T a = 0`); the method stops when it
/// is below `tol * J(w)`. Work is reported in products: the factorisation and solves are
/// converted by their multiply-add counts ([`Design::kkt_work`]).
#[cfg(test)]
pub(crate) fn ipm_hinge<D: Design>(d: &D, lambda: f64, tol: f64, budget: usize) -> Solution {
    ipm_run(d, lambda, tol, budget, IpmStart::Cold).0
}

/// How far inside the box `ipm_hinge_from` moves a warm start: each dual into
/// `[delta l, (1 - delta) l]`.
const IPM_WARM_INTERIOR: f64 = 1e-3;

/// A warm start's complementarity target: the slacks start at `mu0 / a` (lower) and
/// `mu0 / (l - a)` (upper) above the gradient's part, `mu0` this fraction of the mean
/// positive loss. With [`IPM_WARM_INTERIOR`], chosen on case C's level-1 fold fits at
/// lambda = 0.1 (from the chosen fit's duals, after block ascent gave up) among
/// (delta, mu0) in {(1e-2, 1e-2), (1e-3, 1e-3), (1e-4, 1e-4), (1e-3, 1e-2)}: 28,367
/// interior-point products for the five against 40,426 from the cold start (the other
/// pairs: 35,044, 33,926 and 29,609).
const IPM_WARM_MU: f64 = 1e-2;

/// `ipm_hinge` from the feasible duals `start` of a related problem, moved into the
/// box's interior by [`IPM_WARM_INTERIOR`], with slacks near complementarity
/// ([`IPM_WARM_MU`]) instead of the cold start ([`IPM_COLD_SHIFT`]). The
/// iterates and the certificate are the cold method's, so only the path changes.
/// [`hinge_warm`] hands it block ascent's duals on the fit's own problem: straight from a
/// nearby fit's certified duals it took more products than the cold start on the test
/// problem (`interior_point_from_nearby_duals_reaches_the_cold_optimum_sooner`).
#[cfg(test)]
pub(crate) fn ipm_hinge_from<D: Design>(
    d: &D,
    lambda: f64,
    tol: f64,
    budget: usize,
    start: Option<&[f64]>,
) -> Solution {
    let start = start.map_or(IpmStart::Cold, IpmStart::Duals);
    ipm_run(d, lambda, tol, budget, start).0
}

/// The relative gap at or below which a cold or central-started interior-point run keeps
/// its iterate as the [`Central`] point of its lambda path (the first such iterate after
/// at least one step of the run). Chosen on case C's level-1 hinge fits (`train_levels`
/// with C's paper-size artifacts, each lambda from the point of the one before,
/// lambda = 1 cold): whole-fit products at lambda = 0.1, 0.01 and 0.001 with 0.8:
/// 5,616, 5,976 and 6,033; with 0.5: 5,944, 7,402 and 6,724 (against 9,886, 12,361 and
/// 14,952 cold). Each fit from lambda = 1's point alone, without passing points on, took
/// 5,950, 7,723 and 10,638 with 1.0, and 8,108, 10,241 and 12,462 with 1.3.
const IPM_CENTRAL_GAP: f64 = 0.8;

impl Central {
    /// The duals at `lambda`: this point's scaled by `lambda / self.lambda`, which keeps
    /// the primal point `w = -A^T a / lambda` and so the scores.
    pub(crate) fn duals_at(&self, lambda: f64) -> Vec<f64> {
        let ratio = lambda / self.lambda;
        self.a.iter().map(|&a| a * ratio).collect()
    }

    /// The lambda this point was kept at.
    #[cfg(test)]
    pub(crate) fn lambda(&self) -> f64 {
        self.lambda
    }

    /// This point's design rows `at` (`l` pairs each), in that order: the point of a design
    /// on those rows' environments (`levels::PairDuals::central_on` maps environments
    /// to rows).
    pub(crate) fn rows(&self, at: &[usize], l: usize) -> Central {
        let pick = |v: &[f64]| -> Vec<f64> {
            at.iter()
                .flat_map(|&p| v[p * l..(p + 1) * l].iter().copied())
                .collect()
        };
        Central {
            lambda: self.lambda,
            a: pick(&self.a),
            zl: pick(&self.zl),
            zh: pick(&self.zh),
        }
    }

    /// Whether this point can start a fit of `d` at `lambda`: the same pairs (every dual
    /// inside its box) and a lambda no larger than its own (the scaled duals then stay
    /// inside the box).
    fn fits<D: Design>(&self, d: &D, lambda: f64) -> bool {
        let losses = d.losses();
        self.a.len() == losses.len()
            && lambda > 0.0
            && lambda <= self.lambda
            && self
                .a
                .iter()
                .zip(losses)
                .all(|(&a, &l)| if l > 0.0 { a > 0.0 && a < l } else { a == 0.0 })
    }
}

/// `ipm_hinge` as one fit of `path` (what [`then_ipm`] does for a cold fit): from the
/// path's central point where it fits this design and lambda, else cold, leaving the run's
/// own point in `path`.
#[cfg(test)]
pub(crate) fn ipm_hinge_on_path<D: Design>(
    d: &D,
    lambda: f64,
    tol: f64,
    budget: usize,
    path: &mut LambdaPath,
) -> Solution {
    let start = match path.start_for(d, lambda) {
        Some(c) => IpmStart::Central(c),
        None => IpmStart::Cold,
    };
    let (sol, central) = ipm_run(d, lambda, tol, budget, start);
    path.keep(central);
    sol
}

/// How close to its bounds `0 <= a <= l` an interior-point dual may come.
fn dual_floor(l: f64) -> f64 {
    1e-300_f64.max(1e-15 * l)
}

/// Where [`ipm_run`] starts.
#[derive(Clone, Copy)]
enum IpmStart<'a> {
    /// The middle of the box ([`IPM_COLD_SHIFT`]).
    Cold,
    /// The feasible duals of a related problem (`ipm_hinge_from`).
    Duals(&'a [f64]),
    /// A central point of the same design at a larger lambda ([`Central`]), scaled.
    Central(&'a Central),
}

/// `ipm_hinge_from` from any [`IpmStart`]; a cold or central-started run also returns
/// its [`Central`] point when it reached one.
fn ipm_run<D: Design>(
    d: &D,
    lambda: f64,
    tol: f64,
    budget: usize,
    start: IpmStart<'_>,
) -> (Solution, Option<Central>) {
    let (m, p) = (d.rows() * d.l(), d.dim());
    let losses = d.losses();
    let vars: Vec<usize> = (0..m).filter(|&k| losses[k] > 0.0).collect();
    let nv = vars.len().max(1) as f64;
    let (factor_work, solve_work, unit) = d.kkt_work();
    let mut work = 0.0;
    let (mut ga, mut w, mut s) = (vec![0.0; p], vec![0.0; p], vec![0.0; m]);
    let mut a = vec![0.0; m];
    let (mut zl, mut zh) = (vec![0.0; m], vec![0.0; m]);
    // A warm start's slacks' distance from complementarity.
    let mut warm_mu = None;
    // Whether the slacks are set already (a central start).
    let mut first = true;
    match start {
        IpmStart::Duals(a0) => {
            for &k in &vars {
                let lo = IPM_WARM_INTERIOR * losses[k];
                a[k] = a0[k].clamp(lo, losses[k] - lo);
            }
            warm_mu = Some(IPM_WARM_MU * vars.iter().map(|&k| losses[k]).sum::<f64>() / nv);
        }
        IpmStart::Cold => {
            // The middle of the box (the slacks' shift follows from the first scores).
            for &k in &vars {
                a[k] = 0.5 * losses[k];
            }
        }
        IpmStart::Central(c) => {
            // Checked by `Central::fits`: inside the box, and scaled by at most 1; held
            // above the iterates' floor (a ratio of 1e-200 would take tiny duals to 0).
            a = c.duals_at(lambda);
            for &k in &vars {
                a[k] = a[k].max(dual_floor(losses[k]));
            }
            zl.copy_from_slice(&c.zl);
            zh.copy_from_slice(&c.zh);
            first = false;
        }
    }
    // Cold and central runs keep a central point for the next fit of their path.
    let mut central = None;
    let keeps_central = !matches!(start, IpmStart::Duals(_));
    let mut best_w = vec![0.0; p];
    let mut best = objective(d, Surrogate::Hinge, lambda, &best_w, &mut s);
    let mut converged = false;
    let (mut dg, mut rhs) = (vec![0.0; m], vec![0.0; m]);
    let (mut da, mut dzl, mut dzh) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let (mut rl, mut rh) = (vec![0.0; m], vec![0.0; m]);
    let mut spent = None;
    for it in 0..IPM_MAX_ITERS {
        // w(a), its scores, the primal objective and the certified gap.
        let (primal, gap) = dual_certificate(d, lambda, &a, &mut ga, &mut w, &mut s);
        work += unit;
        if primal < best {
            best = primal;
            best_w.copy_from_slice(&w);
        }
        if gap <= tol * primal.abs().max(f64::MIN_POSITIVE) {
            best = primal;
            best_w.copy_from_slice(&w);
            converged = true;
            break;
        }
        // After at least one step of this run (every earlier iteration took one).
        if keeps_central && central.is_none() && it > 0 && gap <= IPM_CENTRAL_GAP * primal {
            central = Some(Central {
                lambda,
                a: a.clone(),
                zl: zl.clone(),
                zh: zh.clone(),
            });
        }
        if products(work + factor_work + 2.0 * solve_work, unit) > budget {
            break;
        }
        // Gradient of the minimised -D: grad_k = -(1 + s_k).
        if first {
            // Dual slacks that make the stationarity residual zero, shifted to be positive.
            let gmax = vars.iter().map(|&k| (1.0 + s[k]).abs()).fold(0.0, f64::max);
            let cold = (IPM_COLD_SHIFT * gmax).max(1e-8);
            for &k in &vars {
                let g = -(1.0 + s[k]);
                let (lo, hi) = match warm_mu {
                    Some(mu0) => (mu0 / a[k], mu0 / (losses[k] - a[k])),
                    None => (cold, cold),
                };
                zl[k] = g.max(0.0) + lo;
                zh[k] = (-g).max(0.0) + hi;
            }
            first = false;
        }
        let mut mu = 0.0;
        for &k in &vars {
            let ub = losses[k] - a[k];
            mu += a[k] * zl[k] + ub * zh[k];
            dg[k] = zl[k] / a[k] + zh[k] / ub;
        }
        mu /= 2.0 * nv;
        let Some(kkt) = d.kkt(&dg, lambda, spent.take()) else {
            break;
        };
        work += factor_work;
        // Predictor (sigma = 0), then Mehrotra's corrector.
        let mut sigma_mu = 0.0;
        let mut corrector = false;
        let mut step = 0.0;
        for _pass in 0..2 {
            for &k in &vars {
                let ub = losses[k] - a[k];
                let g = -(1.0 + s[k]);
                let rd = g - zl[k] + zh[k];
                let (cl, ch) = if corrector {
                    (da[k] * dzl[k], -da[k] * dzh[k])
                } else {
                    (0.0, 0.0)
                };
                rl[k] = sigma_mu - a[k] * zl[k] - cl;
                rh[k] = sigma_mu - ub * zh[k] - ch;
                rhs[k] = -rd + rl[k] / a[k] - rh[k] / ub;
            }
            work += kkt_solve_refined(d, &kkt, (&dg, lambda), &rhs, &mut da, (solve_work, unit));
            let tmax = slack_steps(
                (&vars, losses),
                (&a, &zl, &zh),
                (&rl, &rh),
                (&da, &mut dzl, &mut dzh),
            );
            if corrector {
                step = (0.99 * tmax).min(1.0);
                work += gondzio_correctors(
                    (d, &kkt, &dg, lambda, (solve_work, unit)),
                    (&vars, losses),
                    (&a, &zl, &zh),
                    sigma_mu,
                    (&mut rl, &mut rh, &mut rhs),
                    (&mut da, &mut dzl, &mut dzh),
                    &mut step,
                );
                break;
            }
            let mut mu_aff = 0.0;
            for &k in &vars {
                let ub = losses[k] - a[k];
                mu_aff += (a[k] + tmax * da[k]) * (zl[k] + tmax * dzl[k])
                    + (ub - tmax * da[k]) * (zh[k] + tmax * dzh[k]);
            }
            mu_aff /= 2.0 * nv;
            sigma_mu = (mu_aff / mu).powi(3).min(1.0) * mu;
            corrector = true;
        }
        if step.is_nan() || step <= 0.0 {
            break;
        }
        for &k in &vars {
            a[k] += step * da[k];
            zl[k] += step * dzl[k];
            zh[k] += step * dzh[k];
            // Stay strictly inside the box despite rounding.
            let lo = dual_floor(losses[k]);
            a[k] = a[k].clamp(lo, losses[k] - lo);
            zl[k] = zl[k].max(f64::MIN_POSITIVE);
            zh[k] = zh[k].max(f64::MIN_POSITIVE);
        }
        // Its buffers take the next iteration's factorisation.
        spent = Some(kkt);
    }
    let sol = Solution {
        w: best_w,
        objective: best,
        iterations: products(work, unit),
        converged,
        dual: a,
    };
    (sol, central)
}

/// Gondzio's multiple centrality correctors (Gondzio 1996) for `ipm_hinge`, after the
/// Mehrotra direction `(da, dzl, dzh)` with step `step`: aim at the longer step
/// `step + GONDZIO_DELTA`, move the complementarity products there that fall outside
/// `[0.1, 10] sigma_mu` back into that box (the cut from above capped at `10 sigma_mu`),
/// re-solve with the same factorisation, and keep the corrected direction while it
/// lengthens the step by at least a tenth of the aimed lengthening. `rl`, `rh` and `da`,
/// `dzl`, `dzh` end as the kept direction's; `rhs` is left shifted (the next iteration
/// rebuilds it). Returns the work of its solves in multiply-adds (`kkt_work`: one solve's
/// and one product pair's). A corrector costs one solve and its residual, and a second
/// solve where that residual needs refinement (a few products), where one interior-point
/// iteration on case C counts about 353 (traced), nearly all of it the factorisation, so
/// shorter step sequences pay for several.
#[allow(clippy::too_many_arguments)]
fn gondzio_correctors<D: Design>(
    (d, kkt, dg, lambda, kkt_work): (&D, &D::Kkt, &[f64], f64, (f64, f64)),
    (vars, losses): (&[usize], &[f64]),
    (a, zl, zh): (&[f64], &[f64], &[f64]),
    sigma_mu: f64,
    (rl, rh, rhs): (&mut [f64], &mut [f64], &mut [f64]),
    (da, dzl, dzh): (&mut [f64], &mut [f64], &mut [f64]),
    step: &mut f64,
) -> f64 {
    let (lo, hi) = (0.1 * sigma_mu, 10.0 * sigma_mu);
    let m = da.len();
    let (mut nrl, mut nrh) = (vec![0.0; m], vec![0.0; m]);
    let (mut nda, mut ndzl, mut ndzh) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let mut work = 0.0;
    let correction = |v: f64| -> f64 {
        if v < lo {
            lo - v
        } else if v > hi {
            (hi - v).max(-hi)
        } else {
            0.0
        }
    };
    for _ in 0..GONDZIO_MAX {
        if *step >= 1.0 {
            break;
        }
        let aim = (*step + GONDZIO_DELTA).min(1.0);
        for &k in vars {
            let ub = losses[k] - a[k];
            let vl = (a[k] + aim * da[k]) * (zl[k] + aim * dzl[k]);
            let vh = (ub - aim * da[k]) * (zh[k] + aim * dzh[k]);
            nrl[k] = rl[k] + correction(vl);
            nrh[k] = rh[k] + correction(vh);
            // The stationarity part of rhs is unchanged: shift by the complementarity parts.
            rhs[k] += (nrl[k] - rl[k]) / a[k] - (nrh[k] - rh[k]) / ub;
        }
        work += kkt_solve_refined(d, kkt, (dg, lambda), rhs, &mut nda, kkt_work);
        let tmax = slack_steps(
            (vars, losses),
            (a, zl, zh),
            (&nrl, &nrh),
            (&nda, &mut ndzl, &mut ndzh),
        );
        let next = (0.99 * tmax).min(1.0);
        if next < *step + 0.1 * GONDZIO_DELTA {
            // Not worth it: the kept direction stands (rhs is rebuilt by the next iteration).
            break;
        }
        *step = next;
        for &k in vars {
            rl[k] = nrl[k];
            rh[k] = nrh[k];
            da[k] = nda[k];
            dzl[k] = ndzl[k];
            dzh[k] = ndzh[k];
        }
    }
    work
}

/// The bound multipliers' steps of an interior-point direction `da` (from the
/// complementarity residuals `rl`, `rh`: `dzl = (rl - zl da) / a`, `dzh = (rh + zh da) /
/// (l - a)`, into `dzl`, `dzh`), and the longest step in `[0, 1]` that keeps `a`, `l - a`,
/// `zl` and `zh` non-negative.
fn slack_steps(
    (vars, losses): (&[usize], &[f64]),
    (a, zl, zh): (&[f64], &[f64], &[f64]),
    (rl, rh): (&[f64], &[f64]),
    (da, dzl, dzh): (&[f64], &mut [f64], &mut [f64]),
) -> f64 {
    let mut tmax: f64 = 1.0;
    for &k in vars {
        let ub = losses[k] - a[k];
        dzl[k] = (rl[k] - zl[k] * da[k]) / a[k];
        dzh[k] = (rh[k] + zh[k] * da[k]) / ub;
        for (v, dv) in [
            (a[k], da[k]),
            (ub, -da[k]),
            (zl[k], dzl[k]),
            (zh[k], dzh[k]),
        ] {
            if dv < 0.0 {
                tmax = tmax.min(-v / dv);
            }
        }
    }
    tmax
}

/// The most Gondzio correctors per interior-point iteration.
const GONDZIO_MAX: usize = 4;

/// How much longer a step each Gondzio corrector aims at.
const GONDZIO_DELTA: f64 = 0.3;

/// The hinge duality gap `J(w) - D(a)` for `s = A w`, `a` in `[0, l]` and `ga = A^T a`, in the
/// form `sum_k [l_k (1 + s_k)_+ - a_k (1 + s_k)] + ||lambda w + A^T a||^2 / (2 lambda)`. Both
/// parts are non-negative, so nothing cancels; `J(w) - D(a)` computed directly loses the gap
/// to rounding when `||A^T a||^2 / (2 lambda)` dwarfs `J` (small lambda).
fn hinge_gap(losses: &[f64], a: &[f64], s: &[f64], lambda: f64, w: &[f64], ga: &[f64]) -> f64 {
    let bias: f64 = losses
        .iter()
        .zip(a)
        .zip(s)
        .filter(|((&l, _), _)| l > 0.0)
        .map(|((&l, &ak), &sk)| l * (1.0 + sk).max(0.0) - ak * (1.0 + sk))
        .sum();
    let opt: f64 = w
        .iter()
        .zip(ga)
        .map(|(&wk, &gk)| (lambda * wk + gk).powi(2))
        .sum();
    bias + opt / (2.0 * lambda)
}

/// Minimiser over `t >= 0` of `phi(t) = sum l h_mu(1 + s + t q) + lambda/2 ||w + t p||^2`,
/// given `wp = w.p`, `pp = p.p`. `phi'` is increasing and piecewise linear; bracket, then
/// bisect with a secant step (to ~1e-12 relative in t).
fn line_search(
    losses: &[f64],
    s: &[f64],
    q: &[f64],
    mu: f64,
    lambda: f64,
    wp: f64,
    pp: f64,
) -> f64 {
    let dphi = |t: f64| -> f64 {
        let mut v = lambda * (wp + t * pp);
        for k in 0..losses.len() {
            let l = losses[k];
            if l != 0.0 && q[k] != 0.0 {
                v += l * huber_d(1.0 + s[k] + t * q[k], mu) * q[k];
            }
        }
        v
    };
    let d0 = dphi(0.0);
    if d0.is_nan() || d0 >= 0.0 {
        return 0.0;
    }
    let (mut lo, mut dlo) = (0.0, d0);
    let mut hi = 1.0;
    let mut dhi = dphi(hi);
    let mut grow = 0;
    while dhi < 0.0 && grow < 60 {
        lo = hi;
        dlo = dhi;
        hi *= 2.0;
        dhi = dphi(hi);
        grow += 1;
    }
    if dhi < 0.0 {
        return hi;
    }
    for _ in 0..60 {
        if hi - lo <= 1e-12 * hi {
            break;
        }
        // Secant point, kept inside the middle of the bracket.
        let mut t = lo - dlo * (hi - lo) / (dhi - dlo);
        let (a, b) = (lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo));
        if !(t > a && t < b) {
            t = 0.5 * (lo + hi);
        }
        let dt = dphi(t);
        if dt == 0.0 {
            return t;
        }
        if dt < 0.0 {
            lo = t;
            dlo = dt;
        } else {
            hi = t;
            dhi = dt;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::data::{marginal_losses, Phi, Standardizer};
    use crate::learn::design::Reduced;
    use crate::learn::metrics::SplitMix64;

    fn check_grad<D: Design>(d: &D, seed: u64) {
        let mut g = SplitMix64::new(seed);
        let p = d.dim();
        let m = d.rows() * d.l();
        for sur in [Surrogate::Square, Surrogate::Hinge] {
            let mut w: Vec<f64> = (0..p).map(|_| 0.3 * (g.next_f64() - 0.5)).collect();
            // Keep Env weights feasible (centred), as every solver iterate is.
            let mut dir: Vec<f64> = (0..p).map(|_| g.next_f64() - 0.5).collect();
            let mut tmp = vec![0.0; p];
            d.adjoint(&vec![0.0; m], &mut tmp); // exercises the empty adjoint
            let proj = |v: &mut Vec<f64>| {
                // Project via the adjoint of a zero-mean trick: A^T is centred for Env, so
                // centre explicitly using blocks.
                let b = d.blocks();
                let r = p / b;
                crate::learn::design::centre(v, b.max(1), r);
            };
            if d.blocks() > 1 {
                proj(&mut w);
                proj(&mut dir);
            }
            let (mut s, mut gs, mut grad) = (vec![0.0; m], vec![0.0; m], vec![0.0; p]);
            objective_grad(d, sur, 0.7, &w, &mut s, &mut gs, &mut grad);
            // Away from hinge kinks for a clean finite difference.
            assert!(s.iter().all(|t| (1.0 + t).abs() > 1e-3));
            let h = 1e-6;
            let wp: Vec<f64> = w.iter().zip(&dir).map(|(a, b)| a + h * b).collect();
            let wm: Vec<f64> = w.iter().zip(&dir).map(|(a, b)| a - h * b).collect();
            let fd = (objective(d, sur, 0.7, &wp, &mut s) - objective(d, sur, 0.7, &wm, &mut s))
                / (2.0 * h);
            let an = dot(&grad, &dir);
            assert!(
                (fd - an).abs() <= 1e-6 * an.abs().max(1.0),
                "{sur:?}: fd {fd} vs {an}"
            );
            // Adjoint consistency: <A dir, gs> = <dir, A^T gs> for feasible dir.
            d.scores(&dir, &mut s);
            d.adjoint(&gs, &mut tmp);
            let lhs = dot(&s, &gs);
            let rhs = dot(&dir, &tmp);
            assert!((lhs - rhs).abs() <= 1e-10 * lhs.abs().max(1.0));
        }
    }

    #[test]
    fn batched_block_ascent_sees_the_scores_of_a_one_by_one_pass() {
        // Three passes of bcd_hinge's batches (several full batches and a partial one)
        // against the same passes one environment at a time with plain loops: the same
        // duals and the same U, up to rounding.
        let mut g = SplitMix64::new(17);
        let (n, l, d, lambda) = (2 * BCD_BATCH + 5, 5usize, 8usize, 0.3);
        let costs: Vec<f64> = (0..n * l).map(|_| 4.0 * g.next_f64()).collect();
        let losses = marginal_losses(&costs, l, &vec![f64::INFINITY; n]).unwrap();
        let rows: Vec<usize> = (0..n).collect();
        let x: Vec<f64> = (0..n * d).map(|_| g.next_f64() - 0.5).collect();
        let phi = Phi::Env { n, d, x: &x };
        let std = Standardizer::fit(&phi, &rows).unwrap();
        let des = Reduced::env(&phi, &std, &losses, l, &rows).design;
        let r = des.r;
        let (mut a, mut u1) = (vec![0.0; n * l], vec![0.0; l * r]);
        let mut a1 = a.clone();
        let mut up = PackedB::new(&u1, l, r, r);
        let mut u = u1.clone();
        let mut scratch = BatchScratch::new(l, r);
        let (mut gv, mut delta) = (vec![0.0; l], vec![0.0; l]);
        let mut moved = 0;
        for pass in 0..3 {
            let mut order: Vec<usize> = (0..n).collect();
            order.rotate_left(7 * pass);
            for batch in order.chunks(BCD_BATCH) {
                bcd_batch(&des, lambda, batch, &mut a, &mut up, &mut scratch);
            }
            up.unpack_into(&mut u);
            for &i in &order {
                let zi = &des.z[i * r..(i + 1) * r];
                for j in 0..l {
                    gv[j] = 1.0 + (0..r).map(|t| u1[j * r + t] * zi[t]).sum::<f64>();
                }
                let q = dot(zi, zi) / lambda;
                let ai = &mut a1[i * l..(i + 1) * l];
                if bcd_block(&gv, ai, &des.losses[i * l..(i + 1) * l], q, &mut delta) {
                    moved += 1;
                    let mean = delta.iter().sum::<f64>() / l as f64;
                    for j in 0..l {
                        ai[j] += delta[j];
                        for t in 0..r {
                            u1[j * r + t] -= (delta[j] - mean) / lambda * zi[t];
                        }
                    }
                }
            }
            for (k, (x, y)) in a.iter().zip(&a1).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-10 * (1.0 + y.abs()),
                    "pass {pass} a[{k}]: {x} vs {y}"
                );
            }
            for (k, (x, y)) in u.iter().zip(&u1).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-10 * (1.0 + y.abs()),
                    "pass {pass} u[{k}]: {x} vs {y}"
                );
            }
        }
        assert!(moved > n, "only {moved} blocks moved");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut g = SplitMix64::new(3);
        let (n, l, d) = (9usize, 4usize, 5usize);
        let costs: Vec<f64> = (0..n * l).map(|_| 4.0 * g.next_f64()).collect();
        let losses = marginal_losses(&costs, l, &vec![f64::INFINITY; n]).unwrap();
        let rows: Vec<usize> = (0..n).collect();
        let xe: Vec<f64> = (0..n * d).map(|_| g.next_f64()).collect();
        let phi = Phi::Env { n, d, x: &xe };
        let std = Standardizer::fit(&phi, &rows).unwrap();
        check_grad(&Reduced::env(&phi, &std, &losses, l, &rows).design, 1);
        let xp: Vec<f64> = (0..n * l * d).map(|_| g.next_f64()).collect();
        let phi = Phi::Pair { n, l, d, x: &xp };
        let std = Standardizer::fit(&phi, &rows).unwrap();
        check_grad(&Reduced::pair(&phi, &std, &losses, l, &rows).design, 2);
    }
}
