//! Regression tests of the engine issue (#9): a panicking stage, gc against a
//! running run, a store that repairs itself, and bad input that once hung or
//! aborted. Each test is named after the defect it pins.

use std::time::{Duration, Instant};

use crate::util::{Project, Run};

const SYNTH: &str = "domain: synthetic\nseed: 3\nsample:\n  n_train: 60\n  n_validation: 20\n  n_test: 20\nlibrary:\n  n_elements: 6\n";

const SLOW: &str = "domain: synthetic\nseed: 5\nsample:\n  n_train: 30\n  n_validation: 10\n  n_test: 10\ncosts:\n  simulated_ms: 40\n";

fn key_of(p: &Project, stage: &str, sets: &[&str]) -> String {
    p.keys("configs/s.yaml", sets)
        .into_iter()
        .find(|s| s.0 == stage)
        .unwrap_or_else(|| panic!("no stage {stage}"))
        .1
}

/// The job file a Slurm run of `configs/s.yaml` leaves for its costs stage (`key`) split
/// into `shards`: what makes `lp status` count that stage's shards.
fn write_costs_job(p: &Project, key: &str, shards: usize) {
    let job = serde_json::json!({
        "stage_key": key, "instance": "costs", "shards": shards,
        "config": p.dir.join("configs/s.yaml"), "sets": [], "root": p.dir.join("artifacts"),
    });
    p.write(
        &format!("artifacts/shards/{key}/job.json"),
        &serde_json::to_string(&job).unwrap(),
    );
}

