//! Baselines reported beside the learned list (CASE_STUDIES.md "The learner"): the static
//! greedy list (SeqOpt), the expected loss of a random list, loss regression (Dey et al.,
//! paper 5.9), and the appended features of equation (25).
//!
//! Loss regression has the same greedy-level shape as [`crate::learn::train_level`] and
//! returns the same [`LevelFit`], with a [`Scorer`] whose scores are the negated predicted
//! losses (centred, which leaves the argmax unchanged), so the evaluate stage treats both
//! methods alike. Appended features only build a new `phi(x, xi)`; the ordinary
//! `train_level` trains on it.

use rayon::prelude::*;

use super::data::{
    argmax_predict, best_so_far, check_costs, check_rows, marginal_losses, FeatureKind, Phi,
    Standardizer,
};
use super::design::{centre, env_rows};
use super::levels::{
    check_lambda, check_level_inputs, choose, list_loss_with, LambdaResult, LevelFit,
};
use super::linalg::{basis, cholesky, cholesky_solve, dot, gemm_nt, transpose};
use super::metrics::solved_tol;
use super::scorer::Scorer;
use super::{LearnError, Result};

/// The static greedy list (SeqOpt): at each level the element with the lowest mean training
/// marginal loss `mean_i (min(c_ij, m_i) - min_j c_ij)`, where `m_i` is the best cost of the
/// elements chosen so far; ties go to the lowest element id. Once every training environment
/// is solved all elements tie, so the list continues with element 0 (or the lowest id).
pub fn static_list(
    costs: &[f64],
    l: usize,
    train_rows: &[usize],
    budget: usize,
) -> Result<Vec<u32>> {
    let n = check_costs(costs, l)?;
    check_rows("static_list rows", train_rows, n)?;
    if train_rows.is_empty() {
        return Err(LearnError::Empty("static_list rows"));
    }
    let mut m = vec![f64::INFINITY; n];
    let mut list = Vec::with_capacity(budget);
    for _ in 0..budget {
        let mut total = vec![0.0; l];
        for &i in train_rows {
            let row = &costs[i * l..(i + 1) * l];
            let best = row.iter().copied().fold(f64::INFINITY, f64::min);
            for (t, &c) in total.iter_mut().zip(row) {
                *t += c.min(m[i]) - best;
            }
        }
        let mut pick = 0;
        for j in 1..l {
            if total[j] < total[pick] {
                pick = j;
            }
        }
        list.push(pick as u32);
        for &i in train_rows {
            m[i] = m[i].min(costs[i * l + pick]);
        }
    }
    Ok(list)
}

/// Exact expected loss, per environment of `rows`, of a list of `k` distinct elements drawn
/// uniformly at random: with the costs sorted `c_(1) <= ... <= c_(l)`, the list's minimum
/// is `c_(r)` with probability `C(l - r, k - 1) / C(l, k)`, so the expectation is
/// `sum_r c_(r) C(l - r, k - 1) / C(l, k) - c_(1)`. Ties need no care: tied order
/// statistics have equal values.
pub fn random_list_expected_loss(
    costs: &[f64],
    l: usize,
    rows: &[usize],
    k: usize,
) -> Result<Vec<f64>> {
    let n = check_costs(costs, l)?;
    check_rows("random_list_expected_loss rows", rows, n)?;
    if k == 0 || k > l {
        return Err(LearnError::Parameter {
            name: "k",
            value: k.to_string(),
            why: "list size must be in 1..=l",
        });
    }
    let mut sorted = vec![0.0; l];
    Ok(rows
        .iter()
        .map(|&i| {
            sorted.copy_from_slice(&costs[i * l..(i + 1) * l]);
            sorted.sort_by(f64::total_cmp);
            // p_1 = k / l; p_{r+1} / p_r = (l - r - k + 1) / (l - r)  (1-based r).
            let mut p = k as f64 / l as f64;
            let mut e = 0.0;
            for r in 1..=(l - k + 1) {
                e += p * sorted[r - 1];
                if r < l {
                    p *= (l - r - k + 1) as f64 / (l - r) as f64;
                }
            }
            e - sorted[0]
        })
        .collect())
}

/// The oracle's "list": for every environment the element of lowest cost (ties to the
/// lowest id), so its loss is 0 by definition (eq. 1).
pub fn oracle_list(costs: &[f64], l: usize) -> Result<Vec<u32>> {
    check_costs(costs, l)?;
    Ok(costs
        .chunks_exact(l)
        .map(|row| {
            let mut pick = 0;
            for j in 1..l {
                if row[j] < row[pick] {
                    pick = j;
                }
            }
            pick as u32
        })
        .collect())
}

