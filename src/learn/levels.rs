//! One level of greedy list training (eq. 12-13): fit a scorer on the level's marginal
//! losses for each candidate lambda, keep the one whose list `<levels 1..k-1, this level>` has
//! the lowest mean validation loss (eq. 9), and predict for every environment.
//!
//! A level is one call so that each level can be its own cached stage; everything a later
//! level needs from this one is its predictions. The basis of the training features is built
//! once per level and shared by all lambdas, which are fitted in parallel (or, for the fast
//! hinge solver on phi(x) with a singular Gram matrix, one after the other as a path, see
//! [`train_level_cv`]).
//!
//! Out-of-fold marginal losses ([`Marginals::OutOfFold`], cross-fitting): with many features
//! and few environments, level 1 nearly fits the training set, so in-sample predictions solve
//! almost every training environment and level 2 sees almost no unsolved ones, although on
//! held-out data many remain (paper 4.1). With `folds = F`, the training environments are
//! split into F folds (by their position in the training rows, modulo F), and each level also
//! fits F *fold scorers*, each without one fold, at the chosen lambda, and predicts that fold:
//! every training environment gets an out-of-fold prediction, made by a scorer that never saw
//! it. A later level's out-of-fold marginals use those predictions for the training rows; its
//! validation loss, like every stored scorer, still uses the full-data scorers. Which
//! marginals a level trains on is chosen on validation, like lambda.

use rayon::prelude::*;

use super::data::{
    argmax_predict, best_so_far, check_costs, check_predictions, check_rows, marginal_losses,
    FeatureKind, Phi, Standardizer,
};
use super::design::{centre, scale_bias, Design, EnvDesign, PairDesign, Reduced};
use super::scorer::Scorer;
use super::solvers::{
    solve_from_path, Central, LambdaPath, Solution, SolverKind, SolverOpts, Surrogate,
};
use super::{LearnError, Result};
use crate::progress::{NoProgress, Progress};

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

crate::named_enum! {
    /// Which earlier-level predictions a level's training marginal losses use.
    pub enum Marginals: "marginals" {
        /// The full-data scorers' predictions (the paper's procedure).
        InSample = "in_sample",
        /// The fold scorers' predictions: for each training environment, levels 1..k-1
        /// as fitted without its fold (see the module docs).
        OutOfFold = "out_of_fold",
    }
}

/// The outcome of one candidate (marginals, lambda) at a level.
#[derive(Clone, Debug, PartialEq)]
pub struct LambdaResult {
    pub marginals: Marginals,
    /// The bias feature's value (phi(x) only; 1 for phi(x, xi)).
    pub bias: f64,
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
    /// The marginals the chosen scorer was trained on.
    pub marginals: Marginals,
    /// The bias feature's value the chosen scorer was trained with (its stored bias weight
    /// already includes it, so scoring always uses the constant 1).
    pub bias: f64,
    /// For the training rows, the out-of-fold prediction (from the fold scorer that did not
    /// see the row); for every other row, `predictions`. Equal to `predictions` when no
    /// folds were fitted.
    pub oof_predictions: Vec<u32>,
}

/// A fit of a lambda path and the central point the path held after it (its own, or an
/// earlier lambda's).
type PathFit = (Solution, Option<Central>);

/// Feasible hinge duals of a fit, keyed by environment: `a[p * l + j]` for the
/// environment `rows[p]` and element j; and the central point its lambda path held after
/// it, indexed the same way (a fold fit's interior-point start, `train_level_cv`).
pub(crate) struct PairDuals {
    rows: Vec<usize>,
    a: Vec<f64>,
    central: Option<Central>,
}

impl PairDuals {
    /// The duals `a` (`Solution::dual`) of a fit whose design rows are the environments
    /// `rows` ([`AnyReduced::rows`]); None when the solver left none.
    pub(crate) fn new(rows: &[usize], a: Vec<f64>) -> Option<PairDuals> {
        (!a.is_empty()).then(|| PairDuals {
            rows: rows.to_vec(),
            a,
            central: None,
        })
    }

