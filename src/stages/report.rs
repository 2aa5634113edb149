//! `report`: the paper's tables, plots and figures, as files for `reports/<name>/`.
//!
//! Reads only cached artifacts (`evaluate`, the levels' `lambdas` tables, plus
//! `sample`, `library` and `costs` for the figures), so `lp report CONFIG` rebuilds
//! it without recomputing anything.
//! Files: `results.md` (the paper's table with the baselines beside it, every
//! number with its bootstrap interval, and each learned list against the static list
//! environment by environment), `loss_vs_list_size.png` (test loss against
//! list size per method), `validation_vs_lambda.png` (per level, the validation
//! loss of each learned method against lambda, the chosen lambda ringed) and, when
//! the domain draws, `figures.png` (a few test environments with what the
//! level-1/2/3 predictions do in them).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::evaluate::EvaluateParams;
use super::rows::{
    AgainstRow, LambdaRow, LevelRow, ListPredictionRow, MetricRow, ReportRow, WeightRow,
};
use crate::compare;
use crate::domains;
use crate::learn::{Method, Split, Surrogate};
use crate::names::Named;
use crate::params::Params;
use crate::pipeline::stage::{Input, Job, Output, Resolved, StageError, StageImpl};
use crate::plot::{self, LineChartSpec, Point, Rgb, Series};
use crate::table::Table;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReportParams {
    /// Test environments drawn in figures.png (0: none).
    pub figures: usize,
}

impl Default for ReportParams {
    fn default() -> Self {
        Self { figures: 3 }
    }
}

impl Params for ReportParams {}

pub struct Report;

/// Display order and names of the methods.
const METHODS: &[(Method, Option<Surrogate>, &str)] = &[
    (Method::Conseqopt, Some(Surrogate::Hinge), "CONSEQOPT hinge"),
    (
        Method::Conseqopt,
        Some(Surrogate::Square),
        "CONSEQOPT square",
    ),
    (Method::Static, None, "static list (SeqOpt)"),
    (Method::Random, None, "random list"),
    (Method::LossRegression, None, "loss regression"),
    (
        Method::Appended,
        Some(Surrogate::Hinge),
        "appended features (hinge)",
    ),
    (
        Method::Appended,
        Some(Surrogate::Square),
        "appended features (square)",
    ),
    (Method::Oracle, None, "oracle"),
];

/// The display name of a method and surrogate in reports and figures ("CONSEQOPT
/// hinge", "static list (SeqOpt)"), and its place in their order.
pub(crate) fn method_label(m: Method, s: Option<Surrogate>) -> Option<(usize, &'static str)> {
    METHODS
        .iter()
        .position(|d| (d.0, d.1) == (m, s))
        .map(|i| (i, METHODS[i].2))
}

/// Whether a method is drawn dashed in charts: the baselines (static, random, oracle).
pub(crate) fn dashed(m: Method) -> bool {
    matches!(m, Method::Static | Method::Random | Method::Oracle)
}

/// Metrics by (method, surrogate, split, list size).
type Metrics = BTreeMap<(Method, Option<Surrogate>, Split, u32), MetricRow>;

fn read_metrics(t: &Table) -> Result<Metrics, StageError> {
    Ok(MetricRow::from_table(t)?
        .into_iter()
        .map(|r| ((r.method, r.surrogate, r.split, r.list_size), r))
        .collect())
}

/// Whether the report writes its losses in scientific notation: one format for every loss
/// it prints (costs of any scale are valid), the test and validation splits' and the
/// chosen lambdas' validation losses, not the training split's, which it does not print
/// (a level that nearly fits the training set switched all of case D's report).
fn losses_scientific(metrics: &Metrics, chosen: &[LevelRow]) -> bool {
    crate::params::table_is_scientific(
        metrics
            .iter()
            .filter(|(k, _)| k.2 != Split::Train)
            .flat_map(|(_, m)| [m.mean_loss, m.ci_low, m.ci_high])
            .chain(chosen.iter().map(|r| r.validation_loss)),
        4,
    )
}

fn cell(m: Option<&MetricRow>, f: impl Fn(&MetricRow) -> String) -> String {
    m.map_or("".into(), f)
}

