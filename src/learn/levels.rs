//! One level of greedy list training (eq. 12-13): fit a scorer on the level's marginal
//! losses for each candidate lambda, keep the one whose list `<levels 1..k-1, this level>` has
//! the lowest mean validation loss (eq. 9), and predict for every environment.
//!
//! A level is one call so that each level can be its own cached stage; everything a later
//! level needs from this one is its predictions. The basis of the training features is built
//! once per level and shared by all lambdas, which are fitted in parallel.

use rayon::prelude::*;

use super::data::{
    argmax_predict, best_so_far, check_costs, check_predictions, check_rows, marginal_losses,
    FeatureKind, Phi, Standardizer,
};
use super::design::{centre, Design, EnvDesign, PairDesign, Reduced};
use super::scorer::Scorer;
use super::solvers::{solve, SolverOpts, Surrogate};
use super::{LearnError, Result};

/// A fitted scorer and how the solver ended.
#[derive(Clone, Debug)]
pub struct Fit {
    pub scorer: Scorer,
    /// `J = sum_ij l_ij psi(s_ij) + lambda/2 ||beta||^2` at the returned weights, with the
    /// features standardised by `scorer.standardizer` (eq. 15 / 16).
    pub objective: f64,
    /// Products with the design (Fast: CG steps, inner steps of Newton-CG, ADMM steps) or
    /// subgradient steps.
    pub iterations: usize,
    /// Whether the solver's stopping test was met (always false for the subgradient method
    /// unless it hit a zero subgradient).
    pub converged: bool,
}

/// The outcome of one candidate lambda at a level.
#[derive(Clone, Debug, PartialEq)]
pub struct LambdaResult {
    pub lambda: f64,
    /// Mean over validation rows of the loss of the list `<levels 1..k-1, this level>`.
    pub validation_loss: f64,
    pub objective: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// One trained level.
#[derive(Clone, Debug)]
pub struct LevelFit {
    /// The chosen lambda.
    pub lambda: f64,
    pub scorer: Scorer,
    pub objective: f64,
    pub iterations: usize,
    pub converged: bool,
    /// Every candidate, in the order given.
    pub per_lambda: Vec<LambdaResult>,
    /// This level's predicted element for every environment (all n rows).
    pub predictions: Vec<u32>,
}

/// The reduced problem of either feature case.
pub(crate) enum AnyReduced {
    Env(Reduced<EnvDesign>),
    Pair(Reduced<PairDesign>),
}

impl AnyReduced {
    pub(crate) fn build(
        phi: &Phi,
        std: &Standardizer,
        losses: &[f64],
        l: usize,
        rows: &[usize],
    ) -> Self {
        match phi.kind() {
            FeatureKind::Env => AnyReduced::Env(Reduced::env(phi, std, losses, l, rows)),
            FeatureKind::Pair => AnyReduced::Pair(Reduced::pair(phi, std, losses, l, rows)),
        }
    }

    /// Solves and returns full-space weights (Env weights centred exactly).
    fn solve(
        &self,
        sur: Surrogate,
        lambda: f64,
        opts: &SolverOpts,
    ) -> (Vec<f64>, f64, usize, bool) {
        let sol = match self {
            AnyReduced::Env(r) => solve(&r.design, sur, lambda, opts),
            AnyReduced::Pair(r) => solve(&r.design, sur, lambda, opts),
        };
        (
            self.full_weights(&sol.w),
            sol.objective,
            sol.iterations,
            sol.converged,
        )
    }

    /// Maps reduced weights back to the full feature space (Env weights centred exactly).
    pub(crate) fn full_weights(&self, w: &[f64]) -> Vec<f64> {
        match self {
            AnyReduced::Env(r) => {
                let mut full = r.full_weights(w);
                centre(&mut full, r.design.l(), r.full_dim);
                full
            }
            AnyReduced::Pair(r) => r.full_weights(w),
        }
    }
}

pub(crate) fn check_lambda(lambda: f64) -> Result<()> {
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(LearnError::Parameter {
            name: "lambda",
            value: lambda.to_string(),
            why: "must be finite and positive",
        });
    }
    Ok(())
}

/// Checks features, losses and rows against each other; returns n.
fn check_inputs(phi: &Phi, values: &[f64], l: usize, rows: &[usize]) -> Result<usize> {
    phi.validate(l)?;
    let n = check_costs(values, l)?;
    if n != phi.n() {
        return Err(LearnError::Shape {
            what: "losses/costs rows vs phi",
            expected: phi.n() * l,
            got: values.len(),
        });
    }
    check_rows("training rows", rows, n)?;
    if rows.is_empty() {
        return Err(LearnError::Empty("training rows"));
    }
    Ok(n)
}

/// Fits one scorer on `losses` (`n x l`, e.g. from [`marginal_losses`]) over the training
/// `rows`, standardising with statistics of those rows.
pub fn fit(
    phi: &Phi,
    losses: &[f64],
    rows: &[usize],
    l: usize,
    surrogate: Surrogate,
    lambda: f64,
    opts: &SolverOpts,
) -> Result<Fit> {
    check_inputs(phi, losses, l, rows)?;
    let std = Standardizer::fit(phi, rows)?;
    fit_standardized(phi, &std, losses, rows, l, surrogate, lambda, opts)
}