fn flip_a_byte(path: &std::path::Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x01;
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn issue9_a_panicking_stage_fails_the_run_instead_of_hanging() {
    let p = Project::new("panic");
    p.write(
        "configs/s.yaml",
        &format!("{SYNTH}costs:\n  panic_at_env: 7\n  simulated_ms: 5\n"),
    );
    let t0 = Instant::now();
    let child = p.spawn(&["run", "configs/s.yaml"]);
    let (code, stderr) = child.finish(Duration::from_secs(120));
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("stage costs failed: internal error")
            && stderr.contains("synthetic fault injected at env 7"),
        "{stderr}"
    );
    assert!(stderr.contains("src/domains/synthetic/mod.rs:"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // features ran beside costs and finished; nothing downstream, no report.
    assert!(!p.objects().contains(&key_of(&p, "costs", &[])));
    assert!(p.objects().contains(&key_of(&p, "features", &[])));
    assert!(!p.dir.join("reports/s").exists());
    p.assert_objects_complete();
    assert!(t0.elapsed() < Duration::from_secs(120));
}

#[test]
fn issue9_gc_during_a_run_deletes_nothing_the_run_uses_or_produces() {
    let p = Project::new("gc-live");
    p.write("configs/s.yaml", SLOW);
    // An orphan that gc may delete: an object no record names.
    p.lp(&["run", "-q", "configs/s.yaml", "--set", "seed=9"])
        .ok();
    std::fs::remove_dir_all(p.dir.join("artifacts/runs")).unwrap();
    let orphans = p.objects();
    let mut run = p.spawn(&["run", "configs/s.yaml"]);
    // sample and library are written (costs reads them), costs is under way, no
    // record is final yet.
    assert!(run.wait_for("run   costs", Duration::from_secs(60)));
    let before: Vec<String> = p
        .objects()
        .into_iter()
        .filter(|k| !orphans.contains(k))
        .collect();
    for stage in ["sample", "library"] {
        let key = key_of(&p, stage, &[]);
        assert!(before.contains(&key), "{stage} {key} not in {before:?}");
    }
    let gc = p.lp(&["gc"]);
    gc.ok();
    let (code, stderr) = run.finish(Duration::from_secs(120));
    assert_eq!(code, 0, "{stderr}");
    for k in &before {
        assert!(
            p.objects().contains(k),
            "gc deleted {k}, which the run had written"
        );
    }
    assert!(
        gc.stdout()
            .contains(&format!("removed {} artifact", orphans.len())),
        "{}",
        gc.stdout()
    );
    p.assert_objects_complete();
    // The run's result is whole: a rerun has nothing to do, and matches a clean run.
    let again = p.lp(&["run", "configs/s.yaml"]);
    again.ok();
    assert!(
        again.stdout().contains("nothing to do"),
        "{}",
        again.stdout()
    );
    let q = Project::new("gc-live-ref");
    q.write("configs/s.yaml", SLOW);
    q.lp(&["run", "-q", "configs/s.yaml"]).ok();
    for key in q.objects() {
        assert_eq!(p.artifact_bytes(&key), q.artifact_bytes(&key), "{key}");
    }
}

#[test]
fn issue9_gc_skips_an_object_whose_lock_another_process_holds() {
    let p = Project::new("gc-locked");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    std::fs::remove_dir_all(p.dir.join("artifacts/runs")).unwrap();
    let key = key_of(&p, "costs", &[]);
    // Hold costs' lock from this process, as a writer would.
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .open(p.dir.join(format!("artifacts/locks/{key}.lock")))
        .unwrap();
    lock.lock().unwrap();
    let gc = p.lp(&["gc"]);
    gc.ok();
    assert!(
        gc.stdout().contains("left 1 unused artifact"),
        "{}",
        gc.stdout()
    );
    assert_eq!(p.objects(), vec![key]);
    drop(lock);
}

#[test]
fn issue9_a_flipped_byte_in_any_cached_artifact_is_repaired_by_run() {
    let p = Project::new("flip");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    // evaluate is read by nothing on a no-op run: it must still be checked.
    let key = key_of(&p, "evaluate", &[]);
    let file = p.dir.join(format!("artifacts/objects/{key}/data.parquet"));
    let good = std::fs::read(&file).unwrap();
    flip_a_byte(&file);
    let r = p.lp(&["run", "configs/s.yaml"]);
    r.ok();
    assert!(
        r.stderr().contains(&format!(
            "artifact {} of stage evaluate is corrupt",
            &key[..12]
        )),
        "{}",
        r.stderr()
    );
    assert!(r.stdout().contains("computed 1 stage"), "{}", r.stdout());
    assert_eq!(std::fs::read(&file).unwrap(), good);
    p.lp(&["verify"]).ok();
    let r = p.lp(&["run", "configs/s.yaml"]);
    assert!(r.stdout().contains("nothing to do"), "{}", r.stdout());
}

#[test]
fn issue9_an_incomplete_object_is_quarantined_and_rewritten() {
    let p = Project::new("incomplete");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let costs = key_of(&p, "costs", &[]);
    let features = key_of(&p, "features", &[]);
    let good = p.artifact_bytes(&costs);
    // A folder without its manifest, and a file where a folder should be.
    std::fs::remove_file(
        p.dir
            .join(format!("artifacts/objects/{costs}/manifest.json")),
    )
    .unwrap();
    let fdir = p.dir.join(format!("artifacts/objects/{features}"));
    std::fs::remove_dir_all(&fdir).unwrap();
    std::fs::write(&fdir, b"not an object").unwrap();
    let v = p.lp(&["verify"]);
    v.fails(1, "2 of");
    assert!(v.stdout().contains("no manifest.json"), "{}", v.stdout());
    assert!(v.stdout().contains("a file stands where"), "{}", v.stdout());
    let r = p.lp(&["run", "configs/s.yaml"]);
    r.ok();
    assert!(
        r.stderr().contains("of stage costs is corrupt"),
        "{}",
        r.stderr()
    );
    assert!(
        r.stderr().contains("of stage features is corrupt"),
        "{}",
        r.stderr()
    );
    assert_eq!(p.artifact_bytes(&costs), good);
    p.assert_objects_complete();
    p.lp(&["verify"]).ok();
    let r = p.lp(&["run", "configs/s.yaml"]);
    assert!(r.stdout().contains("nothing to do"), "{}", r.stdout());
    // Both leftovers are kept for inspection.
    assert_eq!(
        std::fs::read_dir(p.dir.join("artifacts/corrupt"))
            .unwrap()
            .count(),
        2
    );
}

#[test]
fn a_manifest_edited_by_hand_is_reported_and_its_object_recomputed() {
    let p = Project::new("edited-manifest");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let level = key_of(&p, "train_level@1", &[]);
    let report = key_of(&p, "report", &[]);
    let edit = |key: &str, list: &str, drop: &str| {
        let path = p.dir.join(format!("artifacts/objects/{key}/manifest.json"));
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let entries = m[list].as_array_mut().unwrap();
        let before = entries.len();
        entries.retain(|e| e["name"] != drop);
        assert_eq!(entries.len(), before - 1, "{list} has no {drop}");
        std::fs::write(&path, serde_json::to_string(&m).unwrap()).unwrap();
    };
    // A table entry of a level and a file entry of the report removed: both used to pass
    // `lp verify`, after which every run failed ("train_level@1 has no lambdas table") and
    // the report was republished without results.md.
    edit(&level, "tables", "lambdas");
    edit(&report, "files", "results.md");
    std::fs::remove_dir_all(p.dir.join("reports")).unwrap();
    let status = p.lp(&["status", "configs/s.yaml"]);
    status.ok();
    let table = status.stdout();
    for stage in ["train_level@1", "report"] {
        let line = table.lines().find(|l| l.starts_with(stage)).unwrap();
        assert!(line.contains("corrupt"), "{table}");
    }
    let v = p.lp(&["verify"]);
    v.fails(1, "2 of");
    assert!(
        v.stdout()
            .contains("manifest.json was changed after it was written"),
        "{}",
        v.stdout()
    );
    let r = p.lp(&["run", "configs/s.yaml"]);
    r.ok();
    for stage in ["train_level@1", "report"] {
        assert!(
            r.stderr().contains(&format!("of stage {stage} is corrupt")),
            "{}",
            r.stderr()
        );
    }
    assert!(p.dir.join("reports/s/results.md").is_file());
    p.lp(&["verify"]).ok();
    let status = p.lp(&["status", "configs/s.yaml"]);
    status.ok();
    assert!(
        status.stdout().contains("train_level@1    cached"),
        "{}",
        status.stdout()
    );
    assert!(!status.stdout().contains("corrupt"), "{}", status.stdout());
}

#[test]
fn pipelines_that_cannot_do_what_is_asked_are_refused() {
    let p = Project::new("odd-pipelines");
    p.write("pipelines/empty.yaml", "stages: {}\n");
    p.write("configs/e.yaml", &format!("{SYNTH}pipeline: empty\n"));
    p.lp(&["run", "configs/e.yaml"])
        .fails(2, "`stages` is empty: a pipeline runs at least one stage");
    // Without a report stage, lp run computes what there is and lp report says why it
    // cannot (it used to exit 0 having done nothing).
    p.write(
        "pipelines/norep.yaml",
        "stages:\n  sample: {}\n  library:\n    needs: [sample]\n",
    );
    p.write("configs/n.yaml", &format!("{SYNTH}pipeline: norep\n"));
    p.lp(&["run", "-q", "configs/n.yaml"]).ok();
    p.lp(&["report", "configs/n.yaml"]).fails(
        2,
        "configs/n.yaml: the pipeline `norep` has no report stage",
    );
    // A file where reports/ should be is refused before anything runs (it failed at the
    // publish, after every stage).
    p.write("configs/s.yaml", SYNTH);
    p.write("reports", "not a folder");
    let before = p.objects().len();
    p.lp(&["run", "configs/s.yaml"])
        .fails(2, "reports: not a folder; lp publishes reports there");
    assert_eq!(p.objects().len(), before, "nothing ran");
}

#[test]
fn issue9_a_corrupt_report_artifact_is_recomputed_by_run_and_report() {
    let p = Project::new("bad-report");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let key = key_of(&p, "report", &[]);
    let md = p
        .dir
        .join(format!("artifacts/objects/{key}/files/results.md"));
    let good = std::fs::read(&md).unwrap();
    for cmd in ["run", "report"] {
        flip_a_byte(&md);
        let r = p.lp(&[cmd, "configs/s.yaml"]);
        r.ok();
        assert!(
            r.stderr().contains("of stage report is corrupt"),
            "{}",
            r.stderr()
        );
        assert_eq!(std::fs::read(&md).unwrap(), good, "{cmd}");
        assert_eq!(
            std::fs::read(p.dir.join("reports/s/results.md")).unwrap(),
            good
        );
    }
}

#[test]
fn issue9_an_interrupted_publish_leaves_nothing_behind() {
    let p = Project::new("publish-leftovers");
    p.write("configs/s.yaml", SYNTH);
    // What a publish interrupted by a full disk or a kill leaves.
    p.write("reports/.tmp-s.99999/results.md", "half");
    p.write("reports/.old-s.99998/results.md", "old");
    p.write("reports/.tmp-other.1/keep.md", "another config's");
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let mut names: Vec<String> = std::fs::read_dir(p.dir.join("reports"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [".tmp-other.1", "s"]);
}

#[test]
fn issue9_runs_of_one_name_with_other_params_keep_separate_records() {
    let p = Project::new("records");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--set",
        "features.extra_dims=4",
    ])
    .ok();
    // A second config file with the same name.
    p.write(
        "configs/t.yaml",
        &format!("{}name: s\n", SYNTH.replace("seed: 3", "seed: 4")),
    );
    p.lp(&["run", "-q", "configs/t.yaml"]).ok();
    let all = p.objects();
    let gc = p.lp(&["gc"]);
    gc.ok();
    assert!(
        gc.stdout().contains("removed 0 artifact"),
        "{}",
        gc.stdout()
    );
    assert_eq!(p.objects(), all);
    for args in [
        vec!["run", "configs/s.yaml"],
        vec!["run", "configs/s.yaml", "--set", "features.extra_dims=4"],
        vec!["run", "configs/t.yaml"],
    ] {
        let r = p.lp(&args);
        assert!(
            r.stdout().contains("nothing to do"),
            "{args:?}: {}",
            r.stdout()
        );
    }
    // Keeping only the newest run of each name frees the others' artifacts.
    let latest = p.lp(&["gc", "--keep-runs", "latest"]);
    latest.ok();
    assert!(
        latest.stdout().contains("dropped 2 run record"),
        "{}",
        latest.stdout()
    );
    let r = p.lp(&["run", "configs/t.yaml"]);
    assert!(r.stdout().contains("nothing to do"), "{}", r.stdout());
    p.lp(&["gc", "--keep-runs", "some"])
        .fails(2, "--keep-runs some: expected `all` or `latest`");
}

#[test]
fn issue9_bad_input_is_refused_fast_with_exit_2() {
    let p = Project::new("bounds");
    p.write("configs/s.yaml", SYNTH);
    let quick = |args: &[&str], needle: &str| {
        let t0 = Instant::now();
        let r = p.lp(args);
        r.fails(2, needle);
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{args:?} took {:?}",
            t0.elapsed()
        );
    };
    quick(
        &["dag", "configs/s.yaml", "--set", "train.budget=1000000"],
        "train.budget: must be in 1..=1000, got 1000000",
    );
    quick(
        &["dag", "configs/s.yaml", "--set", "train.budget=7"],
        "train.budget: is 7, longer than the library (L = 6)",
    );
    // Scales that overflow the learner's sums (the stages ran, then failed on NaN).
    quick(
        &["dag", "configs/s.yaml", "--set", "costs.noise=1e308"],
        "costs.noise: must be from 0 to 1e6, got 1e308",
    );
    quick(
        &["dag", "configs/s.yaml", "--set", "sample.obs_noise=-1"],
        "sample.obs_noise: must be from 0 to 1e6, got -1",
    );
    // Lambdas where the solvers' products overflow (1e300 stored an infinite objective).
    quick(
        &["dag", "configs/s.yaml", "--set", "train.lambdas=[1, 1e300]"],
        "train.lambdas: 1e300 is outside 1e-100..=1e100",
    );
    // A grid value twice would be one candidate fitted twice.
    for (set, needle) in [
        (
            "train.lambdas=[1, 0.1, 1.0]",
            "train.lambdas: lists 1 twice",
        ),
        ("train.bias=[1, 42, 42]", "train.bias: lists 42 twice"),
        (
            "train.surrogates=[hinge, hinge]",
            "train.surrogates: lists hinge twice",
        ),
        (
            "train.marginals=[out_of_fold, out_of_fold]",
            "train.marginals: lists out_of_fold twice",
        ),
    ] {
        quick(&["dag", "configs/s.yaml", "--set", set], needle);
    }
    quick(
        &["-j", "100000", "run", "configs/s.yaml"],
        "-j 100000: at most",
    );
    quick(
        &["run", "configs/s.yaml", "--set", "evaluate.bootstrap=0"],
        "evaluate.bootstrap: must be at least 1",
    );
    quick(
        &["run", "configs/s.yaml", "--set", "sample.n_test=0"],
        "--set sample.n_test: must be at least 1",
    );
    // Sizes whose sum overflows, or is merely huge: refused before anything is sampled,
    // keyed on the size that crosses the bound.
    for (set, shown) in [
        (
            "sample.n_train=18446744073709551615",
            "--set sample.n_train: is 18446744073709551615; the split sizes",
        ),
        (
            "sample.n_test=20000000",
            "--set sample.n_test: is 20000000; the split sizes",
        ),
    ] {
        quick(&["run", "configs/s.yaml", "--set", set], shown);
    }
    p.write(
        "configs/z.yaml",
        "domain: synthetic\nsample:\n  n_train: 10\n  n_validation: 5\n  n_test: 0\n",
    );
    quick(
        &["run", "configs/z.yaml"],
        "z.yaml:5:3: sample.n_test: must be at least 1",
    );
    p.write(
        "configs/d.yaml",
        "domain: synthetic\nsample:\n  n_train: 10\n  n_test: 5\n  n_train: 20\n",
    );
    quick(
        &["run", "configs/d.yaml"],
        "d.yaml:5:3: duplicate key `n_train`",
    );
    p.write(
        "configs/n.yaml",
        &format!(
            "domain: synthetic\ntrain:\n  lambdas: {}1{}\n",
            "[".repeat(100_000),
            "]".repeat(100_000)
        ),
    );
    quick(&["run", "configs/n.yaml"], "n.yaml:3:");
    quick(
        &[
            "run",
            "configs/s.yaml",
            "--set",
            &format!("train.lambdas={}", "[".repeat(100_000)),
        ],
        "nested deeper than 64 levels",
    );
    let missing = p.dir.join("no/such/dir");
    quick(
        &[
            "--root",
            missing.to_str().unwrap(),
            "status",
            "configs/s.yaml",
        ],
        "no such directory",
    );
    assert!(!missing.exists(), "status created the root");
    let file = p.write("a-file", "");
    quick(
        &["--root", file.to_str().unwrap(), "status", "configs/s.yaml"],
        ": not a directory (the project directory holding artifacts/ and reports/)",
    );
    assert!(
        !p.dir.join("artifacts").exists(),
        "a failed command created a store"
    );
    p.lp(&["status", "configs/s.yaml"]).ok();
    assert!(!p.dir.join("artifacts").exists(), "status created a store");
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    quick(
        &[
            "show",
            "costs",
            "--config",
            "configs/s.yaml",
            "--table",
            "nosuch",
        ],
        "--table nosuch: costs has no such table (it has: data)",
    );
    let ok = Run(p
        .cmd(&[
            "show",
            "costs",
            "--config",
            "configs/s.yaml",
            "--table",
            "data",
        ])
        .output()
        .unwrap());
    ok.ok();
}

