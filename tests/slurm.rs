//! The Slurm executor against a real (single-node) Slurm: scripts/slurm-up starts it,
//! `.ci/run` always does and sets `LP_SLURM=1`, so CI never skips these (with
//! `LP_SLURM=1` a Slurm that does not answer fails them). Otherwise, without a Slurm
//! that answers, each test says loudly that it skipped.

use std::process::Command;
use std::time::Duration;

use crate::util::{Project, Run};

const SLOW: &str = "domain: synthetic\nseed: 5\nsample:\n  n_train: 30\n  n_validation: 10\n  n_test: 10\ncosts:\n  simulated_ms: 120\n";

/// Whether the tests can use Slurm; panics when CI expects it and it is not there.
fn slurm() -> bool {
    let answers = Command::new("sinfo")
        .arg("-h")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    let required = std::env::var("LP_SLURM").is_ok_and(|v| v == "1");
    match (required, answers) {
        (_, true) => true,
        (true, false) => panic!(
            "LP_SLURM=1 but sinfo does not answer: start Slurm with scripts/slurm-up \
             and `source target/slurm/env`"
        ),
        (false, false) => {
            eprintln!(
                "\n*** SKIPPED: no Slurm answers (sinfo); run scripts/slurm-up and \
                 `source target/slurm/env`, or ./scripts/test on a machine where it can start ***\n"
            );
            false
        }
    }
}

fn slurm_args(shards: &str) -> Vec<&str> {
    vec!["--executor", "slurm", "--shards", shards]
}

fn same_bytes(a: &Project, b: &Project, config: &str) {
    for (stage, key, _) in a.keys(config, &[]) {
        assert_eq!(a.artifact_bytes(&key), b.artifact_bytes(&key), "{stage}");
    }
}

/// The shard logs' "computed" lines, by shard index.
fn computed_lines(p: &Project) -> Vec<String> {
    let mut lines = Vec::new();
    let Ok(dirs) = std::fs::read_dir(p.dir.join("artifacts/shards")) else {
        return lines;
    };
    for d in dirs.flatten() {
        for f in std::fs::read_dir(d.path()).unwrap().flatten() {
            let text = std::fs::read_to_string(f.path()).unwrap_or_default();
            lines.extend(
                text.lines()
                    .filter(|l| l.contains("] computed"))
                    .map(str::to_string),
            );
        }
    }
    lines.sort();
    lines
}

/// Every shard's "computed" line appears at most once in the logs, and at least
/// `at_least` shards left one (so that an empty or missing log cannot pass).
fn assert_no_shard_computed_twice(p: &Project, at_least: usize) {
    let computed = computed_lines(p);
    assert!(
        computed.len() >= at_least,
        "{} shards logged as computed, expected at least {at_least}: {computed:?}",
        computed.len()
    );
    let mut shards: Vec<&str> = computed
        .iter()
        .map(|l| l.split(" computed").next().unwrap_or(l))
        .collect();
    let n = shards.len();
    shards.dedup();
    assert_eq!(shards.len(), n, "a shard was computed twice: {computed:?}");
}

#[test]
fn issue12_slurm_shards_are_byte_identical_to_local_and_a_rerun_submits_nothing() {
    if !slurm() {
        return;
    }
    let local = Project::new("slurm-local");
    let cluster = Project::new("slurm-cluster");
    for p in [&local, &cluster] {
        p.copy_config("configs/ci/heuristics.yaml");
    }
    local.lp(&["run", "-q", "configs/ci/heuristics.yaml"]).ok();
    let mut args = vec!["run", "configs/ci/heuristics.yaml"];
    args.extend(slurm_args("4"));
    let r = cluster.lp(&args);
    r.ok();
    assert!(r.stderr().contains("submitted Slurm job"), "{}", r.stderr());
    same_bytes(&local, &cluster, "configs/ci/heuristics.yaml");
    // Each shard of costs and features computed exactly once.
    assert_eq!(
        computed_lines(&cluster).len(),
        8,
        "{:?}",
        computed_lines(&cluster)
    );
    let again = cluster.lp(&args);
    again.ok();
    assert!(
        again.stdout().contains("nothing to do"),
        "{}",
        again.stdout()
    );
    assert!(!again.stderr().contains("Slurm job"), "{}", again.stderr());
}

