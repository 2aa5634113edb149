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
//! - `predictions`: `env_id, method, surrogate, element_id` for every environment.
//! - `lambdas`: `method, surrogate, lambda, validation_loss, objective, iterations,
//!   converged`, one row per candidate: the evidence for the choice.
//!
//! Methods: `conseqopt` per surrogate; `loss_regression` (Dey et al.) when
//! `train.loss_regression`; `appended` (eq. 25) per surrogate when
//! `train.appended` and the features are phi(x, xi).

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::data::{predictions, Features, Problem};
use crate::domains::Params;
use crate::learn::{self, Phi, SolverOpts, Surrogate};
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};
use crate::table::{Column, Table};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurrogateName {
    Hinge,
    Square,
}

impl SurrogateName {
    pub fn learn(self) -> Surrogate {
        match self {
            SurrogateName::Hinge => Surrogate::Hinge,
            SurrogateName::Square => Surrogate::Square,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            SurrogateName::Hinge => "hinge",
            SurrogateName::Square => "square",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverName {
    /// Conjugate gradients (square) / Newton-CG then ADMM (hinge), to a certified tolerance.
    Fast,
    /// The paper's primal subgradient method.
    Subgradient,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainParams {
    /// List budget B: the number of levels.
    pub budget: usize,
    pub surrogates: Vec<SurrogateName>,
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
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            budget: 3,
            surrogates: vec![SurrogateName::Hinge, SurrogateName::Square],
            lambdas: vec![1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3],
            solver: SolverName::Fast,
            max_iterations: 2000,
            loss_regression: true,
            appended: true,
            element_weights: false,
        }
    }
}

impl Params for TrainParams {
    fn validate(&self) -> Result<(), String> {
        if self.budget == 0 {
            return Err("train.budget must be at least 1".into());
        }
        if self.surrogates.is_empty() {
            return Err("train.surrogates must name at least one of hinge, square".into());
        }
        if self.lambdas.is_empty() {
            return Err("train.lambdas must have at least one value".into());
        }
        if let Some(bad) = self.lambdas.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(format!("train.lambdas: {bad} is not a positive number"));
        }
        if self.max_iterations == 0 {
            return Err("train.max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

impl TrainParams {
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

pub struct TrainLevel;

/// One learned method's result at a level.
struct Trained {
    method: &'static str,
    surrogate: &'static str,
    fit: learn::LevelFit,
}

impl StageImpl for TrainLevel {
    fn kind(&self) -> &'static str {
        "train_level"
    }
    fn version(&self, _: &Resolved) -> u32 {
        // 2: preconditioned CG (square) and smoothed Newton-CG (hinge) solvers.
        // 3: hinge hands over to ADMM after 300 Newton-CG products; cancellation-free gap.
        3
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["costs", "features", "split"]
    }
    fn params(&self, resolved: &Resolved, level: Option<usize>) -> Value {
        // The budget decides how many levels exist, not what level k computes:
        // leaving it out lets B = 5 reuse levels 1-3 of B = 3.
        let mut train = resolved.section("train");
        if let Some(m) = train.as_object_mut() {
            m.remove("budget");
        }
        json!({ "train": train, "level": level.unwrap_or(1) })
    }
    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let params: TrainParams = serde_json::from_value(job.params["train"].clone())
            .map_err(|e| StageError(format!("train params: {e}")))?;
        let level = job.level.unwrap_or(1);
        let problem = Problem::from_tables(job.input("costs")?.data(), job.input("split")?.data())?;
        let mut features = Features::from_table(job.input("features")?.data(), &problem)?;
        if params.element_weights {
            features = features.with_element_weights(problem.l);
        }
        let phi = features.phi(&problem);
        let train_rows = problem.rows("train");
        let val_rows = problem.rows("validation");
        let mut previous: std::collections::HashMap<(String, String), Vec<Vec<u32>>> =
            Default::default();
        for input in job.inputs_of("train_level") {
            let t = input.artifact.table("predictions").ok_or_else(|| {
                StageError(format!("{} has no predictions table", input.instance))
            })?;
            for (k, v) in predictions(t, &problem)? {
                previous.entry(k).or_default().push(v);
            }
        }
        let prev = |m: &str, s: &str| -> Result<Vec<Vec<u32>>, StageError> {
            let v = previous
                .get(&(m.to_string(), s.to_string()))
                .cloned()
                .unwrap_or_default();
            if v.len() != level - 1 {
                return Err(StageError(format!(
                    "level {level} of {m}/{s} needs {} earlier levels, found {}",
                    level - 1,
                    v.len()
                )));
            }
            Ok(v)
        };
        let opts = params.solver_opts();
        let l = problem.l;
        let mut trained = Vec::new();
        job.progress.set_total(
            (params.surrogates.len() * (1 + (params.appended && features.pair) as usize)
                + params.loss_regression as usize) as u64,
        );
        for &s in &params.surrogates {
            let fit = learn::train_level(
                &phi,
                &problem.costs,
                l,
                &train_rows,
                &val_rows,
                &prev("conseqopt", s.name())?,
                s.learn(),
                &params.lambdas,
                &opts,
            )
            .map_err(err("conseqopt"))?;
            trained.push(Trained {
                method: "conseqopt",
                surrogate: s.name(),
                fit,
            });
            job.progress.inc(1);
        }
        if params.loss_regression {
            let fit = learn::train_level_regression(
                &phi,
                &problem.costs,
                l,
                &train_rows,
                &val_rows,
                &prev("loss_regression", "none")?,
                &params.lambdas,
            )
            .map_err(err("loss_regression"))?;
            trained.push(Trained {
                method: "loss_regression",
                surrogate: "none",
                fit,
            });
            job.progress.inc(1);
        }
        if params.appended && features.pair {
            for &s in &params.surrogates {
                let before = prev("appended", s.name())?;
                let (x, d) = learn::append_features(&phi, &before).map_err(err("appended"))?;
                let phi_k = Phi::Pair {
                    n: problem.n(),
                    l,
                    d,
                    x: &x,
                };
                let fit = learn::train_level(
                    &phi_k,
                    &problem.costs,
                    l,
                    &train_rows,
                    &val_rows,
                    &before,
                    s.learn(),
                    &params.lambdas,
                    &opts,
                )
                .map_err(err("appended"))?;
                trained.push(Trained {
                    method: "appended",
                    surrogate: s.name(),
                    fit,
                });
                job.progress.inc(1);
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

fn err(method: &'static str) -> impl Fn(learn::LearnError) -> StageError {
    move |e| StageError(format!("{method}: {e}"))
}

fn weights_table(trained: &[Trained], pair: bool) -> Result<Table, StageError> {
    let mut method = Vec::new();
    let mut sur = Vec::new();
    let mut case = Vec::new();
    let mut el = Vec::new();
    let mut lambda = Vec::new();
    let mut obj = Vec::new();
    let mut iters = Vec::new();
    let mut conv = Vec::new();
    let mut beta: Vec<Vec<f64>> = Vec::new();
    let mut mean: Vec<Vec<f64>> = Vec::new();
    let mut scale: Vec<Vec<f64>> = Vec::new();
    for t in trained {
        let sc = &t.fit.scorer;
        let rows = if pair { 1 } else { sc.l };
        let w = sc.weights.len() / rows;
        for j in 0..rows {
            method.push(t.method.to_string());
            sur.push(t.surrogate.to_string());
            case.push(if pair { "pair" } else { "env" }.to_string());
            el.push(j as u32);
            lambda.push(t.fit.lambda);
            obj.push(t.fit.objective);
            iters.push(t.fit.iterations as i64);
            conv.push(t.fit.converged);
            beta.push(sc.weights[j * w..(j + 1) * w].to_vec());
            mean.push(sc.standardizer.mean.clone());
            scale.push(sc.standardizer.scale.clone());
        }
    }
    Ok(Table::new()
        .with("method", Column::Str(method))?
        .with("surrogate", Column::Str(sur))?
        .with("feature_case", Column::Str(case))?
        .with("element_id", Column::U32(el))?
        .with("lambda", Column::F64(lambda))?
        .with("objective", Column::F64(obj))?
        .with("iterations", Column::I64(iters))?
        .with("converged", Column::Bool(conv))?
        .with("beta", Column::f64_list(beta))?
        .with("mean", Column::f64_list(mean))?
        .with("scale", Column::f64_list(scale))?)
}

fn predictions_table(trained: &[Trained], p: &Problem) -> Result<Table, StageError> {
    let mut env = Vec::new();
    let mut method = Vec::new();
    let mut sur = Vec::new();
    let mut el = Vec::new();
    for t in trained {
        for (i, &e) in t.fit.predictions.iter().enumerate() {
            env.push(p.env_ids[i]);
            method.push(t.method.to_string());
            sur.push(t.surrogate.to_string());
            el.push(e);
        }
    }
    Ok(Table::new()
        .with("env_id", Column::U32(env))?
        .with("method", Column::Str(method))?
        .with("surrogate", Column::Str(sur))?
        .with("element_id", Column::U32(el))?)
}

fn lambdas_table(trained: &[Trained]) -> Result<Table, StageError> {
    let mut method = Vec::new();
    let mut sur = Vec::new();
    let mut lambda = Vec::new();
    let mut val = Vec::new();
    let mut obj = Vec::new();
    let mut iters = Vec::new();
    let mut conv = Vec::new();
    for t in trained {
        for r in &t.fit.per_lambda {
            method.push(t.method.to_string());
            sur.push(t.surrogate.to_string());
            lambda.push(r.lambda);
            val.push(r.validation_loss);
            obj.push(r.objective);
            iters.push(r.iterations as i64);
            conv.push(r.converged);
        }
    }
    Ok(Table::new()
        .with("method", Column::Str(method))?
        .with("surrogate", Column::Str(sur))?
        .with("lambda", Column::F64(lambda))?
        .with("validation_loss", Column::F64(val))?
        .with("objective", Column::F64(obj))?
        .with("iterations", Column::I64(iters))?
        .with("converged", Column::Bool(conv))?)
}