#[test]
fn a_corrupt_shard_is_recomputed_and_status_names_a_corrupt_sharded_stage() {
    let p = Project::new("bad-shard");
    p.write("configs/s.yaml", SYNTH);
    let run = ["run", "-q", "configs/s.yaml", "--shards", "3"];
    p.lp(&run).ok();
    let costs = key_of(&p, "costs", &[]);
    let good = p.artifact_bytes(&costs);
    let manifest = |key: &str| p.dir.join(format!("artifacts/objects/{key}/manifest.json"));
    let instance_of = |key: &str| -> String {
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(manifest(key)).unwrap()).unwrap();
        m["instance"].as_str().unwrap().to_string()
    };
    let shard = p
        .objects()
        .into_iter()
        .find(|k| instance_of(k) == "costs[1/3]")
        .expect("a costs shard");
    // A shard edited by hand, with the merged stage gone: the shard is recomputed (every
    // later run used to fail on it), and the merge gives the same bytes.
    let edit = |key: &str| {
        let text = std::fs::read_to_string(manifest(key)).unwrap();
        std::fs::write(
            manifest(key),
            text.replace("\"threads\": ", "\"threads\": 1"),
        )
        .unwrap();
    };
    edit(&shard);
    std::fs::remove_dir_all(p.dir.join(format!("artifacts/objects/{costs}"))).unwrap();
    let r = p.lp(&["run", "configs/s.yaml", "--shards", "3"]);
    r.ok();
    assert!(
        r.stderr()
            .contains("of stage costs is corrupt (manifest.json was changed"),
        "{}",
        r.stderr()
    );
    assert_eq!(p.artifact_bytes(&costs), good);
    p.lp(&["verify"]).ok();
    // A corrupt stage whose shards are all there (with the job file a Slurm run leaves,
    // which makes lp status count them) is `corrupt` in lp status, not `partial`.
    write_costs_job(&p, &costs, 3);
    let status = p.lp(&["status", "configs/s.yaml"]);
    assert!(
        status.stdout().contains("costs            cached"),
        "{}",
        status.stdout()
    );
    edit(&costs);
    let status = p.lp(&["status", "configs/s.yaml"]);
    let line = status
        .stdout()
        .lines()
        .find(|l| l.starts_with("costs "))
        .map(str::to_string)
        .unwrap();
    assert!(line.contains("corrupt"), "{}", status.stdout());
}

