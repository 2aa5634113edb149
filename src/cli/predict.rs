//! `lp predict CONFIG --env FILE [--json | --out FILE.parquet]`: glue over `lp::predict`.

use std::path::PathBuf;

use lp::learn::{Method, Surrogate};
use lp::names::Named;
use lp::predict::{PredictError, Predictor};
use lp::stages::Stages;

use super::{failed, run_command, usage, ConfigArgs, Failure, Project};

#[derive(clap::Args, Clone)]
pub struct PredictArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The environments: YAML or JSON (one mapping, or a list), CSV or Parquet (one row
    /// each); the sample stage's own Parquet table, or any subset of its rows, works too.
    #[arg(long, value_name = "FILE")]
    pub env: PathBuf,
    /// Machine-readable output: {"rows": [{env_id, method, surrogate, level, element_id,
    /// score, name, <element columns>}]}.
    #[arg(long, conflicts_with = "out")]
    pub json: bool,
    /// Write the rows to a Parquet file instead of printing them.
    #[arg(long, value_name = "FILE.parquet")]
    pub out: Option<PathBuf>,
    /// The learned method whose list to give: conseqopt, loss_regression, appended, or all.
    #[arg(long, default_value = "conseqopt")]
    pub method: String,
    /// Only this surrogate's list (hinge or square; default: every surrogate trained).
    #[arg(long)]
    pub surrogate: Option<String>,
}

/// Whether two paths name one existing file.
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