fn loss_cell(m: &MetricRow, sci: bool) -> String {
    format!(
        "{} [{}, {}]",
        four(m.mean_loss, sci),
        four(m.ci_low, sci),
        four(m.ci_high, sci)
    )
}

/// A loss to 4 decimals (never `-0.0000`), or with `sci` in scientific notation: the
/// report's losses take one format, scientific where any would show 0 at 4 decimals or is
/// a billion or more ([`crate::params::table_is_scientific`]).
fn four(v: f64, sci: bool) -> String {
    crate::params::cell_in(v, 4, false, sci)
}

/// A level's method as the report's sentences name it: `level 2 conseqopt hinge`.
fn fit_name(level: usize, m: Method, s: Option<Surrogate>) -> String {
    format!(
        "level {level} {m}{}",
        s.map_or(String::new(), |s| format!(" {s}"))
    )
}

/// The levels' chosen scorers that are all zeros (every score 0: the level predicts the
/// library's first element everywhere), as sentences for the report: those with a positive
/// objective had features that leave nothing to fit, the others nothing left to learn.
fn zero_scorers(levels: &[&Input]) -> Result<Option<String>, StageError> {
    let (mut no_signal, mut nothing_left) = (Vec::new(), Vec::new());
    for (k, input) in levels.iter().enumerate() {
        let level = input.level.unwrap_or(k + 1);
        let Some(table) = input.artifact.table("data") else {
            continue;
        };
        // Per method: whether every weight is zero, and the objective.
        let mut by: BTreeMap<(Method, Option<Surrogate>), (bool, f64)> = BTreeMap::new();
        for r in WeightRow::from_table(table)? {
            let e = by
                .entry((r.method, r.surrogate))
                .or_insert((true, r.objective));
            e.0 &= r.beta.iter().all(|&b| b == 0.0);
        }
        for ((m, s), (zero, objective)) in by {
            if zero {
                let name = fit_name(level, m, s);
                if objective > 0.0 {
                    no_signal.push(name);
                } else {
                    nothing_left.push(name);
                }
            }
        }
    }
    let mut out = Vec::new();
    if !no_signal.is_empty() {
        out.push(format!(
            "**Scorers that are all zeros** (every score 0, so the level predicts element 0 \
             everywhere): {}. Their features leave nothing to fit: phi(x, xi) features that \
             are the same for every element cancel in the centring over the library \
             (`train.element_weights` adds columns that do not), as constant features do.",
            no_signal.join("; ")
        ));
    }
    if !nothing_left.is_empty() {
        out.push(format!(
            "Nothing was left to learn at {}: the levels before solved every training \
             environment, so the scorer is zero and the level predicts element 0.",
            nothing_left.join("; ")
        ));
    }
    Ok((!out.is_empty()).then(|| out.join("\n\n")))
}

/// The fits of the levels' grids that stopped without their certificate, as a sentence
/// for the report (None when every fit certified). Their scorers are the best points the
/// solvers reached, and validation compared them as they are.
fn uncertified(levels: &[&Input]) -> Result<Option<String>, StageError> {
    let (mut all, mut bad) = (0usize, Vec::new());
    for (k, input) in levels.iter().enumerate() {
        let level = input.level.unwrap_or(k + 1);
        let Some(table) = input.artifact.table("lambdas") else {
            continue;
        };
        for r in LambdaRow::from_table(table)? {
            all += 1;
            if !r.converged {
                bad.push(format!(
                    "{} at lambda {}",
                    fit_name(level, r.method, r.surrogate),
                    crate::params::short_number(r.lambda)
                ));
            }
        }
    }
    if bad.is_empty() {
        return Ok(None);
    }
    let n = bad.len();
    let more = if n > 10 { ", ..." } else { "" };
    bad.truncate(10);
    Ok(Some(format!(
        "**{n} of {all} fits did not reach their certificate** (`converged = false`: the \
         solvers stopped at `train.max_iterations` or where their numerics gave out; each \
         scorer is the best point found, and validation compared them as they are): \
         {}{more}.",
        bad.join("; ")
    )))
}

fn size_label(k: u32) -> String {
    if k == 1 {
        "single element".into()
    } else {
        format!("{k} elements")
    }
}

