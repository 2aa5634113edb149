//! The `lp` command line: argument parsing, human output, exit codes.
//!
//! Exit codes: 0 success; 1 a stage failed or `lp verify` found corrupt
//! artifacts; 2 bad input (config, override, pipeline, usage). Everything here is
//! glue: the work is in `lp::pipeline` and `lp::stages`.

mod progress;
mod show;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};

use lp::pipeline::dag::{self, Dag};
use lp::pipeline::run;
use lp::pipeline::spec::{Config, Override, PipelineSpec};
use lp::pipeline::store::Store;
use lp::stages::Stages;

#[derive(Parser)]
#[command(
    name = "lp",
    version,
    about = "List-prediction experiments for motion planning, as cached YAML pipelines"
)]
pub struct Cli {
    /// Rayon worker threads for the stages (default: all cores).
    #[arg(short = 'j', long = "jobs", global = true)]
    jobs: Option<usize>,
    /// No progress output.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Project root holding artifacts/ and reports/ (default: the current directory).
    #[arg(long, global = true, value_name = "DIR")]
    root: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Clone)]
struct ConfigArgs {
    /// A config file, e.g. configs/heuristics.yaml.
    config: PathBuf,
    /// Override a param: --set train.lambdas=[0.1,1] (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a config's pipeline, computing only the stages whose artifacts are missing.
    Run(ConfigArgs),
    /// Show every stage's state (cached / stale / missing), key and path.
    Status {
        #[command(flatten)]
        args: ConfigArgs,
        /// Machine-readable output: {"stages": [{"stage", "key", "path", "state"}]}.
        #[arg(long)]
        json: bool,
    },
    /// Print the resolved stage graph.
    Dag(ConfigArgs),
    /// Print an artifact's provenance, schema and first rows.
    Show {
        /// A stage instance (costs, train_level@2) or a key prefix.
        target: String,
        /// The config that resolves a stage name to its key.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Which table of the artifact (default: all).
        #[arg(long)]
        table: Option<String>,
        /// Rows to print.
        #[arg(long, default_value_t = 10)]
        rows: usize,
    },
    /// Rebuild reports/<name>/ from cached artifacts.
    Report(ConfigArgs),
    /// Delete artifacts that no recorded run uses.
    Gc,
    /// Re-hash every artifact and name any whose bytes changed.
    Verify,
}

/// A failure, already worded; `code` is the exit code.
pub struct Failure {
    pub code: u8,
    pub message: String,
}

fn usage(message: impl ToString) -> Failure {
    Failure {
        code: 2,
        message: message.to_string(),
    }
}

fn failed(message: impl ToString) -> Failure {
    Failure {
        code: 1,
        message: message.to_string(),
    }
}

struct Project {
    root: PathBuf,
}

impl Project {
    fn store(&self) -> Result<Store, Failure> {
        Store::open(&self.root.join("artifacts")).map_err(failed)
    }

    fn reports(&self) -> PathBuf {
        self.root.join("reports")
    }

