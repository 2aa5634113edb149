//! The `lp` command line: argument parsing, human output, exit codes.
//!
//! Exit codes: 0 success; 1 a stage failed or `lp verify` found corrupt
//! artifacts; 2 bad input (config, override, pipeline, usage). Everything here is
//! glue: the work is in `lp::pipeline` and `lp::stages`.

mod compare;
mod executor;
mod predict;
mod progress;
mod show;
mod sweep;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use clap::{Parser, Subcommand};

use lp::pipeline::dag::{self, Dag};
use lp::pipeline::run;
use lp::pipeline::spec::{Config, Override, PipelineSpec};
use lp::pipeline::stage::Registry;
use lp::pipeline::store::{KeepRuns, Store};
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
    jobs: Option<u64>,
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

#[derive(clap::Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Run one point per value (several --sweep: their product), each a normal run
    /// named CONFIG_NAME.KEY-VALUE, then a sweep report: --sweep seed=1,2,3.
    #[arg(long = "sweep", value_name = "KEY=V1,V2,...")]
    sweep: Vec<String>,
    #[command(flatten)]
    executor: executor::ExecutorArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Run a config's pipeline, computing only the stages whose artifacts are missing.
    Run(RunArgs),
    /// Show every stage's state (cached / stale / missing / corrupt / running), key and path.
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
    /// The trained list for new environments, from the cache (nothing is computed
    /// but their features).
    Predict(predict::PredictArgs),
    /// Test metrics of runs side by side, with paired bootstrap intervals of the
    /// differences to the first (Markdown; --json for scripts).
    Compare(compare::CompareArgs),
    /// Compute one shard of a sharded stage (run by an executor's tasks).
    #[command(hide = true)]
    Shard {
        /// The stage's job file (artifacts/shards/<key>/job.json).
        job: PathBuf,
        /// The shard index, 0-based.
        index: usize,
    },
    /// Delete artifacts that no recorded run (finished or in progress) uses.
    Gc {
        /// Which run records to keep first: `all` (every config and params ever
        /// run), or `latest` (the newest run of each config name; older records
        /// are dropped, and then their artifacts).
        #[arg(long, value_name = "all|latest", default_value = "all")]
        keep_runs: String,
    },
    /// Re-hash every artifact and name any whose bytes changed.
    Verify,
}

const MAX_THREADS_PER_CORE: usize = 8;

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
    /// The store, created if needed (for commands that write).
    fn store(&self) -> Result<Store, Failure> {
        Store::open(&self.root.join("artifacts")).map_err(failed)
    }

    /// The store as it is (for commands that only read: nothing is created).
    fn store_read(&self) -> Store {
        Store::at(&self.root.join("artifacts"))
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
        let cfg = Config::load(&args.config, &overrides, registry.sections()).map_err(usage)?;
        let pipe_path = dag::find_pipeline(&cfg, &self.root).map_err(usage)?;
        let pipe = PipelineSpec::load(&pipe_path).map_err(usage)?;
        let dag = dag::resolve(&cfg, &pipe, registry, &self.root).map_err(usage)?;
        Ok((cfg, dag))
    }
}

/// Where the last panic happened: the hook records it, the error message shows it.
static PANIC_AT: Mutex<Option<String>> = Mutex::new(None);

pub fn main() -> ExitCode {
    // A panic is a bug: lp reports it once, as an error naming the stage (see
    // `pipeline::run`) and the source location, instead of the default dump.
    std::panic::set_hook(Box::new(|info| {
        if let Some(l) = info.location() {
            *PANIC_AT.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(format!("{}:{}", l.file(), l.line()));
        }
    }));
    let cli = Cli::parse();
    let result = catch_unwind(AssertUnwindSafe(|| run_cli(cli))).unwrap_or_else(|payload| {
        let message = run::panic_message(payload.as_ref());
        // `lp show ... | head`: the reader left; end quietly as a Unix tool killed by
        // SIGPIPE would (status 128 + 13), not as a bug.
        if message.contains("failed printing to stdout") && message.contains("Broken pipe") {
            return Err(Failure {
                code: 141,
                message: String::new(),
            });
        }
        Err(failed(format!(
            "internal error (a bug in lp, please report it): {message}"
        )))
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            let at = PANIC_AT.lock().unwrap_or_else(|p| p.into_inner()).take();
            match at {
                Some(at) if f.message.contains("internal error") => {
                    eprintln!("lp: error: {} (at {at})", f.message)
                }
                _ if f.message.is_empty() => {}
                _ => eprintln!("lp: error: {}", f.message),
            }
            ExitCode::from(f.code)
        }
    }
}

