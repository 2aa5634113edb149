//! Sweeps (`lp run CONFIG --sweep KEY=V1,V2,...`): the points of a product of values, and
//! the summary of a metric over them. No IO.
//!
//! Why it is shaped this way: a point is nothing but a normal run with more `--set`
//! overrides (and its own `name`, so it has its own run record and report), so the cache
//! shares every artifact whose key a point does not change: a sweep over `train.lambdas`
//! recomputes no costs. This module only enumerates points (as Hydra's multirun does:
//! several keys give their product, the first key varying slowest) and summarises the
//! points' test metrics as mean and standard deviation beside the per-point values, and
//! draws the mean loss against list size with a band of one standard deviation
//! ([`loss_chart`]); the CLI writes the files.

use crate::learn::{Method, Split, Surrogate};
use crate::names::Named;
use crate::params::{cell_in, table_is_scientific};
use crate::plot::{self, LineChartSpec, PlotError, Point, Series};
use crate::stages::rows::MetricRow;
use crate::stages::{dashed, method_label};

/// One swept key and its values (YAML text, as `--set` takes them).
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

/// Parses `KEY=V1,V2,...`; commas inside `[...]`, `{...}` or quotes do not split
/// (`train.lambdas=[0.1,1],[10]` is two values).
pub fn parse_axis(s: &str) -> Result<Axis, String> {
    let (key, rest) = s
        .split_once('=')
        .ok_or_else(|| format!("--sweep {s}: expected KEY=V1,V2,..."))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(format!("--sweep {s}: empty key segment in `{key}`"));
    }
    let mut values = Vec::new();
    let (mut depth, mut quote, mut cur) = (0i32, None::<char>, String::new());
    for c in rest.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                values.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    values.push(cur);
    let values: Vec<String> = values.into_iter().map(|v| v.trim().to_string()).collect();
    if let Some(i) = values.iter().position(String::is_empty) {
        return Err(format!("--sweep {s}: value {} of `{key}` is empty", i + 1));
    }
    if depth != 0 || quote.is_some() {
        return Err(format!("--sweep {s}: unbalanced brackets or quotes"));
    }
    Ok(Axis {
        key: key.to_string(),
        values,
    })
}

