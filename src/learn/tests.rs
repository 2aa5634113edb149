//! Tests of the learner against independent computations written plainly here: dense normal
//! equations (square surrogate, ridge), a long projected-gradient run on the hinge dual
//! (whose dual value is a certified lower bound), brute-force enumeration (static and random
//! lists), and planted problems for greedy list training.

use super::*;
use crate::progress::NoProgress;

fn rng(seed: u64) -> SplitMix64 {
    SplitMix64::new(seed)
}

/// Random costs in [0, 5] with ties at 0 (about a quarter of the pairs).
fn random_costs(g: &mut SplitMix64, n: usize, l: usize) -> Vec<f64> {
    (0..n * l)
        .map(|_| {
            if g.next_f64() < 0.25 {
                0.0
            } else {
                5.0 * g.next_f64()
            }
        })
        .collect()
}

fn random_x(g: &mut SplitMix64, len: usize) -> Vec<f64> {
    (0..len).map(|_| 3.0 * g.next_f64() - 1.0).collect()
}

/// Dense Gaussian elimination with partial pivoting (square system, row-major).
fn gauss(mut a: Vec<f64>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i * n + c].abs().total_cmp(&a[j * n + c].abs()))
            .unwrap();
        for k in 0..n {
            a.swap(c * n + k, p * n + k);
        }
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r * n + c] / a[c * n + c];
            for k in c..n {
                a[r * n + k] -= f * a[c * n + k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r * n + k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r * n + r];
    }
    x
}

/// Independently standardised design rows: Env `(std(phi_i), 1)`; Pair
/// `std(phi_ij) - mean_l std(phi_il)`. Population statistics over `rows` (all pairs for
/// Pair); constant features get scale 1.
fn design_rows(phi: &Phi, l: usize, rows: &[usize]) -> (Vec<Vec<f64>>, usize) {
    let d = phi.d();
    let vecs: Vec<&[f64]> = match *phi {
        Phi::Env { d, x, .. } => rows.iter().map(|&i| &x[i * d..(i + 1) * d]).collect(),
        Phi::Pair { l, d, x, .. } => rows
            .iter()
            .flat_map(|&i| (0..l).map(move |j| &x[(i * l + j) * d..(i * l + j + 1) * d]))
            .collect(),
    };
    let cnt = vecs.len() as f64;
    let mean: Vec<f64> = (0..d)
        .map(|c| vecs.iter().map(|v| v[c]).sum::<f64>() / cnt)
        .collect();
    let sd: Vec<f64> = (0..d)
        .map(|c| {
            let v = (vecs.iter().map(|v| (v[c] - mean[c]).powi(2)).sum::<f64>() / cnt).sqrt();
            if v < 1e-12 {
                1.0
            } else {
                v
            }
        })
        .collect();
    let stdz = |v: &[f64]| -> Vec<f64> { (0..d).map(|c| (v[c] - mean[c]) / sd[c]).collect() };
    match *phi {
        Phi::Env { d, x, .. } => {
            let out = rows
                .iter()
                .map(|&i| {
                    let mut r = stdz(&x[i * d..(i + 1) * d]);
                    r.push(1.0);
                    r
                })
                .collect();
            (out, d + 1)
        }
        Phi::Pair { d, x, .. } => {
            let mut out = Vec::new();
            for &i in rows {
                let block: Vec<Vec<f64>> = (0..l)
                    .map(|j| stdz(&x[(i * l + j) * d..(i * l + j + 1) * d]))
                    .collect();
                for j in 0..l {
                    out.push(
                        (0..d)
                            .map(|c| {
                                block[j][c] - block.iter().map(|b| b[c]).sum::<f64>() / l as f64
                            })
                            .collect(),
                    );
                }
            }
            (out, d)
        }
    }
}

/// Scores `rows.len() x l` of full-space weights on independently standardised rows.
fn indep_scores(kind: FeatureKind, xr: &[Vec<f64>], l: usize, w: &[f64], dp: usize) -> Vec<f64> {
    match kind {
        FeatureKind::Env => xr
            .iter()
            .flat_map(|x| (0..l).map(move |j| (0..dp).map(|c| w[j * dp + c] * x[c]).sum::<f64>()))
            .collect(),
        FeatureKind::Pair => xr
            .iter()
            .map(|x| (0..dp).map(|c| w[c] * x[c]).sum())
            .collect(),
    }
}

/// `J = sum l psi(s) + lambda/2 ||w||^2` computed plainly.
fn indep_objective(s: &[f64], losses: &[f64], w: &[f64], sur: Surrogate, lambda: f64) -> f64 {
    let loss: f64 = s
        .iter()
        .zip(losses)
        .map(|(&t, &l)| {
            l * match sur {
                Surrogate::Hinge => (1.0 + t).max(0.0),
                Surrogate::Square => (1.0 + t).powi(2),
            }
        })
        .sum();
    loss + 0.5 * lambda * w.iter().map(|v| v * v).sum::<f64>()
}

fn row_losses(losses: &[f64], l: usize, rows: &[usize]) -> Vec<f64> {
    rows.iter()
        .flat_map(|&i| losses[i * l..(i + 1) * l].to_vec())
        .collect()
}

struct Problem {
    n: usize,
    l: usize,
    d: usize,
    x: Vec<f64>,
    costs: Vec<f64>,
    kind: FeatureKind,
}

impl Problem {
    fn random(seed: u64, kind: FeatureKind, n: usize, l: usize, d: usize) -> Problem {
        let mut g = rng(seed);
        let len = match kind {
            FeatureKind::Env => n * d,
            FeatureKind::Pair => n * l * d,
        };
        Problem {
            n,
            l,
            d,
            x: random_x(&mut g, len),
            costs: random_costs(&mut g, n, l),
            kind,
        }
    }
    fn phi(&self) -> Phi<'_> {
        match self.kind {
            FeatureKind::Env => Phi::Env {
                n: self.n,
                d: self.d,
                x: &self.x,
            },
            FeatureKind::Pair => Phi::Pair {
                n: self.n,
                l: self.l,
                d: self.d,
                x: &self.x,
            },
        }
    }
    fn losses(&self) -> Vec<f64> {
        marginal_losses(&self.costs, self.l, &vec![f64::INFINITY; self.n]).unwrap()
    }
}

/// Square optimum from the KKT system written densely.
fn square_optimum(
    kind: FeatureKind,
    xr: &[Vec<f64>],
    lr: &[f64],
    l: usize,
    dp: usize,
    lambda: f64,
) -> Vec<f64> {
    match kind {
        FeatureKind::Env => {
            // Unknowns beta_j (l x dp) and a multiplier mu (dp) for sum_j beta_j = 0:
            // (2 X^T D_j X + lambda I) beta_j + mu = -2 X^T D_j 1.
            let nv = (l + 1) * dp;
            let mut a = vec![0.0; nv * nv];
            let mut b = vec![0.0; nv];
            for j in 0..l {
                for r in 0..dp {
                    let row = j * dp + r;
                    for c in 0..dp {
                        let mut h = 0.0;
                        for (i, x) in xr.iter().enumerate() {
                            h += 2.0 * lr[i * l + j] * x[r] * x[c];
                        }
                        a[row * nv + j * dp + c] = h + if r == c { lambda } else { 0.0 };
                    }
                    a[row * nv + l * dp + r] = 1.0;
                    b[row] = -2.0
                        * xr.iter()
                            .enumerate()
                            .map(|(i, x)| lr[i * l + j] * x[r])
                            .sum::<f64>();
                }
            }
            for r in 0..dp {
                for j in 0..l {
                    a[(l * dp + r) * nv + j * dp + r] = 1.0;
                }
            }
            gauss(a, b)[..l * dp].to_vec()
        }
        FeatureKind::Pair => {
            let mut a = vec![0.0; dp * dp];
            let mut b = vec![0.0; dp];
            for (k, x) in xr.iter().enumerate() {
                for r in 0..dp {
                    for c in 0..dp {
                        a[r * dp + c] += 2.0 * lr[k] * x[r] * x[c];
                    }
                    b[r] -= 2.0 * lr[k] * x[r];
                }
            }
            for r in 0..dp {
                a[r * dp + r] += lambda;
            }
            gauss(a, b)
        }
    }
}

/// Hinge: accelerated projected gradient ascent on the dual (box `0 <= a <= l`), in the full
/// standardised space. Returns (certified lower bound D(a), primal J(w(a)), w(a)).
fn hinge_dual(
    kind: FeatureKind,
    xr: &[Vec<f64>],
    lr: &[f64],
    l: usize,
    dp: usize,
    lambda: f64,
    iters: usize,
) -> (f64, f64, Vec<f64>) {
    let m = lr.len();
    // w(a) = -P(sum a_ij xhat_ij) / lambda.
    let weights = |a: &[f64]| -> Vec<f64> {
        match kind {
            FeatureKind::Env => {
                let mut w = vec![0.0; l * dp];
                for (i, x) in xr.iter().enumerate() {
                    for j in 0..l {
                        for c in 0..dp {
                            w[j * dp + c] += a[i * l + j] * x[c];
                        }
                    }
                }
                for c in 0..dp {
                    let mean = (0..l).map(|j| w[j * dp + c]).sum::<f64>() / l as f64;
                    for j in 0..l {
                        w[j * dp + c] = -(w[j * dp + c] - mean) / lambda;
                    }
                }
                w
            }
            FeatureKind::Pair => {
                let mut w = vec![0.0; dp];
                for (k, x) in xr.iter().enumerate() {
                    for c in 0..dp {
                        w[c] -= a[k] * x[c] / lambda;
                    }
                }
                w
            }
        }
    };
    let dual = |a: &[f64]| -> f64 {
        let w = weights(a);
        a.iter().sum::<f64>() - 0.5 * lambda * w.iter().map(|v| v * v).sum::<f64>()
    };
    // Lipschitz constant of the dual gradient by power iteration on a -> -A w(a).
    let mut v: Vec<f64> = (0..m).map(|k| 1.0 + (k % 3) as f64).collect();
    let mut lip = 0.0;
    for _ in 0..100 {
        let w = weights(&v);
        let s = indep_scores(kind, xr, l, &w, dp);
        let nv = v.iter().map(|t| t * t).sum::<f64>().sqrt();
        let ns = s.iter().map(|t| t * t).sum::<f64>().sqrt();
        lip = ns / nv;
        v = s.iter().map(|t| -t / ns).collect();
    }
    let step = 1.0 / (1.05 * lip);
    let mut a = vec![0.0; m];
    let mut y = a.clone();
    let mut tk = 1.0f64;
    for _ in 0..iters {
        let s = indep_scores(kind, xr, l, &weights(&y), dp);
        let next: Vec<f64> = (0..m)
            .map(|k| (y[k] + step * (1.0 + s[k])).clamp(0.0, lr[k]))
            .collect();
        let tn = (1.0 + (1.0 + 4.0 * tk * tk).sqrt()) / 2.0;
        y = (0..m)
            .map(|k| next[k] + (tk - 1.0) / tn * (next[k] - a[k]))
            .collect();
        a = next;
        tk = tn;
    }
    let w = weights(&a);
    let s = indep_scores(kind, xr, l, &w, dp);
    (
        dual(&a),
        indep_objective(&s, lr, &w, Surrogate::Hinge, lambda),
        w,
    )
}

/// The hinge objective of full-space weights `w`, checked against the fit's `reported`
/// value and inside the independent subgradient/dual bracket ([`hinge_dual`]); returns it.
#[allow(clippy::too_many_arguments)]
fn independent_hinge_check(
    kind: FeatureKind,
    xr: &[Vec<f64>],
    lr: &[f64],
    l: usize,
    dp: usize,
    lambda: f64,
    w: &[f64],
    reported: f64,
) -> f64 {
    let s = indep_scores(kind, xr, l, w, dp);
    let j = indep_objective(&s, lr, w, Surrogate::Hinge, lambda);
    assert!((j - reported).abs() <= 1e-8 * j);
    let (dual, primal, _) = hinge_dual(kind, xr, lr, l, dp, lambda, 40000);
    assert!(
        j >= dual - 1e-9 * dual.abs() && j <= primal * (1.0 + 1e-9),
        "lambda {lambda}: {j} outside the independent [{dual}, {primal}]"
    );
    j
}

