//! `lp compare CONFIG_OR_RUN...`: test metrics side by side, with paired bootstrap
//! intervals of the differences to the first. Glue over `lp::compare`.

use std::path::Path;

use lp::compare;
use lp::names::Named;
use lp::pipeline::store::Store;
use lp::stages::Stages;

use super::{failed, usage, ConfigArgs, Failure, Project};

#[derive(clap::Args, Clone)]
pub struct CompareArgs {
    /// Config files, names of recorded runs (the latest run of that name), or
    /// `NAME.sweep` (every point of a sweep); at least two columns in all.
    #[arg(required = true)]
    pub targets: Vec<String>,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
    /// Compare runs whose test environments differ (means only, no paired interval).
    #[arg(long)]
    pub unpaired: bool,
    /// Bootstrap resamples of the paired intervals.
    #[arg(long, default_value_t = 1000)]
    pub bootstrap: usize,
    /// Confidence of the intervals.
    #[arg(long, default_value_t = 0.95)]
    pub confidence: f64,
}

/// One column: a label and the keys of its evaluate, sample, split and costs artifacts.
struct Col {
    label: String,
    what: String,
    evaluate: String,
    sample: String,
    split: String,
    costs: String,
}

fn key_of(stages: &[(String, String)], instance: &str) -> Option<String> {
    stages
        .iter()
        .find(|(i, _)| i == instance)
        .map(|(_, k)| k.clone())
}

fn columns(
    project: &Project,
    registry: &Stages,
    store: &Store,
    target: &str,
) -> Result<Vec<Col>, Failure> {
    let path = Path::new(target);
    if path.is_file() {
        let (cfg, dag) = project.resolve(
            &ConfigArgs {
                config: path.to_path_buf(),
                set: Vec::new(),
            },
            registry,
        )?;
        let stages: Vec<(String, String)> = dag
            .nodes
            .iter()
            .map(|n| (n.instance.clone(), n.key.clone()))
            .collect();
        let get = |i: &str| {
            key_of(&stages, i)
                .ok_or_else(|| usage(format!("{target}: the pipeline has no {i} stage")))
        };
        return Ok(vec![Col {
            label: cfg.name.clone(),
            what: format!("`{}`", super::run_command_of(target, &[])),
            evaluate: get("evaluate")?,
            sample: get("sample")?,
            split: get("split")?,
            costs: get("costs")?,
        }]);
    }
    if target.ends_with(".sweep") {
        let data = project.reports().join(target).join("data.json");
        let text = match std::fs::read_to_string(&data) {
            Ok(text) => Some(text),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            // There, but unreadable (a folder, not UTF-8, no permission): said as such.
            Err(e) => {
                return Err(usage(format!(
                    "{}: cannot read the sweep's points: {e}",
                    data.display()
                )))
            }
        };
        if let Some(text) = text {
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| usage(format!("{}: {e}", data.display())))?;
            let names: Vec<String> = v["points"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|p| p["name"].as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default();
            if names.is_empty() {
                return Err(usage(format!("{}: no sweep points", data.display())));
            }
            // A sweep's points are recorded runs, looked up as runs only (a hand-edited
            // file naming a sweep must not recurse).
            return names.iter().map(|n| run_column(store, n)).collect();
        }
    }
    Ok(vec![run_column(store, target)?])
}

/// The column of the latest recorded run named `target`.
fn run_column(store: &Store, target: &str) -> Result<Col, Failure> {
    let rec = store.latest_run(target).map_err(failed)?.ok_or_else(|| {
        usage(format!(
            "{target}: neither a config file nor the name of a recorded run (artifacts/runs/), \
             nor a sweep with a report (reports/NAME.sweep/)"
        ))
    })?;
    let get = |i: &str| {
        key_of(&rec.stages, i)
            .ok_or_else(|| usage(format!("{target}: the run record has no {i} stage")))
    };
    Ok(Col {
        label: target.to_string(),
        what: match &rec.set {
            Some(set) => format!("`{}`", super::run_command_of(&rec.config, set)),
            // An older record: its overrides were not kept.
            None => format!(
                "`{}` with the `--set` values it was run with (this record predates \
                 their keeping)",
                super::run_command_of(&rec.config, &[])
            ),
        },
        evaluate: get("evaluate")?,
        sample: get("sample")?,
        split: get("split")?,
        costs: get("costs")?,
    })
}

/// The test environments as a paired comparison needs them the same: their ids, and every
/// element's cost there (the costs table's test rows, in its order). Features are not part
/// of it: a feature ablation compares the same environments.
#[derive(PartialEq)]
struct TestEnvs {
    ids: std::collections::BTreeSet<u32>,
    costs: Vec<(u32, u32, f64)>,
}

