//! The Slurm executor: one job array per sharded stage, each task running
//! `lp shard JOB_FILE INDEX` on the shared store.
//!
//! Why it is shaped this way (the lessons of Snakemake's executor plugins and of
//! submitit): lp drives Slurm as it is, with its own commands, and the shared
//! filesystem is the whole protocol. The parent writes the stage's [`ShardJob`] file,
//! submits one array (`sbatch --array=<missing shards>`, never one job per row), and
//! watches two things only: which of the array's tasks `squeue` still lists, and
//! which shard artifacts the store holds. A task that leaves the queue without its
//! shard in the store failed or was cancelled (no accounting database is needed to
//! tell); its shard is resubmitted, at most [`SlurmSettings::retries`] times, after
//! which the run fails naming the shard, its job id and its log. Every submission is
//! recorded in the job file, so a run started again after its `lp` was killed first
//! waits for the tasks still queued from before, and then submits only what is still
//! missing; the per-key locks make a shard computed twice impossible anyway (a task
//! that finds its shard done returns at once).
//!
//! The store must be on a filesystem every node sees (the same path on each).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use super::executor::{Executor, ShardRequest};
use super::run::RunError;
use super::shard::{shard_key, ShardJob};
use super::store::Store;

/// `sbatch` options and the executor's own.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmSettings {
    pub shards: usize,
    pub partition: Option<String>,
    /// `--time` (e.g. `10:00`).
    pub time_limit: Option<String>,
    /// `--mem` (e.g. `2G`).
    pub mem: Option<String>,
    /// CPUs per task (`--cpus-per-task`, and the task's `-j`).
    pub cpus_per_task: usize,
    /// Further `sbatch` flags, passed as given.
    pub extra: Vec<String>,
    /// Resubmissions of a shard after its first attempt failed.
    pub retries: usize,
    /// How often the queue and the store are polled.
    pub poll: Duration,
    /// How long one `sbatch` or `squeue` may take before Slurm counts as unresponsive
    /// (a controller that is down can leave them waiting far longer).
    pub command_timeout: Duration,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        SlurmSettings {
            shards: 4,
            partition: None,
            time_limit: None,
            mem: None,
            cpus_per_task: 1,
            extra: Vec::new(),
            retries: 2,
            poll: Duration::from_millis(500),
            command_timeout: Duration::from_secs(120),
        }
    }
}

/// The executor: settings, and what each task needs to run lp itself.
pub struct Slurm {
    pub settings: SlurmSettings,
    /// The `lp` binary the tasks run (the running one, by default).
    pub lp: PathBuf,
    /// The run's config (absolute), overrides and project root.
    pub config: PathBuf,
    pub sets: Vec<String>,
    pub root: PathBuf,
}

/// The Slurm job name of a stage's arrays: the instance for people reading squeue,
/// a prefix of the stage key so that a later run can find them.
fn job_name(instance: &str, stage_key: &str) -> String {
    format!("lp-{instance}-{}", &stage_key[..stage_key.len().min(12)])
}

