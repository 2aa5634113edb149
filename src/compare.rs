//! Comparing runs (`lp compare`): test metrics side by side with a paired bootstrap
//! interval of each difference to the first run; and, within one run, each learned list
//! against a baseline list on the same environments ([`against`], the report's table
//! against the static list). No IO.
//!
//! Why it is shaped this way: a difference between two configs means something only
//! beside its noise, and on the same test environments the noise that matters is the
//! per-environment difference, so the interval is a percentile bootstrap of the mean of
//! `loss_b(x) - loss_a(x)` over the shared test environments (paired). Per-environment
//! losses come from `evaluate`'s `predictions` table: the loss of a list of size k is
//! `min_{level <= k} cost - min_j c_ij` (eq. 9), with `min_j c_ij` the oracle's cost.

use std::collections::{BTreeMap, HashMap};

use crate::learn::{self, Method, Split, Surrogate};
use crate::names::Named;
use crate::params::{cell_in, table_is_scientific};
use crate::stages::rows::ListPredictionRow;
use crate::table::Table;

/// (method, surrogate, list size).
pub type RowKey = (Method, Option<Surrogate>, u32);

/// One run's test losses: per (method, surrogate, list size), env_id -> loss.
#[derive(Debug, Clone, Default)]
pub struct RunLosses {
    pub losses: BTreeMap<RowKey, HashMap<u32, f64>>,
    /// The test env ids, in the table's order.
    pub env_ids: Vec<u32>,
}

/// Per environment, the (level, cost) of each level of one method's list.
type LevelCosts = HashMap<u32, Vec<(u32, f64)>>;

/// The test losses of every method in an `evaluate` predictions table (the methods it
/// lists: learned, static, oracle; `random` is an expectation and has no predictions).
pub fn run_losses(predictions: &Table) -> Result<RunLosses, String> {
    let rows = ListPredictionRow::from_table(predictions).map_err(|e| e.to_string())?;
    split_losses(&rows, Split::Test)
}

/// [`run_losses`] on any split, from the predictions table's rows.
pub fn split_losses(rows: &[ListPredictionRow], split: Split) -> Result<RunLosses, String> {
    let mut best: HashMap<u32, f64> = HashMap::new();
    let mut env_ids = Vec::new();
    // Per method: env -> cost of each level, in level order.
    let mut levels: BTreeMap<(Method, Option<Surrogate>), LevelCosts> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.split == split) {
        if r.method == Method::Oracle {
            if best.insert(r.env_id, r.cost).is_none() {
                env_ids.push(r.env_id);
            }
            continue;
        }
        levels
            .entry((r.method, r.surrogate))
            .or_default()
            .entry(r.env_id)
            .or_default()
            .push((r.level, r.cost));
    }
    if best.is_empty() {
        return Err(format!(
            "the predictions table has no oracle rows on {}",
            split.as_str()
        ));
    }
    let mut out = RunLosses {
        losses: BTreeMap::new(),
        env_ids,
    };
    for ((m, s), per_env) in levels {
        for (env, mut costs) in per_env {
            let Some(&b) = best.get(&env) else {
                return Err(format!("env {env} has predictions but no oracle row"));
            };
            costs.sort_by_key(|c| c.0);
            let mut run_min = f64::INFINITY;
            for &(k, c) in &costs {
                run_min = run_min.min(c);
                out.losses
                    .entry((m, s, k))
                    .or_default()
                    .insert(env, run_min - b);
            }
        }
    }
    for (env, _) in best {
        out.losses
            .entry((Method::Oracle, None, 1))
            .or_default()
            .insert(env, 0.0);
    }
    Ok(out)
}

/// One cell after the first column: the difference of the means to the first run and,
/// when paired, the percentile bootstrap interval of the mean per-environment difference.
#[derive(Debug, Clone, PartialEq)]
pub struct Diff {
    pub diff: f64,
    pub ci: Option<(f64, f64)>,
}

/// One row of the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRow {
    pub key: RowKey,
    /// Each run's mean test loss (NaN where a run lacks the row).
    pub means: Vec<f64>,
    /// Runs 2..: the difference to run 1.
    pub diffs: Vec<Diff>,
}

