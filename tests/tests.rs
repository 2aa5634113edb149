//! End-to-end tests of the `lp` binary: one test binary over a small harness
//! (`util.rs`). Each test works in its own temporary project directory.

mod case_studies;
mod compare;
mod engine;
mod fuzz;
mod learning;
mod predict;
mod slurm;
mod sweep;
mod util;

use std::time::Duration;

use util::{Project, Run};

const SYNTH: &str = "domain: synthetic\nseed: 3\nsample:\n  n_train: 60\n  n_validation: 20\n  n_test: 20\nlibrary:\n  n_elements: 6\n";

fn data_stages(p: &Project) -> Vec<(String, String, String)> {
    p.keys("configs/s.yaml", &[])
}

#[test]
fn run_then_rerun_does_nothing() {
    let p = Project::new("rerun");
    p.write("configs/s.yaml", SYNTH);
    let first = p.lp(&["run", "configs/s.yaml"]);
    first.ok();
    assert!(first.stdout().contains("computed"), "{}", first.stdout());
    let objects = p.objects();
    assert!(!objects.is_empty());
    let second = p.lp(&["run", "configs/s.yaml"]);
    second.ok();
    assert!(
        second.stdout().contains("nothing to do"),
        "{}",
        second.stdout()
    );
    assert_eq!(p.objects(), objects);
    assert!(data_stages(&p).iter().all(|(_, _, st)| st == "cached"));
    // One run record (one config, one set of params), naming the config's stages;
    // no run is left registered as in progress.
    let records: Vec<_> = std::fs::read_dir(p.dir.join("artifacts/runs/s"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(records.len(), 1, "{records:?}");
    let rec = std::fs::read_to_string(&records[0]).unwrap();
    assert!(
        rec.contains("costs") && rec.contains("\"name\": \"s\""),
        "{rec}"
    );
    assert_eq!(
        std::fs::read_dir(p.dir.join("artifacts/runs/active"))
            .unwrap()
            .count(),
        0
    );
}

#[test]
fn an_override_reruns_only_downstream_stages() {
    let p = Project::new("override");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "configs/s.yaml"]).ok();
    let before = data_stages(&p);
    let after = p.keys("configs/s.yaml", &["features.extra_dims=5"]);
    let downstream = [
        "features",
        "train_level@1",
        "train_level@2",
        "train_level@3",
        "evaluate",
        "report",
    ];
    for ((s, k0, _), (s1, k1, st)) in before.iter().zip(&after) {
        assert_eq!(s, s1);
        if downstream.contains(&s.as_str()) {
            assert_ne!(k0, k1, "{s} should change");
            assert_eq!(st, "stale");
        } else {
            assert_eq!(k0, k1, "{s} should not change");
            assert_eq!(st, "cached");
        }
    }
    let r = p.lp(&["run", "configs/s.yaml", "--set", "features.extra_dims=5"]);
    r.ok();
    assert!(r.stdout().contains("computed 6 stage(s)"), "{}", r.stdout());
    // A learner param leaves the data stages alone.
    let lam = p.keys("configs/s.yaml", &["train.lambdas=[0.1,1]"]);
    for ((s, k0, _), (_, k1, _)) in before.iter().zip(&lam) {
        assert_eq!(
            k0 == k1,
            !s.starts_with("train_level") && s != "evaluate" && s != "report",
            "{s}"
        );
    }
    // Raising the budget reuses the levels already trained, except the old last one: it
    // fitted no folds (no later level needed its out-of-fold predictions), now one does.
    let b5 = p.keys("configs/s.yaml", &["train.budget=5"]);
    assert_eq!(b5.len(), before.len() + 2);
    for (s, k, _) in &before {
        if s.starts_with("train_level") {
            let reused = b5.iter().any(|(s5, k5, _)| s5 == s && k5 == k);
            assert_eq!(reused, s != "train_level@3", "{s}: reused {reused}");
        }
    }
    // With in-sample marginals only there are no folds: every level is reused.
    let ins = p.keys("configs/s.yaml", &["train.marginals=in_sample"]);
    let ins5 = p.keys(
        "configs/s.yaml",
        &["train.marginals=in_sample", "train.budget=5"],
    );
    for (s, k, _) in ins.iter().filter(|(s, _, _)| s.starts_with("train_level")) {
        assert!(
            ins5.iter().any(|(s5, k5, _)| s5 == s && k5 == k),
            "{s} not reused (in-sample marginals)"
        );
    }
    // Nor does their number matter then: the same keys, and no check against n_train.
    let ins3 = p.keys(
        "configs/s.yaml",
        &["train.marginals=in_sample", "train.folds=3"],
    );
    assert_eq!(
        ins3, ins,
        "train.folds changed keys under in-sample marginals"
    );
    let three = |marginals: &str| {
        let m = format!("train.marginals={marginals}");
        p.lp(&[
            "status",
            "configs/s.yaml",
            "--set",
            "sample.n_train=3",
            "--set",
            &m,
        ])
    };
    three("in_sample").ok();
    three("out_of_fold").fails(
        2,
        "train.folds: is 5, more than the 3 training environments",
    );
    // A change upstream changes the keys of everything below it.
    let seeded = p.keys("configs/s.yaml", &["seed=4"]);
    let changed: Vec<&str> = seeded
        .iter()
        .zip(&before)
        .filter(|(a, b)| a.1 != b.1)
        .map(|(a, _)| a.0.as_str())
        .collect();
    assert_eq!(
        changed.len(),
        before.len(),
        "every stage depends on the seed: {changed:?}"
    );
}