    /// These duals with the central point of the same fit (same design rows).
    pub(crate) fn with_central(self, central: Option<Central>) -> PairDuals {
        PairDuals { central, ..self }
    }

    /// For each of the environments `rows`, its row among these duals' (None where they
    /// do not have it).
    fn positions(&self, rows: &[usize]) -> Vec<Option<usize>> {
        let at: std::collections::HashMap<usize, usize> =
            self.rows.iter().enumerate().map(|(p, &i)| (i, p)).collect();
        rows.iter().map(|i| at.get(i).copied()).collect()
    }

    /// The duals of the environments `rows` (in that order; `l` per row), for a fit on
    /// them with the same losses: a feasible start, 0 for an environment these duals do
    /// not have. None when the element count differs.
    pub(crate) fn on(&self, rows: &[usize], l: usize) -> Option<Vec<f64>> {
        if self.rows.is_empty() || self.a.len() != self.rows.len() * l {
            return None;
        }
        let mut out = vec![0.0; rows.len() * l];
        for (q, p) in self.positions(rows).into_iter().enumerate() {
            if let Some(p) = p {
                out[q * l..(q + 1) * l].copy_from_slice(&self.a[p * l..(p + 1) * l]);
            }
        }
        Some(out)
    }

    /// The central point's pairs of the environments `rows` (`l` per row), for a fit on
    /// them with the same losses: None without a point, or when an environment of `rows`
    /// is not among these.
    pub(crate) fn central_on(&self, rows: &[usize], l: usize) -> Option<Central> {
        let c = self.central.as_ref()?;
        let at: Option<Vec<usize>> = self.positions(rows).into_iter().collect();
        Some(c.rows(&at?, l))
    }
}

/// The reduced problem of either feature case (a few per level, built once each: the
/// Env variant's size, its packed coordinates' handles, does not matter).
#[allow(clippy::large_enum_variant)]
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
        Self::build_biased(phi, std, losses, l, rows, 1.0)
    }

    /// [`AnyReduced::build`] with the Env bias feature at `bias` (ignored for Pair).
    pub(crate) fn build_biased(
        phi: &Phi,
        std: &Standardizer,
        losses: &[f64],
        l: usize,
        rows: &[usize],
        bias: f64,
    ) -> Self {
        match phi.kind() {
            FeatureKind::Env => {
                AnyReduced::Env(Reduced::env_biased(phi, std, losses, l, rows, bias))
            }
            FeatureKind::Pair => AnyReduced::Pair(Reduced::pair(phi, std, losses, l, rows)),
        }
    }

    /// [`AnyReduced::solve`] for a design built with bias feature `bias` (the weights
    /// returned score with the constant 1, as [`Scorer`] does), as one fit of `path`
    /// ([`solve_from_path`]: the grid's lambdas, fitted largest first, or a fold fit
    /// from its full fit's central point).
    fn solve_unbiased(
        &self,
        sur: Surrogate,
        (lambda, bias): (f64, f64),
        opts: &SolverOpts,
        start: Option<&PairDuals>,
        path: &mut LambdaPath,
    ) -> Solution {
        let mut sol = self.solve_in(sur, lambda, opts, start, Some(path));
        if let AnyReduced::Env(r) = self {
            if bias != 1.0 {
                scale_bias(&mut sol.w, r.full_dim, bias);
            }
        }
        sol
    }

    /// Solves (warm-started from `start`'s duals of the same pairs, where the solver uses
    /// them); the solution's weights are full-space (Env weights centred exactly), its
    /// duals those of the design's rows ([`AnyReduced::rows`]).
    pub(crate) fn solve(
        &self,
        sur: Surrogate,
        lambda: f64,
        opts: &SolverOpts,
        start: Option<&PairDuals>,
    ) -> Solution {
        self.solve_in(sur, lambda, opts, start, None)
    }

    /// [`AnyReduced::solve`] as one fit of `path`, when given.
    fn solve_in(
        &self,
        sur: Surrogate,
        lambda: f64,
        opts: &SolverOpts,
        start: Option<&PairDuals>,
        path: Option<&mut LambdaPath>,
    ) -> Solution {
        let mut sol = match self {
            AnyReduced::Env(r) => {
                let a = start.and_then(|p| p.on(&r.rows, r.design.l()));
                solve_from_path(&r.design, sur, lambda, opts, a.as_deref(), path)
            }
            // The solvers take no start duals on phi(x, xi).
            AnyReduced::Pair(r) => solve_from_path(&r.design, sur, lambda, opts, None, path),
        };
        sol.w = self.full_weights(&sol.w);
        sol
    }

    /// Whether a level fits its lambdas on this design as a path (see `train_level_cv`):
    /// the fast hinge solver on phi(x) with a singular Gram matrix (the active rows
    /// outnumber the feature space's rank), where block ascent does not go first and the
    /// fits end in the interior-point method.
    fn fits_as_path(&self, sur: Surrogate, opts: &SolverOpts) -> bool {
        sur == Surrogate::Hinge
            && opts.kind == SolverKind::Fast
            && matches!(self, AnyReduced::Env(r) if r.design.inverse_gram().is_none())
    }

    /// The environment of each design row.
    pub(crate) fn rows(&self) -> &[usize] {
        match self {
            AnyReduced::Env(r) => &r.rows,
            AnyReduced::Pair(r) => &r.rows,
        }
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
    if !LAMBDA_RANGE.contains(&lambda) {
        return Err(LearnError::Parameter {
            name: "lambda",
            value: lambda.to_string(),
            why: "must be from 1e-100 to 1e100 (the solvers' products over- or underflow \
                  beyond)",
        });
    }
    Ok(())
}