/// `s` as one word of a POSIX shell command, in single quotes.
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `cmd`'s output, or a `TimedOut` error when it and its output have not ended within
/// `timeout`. It runs in a process group of its own, killed whole at the limit: whatever
/// it left running (a wrapper's background job holding its pipes) goes with it. Its output
/// is read while it runs, so a full pipe cannot stall it.
fn output_within(cmd: &mut Command, timeout: Duration) -> std::io::Result<Output> {
    use std::os::unix::process::CommandExt;
    let deadline = Instant::now() + timeout;
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()?;
    let group = child.id() as libc::pid_t;
    let kill_group = || {
        // SAFETY: kill(2) with a negative pid signals that process group; no memory is
        // touched. The group id cannot be reused while a member lives.
        unsafe { libc::kill(-group, libc::SIGKILL) };
    };
    let timed_out = || {
        std::io::Error::new(
            std::io::ErrorKind::TimedOut,
            format!("no answer within {}", seconds(timeout)),
        )
    };
    let (tx, rx) = std::sync::mpsc::channel();
    read_all(child.stdout.take(), 0, tx.clone());
    read_all(child.stderr.take(), 1, tx);
    let mut nap = Duration::from_millis(5);
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if Instant::now() < deadline => {}
            other => {
                kill_group();
                let _ = child.wait();
                return Err(other.err().unwrap_or_else(timed_out));
            }
        }
        std::thread::sleep(nap.min(deadline.saturating_duration_since(Instant::now())));
        nap = (nap * 2).min(Duration::from_millis(100));
    };
    // Both pipes to their end, within the same limit.
    let mut pipes: [Option<Vec<u8>>; 2] = [None, None];
    while pipes.iter().any(Option::is_none) {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok((which, bytes)) => pipes[which] = Some(bytes),
            Err(_) => {
                kill_group();
                return Err(timed_out());
            }
        }
    }
    let [stdout, stderr] = pipes.map(Option::unwrap_or_default);
    Ok(Output {
        status,
        stdout,
        stderr,
    })
}

/// A thread reading `pipe` to its end, then sending `(which, bytes)`.
fn read_all<R: Read + Send + 'static>(
    pipe: Option<R>,
    which: usize,
    to: std::sync::mpsc::Sender<(usize, Vec<u8>)>,
) {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut bytes);
        }
        let _ = to.send((which, bytes));
    });
}

/// What to check when a Slurm command timed out (nothing for other errors).
fn timeout_hint(e: &std::io::Error) -> &'static str {
    if e.kind() == std::io::ErrorKind::TimedOut {
        " (is slurmctld up? `scontrol ping` says; the limit is command_timeout_s in the \
         executor settings)"
    } else {
        ""
    }
}

/// A duration as lp's messages give it (`120 s`, `0.5 s`).
fn seconds(d: Duration) -> String {
    format!("{} s", crate::params::short_number(d.as_secs_f64()))
}

impl Slurm {
    /// `cmd`'s output within the command limit (a message naming the command otherwise).
    fn output(&self, cmd: &mut Command) -> Result<Output, String> {
        output_within(cmd, self.settings.command_timeout).map_err(|e| {
            format!(
                "cannot run {}: {e}{}",
                cmd.get_program().to_string_lossy(),
                timeout_hint(&e)
            )
        })
    }