/// Compares runs on their test losses; `paired`: the runs share the test environments
/// (by env id), and the intervals are paired bootstrap intervals.
pub fn compare(
    runs: &[RunLosses],
    paired: bool,
    resamples: usize,
    confidence: f64,
) -> Vec<CompareRow> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    // Summed in the run's environment order (as `evaluate` sums), so the result is stable.
    let mean_of = |r: &RunLosses, m: &HashMap<u32, f64>| {
        learn::mean(
            &r.env_ids
                .iter()
                .filter_map(|e| m.get(e).copied())
                .collect::<Vec<_>>(),
        )
    };
    // Every run's rows (runs of other budgets or methods have rows the others lack: those
    // cells are NaN).
    let keys: std::collections::BTreeSet<RowKey> =
        runs.iter().flat_map(|r| r.losses.keys().copied()).collect();
    keys.into_iter()
        .map(|key| {
            let a = first.losses.get(&key);
            let means: Vec<f64> = runs
                .iter()
                .map(|r| r.losses.get(&key).map_or(f64::NAN, |m| mean_of(r, m)))
                .collect();
            let diffs = runs[1..]
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let diff = means[i + 1] - means[0];
                    let ci = if paired {
                        a.zip(r.losses.get(&key)).and_then(|(a, b)| {
                            let d: Vec<f64> = first
                                .env_ids
                                .iter()
                                .filter_map(|e| Some(b.get(e)? - a.get(e)?))
                                .collect();
                            learn::bootstrap_ci(&d, resamples, confidence, row_seed(&key, i))
                        })
                    } else {
                        None
                    };
                    Diff { diff, ci }
                })
                .collect();
            CompareRow { key, means, diffs }
        })
        .collect()
}

/// The resampling seed of run `i + 1`'s interval on row `key`: a function of the row and
/// the run alone, so an interval does not move with the rows other runs have.
fn row_seed(&(m, s, k): &RowKey, i: usize) -> u64 {
    let (k, i) = (k.to_string(), i.to_string());
    learn::seed_for(0, &[m.as_str(), s.map_or("none", |s| s.as_str()), &k, &i])
}

/// One learned list against the baseline's list of the same size, environment by
/// environment on one split: `diff` is the mean of `loss_method(x) - loss_baseline(x)`
/// (negative: the learned list is better), `ci` its paired percentile bootstrap interval,
/// and `better` / `worse` count the environments where the difference is below / above 0
/// (the rest tie).
#[derive(Debug, Clone, PartialEq)]
pub struct Against {
    pub key: RowKey,
    pub diff: f64,
    pub ci: Option<(f64, f64)>,
    pub better: usize,
    pub worse: usize,
    pub n: usize,
}

/// Every list of `losses` but the baseline's, the oracle's and `random`'s (an expectation),
/// against `baseline`'s list of the same size; keys in [`RowKey`] order. A list size the
/// baseline lacks, or an environment either list lacks, is left out. Each row's
/// resampling is seeded by `seed_of(key)`, so a row's interval depends on that row alone.
pub fn against(
    losses: &RunLosses,
    baseline: Method,
    resamples: usize,
    confidence: f64,
    seed_of: impl Fn(&RowKey) -> u64,
) -> Vec<Against> {
    losses
        .losses
        .iter()
        .filter(|((m, _, _), _)| !matches!(m, Method::Oracle | Method::Random) && *m != baseline)
        .filter_map(|(&key, l)| {
            let base = losses.losses.get(&(baseline, None, key.2))?;
            let d: Vec<f64> = losses
                .env_ids
                .iter()
                .filter_map(|e| Some(l.get(e)? - base.get(e)?))
                .collect();
            if d.is_empty() {
                return None;
            }
            Some(Against {
                key,
                diff: learn::mean(&d),
                ci: learn::bootstrap_ci(&d, resamples, confidence, seed_of(&key)),
                better: d.iter().filter(|&&x| x < 0.0).count(),
                worse: d.iter().filter(|&&x| x > 0.0).count(),
                n: d.len(),
            })
        })
        .collect()
}