/// The L2 weights the learner accepts (`train.lambdas` is held to them too): at 1e300 a
/// fit stored an infinite objective.
pub const LAMBDA_RANGE: std::ops::RangeInclusive<f64> = 1e-100..=1e100;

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
    let sol = red.solve(surrogate, lambda, opts, None);
    Ok(Fit {
        scorer: Scorer::new(phi.kind(), l, std.clone(), sol.w)?,
        objective: sol.objective,
        iterations: sol.iterations,
        converged: sol.converged,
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

/// Trains level k = `previous.len() + 1` of the list on in-sample marginals (the paper's
/// procedure): [`train_level_cv`] with one candidate, [`Marginals::InSample`], and no folds.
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
    let cv = CrossFit {
        marginals: &[Marginals::InSample],
        bias: &[1.0],
        folds: 0,
        previous_oof: previous,
        progress: &NoProgress,
    };
    train_level_cv(
        phi, costs, l, train_rows, val_rows, previous, &cv, surrogate, lambdas, opts,
    )
}

/// How a level cross-fits (see the module docs).
#[derive(Clone, Copy)]
pub struct CrossFit<'a> {
    /// The candidate marginals, chosen between on validation.
    pub marginals: &'a [Marginals],
    /// The candidate values of the bias feature (phi(x) only; see
    /// `Reduced::env_biased`), chosen between on validation.
    pub bias: &'a [f64],
    /// Folds for the out-of-fold predictions this level makes for later levels (0: none;
    /// otherwise at least 2 and at most the number of training rows).
    pub folds: usize,
    /// Levels 1..k-1's out-of-fold predictions (`LevelFit::oof_predictions`), used for the
    /// training rows by [`Marginals::OutOfFold`].
    pub previous_oof: &'a [Vec<u32>],
    /// Counts the level's fits as they end, one each ([`CrossFit::fits`] in all): a level
    /// at case C's size runs for a minute, its fits from a tenth of a second to several.
    pub progress: &'a dyn Progress,
}