    /// `cmd`'s standard output when it succeeds.
    fn run_cmd(&self, cmd: &mut Command) -> Result<String, String> {
        let shown = format!("{cmd:?}");
        let out = self.output(cmd)?;
        if out.status.success() {
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        } else {
            Err(format!(
                "{shown} failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ))
        }
    }

    /// The `sbatch` options every submission uses.
    fn options(&self) -> Vec<String> {
        let s = &self.settings;
        let mut o = vec![format!("--cpus-per-task={}", s.cpus_per_task)];
        if let Some(p) = &s.partition {
            o.push(format!("--partition={p}"));
        }
        if let Some(t) = &s.time_limit {
            o.push(format!("--time={t}"));
        }
        if let Some(m) = &s.mem {
            o.push(format!("--mem={m}"));
        }
        o.extend(s.extra.iter().cloned());
        o
    }

    /// Before anything runs: `sbatch` is on PATH and Slurm accepts the options (an
    /// unknown partition, a bad time limit are refused here, not after the run has
    /// computed its first stages).
    pub fn check(&self) -> Result<(), String> {
        let mut cmd = Command::new("sbatch");
        cmd.arg("--test-only")
            .args(self.options())
            .args(["--array=0-1", "--wrap", "true"]);
        match output_within(&mut cmd, self.settings.command_timeout) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(
                "--executor slurm: `sbatch` is not on PATH (install Slurm's client, or run \
                 scripts/slurm-up for a single-node cluster)"
                    .into(),
            ),
            Err(e) => Err(format!(
                "--executor slurm: cannot run sbatch --test-only: {e}{}",
                timeout_hint(&e)
            )),
            Ok(out) if !out.status.success() => Err(format!(
                "--executor slurm: Slurm refuses the job ({}): {}",
                self.options().join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            )),
            Ok(_) => Ok(()),
        }
    }

    fn submit(
        &self,
        job_file: &Path,
        log_dir: &Path,
        instance: &str,
        stage_key: &str,
        shards: &[usize],
    ) -> Result<String, String> {
        let array: Vec<String> = shards.iter().map(|s| s.to_string()).collect();
        let task = format!(
            "exec {} -q -j {} --root {} shard {} \"$SLURM_ARRAY_TASK_ID\"",
            quote(&self.lp.to_string_lossy()),
            self.settings.cpus_per_task,
            quote(&self.root.to_string_lossy()),
            quote(&job_file.to_string_lossy()),
        );
        let out = self.run_cmd(
            Command::new("sbatch")
                .arg("--parsable")
                .arg(format!("--job-name={}", job_name(instance, stage_key)))
                .arg(format!("--array={}", array.join(",")))
                .arg(format!("--output={}/slurm-%A_%a.log", log_dir.display()))
                .args(self.options())
                .arg("--wrap")
                .arg(task),
        )?;
        // `--parsable` prints `jobid` or `jobid;cluster`.
        let id = out.trim().split(';').next().unwrap_or_default().to_string();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
            return Err(format!("sbatch printed no job id: {out:?}"));
        }
        Ok(id)
    }