/// The comparison as one Markdown table.
pub fn markdown(labels: &[String], rows: &[CompareRow], paired: bool, confidence: f64) -> String {
    let mut s = String::from("| method | surrogate | list size |");
    for l in labels {
        s.push_str(&format!(" {l} |"));
    }
    for l in &labels[1..] {
        if paired {
            s.push_str(&format!(
                " {l} - {} [{:.0}% paired CI] |",
                labels[0],
                confidence * 100.0
            ));
        } else {
            s.push_str(&format!(" {l} - {} (unpaired) |", labels[0]));
        }
    }
    s.push_str("\n|---|---|---|");
    s.push_str(&"---|".repeat(labels.len() * 2 - 1));
    s.push('\n');
    // One format for the table's numbers: scientific where any needs it.
    let sci = table_is_scientific(
        rows.iter().flat_map(|r| {
            let diffs = r.diffs.iter().flat_map(|d| {
                let (lo, hi) = d.ci.unwrap_or((0.0, 0.0));
                [d.diff, lo, hi]
            });
            r.means.iter().copied().chain(diffs)
        }),
        4,
    );
    for r in rows {
        let (m, sur, k) = r.key;
        s.push_str(&format!(
            "| {m} | {} | {k} |",
            sur.map_or("none", |s| s.as_str())
        ));
        // A run without the row (another budget, other methods): n/a.
        for v in &r.means {
            if v.is_nan() {
                s.push_str(" n/a |");
            } else {
                s.push_str(&format!(" {} |", cell_in(*v, 4, false, sci)));
            }
        }
        for d in &r.diffs {
            match d.ci {
                _ if d.diff.is_nan() => s.push_str(" n/a |"),
                Some((lo, hi)) => s.push_str(&format!(
                    " {} [{}, {}] |",
                    cell_in(d.diff, 4, true, sci),
                    cell_in(lo, 4, true, sci),
                    cell_in(hi, 4, true, sci)
                )),
                None => s.push_str(&format!(" {} |", cell_in(d.diff, 4, true, sci))),
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(losses: &[f64]) -> RunLosses {
        let env_ids: Vec<u32> = (0..losses.len() as u32).collect();
        let mut m = BTreeMap::new();
        m.insert(
            (Method::Static, None, 1),
            env_ids
                .iter()
                .copied()
                .zip(losses.iter().copied())
                .collect(),
        );
        RunLosses { losses: m, env_ids }
    }

    #[test]
    fn rows_a_run_lacks_are_shown_as_not_available_whichever_run_is_first() {
        let short = run(&[0.5, 1.0]);
        let mut long = short.clone();
        let key = (Method::Static, None, 2);
        long.losses.insert(key, [(0, 0.0), (1, 0.5)].into());
        for runs in [[short.clone(), long.clone()], [long, short]] {
            let rows = compare(&runs, true, 100, 0.95);
            assert_eq!(rows.len(), 2);
            let md = markdown(&["a".into(), "b".into()], &rows, true, 0.95);
            let line = md
                .lines()
                .find(|l| l.starts_with("| static | none | 2 |"))
                .unwrap();
            assert!(line.contains("n/a") && !line.contains("NaN"), "{line}");
        }
        // A row's interval does not depend on the rows the runs do not share.
        let values = |f: f64| -> Vec<f64> { (0..30).map(|i| (i as f64 * f) % 2.0).collect() };
        let (a, b) = (run(&values(0.37)), run(&values(0.61)));
        let mut wide = a.clone();
        wide.losses.insert(
            (Method::Conseqopt, Some(Surrogate::Hinge), 1),
            [(0, 1.0)].into(),
        );
        let ci = |runs: &[RunLosses]| {
            compare(runs, true, 200, 0.9)
                .into_iter()
                .find(|r| r.key == (Method::Static, None, 1))
                .unwrap()
                .diffs[0]
                .ci
        };
        assert_eq!(ci(&[a.clone(), b.clone()]), ci(&[wide, b]));
    }

    #[test]
    fn a_list_against_the_baseline_counts_each_environment() {
        let base = run(&[0.5, 0.0, 2.0, 1.0]);
        let mut losses = base.clone();
        let learned: HashMap<u32, f64> = [(0, 0.0), (1, 0.25), (2, 2.0), (3, 0.0)].into();
        let key = (Method::Conseqopt, Some(Surrogate::Hinge), 1);
        losses.losses.insert(key, learned);
        // The oracle and a size the baseline lacks are not compared.
        losses
            .losses
            .insert((Method::Oracle, None, 1), HashMap::new());
        let size2 = (Method::Conseqopt, Some(Surrogate::Hinge), 2);
        losses.losses.insert(size2, [(0, 0.0)].into());
        let rows = against(&losses, Method::Static, 500, 0.9, |_| 7);
        assert_eq!(rows.len(), 1, "{rows:?}");
        let r = &rows[0];
        assert_eq!(r.key, key);
        // Differences -0.5, +0.25, 0, -1: mean -0.3125, two better, one worse, one tie.
        assert!((r.diff + 0.3125).abs() < 1e-12, "{}", r.diff);
        assert_eq!((r.better, r.worse, r.n), (2, 1, 4));
        let (lo, hi) = r.ci.unwrap();
        assert!(
            lo >= -1.0 && lo < r.diff && r.diff < hi && hi <= 0.25,
            "{lo} {hi}"
        );
        // The same rows every time (the resampling is seeded).
        assert_eq!(against(&losses, Method::Static, 500, 0.9, |_| 7), rows);
    }

    #[test]
    fn a_constant_paired_difference_has_a_point_interval() {
        // b is a + 0.5 on every environment: the paired interval is exactly 0.5, however
        // spread the losses are (an unpaired interval would be wide).
        let a = run(&[0.0, 1.0, 5.0, 2.0]);
        let b = run(&[0.5, 1.5, 5.5, 2.5]);
        let rows = compare(&[a.clone(), b.clone()], true, 200, 0.95);
        assert_eq!(rows.len(), 1);
        assert!((rows[0].diffs[0].diff - 0.5).abs() < 1e-12);
        let (lo, hi) = rows[0].diffs[0].ci.unwrap();
        assert!(
            (lo - 0.5).abs() < 1e-12 && (hi - 0.5).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(compare(&[a, b], false, 200, 0.95)[0].diffs[0].ci, None);
    }
}