impl StageImpl for Report {
    fn kind(&self) -> &'static str {
        "report"
    }
    fn version(&self, _: &Resolved) -> u32 {
        // 2: PNGs through the png crate, text in DejaVu Sans; figures skip
        // environments where every element costs the same.
        // 3: the lambdas table shows the bias feature (train.bias).
        // 4: validation_vs_lambda.png from the levels' lambdas tables.
        // 5: the learned lists against the static list, paired (`against_static`).
        // 6: sentences on the fits that did not certify and on all-zero scorers; lambdas
        //    and tick labels far from 1 in scientific notation; no `-0.0000`; figures
        //    take "solved" relative to each environment's cost span (learn::solved_tol).
        // 7: the losses in scientific notation where any would print as 0.0000, or as a
        //    billion or more (costs far from 1 in scale).
        // 8: that choice reads only the losses it prints (a near-zero training loss made
        //    every loss of case D's report scientific).
        8
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["evaluate", "sample", "library", "costs", "train_level"]
    }
    fn params(&self, resolved: &Resolved, _: Option<usize>) -> Value {
        json!({
            "report": resolved.section("report"),
            "evaluate": resolved.section("evaluate"),
            "costs": resolved.section("costs"),
            "domain": resolved.domain,
            "name": resolved.name,
        })
    }
    fn publishes(&self) -> bool {
        true
    }
    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let params: ReportParams = serde_json::from_value(job.params["report"].clone())
            .map_err(|e| StageError(format!("report params: {e}")))?;
        let intervals: EvaluateParams = serde_json::from_value(job.params["evaluate"].clone())
            .map_err(|e| StageError(format!("evaluate params: {e}")))?;
        let eval = job.input("evaluate")?;
        let metrics = read_metrics(eval.data())?;
        let library = job.input("library")?.data();
        let sample = job.input("sample")?.data();
        let budget = metrics.keys().map(|k| k.3).max().unwrap_or(0);
        let name = job.resolved.name.as_str();
        let present: Vec<&(Method, Option<Surrogate>, &str)> = METHODS
            .iter()
            .filter(|(m, s, _)| metrics.keys().any(|k| k.0 == *m && k.1 == *s))
            .collect();
        let get =
            |m: Method, s: Option<Surrogate>, split: Split, k: u32| metrics.get(&(m, s, split, k));
        let chosen = eval
            .table("levels")
            .map(LevelRow::from_table)
            .transpose()?
            .unwrap_or_default();
        let sci = losses_scientific(&metrics, &chosen);
        let n_of = |split: Split| {
            metrics
                .iter()
                .find(|(k, _)| k.2 == split)
                .map_or(0, |(_, v)| v.n)
        };

        let mut md = String::new();
        let _ = writeln!(md, "# {name}: list prediction results\n");
        let _ = writeln!(
            md,
            "Domain `{}`; environments train / validation / test = {} / {} / {}; library L = {}; budget B = {budget}; seed {}.",
            job.resolved.domain,
            n_of(Split::Train),
            n_of(Split::Validation),
            n_of(Split::Test),
            library.n_rows(),
            job.resolved.seed
        );
        let _ = writeln!(
            md,
            "Numbers are mean loss (eq. 9: cost of the best element in the list minus the library's best) \
             with a percentile bootstrap interval over environments in brackets. Lambda was chosen per \
             level on the validation split; the test split was used only here.\n"
        );

        let _ = writeln!(md, "## The paper's table (test split)\n");
        let conseq: Vec<&&(Method, Option<Surrogate>, &str)> = present
            .iter()
            .filter(|m| m.0 == Method::Conseqopt)
            .collect();
        let mut header = "| List size |".to_string();
        let mut rule = "|---|".to_string();
        for m in &conseq {
            let _ = write!(header, " {} |", m.1.map_or("none", |s| s.as_str()));
            rule.push_str("---|");
        }
        let _ = writeln!(md, "{header}\n{rule}");
        for k in 1..=budget {
            let mut row = format!("| {} |", size_label(k));
            for m in &conseq {
                let c = cell(get(m.0, m.1, Split::Test, k), |v| loss_cell(v, sci));
                let _ = write!(row, " {c} |");
            }
            let _ = writeln!(md, "{row}");
        }

        for (title, split, f) in [
            ("Every method, test split: mean loss", Split::Test, 0),
            ("Every method, test split: fraction of environments solved (loss 0)", Split::Test, 1),
            ("Every method, test split: gap remaining against the static list, (m - oracle) / (static - oracle)", Split::Test, 2),
            ("Every method, validation split: mean loss", Split::Validation, 0),
        ] {
            let _ = writeln!(md, "\n## {title}\n");
            let mut header = "| List size |".to_string();
            let mut rule = "|---|".to_string();
            for m in &present {
                let _ = write!(header, " {} |", m.2);
                rule.push_str("---|");
            }
            let _ = writeln!(md, "{header}\n{rule}");
            for k in 1..=budget {
                let mut row = format!("| {} |", size_label(k));
                for m in &present {
                    let c = cell(get(m.0, m.1, split, k), |v| match f {
                        0 => loss_cell(v, sci),
                        1 => crate::params::fixed(v.solved_fraction, 3),
                        _ if v.gap_remaining.is_nan() => "n/a".into(),
                        _ => crate::params::fixed(v.gap_remaining, 3),
                    });
                    let _ = write!(row, " {c} |");
                }
                let _ = writeln!(md, "{row}");
            }
        }

        // Each learned list against the static list, environment by environment.
        let predictions = eval
            .table("predictions")
            .ok_or_else(|| StageError("evaluate has no predictions table".into()))?;
        let predictions = ListPredictionRow::from_table(predictions)?;
        let against = against_static(&predictions, &intervals, job.resolved.seed)?;
        if !against.is_empty() {
            md.push_str(&against_markdown(&against, intervals.confidence));
        }

        let levels = job.inputs_of("train_level");
        if eval.table("levels").is_some() {
            let _ = writeln!(md, "\n## Lambda chosen per level (on validation)\n");
            let _ = writeln!(md, "| method | surrogate | level | marginals | bias | lambda | validation loss | solver iterations | converged |\n|---|---|---|---|---|---|---|---|---|");
            for r in &chosen {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.method,
                    r.surrogate.map_or("none", |s| s.as_str()),
                    r.level,
                    r.marginals,
                    r.bias,
                    crate::params::short_number(r.lambda),
                    four(r.validation_loss, sci),
                    r.iterations,
                    r.converged
                );
            }
            for note in [uncertified(&levels)?, zero_scorers(&levels)?]
                .into_iter()
                .flatten()
            {
                let _ = writeln!(md, "\n{note}");
            }
        }

        let mut files = Vec::new();
        // Loss against list size, test split.
        let mut series = Vec::new();
        let mut drawn: Vec<(Method, Option<Surrogate>)> = Vec::new();
        for m in &present {
            let points: Vec<Point> = (1..=budget)
                .filter_map(|k| get(m.0, m.1, Split::Test, k))
                .enumerate()
                .map(|(i, v)| Point {
                    x: (i + 1) as f64,
                    y: v.mean_loss,
                    ci: Some((v.ci_low, v.ci_high)),
                })
                .collect();
            if points.len() == budget as usize {
                let mut s = Series::new(m.2, points);
                s.dashed = dashed(m.0);
                series.push(s);
                drawn.push((m.0, m.1));
            }
        }
        if budget >= 1 && !series.is_empty() {
            let spec = LineChartSpec {
                title: format!("{name}: test loss against list size"),
                x_label: "list size B".into(),
                y_label: "mean test loss (eq. 9), 95% interval".into(),
                series,
                ..Default::default()
            };
            let chart = plot::line_chart(&spec).map_err(|e| StageError(format!("plot: {e}")))?;
            files.push((
                "loss_vs_list_size.png".to_string(),
                plot::encode_png(&chart),
            ));
            let _ = writeln!(
                md,
                "\n![test loss against list size](loss_vs_list_size.png)"
            );
        }

        // Validation loss against lambda, per level, in the colours of the chart above.
        let colour = |m: Method, s: Option<Surrogate>| {
            let i = drawn.iter().position(|d| *d == (m, s));
            let i = i.or_else(|| method_label(m, s).map(|l| l.0));
            plot::PALETTE[i.unwrap_or(0) % plot::PALETTE.len()]
        };
        if let Some(fig) = lambda_chart(name, &levels, &chosen, colour)? {
            files.push(("validation_vs_lambda.png".to_string(), fig.png));
            let _ = writeln!(
                md,
                "\n## Validation loss against lambda\n\n{}\n\n![validation loss against lambda per level](validation_vs_lambda.png)",
                fig.caption
            );
            if !fig.at_edge.is_empty() {
                let _ = writeln!(
                    md,
                    "\nChosen at an end of the lambda grid and better than its neighbour there (the best lambda may lie beyond; consider widening `train.lambdas`): {}.",
                    fig.at_edge.join("; ")
                );
            }
        }

        // Figures: environments the list solves better than its first level.
        if params.figures > 0 {
            let costs = job.input("costs")?.data();
            if let Some(fig) = figures(job, &predictions, sample, library, costs, params.figures)? {
                files.push(("figures.png".to_string(), fig.0));
                let _ = writeln!(
                    md,
                    "\n## Figures\n\n{}\n\n![predicted lists](figures.png)",
                    fig.1
                );
            }
        }
        files.insert(0, ("results.md".to_string(), md.into_bytes()));

        // The main table: the test rows of the metrics, for programmatic use.
        let rows: Vec<ReportRow> = metrics
            .values()
            .filter(|m| m.split == Split::Test)
            .map(|m| ReportRow {
                method: m.method,
                surrogate: m.surrogate,
                list_size: m.list_size,
                mean_loss: m.mean_loss,
                ci_low: m.ci_low,
                ci_high: m.ci_high,
            })
            .collect();
        Ok(Output {
            tables: vec![
                ("data".into(), ReportRow::to_table(&rows)?),
                ("against_static".into(), AgainstRow::to_table(&against)?),
            ],
            files,
        })
    }
}

