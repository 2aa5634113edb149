//! `lp run CONFIG --sweep KEY=V1,V2,...` (issue 13, item 2): each point a normal run with
//! its own run record and report, sharing every artifact its key does not change, and a
//! sweep report of mean ± sd over the points; bad sweeps are refused before anything runs.

use crate::util::Project;

const SYNTH: &str = "name: sw\ndomain: synthetic\nseed: 3\nsample:\n  n_train: 60\n  n_validation: 20\n  n_test: 20\nlibrary:\n  n_elements: 6\ntrain:\n  lambdas: [1]\nevaluate:\n  bootstrap: 20\n";

/// The sweep report's data.json.
pub fn sweep_data(p: &Project, name: &str) -> serde_json::Value {
    let dir = p.dir.join(format!("reports/{name}.sweep"));
    assert!(
        dir.join("results.md").is_file(),
        "no sweep report in {}",
        dir.display()
    );
    serde_json::from_str(&std::fs::read_to_string(dir.join("data.json")).unwrap()).unwrap()
}

/// The test mean loss of (method, surrogate, k) in each point of a sweep report.
pub fn sweep_values(
    v: &serde_json::Value,
    method: &str,
    surrogate: &str,
    k: u64,
) -> (f64, f64, Vec<f64>) {
    let r = v["metrics"]["mean_loss"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == method && r["surrogate"] == surrogate && r["list_size"] == k)
        .unwrap_or_else(|| panic!("no {method}/{surrogate}/{k} in the sweep report"));
    let vals = r["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    (
        r["mean"].as_f64().unwrap(),
        r["sd"].as_f64().unwrap_or(f64::NAN),
        vals,
    )
}

#[test]
fn a_sweep_runs_each_point_shares_artifacts_and_reports_mean_and_sd() {
    let p = Project::new("sweep");
    p.write("configs/s.yaml", SYNTH);
    // Two keys: their product, the first varying slowest; lambdas share the costs.
    let r = p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--sweep",
        "seed=1,2",
        "--sweep",
        "train.lambdas=[1],[0.1, 10]",
    ]);
    r.ok();
    let out = r.stdout();
    let lines: Vec<&str> = out.lines().filter(|l| l.contains("stage(s)")).collect();
    assert_eq!(lines.len(), 4, "{out}");
    assert!(
        lines[0].contains("computed 10 stage(s), 0 cached (sw.seed-1.train.lambdas-1,"),
        "{out}"
    );
    // The second point changes only the learner: sample, library, costs, features and split are reused.
    assert!(
        lines[1].contains("computed 5 stage(s), 5 cached (sw.seed-1.train.lambdas-0.1_10,"),
        "{out}"
    );
    assert!(lines[3].contains("computed 5 stage(s), 5 cached"), "{out}");
    // Each point has its own report and run record.
    for name in [
        "sw.seed-1.train.lambdas-1",
        "sw.seed-2.train.lambdas-0.1_10",
    ] {
        assert!(
            p.dir
                .join("reports")
                .join(name)
                .join("results.md")
                .is_file(),
            "{name}"
        );
        assert!(p.dir.join("artifacts/runs").join(name).is_dir(), "{name}");
    }
    let v = sweep_data(&p, "sw");
    assert_eq!(v["points"].as_array().unwrap().len(), 4);
    // The values are the points' own metrics, and the summary their mean and sd.
    let (mean, sd, vals) = sweep_values(&v, "conseqopt", "square", 3);
    let sets = [
        ["seed=1", "train.lambdas=[1]"],
        ["seed=1", "train.lambdas=[0.1, 10]"],
        ["seed=2", "train.lambdas=[1]"],
        ["seed=2", "train.lambdas=[0.1, 10]"],
    ];
    for (set, got) in sets.iter().zip(&vals) {
        let m = p.metrics("configs/s.yaml", set);
        assert_eq!(
            *got,
            crate::util::loss(&m, "conseqopt", "square", 3, "test"),
            "{set:?}"
        );
    }
    let want = vals.iter().sum::<f64>() / 4.0;
    let want_sd = (vals.iter().map(|x| (x - want).powi(2)).sum::<f64>() / 3.0).sqrt();
    assert!(
        (mean - want).abs() < 1e-12 && (sd - want_sd).abs() < 1e-12,
        "{mean} {sd} {vals:?}"
    );
    let md = std::fs::read_to_string(p.dir.join("reports/sw.sweep/results.md")).unwrap();
    assert!(md.contains("## mean_loss") && md.contains("## solved_fraction") && md.contains(" ± "));
    // The chart (issue 13, item 4), linked from results.md.
    assert!(
        md.contains(
            "![test loss against list size, mean ± sd over the points](loss_vs_list_size.png)"
        ),
        "{md}"
    );
    crate::util::assert_chart(
        &p.dir.join("reports/sw.sweep/loss_vs_list_size.png"),
        800,
        500..=500,
        500,
    );
    // A rerun computes nothing.
    let r = p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--sweep",
        "seed=1,2",
        "--sweep",
        "train.lambdas=[1],[0.1, 10]",
    ]);
    assert_eq!(
        r.stdout().matches("nothing to do").count(),
        4,
        "{}",
        r.stdout()
    );
}

