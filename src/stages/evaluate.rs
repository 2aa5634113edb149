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

use super::data::{predictions, Problem};
use crate::domains::Params;
use crate::learn;
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};
use crate::table::{Column, Table};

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

impl Params for EvaluateParams {
    fn validate(&self) -> Result<(), String> {
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(format!(
                "evaluate.confidence must be in (0, 1), got {}",
                self.confidence
            ));
        }
        Ok(())
    }
}

pub struct Evaluate;

pub const SPLITS: [&str; 3] = ["train", "validation", "test"];

/// A method's list: per level, the element predicted for every environment.
struct List {
    method: String,
    surrogate: String,
    levels: Vec<Vec<u32>>,
}

fn seed_for(seed: u64, parts: &[&str]) -> u64 {
    let mut h = blake3::Hasher::new();
    h.update(&seed.to_le_bytes());
    for p in parts {
        h.update(p.as_bytes());
        h.update(&[0]);
    }
    u64::from_le_bytes(h.finalize().as_bytes()[..8].try_into().unwrap())
}

impl StageImpl for Evaluate {
    fn kind(&self) -> &'static str {
        "evaluate"
    }
    fn version(&self, _: &Resolved) -> u32 {
        1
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
        let mut learned: BTreeMap<(String, String), Vec<Vec<u32>>> = BTreeMap::new();
        let mut level_rows = Vec::new();
        for (k, input) in levels.iter().enumerate() {
            let art = &input.artifact;
            let preds = art
                .table("predictions")
                .ok_or_else(|| StageError(format!("{} has no predictions", input.instance)))?;
            for (key, v) in predictions(preds, &problem)? {
                learned.entry(key).or_default().push(v);
            }
            let lam = art
                .table("lambdas")
                .ok_or_else(|| StageError(format!("{} has no lambdas table", input.instance)))?;
            let w = art.data();
            let (wm, ws, wl) = (w.str("method")?, w.str("surrogate")?, w.f64("lambda")?);
            let (lm, ls, ll, lv) = (
                lam.str("method")?,
                lam.str("surrogate")?,
                lam.f64("lambda")?,
                lam.f64("validation_loss")?,
            );
            let (wi, wc) = (w.i64("iterations")?, w.bool("converged")?);
            let mut seen = std::collections::BTreeSet::new();
            for r in 0..wm.len() {
                if !seen.insert((wm[r].clone(), ws[r].clone())) {
                    continue;
                }
                let val = (0..lm.len())
                    .find(|&q| lm[q] == wm[r] && ls[q] == ws[r] && ll[q] == wl[r])
                    .map_or(f64::NAN, |q| lv[q]);
                level_rows.push((
                    wm[r].clone(),
                    ws[r].clone(),
                    k + 1,
                    wl[r],
                    val,
                    wi[r],
                    wc[r],
                ));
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
        let train_rows = problem.rows("train");
        let stat = learn::static_list(&problem.costs, l, &train_rows, budget)
            .map_err(|e| StageError(format!("static list: {e}")))?;
        lists.push(List {
            method: "static".into(),
            surrogate: "none".into(),
            levels: stat.iter().map(|&e| vec![e; n]).collect(),
        });
        let oracle: Vec<u32> = (0..n)
            .map(|i| {
                let row = &problem.costs[i * l..(i + 1) * l];
                (0..l)
                    .min_by(|&a, &b| row[a].total_cmp(&row[b]))
                    .unwrap_or(0) as u32
            })
            .collect();
        lists.push(List {
            method: "oracle".into(),
            surrogate: "none".into(),
            levels: vec![oracle],
        });

        // Predictions table.
        let (mut p_env, mut p_split, mut p_m, mut p_s, mut p_lvl, mut p_el, mut p_c) =
            (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        for list in &lists {
            for (k, lvl) in list.levels.iter().enumerate() {
                for (i, &e) in lvl.iter().enumerate() {
                    p_env.push(problem.env_ids[i]);
                    p_split.push(problem.splits[i].clone());
                    p_m.push(list.method.clone());
                    p_s.push(list.surrogate.clone());
                    p_lvl.push(k as u32 + 1);
                    p_el.push(e);
                    p_c.push(problem.costs[i * l + e as usize]);
                }
            }
        }

        // Metrics.
        let mut m = MetricRows::default();
        for split in SPLITS {
            let rows = problem.rows(split);
            if rows.is_empty() {
                continue;
            }
            for k in 1..=budget {
                let stat_losses = learn::list_losses(
                    &problem.costs,
                    l,
                    &lists[lists.len() - 2].levels[..k],
                    &rows,
                )
                .map_err(|e| StageError(e.to_string()))?;
                let stat_mean = learn::mean(&stat_losses);
                for list in &lists {
                    let losses = if list.method == "oracle" {
                        vec![0.0; rows.len()]
                    } else {
                        learn::list_losses(&problem.costs, l, &list.levels[..k], &rows)
                            .map_err(|e| StageError(e.to_string()))?
                    };
                    let solved = learn::solved_fraction(&losses);
                    m.push(
                        &params,
                        seed,
                        &list.method,
                        &list.surrogate,
                        k,
                        split,
                        &losses,
                        solved,
                        stat_mean,
                    );
                }
                let random = learn::random_list_expected_loss(&problem.costs, l, &rows, k.min(l))
                    .map_err(|e| StageError(e.to_string()))?;
                let solved = rows
                    .iter()
                    .map(|&i| random_solve_probability(&problem.costs[i * l..(i + 1) * l], k))
                    .sum::<f64>()
                    / rows.len() as f64;
                m.push(
                    &params, seed, "random", "none", k, split, &random, solved, stat_mean,
                );
            }
        }

        let mut lv = (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        for (a, b, c, d, e, f, g) in level_rows {
            lv.0.push(a);
            lv.1.push(b);
            lv.2.push(c as u32);
            lv.3.push(d);
            lv.4.push(e);
            lv.5.push(f);
            lv.6.push(g);
        }
        Ok(Output {
            tables: vec![
                ("data".into(), m.table()?),
                (
                    "predictions".into(),
                    Table::new()
                        .with("env_id", Column::U32(p_env))?
                        .with("split", Column::Str(p_split))?
                        .with("method", Column::Str(p_m))?
                        .with("surrogate", Column::Str(p_s))?
                        .with("level", Column::U32(p_lvl))?
                        .with("element_id", Column::U32(p_el))?
                        .with("cost", Column::F64(p_c))?,
                ),
                (
                    "levels".into(),
                    Table::new()
                        .with("method", Column::Str(lv.0))?
                        .with("surrogate", Column::Str(lv.1))?
                        .with("level", Column::U32(lv.2))?
                        .with("lambda", Column::F64(lv.3))?
                        .with("validation_loss", Column::F64(lv.4))?
                        .with("iterations", Column::I64(lv.5))?
                        .with("converged", Column::Bool(lv.6))?,
                ),
            ],
            files: Vec::new(),
        })
    }
}

/// Probability that a uniformly random list of k distinct elements contains an
/// optimal one: 1 - C(L - z, k) / C(L, k), z = the number of optimal elements.
fn random_solve_probability(row: &[f64], k: usize) -> f64 {
    let l = row.len();
    let best = row.iter().copied().fold(f64::INFINITY, f64::min);
    let z = row
        .iter()
        .filter(|&&c| c - best <= learn::SOLVED_TOL)
        .count();
    let k = k.min(l);
    // C(L - z, k) / C(L, k) = prod_{t=0}^{k-1} (L - z - t) / (L - t).
    let mut p_miss = 1.0;
    for t in 0..k {
        if l - t == 0 || z + t >= l {
            p_miss = 0.0;
            break;
        }
        p_miss *= (l - z - t) as f64 / (l - t) as f64;
    }
    1.0 - p_miss
}

#[derive(Default)]
struct MetricRows {
    method: Vec<String>,
    surrogate: Vec<String>,
    list_size: Vec<u32>,
    split: Vec<String>,
    mean: Vec<f64>,
    solved: Vec<f64>,
    gap: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    n: Vec<u32>,
}

impl MetricRows {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        p: &EvaluateParams,
        seed: u64,
        method: &str,
        surrogate: &str,
        k: usize,
        split: &str,
        losses: &[f64],
        solved: f64,
        static_mean: f64,
    ) {
        let mean = learn::mean(losses);
        let s = seed_for(seed, &[method, surrogate, split, &k.to_string()]);
        let (lo, hi) =
            learn::bootstrap_ci(losses, p.bootstrap, p.confidence, s).unwrap_or((mean, mean));
        self.method.push(method.into());
        self.surrogate.push(surrogate.into());
        self.list_size.push(k as u32);
        self.split.push(split.into());
        self.mean.push(mean);
        self.solved.push(solved);
        self.gap
            .push(learn::gap_remaining(mean, static_mean).unwrap_or(f64::NAN));
        self.lo.push(lo);
        self.hi.push(hi);
        self.n.push(losses.len() as u32);
    }

    fn table(self) -> Result<Table, StageError> {
        Ok(Table::new()
            .with("method", Column::Str(self.method))?
            .with("surrogate", Column::Str(self.surrogate))?
            .with("list_size", Column::U32(self.list_size))?
            .with("split", Column::Str(self.split))?
            .with("mean_loss", Column::F64(self.mean))?
            .with("solved_fraction", Column::F64(self.solved))?
            .with("gap_remaining", Column::F64(self.gap))?
            .with("ci_low", Column::F64(self.lo))?
            .with("ci_high", Column::F64(self.hi))?
            .with("n", Column::U32(self.n))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_solve_probability_matches_enumeration() {
        let row = [0.0, 1.0, 0.0, 2.0, 3.0];
        for k in 1..=5 {
            // Enumerate all k-subsets.
            let mut hit = 0;
            let mut total = 0;
            for mask in 0u32..32 {
                if mask.count_ones() as usize != k {
                    continue;
                }
                total += 1;
                if (0..5).any(|j| mask & (1 << j) != 0 && row[j] == 0.0) {
                    hit += 1;
                }
            }
            let p = random_solve_probability(&row, k);
            assert!((p - hit as f64 / total as f64).abs() < 1e-12, "k={k}");
        }
    }
}