    fn resolve(&self, args: &ConfigArgs, registry: &Stages) -> Result<(Config, Dag), Failure> {
        let overrides = args
            .set
            .iter()
            .map(|s| Override::parse(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(usage)?;
        let cfg = Config::load(&args.config, &overrides).map_err(usage)?;
        let pipe_path = dag::find_pipeline(&cfg, &self.root).map_err(usage)?;
        let pipe = PipelineSpec::load(&pipe_path).map_err(usage)?;
        let dag = dag::resolve(&cfg, &pipe, registry, &self.root).map_err(usage)?;
        Ok((cfg, dag))
    }
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run_cli(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("lp: error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

fn threads(jobs: Option<usize>) -> Result<usize, Failure> {
    let n = match jobs {
        Some(0) => return Err(usage("-j must be at least 1")),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    // Ignore the error when a pool already exists (only in tests calling twice).
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    Ok(n)
}

fn run_cli(cli: Cli) -> Result<(), Failure> {
    let root = match &cli.root {
        Some(r) => r.clone(),
        None => std::env::current_dir().map_err(failed)?,
    };
    let project = Project { root };
    let registry = Stages::default();
    match cli.command {
        Command::Run(args) => cmd_run(&project, &registry, &args, cli.jobs, cli.quiet, false),
        Command::Report(args) => cmd_run(&project, &registry, &args, cli.jobs, cli.quiet, true),
        Command::Status { args, json } => cmd_status(&project, &registry, &args, json),
        Command::Dag(args) => {
            let (_, dag) = project.resolve(&args, &registry)?;
            print!("{}", dag.render());
            Ok(())
        }
        Command::Show {
            target,
            config,
            set,
            table,
            rows,
        } => {
            let store = project.store()?;
            let key = match config {
                Some(config) => {
                    let (_, dag) = project.resolve(&ConfigArgs { config, set }, &registry)?;
                    match dag.find(&target) {
                        Some(node) => node.key.clone(),
                        None => show::key_from_prefix(&store, &target)?,
                    }
                }
                None => show::key_from_prefix(&store, &target)?,
            };
            show::show(&store, &key, table.as_deref(), rows)
        }
        Command::Gc => {
            let store = project.store()?;
            let (n, bytes) = store.gc().map_err(failed)?;
            println!(
                "lp gc: removed {n} artifact(s), freed {:.1} MiB",
                bytes as f64 / 1048576.0
            );
            Ok(())
        }
        Command::Verify => cmd_verify(&project),
    }
}

fn cmd_run(
    project: &Project,
    registry: &Stages,
    args: &ConfigArgs,
    jobs: Option<usize>,
    quiet: bool,
    report_only: bool,
) -> Result<(), Failure> {
    let t0 = Instant::now();
    let (cfg, dag) = project.resolve(args, registry)?;
    let store = project.store()?;
    if report_only {
        // `lp report` rebuilds from cached artifacts: everything upstream must exist.
        let missing: Vec<&str> = dag
            .nodes
            .iter()
            .filter(|n| n.kind != "report" && !store.exists(&n.key))
            .map(|n| n.instance.as_str())
            .collect();
        if !missing.is_empty() {
            return Err(usage(format!(
                "not computed yet: {}; run `lp run {}` first",
                missing.join(", "),
                args.config.display()
            )));
        }
        // Force the report to be rebuilt and republished.
        let _ = std::fs::remove_file(project.reports().join(&cfg.name).join(".lp-key"));
    }
    let n_threads = threads(jobs)?;
    let reporter = progress::Reporter::new(quiet);
    let summary = run::run(
        &dag,
        &store,
        registry,
        &reporter,
        &cfg.path,
        &project.reports(),
        n_threads,
    )
    .map_err(failed)?;
    let secs = t0.elapsed().as_secs_f64();
    if summary.computed.is_empty() {
        println!(
            "lp: nothing to do, {} stages cached ({}, {:.0} ms)",
            summary.cached.len(),
            cfg.name,
            secs * 1000.0
        );
    } else {
        println!(
            "lp: computed {} stage(s), {} cached ({}, {:.1} s)",
            summary.computed.len(),
            summary.cached.len(),
            cfg.name,
            secs
        );
    }
    if let Some(p) = summary.published {
        println!("lp: report in {}", display_rel(&p, &project.root));
    }
    Ok(())
}

fn display_rel(p: &Path, root: &Path) -> String {
    p.strip_prefix(root).unwrap_or(p).display().to_string()
}

fn cmd_status(
    project: &Project,
    registry: &Stages,
    args: &ConfigArgs,
    json: bool,
) -> Result<(), Failure> {
    let (_, dag) = project.resolve(args, registry)?;
    let store = project.store()?;
    let last = store.read_run(&dag.resolved.name);
    let rows: Vec<(String, String, String, &str)> = dag
        .nodes
        .iter()
        .map(|n| {
            let path = display_rel(&store.object_dir(&n.key), &project.root);
            (
                n.instance.clone(),
                n.key.clone(),
                path,
                run::state(&store, last.as_ref(), n),
            )
        })
        .collect();
    if json {
        let v = serde_json::json!({
            "stages": rows.iter().map(|(s, k, p, st)| serde_json::json!({
                "stage": s, "key": k, "path": p, "state": st,
            })).collect::<Vec<_>>()
        });
        println!("{}", serde_json::to_string_pretty(&v).map_err(failed)?);
    } else {
        for (s, k, p, st) in rows {
            println!("{s:<16} {st:<8} {}  {p}", &k[..12]);
        }
    }
    Ok(())
}

fn cmd_verify(project: &Project) -> Result<(), Failure> {
    let store = project.store()?;
    let keys = store.keys().map_err(failed)?;
    let mut bad = Vec::new();
    for k in &keys {
        if let Err(e) = store.verify(k) {
            println!(
                "CORRUPT {}  {e}",
                display_rel(&store.object_dir(k), &project.root)
            );
            bad.push(k.clone());
        }
    }
    if bad.is_empty() {
        println!("lp verify: {} artifact(s), all intact", keys.len());
        Ok(())
    } else {
        Err(failed(format!(
            "{} of {} artifact(s) are corrupt; `lp run` moves them to artifacts/corrupt/ and recomputes them",
            bad.len(),
            keys.len()
        )))
    }
}
