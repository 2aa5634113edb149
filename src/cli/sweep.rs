//! `lp run CONFIG --sweep KEY=V1,V2,...`: one normal run per point, then the sweep report.

use lp::learn::Split;
use lp::pipeline::spec::{key_path, paths_overlap, split_key};
use lp::stages::rows::MetricRow;
use lp::stages::Stages;
use lp::sweep;

use super::{cmd_run, executor, failed, usage, ConfigArgs, Failure, Project};

/// The most points a sweep may have (the product of its keys' value counts): far above
/// any study, and a bound on what is resolved before the first point runs.
const MAX_SWEEP_POINTS: usize = 10_000;

#[allow(clippy::too_many_arguments)]
pub fn cmd_sweep(
    project: &Project,
    registry: &Stages,
    args: &ConfigArgs,
    sweeps: &[String],
    exec_args: &executor::ExecutorArgs,
    jobs: Option<u64>,
    quiet: bool,
) -> Result<(), Failure> {
    let axes = sweeps
        .iter()
        .map(|s| sweep::parse_axis(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(usage)?;
    // The --set flags' keys (one that does not parse is refused when the config resolves).
    let sets: Vec<(&String, Vec<String>)> = args
        .set
        .iter()
        .filter_map(|s| Some((s, key_path(s)?)))
        .collect();
    for (i, a) in axes.iter().enumerate() {
        let a_path = split_key(&a.key);
        if axes[..i].iter().any(|b| b.key == a.key) {
            return Err(usage(format!("--sweep {}: the key is swept twice", a.key)));
        }
        if let Some(b) = axes[..i]
            .iter()
            .find(|b| paths_overlap(&split_key(&b.key), &a_path))
        {
            return Err(usage(format!(
                "--sweep {} and --sweep {} overlap (one is a mapping holding the other)",
                b.key, a.key
            )));
        }
        if a.key == "name" {
            return Err(usage(
                "--sweep name: each point is named after the config and its values; sweep another key",
            ));
        }
        if let Some((s, _)) = sets.iter().find(|(_, k)| *k == a_path) {
            return Err(usage(format!(
                "--sweep {}: the key is also given as --set {s}",
                a.key
            )));
        }
        if let Some((s, _)) = sets
            .iter()
            .find(|(_, k)| *k != ["name"] && paths_overlap(k, &a_path))
        {
            return Err(usage(format!(
                "--sweep {}: it overlaps --set {s} (one is a mapping holding the other)",
                a.key
            )));
        }
    }
    // In floating point, so that no product of counts overflows (exact to 2^53).
    let count: f64 = axes.iter().map(|a| a.values.len() as f64).product();
    if count > MAX_SWEEP_POINTS as f64 {
        let sizes: Vec<String> = axes.iter().map(|a| a.values.len().to_string()).collect();
        return Err(usage(format!(
            "--sweep: {count} points (values per key: {}) are more than the \
             {MAX_SWEEP_POINTS} a sweep may have",
            sizes.join(" x ")
        )));
    }
    let (base, _) = project.resolve(args, registry)?;
    let points = sweep::points(&axes);
    // Every point is resolved (and so checked) before anything runs.
    let mut runs = Vec::new();
    // What each point computes: two points that compute the same (`seed=1,0x1`,
    // `confidence=0.9,0.90`) would be one run counted twice in the sweep's statistics.
    let mut seen: std::collections::HashMap<String, String> = Default::default();
    for p in &points {
        let label = sweep::label(p);
        let shown: Vec<String> = p.iter().map(|(k, v)| format!("{k}={v}")).collect();
        // The points are named after the base name (a `--set name=x` included, which the
        // point's own name replaces).
        let mut set: Vec<String> = sets
            .iter()
            .filter(|(_, k)| *k != ["name"])
            .map(|(s, _)| (*s).clone())
            .collect();
        set.extend(shown.iter().cloned());
        let name = format!("{}.{label}", base.name);
        let most = lp::pipeline::spec::MAX_NAME_CHARS;
        if name.chars().count() > most {
            return Err(usage(format!(
                "--sweep point {}: its name would be {} characters long, more than the {most} \
                 a name may have (the config's name plus the point's values); give the config \
                 a shorter `name`",
                shown.join(" "),
                name.chars().count()
            )));
        }
        set.push(format!("name={name}"));
        let point = ConfigArgs {
            config: args.config.clone(),
            set,
        };
        let (_, dag) = project.resolve(&point, registry).map_err(|f| Failure {
            code: f.code,
            message: format!("--sweep point {}: {}", shown.join(" "), f.message),
        })?;
        // What the point computes: its stages' keys but the report's (which carries the
        // point's name); the pipeline and every param are in them.
        let same = dag
            .nodes
            .iter()
            .filter(|n| n.kind != "report")
            .map(|n| n.key.as_str())
            .collect::<Vec<_>>()
            .join(",");
        if let Some(other) = seen.get(&same) {
            return Err(usage(format!(
                "--sweep: the points {other} and {} compute the same artifacts (one run counted \
                 twice); give each value once",
                shown.join(" ")
            )));
        }
        // The statistics read every point's evaluate stage: a pipeline without one is
        // refused before any point runs.
        let Some(evaluate) = dag.nodes.iter().find(|n| n.kind == "evaluate") else {
            return Err(usage(format!(
                "--sweep point {}: the pipeline has no evaluate stage, whose test metrics a \
                 sweep summarises",
                shown.join(" ")
            )));
        };
        let evaluate = evaluate.key.clone();
        seen.insert(same, shown.join(" "));
        runs.push((label, point, evaluate));
    }
    for (i, (label, point, _)) in runs.iter().enumerate() {
        if !quiet {
            println!("lp: sweep point {}/{}: {label}", i + 1, runs.len());
        }
        cmd_run(project, registry, point, exec_args, jobs, quiet, false)?;
    }
    // The points' test metrics, from their evaluate artifacts.
    let store = project.store_read();
    let mut metrics = Vec::new();
    for (_, _, evaluate) in &runs {
        let art = store.load(evaluate).map_err(failed)?;
        metrics.push(MetricRow::from_table(art.data()).map_err(failed)?);
    }
    let labels: Vec<String> = runs.iter().map(|r| r.0.clone()).collect();
    let tables: Vec<(&str, Vec<sweep::SummaryRow>)> = sweep::METRICS
        .iter()
        .map(|&m| (m, sweep::summarise(&metrics, Split::Test, m)))
        .collect();
    let name = format!("{}.sweep", base.name);
    let chart = tables
        .iter()
        .find(|t| t.0 == "mean_loss")
        .map(|t| sweep::loss_chart(&base.name, labels.len(), &t.1))
        .transpose()
        .map_err(|e| failed(format!("sweep chart: {e}")))?
        .flatten();
    let md = sweep::markdown(&base.name, &labels, &tables, chart.is_some());
    let finite = |x: f64| x.is_finite().then_some(x);
    let json = serde_json::json!({
        "points": runs.iter().map(|(label, point, _)| serde_json::json!({
            "label": label,
            "name": format!("{}.{label}", base.name),
            "set": point.set,
        })).collect::<Vec<_>>(),
        "metrics": tables.iter().map(|(m, rows)| (m.to_string(), rows.iter().map(|r| serde_json::json!({
            "method": r.method.to_string(),
            "surrogate": r.surrogate.map(|s| s.to_string()),
            "list_size": r.list_size,
            "split": "test",
            "mean": finite(r.mean),
            "sd": finite(r.sd),
            "values": r.values.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        })).collect::<serde_json::Value>())).collect::<serde_json::Map<String, serde_json::Value>>(),
    });
    let reports = project.reports();
    let dir = reports.join(&name);
    let tmp = reports.join(format!(".tmp-{name}.{}", std::process::id()));
    let write = || -> std::io::Result<()> {
        std::fs::create_dir_all(&tmp)?;
        std::fs::write(tmp.join("results.md"), &md)?;
        if let Some(png) = &chart {
            std::fs::write(tmp.join(sweep::LOSS_CHART), png)?;
        }
        std::fs::write(
            tmp.join("data.json"),
            serde_json::to_string_pretty(&json).unwrap_or_default(),
        )?;
        if dir.exists() {
            std::fs::remove_dir_all(&dir)?;
        }
        std::fs::rename(&tmp, &dir)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_dir_all(&tmp);
        failed(format!("writing {}: {e}", dir.display()))
    })?;
    println!(
        "lp: sweep of {} points; report in {}",
        runs.len(),
        super::display_rel(&dir, &project.root)
    );
    Ok(())
}