/// Worker threads: `-j N`, at most [`MAX_THREADS_PER_CORE`] per core (more only
/// costs thread start-up and contention), default all cores.
fn threads(jobs: Option<u64>) -> Result<usize, Failure> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let max = MAX_THREADS_PER_CORE * cores;
    let n = match jobs {
        Some(0) => return Err(usage("-j must be at least 1")),
        Some(n) if n > max as u64 => {
            return Err(usage(format!(
                "-j {n}: at most {max} worker threads ({MAX_THREADS_PER_CORE} per core; this machine has {cores})"
            )))
        }
        Some(n) => n as usize,
        None => cores,
    };
    // Ignore the error when a pool already exists (only in tests calling twice).
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    Ok(n)
}

fn run_cli(cli: Cli) -> Result<(), Failure> {
    let root = match &cli.root {
        Some(r) if !r.is_dir() => {
            let what = if r.exists() {
                "not a directory"
            } else {
                "no such directory"
            };
            return Err(usage(format!(
                "--root {}: {what} (the project directory holding artifacts/ and reports/)",
                r.display()
            )));
        }
        Some(r) => r.clone(),
        None => std::env::current_dir().map_err(failed)?,
    };
    let project = Project { root };
    let registry = Stages::default();
    match cli.command {
        Command::Run(args) if !args.sweep.is_empty() => sweep::cmd_sweep(
            &project,
            &registry,
            &args.config,
            &args.sweep,
            &args.executor,
            cli.jobs,
            cli.quiet,
        ),
        Command::Run(args) => cmd_run(
            &project,
            &registry,
            &args.config,
            &args.executor,
            cli.jobs,
            cli.quiet,
            false,
        ),
        Command::Report(args) => cmd_run(
            &project,
            &registry,
            &args,
            &executor::ExecutorArgs::default(),
            cli.jobs,
            cli.quiet,
            true,
        ),
        Command::Compare(args) => compare::cmd_compare(&project, &registry, &args),
        Command::Predict(args) => {
            threads(cli.jobs)?;
            predict::cmd_predict(&project, &registry, &args)
        }
        Command::Shard { job, index } => cmd_shard(&project, &registry, &job, index, cli.jobs),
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
            let store = project.store_read();
            let key = match config {
                Some(config) => {
                    let (_, dag) = project.resolve(&ConfigArgs { config, set }, &registry)?;
                    let shard = match show::shard_target(&target) {
                        Some((name, i, n)) => match dag.find(name) {
                            Some(_) if i >= n => {
                                return Err(usage(format!(
                                    "{target}: there is no shard {i} of {n} (shards count from \
                                     0 to {})",
                                    n.saturating_sub(1)
                                )))
                            }
                            Some(node) => Some(lp::pipeline::shard::shard_key(&node.key, i, n)),
                            None => None,
                        },
                        None => None,
                    };
                    match (dag.find(&target), shard) {
                        (Some(node), _) => node.key.clone(),
                        (None, Some(key)) => key,
                        (None, None) => {
                            let names: Vec<String> =
                                dag.nodes.iter().map(|n| n.instance.clone()).collect();
                            show::key_from_prefix(&store, &target, Some(&names))?
                        }
                    }
                }
                None => show::key_from_prefix(&store, &target, None)?,
            };
            show::show(&store, &key, table.as_deref(), rows)
        }
        Command::Gc { keep_runs } => {
            let keep = match keep_runs.as_str() {
                "all" => KeepRuns::All,
                "latest" => KeepRuns::Latest,
                other => {
                    return Err(usage(format!(
                        "--keep-runs {other}: expected `all` or `latest`"
                    )))
                }
            };
            let store = project.store_read();
            let r = store.gc(keep).map_err(failed)?;
            println!(
                "lp gc: removed {} artifact(s), freed {:.1} MiB",
                r.removed,
                r.bytes as f64 / 1048576.0
            );
            if r.busy > 0 {
                println!(
                    "lp gc: left {} unused artifact(s) that another lp process holds",
                    r.busy
                );
            }
            if r.records_dropped > 0 {
                println!("lp gc: dropped {} run record(s)", r.records_dropped);
            }
            Ok(())
        }
        Command::Verify => cmd_verify(&project),
    }
}