#[test]
fn issue12_shards_merge_to_the_same_bytes_as_the_whole_stage() {
    let whole = Project::new("shards-whole");
    let parts = Project::new("shards-parts");
    for p in [&whole, &parts] {
        p.write("configs/s.yaml", SYNTH);
    }
    whole.lp(&["run", "-q", "configs/s.yaml"]).ok();
    parts
        .lp(&[
            "run",
            "-q",
            "configs/s.yaml",
            "--executor",
            "local",
            "--shards",
            "7",
        ])
        .ok();
    for (stage, key, _) in whole.keys("configs/s.yaml", &[]) {
        assert_eq!(
            whole.artifact_bytes(&key),
            parts.artifact_bytes(&key),
            "{stage}"
        );
    }
    // The shards (7 of costs, 7 of features) are objects of their own until gc, shown
    // under the names their manifests give them.
    assert_eq!(parts.objects().len(), whole.objects().len() + 14);
    let shard = parts.lp(&["show", "costs[2/7]", "--config", "configs/s.yaml"]);
    shard.ok();
    assert!(
        shard.stdout().contains("stage     costs[2/7]"),
        "{}",
        shard.stdout()
    );
    parts
        .lp(&["show", "costs[7/7]", "--config", "configs/s.yaml"])
        .fails(
            2,
            "costs[7/7]: there is no shard 7 of 7 (shards count from 0 to 6)",
        );
    let gc = parts.lp(&["gc"]);
    gc.ok();
    assert!(
        gc.stdout().contains("removed 14 artifact"),
        "{}",
        gc.stdout()
    );
    assert_eq!(parts.objects(), whole.objects());
}