    /// The arrays still queued or running under this stage's job name: they find work
    /// an earlier lp submitted even when it was killed before it wrote the job's id down.
    fn queued_by_name(&self, name: &str) -> Result<Vec<String>, String> {
        let mut cmd = Command::new("squeue");
        cmd.args(["-h", "-o", "%F", "-n", name]);
        let out = self.output(&mut cmd)?;
        if !out.status.success() {
            return Err(format!(
                "squeue -n {name} failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        let mut ids: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty() && l.chars().all(|c| c.is_ascii_digit()))
            .collect();
        ids.sort();
        ids.dedup();
        Ok(ids)
    }

    /// The array tasks of `job` still queued or running (none once it is over).
    fn queued(&self, job: &str) -> Result<Vec<String>, String> {
        // A job squeue no longer knows is over: squeue then fails with "Invalid job id".
        let mut cmd = Command::new("squeue");
        cmd.args(["-h", "-r", "-o", "%i", "-j", job]);
        let out = self.output(&mut cmd)?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            if err.contains("Invalid job id") {
                return Ok(Vec::new());
            }
            return Err(format!("squeue -j {job} failed: {}", err.trim()));
        }
        Ok(String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect())
    }

    /// Waits until no task of `job` is queued, counting shards as they appear.
    fn wait(
        &self,
        store: &Store,
        req: &ShardRequest,
        job: &str,
        seen: &mut usize,
    ) -> Result<(), String> {
        let mut failures = 0;
        loop {
            let done = (0..req.shards)
                .filter(|&s| store.exists(&shard_key(req.stage_key, s, req.shards)))
                .count();
            if done > *seen {
                req.progress.inc((done - *seen) as u64);
                *seen = done;
            }
            match self.queued(job) {
                Ok(q) if q.is_empty() => return Ok(()),
                Ok(_) => failures = 0,
                // A transient failure of the controller: try again a few times, saying so.
                Err(e) => {
                    failures += 1;
                    if failures >= SQUEUE_FAILURES {
                        return Err(format!("{e} ({failures} times in a row)"));
                    }
                    if failures == 1 {
                        (req.note)(&format!(
                            "{e}; asking again (the stage fails after {SQUEUE_FAILURES} \
                             failures in a row)"
                        ));
                    }
                }
            }
            std::thread::sleep(self.settings.poll);
        }
    }
}

/// Failed `squeue` calls in a row after which a stage's wait gives up.
const SQUEUE_FAILURES: usize = 20;

impl Executor for Slurm {
    fn name(&self) -> &'static str {
        "slurm"
    }

    fn shards(&self) -> usize {
        self.settings.shards
    }

    fn run_shards(&self, store: &Store, req: &ShardRequest) -> Result<(), RunError> {
        let fail = |message: String| RunError::Stage {
            instance: req.instance.to_string(),
            message,
        };
        let log_dir = store.shard_dir(req.stage_key);
        let mut job = ShardJob {
            stage_key: req.stage_key.to_string(),
            instance: req.instance.to_string(),
            shards: req.shards,
            config: self.config.clone(),
            sets: self.sets.clone(),
            root: self.root.clone(),
            submitted: Vec::new(),
        };
        let mut seen = req.shards - req.missing.len();
        // Tasks still queued from an earlier run of this stage (its lp was killed): let
        // them finish before deciding what is missing. The job file names the arrays
        // that run wrote down; the job name finds one it submitted but had no time to.
        let old = store
            .read_shard_job(req.stage_key)
            .filter(|old| old.shards == req.shards);
        let mut earlier: Vec<String> = old
            .as_ref()
            .map(|o| o.submitted.clone())
            .unwrap_or_default();
        // Slurm not answering here is said, not taken for "nothing queued" in silence (the
        // per-key locks still keep a shard from being computed twice).
        let unknown = |e: String| {
            (req.note)(&format!(
                "{e}; an array an earlier run submitted may run again beside this one"
            ))
        };
        match self.queued_by_name(&job_name(req.instance, req.stage_key)) {
            Ok(ids) => {
                for id in ids {
                    if !earlier.contains(&id) {
                        earlier.push(id);
                    }
                }
            }
            Err(e) => unknown(e),
        }
        for id in &earlier {
            let queued = self.queued(id).unwrap_or_else(|e| {
                unknown(e);
                Vec::new()
            });
            if !queued.is_empty() {
                (req.note)(&format!(
                    "waiting for Slurm job {id}, submitted by an earlier run"
                ));
                self.wait(store, req, id, &mut seen).map_err(fail)?;
            }
        }
        if old.is_some() {
            job.submitted = earlier;
        }
        let job_file = store.write_shard_job(&job).map_err(RunError::from)?;
        let mut attempts = vec![0usize; req.shards];
        let mut last_job: Vec<Option<String>> = vec![None; req.shards];
        loop {
            let missing: Vec<usize> = (0..req.shards)
                .filter(|&s| !store.exists(&shard_key(req.stage_key, s, req.shards)))
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            if let Some(&s) = missing
                .iter()
                .find(|&&s| attempts[s] > self.settings.retries)
            {
                let id = last_job[s].clone().unwrap_or_default();
                return Err(fail(format!(
                    "shard {s} of {} failed {} times in Slurm (last job {id}_{s}); its log: {}",
                    req.shards,
                    attempts[s],
                    log_dir.join(format!("slurm-{id}_{s}.log")).display()
                )));
            }
            let id = self
                .submit(&job_file, &log_dir, req.instance, req.stage_key, &missing)
                .map_err(fail)?;
            // Written down before it is announced: a kill after the note finds it.
            job.submitted.push(id.clone());
            store.write_shard_job(&job).map_err(RunError::from)?;
            let again = if missing.iter().any(|&s| attempts[s] > 0) {
                "resubmitted"
            } else {
                "submitted"
            };
            (req.note)(&format!(
                "{again} Slurm job {id}: {} of {} shards (logs in {})",
                missing.len(),
                req.shards,
                log_dir.display()
            ));
            for &s in &missing {
                attempts[s] += 1;
                last_job[s] = Some(id.clone());
            }
            self.wait(store, req, &id, &mut seen).map_err(fail)?;
        }
    }
}