fn cmd_run(
    project: &Project,
    registry: &Stages,
    args: &ConfigArgs,
    exec_args: &executor::ExecutorArgs,
    jobs: Option<u64>,
    quiet: bool,
    report_only: bool,
) -> Result<(), Failure> {
    let t0 = Instant::now();
    let (cfg, dag) = project.resolve(args, registry)?;
    let n_threads = threads(jobs)?;
    let exec = executor::executor(exec_args, &args.config, &args.set, &project.root)?;
    // The report is published under reports/: a file in its place would fail only after
    // every stage had run.
    let reports = project.reports();
    let has_report = dag.nodes.iter().any(|n| n.kind == "report");
    if has_report && reports.exists() && !reports.is_dir() {
        return Err(usage(format!(
            "{}: not a folder; lp publishes reports there (move the file away)",
            reports.display()
        )));
    }
    let store = project.store()?;
    if report_only {
        if !has_report {
            return Err(usage(format!(
                "{}: the pipeline `{}` has no report stage, so lp report has nothing to build",
                args.config.display(),
                cfg.pipeline
            )));
        }
        // `lp report` rebuilds from cached artifacts: everything upstream must exist.
        let missing: Vec<&str> = dag
            .nodes
            .iter()
            .filter(|n| n.kind != "report" && !store.exists(&n.key))
            .map(|n| n.instance.as_str())
            .collect();
        if !missing.is_empty() {
            return Err(usage(format!(
                "not computed yet: {}; run `{}` first",
                missing.join(", "),
                run_command(args)
            )));
        }
        // Force the report to be rebuilt and republished.
        let _ = std::fs::remove_file(project.reports().join(&cfg.name).join(".lp-key"));
    }
    let reporter = progress::Reporter::new(quiet);
    let summary = run::run(
        &dag,
        &store,
        registry,
        &reporter,
        (&cfg.path, &args.set),
        &project.reports(),
        n_threads,
        exec.as_ref(),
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

/// The `lp run` command line that computes what `args` names (its overrides included),
/// quoted for a POSIX shell so that it can be pasted: for the messages that suggest it.
fn run_command(args: &ConfigArgs) -> String {
    run_command_of(&args.config.display().to_string(), &args.set)
}

/// [`run_command`] of a config path and its `--set` overrides.
pub(crate) fn run_command_of(config: &str, set: &[String]) -> String {
    let word = |w: &str| {
        let plain = !w.is_empty()
            && w.chars()
                .all(|c| c.is_ascii_alphanumeric() || "_./=:,@+-%".contains(c));
        if plain {
            w.to_string()
        } else {
            lp::pipeline::slurm::quote(w)
        }
    };
    let mut s = format!("lp run {}", word(config));
    for o in set {
        s.push_str(&format!(" --set {}", word(o)));
    }
    s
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
    let store = project.store_read();
    let last = store.latest_run(&dag.resolved.name).map_err(failed)?;
    // Best effort: an unreadable registration folder only loses the `running` word.
    let running = store.running_keys().unwrap_or_default();
    let rows: Vec<(String, String, String, String)> = dag
        .nodes
        .iter()
        .map(|n| {
            let path = display_rel(&store.object_dir(&n.key), &project.root);
            let state = match run::state(&store, last.as_ref(), n) {
                s @ ("cached" | "corrupt") => s.to_string(),
                other => match (store.shards_done(&n.key), running.contains(&n.key)) {
                    (Some((done, of)), true) => format!("running ({done}/{of} shards)"),
                    (Some((done, of)), false) => format!("partial ({done}/{of} shards)"),
                    (None, true) => "running".to_string(),
                    (None, false) => other.to_string(),
                },
            };
            (n.instance.clone(), n.key.clone(), path, state)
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

/// `lp shard JOB INDEX`: one shard of a sharded stage, as an executor's task.
fn cmd_shard(
    project: &Project,
    registry: &Stages,
    job_file: &Path,
    index: usize,
    jobs: Option<u64>,
) -> Result<(), Failure> {
    let job = lp::pipeline::shard::read_job(job_file).map_err(usage)?;
    let root = Project {
        root: job.root.clone(),
    };
    // A task computes into the store its job was submitted from, never into a new one.
    let artifacts = root.root.join("artifacts");
    if !Store::is_at(&artifacts) {
        return Err(usage(format!(
            "{}: the job's root {} holds no store (no {}): was the store moved or deleted \
             after the job was submitted?",
            job_file.display(),
            root.root.display(),
            artifacts.display()
        )));
    }
    let (_, dag) = root.resolve(
        &ConfigArgs {
            config: job.config.clone(),
            set: job.sets.clone(),
        },
        registry,
    )?;
    let node = dag.find(&job.instance).ok_or_else(|| {
        usage(format!(
            "{}: the config has no stage {}",
            job_file.display(),
            job.instance
        ))
    })?;
    if node.key != job.stage_key {
        return Err(usage(format!(
            "{}: the config or its data changed since the job was submitted ({} is now {}, the job computes {})",
            job_file.display(),
            job.instance,
            &node.key[..12],
            progress::short(&job.stage_key)
        )));
    }
    let n_threads = threads(jobs)?;
    let store = root.store()?;
    let _ = project;
    let t0 = Instant::now();
    let computed = run::compute_shard(
        &dag,
        &job.instance,
        index,
        job.shards,
        &store,
        registry,
        n_threads,
    )
    .map_err(failed)?;
    println!(
        "lp shard: {} [{index}/{}] {} ({:.1} s)",
        job.instance,
        job.shards,
        if computed {
            "computed"
        } else {
            "was already there"
        },
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn cmd_verify(project: &Project) -> Result<(), Failure> {
    let store = project.store_read();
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
            "{} of {} artifact(s) are corrupt; `lp run` moves those its config computes to \
             artifacts/corrupt/ and recomputes them, and `lp gc` removes those no recorded run \
             uses",
            bad.len(),
            keys.len()
        )))
    }
}