/// An interior-point fit `sol` on the Env design `red` at `cold`'s optimum: its weights
/// checked by the independent bracket ([`independent_hinge_check`] on the design's rows
/// `xr`, losses `lr`, width `dp`) and its objective within `2 tol` of the cold fit's.
#[allow(clippy::too_many_arguments)]
fn assert_at_cold_optimum(
    p: &Problem,
    (xr, lr, dp): (&[Vec<f64>], &[f64], usize),
    red: &super::design::Reduced<super::design::EnvDesign>,
    lambda: f64,
    sol: &super::solvers::Solution,
    cold: &super::solvers::Solution,
    tol: f64,
    what: &str,
) {
    let w = red.full_weights(&sol.w);
    let j = independent_hinge_check(p.kind, xr, lr, p.l, dp, lambda, &w, sol.objective);
    assert!(
        (j - cold.objective).abs() <= 2.0 * tol * j,
        "lambda {lambda}: {what} {j} vs cold {}",
        cold.objective
    );
}

fn cases() -> Vec<Problem> {
    vec![
        Problem::random(1, FeatureKind::Env, 14, 4, 3),
        // d > n: the basis projection is exercised.
        Problem::random(2, FeatureKind::Env, 6, 3, 9),
        Problem::random(3, FeatureKind::Pair, 10, 4, 3),
        Problem::random(4, FeatureKind::Pair, 3, 3, 12),
    ]
}

#[test]
fn fast_square_matches_normal_equations() {
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).filter(|i| i % 5 != 4).collect();
        let (xr, dp) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        for &lambda in &[0.01, 1.0, 100.0] {
            let opts = SolverOpts {
                tol: 1e-10,
                ..Default::default()
            };
            let f = fit(&phi, &losses, &rows, p.l, Surrogate::Square, lambda, &opts).unwrap();
            let w_opt = square_optimum(p.kind, &xr, &lr, p.l, dp, lambda);
            let j_opt = indep_objective(
                &indep_scores(p.kind, &xr, p.l, &w_opt, dp),
                &lr,
                &w_opt,
                Surrogate::Square,
                lambda,
            );
            let s = indep_scores(p.kind, &xr, p.l, &f.scorer.weights, dp);
            let j_fit = indep_objective(&s, &lr, &f.scorer.weights, Surrogate::Square, lambda);
            assert!(f.converged);
            assert!(
                (j_fit - j_opt).abs() <= 1e-8 * j_opt,
                "{:?} lambda {lambda}: {j_fit} vs {j_opt}",
                p.kind
            );
            assert!(
                (f.objective - j_fit).abs() <= 1e-8 * j_opt,
                "reported objective {} vs {j_fit}",
                f.objective
            );
            // Default tolerance: within 1e-4 (certified 1e-5).
            let f = fit(
                &phi,
                &losses,
                &rows,
                p.l,
                Surrogate::Square,
                lambda,
                &SolverOpts::default(),
            )
            .unwrap();
            let s = indep_scores(p.kind, &xr, p.l, &f.scorer.weights, dp);
            let j_fit = indep_objective(&s, &lr, &f.scorer.weights, Surrogate::Square, lambda);
            assert!(j_fit - j_opt <= 1e-5 * j_opt);
        }
    }
}

/// ADMM alone from `w = 0`, mapped back to the full standardised space as `fit` does.
fn admm_full_weights(
    phi: &Phi,
    losses: &[f64],
    rows: &[usize],
    l: usize,
    lambda: f64,
) -> (Vec<f64>, bool) {
    use super::design::Design;
    use super::levels::AnyReduced;
    use super::solvers::admm_hinge;
    fn run<D: Design>(d: &D, lambda: f64) -> super::solvers::Solution {
        admm_hinge(d, lambda, 1e-7, 200_000, &vec![0.0; d.dim()])
    }
    let std = Standardizer::fit(phi, rows).unwrap();
    let red = AnyReduced::build(phi, &std, losses, l, rows);
    let sol = match &red {
        AnyReduced::Env(r) => run(&r.design, lambda),
        AnyReduced::Pair(r) => run(&r.design, lambda),
    };
    (red.full_weights(&sol.w), sol.converged)
}

/// Checks a hinge objective value against the independent lower bound.
fn assert_within_bound(what: &str, kind: FeatureKind, lambda: f64, j: f64, dual: f64) {
    assert!(
        j >= dual - 1e-9 * dual.abs(),
        "{what} {kind:?} lambda {lambda}: below a lower bound: {j} < {dual}"
    );
    assert!(
        j - dual <= 1e-4 * j,
        "{what} {kind:?} lambda {lambda}: {j} vs bound {dual}"
    );
}

/// The fast hinge solver (through `fit`) and ADMM on its own, against the certified lower
/// bound of an independent dual run. ADMM is what the fast solver hands over to at large
/// lambda at case C's size, which these small problems never reach through `fit`.
#[test]
fn hinge_solvers_match_dual_lower_bound() {
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let (xr, dp) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        for &lambda in &[0.1, 1.0, 10.0, 100.0] {
            let (dual, primal, _) = hinge_dual(p.kind, &xr, &lr, p.l, dp, lambda, 40000);
            // The independent run itself must be tight for the comparison to mean anything.
            assert!(
                primal - dual <= 1e-5 * primal,
                "{:?} lambda {lambda}: dual run gap {} / {primal}",
                p.kind,
                primal - dual
            );
            let opts = SolverOpts {
                tol: 1e-7,
                ..Default::default()
            };
            let f = fit(&phi, &losses, &rows, p.l, Surrogate::Hinge, lambda, &opts).unwrap();
            let s = indep_scores(p.kind, &xr, p.l, &f.scorer.weights, dp);
            let j = indep_objective(&s, &lr, &f.scorer.weights, Surrogate::Hinge, lambda);
            assert_within_bound("fast", p.kind, lambda, j, dual);
            assert!((f.objective - j).abs() <= 1e-8 * j);

            let (w, converged) = admm_full_weights(&phi, &losses, &rows, p.l, lambda);
            assert!(
                converged,
                "{:?} lambda {lambda}: ADMM did not certify",
                p.kind
            );
            let s = indep_scores(p.kind, &xr, p.l, &w, dp);
            let j = indep_objective(&s, &lr, &w, Surrogate::Hinge, lambda);
            assert_within_bound("ADMM", p.kind, lambda, j, dual);
        }
    }
}

/// The interior-point hinge solver and the direct square solve on their own, at the small
/// lambdas where the first-order methods stall on ill-conditioned features: against the
/// dense normal equations (square) and against the independent accelerated dual run, whose
/// dual value is a certified lower bound and whose primal point an upper bound (hinge).
#[test]
fn interior_point_and_direct_square_match_independent_optima() {
    use super::levels::AnyReduced;
    use super::solvers::{ipm_hinge, kkt_square, Solution};
    fn both(red: &AnyReduced, lambda: f64) -> (Solution, Solution) {
        match red {
            AnyReduced::Env(r) => (
                ipm_hinge(&r.design, lambda, 1e-9, usize::MAX),
                kkt_square(&r.design, lambda, 1e-10, usize::MAX),
            ),
            AnyReduced::Pair(r) => (
                ipm_hinge(&r.design, lambda, 1e-9, usize::MAX),
                kkt_square(&r.design, lambda, 1e-10, usize::MAX),
            ),
        }
    }
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let (xr, dp) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        let std = Standardizer::fit(&phi, &rows).unwrap();
        let red = AnyReduced::build(&phi, &std, &losses, p.l, &rows);
        for &lambda in &[0.001, 0.01, 0.1, 1.0, 10.0, 100.0] {
            let (hinge, square) = both(&red, lambda);
            // Hinge: certified, reported objective = independent objective of its weights.
            assert!(
                hinge.converged,
                "{:?} lambda {lambda}: IPM not certified",
                p.kind
            );
            let w = red.full_weights(&hinge.w);
            let s = indep_scores(p.kind, &xr, p.l, &w, dp);
            let j = indep_objective(&s, &lr, &w, Surrogate::Hinge, lambda);
            assert!((j - hinge.objective).abs() <= 1e-8 * j);
            let (dual, primal, _) = hinge_dual(p.kind, &xr, &lr, p.l, dp, lambda, 40000);
            assert!(
                j >= dual - 1e-9 * dual.abs() && j <= primal * (1.0 + 1e-9),
                "{:?} lambda {lambda}: {j} outside the independent [{dual}, {primal}]",
                p.kind
            );
            if primal - dual <= 1e-6 * primal {
                assert_within_bound("IPM", p.kind, lambda, j, dual);
            }
            // Square: the dense KKT optimum.
            assert!(
                square.converged,
                "{:?} lambda {lambda}: direct square",
                p.kind
            );
            let w_opt = square_optimum(p.kind, &xr, &lr, p.l, dp, lambda);
            let j_opt = indep_objective(
                &indep_scores(p.kind, &xr, p.l, &w_opt, dp),
                &lr,
                &w_opt,
                Surrogate::Square,
                lambda,
            );
            let w = red.full_weights(&square.w);
            let s = indep_scores(p.kind, &xr, p.l, &w, dp);
            let j = indep_objective(&s, &lr, &w, Surrogate::Square, lambda);
            assert!(
                (j - j_opt).abs() <= 1e-8 * j_opt,
                "{:?} lambda {lambda}: square {j} vs {j_opt}",
                p.kind
            );
        }
    }
}

#[test]
fn block_coordinate_hinge_matches_the_independent_optimum() {
    // The per-environment dual block ascent (phi(x) only) against the independent
    // subgradient/dual bracket and the interior-point optimum, wherever it certifies; it
    // must certify at lambda >= 1 on every test problem. (At small lambda on the
    // ill-conditioned problems its rate is too slow and it stops early by design, leaving
    // the certificate to the interior-point method.)
    use super::levels::AnyReduced;
    use super::solvers::{bcd_hinge, ipm_hinge};
    const BCD_TOL: f64 = 1e-9;
    let mut certified = 0;
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let (xr, dp) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        let std = Standardizer::fit(&phi, &rows).unwrap();
        let AnyReduced::Env(r) = AnyReduced::build(&phi, &std, &losses, p.l, &rows) else {
            continue;
        };
        for &lambda in &[0.001, 0.01, 0.1, 1.0, 10.0, 100.0] {
            let bcd = bcd_hinge(&r.design, lambda, BCD_TOL, 1_000_000, None);
            if !bcd.converged {
                assert!(lambda < 1.0, "lambda {lambda}: block ascent not certified");
                continue;
            }
            certified += 1;
            let w = r.full_weights(&bcd.w);
            let j = independent_hinge_check(p.kind, &xr, &lr, p.l, dp, lambda, &w, bcd.objective);
            let ipm = ipm_hinge(&r.design, lambda, 1e-9, usize::MAX);
            assert!(ipm.converged);
            assert!(
                (j - ipm.objective).abs() <= 2e-9 * j,
                "lambda {lambda}: block ascent {j} vs interior point {}",
                ipm.objective
            );
        }
    }
    assert!(
        certified >= 2,
        "only {certified} block-ascent fits certified"
    );
}