/// `compare::against` the static list on test and on validation, as rows; each row's
/// resampling seeded by the config's seed and the row (as `evaluate` seeds its intervals).
fn against_static(
    predictions: &[ListPredictionRow],
    p: &EvaluateParams,
    seed: u64,
) -> Result<Vec<AgainstRow>, StageError> {
    let mut rows = Vec::new();
    for split in [Split::Test, Split::Validation] {
        let losses = compare::split_losses(predictions, split).map_err(StageError)?;
        let seed_of = |&(m, s, k): &compare::RowKey| {
            crate::learn::seed_for(
                seed,
                &[
                    "against_static",
                    m.as_str(),
                    s.map_or("none", |s| s.as_str()),
                    split.as_str(),
                    &k.to_string(),
                ],
            )
        };
        for a in compare::against(&losses, Method::Static, p.bootstrap, p.confidence, seed_of) {
            let (ci_low, ci_high) = a.ci.unwrap_or((f64::NAN, f64::NAN));
            rows.push(AgainstRow {
                method: a.key.0,
                surrogate: a.key.1,
                list_size: a.key.2,
                split,
                diff: a.diff,
                ci_low,
                ci_high,
                better: a.better as u32,
                worse: a.worse as u32,
                n: a.n as u32,
            });
        }
    }
    Ok(rows)
}