pub fn cmd_predict(
    project: &Project,
    registry: &Stages,
    args: &PredictArgs,
) -> Result<(), Failure> {
    let (cfg, dag) = project.resolve(&args.config, registry)?;
    // The trained lists' methods (the baselines are not scorers to predict with).
    const TRAINED: &str = "conseqopt, loss_regression, appended or all";
    let method = match args.method.as_str() {
        "all" => None,
        m => match Method::parse(m) {
            Some(Method::Static | Method::Random | Method::Oracle) => {
                return Err(usage(format!(
                    "--method {m}: a baseline, not a trained list to predict with; \
                     --method takes {TRAINED}"
                )))
            }
            Some(method) => Some(method),
            None => {
                return Err(usage(format!(
                    "--method: unknown method `{m}` (expected {TRAINED})"
                )))
            }
        },
    };
    let surrogate = args
        .surrogate
        .as_deref()
        .map(|s| Surrogate::parse_or_explain(s).map_err(|e| usage(format!("--surrogate: {e}"))))
        .transpose()?;
    if let Some(out) = &args.out {
        if out.extension().and_then(|e| e.to_str()) != Some("parquet") {
            return Err(usage(format!(
                "--out {}: the file must end in .parquet",
                out.display()
            )));
        }
        if out.is_dir() {
            return Err(usage(format!(
                "--out {} is a folder; name the Parquet file to write",
                out.display()
            )));
        }
        if same_file(out, &args.env) {
            return Err(usage(format!(
                "--out {} is the --env file: writing the predictions would overwrite the \
                 environments; choose another --out",
                out.display()
            )));
        }
        if out
            .parent()
            .is_some_and(|d| !d.as_os_str().is_empty() && !d.is_dir())
        {
            return Err(usage(format!(
                "--out {}: no such folder {}",
                out.display(),
                out.parent()
                    .map(|d| d.display().to_string())
                    .unwrap_or_default()
            )));
        }
        // The store's files are written by lp alone: a prediction written over one would
        // leave a corrupt artifact behind.
        let parent = match out.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if let (Ok(dir), Ok(store)) = (
            std::fs::canonicalize(&parent),
            std::fs::canonicalize(project.root.join("artifacts")),
        ) {
            if dir.starts_with(&store) {
                return Err(usage(format!(
                    "--out {}: inside the store ({}), whose files only lp writes; choose a \
                     path outside artifacts/",
                    out.display(),
                    store.display()
                )));
            }
        }
    }
    let env_name = args.env.display().to_string();
    let bytes = lp::pipeline::read_input_file(&args.env, lp::pipeline::MAX_INPUT_FILE_BYTES)
        .map_err(|e| usage(format!("--env {env_name}: cannot read the file: {e}")))?;
    let store = project.store_read();
    let predictor = Predictor::load(&store, &dag).map_err(|e| match e {
        PredictError::Missing(which) => usage(format!(
            "{}: {} {} not in the cache; `{}` computes {}",
            args.config.config.display(),
            which.join(", "),
            if which.len() == 1 { "is" } else { "are" },
            run_command(&args.config),
            if which.len() == 1 { "it" } else { "them" },
        )),
        PredictError::Pipeline(why) => usage(format!(
            "{}: {why} (pipeline `{}`), so it has no list to predict with",
            args.config.config.display(),
            cfg.pipeline
        )),
        e => failed(e),
    })?;
    let learned: Vec<String> = predictor
        .list
        .methods
        .iter()
        .map(|m| {
            format!(
                "{}/{}",
                m.method,
                m.surrogate.map_or("none", |s| s.as_str())
            )
        })
        .collect();
    // Only the lists asked for are scored: another's overflow does not stop this one's.
    let mut predictor = predictor;
    predictor.list.methods.retain(|m| {
        method.is_none_or(|x| m.method == x) && surrogate.is_none_or(|s| m.surrogate == Some(s))
    });
    if predictor.list.methods.is_empty() {
        return Err(usage(format!(
            "no trained list is {}{} (trained: {})",
            args.method,
            args.surrogate
                .as_deref()
                .map_or(String::new(), |s| format!("/{s}")),
            learned.join(", ")
        )));
    }
    let records = lp::predict::decode(&env_name, bytes).map_err(usage)?;
    let envs = predictor.env_table(&records).map_err(usage)?;
    let rows = predictor
        .predict(&envs)
        .map_err(|e| usage(format!("{env_name}: {e}")))?;
    let table = predictor.output_table(&rows).map_err(failed)?;
    if let Some(out) = &args.out {
        let meta = vec![
            ("lp.stage".to_string(), "predict".to_string()),
            (
                "lp.inputs".to_string(),
                serde_json::to_string(&predictor.keys).unwrap_or_default(),
            ),
            ("lp.env_file".to_string(), env_name.clone()),
            (
                "lp.lp_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            ("lp.rows".to_string(), table.n_rows().to_string()),
        ];
        let bytes = lp::io::write_parquet(&table, &meta).map_err(failed)?;
        let tmp = out.with_extension(format!("parquet.tmp-{}", std::process::id()));
        std::fs::write(&tmp, &bytes)
            .and_then(|_| std::fs::rename(&tmp, out))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                failed(format!("--out {}: {e}", out.display()))
            })?;
        eprintln!(
            "lp predict: {} rows ({} environments) -> {}",
            table.n_rows(),
            envs.n_rows(),
            out.display()
        );
    } else {
        // Printed through one handle; a closed pipe (`| head`) ends the output quietly.
        let mut text = String::new();
        if args.json {
            let v = serde_json::json!({ "rows": lp::predict::table_records(&table) });
            text = serde_json::to_string_pretty(&v).map_err(failed)? + "\n";
        } else {
            let names = table.str("name").ok();
            // Imported data whose element ids are not 0..L-1: the file's id beside lp's.
            let source = table.i64("source_element").ok().filter(|s| {
                rows.iter()
                    .zip(*s)
                    .any(|(r, &j)| i64::from(r.element_id) != j)
            });
            let source_head = if source.is_some() {
                "  source_element"
            } else {
                ""
            };
            text.push_str(&format!(
                "{:>8}  {:<16} {:<9} {:>5}  {:>10}{source_head}  {:<24} {:>12}\n",
                "env_id", "method", "surrogate", "level", "element_id", "name", "score"
            ));
            for (i, r) in rows.iter().enumerate() {
                let source_cell = source.map_or(String::new(), |s| format!("  {:>14}", s[i]));
                text.push_str(&format!(
                    "{:>8}  {:<16} {:<9} {:>5}  {:>10}{source_cell}  {:<24} {:>12.6}\n",
                    r.env_id,
                    r.method.as_str(),
                    r.surrogate.map_or("none", |s| s.as_str()),
                    r.level,
                    r.element_id,
                    names.map_or("", |n| n[i].as_str()),
                    r.score
                ));
            }
        }
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(failed(e)),
            _ => {}
        }
    }
    Ok(())
}
