//! Executor settings: where shardable stages run. Never part of an artifact's key.
//!
//! Each setting comes from, in order of precedence: the command line (`--executor`,
//! `--shards`, `--partition`, `--time-limit`, `--mem`, `--cpus-per-task`,
//! `--sbatch-arg`), the environment (`LP_EXECUTOR`, `LP_SHARDS`, `LP_PARTITION`,
//! `LP_TIME_LIMIT`, `LP_MEM`, `LP_CPUS_PER_TASK`, `LP_SBATCH_ARGS` split on spaces,
//! `LP_RETRIES`), then the file `$XDG_CONFIG_HOME/lp/executor.yaml` (default
//! `~/.config/lp/executor.yaml`), whose keys are `executor`, `shards`, `partition`,
//! `time_limit`, `mem`, `cpus_per_task`, `sbatch_args` (a list), `retries`, `poll_s`,
//! `command_timeout_s`. The Slurm flags are refused under the local executor (they would
//! be ignored); the same settings in the environment or the file are not, since they are
//! there for the runs that do use Slurm.

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;

use lp::pipeline::executor::{Executor, Local};
use lp::pipeline::slurm::{Slurm, SlurmSettings};

use super::{usage, Failure};

/// The executor flags of `lp run` and `lp report`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ExecutorArgs {
    /// Where shardable stages (costs, features) run: `local` (here, default) or `slurm`
    /// (one job array per stage). Also LP_EXECUTOR or ~/.config/lp/executor.yaml.
    #[arg(long, value_name = "local|slurm")]
    executor: Option<String>,
    /// Shards per shardable stage (slurm: default 4; local: default 1, the stage whole).
    #[arg(long, value_name = "N")]
    shards: Option<usize>,
    /// sbatch --partition.
    #[arg(long)]
    partition: Option<String>,
    /// sbatch --time, e.g. 30:00.
    #[arg(long)]
    time_limit: Option<String>,
    /// sbatch --mem, e.g. 2G.
    #[arg(long)]
    mem: Option<String>,
    /// sbatch --cpus-per-task (and each task's -j).
    #[arg(long)]
    cpus_per_task: Option<usize>,
    /// A further sbatch flag, e.g. --sbatch-arg=--qos=short (repeatable).
    #[arg(long = "sbatch-arg", value_name = "FLAG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

