//! `evaluate`: every method's list, scored on every split (paper eq. 9).
//!
//! Methods (names fixed so results of different configs line up):
//! `conseqopt` (per surrogate), `loss_regression`, `appended` (per surrogate,
//! phi(x, xi) only) from the trained levels; `static` (SeqOpt: the greedy list
//! without features, fitted on train), `random` (exact expected loss of a uniformly
//! random list of distinct elements) and `oracle` (loss 0 by definition).
//!
//! Tables:
//! - `predictions`: `env_id, split, method, surrogate, level, element_id, cost`.
//! - `data` (metrics): `method, surrogate, list_size, split, mean_loss,
//!   solved_fraction, gap_remaining, ci_low, ci_high, n`; list size k uses levels
//!   1..k; gap_remaining = (m - oracle) / (static - oracle), NaN where the static
//!   list already has zero loss; the interval is a percentile bootstrap over
//!   environments.
//! - `levels`: `method, surrogate, level, lambda, validation_loss, iterations, converged`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::data::{predictions, MethodKey, Problem};
use super::rows::{LambdaRow, LevelRow, ListPredictionRow, MetricRow, WeightRow};
use crate::learn::{self, Method, Split, Surrogate};
use crate::names::Named;
use crate::params::{ParamError, Params};
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateParams {
    /// Bootstrap resamples for the confidence intervals.
    pub bootstrap: usize,
    pub confidence: f64,
}

impl Default for EvaluateParams {
    fn default() -> Self {
        Self {
            bootstrap: 1000,
            confidence: 0.95,
        }
    }
}

/// The most bootstrap resamples `evaluate.bootstrap` (and `lp compare --bootstrap`) takes.
pub const MAX_BOOTSTRAP: usize = 1_000_000;

impl Params for EvaluateParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.bootstrap == 0 {
            return Err(ParamError::new(
                "bootstrap",
                "must be at least 1 (resamples for the confidence intervals)",
            ));
        }
        if self.bootstrap > MAX_BOOTSTRAP {
            return Err(ParamError::new(
                "bootstrap",
                format!("must be at most {MAX_BOOTSTRAP}, got {}", self.bootstrap),
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(ParamError::new(
                "confidence",
                format!("must be in (0, 1), got {}", self.confidence),
            ));
        }
        Ok(())
    }
}

pub struct Evaluate;

/// A method's list: per level, the element predicted for every environment.
struct List {
    method: Method,
    surrogate: Option<Surrogate>,
    levels: Vec<Vec<u32>>,
}

fn learn_err(e: learn::LearnError) -> StageError {
    StageError(e.to_string())
}