#[test]
fn bad_input_fails_cleanly_and_writes_nothing() {
    let p = Project::new("errors");
    let cases: &[(&str, &[&str], &str)] = &[
        ("domain: synthetic\nsample: [1, 2\n", &[], "s.yaml:"),
        (
            "domain: synthetic\nsample:\n  n_trian: 5\n",
            &[],
            "s.yaml:3:3: sample.n_trian: unknown key (expected one of: n_train,",
        ),
        (
            "domain: synthetic\nsample:\n  n_train: many\n",
            &[],
            "s.yaml:3:3",
        ),
        (
            "domain: synthetic\nsample:\n  n_train: -5\n",
            &[],
            "s.yaml:3:3",
        ),
        (
            "domain: synthetic\nsample:\n  n_train: 0\n",
            &[],
            "s.yaml:3:3: sample.n_train: must be at least 1",
        ),
        (
            "domain: nosuch\n",
            &[],
            "s.yaml:1:1: unknown domain `nosuch` (known: synthetic, import,",
        ),
        (
            "domain: synthetic\nbogus: 1\n",
            &[],
            "s.yaml:2:1: unknown key `bogus`",
        ),
        (
            SYNTH,
            &["--set", "sample.n_trian=5"],
            "--set sample.n_trian",
        ),
        (
            SYNTH,
            &["--set", "library.n_elements=[1"],
            "--set library.n_elements=[1",
        ),
        (SYNTH, &["--set", "name=../../x"], "--set name"),
        (SYNTH, &["--set", "name=/tmp/x"], "--set name"),
        (SYNTH, &["--set", "noequals"], "expected KEY=VALUE"),
        (
            "domain: synthetic\npipeline: nosuch\n",
            &[],
            "pipeline `nosuch` not found",
        ),
        (
            SYNTH,
            &["--set", "pipeline=../list_prediction"],
            "pipeline `../list_prediction` is not a pipeline name",
        ),
        (
            "domain: synthetic\ntrain:\n  lambdas: [.nan]\n",
            &[],
            "s.yaml:3:3: train.lambdas: item 1: number NaN is not finite",
        ),
        (SYNTH, &["--set", "name=x.sweep"], "ends in `.sweep`"),
        (
            SYNTH,
            &["--set", "train.bias=1e7"],
            "--set train.bias: 1e7 is more than 1000000",
        ),
        // Sections that disagree, refused before any stage runs (nothing is written).
        (
            "domain: seeds2d\n",
            &["--set", "costs.n_waypoints=50"],
            "--set costs.n_waypoints: is 50, but the library's seeds have 100 waypoints",
        ),
        (
            "domain: heuristics\n",
            &["--set", "features.bins=100000"],
            "the HoG has 18000000 dimensions",
        ),
        // sbatch options lp passes itself, refused whether or not Slurm is there.
        (
            SYNTH,
            &["--executor", "slurm", "--sbatch-arg=--array=0"],
            "--sbatch-arg --array=0: lp sets that sbatch option itself",
        ),
        (
            SYNTH,
            &["--executor", "slurm", "--cpus-per-task", "0"],
            "--cpus-per-task must be at least 1",
        ),
    ];
    for (cfg, extra, needle) in cases {
        p.write("configs/s.yaml", cfg);
        let mut args = vec!["run", "configs/s.yaml"];
        args.extend_from_slice(extra);
        p.lp(&args).fails(2, needle);
    }
    p.lp(&["run", "configs/missing.yaml"])
        .fails(2, "missing.yaml: cannot read config");
    assert!(
        p.objects().is_empty(),
        "a failed resolution wrote artifacts"
    );
    assert!(!p.dir.join("x").exists());
}