impl ExecutorArgs {
    /// The first Slurm-only flag given (they mean nothing to the local executor).
    fn slurm_flag(&self) -> Option<&'static str> {
        [
            (self.partition.is_some(), "--partition"),
            (self.time_limit.is_some(), "--time-limit"),
            (self.mem.is_some(), "--mem"),
            (self.cpus_per_task.is_some(), "--cpus-per-task"),
            (!self.sbatch_args.is_empty(), "--sbatch-arg"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

#[derive(Deserialize, Default, Debug)]
#[serde(deny_unknown_fields)]
struct FileSettings {
    executor: Option<String>,
    shards: Option<usize>,
    partition: Option<String>,
    time_limit: Option<String>,
    mem: Option<String>,
    cpus_per_task: Option<usize>,
    sbatch_args: Option<Vec<String>>,
    retries: Option<usize>,
    poll_s: Option<f64>,
    command_timeout_s: Option<f64>,
}

/// The bounds of `poll_s`: often enough to notice a finished task within the hour, and
/// not so often that `squeue` is polled in a busy loop.
const MIN_POLL_S: f64 = 0.01;
const MAX_POLL_S: f64 = 3600.0;

/// The bounds of `command_timeout_s`, how long one `sbatch` or `squeue` may take.
const MIN_COMMAND_TIMEOUT_S: f64 = 0.1;
const MAX_COMMAND_TIMEOUT_S: f64 = 3600.0;

/// The most resubmissions of a failed task (`retries`, `LP_RETRIES`).
const MAX_RETRIES: usize = 100;

fn settings_file() -> Option<PathBuf> {
    // The XDG base directory rules: an empty or relative XDG_CONFIG_HOME is ignored.
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("lp").join("executor.yaml"))
}

fn env(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.is_empty())
}

fn env_num<T: std::str::FromStr>(name: &str) -> Result<Option<T>, Failure> {
    match env(name) {
        None => Ok(None),
        Some(v) => v
            .parse()
            .map(Some)
            .map_err(|_| usage(format!("{name}={v}: not a number"))),
    }
}

/// A count and where it came from, for the messages: the flag (`flag`, named
/// `flag_name`), else the environment variable `var`, else the settings file's `key`.
fn sourced(
    (flag, flag_name): (Option<usize>, &str),
    var: &str,
    (file, file_name, key): (Option<usize>, &str, &str),
) -> Result<Option<(usize, String)>, Failure> {
    if let Some(n) = flag {
        return Ok(Some((n, flag_name.to_string())));
    }
    if let Some(n) = env_num(var)? {
        return Ok(Some((n, var.to_string())));
    }
    Ok(file.map(|n| (n, format!("{file_name}: {key}"))))
}

/// The settings file's `key` of seconds, within `bounds` (`default` when not given).
fn file_seconds(
    (value, file_name, key): (Option<f64>, &str, &str),
    (min, max): (f64, f64),
    default: Duration,
) -> Result<Duration, Failure> {
    match value {
        None => Ok(default),
        Some(s) if (min..=max).contains(&s) => Ok(Duration::from_secs_f64(s)),
        Some(s) => Err(usage(format!(
            "{file_name}: {key} is {}; it must be between {min} and {max} seconds",
            lp::params::short_number(s)
        ))),
    }
}

/// A setting with where it came from (for the message), refused above `most` ("`from` is
/// N, more than `limit`").
fn at_most(
    value: Option<(usize, String)>,
    most: usize,
    limit: &str,
) -> Result<Option<usize>, Failure> {
    match value {
        Some((n, from)) if n > most => Err(usage(format!("{from} is {n}, more than {limit}"))),
        v => Ok(v.map(|(n, _)| n)),
    }
}

/// Whether `arg` is one of the sbatch options lp passes itself ([`Slurm`]'s
/// submission), long or short, with or without its value.
fn reserved_sbatch_option(arg: &str) -> bool {
    const LONG: &[&str] = &[
        "--array",
        "--output",
        "--job-name",
        "--parsable",
        "--wrap",
        "--cpus-per-task",
    ];
    const SHORT: &[&str] = &["-a", "-o", "-J", "-c"];
    let name = arg.split('=').next().unwrap_or(arg);
    LONG.contains(&name) || (!arg.starts_with("--") && SHORT.iter().any(|s| arg.starts_with(s)))
}

/// The settings file's keys; a document that is not a mapping is refused in words (serde's
/// message names the Rust type).
fn read_settings(text: &str) -> Result<FileSettings, String> {
    let text = lp::pipeline::strip_bom(text);
    // The YAML parser stops at a NUL byte, which would silently drop what follows.
    if text.contains('\0') {
        return Err("contains a NUL byte: not a text file".into());
    }
    let value: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    match value {
        serde_yaml_ng::Value::Null => Ok(FileSettings::default()),
        serde_yaml_ng::Value::Mapping(_) => serde_yaml_ng::from_str::<FileSettings>(text)
            .map_err(|e| lp::params::plain_types(&e.to_string())),
        _ => Err("must be a mapping of settings (`executor: slurm`, `shards: 8`, ...)".into()),
    }
}

/// Builds the executor for a run of `config` with `sets` under `root`.
pub fn executor(
    args: &ExecutorArgs,
    config: &std::path::Path,
    sets: &[String],
    root: &std::path::Path,
) -> Result<Box<dyn Executor>, Failure> {
    let (file, file_name) = match settings_file() {
        Some(p) if p.is_file() => {
            let text =
                std::fs::read_to_string(&p).map_err(|e| usage(format!("{}: {e}", p.display())))?;
            let f = read_settings(&text).map_err(|e| usage(format!("{}: {e}", p.display())))?;
            (f, p.display().to_string())
        }
        Some(p) if p.exists() => {
            return Err(usage(format!(
                "{}: not a file (the executor settings file must be a YAML file)",
                p.display()
            )))
        }
        _ => (FileSettings::default(), String::new()),
    };
    // The executor and where it came from, for the messages.
    let (kind, kind_from) = match (&args.executor, env("LP_EXECUTOR"), file.executor) {
        (Some(k), _, _) => (k.clone(), "--executor".to_string()),
        (None, Some(k), _) => (k, "LP_EXECUTOR".to_string()),
        (None, None, Some(k)) => (k, format!("{file_name}: executor")),
        (None, None, None) => ("local".to_string(), String::new()),
    };
    // The shard count and where it came from, for the messages.
    let shards = sourced(
        (args.shards, "--shards"),
        "LP_SHARDS",
        (file.shards, &file_name, "shards"),
    )?;
    if let Some((0, from)) = &shards {
        return Err(usage(format!("{from} must be at least 1")));
    }
    let one_shard = match &shards {
        Some((1, from)) => Some(from.clone()),
        _ => None,
    };
    let most = lp::pipeline::shard::MAX_SHARDS;
    let shards = at_most(
        shards,
        most,
        &format!("the {most} a stage can be split into"),
    )?;
    match kind.as_str() {
        "local" => {
            if let Some(flag) = args.slurm_flag() {
                let from = if kind_from.is_empty() {
                    "the default".to_string()
                } else {
                    format!("{kind_from} local")
                };
                return Err(usage(format!(
                    "{flag} is a Slurm setting, and the executor is local ({from}): add \
                     --executor slurm, or leave {flag} out"
                )));
            }
            Ok(Box::new(Local {
                shards: shards.unwrap_or(1),
            }))
        }
        "slurm" => {
            if let Some(from) = one_shard {
                // Only stages split into two or more shards go to the executor.
                eprintln!(
                    "lp: warning: {from} is 1: with one shard every stage is computed here, in \
                     this process, not in Slurm (give 2 or more shards to use Slurm)"
                );
            }
            let d = SlurmSettings::default();
            let cpus = sourced(
                (args.cpus_per_task, "--cpus-per-task"),
                "LP_CPUS_PER_TASK",
                (file.cpus_per_task, &file_name, "cpus_per_task"),
            )?;
            if let Some((0, from)) = &cpus {
                return Err(usage(format!("{from} must be at least 1")));
            }
            let cpus = cpus.map(|c| c.0);
            let from_file = format!("{file_name}: sbatch_args");
            let mut extra: Vec<(String, &str)> = file
                .sbatch_args
                .unwrap_or_default()
                .into_iter()
                .map(|a| (a, from_file.as_str()))
                .collect();
            if let Some(v) = env("LP_SBATCH_ARGS") {
                extra.extend(
                    v.split_whitespace()
                        .map(|a| (a.to_string(), "LP_SBATCH_ARGS")),
                );
            }
            extra.extend(args.sbatch_args.iter().map(|a| (a.clone(), "--sbatch-arg")));
            if let Some((a, from)) = extra.iter().find(|(a, _)| reserved_sbatch_option(a)) {
                return Err(usage(format!(
                    "{from} {a}: lp sets that sbatch option itself (the array of shards, their \
                     logs, the job's name and command, the cores of -j)"
                )));
            }
            let extra: Vec<String> = extra.into_iter().map(|(a, _)| a).collect();
            let poll = file_seconds(
                (file.poll_s, &file_name, "poll_s"),
                (MIN_POLL_S, MAX_POLL_S),
                d.poll,
            )?;
            let command_timeout = file_seconds(
                (file.command_timeout_s, &file_name, "command_timeout_s"),
                (MIN_COMMAND_TIMEOUT_S, MAX_COMMAND_TIMEOUT_S),
                d.command_timeout,
            )?;
            let settings = SlurmSettings {
                shards: shards.unwrap_or(d.shards),
                partition: args
                    .partition
                    .clone()
                    .or_else(|| env("LP_PARTITION"))
                    .or(file.partition),
                time_limit: args
                    .time_limit
                    .clone()
                    .or_else(|| env("LP_TIME_LIMIT"))
                    .or(file.time_limit),
                mem: args.mem.clone().or_else(|| env("LP_MEM")).or(file.mem),
                cpus_per_task: cpus.unwrap_or(d.cpus_per_task),
                extra,
                retries: at_most(
                    sourced(
                        (None, ""),
                        "LP_RETRIES",
                        (file.retries, &file_name, "retries"),
                    )?,
                    MAX_RETRIES,
                    &format!("the {MAX_RETRIES} allowed"),
                )?
                .unwrap_or(d.retries),
                poll,
                command_timeout,
            };
            let lp = std::env::current_exe()
                .map_err(|e| usage(format!("cannot find the lp binary for the tasks: {e}")))?;
            let abs =
                |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
            let slurm = Slurm {
                settings,
                lp,
                config: abs(config),
                sets: sets.to_vec(),
                root: abs(root),
            };
            slurm.check().map_err(usage)?;
            Ok(Box::new(slurm))
        }
        other => Err(usage(format!(
            "{kind_from}: unknown executor `{other}` (expected local or slurm)"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_with_a_nul_byte_or_a_mark_are_read_as_text() {
        let e = read_settings("shards: 2\n\0\nshards: 0\n").unwrap_err();
        assert!(e.contains("NUL byte"), "{e}");
        let s = read_settings("\u{feff}shards: 3\nretries: 1\n").unwrap();
        assert_eq!((s.shards, s.retries), (Some(3), Some(1)));
    }

    #[test]
    fn lps_own_sbatch_options_are_reserved_in_every_spelling() {
        for a in [
            "--array=0",
            "--array",
            "--output=x.log",
            "-o",
            "-ox.log",
            "--job-name=j",
            "-J",
            "--parsable",
            "--wrap",
            "--cpus-per-task=4",
            "-c4",
            "-a",
            "-a0-3",
        ] {
            assert!(reserved_sbatch_option(a), "{a}");
        }
        for a in [
            "--partition=debug",
            "-p",
            "--account=x",
            "-A",
            "--mem=2G",
            "--qos=low",
        ] {
            assert!(!reserved_sbatch_option(a), "{a}");
        }
    }
}