/// The `against_static` rows as a section of `results.md`: one row per learned list and
/// size, test and validation side by side, in [`METHODS`] order.
fn against_markdown(rows: &[AgainstRow], confidence: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "\n## Against the static list, environment by environment\n\n\
         The mean of each environment's loss minus the static list's (of the same size; \
         negative: the learned list is better), with a {:.0}% paired bootstrap interval, and how \
         many environments it does better / worse on (the rest tie). On test, an interval wholly \
         below 0 is a difference beyond the split's sampling noise. Validation chose each level's \
         lambda (and marginals and bias) while the static list was fitted on train alone, so the \
         validation columns lean towards the learned lists: read them as the evidence the \
         choices were made on, not as a second test.\n",
        confidence * 100.0
    );
    let _ = writeln!(
        md,
        "| method | list size | test: difference | test: better / worse | validation: difference | validation: better / worse |\n|---|---|---|---|---|---|"
    );
    let find = |r: &AgainstRow, split: Split| {
        rows.iter().find(|o| {
            (o.method, o.surrogate, o.list_size, o.split)
                == (r.method, r.surrogate, r.list_size, split)
        })
    };
    // Four decimals, as the other tables, unless the differences are small (case A's losses
    // are of order 1e-3): then enough for two significant digits of the largest.
    let largest = rows
        .iter()
        .map(|r| r.diff.abs())
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let dec = if largest > 0.0 && largest < 0.01 {
        ((-largest.log10()).floor() as usize + 2).min(8)
    } else {
        4
    };
    // A nonzero value that would print as 0 at those decimals (an interval's end just
    // below or above 0) is written in scientific notation, so its side of 0 shows.
    let num = |v: f64| {
        if v != 0.0 && v.abs() < 0.5 * 10f64.powi(-(dec as i32)) {
            format!("{v:+.1e}")
        } else {
            format!("{v:+.dec$}")
        }
    };
    let mut keys: Vec<&AgainstRow> = rows.iter().filter(|r| r.split == Split::Test).collect();
    keys.sort_by_key(|r| {
        (
            method_label(r.method, r.surrogate).map_or(usize::MAX, |l| l.0),
            r.list_size,
        )
    });
    for r in keys {
        let label = method_label(r.method, r.surrogate).map_or_else(
            || format!("{} {}", r.method, r.surrogate.map_or("", |s| s.as_str())),
            |l| l.1.to_string(),
        );
        let cells = |o: Option<&AgainstRow>| match o {
            Some(o) => (
                format!("{} [{}, {}]", num(o.diff), num(o.ci_low), num(o.ci_high)),
                format!("{} / {} of {}", o.better, o.worse, o.n),
            ),
            None => (String::new(), String::new()),
        };
        let (td, tc) = cells(Some(r));
        let (vd, vc) = cells(find(r, Split::Validation));
        let _ = writeln!(
            md,
            "| {label} | {} | {td} | {tc} | {vd} | {vc} |",
            r.list_size
        );
    }
    md
}