/// An ill-conditioned phi(x) problem: environments come in near-duplicate pairs and the
/// features have a wide spread of scales, so the Gram matrix's condition number is large
/// (as on case C's HoG features), and d > n.
fn ill_conditioned(seed: u64, n: usize, l: usize, d: usize) -> Problem {
    let mut g = rng(seed);
    let mut x = vec![0.0; n * d];
    for i in 0..n {
        for c in 0..d {
            x[i * d + c] = if i % 2 == 1 {
                x[(i - 1) * d + c] + 1e-4 * (g.next_f64() - 0.5)
            } else {
                (g.next_f64() - 0.5) * 10f64.powf(-3.0 * c as f64 / d as f64)
            };
        }
    }
    Problem {
        n,
        l,
        d,
        x,
        costs: random_costs(&mut g, n, l),
        kind: FeatureKind::Env,
    }
}

/// Every lambda of the grid certified at the pipeline's cap, and the objectives rise with
/// lambda, as optima must (`J*(lambda)` is non-decreasing): the check that exposed the
/// uncertified fits of issue 11 (case B's stored objectives fell from 1401 to 654).
#[test]
fn objectives_are_certified_and_rise_with_lambda() {
    let p = ill_conditioned(21, 40, 6, 60);
    let phi = p.phi();
    let train: Vec<usize> = (0..30).collect();
    let val: Vec<usize> = (30..40).collect();
    let lambdas: Vec<f64> = (-3..=3).map(|e| 10f64.powi(e)).collect();
    let opts = SolverOpts {
        max_iter: 2000,
        ..Default::default()
    };
    for sur in [Surrogate::Hinge, Surrogate::Square] {
        let fit =
            train_level(&phi, &p.costs, p.l, &train, &val, &[], sur, &lambdas, &opts).unwrap();
        for pair in fit.per_lambda.windows(2) {
            assert!(
                pair[0].objective <= pair[1].objective * (1.0 + 1e-5),
                "{sur:?}: J({}) = {} > J({}) = {}",
                pair[0].lambda,
                pair[0].objective,
                pair[1].lambda,
                pair[1].objective
            );
        }
        for r in &fit.per_lambda {
            assert!(r.converged, "{sur:?} lambda {}: not certified", r.lambda);
        }
    }
}

#[test]
fn subgradient_approaches_the_optimum() {
    // The paper's method has no stopping test; after 50000 steps on these small problems
    // its best iterate is within 2% of the optimum (stated tolerance; it converges as
    // O(1/sqrt(t)) with the default schedule).
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        for sur in [Surrogate::Hinge, Surrogate::Square] {
            for &lambda in &[1.0, 10.0] {
                let exact = fit(
                    &phi,
                    &losses,
                    &rows,
                    p.l,
                    sur,
                    lambda,
                    &SolverOpts {
                        tol: 1e-9,
                        ..Default::default()
                    },
                )
                .unwrap();
                let sg = fit(
                    &phi,
                    &losses,
                    &rows,
                    p.l,
                    sur,
                    lambda,
                    &SolverOpts::subgradient(50000),
                )
                .unwrap();
                assert_eq!(sg.iterations, 50000);
                let rel = (sg.objective - exact.objective) / exact.objective;
                assert!(rel >= -1e-9, "subgradient below the optimum: {rel}");
                assert!(
                    rel <= 2e-2,
                    "{:?} {sur:?} lambda {lambda}: rel {rel}",
                    p.kind
                );
            }
        }
    }
}

#[test]
fn static_list_matches_brute_force_greedy() {
    let mut g = rng(7);
    let (n, l) = (30, 6);
    let costs = random_costs(&mut g, n, l);
    let rows: Vec<usize> = (0..n).filter(|i| i % 3 != 0).collect();
    let list = static_list(&costs, l, &rows, 4).unwrap();
    let mut prefix: Vec<u32> = Vec::new();
    for &chosen in &list {
        // Brute force: evaluate every extension with the metric code path.
        let mut best = (f64::INFINITY, 0u32);
        for e in 0..l as u32 {
            let mut cand = prefix.clone();
            cand.push(e);
            let v = mean(&static_list_losses(&costs, l, &cand, &rows).unwrap());
            if v < best.0 - 1e-12 {
                best = (v, e);
            }
        }
        assert_eq!(chosen, best.1);
        prefix.push(chosen);
    }
    // The greedy guarantee (paper 2.2, [6]): with the coverage F(S) =
    // mean_i (max_j c_ij - min_{j in S} c_ij), monotone submodular with F({}) = 0,
    // the greedy list of k keeps F >= (1 - 1/e) of the best list of k, found here
    // by enumerating every pair and triple.
    let coverage = |s: &[u32]| -> f64 {
        rows.iter()
            .map(|&i| {
                let row = &costs[i * l..(i + 1) * l];
                let worst = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                worst - s.iter().map(|&j| row[j as usize]).fold(worst, f64::min)
            })
            .sum::<f64>()
            / rows.len() as f64
    };
    let subsets = |k: usize| -> Vec<Vec<u32>> {
        (0u32..1 << l)
            .filter(|m| m.count_ones() as usize == k)
            .map(|m| (0..l as u32).filter(|j| m & (1 << j) != 0).collect())
            .collect()
    };
    for k in [2, 3] {
        let best = subsets(k).iter().map(|s| coverage(s)).fold(0.0, f64::max);
        let greedy = coverage(&list[..k]);
        assert!(
            greedy >= (1.0 - (-1.0f64).exp()) * best - 1e-12,
            "k={k}: greedy {greedy} vs best {best}"
        );
        // And the loss view of the same lists agrees: F(S) = mean(worst - best) - loss(S).
        let loss = mean(&static_list_losses(&costs, l, &list[..k], &rows).unwrap());
        let spread = coverage(&(0..l as u32).collect::<Vec<_>>());
        assert!((greedy - (spread - loss)).abs() < 1e-9);
    }
}

#[test]
fn random_list_expectation_matches_enumeration() {
    let mut g = rng(11);
    let (n, l) = (5, 6);
    let mut costs = random_costs(&mut g, n, l);
    costs[3] = costs[4]; // an exact tie away from zero
    let rows: Vec<usize> = (0..n).collect();
    for k in 1..=l {
        let exact = random_list_expected_loss(&costs, l, &rows, k).unwrap();
        for &i in &rows {
            let row = &costs[i * l..(i + 1) * l];
            let best = row.iter().copied().fold(f64::INFINITY, f64::min);
            let (mut total, mut count) = (0.0, 0.0);
            for mask in 0u32..(1 << l) {
                if mask.count_ones() as usize == k {
                    let m = (0..l)
                        .filter(|&j| mask & (1 << j) != 0)
                        .map(|j| row[j])
                        .fold(f64::INFINITY, f64::min);
                    total += m - best;
                    count += 1.0;
                }
            }
            assert!((exact[i] - total / count).abs() < 1e-12, "k {k} env {i}");
        }
    }
    assert!(random_list_expected_loss(&costs, l, &rows, 0).is_err());
}

#[test]
fn loss_regression_matches_least_squares() {
    for p in [
        Problem::random(21, FeatureKind::Env, 15, 4, 3),
        Problem::random(22, FeatureKind::Pair, 8, 3, 4),
    ] {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).filter(|i| i % 4 != 1).collect();
        let std = Standardizer::fit(&phi, &rows).unwrap();
        let lambda = 0.7;
        let (scorer, _) = fit_regression(&phi, &std, &losses, &rows, p.l, lambda).unwrap();
        let got = scorer.scores(&phi, &rows).unwrap();
        // Direct least squares with an unpenalised intercept: [X 1] theta = y,
        // (A^T A + diag(lambda/2, .., 0)) theta = A^T y, on standardised features.
        let d = p.d;
        let feat = |i: usize, j: usize| -> Vec<f64> {
            let v = match p.kind {
                FeatureKind::Env => &p.x[i * d..(i + 1) * d],
                FeatureKind::Pair => &p.x[(i * p.l + j) * d..(i * p.l + j + 1) * d],
            };
            let mut out: Vec<f64> = (0..d)
                .map(|c| (v[c] - std.mean[c]) / std.scale[c])
                .collect();
            out.push(1.0);
            out
        };
        let solve = |samples: &[(Vec<f64>, f64)]| -> Vec<f64> {
            let k = d + 1;
            let mut a = vec![0.0; k * k];
            let mut b = vec![0.0; k];
            for (x, y) in samples {
                for r in 0..k {
                    for c in 0..k {
                        a[r * k + c] += x[r] * x[c];
                    }
                    b[r] += x[r] * y;
                }
            }
            for r in 0..d {
                a[r * k + r] += lambda / 2.0;
            }
            gauss(a, b)
        };
        let pred: Vec<f64> = match p.kind {
            FeatureKind::Env => {
                let thetas: Vec<Vec<f64>> = (0..p.l)
                    .map(|j| {
                        solve(
                            &rows
                                .iter()
                                .map(|&i| (feat(i, 0), losses[i * p.l + j]))
                                .collect::<Vec<_>>(),
                        )
                    })
                    .collect();
                rows.iter()
                    .flat_map(|&i| {
                        let x = feat(i, 0);
                        thetas
                            .iter()
                            .map(move |t| t.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>())
                            .collect::<Vec<_>>()
                    })
                    .collect()
            }
            FeatureKind::Pair => {
                let samples: Vec<(Vec<f64>, f64)> = rows
                    .iter()
                    .flat_map(|&i| (0..p.l).map(move |j| (i, j)))
                    .map(|(i, j)| (feat(i, j), losses[i * p.l + j]))
                    .collect();
                let t = solve(&samples);
                rows.iter()
                    .flat_map(|&i| (0..p.l).map(move |j| (i, j)))
                    .map(|(i, j)| t.iter().zip(&feat(i, j)).map(|(a, b)| a * b).sum())
                    .collect()
            }
        };
        // Scores are the negated predicted losses, centred per environment.
        for (k, _) in rows.iter().enumerate() {
            let pr = &pred[k * p.l..(k + 1) * p.l];
            let m = pr.iter().sum::<f64>() / p.l as f64;
            for j in 0..p.l {
                assert!(
                    (got[k * p.l + j] + (pr[j] - m)).abs() < 1e-8,
                    "{:?}",
                    p.kind
                );
            }
        }
    }
}

#[test]
fn featureless_problem_falls_back_to_the_static_list() {
    let mut g = rng(5);
    let (n, l) = (40, 5);
    let mut costs = random_costs(&mut g, n, l);
    for i in 0..n {
        costs[i * l + 3] *= 0.3; // element 3 is best on average
    }
    let x = vec![2.5; n]; // one constant feature: only the bias is informative
    let phi = Phi::Env { n, d: 1, x: &x };
    let train: Vec<usize> = (0..30).collect();
    let val: Vec<usize> = (30..40).collect();
    let stat = static_list(&costs, l, &train, 1).unwrap();
    for sur in [Surrogate::Hinge, Surrogate::Square] {
        let f = train_level(
            &phi,
            &costs,
            l,
            &train,
            &val,
            &[],
            sur,
            &[0.01, 1.0, 100.0],
            &SolverOpts::default(),
        )
        .unwrap();
        assert!(
            f.predictions.iter().all(|&e| e == stat[0]),
            "{sur:?}: {:?} vs {}",
            f.predictions,
            stat[0]
        );
    }
}

/// Six groups; features reveal only the pair of groups {2q, 2q + 1}; group g is solved by
/// element g (cost 0), its twin's element costs 2, everything else 4 + noise.
fn planted(seed: u64, n: usize) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let (l, d) = (8, 4);
    let mut g = rng(seed);
    let mut x = vec![0.0; n * d];
    let mut costs = vec![0.0; n * l];
    for i in 0..n {
        let grp = (g.next_u64() % 6) as usize;
        let q = grp / 2;
        for c in 0..d {
            x[i * d + c] = if c == q { 1.0 } else { 0.0 } + 0.1 * g.next_f64();
        }
        for j in 0..l {
            costs[i * l + j] = 4.0 + g.next_f64();
        }
        costs[i * l + grp] = 0.0;
        costs[i * l + (grp ^ 1)] = 2.0;
    }
    (x, costs, l, d)
}