fn test_envs(store: &Store, col: &Col) -> Result<TestEnvs, Failure> {
    let split = store.load(&col.split).map_err(failed)?;
    let costs = store.load(&col.costs).map_err(failed)?;
    let s = split.data();
    let (ids, labels) = (
        s.u32("env_id").map_err(failed)?,
        s.str("split").map_err(failed)?,
    );
    let ids: std::collections::BTreeSet<u32> = ids
        .iter()
        .zip(labels)
        .filter(|(_, l)| l.as_str() == "test")
        .map(|(&i, _)| i)
        .collect();
    let t = costs.data();
    let (env, element, cost) = (
        t.u32("env_id").map_err(failed)?,
        t.u32("element_id").map_err(failed)?,
        t.f64("cost").map_err(failed)?,
    );
    let costs = (0..t.n_rows())
        .filter(|&r| ids.contains(&env[r]))
        .map(|r| (env[r], element[r], cost[r]))
        .collect();
    Ok(TestEnvs { ids, costs })
}

pub fn cmd_compare(
    project: &Project,
    registry: &Stages,
    args: &CompareArgs,
) -> Result<(), Failure> {
    if !(args.confidence > 0.0 && args.confidence < 1.0) {
        return Err(usage(format!(
            "--confidence must be in (0, 1), got {}",
            args.confidence
        )));
    }
    if args.bootstrap == 0 {
        return Err(usage("--bootstrap must be at least 1"));
    }
    let most = lp::stages::MAX_BOOTSTRAP;
    if args.bootstrap > most {
        return Err(usage(format!(
            "--bootstrap must be at most {most}, got {}",
            args.bootstrap
        )));
    }
    let store = project.store_read();
    let mut cols = Vec::new();
    for t in &args.targets {
        cols.extend(columns(project, registry, &store, t)?);
    }
    if cols.len() < 2 {
        return Err(usage("lp compare needs at least two runs to compare"));
    }
    for c in &cols {
        for k in [&c.evaluate, &c.sample, &c.split, &c.costs] {
            if !store.exists(k) {
                return Err(usage(format!(
                    "{}: its artifacts are not in the cache; {} computes them",
                    c.label, c.what
                )));
            }
        }
    }
    let first_envs = test_envs(&store, &cols[0])?;
    let mut paired = true;
    // Each run's number of test environments, in the order of the columns.
    let mut counts = vec![first_envs.ids.len()];
    for c in &cols[1..] {
        // The same environments; or, where a sample also holds features (imported data),
        // the same test environments with the same costs.
        if c.sample == cols[0].sample && c.split == cols[0].split {
            counts.push(counts[0]);
            continue;
        }
        let envs = test_envs(&store, c)?;
        counts.push(envs.ids.len());
        if envs != first_envs {
            if !args.unpaired {
                return Err(usage(format!(
                    "{} and {} have different test environments (another seed, size or sample; \
                     for imported data, other environments or costs): a paired comparison needs \
                     the same ones; pass --unpaired to compare the means without pairing",
                    cols[0].label, c.label
                )));
            }
            paired = false;
        }
    }
    let mut runs = Vec::new();
    for c in &cols {
        let art = store.load(&c.evaluate).map_err(failed)?;
        let preds = art
            .table("predictions")
            .ok_or_else(|| failed(format!("{}: evaluate has no predictions table", c.label)))?;
        runs.push(compare::run_losses(preds).map_err(|e| failed(format!("{}: {e}", c.label)))?);
    }
    let rows = compare::compare(&runs, paired, args.bootstrap, args.confidence);
    let labels: Vec<String> = cols.iter().map(|c| c.label.clone()).collect();
    let text = if args.json {
        let finite = |x: f64| x.is_finite().then_some(x);
        let v = serde_json::json!({
            "runs": labels,
            "paired": paired,
            "split": "test",
            "metric": "mean_loss",
            "confidence": args.confidence,
            "rows": rows.iter().map(|r| serde_json::json!({
                "method": r.key.0.as_str(),
                "surrogate": r.key.1.map(|s| s.as_str()),
                "list_size": r.key.2,
                "mean_loss": r.means.iter().map(|&m| finite(m)).collect::<Vec<_>>(),
                "diff": r.diffs.iter().map(|d| serde_json::json!({
                    "diff": finite(d.diff),
                    "ci_low": d.ci.map(|c| c.0),
                    "ci_high": d.ci.map(|c| c.1),
                })).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        });
        serde_json::to_string_pretty(&v).map_err(failed)? + "\n"
    } else {
        let envs = if paired {
            format!("{} environments, shared", counts[0])
        } else {
            let counts: Vec<String> = counts.iter().map(usize::to_string).collect();
            format!(
                "{} environments; test sets differ: unpaired",
                counts.join(" / ")
            )
        };
        format!(
            "Test mean loss ({envs}).\n\n{}",
            compare::markdown(&labels, &rows, paired, args.confidence)
        )
    };
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(failed(e)),
        _ => Ok(()),
    }
}
