//! `train_level`: level k of the list (paper eq. 12-13), one stage instance per level.
//!
//! Level k reads the costs, features and split, and the `predictions` of levels
//! 1..k-1; it trains every learned method at this level with lambda chosen on the
//! validation split, and writes three tables:
//! - `data` (the weights): `method, surrogate, feature_case, element_id, lambda,
//!   objective, iterations, converged, beta list<f64>, mean list<f64>, scale list<f64>`.
//!   phi(x): one row per element, `beta` = the centred beta_j for the standardised
//!   features followed by the bias weight. phi(x, xi): one row (element_id 0) with
//!   the shared beta. `mean`/`scale` are the training-split standardisation.
//! - `predictions`: `env_id, method, surrogate, element_id, oof_element_id` for every
//!   environment; `oof_element_id` is the out-of-fold prediction a later level's
//!   out-of-fold marginals use (the fold scorer's for a training environment, else
//!   `element_id`). The last level (k = B) fits no folds, so there it is `element_id`.
//! - `lambdas`: `method, surrogate, lambda, validation_loss, objective, iterations,
//!   converged`, one row per candidate: the evidence for the choice.
//!
//! Methods: `conseqopt` per surrogate; `loss_regression` (Dey et al.) when
//! `train.loss_regression`; `appended` (eq. 25) per surrogate when
//! `train.appended` and the features are phi(x, xi).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::data::{predictions, Features, MethodKey, Problem};
use super::rows::{FeatureCase, LambdaRow, LevelPredictionRow, WeightRow};
use crate::learn::{self, CrossFit, Marginals, Method, Phi, SolverOpts, Split, Surrogate};
use crate::names::Named;
use crate::params::{ParamError, Params};
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};
use crate::table::Table;

crate::named_enum! {
    /// Which solver fits each level.
    pub enum SolverName: "solver" {
        /// Conjugate gradients then a direct solve (square) / Newton-CG, ADMM, then an
        /// interior-point method (hinge), to a certified tolerance.
        Fast = "fast",
        /// The paper's primal subgradient method.
        Subgradient = "subgradient",
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainParams {
    /// List budget B: the number of levels.
    pub budget: usize,
    pub surrogates: Vec<Surrogate>,
    /// Candidate regularisation weights; each level picks one on validation.
    pub lambdas: Vec<f64>,
    pub solver: SolverName,
    /// Iteration cap (products with the design for the fast solvers, or subgradient steps).
    pub max_iterations: usize,
    /// Also train the loss-regression baseline (Dey et al.).
    pub loss_regression: bool,
    /// Also train with appended features (eq. 25; phi(x, xi) only).
    pub appended: bool,
    /// phi(x, xi) only: add per-element weights on the environment's mean
    /// features and a per-element bias (the phi(x) model of eq. 16) to the shared
    /// weights of eq. 15; see `Features::with_element_weights`.
    pub element_weights: bool,
    /// Which earlier-level predictions the training marginal losses use: `in_sample`
    /// (the paper's), `out_of_fold` (cross-fitting, see `learn::Marginals`), or a list
    /// of both, chosen per level on validation like lambda. One value or a list.
    #[serde(deserialize_with = "one_or_many")]
    pub marginals: Vec<Marginals>,
    /// Folds of the out-of-fold predictions (at least 2, at most the training
    /// environments); each level fits this many extra scorers at its chosen lambda.
    pub folds: usize,
    /// phi(x) only: the value of the constant bias feature appended to the
    /// standardised features (LIBLINEAR's `-B`; 1 by default). With d standardised
    /// features a bias of 1 is one feature's worth and the regulariser all but
    /// removes per-element preferences; a larger value frees them. One value or a
    /// list, chosen per level on validation like lambda.
    #[serde(deserialize_with = "one_or_many_f64")]
    pub bias: Vec<f64>,
}

/// A number or a list of numbers (`bias: 40` or `bias: [1, 40]`).
fn one_or_many_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    use serde::de::Error;
    let one = |v: &Value| {
        v.as_f64()
            .ok_or_else(|| D::Error::custom(format!("expected a number, found {v}")))
    };
    match Value::deserialize(d)? {
        Value::Array(items) => items.iter().map(one).collect(),
        v => Ok(vec![one(&v)?]),
    }
}

/// A value or a list of values (`marginals: out_of_fold` or `[in_sample, out_of_fold]`).
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<Marginals>, D::Error> {
    use serde::de::Error;
    let one = |v: &Value| match v {
        Value::String(s) => Marginals::parse_or_explain(s).map_err(D::Error::custom),
        other => Err(D::Error::custom(format!(
            "expected in_sample or out_of_fold, found {other}"
        ))),
    };
    match Value::deserialize(d)? {
        Value::Array(items) => items.iter().map(one).collect(),
        v => Ok(vec![one(&v)?]),
    }
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            budget: 3,
            surrogates: vec![Surrogate::Hinge, Surrogate::Square],
            lambdas: vec![1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3],
            solver: SolverName::Fast,
            max_iterations: 30000,
            loss_regression: true,
            appended: true,
            element_weights: false,
            marginals: vec![Marginals::InSample, Marginals::OutOfFold],
            folds: 5,
            bias: vec![1.0],
        }
    }
}