#[test]
fn greedy_levels_on_a_planted_problem() {
    let n = 240;
    let (x, costs, l, d) = planted(9, n);
    let phi = Phi::Env { n, d, x: &x };
    let train: Vec<usize> = (0..150).collect();
    let val: Vec<usize> = (150..200).collect();
    let test: Vec<usize> = (200..n).collect();
    for sur in [Surrogate::Hinge, Surrogate::Square] {
        let mut prev: Vec<Vec<u32>> = Vec::new();
        for _ in 0..3 {
            let f = train_level(
                &phi,
                &costs,
                l,
                &train,
                &val,
                &prev,
                sur,
                &[0.01, 0.1, 1.0, 10.0],
                &SolverOpts::default(),
            )
            .unwrap();
            prev.push(f.predictions);
        }
        let l1 = mean(&list_losses(&costs, l, &prev[..1], &test).unwrap());
        let l3 = mean(&list_losses(&costs, l, &prev, &test).unwrap());
        // Level 1 can only pick one element per group pair (expected loss ~1); two levels
        // cover both groups of a pair.
        assert!(l1 > 0.5, "{sur:?}: level 1 {l1}");
        assert!(l3 < 0.2 * l1, "{sur:?}: list of 3 {l3} vs level 1 {l1}");
        // On training data a list of B is never worse than a list of 1, environment-wise.
        let t1 = list_losses(&costs, l, &prev[..1], &train).unwrap();
        let t3 = list_losses(&costs, l, &prev, &train).unwrap();
        assert!(t1.iter().zip(&t3).all(|(a, b)| b <= a));
        assert!(mean(&t3) <= mean(&t1));
    }
}

#[test]
fn scorer_roundtrip_and_centred_scores() {
    for p in cases() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let f = fit(
            &phi,
            &losses,
            &rows,
            p.l,
            Surrogate::Square,
            0.5,
            &SolverOpts::default(),
        )
        .unwrap();
        let s = f.scorer.scores(&phi, &rows).unwrap();
        let back = Scorer::new(
            f.scorer.kind,
            p.l,
            f.scorer.standardizer.clone(),
            f.scorer.weights.clone(),
        )
        .unwrap();
        assert_eq!(back.scores(&phi, &rows).unwrap(), s);
        for row in s.chunks_exact(p.l) {
            let sum: f64 = row.iter().sum();
            let scale: f64 = row.iter().map(|v| v.abs()).sum::<f64>().max(1.0);
            assert!(sum.abs() <= 1e-12 * scale, "scores not centred: {sum}");
        }
        assert!(Scorer::new(
            f.scorer.kind,
            p.l,
            f.scorer.standardizer.clone(),
            vec![0.0; 1]
        )
        .is_err());
    }
}

#[test]
fn scores_that_overflow_are_an_error_naming_the_row() {
    // Finite features so far outside the training range that the scores overflow.
    let std = Standardizer {
        mean: vec![0.0; 2],
        scale: vec![1.0; 2],
    };
    let s = Scorer::new(
        FeatureKind::Env,
        2,
        std,
        vec![1.0, 1.0, 0.0, -1.0, -1.0, 0.0],
    )
    .unwrap();
    let x = [1.0, 2.0, 1e308, 1e308];
    let phi = Phi::Env { n: 2, d: 2, x: &x };
    assert_eq!(s.scores(&phi, &[0]).unwrap(), vec![3.0, -3.0]);
    match s.scores(&phi, &[0, 1]) {
        Err(LearnError::NonFinite { index, value, .. }) => {
            assert_eq!((index, value), (1, f64::INFINITY))
        }
        other => panic!("expected non-finite scores, got {other:?}"),
    }
}

#[test]
fn appended_features_hand_checked() {
    // n = 1, l = 3, d = 2.
    let x = [0.0, 1.0, 2.0, 5.0, -1.0, 3.0];
    let phi = Phi::Pair {
        n: 1,
        l: 3,
        d: 2,
        x: &x,
    };
    let (f1, d1) = append_features(&phi, &[]).unwrap();
    assert_eq!((f1.as_slice(), d1), (&x[..], 2));
    // Earlier levels predicted elements 1 then 2.
    let (f, dk) = append_features(&phi, &[vec![1], vec![2]]).unwrap();
    assert_eq!(dk, 6);
    // Element 0: diffs to element 1 = (2, 4), to element 2 = (1, 2).
    assert_eq!(&f[0..6], &[0.0, 1.0, 1.5, 3.0, 1.0, 2.0]);
    // Element 1: diffs (0, 0) and (3, 2).
    assert_eq!(&f[6..12], &[2.0, 5.0, 1.5, 1.0, 0.0, 0.0]);
    assert!(append_features(
        &Phi::Env {
            n: 1,
            d: 1,
            x: &[0.0]
        },
        &[]
    )
    .is_err());
}

#[test]
fn bad_parameters_are_errors() {
    let p = Problem::random(1, FeatureKind::Env, 6, 3, 2);
    let phi = p.phi();
    let losses = p.losses();
    assert!(fit(
        &phi,
        &losses,
        &[0, 1],
        3,
        Surrogate::Hinge,
        -1.0,
        &SolverOpts::default()
    )
    .is_err());
    assert!(fit(
        &phi,
        &losses,
        &[0, 9],
        3,
        Surrogate::Hinge,
        1.0,
        &SolverOpts::default()
    )
    .is_err());
    assert!(train_level(
        &phi,
        &p.costs,
        3,
        &[0, 1],
        &[],
        &[],
        Surrogate::Hinge,
        &[1.0],
        &SolverOpts::default()
    )
    .is_err());
    assert!(train_level(
        &phi,
        &p.costs,
        3,
        &[0, 1],
        &[2],
        &[vec![0; 5]],
        Surrogate::Hinge,
        &[1.0],
        &SolverOpts::default()
    )
    .is_err());
}

#[test]
fn random_solve_probability_matches_enumeration() {
    let row = [0.0, 1.0, 0.0, 2.0, 3.0];
    for k in 1..=5 {
        // Enumerate all k-subsets of the 5 elements.
        let (mut hit, mut total) = (0, 0);
        for mask in 0u32..32 {
            if mask.count_ones() as usize != k {
                continue;
            }
            total += 1;
            if (0..5).any(|j| mask & (1 << j) != 0 && row[j] == 0.0) {
                hit += 1;
            }
        }
        let p = super::random_solve_probability(&row, k);
        assert!((p - hit as f64 / total as f64).abs() < 1e-12, "k={k}");
    }
}

#[test]
fn oracle_list_picks_the_cheapest_lowest_id() {
    let costs = [3.0, 1.0, 1.0, 0.5, 2.0, 0.5];
    assert_eq!(super::oracle_list(&costs, 3).unwrap(), vec![1, 0]);
}

/// Out-of-fold marginals, checked against an independent recomputation through the
/// public `fit`: each training row's out-of-fold prediction is what a scorer fitted
/// without its fold (at the level's lambda, on the level's losses) predicts.
/// The candidate a level chose (its marginals, bias and lambda) is one with the lowest
/// validation loss among all it tried.
fn assert_chosen_has_the_best_validation_loss(fit: &LevelFit) {
    let best = fit
        .per_lambda
        .iter()
        .map(|r| r.validation_loss)
        .fold(f64::INFINITY, f64::min);
    let chosen = fit
        .per_lambda
        .iter()
        .find(|r| r.marginals == fit.marginals && r.bias == fit.bias && r.lambda == fit.lambda)
        .unwrap();
    assert_eq!(chosen.validation_loss, best);
}

#[test]
fn out_of_fold_predictions_come_from_scorers_that_never_saw_the_row() {
    // d > n: level 1 can fit the training rows, the case cross-fitting is for.
    let p = Problem::random(21, FeatureKind::Env, 40, 5, 60);
    let phi = p.phi();
    let train: Vec<usize> = (0..28).collect();
    let val: Vec<usize> = (28..40).collect();
    let opts = SolverOpts::default();
    let lambdas = [0.1, 10.0];
    let cv = CrossFit {
        marginals: &[Marginals::InSample, Marginals::OutOfFold],
        bias: &[1.0],
        folds: 4,
        previous_oof: &[],
        progress: &NoProgress,
    };
    let l1 = train_level_cv(
        &phi,
        &p.costs,
        p.l,
        &train,
        &val,
        &[],
        &cv,
        Surrogate::Square,
        &lambdas,
        &opts,
    )
    .unwrap();
    // Level 1 has no earlier levels: only in-sample candidates.
    assert!(l1
        .per_lambda
        .iter()
        .all(|r| r.marginals == Marginals::InSample));
    assert_eq!(l1.per_lambda.len(), lambdas.len());
    let losses = marginal_losses(&p.costs, p.l, &vec![f64::INFINITY; p.n]).unwrap();
    let fold = fold_of(&train, 4);
    for f in 0..4 {
        let rows_in: Vec<usize> = train
            .iter()
            .zip(&fold)
            .filter(|(_, &g)| g != f)
            .map(|(&i, _)| i)
            .collect();
        let held: Vec<usize> = train
            .iter()
            .zip(&fold)
            .filter(|(_, &g)| g == f)
            .map(|(&i, _)| i)
            .collect();
        let s = fit(
            &phi,
            &losses,
            &rows_in,
            p.l,
            Surrogate::Square,
            l1.lambda,
            &opts,
        )
        .unwrap();
        let pred = s.scorer.predict(&phi, &held).unwrap();
        for (&i, &e) in held.iter().zip(&pred) {
            assert_eq!(l1.oof_predictions[i], e, "row {i} of fold {f}");
        }
    }
    // Rows outside training keep the full-data predictions.
    for &i in &val {
        assert_eq!(l1.oof_predictions[i], l1.predictions[i]);
    }
    // In-sample, level 1 solves more training rows than out of fold: what level 2 sees.
    let solved = |pred: &[u32]| {
        train
            .iter()
            .filter(|&&i| {
                let row = &p.costs[i * p.l..(i + 1) * p.l];
                let best = row.iter().copied().fold(f64::INFINITY, f64::min);
                row[pred[i] as usize] - best <= 1e-12
            })
            .count()
    };
    assert!(solved(&l1.predictions) > solved(&l1.oof_predictions));
    // Level 2: both marginals are candidates, each scored on validation, the best kept.
    let prev = [l1.predictions.clone()];
    let prev_oof = [l1.oof_predictions.clone()];
    let cv2 = CrossFit {
        marginals: &[Marginals::InSample, Marginals::OutOfFold],
        bias: &[1.0],
        folds: 4,
        previous_oof: &prev_oof,
        progress: &NoProgress,
    };
    let l2 = train_level_cv(
        &phi,
        &p.costs,
        p.l,
        &train,
        &val,
        &prev,
        &cv2,
        Surrogate::Square,
        &lambdas,
        &opts,
    )
    .unwrap();
    assert_eq!(l2.per_lambda.len(), 2 * lambdas.len());
    assert_chosen_has_the_best_validation_loss(&l2);
    // The out-of-fold candidates trained on the out-of-fold marginals: check one by `fit`.
    let m_oof = best_so_far(&p.costs, p.l, &prev_oof).unwrap();
    let losses_oof = marginal_losses(&p.costs, p.l, &m_oof).unwrap();
    let direct = fit(
        &phi,
        &losses_oof,
        &train,
        p.l,
        Surrogate::Square,
        10.0,
        &opts,
    )
    .unwrap();
    let r = l2
        .per_lambda
        .iter()
        .find(|r| r.marginals == Marginals::OutOfFold && r.lambda == 10.0)
        .unwrap();
    assert!((r.objective - direct.objective).abs() <= 1e-9 * direct.objective.abs().max(1.0));
    // Only in-sample, no folds: the paper's procedure, train_level exactly.
    let plain = train_level(
        &phi,
        &p.costs,
        p.l,
        &train,
        &val,
        &prev,
        Surrogate::Square,
        &lambdas,
        &opts,
    )
    .unwrap();
    let only = train_level_cv(
        &phi,
        &p.costs,
        p.l,
        &train,
        &val,
        &prev,
        &CrossFit {
            marginals: &[Marginals::InSample],
            bias: &[1.0],
            folds: 0,
            previous_oof: &prev_oof,
            progress: &NoProgress,
        },
        Surrogate::Square,
        &lambdas,
        &opts,
    )
    .unwrap();
    assert_eq!(plain.predictions, only.predictions);
    assert_eq!(plain.oof_predictions, plain.predictions);
    // Bad folds are errors.
    for folds in [1, 29] {
        let bad = CrossFit {
            marginals: &[Marginals::OutOfFold],
            bias: &[1.0],
            folds,
            previous_oof: &prev_oof,
            progress: &NoProgress,
        };
        assert!(train_level_cv(
            &phi,
            &p.costs,
            p.l,
            &train,
            &val,
            &prev,
            &bad,
            Surrogate::Square,
            &lambdas,
            &opts,
        )
        .is_err());
    }
}

