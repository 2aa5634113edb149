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

/// `cmd`'s output, or a `TimedOut` error when it has not exited within `timeout` (it is
/// then killed). Its output is read while it runs, so a full pipe cannot stall it.
fn output_within(cmd: &mut Command, timeout: Duration) -> std::io::Result<Output> {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let out = read_all(child.stdout.take());
    let err = read_all(child.stderr.take());
    let t0 = Instant::now();
    let mut nap = Duration::from_millis(5);
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Output {
                status,
                stdout: out.join().unwrap_or_default(),
                stderr: err.join().unwrap_or_default(),
            });
        }
        if t0.elapsed() >= timeout {
            let _ = child.kill();
            let _ = child.wait();
            // The readers end with the pipes (or with whatever the command left running
            // holding them: they are not waited for).
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!("no answer within {}", seconds(timeout)),
            ));
        }
        std::thread::sleep(nap.min(timeout.saturating_sub(t0.elapsed())));
        nap = (nap * 2).min(Duration::from_millis(100));
    }
}

/// A thread reading `pipe` to its end.
fn read_all<R: Read + Send + 'static>(pipe: Option<R>) -> std::thread::JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut bytes);
        }
        bytes
    })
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
    fn run_cmd(&self, cmd: &mut Command) -> Result<String, String> {
        let shown = format!("{cmd:?}");
        let out = output_within(cmd, self.settings.command_timeout).map_err(|e| {
            format!(
                "cannot run {}: {e}{}",
                cmd.get_program().to_string_lossy(),
                timeout_hint(&e)
            )
        })?;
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
        let out = output_within(&mut cmd, self.settings.command_timeout)
            .map_err(|e| format!("cannot run squeue: {e}{}", timeout_hint(&e)))?;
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
        let out = output_within(&mut cmd, self.settings.command_timeout)
            .map_err(|e| format!("cannot run squeue: {e}{}", timeout_hint(&e)))?;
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
                // A transient failure of the controller: try again a few times.
                Err(e) => {
                    failures += 1;
                    if failures > 20 {
                        return Err(e);
                    }
                }
            }
            std::thread::sleep(self.settings.poll);
        }
    }
}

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
        for id in self
            .queued_by_name(&job_name(req.instance, req.stage_key))
            .unwrap_or_default()
        {
            if !earlier.contains(&id) {
                earlier.push(id);
            }
        }
        for id in &earlier {
            if self.queued(id).map(|q| !q.is_empty()).unwrap_or(false) {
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