/// Refuses a list that names one value twice (`key` names the list in the message).
fn twice<T: PartialEq + std::fmt::Debug + serde::Serialize>(
    key: &str,
    values: &[T],
) -> Result<(), ParamError> {
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            let shown = serde_json::to_value(v)
                .map(|j| match j {
                    serde_json::Value::String(s) => s,
                    serde_json::Value::Number(n) => n
                        .as_f64()
                        .map_or(n.to_string(), crate::params::short_number),
                    other => other.to_string(),
                })
                .unwrap_or_else(|_| format!("{v:?}"));
            return Err(ParamError::new(
                key,
                format!("lists {shown} twice; give each value once"),
            ));
        }
    }
    Ok(())
}

impl Params for TrainParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.budget == 0 || self.budget > MAX_BUDGET {
            return Err(ParamError::new(
                "budget",
                format!("must be in 1..={MAX_BUDGET}, got {}", self.budget),
            ));
        }
        if self.surrogates.is_empty() {
            return Err(ParamError::new(
                "surrogates",
                "must name at least one of hinge, square",
            ));
        }
        if self.lambdas.is_empty() {
            return Err(ParamError::new("lambdas", "must have at least one value"));
        }
        if let Some(bad) = self.lambdas.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(ParamError::new(
                "lambdas",
                format!(
                    "{} is not a positive number",
                    crate::params::short_number(*bad)
                ),
            ));
        }
        if let Some(bad) = self
            .lambdas
            .iter()
            .find(|l| !learn::LAMBDA_RANGE.contains(*l))
        {
            return Err(ParamError::new(
                "lambdas",
                format!(
                    "{} is outside 1e-100..=1e100: the solvers' products over- or underflow \
                     there (lambda = 1e300 stored an infinite objective)",
                    crate::params::short_number(*bad)
                ),
            ));
        }
        if self.max_iterations == 0 {
            return Err(ParamError::new("max_iterations", "must be at least 1"));
        }
        // A grid value twice is the same candidate fitted twice, and a second row in the
        // lambdas table (and another cache key for the same work).
        twice("lambdas", &self.lambdas)?;
        twice("bias", &self.bias)?;
        twice("surrogates", &self.surrogates)?;
        twice("marginals", &self.marginals)?;
        if self.marginals.is_empty() {
            return Err(ParamError::new(
                "marginals",
                "must name at least one of in_sample, out_of_fold",
            ));
        }
        if self.bias.is_empty() {
            return Err(ParamError::new("bias", "must have at least one value"));
        }
        if let Some(bad) = self.bias.iter().find(|b| !(b.is_finite() && **b > 0.0)) {
            return Err(ParamError::new(
                "bias",
                format!(
                    "{} is not a positive number",
                    crate::params::short_number(*bad)
                ),
            ));
        }
        if let Some(bad) = self.bias.iter().find(|b| **b > MAX_BIAS) {
            return Err(ParamError::new(
                "bias",
                format!(
                    "{} is more than {MAX_BIAS}: next to standardised features (of order 1) \
                     such a feature makes the fit degenerate",
                    crate::params::short_number(*bad)
                ),
            ));
        }
        if self.folds < 2 {
            return Err(ParamError::new(
                "folds",
                format!("must be at least 2, got {}", self.folds),
            ));
        }
        Ok(())
    }
}