#[test]
fn a_bias_feature_of_b_matches_the_dense_optimum_with_b_in_the_rows() {
    // The square optimum of the design whose bias column is B, solved densely here; lp
    // stores the bias weight times B, so its scorer scores plain rows (bias 1) the same.
    let p = Problem::random(31, FeatureKind::Env, 18, 4, 3);
    let phi = p.phi();
    let losses = p.losses();
    let train: Vec<usize> = (0..13).collect();
    let val: Vec<usize> = (13..18).collect();
    let (xr, dp) = design_rows(&phi, p.l, &train);
    let lr = row_losses(&losses, p.l, &train);
    let opts = SolverOpts {
        tol: 1e-12,
        ..Default::default()
    };
    for bias in [0.5, 7.0, 40.0] {
        let xb: Vec<Vec<f64>> = xr
            .iter()
            .map(|x| {
                let mut x = x.clone();
                x[dp - 1] = bias;
                x
            })
            .collect();
        let lambda = 0.3;
        let w_opt = square_optimum(FeatureKind::Env, &xb, &lr, p.l, dp, lambda);
        let want = indep_scores(FeatureKind::Env, &xb, p.l, &w_opt, dp);
        let cv = CrossFit {
            marginals: &[Marginals::InSample],
            bias: &[bias],
            folds: 0,
            previous_oof: &[],
            progress: &NoProgress,
        };
        let f = train_level_cv(
            &phi,
            &p.costs,
            p.l,
            &train,
            &val,
            &[],
            &cv,
            Surrogate::Square,
            &[lambda],
            &opts,
        )
        .unwrap();
        assert_eq!(f.bias, bias);
        assert_eq!(f.per_lambda[0].bias, bias);
        let got = indep_scores(FeatureKind::Env, &xr, p.l, &f.scorer.weights, dp);
        let scale = want.iter().map(|v| v.abs()).fold(1.0, f64::max);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-7 * scale, "bias {bias}: {g} vs {w}");
        }
        // The objective reported is the biased problem's: J at the dense optimum.
        let j = indep_objective(&want, &lr, &w_opt, Surrogate::Square, lambda);
        assert!(
            (f.objective - j).abs() <= 1e-7 * j,
            "{} vs {j}",
            f.objective
        );
    }
}

#[test]
fn bias_candidates_are_chosen_on_validation_and_ignored_for_pair_features() {
    let p = Problem::random(32, FeatureKind::Env, 30, 5, 4);
    let phi = p.phi();
    let train: Vec<usize> = (0..20).collect();
    let val: Vec<usize> = (20..30).collect();
    let cv = CrossFit {
        marginals: &[Marginals::InSample],
        bias: &[1.0, 30.0],
        folds: 0,
        previous_oof: &[],
        progress: &NoProgress,
    };
    let lambdas = [0.1, 10.0];
    let f = train_level_cv(
        &phi,
        &p.costs,
        p.l,
        &train,
        &val,
        &[],
        &cv,
        Surrogate::Hinge,
        &lambdas,
        &SolverOpts::default(),
    )
    .unwrap();
    assert_eq!(f.per_lambda.len(), 4);
    assert_chosen_has_the_best_validation_loss(&f);
    let q = Problem::random(33, FeatureKind::Pair, 12, 4, 3);
    let phi = q.phi();
    let train: Vec<usize> = (0..8).collect();
    let val: Vec<usize> = (8..12).collect();
    let f = train_level_cv(
        &phi,
        &q.costs,
        q.l,
        &train,
        &val,
        &[],
        &cv,
        Surrogate::Square,
        &lambdas,
        &SolverOpts::default(),
    )
    .unwrap();
    assert!(f.per_lambda.iter().all(|r| r.bias == 1.0));
    assert_eq!(f.per_lambda.len(), lambdas.len());
    let bad = CrossFit { bias: &[0.0], ..cv };
    assert!(train_level_cv(
        &p.phi(),
        &p.costs,
        p.l,
        &(0..20).collect::<Vec<_>>(),
        &(20..30).collect::<Vec<_>>(),
        &[],
        &bad,
        Surrogate::Square,
        &lambdas,
        &SolverOpts::default(),
    )
    .is_err());
}
/// lp's fast solvers at every lambda of the paper's grid, both surrogates, against an
/// independent optimum: cvxpy's primal solved by Clarabel at tight tolerances
/// (tests/python/level_reference.py), on an ill-conditioned phi(x) problem (d > n,
/// near-duplicate environments, feature scales over three decades, as case C's HoG
/// features) and a phi(x, xi) one. Every fit must be certified, and its objective within the
/// certified 1e-5 (plus Clarabel's own accuracy) of the reference.
#[test]
fn fits_match_cvxpy_clarabel_at_every_lambda() {
    let lambdas = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0];
    let problems = [
        ill_conditioned(5, 24, 5, 40),
        Problem::random(8, FeatureKind::Pair, 12, 4, 6),
    ];
    for (k, p) in problems.iter().enumerate() {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let (xr, _) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        let kind = match p.kind {
            FeatureKind::Env => "env",
            FeatureKind::Pair => "pair",
        };
        let json = serde_json::json!({
            "kind": kind, "l": p.l, "x": xr, "losses": lr,
            "lambdas": lambdas, "surrogates": ["hinge", "square"],
        });
        let path = std::env::temp_dir().join(format!(
            "lp-level-reference-{}-{k}.json",
            std::process::id()
        ));
        std::fs::write(&path, json.to_string()).unwrap();
        let out = crate::testing::python_reference(
            "level_reference.py",
            &["cvxpy".to_string(), path.display().to_string()],
        );
        let _ = std::fs::remove_file(&path);
        let mut seen = 0;
        for line in out.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            let sur = <Surrogate as crate::names::Named>::parse_or_explain(f[0]).unwrap();
            let lambda: f64 = f[1].parse().unwrap();
            let j_ref: f64 = f[2].parse().unwrap();
            assert_eq!(
                f[3], "optimal",
                "{kind} {sur:?} lambda {lambda}: Clarabel {}",
                f[3]
            );
            let fit = fit(
                &phi,
                &losses,
                &rows,
                p.l,
                sur,
                lambda,
                &SolverOpts::default(),
            )
            .unwrap();
            assert!(
                fit.converged,
                "{kind} {sur:?} lambda {lambda}: not certified"
            );
            assert!(
                (fit.objective - j_ref).abs() <= 2e-5 * j_ref,
                "{kind} {sur:?} lambda {lambda}: lp {} vs cvxpy/Clarabel {j_ref}",
                fit.objective
            );
            seen += 1;
        }
        assert_eq!(seen, 2 * lambdas.len(), "{kind}: reference printed {out:?}");
    }
}

#[test]
fn active_set_hinge_matches_the_independent_optimum() {
    // The primal-dual active-set method (phi(x) with d > n only) against the independent
    // subgradient/dual bracket and the interior-point optimum wherever it certifies. It must
    // certify every small lambda (the regime it is for) on the random problems; on the
    // ill-conditioned ones it may give up (block ascent and the interior-point method then
    // take over in the chain, tested elsewhere).
    use super::active_set::active_set_hinge;
    use super::levels::AnyReduced;
    use super::solvers::ipm_hinge;
    const TOL: f64 = 1e-9;
    let problems = vec![
        (Problem::random(2, FeatureKind::Env, 6, 3, 9), true),
        (Problem::random(7, FeatureKind::Env, 30, 8, 50), true),
        (Problem::random(8, FeatureKind::Env, 60, 12, 90), true),
        (ill_conditioned(21, 40, 6, 60), false),
        (ill_conditioned(5, 24, 5, 40), false),
    ];
    let (mut certified, mut versus_ipm) = (0, 0);
    for (p, must) in problems {
        let phi = p.phi();
        let losses = p.losses();
        let rows: Vec<usize> = (0..p.n).collect();
        let (xr, dp) = design_rows(&phi, p.l, &rows);
        let lr = row_losses(&losses, p.l, &rows);
        let std = Standardizer::fit(&phi, &rows).unwrap();
        let AnyReduced::Env(r) = AnyReduced::build(&phi, &std, &losses, p.l, &rows) else {
            unreachable!("an Env problem builds the Env design");
        };
        assert_eq!(r.design.r, r.design.n, "the test problems have d > n");
        for &lambda in &[0.001, 0.01, 0.1, 1.0, 10.0] {
            let sol = active_set_hinge(&r.design, lambda, TOL, 1_000_000, None).solution;
            if !sol.converged {
                assert!(
                    !must || lambda > 0.01,
                    "lambda {lambda}: active set not certified"
                );
                continue;
            }
            certified += 1;
            let w = r.full_weights(&sol.w);
            let j = independent_hinge_check(p.kind, &xr, &lr, p.l, dp, lambda, &w, sol.objective);
            // The interior-point method's rounding floor is above 1e-9 on some of these at
            // the smallest lambdas; it is compared wherever it certifies.
            let ipm = ipm_hinge(&r.design, lambda, 1e-9, usize::MAX);
            if !ipm.converged {
                continue;
            }
            versus_ipm += 1;
            assert!(
                (j - ipm.objective).abs() <= 2e-9 * j,
                "lambda {lambda}: active set {j} vs interior point {}",
                ipm.objective
            );
        }
    }
    assert!(
        certified >= 10,
        "only {certified} active-set fits certified"
    );
    assert!(
        versus_ipm >= 10,
        "only {versus_ipm} compared with the interior point"
    );
}

#[test]
fn active_set_face_solvers_agree() {
    // The face optimum over the fixed pairs (through K^-1) and over the free pairs (through
    // K_FF) are two ways to solve one linear system: on random splits they must agree, and
    // the free pairs' scores of the result must be -1 (its defining property).
    use super::active_set::{fixed_side, free_side};
    use super::design::Design;
    use super::levels::AnyReduced;
    let mut g = rng(99);
    for p in [
        Problem::random(7, FeatureKind::Env, 30, 8, 50),
        ill_conditioned(5, 24, 5, 40),
    ] {
        let AnyReduced::Env(r) = full_design(&p) else {
            unreachable!("an Env problem builds the Env design");
        };
        let d = &r.design;
        assert!(d.inverse_gram().is_some(), "d > n");
        for &lambda in &[0.01, 1.0] {
            for free_share in [0.2, 0.8] {
                let state: Vec<u8> = d
                    .losses
                    .iter()
                    .map(|&v| match () {
                        _ if v <= 0.0 => 0,
                        _ if g.next_f64() < free_share => 1,
                        _ if g.next_f64() < 0.5 => 0,
                        _ => 2,
                    })
                    .collect();
                let m = d.n * d.l;
                let (mut x, mut f) = (vec![0.0; m], vec![0.0; m]);
                fixed_side(d, lambda, &state, &mut x).unwrap();
                free_side(d, lambda, &state, &mut f).unwrap();
                let scale = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
                for k in 0..m {
                    assert!(
                        (x[k] - f[k]).abs() <= 1e-6 * scale,
                        "pair {k}: {} vs {}",
                        x[k],
                        f[k]
                    );
                }
                // Scores of the face optimum: u = -(1/lambda) A^T a.
                let mut ga = vec![0.0; d.dim()];
                d.adjoint(&f, &mut ga);
                let w: Vec<f64> = ga.iter().map(|v| -v / lambda).collect();
                let mut s = vec![0.0; m];
                d.scores(&w, &mut s);
                for k in 0..m {
                    if state[k] == 1 {
                        assert!((s[k] + 1.0).abs() <= 1e-6, "free pair {k}: score {}", s[k]);
                    }
                }
            }
        }
    }
}