#[test]
fn pipeline_errors_name_the_file_and_the_cycle() {
    let p = Project::new("cycle");
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample:\n    needs: [split]\n  split:\n    needs: [sample]\n",
    );
    p.write("configs/s.yaml", &format!("{SYNTH}pipeline: loop\n"));
    p.lp(&["run", "configs/s.yaml"])
        .fails(2, "cycle in pipeline: sample -> split -> sample");
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample: {}\n  library:\n    needs: [sample, costs]\n  costs:\n    needs: [library, sample]\n",
    );
    let r = p.lp(&["run", "configs/s.yaml"]);
    r.fails(2, "cycle in pipeline: library -> costs -> library");
    assert!(r.stderr().contains("loop.yaml:3:3"), "{}", r.stderr());
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample: {}\n  wat:\n    needs: [sample]\n",
    );
    p.lp(&["run", "configs/s.yaml"])
        .fails(2, "unknown stage `wat`");
    // A description is text, and a stage needs another once.
    p.write(
        "pipelines/loop.yaml",
        "description: 5\nstages:\n  sample: {}\n",
    );
    p.lp(&["run", "configs/s.yaml"]).fails(
        2,
        "loop.yaml:1:1: `description` must be a string, found a number",
    );
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample: {}\n  library:\n    needs: [sample, sample]\n",
    );
    p.lp(&["run", "configs/s.yaml"])
        .fails(2, "stage `library`: needs `sample` twice");
    // A second entry of a kind that commands find by kind, and `@` in a name (the
    // separator of a repeated stage's instances), are refused.
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample: {}\n  again:\n    uses: sample\n",
    );
    p.lp(&["run", "configs/s.yaml"]).fails(
        2,
        "stage `again` uses `sample`, as `sample` does: a pipeline uses each stage kind once",
    );
    p.write(
        "pipelines/loop.yaml",
        "stages:\n  sample: {}\n  x@2:\n    uses: library\n    needs: [sample]\n",
    );
    p.lp(&["run", "configs/s.yaml"])
        .fails(2, "stage name `x@2` must be non-empty and without `@`");
    // `levels` repeats train_level once per `train.budget`, and nothing else: another
    // count gave levels and an evaluate that disagreed with the budget (exit 0, wrong
    // numbers), and no `levels` one level under a report that said B = 3.
    let shared = std::fs::read_to_string(p.dir.join("pipelines/list_prediction.yaml")).unwrap();
    for (from, to, message) in [
        (
            "levels: train.budget",
            "levels: sample.n_groups",
            "stage `train_level` (train_level): `levels: sample.n_groups`, but train_level \
             has one instance per `train.budget` (write `levels: train.budget`)",
        ),
        (
            "    levels: train.budget\n",
            "",
            "stage `train_level` (train_level) needs `levels: train.budget`",
        ),
        (
            "  sample: {}\n",
            "  sample:\n    levels: train.budget\n",
            "stage `sample` (sample) is computed once: `levels: train.budget` is only for a \
             repeated stage (train_level, with `levels: train.budget`)",
        ),
    ] {
        assert!(shared.contains(from), "{from}");
        p.write("pipelines/loop.yaml", &shared.replace(from, to));
        p.lp(&["run", "configs/s.yaml"]).fails(2, message);
    }
    assert!(p.objects().is_empty());
}