impl TrainParams {
    /// Whether out-of-fold marginals are a candidate: only then are folds fitted, and
    /// only then does `folds` matter.
    pub fn out_of_fold(&self) -> bool {
        self.marginals.contains(&Marginals::OutOfFold)
    }

    fn solver_opts(&self) -> SolverOpts {
        match self.solver {
            SolverName::Fast => SolverOpts {
                max_iter: self.max_iterations,
                ..SolverOpts::default()
            },
            SolverName::Subgradient => SolverOpts::subgradient(self.max_iterations),
        }
    }
}

/// The largest `train.bias` value (the standardised features are of order 1; case C
/// tried 40).
const MAX_BIAS: f64 = 1e6;

/// The longest list lp trains: far beyond any library a case study uses, and a
/// bound that keeps the DAG of levels (level k reads levels 1..k-1) small.
pub const MAX_BUDGET: usize = 1000;

pub struct TrainLevel;

/// One learned method's result at a level.
struct Trained {
    method: Method,
    surrogate: Option<Surrogate>,
    fit: learn::LevelFit,
}

/// The most feature values the training design may hold (every environment's rows,
/// phi(x, xi) one per element, with `train.element_weights`' columns, and from level 2 on
/// three times as many for the appended method's features): about 400 MB a copy,
/// of which training keeps several (the fits of the lambdas and folds run in parallel).
/// Measured on a dataset of 10 environments, 2 elements and a feature index of a million,
/// one lambda, hinge only: 2,112 MiB peak for its 2e7 values, 5,168 MiB for 6e7 with
/// element weights. Case B's design, the largest of the shipped configs, holds 8.7e6
/// (519 environments x 30 elements x 557 columns).
pub const MAX_DESIGN_VALUES: usize = 50_000_000;

/// Refuses a design above [`MAX_DESIGN_VALUES`] before it is built, from the features'
/// shape (phi(x, xi) or not, `d`, values held): a tiny dataset with a feature index of a
/// million, times the library with element weights, made many GB.
fn design_size(
    (pair, d, held): (bool, usize, usize),
    l: usize,
    element_weights: bool,
    appended: bool,
) -> Result<(), StageError> {
    let (rows, width, how) = if pair {
        let envs = held / (d * l).max(1);
        if element_weights {
            let w = d.saturating_add(l.saturating_mul(d.saturating_add(1)));
            (envs.saturating_mul(l), w, " with train.element_weights")
        } else {
            (envs.saturating_mul(l), d, "")
        }
    } else {
        (held / d.max(1), d, "")
    };
    let (width, how, fix) = match (appended, how.is_empty()) {
        (false, true) => (width, how.to_string(), ""),
        (false, false) => (
            width,
            how.to_string(),
            ", or leave train.element_weights out",
        ),
        (true, _) => (
            width.saturating_mul(3),
            format!("{how}, 3 times as wide for the appended method (train.appended)"),
            ", or set train.appended: false",
        ),
    };
    let values = rows.saturating_mul(width);
    if values > MAX_DESIGN_VALUES {
        return Err(StageError(format!(
            "the training features would hold {values} values ({rows} rows of {width} \
             features{how}), more than lp's limit of {MAX_DESIGN_VALUES}: use fewer feature \
             dimensions{fix}"
        )));
    }
    Ok(())
}