/// Probability that a uniformly random list of `k` distinct elements contains an
/// optimal element of `row` (cost within [`solved_tol`] of the best):
/// `1 - C(L - z, k) / C(L, k)` with `z` optimal elements, computed as
/// `1 - prod_{t<k} (L - z - t) / (L - t)`.
pub fn random_solve_probability(row: &[f64], k: usize) -> f64 {
    let l = row.len();
    let best = row.iter().copied().fold(f64::INFINITY, f64::min);
    let tol = solved_tol(row);
    let z = row.iter().filter(|&&c| c - best <= tol).count();
    let k = k.min(l);
    let mut p_miss = 1.0;
    for t in 0..k {
        if z + t >= l {
            p_miss = 0.0;
            break;
        }
        p_miss *= (l - z - t) as f64 / (l - t) as f64;
    }
    1.0 - p_miss
}

/// Builds the appended features of eq. (25) for level k = `previous.len() + 1` from
/// `phi(x, xi)`: `phi^k_ij = (phi_ij, mean_m |phi_ij - phi_i,xi^m|, min_m |phi_ij -
/// phi_i,xi^m|)` (absolute values per component) over the elements `xi^m = previous[m][i]`
/// predicted at the earlier levels. At level 1 it is `phi` itself.
///
/// Returns the new feature array (`n x l x d_k`, row-major) and `d_k` (d, or 3d from level 2
/// on); wrap it as `Phi::Pair { n, l, d: d_k, x: &features }`.
pub fn append_features(phi: &Phi, previous: &[Vec<u32>]) -> Result<(Vec<f64>, usize)> {
    let (n, l, d, x) = match *phi {
        Phi::Pair { n, l, d, x } => (n, l, d, x),
        Phi::Env { .. } => {
            return Err(LearnError::Mismatch(
                "appended features (eq. 25) need phi(x, xi) (Phi::Pair)".into(),
            ))
        }
    };
    phi.validate(l)?;
    for p in previous {
        super::data::check_predictions("previous predictions", p, n, l)?;
    }
    if previous.is_empty() {
        return Ok((x.to_vec(), d));
    }
    let dk = 3 * d;
    let k1 = previous.len() as f64;
    let mut out = vec![0.0; n * l * dk];
    for i in 0..n {
        for j in 0..l {
            let base = &x[(i * l + j) * d..(i * l + j + 1) * d];
            let o = &mut out[(i * l + j) * dk..(i * l + j + 1) * dk];
            o[..d].copy_from_slice(base);
            o[2 * d..].fill(f64::INFINITY);
            for p in previous {
                let e = p[i] as usize;
                let other = &x[(i * l + e) * d..(i * l + e + 1) * d];
                for c in 0..d {
                    let diff = (base[c] - other[c]).abs();
                    o[d + c] += diff / k1;
                    o[2 * d + c] = o[2 * d + c].min(diff);
                }
            }
        }
    }
    Ok((out, dk))
}

/// The design of a ridge regression: centred standardised features of the regression rows
/// in an orthonormal basis, with everything needed to map back.
struct Ridge {
    /// Gram `Z^T Z` (`r x r`).
    gram: Vec<f64>,
    /// `Z^T y_c` per output (`outputs x r`).
    zty: Vec<f64>,
    /// `r x dim`.
    q: Vec<f64>,
    r: usize,
    dim: usize,
    /// Feature means over the regression samples (`dim`).
    xbar: Vec<f64>,
    /// Target means per output.
    ybar: Vec<f64>,
    /// `sum ||y_c||^2` per output (for the objective).
    yy: Vec<f64>,
}

