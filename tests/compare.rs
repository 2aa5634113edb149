//! `lp compare` (issue 13, item 3): test metrics of runs side by side, the difference to
//! the first and a paired bootstrap interval over the shared test environments; runs over
//! different test sets are refused unless --unpaired.

use crate::util::{import_config, long_costs, loss, Project};

const A: &str = "name: a\ndomain: synthetic\nseed: 3\nsample:\n  n_train: 60\n  n_validation: 20\n  n_test: 30\nlibrary:\n  n_elements: 6\ntrain:\n  lambdas: [1]\nevaluate:\n  bootstrap: 20\n";

fn json(p: &Project, args: &[&str]) -> serde_json::Value {
    let mut a = vec!["compare", "--json"];
    a.extend_from_slice(args);
    let r = p.lp(&a);
    r.ok();
    serde_json::from_str(&r.stdout()).unwrap()
}

#[test]
fn compare_pairs_runs_on_their_shared_test_environments() {
    let p = Project::new("compare");
    p.write("configs/a.yaml", A);
    p.write(
        "configs/b.yaml",
        &A.replace("name: a", "name: b")
            .replace("[1]", "[0.01, 100]"),
    );
    p.lp(&["compare", "configs/a.yaml", "configs/b.yaml"])
        .fails(
            2,
            "a: its artifacts are not in the cache; `lp run configs/a.yaml` computes them",
        );
    for c in ["configs/a.yaml", "configs/b.yaml"] {
        p.lp(&["run", "-q", c]).ok();
    }
    let v = json(&p, &["configs/a.yaml", "configs/b.yaml"]);
    assert_eq!(v["runs"], serde_json::json!(["a", "b"]));
    assert_eq!(v["paired"], true);
    let (ma, mb) = (
        p.metrics("configs/a.yaml", &[]),
        p.metrics("configs/b.yaml", &[]),
    );
    let rows = v["rows"].as_array().unwrap();
    assert!(rows.len() >= 13, "learned, static and oracle rows");
    for r in rows {
        let (m, s, k) = (
            r["method"].as_str().unwrap(),
            r["surrogate"].as_str().unwrap_or("none"),
            r["list_size"].as_u64().unwrap() as u32,
        );
        // The per-environment losses average to evaluate's mean loss.
        let means: Vec<f64> = r["mean_loss"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert!(
            (means[0] - loss(&ma, m, s, k, "test")).abs() < 1e-12,
            "{m}/{s}/{k}"
        );
        assert!(
            (means[1] - loss(&mb, m, s, k, "test")).abs() < 1e-12,
            "{m}/{s}/{k}"
        );
        let d = &r["diff"][0];
        let diff = d["diff"].as_f64().unwrap();
        assert!((diff - (means[1] - means[0])).abs() < 1e-12);
        let (lo, hi) = (
            d["ci_low"].as_f64().unwrap(),
            d["ci_high"].as_f64().unwrap(),
        );
        assert!(
            lo <= diff + 1e-12 && diff <= hi + 1e-12,
            "{m}/{s}/{k}: {diff} not in [{lo}, {hi}]"
        );
    }
    // Recorded runs by name give the same; Markdown by default.
    assert_eq!(json(&p, &["a", "b"]), v);
    let md = p.lp(&["compare", "a", "b"]);
    md.ok();
    assert!(
        md.stdout().contains("| b - a [95% paired CI] |"),
        "{}",
        md.stdout()
    );
    assert!(
        md.stdout().contains("(30 environments, shared)"),
        "{}",
        md.stdout()
    );
    // A sweep's points.
    p.lp(&[
        "run",
        "-q",
        "configs/a.yaml",
        "--sweep",
        "train.lambdas=[1],[10]",
    ])
    .ok();
    let s = json(&p, &["a.sweep"]);
    assert_eq!(
        s["runs"],
        serde_json::json!(["a.train.lambdas-1", "a.train.lambdas-10"])
    );
    assert_eq!(s["paired"], true);
    // Other test environments: refused, unless --unpaired (no intervals then).
    p.lp(&[
        "run",
        "-q",
        "configs/a.yaml",
        "--set",
        "seed=9",
        "--set",
        "name=a9",
    ])
    .ok();
    p.lp(&["compare", "a", "a9"])
        .fails(2, "a and a9 have different test environments");
    let u = json(&p, &["a", "a9", "--unpaired"]);
    assert_eq!(u["paired"], false);
    assert!(u["rows"][0]["diff"][0]["ci_low"].is_null());
    // Unpaired runs with test sets of different sizes: each run's count is said.
    let a25 = ["sample.n_test=25", "name=a25"];
    p.lp(&[
        "run",
        "-q",
        "configs/a.yaml",
        "--set",
        a25[0],
        "--set",
        a25[1],
    ])
    .ok();
    let md = p.lp(&["compare", "a", "a25", "--unpaired"]);
    md.ok();
    assert!(
        md.stdout()
            .contains("(30 / 25 environments; test sets differ: unpaired)"),
        "{}",
        md.stdout()
    );
    // A recorded run whose artifacts are gone: the hint is its own command, overrides too.
    std::fs::remove_dir_all(p.artifact_dir("configs/a.yaml", "evaluate", &a25[..])).unwrap();
    p.lp(&["compare", "a", "a25"]).fails(
        2,
        "a25: its artifacts are not in the cache; `lp run configs/a.yaml --set \
         sample.n_test=25 --set name=a25` computes them",
    );
    // Bad input.
    p.lp(&["compare", "a"]).fails(2, "at least two runs");
    p.lp(&["compare", "a", "nope"]).fails(
        2,
        "nope: neither a config file nor the name of a recorded run",
    );
    p.lp(&["compare", "a", "b", "--confidence", "2"])
        .fails(2, "--confidence must be in (0, 1)");
    p.lp(&["compare", "a", "b", "--bootstrap", "18446744073709551615"])
        .fails(2, "--bootstrap must be at most 1000000");
    // A hand-edited sweep whose point names a sweep (itself): the point is looked up as a
    // recorded run only, not recursed into.
    p.write(
        "reports/loop.sweep/data.json",
        r#"{"points": [{"name": "loop.sweep"}]}"#,
    );
    p.lp(&["compare", "loop.sweep", "a"]).fails(
        2,
        "loop.sweep: neither a config file nor the name of a recorded run",
    );
    // A sweep report whose points cannot be read is said to be unreadable.
    p.write("reports/bad.sweep/data.json/x", "");
    p.lp(&["compare", "bad.sweep", "a"])
        .fails(2, "bad.sweep/data.json: cannot read the sweep's points");
}

#[test]
fn a_feature_ablation_on_imported_data_is_paired() {
    // One costs file, two feature sets: the same environments, so the runs pair (the
    // sample of imported data holds the features too, which made them "different").
    let p = Project::new("compare-ablation");
    let costs = long_costs(40, 3, |e, j| ((e * 7 + j * 3) % 5).to_string());
    let full: String = (0..40)
        .map(|e| format!("{e},{},{}\n", e % 5, e % 3))
        .collect();
    let half: String = (0..40).map(|e| format!("{e},{}\n", e % 5)).collect();
    p.write("d/costs.csv", &costs);
    p.write("d/full.csv", &format!("env_id,a,b\n{full}"));
    p.write("d/half.csv", &format!("env_id,a\n{half}"));
    let train = "train:\n  budget: 2\n  lambdas: [1]\n  marginals: [in_sample]\nevaluate:\n  \
                 bootstrap: 20\n";
    let config = |name: &str, costs: &str, features: &str| {
        let text = import_config(costs, features, train);
        p.write(
            &format!("configs/{name}.yaml"),
            &format!("name: {name}\n{text}"),
        );
    };
    for (name, features) in [("full", "d/full.csv"), ("half", "d/half.csv")] {
        config(name, "d/costs.csv", features);
        p.lp(&["run", "-q", &format!("configs/{name}.yaml")]).ok();
    }
    let v = json(&p, &["configs/full.yaml", "configs/half.yaml"]);
    assert_eq!(v["paired"], true, "{v}");
    // Other costs are other environments: still refused.
    p.write("d/costs2.csv", &costs.replace(",4,test", ",3,test"));
    config("other", "d/costs2.csv", "d/full.csv");
    p.lp(&["run", "-q", "configs/other.yaml"]).ok();
    p.lp(&["compare", "configs/full.yaml", "configs/other.yaml"])
        .fails(2, "full and other have different test environments");
}