impl std::fmt::Debug for CrossFit<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CrossFit")
            .field("marginals", &self.marginals)
            .field("bias", &self.bias)
            .field("folds", &self.folds)
            .field("previous_oof_levels", &self.previous_oof.len())
            .finish_non_exhaustive()
    }
}

impl CrossFit<'_> {
    /// The candidate marginals of level `previous + 1`: level 1 has no earlier levels, so
    /// both marginals are the losses themselves and it fits in-sample only.
    fn modes(&self, previous: usize) -> Vec<Marginals> {
        if previous == 0 {
            vec![Marginals::InSample]
        } else {
            self.marginals.to_vec()
        }
    }

    /// The candidate bias values on features of `kind` (phi(x, xi) has no bias feature:
    /// one candidate).
    fn biases(&self, kind: FeatureKind) -> Vec<f64> {
        match kind {
            FeatureKind::Env => self.bias.to_vec(),
            FeatureKind::Pair => vec![1.0],
        }
    }

    /// The fits [`train_level_cv`] makes at level `previous + 1` on features of `kind`
    /// with `lambdas` candidate lambdas, each counted once on [`CrossFit::progress`]:
    /// every candidate (marginals, bias) at every lambda, and the fold fits.
    pub fn fits(&self, kind: FeatureKind, previous: usize, lambdas: usize) -> u64 {
        let candidates = self.modes(previous).len() * self.biases(kind).len();
        let folds = if self.folds >= 2 { self.folds } else { 0 };
        (candidates * lambdas + folds) as u64
    }
}

/// The fold of each training row: its position in `train_rows` modulo `folds`.
pub fn fold_of(train_rows: &[usize], folds: usize) -> Vec<usize> {
    (0..train_rows.len()).map(|p| p % folds.max(1)).collect()
}