impl Ridge {
    /// `samples` rows of dim `dim` and targets `y` (`samples x outputs`).
    fn new(x: &[f64], samples: usize, dim: usize, y: &[f64], outputs: usize) -> Ridge {
        let mut xbar = vec![0.0; dim];
        let mut ybar = vec![0.0; outputs];
        for s in 0..samples {
            for c in 0..dim {
                xbar[c] += x[s * dim + c] / samples as f64;
            }
            for o in 0..outputs {
                ybar[o] += y[s * outputs + o] / samples as f64;
            }
        }
        let mut xc = x.to_vec();
        for row in xc.chunks_exact_mut(dim.max(1)).take(samples) {
            if dim > 0 {
                for (v, m) in row.iter_mut().zip(&xbar) {
                    *v -= m;
                }
            }
        }
        let mut yct = vec![0.0; outputs * samples];
        let mut yy = vec![0.0; outputs];
        for s in 0..samples {
            for o in 0..outputs {
                let v = y[s * outputs + o] - ybar[o];
                yct[o * samples + s] = v;
                yy[o] += v * v;
            }
        }
        let b = basis(&xc, samples, dim);
        let r = b.r;
        let zt = transpose(&b.z, samples, r);
        let mut gram = vec![0.0; r * r];
        gemm_nt(&zt, r, &zt, r, samples, &mut gram);
        let mut zty = vec![0.0; outputs * r];
        gemm_nt(&yct, outputs, &zt, r, samples, &mut zty);
        Ridge {
            gram,
            zty,
            q: b.q,
            r,
            dim,
            xbar,
            ybar,
            yy,
        }
    }

    /// Weights (`outputs x dim`), biases and the objective
    /// `sum_o [ ||y_o - b_o - X w_o||^2 + lambda/2 ||w_o||^2 ]`.
    fn solve(&self, lambda: f64) -> (Vec<f64>, Vec<f64>, f64) {
        let (r, outputs) = (self.r, self.ybar.len());
        let mut u = self.zty.clone();
        let mut objective: f64 = self.yy.iter().sum();
        if r > 0 {
            let mut a = self.gram.clone();
            for k in 0..r {
                a[k * r + k] += 0.5 * lambda;
            }
            let ok = cholesky(&mut a, r);
            debug_assert!(ok, "G + lambda/2 I is SPD for lambda > 0");
            for (uo, zo) in u.chunks_exact_mut(r).zip(self.zty.chunks_exact(r)) {
                cholesky_solve(&a, r, uo);
                // At the optimum the objective is ||y_c||^2 - u . Z^T y_c.
                objective -= dot(uo, zo);
            }
        }
        let mut w = vec![0.0; outputs * self.dim];
        if r > 0 {
            let qt = transpose(&self.q, r, self.dim);
            gemm_nt(&u, outputs, &qt, self.dim, r, &mut w);
        }
        let b = (0..outputs)
            .map(|o| self.ybar[o] - dot(&w[o * self.dim..(o + 1) * self.dim], &self.xbar))
            .collect();
        (w, b, objective)
    }
}

/// The regression problem of one level, built once and solved for each lambda.
enum Regression {
    Env { ridge: Ridge, l: usize, d: usize },
    Pair { ridge: Ridge, d: usize },
}

impl Regression {
    fn build(
        phi: &Phi,
        std: &Standardizer,
        losses: &[f64],
        l: usize,
        rows: &[usize],
    ) -> Regression {
        let d = phi.d();
        match phi.kind() {
            FeatureKind::Env => {
                let xb = env_rows(phi, std, rows);
                // Drop the bias column: the regression has its own unpenalised intercept.
                let mut x = Vec::with_capacity(rows.len() * d);
                for row in xb.chunks_exact(d + 1) {
                    x.extend_from_slice(&row[..d]);
                }
                let mut y = Vec::with_capacity(rows.len() * l);
                for &i in rows {
                    y.extend_from_slice(&losses[i * l..(i + 1) * l]);
                }
                Regression::Env {
                    ridge: Ridge::new(&x, rows.len(), d, &y, l),
                    l,
                    d,
                }
            }
            FeatureKind::Pair => {
                let mut x = Vec::with_capacity(rows.len() * l * d);
                let mut buf = vec![0.0; d];
                let mut y = Vec::with_capacity(rows.len() * l);
                for &i in rows {
                    for j in 0..l {
                        std.apply(phi.row(i, j), &mut buf);
                        x.extend_from_slice(&buf);
                        y.push(losses[i * l + j]);
                    }
                }
                Regression::Pair {
                    ridge: Ridge::new(&x, rows.len() * l, d, &y, 1),
                    d,
                }
            }
        }
    }

    /// Scorer weights whose scores are the negated predicted losses (centred), and the ridge
    /// objective.
    fn solve(&self, lambda: f64) -> (Vec<f64>, f64) {
        match self {
            Regression::Env { ridge, l, d } => {
                let (w, b, obj) = ridge.solve(lambda);
                let dp = d + 1;
                let mut out = vec![0.0; l * dp];
                for j in 0..*l {
                    for c in 0..*d {
                        out[j * dp + c] = -w[j * d + c];
                    }
                    out[j * dp + d] = -b[j];
                }
                centre(&mut out, *l, dp);
                (out, obj)
            }
            Regression::Pair { ridge, d } => {
                let (w, _b, obj) = ridge.solve(lambda);
                (w[..*d].iter().map(|v| -v).collect(), obj)
            }
        }
    }
}