/// [`fit`] with a given standardisation.
#[allow(clippy::too_many_arguments)]
pub fn fit_standardized(
    phi: &Phi,
    std: &Standardizer,
    losses: &[f64],
    rows: &[usize],
    l: usize,
    surrogate: Surrogate,
    lambda: f64,
    opts: &SolverOpts,
) -> Result<Fit> {
    check_inputs(phi, losses, l, rows)?;
    check_lambda(lambda)?;
    std.validate()?;
    if std.dim() != phi.d() {
        return Err(LearnError::Shape {
            what: "Standardizer dimension",
            expected: phi.d(),
            got: std.dim(),
        });
    }
    if let Some(k) = losses.iter().position(|&v| v < 0.0) {
        return Err(LearnError::Parameter {
            name: "losses",
            value: format!("{} at {k}", losses[k]),
            why: "losses must be non-negative",
        });
    }
    let red = AnyReduced::build(phi, std, losses, l, rows);
    let (w, objective, iterations, converged) = red.solve(surrogate, lambda, opts);
    Ok(Fit {
        scorer: Scorer::new(phi.kind(), l, std.clone(), w)?,
        objective,
        iterations,
        converged,
    })
}

/// Mean over `rows` of the list loss `min(m_i, c_i,pred_i) - min_j c_ij`.
pub(crate) fn list_loss_with(
    costs: &[f64],
    l: usize,
    m: &[f64],
    pred: &[u32],
    rows: &[usize],
) -> f64 {
    let total: f64 = rows
        .iter()
        .zip(pred)
        .map(|(&i, &e)| {
            let row = &costs[i * l..(i + 1) * l];
            let best = row.iter().copied().fold(f64::INFINITY, f64::min);
            row[e as usize].min(m[i]) - best
        })
        .sum();
    total / rows.len() as f64
}

/// Picks the lambda with the lowest validation loss; ties (within 1e-12) go to the larger
/// lambda (the simpler model).
pub(crate) fn choose(per: &[LambdaResult]) -> usize {
    let mut best = 0;
    for (k, r) in per.iter().enumerate().skip(1) {
        let b = &per[best];
        let tie = (r.validation_loss - b.validation_loss).abs() <= 1e-12;
        if r.validation_loss < b.validation_loss - 1e-12 || (tie && r.lambda > b.lambda) {
            best = k;
        }
    }
    best
}

pub(crate) fn check_level_inputs(
    phi: &Phi,
    costs: &[f64],
    l: usize,
    train_rows: &[usize],
    val_rows: &[usize],
    previous: &[Vec<u32>],
    lambdas: &[f64],
) -> Result<usize> {
    let n = check_inputs(phi, costs, l, train_rows)?;
    check_rows("validation rows", val_rows, n)?;
    if val_rows.is_empty() {
        return Err(LearnError::Empty("validation rows"));
    }
    if lambdas.is_empty() {
        return Err(LearnError::Empty("lambdas"));
    }
    for &lam in lambdas {
        check_lambda(lam)?;
    }
    for p in previous {
        check_predictions("previous predictions", p, n, l)?;
    }
    Ok(n)
}

/// Trains level k = `previous.len() + 1` of the list.
///
/// `costs` is `n x l` for all environments; `previous[m]` are the predictions of level m+1
/// for all n environments. The level's losses are the marginal losses
/// `l^k_ij = min(c_ij, m_i) - min_j c_ij`; features are standardised on `train_rows`; each
/// lambda is fitted on `train_rows` and scored on `val_rows` by the mean loss of the list
/// `<previous levels, this level>`; the best lambda wins (ties: larger lambda).
#[allow(clippy::too_many_arguments)]
pub fn train_level(
    phi: &Phi,
    costs: &[f64],
    l: usize,
    train_rows: &[usize],
    val_rows: &[usize],
    previous: &[Vec<u32>],
    surrogate: Surrogate,
    lambdas: &[f64],
    opts: &SolverOpts,
) -> Result<LevelFit> {
    let n = check_level_inputs(phi, costs, l, train_rows, val_rows, previous, lambdas)?;
    let m = best_so_far(costs, l, previous)?;
    let losses = marginal_losses(costs, l, &m)?;
    let std = Standardizer::fit(phi, train_rows)?;
    let red = AnyReduced::build(phi, &std, &losses, l, train_rows);
    let fits: Vec<Result<(Scorer, LambdaResult)>> = lambdas
        .par_iter()
        .map(|&lambda| {
            let (w, objective, iterations, converged) = red.solve(surrogate, lambda, opts);
            let scorer = Scorer::new(phi.kind(), l, std.clone(), w)?;
            let pred = scorer.predict(phi, val_rows)?;
            let validation_loss = list_loss_with(costs, l, &m, &pred, val_rows);
            Ok((
                scorer,
                LambdaResult {
                    lambda,
                    validation_loss,
                    objective,
                    iterations,
                    converged,
                },
            ))
        })
        .collect();
    let mut scorers = Vec::with_capacity(fits.len());
    let mut per = Vec::with_capacity(fits.len());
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
        iterations: per[k].iterations,
        converged: per[k].converged,
        scorer,
        per_lambda: per,
        predictions,
    })
}