/// Levels drawn in validation_vs_lambda.png at most (a panel each; with more, the
/// first ones, and the caption says so).
const MAX_LAMBDA_PANELS: usize = 12;

/// validation_vs_lambda.png, its caption, and the chosen lambdas that sit at an end
/// of the grid while beating their neighbour (worded for results.md).
struct LambdaChart {
    png: Vec<u8>,
    caption: String,
    at_edge: Vec<String>,
}

/// One panel per level (up to [`MAX_LAMBDA_PANELS`]): x = lambda on a log scale,
/// y = the level's validation loss, one line per learned method and surrogate in
/// [`METHODS`] order, the chosen lambda (from `evaluate`'s `levels` table) ringed.
/// Where a level tried several marginals or bias candidates, a line's value at a
/// lambda is the best over them, the candidate the level would pick at that lambda
/// (so the ring is on the line's minimum). None when no level has a finite
/// validation loss.
fn lambda_chart(
    name: &str,
    levels: &[&Input],
    chosen: &[LevelRow],
    colour: impl Fn(Method, Option<Surrogate>) -> Rgb,
) -> Result<Option<LambdaChart>, StageError> {
    let mut panels = Vec::new();
    let (mut several, mut at_edge) = (false, Vec::new());
    for (k, input) in levels.iter().take(MAX_LAMBDA_PANELS).enumerate() {
        let level = k as u32 + 1;
        let table = input
            .artifact
            .table("lambdas")
            .ok_or_else(|| StageError(format!("{} has no lambdas table", input.instance)))?;
        let rows = LambdaRow::from_table(table)?;
        let mut series = Vec::new();
        for &(m, s, label) in METHODS {
            let mine: Vec<&LambdaRow> = rows
                .iter()
                .filter(|r| r.method == m && r.surrogate == s)
                .filter(|r| r.validation_loss.is_finite() && r.lambda > 0.0)
                .collect();
            // lambda -> the best validation loss over the other candidates.
            let mut best: BTreeMap<u64, (f64, f64, usize)> = BTreeMap::new();
            for r in &mine {
                let e = best
                    .entry(r.lambda.to_bits())
                    .or_insert((r.lambda, r.validation_loss, 0));
                e.1 = e.1.min(r.validation_loss);
                e.2 += 1;
            }
            if best.is_empty() {
                continue;
            }
            several |= best.values().any(|e| e.2 > 1);
            let mut points: Vec<(f64, f64)> = best.values().map(|e| (e.0, e.1)).collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let pick = chosen
                .iter()
                .find(|c| c.method == m && c.surrogate == s && c.level == level)
                .and_then(|c| points.iter().position(|p| p.0 == c.lambda));
            if let Some(i) = pick {
                let n = points.len();
                let edge = (i == 0 && n >= 3 && points[0].1 < points[1].1)
                    || (i + 1 == n && n >= 3 && points[n - 1].1 < points[n - 2].1);
                if edge {
                    at_edge.push(format!(
                        "level {level} {label} (lambda = {})",
                        crate::params::short_number(points[i].0)
                    ));
                }
            }
            let mut ser = Series::new(
                label,
                points
                    .iter()
                    .map(|&(x, y)| Point { x, y, ci: None })
                    .collect(),
            );
            ser.color = Some(colour(m, s));
            ser.rings = pick.into_iter().collect();
            series.push(ser);
        }
        if series.is_empty() {
            continue;
        }
        let spec = LineChartSpec {
            title: format!("level {level}"),
            x_label: "λ (log scale)".into(),
            y_label: "validation loss (eq. 9)".into(),
            width: 560,
            height: 400,
            series,
            x_log: true,
            ..Default::default()
        };
        panels.push(plot::line_chart(&spec).map_err(|e| StageError(format!("plot: {e}")))?);
    }
    if panels.is_empty() {
        return Ok(None);
    }
    let plot_err = |e: plot::PlotError| StageError(format!("plot: {e}"));
    let grid = plot::panel_grid(&panels, panels.len().min(3), 8, Rgb::WHITE).map_err(plot_err)?;
    let title = format!("{name}: validation loss against λ per level; ring: the λ chosen");
    let fig = plot::with_caption(&grid, &title, 2, plot::CaptionPos::Top).map_err(plot_err)?;
    let mut caption = String::from(
        "Validation loss against lambda (log scale) per level, one line per learned method, \
         the chosen lambda ringed (each panel its own y scale",
    );
    if several {
        caption.push_str("; with several marginals or bias candidates, the best over them");
    }
    if levels.len() > MAX_LAMBDA_PANELS {
        let _ = write!(
            caption,
            "; levels 1-{MAX_LAMBDA_PANELS} of {} drawn",
            levels.len()
        );
    }
    caption.push_str(").");
    Ok(Some(LambdaChart {
        png: plot::encode_png(&fig),
        caption,
        at_edge,
    }))
}