/// Fits loss regression on `rows` for one lambda: Env case one ridge regressor per element
/// `l_ij ~ b_j + w_j . std(phi_i)`, Pair case one shared `l_ij ~ b + w . std(phi_ij)`; the
/// intercepts are not penalised; objective `sum (l_ij - prediction)^2 + lambda/2 ||w||^2`.
/// The returned scorer scores `-(predicted loss)` (centred over elements, same argmax).
pub fn fit_regression(
    phi: &Phi,
    std: &Standardizer,
    losses: &[f64],
    rows: &[usize],
    l: usize,
    lambda: f64,
) -> Result<(Scorer, f64)> {
    phi.validate(l)?;
    let n = check_costs(losses, l)?;
    check_rows("regression rows", rows, n)?;
    check_lambda(lambda)?;
    let reg = Regression::build(phi, std, losses, l, rows);
    let (w, obj) = reg.solve(lambda);
    Ok((Scorer::new(phi.kind(), l, std.clone(), w)?, obj))
}

/// Loss regression (Dey et al.; paper 5.9) as one greedy level, with the same inputs and
/// output as [`crate::learn::train_level`]: the regressors are fitted on the training
/// environments not yet solved by the earlier levels (all of them at level 1) to their
/// marginal losses, the prediction is the element of lowest predicted loss, and lambda is
/// chosen on the validation list loss (ties: larger lambda). `objective` is the ridge
/// objective; `iterations` is 0 (direct solve) and `converged` true.
#[allow(clippy::too_many_arguments)]
pub fn train_level_regression(
    phi: &Phi,
    costs: &[f64],
    l: usize,
    train_rows: &[usize],
    val_rows: &[usize],
    previous: &[Vec<u32>],
    lambdas: &[f64],
) -> Result<LevelFit> {
    let n = check_level_inputs(phi, costs, l, train_rows, val_rows, previous, lambdas)?;
    let m = best_so_far(costs, l, previous)?;
    let losses = marginal_losses(costs, l, &m)?;
    let std = Standardizer::fit(phi, train_rows)?;
    let unsolved: Vec<usize> = train_rows
        .iter()
        .copied()
        .filter(|&i| {
            let tol = solved_tol(&costs[i * l..(i + 1) * l]);
            losses[i * l..(i + 1) * l].iter().any(|&v| v > tol)
        })
        .collect();
    let reg = if unsolved.is_empty() {
        None
    } else {
        Some(Regression::build(phi, &std, &losses, l, &unsolved))
    };
    let fits: Vec<Result<(Scorer, LambdaResult)>> = lambdas
        .par_iter()
        .map(|&lambda| {
            let (w, objective) = match &reg {
                Some(reg) => reg.solve(lambda),
                None => {
                    let len = match phi.kind() {
                        FeatureKind::Env => l * (phi.d() + 1),
                        FeatureKind::Pair => phi.d(),
                    };
                    (vec![0.0; len], 0.0)
                }
            };
            let scorer = Scorer::new(phi.kind(), l, std.clone(), w)?;
            let pred = scorer.predict(phi, val_rows)?;
            Ok((
                scorer,
                LambdaResult {
                    marginals: super::levels::Marginals::InSample,
                    bias: 1.0,
                    lambda,
                    validation_loss: list_loss_with(costs, l, &m, &pred, val_rows),
                    objective,
                    iterations: 0,
                    converged: true,
                },
            ))
        })
        .collect();
    let mut scorers = Vec::new();
    let mut per = Vec::new();
    for f in fits {
        let (s, r) = f?;
        scorers.push(s);
        per.push(r);
    }
    let k = choose(&per);
    let scorer = scorers.swap_remove(k);
    let all: Vec<usize> = (0..n).collect();
    let predictions = argmax_predict(&scorer.scores(phi, &all)?, l);
    Ok(LevelFit {
        lambda: per[k].lambda,
        objective: per[k].objective,
        iterations: 0,
        converged: true,
        scorer,
        per_lambda: per,
        oof_predictions: predictions.clone(),
        predictions,
        marginals: super::levels::Marginals::InSample,
        bias: 1.0,
    })
}