#[test]
fn a_sweep_over_pipelines_compares_what_they_compute() {
    let p = Project::new("sweep-pipes");
    p.write("configs/s.yaml", SYNTH);
    let shared = std::fs::read_to_string(p.dir.join("pipelines/list_prediction.yaml")).unwrap();
    p.write("pipelines/copy.yaml", &shared);
    p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--sweep",
        "pipeline=list_prediction,copy",
    ])
    .fails(
        2,
        "the points pipeline=list_prediction and pipeline=copy compute the same",
    );
    // One level instance instead of B (before December 25 a computation of its own, with
    // a report that still said B = 3) is refused at the point's pipeline check.
    let one_level: String = shared
        .lines()
        .filter(|l| !l.contains("levels:"))
        .map(|l| format!("{l}\n"))
        .collect();
    p.write("pipelines/one.yaml", &one_level);
    p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--sweep",
        "pipeline=list_prediction,one",
    ])
    .fails(
        2,
        "stage `train_level` (train_level) needs `levels: train.budget`",
    );
    assert!(p.objects().is_empty(), "a refused sweep computed something");
}

#[test]
fn a_sweep_takes_its_name_from_a_set_name() {
    let p = Project::new("sweep-name");
    p.write("configs/s.yaml", SYNTH);
    let sweep = |sets: &[&str]| {
        let mut a = vec!["run", "-q", "configs/s.yaml", "--sweep", "seed=1,2"];
        for s in sets {
            a.extend(["--set", s]);
        }
        p.lp(&a)
    };
    sweep(&["name=x", "seed=1"]).fails(2, "--sweep seed: the key is also given as --set seed=1");
    sweep(&["name=x"]).ok();
    for dir in ["x.sweep", "x.seed-1", "x.seed-2"] {
        assert!(p.dir.join("reports").join(dir).is_dir(), "reports/{dir}");
    }
}

#[test]
fn a_bad_sweep_is_refused_before_anything_runs() {
    let p = Project::new("sweep-bad");
    p.write("configs/s.yaml", SYNTH);
    let cases: &[(&[&str], &str)] = &[
        (&["--sweep", "train.nope=1,2"], "--sweep point train.nope=1"),
        (&["--sweep", "seed=1,abc"], "--sweep point seed=abc"),
        (
            &["--sweep", "train.lambdas=[1],oops"],
            "--sweep point train.lambdas=oops",
        ),
        (
            &["--sweep", "seed=1,,2"],
            "--sweep seed=1,,2: value 2 of `seed` is empty",
        ),
        (&["--sweep", "seed"], "--sweep seed: expected KEY=V1,V2,..."),
        (
            &["--sweep", "seed=1", "--sweep", "seed=2"],
            "--sweep seed: the key is swept twice",
        ),
        (
            &["--sweep", "seed=1,2", "--set", "seed=3"],
            "--sweep seed: the key is also given as --set seed=3",
        ),
        (&["--sweep", "name=a,b"], "--sweep name:"),
        (
            &["--sweep", "train.lambdas=[1],[0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014, 0.015, 0.016, 0.017, 0.018, 0.019, 0.020, 0.021, 0.022, 0.023, 0.024, 0.025]"],
            "characters long, more than the 100 a name may have",
        ),
        (
            &["--sweep", "train.lambdas=[1],[2]", "--set", "train={budget: 2}"],
            "--sweep train.lambdas: it overlaps --set train={budget: 2}",
        ),
        (
            &["--sweep", "train={budget: 2}", "--sweep", "train.budget=1,2"],
            "--sweep train and --sweep train.budget overlap",
        ),
        // Values equal once read: one run counted twice, with a spread of zero.
        (
            &["--sweep", "seed=1,1"],
            "--sweep: the points seed=1 and seed=1 compute the same artifacts (one run counted twice); give each value once",
        ),
        (
            &["--sweep", "seed=1,0x1"],
            "--sweep: the points seed=1 and seed=0x1 compute the same artifacts",
        ),
        (
            &["--sweep", "evaluate.confidence=0.9,0.90"],
            "the points evaluate.confidence=0.9 and evaluate.confidence=0.90 compute the same",
        ),
    ];
    for (args, needle) in cases {
        let mut a = vec!["run", "configs/s.yaml"];
        a.extend_from_slice(args);
        p.lp(&a).fails(2, needle);
    }
    // Too many points: refused before any is resolved (101 x 101 > 10,000).
    let many: String = (1..=101)
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let (seeds, tests) = (format!("seed={many}"), format!("sample.n_test={many}"));
    p.lp(&["run", "configs/s.yaml", "--sweep", &seeds, "--sweep", &tests])
        .fails(
            2,
            "--sweep: 10201 points (values per key: 101 x 101) are more than the 10000 a sweep may have",
        );
    // A pipeline without evaluate has nothing to summarise: refused before any point runs.
    p.write(
        "pipelines/nolevels.yaml",
        "stages:\n  sample: {}\n  library:\n    needs: [sample]\n",
    );
    p.write(
        "configs/n.yaml",
        &format!("{SYNTH}pipeline: nolevels\n").replace("name: sw", "name: nl"),
    );
    p.lp(&["run", "configs/n.yaml", "--sweep", "seed=1,2"])
        .fails(
            2,
            "--sweep point seed=1: the pipeline has no evaluate stage",
        );
    assert!(p.objects().is_empty(), "nothing ran");
}