#[test]
fn issue12_a_cancelled_shard_is_resubmitted() {
    if !slurm() {
        return;
    }
    let p = Project::new("slurm-cancel");
    p.write("configs/s.yaml", SLOW);
    let mut args = vec!["run", "configs/s.yaml"];
    args.extend(slurm_args("3"));
    let mut run = p.spawn(&args);
    assert!(
        run.wait_for("submitted Slurm job", Duration::from_secs(120)),
        "{:?}",
        run.seen
    );
    let line = run.seen.last().unwrap().clone();
    let job = line
        .split("Slurm job ")
        .nth(1)
        .and_then(|s| s.split(':').next())
        .unwrap()
        .to_string();
    // Cancel shard 1 of the array, whatever state it is in.
    let c = Command::new("scancel")
        .arg(format!("{job}_1"))
        .output()
        .unwrap();
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let (code, stderr) = run.finish(Duration::from_secs(300));
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("resubmitted Slurm job"), "{stderr}");
    let q = Project::new("slurm-cancel-ref");
    q.write("configs/s.yaml", SLOW);
    q.lp(&["run", "-q", "configs/s.yaml"]).ok();
    same_bytes(&q, &p, "configs/s.yaml");
}

#[test]
fn issue12_killing_lp_while_the_array_runs_computes_no_shard_twice() {
    if !slurm() {
        return;
    }
    let p = Project::new("slurm-kill");
    p.write("configs/s.yaml", SLOW);
    let mut args = vec!["run", "configs/s.yaml"];
    args.extend(slurm_args("4"));
    let mut run = p.spawn(&args);
    assert!(run.wait_for("submitted Slurm job", Duration::from_secs(120)));
    run.child.kill().unwrap(); // SIGKILL: the array keeps running
    run.child.wait().unwrap();
    let again = Run(p.cmd(&args).output().unwrap());
    again.ok();
    // The rerun waited for the earlier array instead of submitting the shards again
    // (or found them all done).
    let err = again.stderr();
    assert!(
        err.contains("submitted by an earlier run") || !err.contains("submitted Slurm job"),
        "{err}"
    );
    // The costs stage's 4 shards at least.
    assert_no_shard_computed_twice(&p, 4);
    p.assert_objects_complete();
    let q = Project::new("slurm-kill-ref");
    q.write("configs/s.yaml", SLOW);
    q.lp(&["run", "-q", "configs/s.yaml"]).ok();
    same_bytes(&q, &p, "configs/s.yaml");
}

#[test]
fn issue12_a_shard_that_keeps_failing_is_named_with_its_job_and_log() {
    if !slurm() {
        return;
    }
    let p = Project::new("slurm-fail");
    p.write(
        "configs/s.yaml",
        "domain: synthetic\nseed: 5\nsample:\n  n_train: 30\n  n_validation: 10\n  n_test: 10\ncosts:\n  panic_at_env: 33\n",
    );
    let mut args = vec!["run", "configs/s.yaml"];
    args.extend(slurm_args("4"));
    let r = p.lp_env(&args, ("LP_RETRIES", "1"));
    // env 33 is in shard 2 of 4 (rows 25..37).
    r.fails(1, "shard 2 of 4 failed 2 times in Slurm");
    assert!(r.stderr().contains("its log: "), "{}", r.stderr());
    let log = r
        .stderr()
        .split("its log: ")
        .nth(1)
        .unwrap()
        .trim()
        .to_string();
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("synthetic fault injected at env 33"),
        "{text}"
    );
    // The other shards are in the store: a fixed config resubmits only what is missing.
    assert_eq!(
        p.lp(&["status", "configs/s.yaml"])
            .stdout()
            .matches("partial (3/4 shards)")
            .count(),
        1
    );
}

#[test]
fn issue12_an_array_whose_id_was_never_written_down_is_still_adopted() {
    if !slurm() {
        return;
    }
    // lp killed between sbatch's answer and writing the id into the job file: the
    // array's job name (instance and stage key) still leads a rerun to it.
    let p = Project::new("slurm-unwritten");
    p.write(
        "configs/s.yaml",
        "domain: synthetic\nseed: 5\nsample:\n  n_train: 30\n  n_validation: 10\n  n_test: 10\ncosts:\n  simulated_ms: 300\n",
    );
    let mut args = vec!["run", "configs/s.yaml"];
    args.extend(slurm_args("4"));
    let mut run = p.spawn(&args);
    assert!(run.wait_for("submitted Slurm job", Duration::from_secs(120)));
    run.child.kill().unwrap();
    run.child.wait().unwrap();
    for d in std::fs::read_dir(p.dir.join("artifacts/shards"))
        .unwrap()
        .flatten()
    {
        let file = d.path().join("job.json");
        let mut job: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        job["submitted"] = serde_json::json!([]);
        std::fs::write(&file, serde_json::to_string(&job).unwrap()).unwrap();
    }
    let again = Run(p.cmd(&args).output().unwrap());
    again.ok();
    assert!(
        again.stderr().contains("submitted by an earlier run"),
        "{}",
        again.stderr()
    );
    // The costs stage's 4 shards at least.
    assert_no_shard_computed_twice(&p, 4);
    p.assert_objects_complete();
}