#[test]
fn issue12_bad_executor_settings_are_refused_before_anything_runs() {
    let p = Project::new("executor-errors");
    p.write("configs/s.yaml", SYNTH);
    p.lp(&["run", "configs/s.yaml", "--executor", "kubernetes"])
        .fails(2, "unknown executor `kubernetes` (expected local or slurm)");
    p.lp(&[
        "run",
        "configs/s.yaml",
        "--executor",
        "slurm",
        "--shards",
        "0",
    ])
    .fails(2, "--shards must be at least 1");
    p.lp(&["run", "configs/s.yaml", "--shards", "18446744073709551615"])
        .fails(2, "--shards is 18446744073709551615, more than the 10000");
    // The message names where the count came from.
    p.lp_env(&["run", "configs/s.yaml"], ("LP_SHARDS", "20000"))
        .fails(2, "LP_SHARDS is 20000, more than the 10000");
    p.lp_env(
        &["run", "configs/s.yaml", "--executor", "slurm"],
        ("PATH", "/nonexistent"),
    )
    .fails(2, "`sbatch` is not on PATH");
    p.lp_env(&["run", "configs/s.yaml"], ("LP_EXECUTOR", "nosuch"))
        .fails(2, "LP_EXECUTOR: unknown executor `nosuch`");
    // Slurm flags mean nothing to the local executor: refused, not ignored.
    p.lp(&["run", "configs/s.yaml", "--partition", "debug"])
        .fails(
            2,
            "--partition is a Slurm setting, and the executor is local (the default)",
        );
    p.lp(&[
        "run",
        "configs/s.yaml",
        "--executor",
        "local",
        "--mem",
        "2G",
    ])
    .fails(
        2,
        "--mem is a Slurm setting, and the executor is local (--executor local)",
    );
    p.lp_env(
        &["run", "configs/s.yaml", "--sbatch-arg=--qos=low"],
        ("LP_EXECUTOR", "local"),
    )
    .fails(
        2,
        "--sbatch-arg is a Slurm setting, and the executor is local (LP_EXECUTOR local)",
    );
    // The settings file: out-of-range values, a document that is not a mapping, a folder.
    let xdg = p.dir.join("xdg");
    let xdg = xdg.to_str().unwrap();
    let settings = |text: &str| p.write("xdg/lp/executor.yaml", text);
    let file = settings("executor: slurm\npoll_s: 1e20\n");
    let named = |what: &str| format!("{}: {what}", file.display());
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(
            2,
            &named("poll_s is 1e20; it must be between 0.01 and 3600"),
        );
    settings("executor: slurm\npoll_s: 1e-300\n");
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(2, &named("poll_s is 1e-300;"));
    settings("executor: slurm\nretries: 1000\n");
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(2, &named("retries is 1000, more than the 100 allowed"));
    settings("executor: slurm\ncommand_timeout_s: 0\n");
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(
            2,
            &named("command_timeout_s is 0; it must be between 0.1 and 3600"),
        );
    settings("executor: nosuch\n");
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(2, &named("executor: unknown executor `nosuch`"));
    settings("- executor\n- slurm\n");
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(2, &named("must be a mapping of settings"));
    std::fs::remove_file(&file).unwrap();
    std::fs::create_dir(&file).unwrap();
    p.lp_env(&["run", "configs/s.yaml"], ("XDG_CONFIG_HOME", xdg))
        .fails(2, &named("not a file"));
    assert!(p.objects().is_empty(), "a refused run computed something");
}