impl StageImpl for Evaluate {
    fn kind(&self) -> &'static str {
        "evaluate"
    }
    fn version(&self, _: &Resolved) -> u32 {
        // 2: rows in the methods' declaration order (typed rows), same values.
        // 3: the levels table says which marginals each level was trained on.
        // 4: ... and with which bias feature (train.bias).
        // 5: solved within each environment's tolerance, relative to its cost span
        //    (`learn::solved_tol`; an absolute 1e-12 made costs of 1e-13 all solved).
        5
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["costs", "split", "train_level"]
    }
    fn params(&self, resolved: &Resolved, _: Option<usize>) -> Value {
        json!({
            "evaluate": resolved.section("evaluate"),
            "budget": resolved.section("train")["budget"],
            "seed": resolved.seed,
        })
    }
    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let params: EvaluateParams = serde_json::from_value(job.params["evaluate"].clone())
            .map_err(|e| StageError(format!("evaluate params: {e}")))?;
        let seed = job.params["seed"].as_u64().unwrap_or(0);
        let problem = Problem::from_tables(job.input("costs")?.data(), job.input("split")?.data())?;
        let l = problem.l;
        let n = problem.n();
        let levels = job.inputs_of("train_level");
        let budget = levels.len();

        // Learned lists, in a fixed order (BTreeMap) so the output bytes are stable.
        let mut learned: BTreeMap<MethodKey, Vec<Vec<u32>>> = BTreeMap::new();
        let mut level_rows = Vec::new();
        for (k, input) in levels.iter().enumerate() {
            let art = &input.artifact;
            let preds = art
                .table("predictions")
                .ok_or_else(|| StageError(format!("{} has no predictions", input.instance)))?;
            for (key, v) in predictions(preds, &problem)? {
                learned.entry(key).or_default().push(v.full);
            }
            let lambdas =
                LambdaRow::from_table(art.table("lambdas").ok_or_else(|| {
                    StageError(format!("{} has no lambdas table", input.instance))
                })?)?;
            let mut seen = std::collections::BTreeSet::new();
            for w in WeightRow::from_table(art.data())? {
                if !seen.insert((w.method, w.surrogate)) {
                    continue;
                }
                let validation_loss = lambdas
                    .iter()
                    .find(|r| {
                        r.method == w.method
                            && r.surrogate == w.surrogate
                            && r.marginals == w.marginals
                            && r.bias == w.bias
                            && r.lambda == w.lambda
                    })
                    .map_or(f64::NAN, |r| r.validation_loss);
                level_rows.push(LevelRow {
                    method: w.method,
                    surrogate: w.surrogate,
                    level: k as u32 + 1,
                    marginals: w.marginals,
                    bias: w.bias,
                    lambda: w.lambda,
                    validation_loss,
                    iterations: w.iterations,
                    converged: w.converged,
                });
            }
        }
        let mut lists: Vec<List> = learned
            .into_iter()
            .filter(|(_, v)| v.len() == budget)
            .map(|((method, surrogate), levels)| List {
                method,
                surrogate,
                levels,
            })
            .collect();
        let stat = learn::static_list(&problem.costs, l, &problem.rows(Split::Train), budget)
            .map_err(|e| StageError(format!("static list: {e}")))?;
        let static_levels: Vec<Vec<u32>> = stat.iter().map(|&e| vec![e; n]).collect();
        lists.push(List {
            method: Method::Static,
            surrogate: None,
            levels: static_levels.clone(),
        });
        lists.push(List {
            method: Method::Oracle,
            surrogate: None,
            levels: vec![learn::oracle_list(&problem.costs, l).map_err(learn_err)?],
        });

        let mut prediction_rows = Vec::new();
        for list in &lists {
            for (k, lvl) in list.levels.iter().enumerate() {
                for (i, &e) in lvl.iter().enumerate() {
                    prediction_rows.push(ListPredictionRow {
                        env_id: problem.env_ids[i],
                        split: problem.splits[i],
                        method: list.method,
                        surrogate: list.surrogate,
                        level: k as u32 + 1,
                        element_id: e,
                        cost: problem.costs[i * l + e as usize],
                    });
                }
            }
        }

        let mut metrics = Vec::new();
        for &split in Split::ALL {
            let rows = problem.rows(split);
            if rows.is_empty() {
                continue;
            }
            // Solved: a loss within its environment's tolerance (relative to its costs).
            let tols: Vec<f64> = rows
                .iter()
                .map(|&i| learn::solved_tol(&problem.costs[i * l..(i + 1) * l]))
                .collect();
            let gap_tol = learn::mean(&tols);
            for k in 1..=budget {
                let static_mean = learn::mean(
                    &learn::list_losses(&problem.costs, l, &static_levels[..k], &rows)
                        .map_err(learn_err)?,
                );
                let metric =
                    |method: Method, surrogate: Option<Surrogate>, losses: &[f64], solved: f64| {
                        metric_row(
                            &params,
                            seed,
                            method,
                            surrogate,
                            k,
                            split,
                            losses,
                            solved,
                            (static_mean, gap_tol),
                        )
                    };
                for list in &lists {
                    // The oracle's list has one level, and loss 0 at every size.
                    let size = k.min(list.levels.len());
                    let losses = learn::list_losses(&problem.costs, l, &list.levels[..size], &rows)
                        .map_err(learn_err)?;
                    let solved = learn::solved_fraction(&losses, &tols);
                    metrics.push(metric(list.method, list.surrogate, &losses, solved));
                }
                let random = learn::random_list_expected_loss(&problem.costs, l, &rows, k.min(l))
                    .map_err(learn_err)?;
                let solved = rows
                    .iter()
                    .map(|&i| {
                        learn::random_solve_probability(&problem.costs[i * l..(i + 1) * l], k)
                    })
                    .sum::<f64>()
                    / rows.len() as f64;
                metrics.push(metric(Method::Random, None, &random, solved));
            }
        }

        Ok(Output {
            tables: vec![
                ("data".into(), MetricRow::to_table(&metrics)?),
                (
                    "predictions".into(),
                    ListPredictionRow::to_table(&prediction_rows)?,
                ),
                ("levels".into(), LevelRow::to_table(&level_rows)?),
            ],
            files: Vec::new(),
        })
    }
}

/// One metrics row: the mean of `losses`, its bootstrap interval (seeded by the
/// row's identity, so every row's interval is reproducible on its own) and the
/// gap remaining against the static list's mean.
#[allow(clippy::too_many_arguments)]
fn metric_row(
    p: &EvaluateParams,
    seed: u64,
    method: Method,
    surrogate: Option<Surrogate>,
    k: usize,
    split: Split,
    losses: &[f64],
    solved: f64,
    (static_mean, gap_tol): (f64, f64),
) -> MetricRow {
    let mean = learn::mean(losses);
    let s = learn::seed_for(
        seed,
        &[
            method.as_str(),
            surrogate.map_or("none", |s| s.as_str()),
            split.as_str(),
            &k.to_string(),
        ],
    );
    let (ci_low, ci_high) =
        learn::bootstrap_ci(losses, p.bootstrap, p.confidence, s).unwrap_or((mean, mean));
    MetricRow {
        method,
        surrogate,
        list_size: k as u32,
        split,
        mean_loss: mean,
        solved_fraction: solved,
        gap_remaining: learn::gap_remaining(mean, static_mean, gap_tol).unwrap_or(f64::NAN),
        ci_low,
        ci_high,
        n: losses.len() as u32,
    }
}