/// A full-data problem and one of its folds (every environment with `i % 5 == held` left
/// out), each standardised and reduced on its own rows, as `train_level_cv` builds them;
/// with the fold's independently standardised rows and losses for the dual bracket.
struct FoldCase {
    full: super::levels::AnyReduced,
    fold: super::levels::AnyReduced,
    xr: Vec<Vec<f64>>,
    dp: usize,
    lr: Vec<f64>,
}

/// The reduced design of every environment of `p`, standardised on all of them.
fn full_design(p: &Problem) -> super::levels::AnyReduced {
    full_design_with(p, &p.losses())
}

/// [`full_design`] with other losses (`n x l`).
fn full_design_with(p: &Problem, losses: &[f64]) -> super::levels::AnyReduced {
    let phi = p.phi();
    let rows: Vec<usize> = (0..p.n).collect();
    let std = Standardizer::fit(&phi, &rows).unwrap();
    super::levels::AnyReduced::build(&phi, &std, losses, p.l, &rows)
}

fn fold_case(p: &Problem, held: usize) -> FoldCase {
    use super::levels::AnyReduced;
    let phi = p.phi();
    let losses = p.losses();
    let rows_in: Vec<usize> = (0..p.n).filter(|i| i % 5 != held).collect();
    let std_f = Standardizer::fit(&phi, &rows_in).unwrap();
    let (xr, dp) = design_rows(&phi, p.l, &rows_in);
    FoldCase {
        full: full_design(p),
        fold: AnyReduced::build(&phi, &std_f, &losses, p.l, &rows_in),
        xr,
        dp,
        lr: row_losses(&losses, p.l, &rows_in),
    }
}

/// The full fit `f`'s duals on `full_rows` with its path's central point, kept as
/// `train_level_cv` keeps them for the fold fits, and that point mapped to the fold's
/// `fold_rows` (which must be among `full_rows`).
fn kept_for_fold(
    full_rows: &[usize],
    fold_rows: &[usize],
    l: usize,
    f: &super::solvers::Solution,
    path: &super::solvers::LambdaPath,
) -> (super::levels::PairDuals, super::solvers::Central) {
    let kept = super::levels::PairDuals::new(full_rows, f.dual.clone())
        .expect("interior-point duals")
        .with_central(path.central().cloned());
    let central = kept
        .central_on(fold_rows, l)
        .expect("the fold's environments are the full fit's");
    (kept, central)
}

/// A fold's fit (a fifth of the environments left out) warm-started from the full fit's
/// duals of the same pairs (`train_level_cv`'s fold fits): the same certified optimum as
/// from scratch, checked against the independent dual bracket, in fewer products over the
/// grid; and a fit restarted from its own duals certifies within a few products.
#[test]
fn warm_started_fold_fits_reach_the_cold_optimum_sooner() {
    use super::levels::PairDuals;
    // Certified to 1e-9, so that the independent bracket can check the optimum itself.
    let opts = SolverOpts {
        tol: 1e-9,
        max_iter: 1_000_000,
        ..SolverOpts::default()
    };
    let (mut warm_products, mut cold_products) = (0, 0);
    for p in [
        Problem::random(31, FeatureKind::Env, 40, 6, 8),
        // d > n, as in cases C and D.
        Problem::random(32, FeatureKind::Env, 30, 5, 45),
    ] {
        let c = fold_case(&p, 2);
        for &lambda in &[0.01, 1.0, 100.0] {
            let f = c.full.solve(Surrogate::Hinge, lambda, &opts, None);
            assert!(f.converged, "lambda {lambda}: full fit");
            let duals = PairDuals::new(c.full.rows(), f.dual);
            let own = c
                .full
                .solve(Surrogate::Hinge, lambda, &opts, duals.as_ref());
            // (At once when a dual method certified; ADMM's and Newton-CG's certificates
            // pair their duals with their own primal point, not with w(a).)
            assert!(
                own.converged && own.iterations <= f.iterations.min(40),
                "lambda {lambda}: {} products from its own duals, {} from scratch",
                own.iterations,
                f.iterations
            );
            let cold = c.fold.solve(Surrogate::Hinge, lambda, &opts, None);
            let warm = c
                .fold
                .solve(Surrogate::Hinge, lambda, &opts, duals.as_ref());
            assert!(
                cold.converged && warm.converged,
                "lambda {lambda}: fold fits"
            );
            let j = independent_hinge_check(
                p.kind,
                &c.xr,
                &c.lr,
                p.l,
                c.dp,
                lambda,
                &warm.w,
                warm.objective,
            );
            // Both within the relative certificate of the optimum.
            assert!(
                (j - cold.objective).abs() <= 2e-9 * j,
                "lambda {lambda}: warm {j} vs cold {}",
                cold.objective
            );
            // Strong convexity: lambda/2 |w - w*|^2 <= J(w) - J* <= 1e-9 J for each.
            let dw2: f64 = warm
                .w
                .iter()
                .zip(&cold.w)
                .map(|(a, b)| (a - b).powi(2))
                .sum();
            assert!(
                lambda / 2.0 * dw2 <= 4e-9 * j,
                "lambda {lambda}: weights {dw2} apart"
            );
            warm_products += warm.iterations;
            cold_products += cold.iterations;
        }
    }
    assert!(
        warm_products < cold_products,
        "warm starts took {warm_products} products, cold {cold_products}"
    );
}

/// Duals are carried by environment: a subset in another order gets each environment's
/// own duals (as the solver left them for its design rows), and an environment they lack
/// starts at 0.
#[test]
fn fold_starts_carry_each_environments_duals() {
    use super::levels::PairDuals;
    let p = Problem::random(33, FeatureKind::Env, 12, 3, 4);
    let losses = p.losses();
    // Duals of a fit without environments 0, 5 and 10 (the fold of `fold_case`).
    let fit = fold_case(&p, 0).fold;
    let f = fit.solve(Surrogate::Hinge, 0.1, &SolverOpts::default(), None);
    // The solver's duals of environment i, by its design row.
    let of = |i: usize| {
        let q = fit
            .rows()
            .iter()
            .position(|&k| k == i)
            .expect("an active row");
        f.dual[q * p.l..(q + 1) * p.l].to_vec()
    };
    let (of6, of2) = (of(6), of(2));
    let duals = PairDuals::new(fit.rows(), f.dual.clone()).expect("hinge duals");
    let a = duals.on(&[6, 2, 10], p.l).unwrap();
    assert_eq!(&a[..p.l], &of6[..]);
    assert_eq!(&a[p.l..2 * p.l], &of2[..]);
    assert_eq!(&a[2 * p.l..], &vec![0.0; p.l][..]);
    assert!(of6
        .iter()
        .zip(&losses[6 * p.l..7 * p.l])
        .all(|(&x, &lo)| (0.0..=lo).contains(&x)));
    assert!(duals.on(&[1], p.l + 1).is_none());
    assert!(PairDuals::new(fit.rows(), Vec::new()).is_none());
}

/// The interior-point method from the duals `solvers::hinge_warm` hands it (a fold's fit
/// started from the full fit's duals, after block ascent ran from them and stopped): the
/// cold start's optimum, checked against the independent dual bracket, in fewer
/// interior-point products, on ill-conditioned features like case C's, where the
/// first-order methods leave the certificate to it. (From the full fit's duals directly
/// it takes more products than from the cold start on this problem: block ascent's passes
/// on the fold's own problem are what make the start good. Not every fit gains: on a
/// larger problem of this kind, 120 x 90, lambda = 10 took 913 products warm against 631
/// cold, while lambda = 0.001 and 0.1 took 866 and 689 against 1,049 and 811.)
#[test]
fn interior_point_from_nearby_duals_reaches_the_cold_optimum_sooner() {
    use super::levels::{AnyReduced, PairDuals};
    use super::solvers::{bcd_hinge, ipm_hinge, ipm_hinge_from};
    const TOL: f64 = 1e-9;
    let p = ill_conditioned(41, 40, 5, 60);
    let c = fold_case(&p, 3);
    let (AnyReduced::Env(full), AnyReduced::Env(fold)) = (&c.full, &c.fold) else {
        panic!("phi(x) builds the Env design");
    };
    let (mut warm_products, mut cold_products) = (0, 0);
    for &lambda in &[0.001, 0.1, 10.0] {
        let f = ipm_hinge(&full.design, lambda, TOL, usize::MAX);
        assert!(f.converged, "lambda {lambda}: full fit");
        // The full fit's duals of the fold's environments, in the fold design's row order.
        let start = PairDuals::new(&full.rows, f.dual)
            .and_then(|d| d.on(&fold.rows, p.l))
            .expect("interior-point duals");
        let bcd = bcd_hinge(&fold.design, lambda, TOL, 100, Some(&start));
        let cold = ipm_hinge(&fold.design, lambda, TOL, usize::MAX);
        let warm = ipm_hinge_from(&fold.design, lambda, TOL, usize::MAX, Some(&bcd.dual));
        assert!(
            cold.converged && warm.converged,
            "lambda {lambda}: fold fits"
        );
        let data = (&c.xr[..], &c.lr[..], c.dp);
        assert_at_cold_optimum(&p, data, fold, lambda, &warm, &cold, TOL, "warm");
        warm_products += warm.iterations;
        cold_products += cold.iterations;
    }
    assert!(
        warm_products < cold_products,
        "warm starts took {warm_products} products, cold {cold_products}"
    );
}

/// The interior-point method along a lambda path (`train_level_cv` fits a level's lambdas
/// largest first, each from the central point the one before left, `solvers::Central`):
/// every fit certified to the cold optimum, checked against the independent dual bracket,
/// in fewer products over the path than from the cold start.
#[test]
fn interior_point_along_a_lambda_path_reaches_the_cold_optima_sooner() {
    use super::design::Design;
    use super::levels::AnyReduced;
    use super::solvers::{ipm_hinge, ipm_hinge_on_path, LambdaPath};
    const TOL: f64 = 1e-9;
    let p = ill_conditioned(41, 40, 5, 60);
    let phi = p.phi();
    let rows: Vec<usize> = (0..p.n).collect();
    let (xr, dp) = design_rows(&phi, p.l, &rows);
    let lr = row_losses(&p.losses(), p.l, &rows);
    let AnyReduced::Env(full) = full_design(&p) else {
        panic!("phi(x) builds the Env design");
    };
    let mut path = LambdaPath::default();
    let (mut path_products, mut cold_products) = (0, 0);
    for &lambda in &[100.0, 10.0, 1.0, 0.1, 0.01, 0.001] {
        let f = ipm_hinge_on_path(&full.design, lambda, TOL, usize::MAX, &mut path);
        let cold = ipm_hinge(&full.design, lambda, TOL, usize::MAX);
        assert!(f.converged && cold.converged, "lambda {lambda}");
        assert!(path.has_central(), "lambda {lambda}: no central point kept");
        // The point, scaled to a smaller lambda, keeps its primal point w = -A^T a / lambda.
        let c = path.central().expect("kept");
        let (mut w0, mut w1) = (vec![0.0; full.design.dim()], vec![0.0; full.design.dim()]);
        full.design.adjoint(&c.duals_at(c.lambda()), &mut w0);
        full.design.adjoint(&c.duals_at(c.lambda() / 10.0), &mut w1);
        for (x, y) in w0.iter().zip(&w1) {
            let (x, y) = (x / c.lambda(), y * 10.0 / c.lambda());
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "w {x} vs {y}");
        }
        let data = (&xr[..], &lr[..], dp);
        assert_at_cold_optimum(&p, data, &full, lambda, &f, &cold, TOL, "path");
        path_products += f.iterations;
        cold_products += cold.iterations;
    }
    assert!(
        path_products < cold_products,
        "the path took {path_products} products, cold starts {cold_products}"
    );
}