#[test]
fn a_slurm_that_does_not_answer_is_given_up_on_with_the_limit_named() {
    let p = Project::new("slurm-hang");
    p.write("configs/s.yaml", SYNTH);
    // An sbatch that hangs (as with slurmctld down), then would succeed: without the
    // limit the check passes after 30 s and the run fails later with another message. It
    // writes down its sleep's pid: the whole process group is killed at the limit.
    let pids = p.dir.join("pids");
    let sbatch = p.write(
        "fakebin/sbatch",
        &format!(
            "#!/bin/sh\nsleep 30 &\necho $! >> {}\nwait\nexit 0\n",
            pids.display()
        ),
    );
    std::fs::set_permissions(&sbatch, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    p.write("xdg/lp/executor.yaml", "command_timeout_s: 0.5\n");
    let path = format!(
        "{}:{}",
        p.dir.join("fakebin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    // `lp run` with the fake sbatch first on PATH and the settings above.
    let slurm_run = |shards: &str| {
        Run(p
            .cmd(&[
                "run",
                "configs/s.yaml",
                "--executor",
                "slurm",
                "--shards",
                shards,
            ])
            .env("PATH", &path)
            .env("XDG_CONFIG_HOME", p.dir.join("xdg"))
            .output()
            .unwrap())
    };
    let run = slurm_run("2");
    run.fails(
        2,
        "cannot run sbatch --test-only: no answer within 0.5 s (is slurmctld up?",
    );
    // One that exits at once but leaves a job holding its output pipe (a wrapper's
    // background process): its output never ends, which is a timeout too.
    std::fs::write(
        &sbatch,
        format!(
            "#!/bin/sh\nsleep 30 &\necho $! >> {}\nexit 0\n",
            pids.display()
        ),
    )
    .unwrap();
    let run = slurm_run("2");
    run.fails(2, "cannot run sbatch --test-only: no answer within 0.5 s");
    assert!(p.objects().is_empty(), "a refused run computed something");
    // Neither sleep outlived its command (killed with its group; init reaps them).
    let text = std::fs::read_to_string(&pids).unwrap();
    let alive = |pid: &str| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| !stat.contains(") Z "))
    };
    for pid in text.split_whitespace() {
        let t0 = Instant::now();
        while alive(pid) && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(!alive(pid), "sleep {pid} outlived its timed-out command");
    }
    assert_eq!(text.split_whitespace().count(), 2, "{text}");
    // One shard with Slurm: every stage is computed in the lp process, which says so.
    std::fs::write(&sbatch, "#!/bin/sh\nexit 0\n").unwrap();
    let run = slurm_run("1");
    run.ok();
    assert!(
        run.stderr()
            .contains("--shards is 1: with one shard every stage is computed here"),
        "{}",
        run.stderr()
    );
}

#[test]
fn a_stage_is_split_into_at_most_one_shard_per_row() {
    let p = Project::new("shards-rows");
    p.write("configs/s.yaml", SYNTH);
    let run = p.lp(&["run", "configs/s.yaml", "--shards", "500"]);
    run.ok();
    // SYNTH samples 100 environments: costs and features each in 100 shards, not 500.
    assert!(
        run.stderr()
            .contains("500 shards asked for, one per row of `sample`: 100"),
        "{}",
        run.stderr()
    );
    let whole = Project::new("shards-rows-whole");
    whole.write("configs/s.yaml", SYNTH);
    whole.lp(&["run", "-q", "configs/s.yaml"]).ok();
    assert_eq!(p.objects().len(), whole.objects().len() + 200);
    for (stage, key, _) in whole.keys("configs/s.yaml", &[]) {
        assert_eq!(
            whole.artifact_bytes(&key),
            p.artifact_bytes(&key),
            "{stage}"
        );
    }
}

#[test]
fn a_shard_task_whose_store_is_gone_creates_none() {
    let p = Project::new("shard-no-store");
    p.write("configs/s.yaml", SYNTH);
    let gone = p.dir.join("gone");
    let job = serde_json::json!({
        "stage_key": "a".repeat(64), "instance": "costs", "shards": 2,
        "config": p.dir.join("configs/s.yaml"), "sets": [], "root": gone,
    });
    let file = p.write("job.json", &serde_json::to_string(&job).unwrap());
    p.lp(&["shard", file.to_str().unwrap(), "0"])
        .fails(2, "holds no store");
    assert!(!gone.exists(), "lp shard created {}", gone.display());
}

#[test]
fn status_calls_what_a_run_in_progress_will_compute_running() {
    let p = Project::new("status-running");
    p.write("configs/s.yaml", SLOW);
    let mut run = p.spawn(&["run", "configs/s.yaml"]);
    assert!(run.wait_for("run   costs", Duration::from_secs(60)));
    let status = p.lp(&["status", "configs/s.yaml"]);
    status.ok();
    let table = status.stdout();
    let state = |stage: &str| {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("{stage} ")))
            .unwrap_or_else(|| panic!("no {stage} in {table}"));
        line.split_whitespace().nth(1).unwrap().to_string()
    };
    assert_eq!(state("sample"), "cached", "{table}");
    for stage in ["costs", "train_level@1", "report"] {
        assert_eq!(state(stage), "running", "{table}");
    }
    // Another config's stages are not running because this one's are.
    let other = p.lp(&["status", "configs/s.yaml", "--set", "seed=6"]);
    assert_eq!(other.stdout().lines().count(), table.lines().count());
    assert!(!other.stdout().contains("running"), "{}", other.stdout());
    // A sharded stage (the job file a Slurm run writes) says how far its shards are.
    let status_shows = |line: &str| {
        let status = p.lp(&["status", "configs/s.yaml"]);
        assert!(status.stdout().contains(line), "{}", status.stdout());
    };
    let costs = key_of(&p, "costs", &[]);
    write_costs_job(&p, &costs, 3);
    status_shows("costs            running (0/3 shards)");
    let (code, stderr) = run.finish(Duration::from_secs(120));
    assert_eq!(code, 0, "{stderr}");
    let after = p.lp(&["status", "configs/s.yaml"]);
    assert_eq!(after.stdout().lines().count(), table.lines().count());
    assert!(
        after.stdout().lines().all(|l| l.contains(" cached ")),
        "{}",
        after.stdout()
    );
    // With no run computing it, a stage whose shards are partly there is `partial`.
    std::fs::remove_dir_all(p.dir.join(format!("artifacts/objects/{costs}"))).unwrap();
    status_shows("costs            partial (0/3 shards)");
}