#[test]
fn same_bytes_with_one_thread_or_two() {
    let a = Project::new("det1");
    let b = Project::new("det2");
    for p in [&a, &b] {
        p.write("configs/s.yaml", SYNTH);
    }
    a.lp(&["-j", "1", "run", "configs/s.yaml"]).ok();
    b.lp(&["-j", "2", "run", "configs/s.yaml"]).ok();
    assert_eq!(a.objects(), b.objects());
    for key in a.objects() {
        assert_eq!(
            a.artifact_bytes(&key),
            b.artifact_bytes(&key),
            "artifact {key}"
        );
    }
}

const SLOW: &str = "domain: synthetic\nseed: 5\nsample:\n  n_train: 30\n  n_validation: 10\n  n_test: 10\ncosts:\n  simulated_ms: 40\n";

#[test]
fn a_killed_run_leaves_no_half_artifact_and_resumes() {
    let p = Project::new("kill");
    p.write("configs/s.yaml", SLOW);
    let costs_key = p
        .keys("configs/s.yaml", &[])
        .into_iter()
        .find(|s| s.0 == "costs")
        .unwrap()
        .1;
    let mut child = p.spawn(&["run", "configs/s.yaml"]);
    // The kill must land mid-stage: after costs started (it holds its lock and
    // announced itself) and before it finished (no object, no "done" line).
    assert!(
        child.wait_for("run   costs", Duration::from_secs(60)),
        "costs never started: {:?}",
        child.seen
    );
    assert!(
        p.lock_is_held(&costs_key),
        "costs announced itself without holding its lock"
    );
    child.child.kill().unwrap(); // SIGKILL
    child.child.wait().unwrap();
    let (_, stderr) = child.finish(Duration::from_secs(10));
    assert!(
        !stderr.contains("done  costs"),
        "the kill landed after costs finished:\n{stderr}"
    );
    assert!(
        !p.objects().contains(&costs_key),
        "costs looked complete after the kill"
    );
    // Nothing under objects/ is incomplete.
    p.assert_objects_complete();
    p.lp(&["run", "configs/s.yaml"]).ok();
    // The resumed run produces exactly what an uninterrupted run produces.
    let q = Project::new("kill-ref");
    q.write("configs/s.yaml", SLOW);
    q.lp(&["run", "configs/s.yaml"]).ok();
    assert_eq!(p.objects(), q.objects());
    for key in q.objects() {
        assert_eq!(p.artifact_bytes(&key), q.artifact_bytes(&key));
    }
}

#[test]
fn two_processes_at_once_compute_each_artifact_once() {
    let p = Project::new("concurrent");
    p.write("configs/s.yaml", SLOW);
    let mut a = p.spawn(&["run", "configs/s.yaml"]);
    // Start b only once a is inside costs, so the two really contend for its lock.
    assert!(a.wait_for("run   costs", Duration::from_secs(60)));
    let b = Run(p.cmd(&["run", "configs/s.yaml"]).output().unwrap());
    let (code, a_err) = a.finish(Duration::from_secs(120));
    assert_eq!(code, 0, "{a_err}");
    b.ok();
    assert!(
        b.stderr().contains("wait  costs") || b.stderr().contains("got   costs"),
        "b never met a's lock on costs:\n{}",
        b.stderr()
    );
    let err = format!("{a_err}\n{}", b.stderr());
    // Each stage was computed ("done") by exactly one of the two processes.
    for (stage, _, _) in p.keys("configs/s.yaml", &[]) {
        let stage = stage.as_str();
        let n = err
            .lines()
            .filter(|l| {
                l.trim_start().starts_with("done") && l.split_whitespace().nth(1) == Some(stage)
            })
            .count();
        assert_eq!(n, 1, "{stage} computed {n} times:\n{err}");
    }
}