/// A central point starts only a fit of its own pairs at a lambda no larger than its own
/// (`Central::fits`; scaled up, its duals could leave the box): at a larger lambda, on
/// a fold's design, or on the same pairs with smaller losses, the fit is the cold one bit
/// for bit. Mapped to the fold's pairs
/// (`PairDuals::central_on`, as the fold fits of `train_level_cv` take it), it starts the fold's fit,
/// which reaches the fold's own optimum.
#[test]
fn central_points_start_only_fits_they_fit() {
    use super::levels::AnyReduced;
    use super::solvers::{ipm_hinge, ipm_hinge_on_path, LambdaPath};
    const TOL: f64 = 1e-9;
    let p = ill_conditioned(43, 40, 5, 60);
    let c = fold_case(&p, 1);
    let (AnyReduced::Env(full), AnyReduced::Env(fold)) = (&c.full, &c.fold) else {
        panic!("phi(x) builds the Env design");
    };
    let mut path = LambdaPath::default();
    let f = ipm_hinge_on_path(&full.design, 0.1, TOL, usize::MAX, &mut path);
    assert!(f.converged && path.has_central());
    let same_bits = |a: &super::solvers::Solution, b: &super::solvers::Solution| {
        a.objective.to_bits() == b.objective.to_bits() && a.iterations == b.iterations
    };
    // A path holding f's point (each check starts from its own copy: a refused start runs
    // cold and leaves that run's point in the path).
    let after_f = || LambdaPath::from_central(path.central().cloned());
    // A larger lambda: cold.
    let up = ipm_hinge_on_path(
        &full.design,
        1.0,
        TOL,
        usize::MAX,
        &mut LambdaPath::default(),
    );
    let up_path = ipm_hinge_on_path(&full.design, 1.0, TOL, usize::MAX, &mut after_f());
    assert!(
        same_bits(&up, &up_path),
        "a larger lambda started from a smaller one's point"
    );
    // Another design's pairs: cold.
    let fold_cold = ipm_hinge(&fold.design, 0.1, TOL, usize::MAX);
    let fold_other = ipm_hinge_on_path(&fold.design, 0.1, TOL, usize::MAX, &mut after_f());
    assert!(
        same_bits(&fold_cold, &fold_other),
        "the full design's point started a fold fit"
    );
    // The same pairs with other losses (halved: the point's duals above the new bounds
    // would leave the box): cold. The pair counts agree, so only the box refuses it.
    let half: Vec<f64> = p.losses().iter().map(|v| v / 2.0).collect();
    let AnyReduced::Env(halved) = full_design_with(&p, &half) else {
        panic!("phi(x) builds the Env design");
    };
    assert_eq!(halved.rows, full.rows, "the same environments and pairs");
    let halved_cold = ipm_hinge(&halved.design, 0.1, TOL, usize::MAX);
    let halved_path = ipm_hinge_on_path(&halved.design, 0.1, TOL, usize::MAX, &mut after_f());
    assert!(
        halved_cold.converged && same_bits(&halved_cold, &halved_path),
        "a point outside the box started a fit"
    );
    // Mapped to the fold's pairs: the fold's optimum.
    let (kept, central) = kept_for_fold(&full.rows, &fold.rows, p.l, &f, &path);
    let mut fold_path = LambdaPath::from_central(Some(central));
    let g = ipm_hinge_on_path(&fold.design, 0.1, TOL, usize::MAX, &mut fold_path);
    assert!(
        g.converged && !same_bits(&g, &fold_cold),
        "the fold fit ran cold"
    );
    let data = (&c.xr[..], &c.lr[..], c.dp);
    assert_at_cold_optimum(
        &p,
        data,
        fold,
        0.1,
        &g,
        &fold_cold,
        TOL,
        "fold from the point",
    );
    // Environments the point does not have: no mapping.
    let more: Vec<usize> = (0..p.n + 1).collect();
    assert!(kept.central_on(&more, p.l).is_none());
}

/// A fit whose path holds a central point it can start from goes from the active set
/// straight to the interior-point method from that point (`active_set_then`): the same
/// run as `ipm_hinge_on_path` from the point, bit for bit, and the active set's products
/// besides. Both routes that hold a point in `train_level_cv`: a cold fit after a larger
/// lambda's, and a fold fit warm-started from its full fit's duals with the full fit's
/// point mapped to its pairs. Without a point the chain takes its other stages first,
/// another route.
#[test]
fn a_fit_whose_path_holds_a_point_goes_straight_to_the_interior_point() {
    use super::active_set::active_set_hinge;
    use super::design::EnvDesign;
    use super::levels::AnyReduced;
    use super::solvers::{
        ipm_hinge_on_path, solve_from_path, Central, LambdaPath, ACTIVE_SET_BUDGET,
    };
    let p = ill_conditioned(43, 40, 5, 60);
    let c = fold_case(&p, 1);
    let (AnyReduced::Env(full), AnyReduced::Env(fold)) = (&c.full, &c.fold) else {
        panic!("phi(x) builds the Env design");
    };
    let opts = SolverOpts::default();
    let lambda = 0.1;
    // The fit of `d` from `start` with a path holding `point` against the interior point
    // alone from that point.
    let check = |d: &EnvDesign, start: Option<&[f64]>, point: Option<Central>, what: &str| {
        let budget = opts.max_iter.min(ACTIVE_SET_BUDGET);
        let act = active_set_hinge(d, lambda, opts.tol, budget, start).solution;
        assert!(!act.converged, "{what}: the active set alone certifies");
        let from = || LambdaPath::from_central(point.clone());
        let ipm = ipm_hinge_on_path(d, lambda, opts.tol, usize::MAX, &mut from());
        let fit = |path: &mut LambdaPath| {
            solve_from_path(d, Surrogate::Hinge, lambda, &opts, start, Some(path))
        };
        let straight = fit(&mut from());
        assert!(ipm.converged && straight.converged, "{what}");
        assert_eq!(
            straight.objective.to_bits(),
            ipm.objective.to_bits(),
            "{what}"
        );
        assert_eq!(straight.w, ipm.w, "{what}");
        assert_eq!(
            straight.iterations,
            act.iterations + ipm.iterations,
            "{what}"
        );
        // Without the point: the chain's other stages, another route.
        let chain = fit(&mut LambdaPath::default());
        assert!(chain.converged, "{what}");
        assert_ne!(
            (chain.objective.to_bits(), chain.iterations),
            (straight.objective.to_bits(), straight.iterations),
            "{what}"
        );
    };
    // A cold fit after lambda = 1's.
    let mut path = LambdaPath::default();
    let first = ipm_hinge_on_path(&full.design, 1.0, opts.tol, usize::MAX, &mut path);
    assert!(first.converged && path.has_central());
    check(
        &full.design,
        None,
        path.central().cloned(),
        "cold, on the path",
    );
    // A fold fit: from the full fit's duals at lambda, and its point on the fold's pairs.
    let mut full_path = LambdaPath::default();
    let f = ipm_hinge_on_path(&full.design, lambda, opts.tol, usize::MAX, &mut full_path);
    assert!(f.converged && full_path.has_central());
    let (kept, point) = kept_for_fold(&full.rows, &fold.rows, p.l, &f, &full_path);
    let start = kept.on(&fold.rows, p.l).expect("the fold's pairs");
    check(&fold.design, Some(&start), Some(point), "fold, warm");
}

/// A level's lambdas fitted as a path (largest first, each interior-point method from the
/// point the one before left; on phi(x) with a singular Gram matrix) or one by one reach
/// each lambda's own optimum: the objectives of `train_level` match independent cold fits
/// of every lambda to the certificates' 1e-5.
#[test]
fn a_levels_lambda_path_reaches_each_lambdas_optimum() {
    let opts = SolverOpts {
        max_iter: 30_000,
        ..Default::default()
    };
    let lambdas: Vec<f64> = (-3..=3).map(|e| 10f64.powi(e)).collect();
    for p in [
        // d < n: a singular Gram matrix, fitted as a path.
        Problem::random(23, FeatureKind::Env, 40, 5, 8),
        // d > n and phi(x, xi): each lambda on its own.
        ill_conditioned(21, 40, 6, 60),
        Problem::random(22, FeatureKind::Pair, 40, 5, 8),
    ] {
        let phi = p.phi();
        let losses = p.losses();
        let train: Vec<usize> = (0..30).collect();
        let val: Vec<usize> = (30..p.n).collect();
        let level = train_level(
            &phi,
            &p.costs,
            p.l,
            &train,
            &val,
            &[],
            Surrogate::Hinge,
            &lambdas,
            &opts,
        )
        .unwrap();
        // Only the singular-Gram phi(x) design takes the path: elsewhere every fit is the
        // cold one, product for product; on the path some interior-point method starts
        // from a central point, so some fit's route differs.
        let mut same_route = true;
        for r in &level.per_lambda {
            let cold = fit(
                &phi,
                &losses,
                &train,
                p.l,
                Surrogate::Hinge,
                r.lambda,
                &opts,
            )
            .unwrap();
            same_route &= r.iterations == cold.iterations && r.objective == cold.objective;
            assert!(r.converged && cold.converged, "lambda {}", r.lambda);
            assert!(
                (r.objective - cold.objective).abs() <= 2e-5 * cold.objective,
                "{:?} lambda {}: path {} vs cold {}",
                p.kind,
                r.lambda,
                r.objective,
                cold.objective
            );
        }
        let path = p.kind == FeatureKind::Env && p.d < 30;
        assert_eq!(!same_route, path, "{:?} d = {}: routes", p.kind, p.d);
    }
}

/// A progress sink that counts the items done (a level announces no total itself).
#[derive(Default)]
struct Counter {
    done: std::sync::atomic::AtomicU64,
}

impl crate::progress::Progress for Counter {
    fn set_total(&self, _: u64) {}
    fn inc(&self, n: u64) {
        self.done.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
    }
}

/// A level reports each fit once as it ends, as many as `CrossFit::fits` announces: on a
/// lambda path (the singular-Gram phi(x) design), with bias candidates, with both
/// marginals from level 2 on, with fold fits and without (level 3, as the last level
/// fits none), and on phi(x, xi), where the bias candidates collapse to one.
#[test]
fn a_level_counts_each_fit_once_on_its_progress() {
    let lambdas = [0.1, 1.0, 10.0];
    let train: Vec<usize> = (0..30).collect();
    let val: Vec<usize> = (30..40).collect();
    for (p, expected) in [
        (Problem::random(23, FeatureKind::Env, 40, 5, 8), [9, 15, 12]),
        (Problem::random(22, FeatureKind::Pair, 40, 5, 8), [6, 9, 6]),
    ] {
        let phi = p.phi();
        let mut previous = Vec::new();
        let mut previous_oof = Vec::new();
        for want in expected {
            let counter = Counter::default();
            let folds = if previous.len() < 2 { 3 } else { 0 };
            let cv = CrossFit {
                marginals: &[Marginals::InSample, Marginals::OutOfFold],
                bias: &[1.0, 3.0],
                folds,
                previous_oof: &previous_oof,
                progress: &counter,
            };
            let announced = cv.fits(p.kind, previous.len(), lambdas.len());
            let level = train_level_cv(
                &phi,
                &p.costs,
                p.l,
                &train,
                &val,
                &previous,
                &cv,
                Surrogate::Hinge,
                &lambdas,
                &SolverOpts::default(),
            )
            .unwrap();
            let done = counter.done.load(std::sync::atomic::Ordering::Relaxed);
            assert_eq!(
                (announced, done),
                (want, want),
                "{:?} level {}",
                p.kind,
                previous.len() + 1
            );
            assert_eq!((level.per_lambda.len() + folds) as u64, want);
            previous.push(level.predictions);
            previous_oof.push(level.oof_predictions);
        }
    }
}