/// Draws up to `count` test environments with the CONSEQOPT (hinge, else the
/// first surrogate) list: first one solved at level 1 (among those where the
/// elements' costs differ: where every element costs the same, any list solves
/// it), then the ones where later levels helped most. Returns the PNG and a caption.
fn figures(
    job: &Job,
    pred: &[ListPredictionRow],
    sample: &Table,
    library: &Table,
    costs: &Table,
    count: usize,
) -> Result<Option<(Vec<u8>, String)>, StageError> {
    let mut spread: BTreeMap<u32, (f64, f64)> = BTreeMap::new();
    for (&e, &c) in costs.u32("env_id")?.iter().zip(costs.f64("cost")?) {
        let s = spread
            .entry(e)
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        *s = (s.0.min(c), s.1.max(c));
    }
    // Every element costs the same (then every list solves it), and the loss at or below
    // which an environment counts as solved (`learn::solved_tol`: relative to its span).
    let trivial = |e: &u32| spread.get(e).is_none_or(|&(lo, hi)| hi <= lo);
    let tol = |e: &u32| {
        spread
            .get(e)
            .map_or(0.0, |&(lo, hi)| crate::learn::solved_tol_of_span(lo, hi))
    };
    let Some(domain) = domains::lookup(&job.resolved.domain) else {
        return Ok(None);
    };
    let hinge = Some(Surrogate::Hinge);
    let surrogate = if pred
        .iter()
        .any(|r| r.method == Method::Conseqopt && r.surrogate == hinge)
    {
        Surrogate::Hinge
    } else {
        Surrogate::Square
    };
    // env -> (level, element, cost) of the CONSEQOPT list, and the best cost.
    let mut lists: BTreeMap<u32, Vec<(u32, u32, f64)>> = BTreeMap::new();
    let mut best: BTreeMap<u32, f64> = BTreeMap::new();
    for r in pred.iter().filter(|r| r.split == Split::Test) {
        if r.method == Method::Conseqopt && r.surrogate == Some(surrogate) {
            lists
                .entry(r.env_id)
                .or_default()
                .push((r.level, r.element_id, r.cost));
        }
        if r.method == Method::Oracle {
            best.insert(r.env_id, r.cost);
        }
    }
    let mut solved_first = None;
    let mut helped: Vec<(f64, u32)> = Vec::new();
    for (e, l) in lists.iter_mut() {
        l.sort_by_key(|x| x.0);
        let b = best.get(e).copied().unwrap_or(0.0);
        let first = l.first().map_or(f64::INFINITY, |x| x.2) - b;
        let all = l.iter().map(|x| x.2).fold(f64::INFINITY, f64::min) - b;
        if first <= tol(e) && solved_first.is_none() && !trivial(e) {
            solved_first = Some(*e);
        } else if all < first {
            helped.push((first - all, *e));
        }
    }
    helped.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let chosen: Vec<u32> = solved_first
        .into_iter()
        .chain(helped.iter().map(|h| h.1))
        .take(count)
        .collect();
    let ids = sample.u32("env_id")?;
    let mut panels = Vec::new();
    let mut captions = Vec::new();
    for e in chosen {
        let row = ids
            .iter()
            .position(|&x| x == e)
            .ok_or_else(|| StageError(format!("env {e} not in sample")))?;
        let l = &lists[&e];
        let elements: Vec<u32> = l.iter().map(|x| x.1).collect();
        let Some(canvas) = domain.figure(
            &job.params["costs"],
            sample,
            library,
            row,
            &elements,
            job.resolved.seed,
        ) else {
            return Ok(None);
        };
        let canvas = canvas.map_err(|err| StageError(format!("figure of env {e}: {err}")))?;
        let b = best.get(&e).copied().unwrap_or(0.0);
        let losses: Vec<String> = l.iter().map(|x| format!("{:.3}", x.2 - b)).collect();
        let text = format!("env {e}: loss by level {}", losses.join(" / "));
        captions.push(text.clone());
        panels.push(
            plot::with_caption(&canvas, &text, 1, plot::CaptionPos::Bottom)
                .map_err(|err| StageError(format!("figure: {err}")))?,
        );
    }
    if panels.is_empty() {
        return Ok(None);
    }
    // Wide panels (one picture per level) stack one environment per row.
    let cols = if panels[0].width() > 700 {
        1
    } else {
        panels.len().min(3)
    };
    let grid = plot::panel_grid(&panels, cols, 8, Rgb::WHITE)
        .map_err(|e| StageError(format!("figure: {e}")))?;
    let caption = format!(
        "Test environments with the CONSEQOPT ({surrogate}) list: level 1 red, level 2 blue, level 3 green. {}.",
        captions.join("; ")
    );
    Ok(Some((plot::encode_png(&grid), caption)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(split: Split, loss: f64) -> MetricRow {
        MetricRow {
            method: Method::Conseqopt,
            surrogate: Some(Surrogate::Square),
            list_size: 1,
            split,
            mean_loss: loss,
            solved_fraction: 0.5,
            gap_remaining: 0.5,
            ci_low: loss / 2.0,
            ci_high: loss * 2.0,
            n: 10,
        }
    }

    fn metrics(rows: &[(Split, f64)]) -> Metrics {
        rows.iter()
            .map(|&(split, loss)| {
                let r = row(split, loss);
                ((r.method, r.surrogate, r.split, r.list_size), r)
            })
            .collect()
    }

    #[test]
    fn only_printed_losses_choose_scientific_notation() {
        // A training loss of 7e-8 (a level that nearly fits its training set) is not
        // printed, so the report stays at four decimals.
        let m = metrics(&[
            (Split::Train, 7e-8),
            (Split::Test, 0.12),
            (Split::Validation, 0.2),
        ]);
        assert!(!losses_scientific(&m, &[]));
        // A printed loss that would read 0.0000 switches it, on either split.
        for split in [Split::Test, Split::Validation] {
            let m = metrics(&[(Split::Train, 0.1), (split, 3e-6)]);
            assert!(losses_scientific(&m, &[]), "{split:?}");
        }
        // Exact zeros (the oracle) stay zeros.
        let m = metrics(&[(Split::Test, 0.0), (Split::Validation, 0.3)]);
        assert!(!losses_scientific(&m, &[]));
    }
}