#[test]
fn corruption_is_detected_and_never_used() {
    let p = Project::new("corrupt");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "configs/s.yaml"]).ok();
    let sample_key = data_stages(&p)
        .into_iter()
        .find(|s| s.0 == "sample")
        .unwrap()
        .1;
    let file = p
        .dir
        .join(format!("artifacts/objects/{sample_key}/data.parquet"));
    let good = std::fs::read(&file).unwrap();
    let mut bad = good.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0xff;
    std::fs::write(&file, &bad).unwrap();
    let r = p.lp(&["verify"]);
    r.fails(1, "corrupt");
    assert!(r.stdout().contains(&sample_key), "{}", r.stdout());
    // A run whose changed stage reads `sample` must not use the corrupt bytes:
    // it moves the object aside, recomputes it, and says so.
    let r = p.lp(&["run", "configs/s.yaml", "--set", "costs.noise=0.07"]);
    r.ok();
    assert!(r.stderr().contains("is corrupt"), "{}", r.stderr());
    assert_eq!(
        std::fs::read(&file).unwrap(),
        good,
        "recomputed bytes differ"
    );
    p.lp(&["verify"]).ok();
    // The corrupt copy is kept for inspection, not deleted.
    assert_eq!(
        std::fs::read_dir(p.dir.join("artifacts/corrupt"))
            .unwrap()
            .count(),
        1
    );
    // Nothing downstream was built from the corrupt bytes: every artifact of the
    // run equals a clean project's.
    let q = Project::new("corrupt-ref");
    q.write("configs/s.yaml", SYNTH);
    q.lp(&["run", "-q", "configs/s.yaml", "--set", "costs.noise=0.07"])
        .ok();
    for (stage, key, _) in q.keys("configs/s.yaml", &["costs.noise=0.07"]) {
        assert_eq!(p.artifact_bytes(&key), q.artifact_bytes(&key), "{stage}");
    }
}

#[test]
fn status_show_dag_and_gc() {
    let p = Project::new("cli");
    p.write("configs/s.yaml", SYNTH);
    let st = p.keys("configs/s.yaml", &[]);
    assert!(st.iter().all(|(_, _, s)| s == "missing"));
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let dag = p.lp(&["dag", "configs/s.yaml"]);
    dag.ok();
    assert!(dag.stdout().contains("costs") && dag.stdout().contains("<- sample, library"));
    let show = p.lp(&["show", "costs", "--config", "configs/s.yaml"]);
    show.ok();
    // A reader that has left (`lp show ... | head`): lp ends quietly as a Unix tool killed
    // by SIGPIPE would, not with an internal error.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let gone = p
        .cmd(&["show", "costs", "--config", "configs/s.yaml"])
        .stdout(writer)
        .output()
        .unwrap();
    assert_eq!(gone.status.code(), Some(141));
    assert_eq!(String::from_utf8_lossy(&gone.stderr), "");
    for needle in ["env_id: u32", "element_id: u32", "cost: f64", "params"] {
        assert!(
            show.stdout().contains(needle),
            "{needle} in {}",
            show.stdout()
        );
    }
    p.lp(&["show", "nosuchstage", "--config", "configs/s.yaml"])
        .fails(
            2,
            "`nosuchstage` is not a stage of the config (its stages: sample, library, costs,",
        );
    p.lp(&["show", "costs"]).fails(
        2,
        "`costs` is not a key prefix, and without --config CONFIG not a stage name",
    );
    // Key prefixes in either case; an ambiguous one lists its candidates.
    let costs = &st.iter().find(|s| s.0 == "costs").unwrap().1;
    let upper = p.lp(&["show", &costs[..12].to_ascii_uppercase()]);
    upper.ok();
    assert!(
        upper.stdout().contains(costs.as_str()),
        "{}",
        upper.stdout()
    );
    // Two keys with one prefix (folders of another store: nothing else reads them).
    let other = Project::new("cli-prefix");
    for k in ["abcd1", "abcd2"] {
        other.write(&format!("artifacts/objects/{k}{}/x", "0".repeat(59)), "");
    }
    other.lp(&["show", "ABCD"]).fails(
        2,
        "key prefix abcd is ambiguous (2 artifacts: abcd10000000, abcd20000000); give more digits",
    );
    // A folder without its manifest is corrupt, as `lp status` and `lp verify` say.
    other.lp(&["show", "abcd1"]).fails(
        1,
        "artifact abcd10000000 is corrupt (incomplete object: it has no manifest.json); `lp run` \
         moves it to artifacts/corrupt/",
    );
    // A hand-edited manifest with keys and hashes shorter than the 12 characters `show`
    // prints, or split inside a character. Its digest no longer matches, so it is
    // corrupt; as a manifest from before the digest (none to check) it is printed whole.
    let manifest = p
        .artifact_dir("configs/s.yaml", "costs", &[])
        .join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    m["tables"][0]["data_hash"] = serde_json::json!("abc");
    for input in m["inputs"].as_array_mut().unwrap() {
        input[1] = serde_json::json!("a\u{20ac}\u{20ac}\u{20ac}\u{20ac}");
    }
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    p.lp(&["show", "costs", "--config", "configs/s.yaml"])
        .fails(
            1,
            "is corrupt: manifest.json was changed after it was written",
        );
    m.as_object_mut().unwrap().remove("digest");
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let shown = p.lp(&["show", "costs", "--config", "configs/s.yaml"]);
    assert!(
        !shown.stderr().contains("internal error"),
        "{}",
        shown.stderr()
    );
    assert!(
        shown.stdout().contains("data hash abc"),
        "{}",
        shown.stdout()
    );
    let euros = "a\u{20ac}\u{20ac}\u{20ac}\u{20ac}";
    assert!(shown.stdout().contains(euros), "{}", shown.stdout());
    shown.ok();
    // gc keeps what every recorded run uses; with --keep-runs latest, only what
    // the newest run of each config name uses.
    p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--set",
        "features.extra_dims=4",
    ])
    .ok();
    let before = p.objects().len();
    let gc = p.lp(&["gc"]);
    gc.ok();
    assert!(
        gc.stdout().contains("removed 0 artifact"),
        "{}",
        gc.stdout()
    );
    let gc = p.lp(&["gc", "--keep-runs", "latest"]);
    gc.ok();
    // features, the three levels, evaluate and report of the first run.
    assert!(
        gc.stdout().contains("removed 6 artifact"),
        "{}",
        gc.stdout()
    );
    assert_eq!(p.objects().len(), before - 6);
    let r = p.lp(&["run", "configs/s.yaml", "--set", "features.extra_dims=4"]);
    assert!(r.stdout().contains("nothing to do"));
}