/// A cold fit's interior-point method starts from the earlier stages' duals only when their
/// certificate is within `IPM_WARM_GAP` (`close_duals`). On phi(x, xi), where no block
/// ascent runs before it: duals near the optimum take the warm path (certified, the cold
/// optimum to the certificate, in fewer products over the grid), and zero duals (relative
/// gap 1) the cold one, bit for bit, one product later (the check).
#[test]
fn interior_point_starts_from_close_duals_only() {
    use super::design::Design;
    use super::levels::AnyReduced;
    use super::solvers::{bcd_then_ipm, close_duals, ipm_hinge, Solution};
    const TOL: f64 = 1e-9;
    const BUDGET: usize = 1_000_000;
    let p = Problem::random(5, FeatureKind::Pair, 30, 5, 8);
    let AnyReduced::Pair(red) = full_design(&p) else {
        panic!("phi(x, xi) builds the Pair design");
    };
    let d = &red.design;
    let opts = SolverOpts {
        tol: TOL,
        max_iter: BUDGET,
        ..Default::default()
    };
    let start = |dual: Vec<f64>| Solution {
        w: vec![0.0; d.dim()],
        objective: f64::INFINITY,
        iterations: 0,
        converged: false,
        dual,
    };
    let (mut warm_products, mut cold_products) = (0, 0);
    for &lambda in &[0.1, 1.0, 10.0, 100.0] {
        let cold = ipm_hinge(d, lambda, TOL, BUDGET - 1);
        assert!(cold.converged, "lambda {lambda}: cold fit");
        // The optimum's duals, moved a hundredth of the way to the middle of their boxes.
        let near: Vec<f64> = cold
            .dual
            .iter()
            .zip(d.losses())
            .map(|(&a, &l)| 0.99 * a + 0.005 * l)
            .collect();
        assert!(
            close_duals(d, lambda, &mut start(near.clone())),
            "lambda {lambda}"
        );
        let warm = bcd_then_ipm(d, lambda, &opts, start(near), None, false);
        assert!(warm.converged, "lambda {lambda}: warm fit");
        assert!(
            (warm.objective - cold.objective).abs() <= 2.0 * TOL * cold.objective,
            "lambda {lambda}: warm {} vs cold {}",
            warm.objective,
            cold.objective
        );
        warm_products += warm.iterations;
        cold_products += cold.iterations;
        let zero = vec![0.0; cold.dual.len()];
        assert!(
            !close_duals(d, lambda, &mut start(zero.clone())),
            "lambda {lambda}"
        );
        let again = bcd_then_ipm(d, lambda, &opts, start(zero), None, false);
        assert_eq!(again.objective.to_bits(), cold.objective.to_bits());
        assert_eq!(again.iterations, cold.iterations + 1);
    }
    assert!(
        warm_products < cold_products,
        "warm starts took {warm_products} products, cold {cold_products}"
    );
}

#[test]
fn cold_fits_on_an_invertible_gram_matrix_start_with_block_ascent() {
    // On phi(x) with an invertible Gram matrix (d > n), a cold hinge fit starts with block
    // ascent from zero (its periodic active-set jumps included) for up to
    // BCD_FIRST_BUDGET products, and only then the Newton-CG chain: where block ascent
    // certifies within that budget, the fit is exactly that run (bit for bit, the same
    // products), and either way the fit is certified at the interior-point optimum.
    use super::levels::AnyReduced;
    use super::solvers::{bcd_hinge, ipm_hinge, solve, BCD_FIRST_BUDGET};
    const TOL: f64 = 1e-9;
    let opts = SolverOpts {
        tol: TOL,
        max_iter: 1_000_000,
        ..Default::default()
    };
    let (mut versus_ipm, mut by_block_ascent) = (0, 0);
    for p in [
        Problem::random(7, FeatureKind::Env, 30, 8, 50),
        Problem::random(8, FeatureKind::Env, 60, 12, 90),
        Problem::random(11, FeatureKind::Env, 40, 10, 70),
    ] {
        let AnyReduced::Env(r) = full_design(&p) else {
            panic!("phi(x) builds the Env design");
        };
        let d = &r.design;
        assert_eq!(d.r, d.n, "the test problems have d > n");
        for &lambda in &[0.001, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0] {
            let fit = solve(d, Surrogate::Hinge, lambda, &opts);
            assert!(fit.converged, "lambda {lambda}: not certified");
            let ipm = ipm_hinge(d, lambda, TOL, usize::MAX);
            if ipm.converged {
                assert!(
                    (fit.objective - ipm.objective).abs() <= 2.0 * TOL * ipm.objective,
                    "lambda {lambda}: {} vs interior point {}",
                    fit.objective,
                    ipm.objective
                );
                versus_ipm += 1;
            }
            let bcd = bcd_hinge(d, lambda, TOL, BCD_FIRST_BUDGET, None);
            if bcd.converged {
                by_block_ascent += 1;
                assert_eq!(
                    fit.objective.to_bits(),
                    bcd.objective.to_bits(),
                    "lambda {lambda}"
                );
                assert_eq!(fit.iterations, bcd.iterations, "lambda {lambda}");
            }
        }
    }
    assert!(
        versus_ipm >= 15,
        "only {versus_ipm} of 21 fits compared with the interior point"
    );
    assert!(
        by_block_ascent >= 10,
        "only {by_block_ascent} certified by block ascent first"
    );
}

/// The interior-point method's KKT solve is refined only when its residual is above
/// `KKT_REFINE_TOL` of the right-hand side (`train_level` version 28). On both designs, at
/// barrier terms spanning ten orders of magnitude as late interior-point iterations have,
/// each solve is compared with the plain solve and its residual under `N` applied through
/// the design's own products (`A A^T / lambda + diag(dg)`): where that residual is within
/// the tolerance the plain solve is returned as it is, for one solve and one residual's
/// work; where it is not, the refinement step is taken (one more solve) and lowers the
/// residual. These problems have both kinds (the Pair design's solve at lambda = 0.01
/// needs its step). A factorisation on the buffers of a spent one solves bit for bit as a
/// fresh one.
#[test]
fn kkt_solves_are_refined_only_when_their_residual_is_large() {
    use super::design::Design;
    use super::levels::AnyReduced;
    use super::linalg::dot;
    use super::solvers::{kkt_apply, kkt_solve_refined, KKT_REFINE_TOL};
    /// `||b - N x|| / ||b||`, N applied through the design's products.
    fn residual<D: Design>(d: &D, dg: &[f64], lambda: f64, b: &[f64], x: &[f64]) -> f64 {
        let (mut ga, mut nx) = (vec![0.0; d.dim()], vec![0.0; b.len()]);
        kkt_apply(d, dg, lambda, x, &mut ga, &mut nx);
        let res: f64 = b.iter().zip(&nx).map(|(bk, nk)| (bk - nk).powi(2)).sum();
        res.sqrt() / dot(b, b).sqrt()
    }
    /// (solves left plain, solves refined).
    fn check<D: Design>(d: &D, seed: u64) -> (usize, usize) {
        let m = d.rows() * d.l();
        let losses = d.losses();
        let mut g = rng(seed);
        let (mut plain, mut refined) = (0, 0);
        let mut spent = None;
        for &lambda in &[0.01, 1.0, 100.0] {
            let dg: Vec<f64> = (0..m)
                .map(|_| 10f64.powf(10.0 * g.next_f64() - 5.0))
                .collect();
            let b: Vec<f64> = (0..m)
                .map(|k| {
                    if losses[k] > 0.0 {
                        g.next_f64() - 0.5
                    } else {
                        0.0
                    }
                })
                .collect();
            let kkt = d.kkt(&dg, lambda, None).expect("positive definite");
            let (_, solve_work, unit) = d.kkt_work();
            let mut x0 = vec![0.0; m];
            d.kkt_solve(&kkt, &b, &mut x0);
            // Factored again in the buffers of the lambda before (as the interior-point
            // method reuses its previous iteration's): the same solve, bit for bit.
            let reused = d.kkt(&dg, lambda, spent.take()).expect("positive definite");
            let mut xr = vec![0.0; m];
            d.kkt_solve(&reused, &b, &mut xr);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
            assert_eq!(bits(&xr), bits(&x0), "lambda {lambda}: reused buffers");
            spent = Some(reused);
            let r0 = residual(d, &dg, lambda, &b, &x0);
            let mut x = vec![0.0; m];
            let work = kkt_solve_refined(d, &kkt, (&dg, lambda), &b, &mut x, (solve_work, unit));
            if r0 <= KKT_REFINE_TOL {
                assert_eq!(x, x0, "lambda {lambda}: residual {r0:e} left as solved");
                assert_eq!(work, solve_work + unit, "lambda {lambda}");
                plain += 1;
            } else {
                let r = residual(d, &dg, lambda, &b, &x);
                assert!(r < r0, "lambda {lambda}: refined {r:e}, plain {r0:e}");
                assert_eq!(work, 2.0 * solve_work + unit, "lambda {lambda}");
                refined += 1;
            }
        }
        (plain, refined)
    }
    let env = Problem::random(7, FeatureKind::Env, 30, 6, 12);
    let AnyReduced::Env(red) = full_design(&env) else {
        panic!("phi(x) builds the Env design");
    };
    let (p1, r1) = check(&red.design, 1);
    let pair = Problem::random(8, FeatureKind::Pair, 30, 6, 12);
    let AnyReduced::Pair(red) = full_design(&pair) else {
        panic!("phi(x, xi) builds the Pair design");
    };
    let (p2, r2) = check(&red.design, 2);
    // Both branches ran (the test would prove nothing about the other otherwise).
    assert!(
        p1 + p2 > 0 && r1 + r2 > 0,
        "plain {p1} + {p2}, refined {r1} + {r2}"
    );
}

#[test]
fn standardising_features_beyond_1e154_does_not_overflow() {
    // Column 0 at 1e160 (its squares overflow), column 1 ordinary.
    let x = [1e160, 1.7, 3e160, 0.23, 2e160, 5.3];
    let phi = Phi::Env { n: 3, d: 2, x: &x };
    let s = Standardizer::fit(&phi, &[0, 1, 2]).unwrap();
    let sd0 = (2.0f64 / 3.0).sqrt() * 1e160;
    assert!((s.mean[0] / 2e160 - 1.0).abs() < 1e-15, "{}", s.mean[0]);
    assert!((s.scale[0] / sd0 - 1.0).abs() < 1e-15, "{}", s.scale[0]);
    // The ordinary column by the plain sums, bit for bit; the sums in units of its
    // largest value round differently, so this tells the two apart.
    let col = [1.7, 0.23, 5.3];
    let plain = |c: f64| {
        let m = col.iter().map(|v| v / c).sum::<f64>() / 3.0;
        let v = col.iter().map(|v| (v / c - m) * (v / c - m)).sum::<f64>() / 3.0;
        (m * c, v.sqrt() * c)
    };
    assert_ne!(plain(1.0), plain(5.3), "the check below could not tell");
    assert_eq!((s.mean[1], s.scale[1]), plain(1.0));
    let mut out = [0.0; 2];
    s.apply(&x[2..4], &mut out);
    assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
}