/// Every point of the product of the axes, the first axis varying slowest; a point is
/// its `(key, value)` pairs in axis order.
pub fn points(axes: &[Axis]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((a.key.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    out
}

/// A point's label, usable in a config name: `seed-2`, `seed-2.train.lambdas-0.1_1`
/// (characters a name may not hold become `_`).
pub fn label(point: &[(String, String)]) -> String {
    point
        .iter()
        .map(|(k, v)| {
            let v: String = v
                .chars()
                .filter(|c| !c.is_whitespace())
                .map(|c| {
                    if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            format!("{k}-{}", v.trim_matches('_'))
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// A metric over the points: the mean, the sample standard deviation (n - 1; NaN for one
/// point) and each point's value (NaN where a point has no such row).
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryRow {
    pub method: Method,
    pub surrogate: Option<Surrogate>,
    pub list_size: u32,
    pub mean: f64,
    pub sd: f64,
    pub values: Vec<f64>,
}

/// Mean and sample standard deviation of the finite values.
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, f64::NAN);
    }
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// The metrics a sweep report summarises, by their `evaluate` column names.
pub const METRICS: &[&str] = &["mean_loss", "solved_fraction", "gap_remaining"];

fn metric(r: &MetricRow, name: &str) -> f64 {
    match name {
        "mean_loss" => r.mean_loss,
        "solved_fraction" => r.solved_fraction,
        "gap_remaining" => r.gap_remaining,
        _ => f64::NAN,
    }
}

/// One metric (a name of [`METRICS`]) on `split` per (method, surrogate, list size), over
/// the points' metrics (each point's `evaluate` rows), ordered by method, surrogate and
/// list size.
pub fn summarise(points: &[Vec<MetricRow>], split: Split, name: &str) -> Vec<SummaryRow> {
    let Some(first) = points.first() else {
        return Vec::new();
    };
    let mut rows: Vec<SummaryRow> = first
        .iter()
        .filter(|r| r.split == split)
        .map(|r| {
            let values: Vec<f64> = points
                .iter()
                .map(|p| {
                    p.iter()
                        .find(|q| {
                            q.split == split
                                && q.method == r.method
                                && q.surrogate == r.surrogate
                                && q.list_size == r.list_size
                        })
                        .map_or(f64::NAN, |q| metric(q, name))
                })
                .collect();
            let (mean, sd) = mean_sd(&values);
            SummaryRow {
                method: r.method,
                surrogate: r.surrogate,
                list_size: r.list_size,
                mean,
                sd,
                values,
            }
        })
        .collect();
    rows.sort_by_key(|r| (r.method, r.surrogate, r.list_size));
    rows
}

/// The sweep report's chart file, beside `results.md`.
pub const LOSS_CHART: &str = "loss_vs_list_size.png";

/// The sweep report's `loss_vs_list_size.png` (PNG bytes) from the `mean_loss` summary
/// ([`summarise`]): per method and surrogate, in the report's order and names, the test
/// mean loss against list size, the line at the mean over the points and a shaded band
/// of mean ± one sample standard deviation, clipped at 0 (a loss is never negative; no
/// band with one point). None when no row has a finite mean.
pub fn loss_chart(
    name: &str,
    n_points: usize,
    rows: &[SummaryRow],
) -> Result<Option<Vec<u8>>, PlotError> {
    let mut keys: Vec<(usize, Method, Option<Surrogate>, &str)> = Vec::new();
    for r in rows {
        let (i, label) = method_label(r.method, r.surrogate).unwrap_or((usize::MAX, ""));
        if !keys.iter().any(|k| (k.1, k.2) == (r.method, r.surrogate)) {
            keys.push((i, r.method, r.surrogate, label));
        }
    }
    keys.sort_by_key(|k| (k.0, k.1, k.2));
    let mut series = Vec::new();
    for (_, m, s, label) in keys {
        let mut points: Vec<Point> = rows
            .iter()
            .filter(|r| (r.method, r.surrogate) == (m, s) && r.mean.is_finite())
            .map(|r| Point {
                x: r.list_size as f64,
                y: r.mean,
                ci: r
                    .sd
                    .is_finite()
                    .then_some(((r.mean - r.sd).max(0.0), r.mean + r.sd)),
            })
            .collect();
        if points.is_empty() {
            continue;
        }
        points.sort_by(|a, b| a.x.total_cmp(&b.x));
        let label = if label.is_empty() {
            format!("{m} {}", s.map_or("", |s| s.as_str()))
        } else {
            label.to_string()
        };
        let mut ser = Series::new(label.trim(), points);
        ser.dashed = dashed(m);
        ser.band = true;
        series.push(ser);
    }
    if series.is_empty() {
        return Ok(None);
    }
    let band = if n_points >= 2 {
        "band: mean ± 1 sd".to_string()
    } else {
        "one point, no band".to_string()
    };
    let spec = LineChartSpec {
        title: format!(
            "Sweep {name}: test loss against list size, mean over {n_points} points ({band})"
        ),
        x_label: "list size B".into(),
        y_label: "mean test loss (eq. 9)".into(),
        series,
        ..Default::default()
    };
    Ok(Some(plot::encode_png(&plot::line_chart(&spec)?)))
}

/// The sweep report: the chart (when `chart`, [`LOSS_CHART`] beside it) and per metric
/// one Markdown table of the test values, mean ± sd beside each point's value.
pub fn markdown(
    name: &str,
    labels: &[String],
    tables: &[(&str, Vec<SummaryRow>)],
    chart: bool,
) -> String {
    let mut s = format!(
        "# Sweep {name}: test metrics over {} points\n\nmean ± standard deviation over the points (n - 1), then each point's value.\n",
        labels.len()
    );
    if chart {
        s.push_str(&format!(
            "\nTest mean loss against list size: the line is the mean over the {} points, the shaded band mean ± one sample standard deviation, clipped at 0 (none with one point).\n\n![test loss against list size, mean ± sd over the points]({LOSS_CHART})\n",
            labels.len()
        ));
    }
    for (metric, rows) in tables {
        s.push_str(&format!(
            "\n## {metric}\n\n| method | surrogate | list size | mean ± sd |"
        ));
        for l in labels {
            s.push_str(&format!(" {l} |"));
        }
        s.push_str("\n|---|---|---|---|");
        s.push_str(&"---|".repeat(labels.len()));
        s.push('\n');
        // One format for the table's numbers: scientific where any needs it.
        let sci = table_is_scientific(
            rows.iter()
                .flat_map(|r| [r.mean, r.sd].into_iter().chain(r.values.iter().copied())),
            4,
        );
        for r in rows {
            s.push_str(&format!(
                "| {} | {} | {} | {} ± {} |",
                r.method,
                r.surrogate.map_or("none", |s| s.as_str()),
                r.list_size,
                cell_in(r.mean, 4, false, sci),
                cell_in(r.sd, 4, false, sci)
            ));
            for v in &r.values {
                s.push_str(&format!(" {} |", cell_in(*v, 4, false, sci)));
            }
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_points_labels_and_stats() {
        let a = parse_axis("train.lambdas=[0.1,1], [10]").unwrap();
        assert_eq!(a.values, vec!["[0.1,1]", "[10]"]);
        let b = parse_axis("seed=1,2,3").unwrap();
        let p = points(&[b.clone(), a]);
        assert_eq!(p.len(), 6);
        assert_eq!(p[1][0].1, "1");
        assert_eq!(p[1][1].1, "[10]");
        assert_eq!(label(&p[0]), "seed-1.train.lambdas-0.1_1");
        assert!(parse_axis("seed").is_err());
        assert!(parse_axis("seed=1,,2")
            .unwrap_err()
            .contains("value 2 of `seed` is empty"));
        assert!(parse_axis("x=[1,2").unwrap_err().contains("unbalanced"));
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!((m, sd), (2.0, 1.0));
        assert!(mean_sd(&[1.0]).1.is_nan());
    }

    #[test]
    fn the_chart_draws_what_has_a_mean_and_says_when_it_is_empty() {
        let row = |method, surrogate, list_size, mean: f64, sd: f64| SummaryRow {
            method,
            surrogate,
            list_size,
            mean,
            sd,
            values: vec![mean - sd, mean + sd],
        };
        let mut rows = Vec::new();
        for k in 1..=3 {
            let k1 = k as f64;
            rows.push(row(Method::Static, None, k, 0.3 / k1, 0.1));
            rows.push(row(
                Method::Conseqopt,
                Some(Surrogate::Hinge),
                k,
                0.2 / k1,
                0.3,
            ));
        }
        let png = loss_chart("t", 2, &rows).unwrap().unwrap();
        let mut reader = ::png::Decoder::new(std::io::Cursor::new(&png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let frame = reader.next_frame(&mut buf).unwrap();
        assert_eq!((frame.width, frame.height), (800, 500));
        // A series without a mean draws as if it were absent, and a present one draws.
        let without: Vec<SummaryRow> = rows
            .iter()
            .filter(|r| r.method != Method::Static)
            .cloned()
            .collect();
        let mut partial = rows.clone();
        for r in partial.iter_mut().filter(|r| r.method == Method::Static) {
            r.mean = f64::NAN;
        }
        let drawn = loss_chart("t", 2, &without).unwrap().unwrap();
        assert_eq!(loss_chart("t", 2, &partial).unwrap().unwrap(), drawn);
        assert_ne!(png, drawn);
        // Rows without a mean are left out; with none at all there is no chart.
        for r in &mut rows {
            r.mean = f64::NAN;
        }
        assert_eq!(loss_chart("t", 2, &rows), Ok(None));
    }
}
