//! `report`: the paper's tables, plots and figures, as files for `reports/<name>/`.
//!
//! Reads only cached artifacts (`evaluate`, plus `sample` and `library` for the
//! figures), so `lp report CONFIG` rebuilds it without recomputing anything.
//! Files: `results.md` (the paper's table with the baselines beside it, every
//! number with its bootstrap interval), `loss_vs_list_size.png` (test loss against
//! list size per method) and, when the domain draws, `figures.png` (a few test
//! environments with what the level-1/2/3 predictions do in them).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::rows::{LevelRow, ListPredictionRow, MetricRow, ReportRow};
use crate::domains;
use crate::learn::{Method, Split, Surrogate};
use crate::names::Named;
use crate::params::Params;
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};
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

/// Metrics by (method, surrogate, split, list size).
type Metrics = BTreeMap<(Method, Option<Surrogate>, Split, u32), MetricRow>;

fn read_metrics(t: &Table) -> Result<Metrics, StageError> {
    Ok(MetricRow::from_table(t)?
        .into_iter()
        .map(|r| ((r.method, r.surrogate, r.split, r.list_size), r))
        .collect())
}

fn cell(m: Option<&MetricRow>, f: impl Fn(&MetricRow) -> String) -> String {
    m.map_or("".into(), f)
}

fn loss_cell(m: &MetricRow) -> String {
    format!("{:.4} [{:.4}, {:.4}]", m.mean_loss, m.ci_low, m.ci_high)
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
        2
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["evaluate", "sample", "library", "costs"]
    }
    fn params(&self, resolved: &Resolved, _: Option<usize>) -> Value {
        json!({
            "report": resolved.section("report"),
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
                let _ = write!(row, " {} |", cell(get(m.0, m.1, Split::Test, k), loss_cell));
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
                        0 => loss_cell(v),
                        1 => format!("{:.3}", v.solved_fraction),
                        _ if v.gap_remaining.is_nan() => "n/a".into(),
                        _ => format!("{:.3}", v.gap_remaining),
                    });
                    let _ = write!(row, " {c} |");
                }
                let _ = writeln!(md, "{row}");
            }
        }

        if let Some(levels) = eval.table("levels") {
            let _ = writeln!(md, "\n## Lambda chosen per level (on validation)\n");
            let _ = writeln!(md, "| method | surrogate | level | marginals | lambda | validation loss | solver iterations | converged |\n|---|---|---|---|---|---|---|---|");
            for r in LevelRow::from_table(levels)? {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {:.4} | {} | {} |",
                    r.method,
                    r.surrogate.map_or("none", |s| s.as_str()),
                    r.level,
                    r.marginals,
                    r.lambda,
                    r.validation_loss,
                    r.iterations,
                    r.converged
                );
            }
        }

        let mut files = Vec::new();
        // Loss against list size, test split.
        let mut series = Vec::new();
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
                s.dashed = matches!(m.0, Method::Static | Method::Random | Method::Oracle);
                series.push(s);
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

        // Figures: environments the list solves better than its first level.
        if params.figures > 0 {
            let costs = job.input("costs")?.data();
            if let Some(fig) = figures(job, eval, sample, library, costs, params.figures)? {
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
            tables: vec![("data".into(), ReportRow::to_table(&rows)?)],
            files,
        })
    }
}

/// Draws up to `count` test environments with the CONSEQOPT (hinge, else the
/// first surrogate) list: first one solved at level 1 (among those where the
/// elements' costs differ: where every element costs the same, any list solves
/// it), then the ones where later levels helped most. Returns the PNG and a caption.
fn figures(
    job: &Job,
    eval: &crate::pipeline::stage::Artifact,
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
    let trivial = |e: &u32| {
        spread
            .get(e)
            .is_none_or(|&(lo, hi)| hi - lo <= crate::learn::SOLVED_TOL)
    };
    let Some(domain) = domains::lookup(&job.resolved.domain) else {
        return Ok(None);
    };
    let Some(pred) = eval.table("predictions") else {
        return Ok(None);
    };
    let pred = ListPredictionRow::from_table(pred)?;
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
        if first <= crate::learn::SOLVED_TOL && solved_first.is_none() && !trivial(e) {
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