/// Trains level k = `previous.len() + 1` of the list.
///
/// `costs` is `n x l` for all environments; `previous[m]` are the predictions of level m+1
/// for all n environments. The level's losses are the marginal losses
/// `l^k_ij = min(c_ij, m_i) - min_j c_ij`, with `m_i` from `previous` (in-sample) or, for the
/// training rows, from `cv.previous_oof` (out-of-fold); features are standardised on
/// `train_rows`; each (marginals, lambda) is fitted on `train_rows` and scored on `val_rows`
/// by the mean loss of the list `<previous levels, this level>` (always with the full-data
/// `previous`); the best wins (ties: in-sample first, then the larger lambda). With
/// `cv.folds >= 2`, F fold scorers at the chosen candidate give the out-of-fold predictions.
#[allow(clippy::too_many_arguments)]
pub fn train_level_cv(
    phi: &Phi,
    costs: &[f64],
    l: usize,
    train_rows: &[usize],
    val_rows: &[usize],
    previous: &[Vec<u32>],
    cv: &CrossFit,
    surrogate: Surrogate,
    lambdas: &[f64],
    opts: &SolverOpts,
) -> Result<LevelFit> {
    let n = check_level_inputs(phi, costs, l, train_rows, val_rows, previous, lambdas)?;
    if cv.marginals.is_empty() {
        return Err(LearnError::Empty("marginals"));
    }
    if cv.bias.is_empty() {
        return Err(LearnError::Empty("bias"));
    }
    if let Some(b) = cv.bias.iter().find(|b| !(b.is_finite() && **b > 0.0)) {
        return Err(LearnError::Parameter {
            name: "bias",
            value: b.to_string(),
            why: "must be a positive number",
        });
    }
    let biases = cv.biases(phi.kind());
    if cv.folds == 1 || cv.folds > train_rows.len() {
        return Err(LearnError::Parameter {
            name: "folds",
            value: cv.folds.to_string(),
            why: "must be 0 (none) or between 2 and the number of training rows",
        });
    }
    if cv.marginals.contains(&Marginals::OutOfFold) && cv.previous_oof.len() != previous.len() {
        return Err(LearnError::Shape {
            what: "out-of-fold predictions of the earlier levels",
            expected: previous.len(),
            got: cv.previous_oof.len(),
        });
    }
    for p in cv.previous_oof {
        check_predictions("out-of-fold predictions", p, n, l)?;
    }
    let m_full = best_so_far(costs, l, previous)?;
    let modes = cv.modes(previous.len());
    let std = Standardizer::fit(phi, train_rows)?;
    let mut losses_of = Vec::with_capacity(modes.len());
    for &mode in &modes {
        let m = match mode {
            Marginals::InSample => m_full.clone(),
            Marginals::OutOfFold => {
                // Out-of-fold for the training rows; the rest do not enter the fit.
                let mut m = m_full.clone();
                let m_oof = best_so_far(costs, l, cv.previous_oof)?;
                for &i in train_rows {
                    m[i] = m_oof[i];
                }
                m
            }
        };
        losses_of.push(marginal_losses(costs, l, &m)?);
    }
    let mut scorers = Vec::new();
    let mut per = Vec::new();
    let candidates: Vec<(Marginals, &Vec<f64>, f64)> = modes
        .iter()
        .zip(&losses_of)
        .flat_map(|(&mode, losses)| biases.iter().map(move |&b| (mode, losses, b)))
        .collect();
    // Every (candidate, lambda) fit, or candidate's path of fits (below), in one parallel
    // pool, so that the slow fits (small lambda) of one candidate overlap the others'
    // instead of waiting at a barrier per candidate; results keep the candidate-major,
    // lambda-minor order `choose` expects.
    let reds: Vec<AnyReduced> = candidates
        .par_iter()
        .map(|&(_, losses, bias)| AnyReduced::build_biased(phi, &std, losses, l, train_rows, bias))
        .collect();
    // For the fast hinge solver on a phi(x) design with a singular Gram matrix (where the
    // fits end in the interior-point method, as on case C's level 1), a candidate's lambdas are fitted
    // one after the other, largest first, as a path (`solvers::LambdaPath`): each
    // interior-point method starts where the one before left the central path. Elsewhere
    // (block ascent or the Newton-CG chain certifies most fits and few start an interior
    // point cold: cases A, B and D, where the lambdas in turn ran longer on B and D in
    // one unalternated run each) every lambda is its own job. All jobs in one pool,
    // each fit parallel inside too.
    let mut order: Vec<usize> = (0..lambdas.len()).collect();
    order.sort_by(|&x, &y| lambdas[y].total_cmp(&lambdas[x]));
    let units: Vec<(usize, Option<usize>)> = (0..candidates.len())
        .flat_map(|c| {
            if reds[c].fits_as_path(surrogate, opts) {
                vec![(c, None)]
            } else {
                (0..lambdas.len()).map(|i| (c, Some(i))).collect()
            }
        })
        .collect();
    let paths: Vec<Vec<(usize, usize, PathFit)>> = units
        .into_par_iter()
        .map(|(c, one)| {
            let bias = candidates[c].2;
            let mut path = LambdaPath::default();
            match one {
                Some(i) => {
                    let fit = (lambdas[i], bias);
                    let sol = reds[c].solve_unbiased(surrogate, fit, opts, None, &mut path);
                    cv.progress.inc(1);
                    vec![(c, i, (sol, None))]
                }
                None => order
                    .iter()
                    .map(|&i| {
                        let fit = (lambdas[i], bias);
                        let sol = reds[c].solve_unbiased(surrogate, fit, opts, None, &mut path);
                        cv.progress.inc(1);
                        // Kept for the fold fits only.
                        let central = path.central().filter(|_| cv.folds >= 2).cloned();
                        (c, i, (sol, central))
                    })
                    .collect(),
            }
        })
        .collect();
    // Back in candidate-major, lambda-minor order.
    let mut jobs: Vec<(usize, usize, PathFit)> = paths.into_iter().flatten().collect();
    jobs.sort_by_key(|&(c, i, _)| (c, i));
    let fits: Vec<Result<(Scorer, LambdaResult, Option<PairDuals>)>> = jobs
        .into_par_iter()
        .map(|(c, i, (sol, central))| {
            let (mode, _, bias) = candidates[c];
            let lambda = lambdas[i];
            let (objective, iterations, converged) = (sol.objective, sol.iterations, sol.converged);
            // The duals start the fold fits; kept only when there are folds to fit.
            let duals = if cv.folds >= 2 {
                PairDuals::new(reds[c].rows(), sol.dual).map(|d| d.with_central(central))
            } else {
                None
            };
            let scorer = Scorer::new(phi.kind(), l, std.clone(), sol.w)?;
            let pred = scorer.predict(phi, val_rows)?;
            let validation_loss = list_loss_with(costs, l, &m_full, &pred, val_rows);
            Ok((
                scorer,
                LambdaResult {
                    marginals: mode,
                    bias,
                    lambda,
                    validation_loss,
                    objective,
                    iterations,
                    converged,
                },
                duals,
            ))
        })
        .collect();
    drop(reds);
    let mut duals = Vec::new();
    for f in fits {
        let (s, r, a) = f?;
        scorers.push(s);
        per.push(r);
        duals.push(a);
    }
    // `choose` prefers the earlier of equal candidates within a lambda and the larger lambda;
    // listing in-sample first (and the bias candidates in the order given) makes it the
    // tie-break between marginals and biases.
    let k = choose(&per);
    let chosen = per[k].clone();
    let scorer = scorers.swap_remove(k);
    let chosen_duals = duals.swap_remove(k);
    let all: Vec<usize> = (0..n).collect();
    let predictions = argmax_predict(&scorer.scores(phi, &all)?, l);
    let mut oof_predictions = predictions.clone();
    if cv.folds >= 2 {
        let losses = &losses_of[modes
            .iter()
            .position(|&m| m == chosen.marginals)
            .unwrap_or(0)];
        let fold = fold_of(train_rows, cv.folds);
        let fold_preds: Vec<Result<Vec<(usize, u32)>>> = (0..cv.folds)
            .into_par_iter()
            .map(|f| {
                let rows_in: Vec<usize> = train_rows
                    .iter()
                    .zip(&fold)
                    .filter(|(_, &g)| g != f)
                    .map(|(&i, _)| i)
                    .collect();
                let held: Vec<usize> = train_rows
                    .iter()
                    .zip(&fold)
                    .filter(|(_, &g)| g == f)
                    .map(|(&i, _)| i)
                    .collect();
                let std_f = Standardizer::fit(phi, &rows_in)?;
                let red = AnyReduced::build_biased(phi, &std_f, losses, l, &rows_in, chosen.bias);
                // From the chosen fit's duals of the same pairs: the fold's problem drops a
                // fifth of the environments, so its optimum is near theirs.
                // The interior-point method from the chosen fit's central point of the
                // same pairs where it left one, else from those duals.
                let start = chosen_duals.as_ref();
                let central = start.and_then(|d| d.central_on(red.rows(), l));
                let mut path = LambdaPath::from_central(central);
                let fit = (chosen.lambda, chosen.bias);
                let sol = red.solve_unbiased(surrogate, fit, opts, start, &mut path);
                cv.progress.inc(1);
                let s = Scorer::new(phi.kind(), l, std_f, sol.w)?;
                let pred = s.predict(phi, &held)?;
                Ok(held.into_iter().zip(pred).collect())
            })
            .collect();
        for f in fold_preds {
            for (i, e) in f? {
                oof_predictions[i] = e;
            }
        }
    }
    Ok(LevelFit {
        lambda: chosen.lambda,
        objective: chosen.objective,
        iterations: chosen.iterations,
        converged: chosen.converged,
        scorer,
        per_lambda: per,
        predictions,
        marginals: chosen.marginals,
        bias: chosen.bias,
        oof_predictions,
    })
}