#[test]
fn pandas_and_polars_read_the_artifacts() {
    let py = util::python();
    let p = Project::new("interop");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let st = p.lp(&["status", "configs/s.yaml", "--json"]);
    st.ok();
    let status = p.write("status.json", &st.stdout());
    let out = std::process::Command::new(py)
        .arg(util::repo().join("tests/python/read_artifacts.py"))
        .arg(&status)
        .arg(&p.dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("\"ok\": true"),
        "python check failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every value pandas and polars read equals what lp's own reader reads.
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let ours = |stage: &str| {
        let dir = p.artifact_dir("configs/s.yaml", stage, &[]);
        lp::io::read_parquet(std::fs::read(dir.join("data.parquet")).unwrap())
            .unwrap()
            .0
    };
    let floats = |name: &str| -> Vec<Option<f64>> {
        v["values"][name]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().map(|s| s.parse::<f64>().unwrap()))
            .collect()
    };
    let some = |xs: &[f64]| {
        xs.iter()
            .map(|&x| (!x.is_nan()).then_some(x))
            .collect::<Vec<_>>()
    };
    let (costs, features, level, eval) = (
        ours("costs"),
        ours("features"),
        ours("train_level@1"),
        ours("evaluate"),
    );
    assert_eq!(floats("costs.cost"), some(costs.f64("cost").unwrap()));
    let env: Vec<u64> = costs
        .u32("env_id")
        .unwrap()
        .iter()
        .map(|&e| e as u64)
        .collect();
    let theirs: Vec<u64> = v["values"]["costs.env_id"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(theirs, env);
    assert_eq!(
        floats("features.phi"),
        some(features.f64_fixed("phi").unwrap().1)
    );
    let beta: Vec<f64> = (0..level.n_rows())
        .flat_map(|r| level.f64_row("beta", r).unwrap().to_vec())
        .collect();
    assert_eq!(floats("train_level@1.beta"), some(&beta));
    let iters: Vec<i64> = v["values"]["train_level@1.iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    assert_eq!(iters, level.i64("iterations").unwrap());
    let conv: Vec<bool> = v["values"]["train_level@1.converged"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_bool().unwrap())
        .collect();
    assert_eq!(conv, level.bool("converged").unwrap());
    assert_eq!(
        floats("evaluate.gap_remaining"),
        some(eval.f64("gap_remaining").unwrap())
    );
    let methods: Vec<&str> = v["values"]["evaluate.method"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert_eq!(methods, eval.str("method").unwrap());
}