impl StageImpl for TrainLevel {
    fn kind(&self) -> &'static str {
        "train_level"
    }
    fn repeat(&self) -> Option<&'static str> {
        Some("train.budget")
    }
    fn version(&self, _: &Resolved) -> u32 {
        // 2: preconditioned CG (square) and smoothed Newton-CG (hinge) solvers.
        // 3: hinge hands over to ADMM after 300 Newton-CG products; cancellation-free gap.
        // 4: out-of-fold marginals (train.marginals, train.folds); tables say which.
        // 5: every score one fixed-order dot (`learn::scorer`), so a prediction is a
        //    function of its environment alone (`lp predict` gives the stored elements).
        // 6: the bias feature's value (train.bias), chosen on validation; tables say which.
        // 7: certified at small lambda: interior-point hinge and direct square solves after
        //    the first-order methods, default cap 30000 products (was 2000).
        // 8: phi(x) hinge: dual block coordinate ascent before the interior-point method
        //    (same optima to the 1e-5 certificate, reached 5-10x sooner at small lambda).
        // 9: ADMM stops when stalled (its lowest relative gap not 1% lower over the second
        //    half of its products) and hands over at once; where it certifies it did not
        //    stall on any problem measured, so the optima are those of 8.
        // 10: phi(x) hinge with an invertible Gram matrix: an active-set method first and
        //    active-set jumps inside block ascent (same optima to the certificate, a
        //    different certified point, so predictions at near-ties may differ).
        // 11: Gondzio's centrality correctors in the interior-point hinge (11-25% fewer
        //    products on case C; same optima to the certificate, a different certified
        //    point).
        // 12: the per-element inverses' final product as a symmetric one over the upper
        //    triangle (rounding differs, so the certified point can differ).
        // 13: the factorisations behind the per-element inverses (Cholesky, triangular
        //    inverse, T T^T) on a packed, cache-blocked product kernel (`learn::gemm`);
        //    rounding differs, so the certified point can differ.
        // 14: every product of the learner on that kernel, the Env design's KKT solves in
        //    parallel over elements, and phi(x) block ascent stops after 100 passes when its
        //    gap's rate is hopeless (the interior-point method certifies sooner); rounding
        //    differs, and a fit can end in a different method, so the certified point can
        //    differ.
        // 15: the Env design's KKT solves read only the lower triangle of each per-element
        //    inverse (`symv_lower`: half the memory traffic; rounding differs).
        // 16: the Cholesky panels' substitution a column at a time over all rows (axpys;
        //    rounding differs, so the certified point can differ).
        // 17: Newton-CG gives up after 100 products when its gap has never fallen below
        //    the objective (where it would not certify: on C and D throughout, on some fits
        //    of A and B; ADMM, block ascent or the interior-point method certify instead,
        //    from a different start, so the certified point can differ).
        // 18: ADMM also stops when its gap's rate over the second half of its products
        //    would not reach the tolerance within its budget (block ascent or the
        //    interior-point method certify instead; the certified point can differ).
        // 19: block ascent reads and updates U once per batch of 16 environments (two
        //    register-tiled products) with the same scores as one by one; rounding
        //    differs, so the certified point can differ.
        // 20: Newton-CG gives up after 50 products instead of 100 when its gap has never
        //    fallen below the objective (the certified point can differ).
        // 21: block ascent's batches read `z_q . z_i` from the design's Gram matrix
        //    instead of recomputing them (rounding differs).
        // 22: phi(x) hinge fold fits (out-of-fold predictions) start from the chosen
        //    full-data fit's duals of the same pairs (the active-set method, then block
        //    ascent, from them; 40% fewer products on case D's level 1; the same optima to
        //    the certificate, a different certified point, so out-of-fold predictions at
        //    near-ties may differ).
        // 23: the interior-point method of such a warm-started fold fit starts from the
        //    best duals so far (block ascent's), moved just inside the box (the certified
        //    point can differ).
        // 24: a cold fit's interior-point method also starts from the earlier stages'
        //    duals when their relative gap is below one half (the certified point can
        //    differ).
        // 25: the interior-point method's cold start in the middle of the box with both
        //    slacks shifted by a tenth of the largest gradient (the certified point can
        //    differ).
        // 26: on an invertible Gram matrix, a cold fit that the active set leaves outside
        //    the interpolating regime goes to block ascent from its duals (up to 1,000
        //    products) before the Newton-CG chain (the certified point can differ).
        // 27: on an invertible Gram matrix a cold hinge fit starts with that block ascent,
        //    from zero, instead of the active set (the certified point can differ).
        // 28: the interior-point method refines a KKT solve only when its residual is
        //    above 1e-8 of the right-hand side (on C's level-1 fit at lambda = 0.1 it never
        //    was; the iterates' rounding differs, so the certified point can differ).
        // 29: the per-element inverses' triangular inverse and T T^T by column slices,
        //    each packed once (rounding differs, so the certified point can differ).
        // 30: a phi(x, xi) design that cancels in the centring has no direction (it was
        //    the centring's rounding residue); features beyond 1e154 standardised without
        //    overflow. Every other design is computed as in 29, bit for bit.
        // 31: loss regression's unsolved rows relative to each environment's cost span
        //    (`learn::solved_tol`).
        // 32: on phi(x) with a singular Gram matrix, a level's lambdas are fitted largest
        //    first, each hinge fit's interior-point method starting where the one before
        //    left the central path instead of cold, and the fold fits' from the chosen
        //    fit's point (`learn::solvers::Central`; the certified point can differ).
        // 33: a hinge fit whose path holds such a point goes from the active set straight
        //    to the interior-point method from it, without Newton-CG, ADMM and block
        //    ascent (on C the same optima, fewer products in the lambdas tables).
        33
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["costs", "features", "split"]
    }
    fn params(&self, resolved: &Resolved, level: Option<usize>) -> Value {
        // The budget decides how many levels exist, not what level k computes:
        // leaving it out lets B = 5 reuse levels 1-3 of B = 3.
        // The last level's out-of-fold predictions would feed no later level, so it
        // fits no folds; that makes its output depend on being last, which the key says
        // (only there, and only when out-of-fold marginals are in play: the other keys
        // stay as they were). Raising B then recomputes the old last level, with folds.
        let mut train = resolved.section("train");
        let level = level.unwrap_or(1);
        let params: Option<TrainParams> = serde_json::from_value(train.clone()).ok();
        let oof = params.as_ref().is_some_and(TrainParams::out_of_fold);
        let last = oof && params.is_some_and(|p| level >= p.budget);
        if let Some(m) = train.as_object_mut() {
            m.remove("budget");
            // Without out-of-fold marginals no level fits folds: their number changes nothing.
            if !oof {
                m.remove("folds");
            }
        }
        if last {
            json!({ "train": train, "level": level, "last": true })
        } else {
            json!({ "train": train, "level": level })
        }
    }
    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let params: TrainParams = serde_json::from_value(job.params["train"].clone())
            .map_err(|e| StageError(format!("train params: {e}")))?;
        let level = job.level.unwrap_or(1);
        let problem = Problem::from_tables(job.input("costs")?.data(), job.input("split")?.data())?;
        // A domain whose library size is known from its config was checked before any
        // stage ran (`Stages::check`); an imported dataset's is known from here on.
        // (The key's params leave the budget out, so that raising it reuses the levels.)
        let budget = job.resolved.section("train")["budget"]
            .as_u64()
            .unwrap_or(0);
        if budget > problem.l as u64 {
            return Err(StageError(format!(
                "train.budget is {budget}, longer than the library (L = {}, from the costs): a \
                 list never needs more levels than there are elements",
                problem.l
            )));
        }
        let mut features = Features::from_table(job.input("features")?.data(), &problem)?;
        // A setting for the other kind of features would change nothing but the cache key.
        if params.element_weights && !features.pair {
            return Err(StageError(
                "train.element_weights is for phi(x, xi) features (per-element weights on the \
                 environment's mean features); these are phi(x), which have one weight vector \
                 per element already: leave it out"
                    .into(),
            ));
        }
        if features.pair && params.bias != [1.0] {
            return Err(StageError(format!(
                "train.bias is for phi(x) features (each element's bias feature); these are \
                 phi(x, xi), centred over the library, where a constant feature cancels: \
                 leave it out (it is {})",
                params
                    .bias
                    .iter()
                    .map(|b| crate::params::short_number(*b))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        // From level 2 on, the appended method's features are 3 times as wide (eq. 25).
        let appended = params.appended && features.pair && level > 1;
        let shape = (features.pair, features.d, features.x.len());
        design_size(shape, problem.l, params.element_weights, appended)?;
        if params.element_weights {
            features = features.with_element_weights(problem.l);
        }
        let phi = features.phi(&problem);
        let train_rows = problem.rows(Split::Train);
        let val_rows = problem.rows(Split::Validation);
        // Per method: the earlier levels' full-data predictions, and their out-of-fold ones.
        let mut previous: std::collections::HashMap<MethodKey, Vec<Vec<u32>>> = Default::default();
        let mut previous_oof: std::collections::HashMap<MethodKey, Vec<Vec<u32>>> =
            Default::default();
        for input in job.inputs_of("train_level") {
            let t = input.artifact.table("predictions").ok_or_else(|| {
                StageError(format!("{} has no predictions table", input.instance))
            })?;
            for (k, v) in predictions(t, &problem)? {
                previous.entry(k).or_default().push(v.full);
                previous_oof.entry(k).or_default().push(v.oof);
            }
        }
        let oof = |m: Method, s: Option<Surrogate>| -> Vec<Vec<u32>> {
            previous_oof.get(&(m, s)).cloned().unwrap_or_default()
        };
        // Checked before any stage ran when the config gives the training size; an
        // imported dataset's is known from here on.
        if params.out_of_fold() && params.folds > train_rows.len() {
            let fix = if train_rows.len() >= 2 {
                format!("set train.folds to at most {}, or", train_rows.len())
            } else {
                "out-of-fold marginals need 2 or more; set".to_string()
            };
            return Err(StageError(format!(
                "train.folds is {}, more than the {} training environments: {fix} \
                 train.marginals: [in_sample]",
                params.folds,
                train_rows.len()
            )));
        }
        let last = job.params.get("last").and_then(Value::as_bool) == Some(true);
        let folds = if params.out_of_fold() && !last {
            params.folds
        } else {
            0
        };
        let prev = |m: Method, s: Option<Surrogate>| -> Result<Vec<Vec<u32>>, StageError> {
            let v = previous.get(&(m, s)).cloned().unwrap_or_default();
            if v.len() != level - 1 {
                return Err(StageError(format!(
                    "level {level} of {m}/{} needs {} earlier levels, found {}",
                    s.map_or("none", |s| s.as_str()),
                    level - 1,
                    v.len()
                )));
            }
            Ok(v)
        };
        let opts = params.solver_opts();
        let l = problem.l;
        let mut trained = Vec::new();
        // Progress counts fits: each CONSEQOPT and appended level's (every candidate at every
        // lambda, and the fold fits), and one item for the loss-regression level.
        let template = CrossFit {
            marginals: &params.marginals,
            bias: &params.bias,
            folds,
            previous_oof: &[],
            progress: job.progress,
        };
        let lambdas = params.lambdas.len();
        let conseqopt = template.fits(phi.kind(), level - 1, lambdas);
        let appended_fits = if params.appended && features.pair {
            template.fits(learn::FeatureKind::Pair, level - 1, lambdas)
        } else {
            0
        };
        job.progress.set_total(
            params.surrogates.len() as u64 * (conseqopt + appended_fits)
                + params.loss_regression as u64,
        );
        // One CONSEQOPT level of `method` for surrogate `s` on `phi`, cross-fitted with the
        // earlier levels' out-of-fold predictions of the same method.
        let level_cv = |phi: &Phi, method: Method, s: Surrogate, before: &[Vec<u32>]| {
            let previous_oof = oof(method, Some(s));
            let cv = CrossFit {
                previous_oof: &previous_oof,
                ..template
            };
            let fit = learn::train_level_cv(
                phi,
                &problem.costs,
                l,
                &train_rows,
                &val_rows,
                before,
                &cv,
                s,
                &params.lambdas,
                &opts,
            )
            .map_err(err(method))?;
            Ok::<_, StageError>(fit)
        };
        // The surrogates' levels are independent: fitted side by side (each fits its
        // candidates and lambdas in parallel too), kept in the order given.
        let fits: Vec<Result<learn::LevelFit, StageError>> = params
            .surrogates
            .par_iter()
            .map(|&s| {
                level_cv(
                    &phi,
                    Method::Conseqopt,
                    s,
                    &prev(Method::Conseqopt, Some(s))?,
                )
            })
            .collect();
        for (&s, fit) in params.surrogates.iter().zip(fits) {
            trained.push(Trained {
                method: Method::Conseqopt,
                surrogate: Some(s),
                fit: fit?,
            });
        }
        if params.loss_regression {
            let fit = learn::train_level_regression(
                &phi,
                &problem.costs,
                l,
                &train_rows,
                &val_rows,
                &prev(Method::LossRegression, None)?,
                &params.lambdas,
            )
            .map_err(err(Method::LossRegression))?;
            trained.push(Trained {
                method: Method::LossRegression,
                surrogate: None,
                fit,
            });
            job.progress.inc(1);
        }
        if params.appended && features.pair {
            for &s in &params.surrogates {
                let before = prev(Method::Appended, Some(s))?;
                let (x, d) =
                    learn::append_features(&phi, &before).map_err(err(Method::Appended))?;
                let phi_k = Phi::Pair {
                    n: problem.n(),
                    l,
                    d,
                    x: &x,
                };
                let fit = level_cv(&phi_k, Method::Appended, s, &before)?;
                trained.push(Trained {
                    method: Method::Appended,
                    surrogate: Some(s),
                    fit,
                });
            }
        }
        Ok(Output {
            tables: vec![
                ("data".into(), weights_table(&trained, features.pair)?),
                ("predictions".into(), predictions_table(&trained, &problem)?),
                ("lambdas".into(), lambdas_table(&trained)?),
            ],
            files: Vec::new(),
        })
    }
}

fn err(method: Method) -> impl Fn(learn::LearnError) -> StageError {
    move |e| StageError(format!("{method}: {e}"))
}

fn weights_table(trained: &[Trained], pair: bool) -> Result<Table, StageError> {
    let mut rows = Vec::new();
    for t in trained {
        let sc = &t.fit.scorer;
        let n = if pair { 1 } else { sc.l };
        let w = sc.weights.len() / n;
        for j in 0..n {
            rows.push(WeightRow {
                method: t.method,
                surrogate: t.surrogate,
                marginals: t.fit.marginals,
                bias: t.fit.bias,
                feature_case: if pair {
                    FeatureCase::Pair
                } else {
                    FeatureCase::Env
                },
                element_id: j as u32,
                lambda: t.fit.lambda,
                objective: t.fit.objective,
                iterations: t.fit.iterations as i64,
                converged: t.fit.converged,
                beta: sc.weights[j * w..(j + 1) * w].to_vec(),
                mean: sc.standardizer.mean.clone(),
                scale: sc.standardizer.scale.clone(),
            });
        }
    }
    Ok(WeightRow::to_table(&rows)?)
}

fn predictions_table(trained: &[Trained], p: &Problem) -> Result<Table, StageError> {
    let rows: Vec<LevelPredictionRow> = trained
        .iter()
        .flat_map(|t| {
            t.fit
                .predictions
                .iter()
                .enumerate()
                .map(|(i, &e)| LevelPredictionRow {
                    env_id: p.env_ids[i],
                    method: t.method,
                    surrogate: t.surrogate,
                    element_id: e,
                    oof_element_id: t.fit.oof_predictions[i],
                })
        })
        .collect();
    Ok(LevelPredictionRow::to_table(&rows)?)
}

fn lambdas_table(trained: &[Trained]) -> Result<Table, StageError> {
    let rows: Vec<LambdaRow> = trained
        .iter()
        .flat_map(|t| {
            t.fit.per_lambda.iter().map(|r| LambdaRow {
                method: t.method,
                surrogate: t.surrogate,
                marginals: r.marginals,
                bias: r.bias,
                lambda: r.lambda,
                validation_loss: r.validation_loss,
                objective: r.objective,
                iterations: r.iterations as i64,
                converged: r.converged,
            })
        })
        .collect();
    Ok(LambdaRow::to_table(&rows)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_design_size_counts_element_weights_and_the_appended_features() {
        // 10 environments x 2 elements of 1e6 features: 2e7 values.
        let shape = (true, 1_000_000, 20_000_000);
        assert!(design_size(shape, 2, false, false).is_ok());
        // Element weights: 1e6 + 2 (1e6 + 1) columns.
        let e = design_size(shape, 2, true, false).unwrap_err().0;
        assert!(
            e.starts_with(
                "the training features would hold 60000040 values (20 rows of 3000002 features \
                 with train.element_weights)"
            ),
            "{e}"
        );
        // The appended method from level 2 on: 3 times as wide.
        let e = design_size(shape, 2, false, true).unwrap_err().0;
        assert!(
            e.contains("(20 rows of 3000000 features, 3 times as wide for the appended method")
                && e.ends_with("or set train.appended: false"),
            "{e}"
        );
        // phi(x): a row per environment.
        assert!(design_size((false, 1_000, 50_000_000), 100, false, false).is_ok());
        assert!(design_size((false, 1_000, 50_001_000), 100, false, false).is_err());
    }
}
