//! The reduced case-study pipelines (configs/ci/*.yaml) end to end, checked for
//! the paper's qualitative result.

use crate::predict::{
    assert_numpy_agrees, assert_predict_matches_evaluate, of_env, predict, test_envs,
};
use crate::util::{import_config, long_costs, loss, Project};

#[test]
fn manipulator_real_data_beats_the_static_list() {
    let p = Project::new("manipulator");
    p.link_repo("data");
    p.copy_config("configs/ci/manipulator.yaml");
    let config = "configs/ci/manipulator.yaml";
    p.lp(&["run", "-q", config]).ok();
    let m = p.metrics(config, &[]);
    // lp predict (issue 13): the stored test predictions (per-element weights), and the
    // feature rows phi(x, xi) of one environment in CSV, one row per element.
    let got = assert_predict_matches_evaluate(&p, config);
    let t = test_envs(&p, config, false);
    let (l, d) = (30, 17);
    let (w, phi) = t.f64_fixed("phi").unwrap();
    assert_eq!(w, l * d);
    let id = t.u32("env_id").unwrap()[0];
    let names: Vec<String> = (1..=d).map(|c| format!("f{c}")).collect();
    let mut csv = format!("env_id,element_id,{}\n", names.join(","));
    for j in 0..l {
        let v: Vec<String> = phi[j * d..(j + 1) * d]
            .iter()
            .map(|x| format!("{x:?}"))
            .collect();
        csv.push_str(&format!("{id},{j},{}\n", v.join(",")));
    }
    p.write("rows.csv", &csv);
    assert_eq!(
        of_env(&predict(&p, config, "rows.csv", &[]), id),
        of_env(&got, id)
    );
    let short: String = csv.lines().take(l).map(|s| format!("{s}\n")).collect();
    p.write("short.csv", &short);
    p.lp(&["predict", config, "--env", "short.csv"]).fails(
        2,
        &format!(
            "short.csv:2: env {id} has no feature row for element {}",
            l - 1
        ),
    );
    // The data README's static-list reference, 0.222 / 0.099 / 0.075 failures:
    // the greedy list [27, 19, 17] fails 47, 21 and 16 of the 212 test
    // environments (recomputed from data/ with a separate Python script).
    let stat: Vec<f64> = (1..=3)
        .map(|k| loss(&m, "static", "none", k, "test"))
        .collect();
    for (got, failures) in stat.iter().zip([47.0, 21.0, 16.0]) {
        assert!(
            (got * 212.0 - failures).abs() < 1e-9,
            "static list {stat:?}: expected {failures} of 212 failures"
        );
    }
    let best = ["hinge", "square"]
        .iter()
        .map(|s| loss(&m, "conseqopt", s, 3, "test"))
        .fold(f64::INFINITY, f64::min);
    assert!(
        best < stat[2],
        "learned list of 3 {best} vs static {}",
        stat[2]
    );
    let single = loss(&m, "conseqopt", "square", 1, "test");
    assert!(
        single < stat[0],
        "learned single {single} vs static {}",
        stat[0]
    );
}

#[test]
fn a_malformed_dataset_is_named_with_its_line() {
    let p = Project::new("baddata");
    p.write("d/train.txt", "1 1 1 7|qf 1:0.5 2:1.0\n0 1 1 7|qf 1:0.25\n");
    p.write("d/val.txt", "1 1 1 8|qf 1:0.5 2:1.0\n");
    p.write("d/test.txt", "1 1 1 9|qf 1:0.5 2:1.0\n");
    p.write(
        "configs/b.yaml",
        "domain: import\nsample:\n  format: vw\n  train: d/train.txt\n  validation: d/val.txt\n  test: d/test.txt\n",
    );
    p.lp(&["run", "configs/b.yaml"])
        .fails(1, "d/train.txt:2: line has 1 feature dimensions");
    p.write("configs/b.yaml", "domain: import\nsample:\n  format: vw\n  train: d/nope.txt\n  validation: d/val.txt\n  test: d/test.txt\n");
    p.lp(&["run", "configs/b.yaml"]).fails(
        2,
        "configs/b.yaml:4:3: sample.train: cannot read data file d/nope.txt",
    );
    // From another directory, with --root: the path read under the root is named too.
    let root = p.dir.to_str().unwrap().to_string();
    let elsewhere = std::process::Command::new(crate::util::LP)
        .args(["--root", &root, "run", &format!("{root}/configs/b.yaml")])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&elsewhere.stderr);
    assert_eq!(elsewhere.status.code(), Some(2), "{said}");
    assert!(
        said.contains(&format!(
            "d/nope.txt (read as {root}/d/nope.txt, under the project root)"
        )),
        "{said}"
    );
    // Nothing half-written: only complete objects (the sample stage failed).
    p.assert_objects_complete();
}

#[test]
fn an_imported_dataset_that_training_cannot_use_is_refused_with_its_sizes() {
    let p = Project::new("import-sizes");
    // Two elements per environment (a blank line after each), the last feature index
    // `dim`: VW lines `cost 1 1 env_id|qf index:value ...`.
    let data = |name: &str, envs: usize, dim: usize| {
        let mut text = String::new();
        for e in 0..envs {
            for j in 0..2 {
                let cost = (e + j) % 2;
                text += &format!("{cost} 1 1 {}|qf 1:0.5 {dim}:0.25\n", e + 1);
            }
            text += "\n";
        }
        p.write(&format!("d/{name}.txt"), &text);
    };
    let config = |budget: usize, weights: bool| {
        p.write(
            "configs/b.yaml",
            &format!(
                "domain: import\nsample:\n  format: vw\n  train: d/train.txt\n  validation: \
                 d/val.txt\n  test: d/test.txt\ntrain:\n  budget: {budget}\n  \
                 element_weights: {weights}\n  lambdas: [1]\n"
            ),
        );
    };
    for (name, envs) in [("train", 6), ("val", 2), ("test", 2)] {
        data(name, envs, 3);
    }
    // The library's size is known from the data only: checked when training starts
    // (it gave a list of 3 from 2 elements, exit 0).
    config(3, false);
    p.lp(&["run", "configs/b.yaml"]).fails(
        1,
        "train.budget is 3, longer than the library (L = 2, from the costs)",
    );
    // Fewer training environments than the default folds: the fix is in the message.
    data("train", 3, 3);
    config(2, false);
    p.lp(&["run", "configs/b.yaml"]).fails(
        1,
        "train.folds is 5, more than the 3 training environments: set train.folds to at most \
         3, or train.marginals: [in_sample]",
    );
    // 670 bytes of data with a feature index of a million, times the library with
    // element weights: 6e7 values to train on (5,168 MiB peak with one lambda, hinge only).
    for (name, envs) in [("train", 6), ("val", 2), ("test", 2)] {
        data(name, envs, 1_000_000);
    }
    config(2, true);
    p.lp(&["run", "configs/b.yaml"]).fails(
        1,
        "the training features would hold 60000040 values (20 rows of 3000002 features with \
         train.element_weights), more than lp's limit of 50000000",
    );
    p.assert_objects_complete();
}

#[test]
fn imported_costs_whose_losses_overflow_are_refused_naming_the_environment() {
    let p = Project::new("import-overflow");
    // Environment 1's costs span 3.4e308: its losses would be infinite.
    let costs = long_costs(4, 2, |e, j| match (e, j) {
        (1, 0) => "-1.7e308".to_string(),
        (1, 1) => "1.7e308".to_string(),
        _ => format!("{}", (e + j) % 2),
    });
    let features: String = (0..4)
        .map(|e| format!("{e},{}\n", e as f64 * 0.5))
        .collect();
    p.write_import(
        "configs/b.yaml",
        [
            ("d/costs.csv", &costs),
            ("d/features.csv", &format!("env_id,a\n{features}")),
        ],
        "train:\n  budget: 2\n  marginals: [in_sample]\n",
    );
    p.lp(&["run", "configs/b.yaml"]).fails(
        1,
        "d/costs.csv: environment 1: its costs run from -1.7e308 to 1.7e308, further apart \
         than a double can hold",
    );
    // Each span finite, their sum (a mean's numerator) not.
    p.write(
        "d/costs.csv",
        &costs
            .replace("-1.7e308", "0")
            .replace("1.7e308", "1e308")
            .replace("0,1,1,train", "0,1,1e308,train"),
    );
    p.lp(&["run", "configs/b.yaml"]).fails(
        1,
        "d/costs.csv: environment 1: its costs run from 0 to 1e308, the costs' spans (largest \
         minus smallest per environment) add up beyond what a double can hold by here",
    );
    p.assert_objects_complete();
}

#[test]
fn a_report_says_when_the_features_left_nothing_to_fit() {
    let p = Project::new("import-cancel");
    let costs = long_costs(40, 3, |e, j| ((e * 7 + j * 3) % 5).to_string());
    // The same for every element: centring over the library cancels it.
    let features: String = (0..40)
        .flat_map(|e| (0..3).map(move |j| format!("{e},{j},{}\n", (e % 3) as f64)))
        .collect();
    p.write("d/costs.csv", &costs);
    p.write(
        "d/features.csv",
        &format!("env_id,element_id,a\n{features}"),
    );
    let config = |weights: bool| {
        p.write(
            "configs/b.yaml",
            &import_config(
                "d/costs.csv",
                "d/features.csv",
                &format!(
                    "train:\n  budget: 2\n  lambdas: [1]\n  marginals: [in_sample]\n  \
                     element_weights: {weights}\nevaluate:\n  bootstrap: 20\n"
                ),
            ),
        );
    };
    let report = || std::fs::read_to_string(p.dir.join("reports/b/results.md")).unwrap();
    config(false);
    p.lp(&["run", "-q", "configs/b.yaml"]).ok();
    let md = report();
    assert!(
        md.contains(
            "**Scorers that are all zeros** (every score 0, so the level predicts \
             element 0 everywhere): level 1 conseqopt hinge; level 1 conseqopt square;"
        ),
        "{md}"
    );
    // With per-element weights the features no longer cancel.
    config(true);
    p.lp(&["run", "-q", "configs/b.yaml"]).ok();
    let md = report();
    assert!(
        !md.contains("conseqopt hinge; level 1 conseqopt square"),
        "{md}"
    );
    // A bias feature is for phi(x): on these phi(x, xi) features it would change nothing
    // but the levels' cache key, so it is refused, as per-element weights on phi(x) are.
    p.lp(&["run", "-q", "configs/b.yaml", "--set", "train.bias=[1,2]"])
        .fails(1, "train.bias is for phi(x) features");
    p.write(
        "configs/x.yaml",
        &import_config(
            "d/costs.csv",
            "d/envfeatures.csv",
            "train:\n  budget: 2\n  lambdas: [1]\n  element_weights: true\n",
        ),
    );
    let rows: String = (0..40).map(|e| format!("{e},{}\n", e % 3)).collect();
    p.write("d/envfeatures.csv", &format!("env_id,a\n{rows}"));
    p.lp(&["run", "-q", "configs/x.yaml"])
        .fails(1, "train.element_weights is for phi(x, xi) features");
    p.assert_objects_complete();
}

#[test]
fn solved_is_relative_to_the_costs_scale() {
    // Costs of about 1e-13: an absolute tolerance of 1e-12 called every list "solved".
    let p = Project::new("import-tiny");
    let costs = long_costs(40, 4, |e, j| format!("{}e-13", (e * 7 + j * 3) % 5));
    let features: String = (0..40)
        .map(|e| format!("{e},{}\n", (e % 5) as f64))
        .collect();
    p.write_import(
        "configs/b.yaml",
        [
            ("d/costs.csv", &costs),
            ("d/features.csv", &format!("env_id,a\n{features}")),
        ],
        "train:\n  budget: 2\n  lambdas: [1]\n  marginals: [in_sample]\nevaluate:\n  \
         bootstrap: 20\n",
    );
    p.lp(&["run", "-q", "configs/b.yaml"]).ok();
    let m = p.metrics("configs/b.yaml", &[]);
    let solved = |method: &str| {
        m.iter()
            .find(|r| r.method == method && r.split == "test" && r.list_size == 1)
            .unwrap()
            .solved_fraction
    };
    // Each element is best in a fifth to a half of the environments: a random one is not
    // always right, nor is the first element.
    assert!(solved("random") < 0.9, "random {}", solved("random"));
    assert!(solved("static") < 1.0, "static {}", solved("static"));
    assert_eq!(solved("oracle"), 1.0);
    // The report writes these losses in scientific notation, every one of them (at 4
    // decimals each read 0.0000); the oracle's zeros stay zeros.
    let md = std::fs::read_to_string(p.dir.join("reports/b/results.md")).unwrap();
    let single = |section: &str| {
        md.lines()
            .skip_while(|l| !l.starts_with(section))
            .find(|l| l.starts_with("| single element"))
            .unwrap()
    };
    let paper = single("## The paper's table");
    assert!(
        paper.contains("e-13 [") && paper.contains("e-14"),
        "{paper}"
    );
    let oracle_col = single("## Every method, test split: mean loss");
    assert!(
        oracle_col.ends_with("0.0000 [0.0000, 0.0000] |"),
        "{oracle_col}"
    );
}

fn ci_case(config: &str, stem: &str) -> (Project, Vec<crate::util::MetricRow>) {
    let p = Project::new(stem);
    p.copy_config(config);
    p.lp(&["run", "-q", config]).ok();
    let report = p.dir.join(format!("reports/ci-{stem}"));
    assert!(report.join("results.md").is_file());
    assert!(
        report.join("figures.png").is_file(),
        "no figures in {}",
        report.display()
    );
    // The charts (issue 13, item 4): test loss against list size, and per level (3
    // panels of 560 x 400 in a row, 8 px apart, under a one-line title) the
    // validation loss against lambda, linked from results.md.
    crate::util::assert_chart(&report.join("loss_vs_list_size.png"), 800, 500..=500, 500);
    crate::util::assert_chart(
        &report.join("validation_vs_lambda.png"),
        3 * 560 + 4 * 8,
        400 + 2 * 8 + 30..=400 + 2 * 8 + 70,
        300,
    );
    let md = std::fs::read_to_string(report.join("results.md")).unwrap();
    assert!(
        md.contains("](validation_vs_lambda.png)") && md.contains("](loss_vs_list_size.png)"),
        "{md}"
    );
    let m = p.metrics(config, &[]);
    (p, m)
}

#[test]
fn heuristics_ci_shows_the_papers_effect() {
    let config = "configs/ci/heuristics.yaml";
    let (p, m) = ci_case(config, "heuristics");
    // lp predict (issue 13): the stored test predictions, numpy's, and the two blocks
    // of one environment in YAML.
    let got = assert_predict_matches_evaluate(&p, config);
    assert_numpy_agrees(&p, config, &got);
    let t = test_envs(&p, config, false);
    let (id, xu, xl) = (
        t.u32("env_id").unwrap()[0],
        t.f64("x_upper").unwrap()[0],
        t.f64("x_lower").unwrap()[0],
    );
    p.write(
        "one.yaml",
        &format!("env_id: {id}\nx_upper: {xu:?}\nx_lower: {xl:?}\n"),
    );
    assert_eq!(
        of_env(&predict(&p, config, "one.yaml", &[]), id),
        of_env(&got, id)
    );
    p.write("bad.yaml", "x_upper: 0.1\n");
    p.lp(&["predict", config, "--env", "bad.yaml"])
        .fails(2, "bad.yaml: field `x_lower`: is required");
    for s in ["hinge", "square"] {
        let single = loss(&m, "conseqopt", s, 1, "test");
        let list = loss(&m, "conseqopt", s, 3, "test");
        assert!(list < 0.7 * single, "{s}: list {list} vs single {single}");
    }
    let best3 = ["hinge", "square"]
        .iter()
        .map(|s| loss(&m, "conseqopt", s, 3, "test"))
        .fold(f64::INFINITY, f64::min);
    assert!(best3 < loss(&m, "static", "none", 3, "test"));
}

#[test]
fn seeds2d_ci_shows_the_papers_effect() {
    let config = "configs/ci/seeds2d.yaml";
    let (p, m) = ci_case(config, "seeds2d");
    // lp predict (issue 13): the stored test predictions (appended lists too), numpy's,
    // and the squares of two environments in CSV.
    let got = assert_predict_matches_evaluate(&p, config);
    assert_numpy_agrees(&p, config, &got);
    let t = test_envs(&p, config, false);
    let (w, c) = t.f64_fixed("centers").unwrap();
    let ids = t.u32("env_id").unwrap();
    let mut csv = "env_id,centers\n".to_string();
    for (r, id) in ids.iter().enumerate().take(2) {
        let pairs: Vec<String> = c[r * w..(r + 1) * w]
            .chunks(2)
            .map(|xy| format!("[{:?}, {:?}]", xy[0], xy[1]))
            .collect();
        csv.push_str(&format!("{id},\"[{}]\"\n", pairs.join(", ")));
    }
    p.write("two.csv", &csv);
    let two = predict(&p, config, "two.csv", &[]);
    for &id in &ids[..2] {
        assert_eq!(of_env(&two, id), of_env(&got, id));
    }
    p.write("bad.csv", "env_id,centers\n1,\"[[0.5, 0.5, 0.1]]\"\n");
    p.lp(&["predict", config, "--env", "bad.csv"]).fails(
        2,
        "bad.csv:2: field `centers`: item 1 is [0.5,0.5,0.1], expected [x, y]",
    );
    // Sweeps (issue 13, item 2): the CI config over 3 seeds; seed 1 is the run above.
    let r = p.lp(&["run", "-q", config, "--sweep", "seed=1,2,3"]);
    r.ok();
    assert!(r.stdout().contains("sweep of 3 points"), "{}", r.stdout());
    let v = crate::sweep::sweep_data(&p, "ci-seeds2d");
    // The sweep's chart: mean loss against list size with bands of ± 1 sd (sd > 0
    // below, so the bands have area: light, translucent colour in the plot).
    let dir = p.dir.join("reports/ci-seeds2d.sweep");
    let px = crate::util::assert_chart(&dir.join("loss_vs_list_size.png"), 800, 500..=500, 500);
    let light = |c: [u8; 3]| c.iter().all(|&v| v >= 150);
    let band = crate::util::chromatic(&px, 800, (100..700, 60..440), light);
    assert!(band > 2000, "{band} band pixels");
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    assert!(md.contains("](loss_vs_list_size.png)"), "{md}");
    let (mean, sd, vals) = crate::sweep::sweep_values(&v, "conseqopt", "hinge", 3);
    assert_eq!(vals.len(), 3);
    assert_eq!(
        vals[0],
        loss(&m, "conseqopt", "hinge", 3, "test"),
        "seed 1 is the base run"
    );
    assert!(
        sd > 0.0 && (mean - vals.iter().sum::<f64>() / 3.0).abs() < 1e-12,
        "{vals:?}"
    );
    let single = loss(&m, "conseqopt", "hinge", 1, "test");
    let list = loss(&m, "conseqopt", "hinge", 3, "test");
    assert!(list < 0.7 * single, "list {list} vs single {single}");
    // Loss regression (Dey et al.) does worse than loss-sensitive classification
    // (the paper's Table 4), appended features (eq. 25) do better (Table 6).
    assert!(loss(&m, "loss_regression", "none", 3, "test") > list);
    assert!(loss(&m, "appended", "hinge", 3, "test") < list);
}

#[test]
fn planners_ci_shows_the_papers_effect() {
    // Case D reduced (a fifth of each planner's calibrated budget, 200 training
    // environments): a list of 3 planners against one, per surrogate, and the
    // better surrogate's list against the static list (the paper's Table 12).
    let config = "configs/ci/planners.yaml";
    let (p, m) = ci_case(config, "planners");
    // lp predict (issue 13): the stored test predictions, and the discs of two
    // environments in JSON.
    let got = assert_predict_matches_evaluate(&p, config);
    let t = test_envs(&p, config, false);
    let ids = t.u32("env_id").unwrap();
    let mut envs = Vec::new();
    for (r, id) in ids.iter().enumerate().take(2) {
        let discs: Vec<String> = t
            .f64_row("discs", r)
            .unwrap()
            .chunks(3)
            .map(|d| format!("[{:?}, {:?}, {:?}]", d[0], d[1], d[2]))
            .collect();
        envs.push(format!(
            "{{\"env_id\": {id}, \"discs\": [{}]}}",
            discs.join(", ")
        ));
    }
    p.write("two.json", &format!("[{}]", envs.join(",\n")));
    let two = predict(&p, config, "two.json", &[]);
    for &id in &ids[..2] {
        assert_eq!(of_env(&two, id), of_env(&got, id));
    }
    p.write("bad.json", "{\"discs\": [[1000, 1000, \"big\"]]}");
    p.lp(&["predict", config, "--env", "bad.json"]).fails(
        2,
        "bad.json: field `discs`: item 1.3: expected a number, found \"big\"",
    );
    for s in ["hinge", "square"] {
        let single = loss(&m, "conseqopt", s, 1, "test");
        let list = loss(&m, "conseqopt", s, 3, "test");
        assert!(list < 0.7 * single, "{s}: list {list} vs single {single}");
    }
    let best3 = ["hinge", "square"]
        .iter()
        .map(|s| loss(&m, "conseqopt", s, 3, "test"))
        .fold(f64::INFINITY, f64::min);
    assert!(best3 < loss(&m, "static", "none", 3, "test"));
}

/// Files as polars, pandas and pyarrow write them by default, and a CSV with a
/// byte-order mark, CRLF and quoted fields: `lp run` imports each, and all give
/// the same costs and features tables.
#[test]
fn import_reads_what_polars_pandas_pyarrow_and_csv_write() {
    let py = crate::util::python();
    let p = Project::new("import-tools");
    let out = std::process::Command::new(py)
        .arg(crate::util::repo().join("tests/python/write_import_data.py"))
        .arg(p.dir.join("d"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "write_import_data.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let variants = [
        ("polars", "parquet", "parquet"),
        ("pandas", "parquet", "parquet"),
        ("pyarrow", "parquet", "parquet"),
        ("csv", "csv", "csv"),
    ];
    let mut tables = Vec::new();
    for (tool, c, f) in variants {
        let config = format!("configs/{tool}.yaml");
        p.write(
            &config,
            &format!(
                "domain: import\nseed: 1\nsample:\n  format: long\n  costs: d/{tool}/costs.{c}\n  features: d/{tool}/features.{f}\ntrain:\n  budget: 2\n  lambdas: [1]\nevaluate:\n  bootstrap: 20\n"
            ),
        );
        p.lp(&["run", "-q", &config]).ok();
        let read = |stage: &str| {
            let dir = p.artifact_dir(&config, stage, &[]);
            lp::io::read_parquet(std::fs::read(dir.join("data.parquet")).unwrap())
                .unwrap()
                .0
        };
        tables.push((tool, read("costs"), read("features")));
    }
    let (_, costs, features) = &tables[0];
    assert_eq!(costs.n_rows(), 30 * 4);
    assert_eq!(features.f64_fixed("phi").unwrap().0, 3);
    for (tool, c, f) in &tables[1..] {
        assert_eq!(c, costs, "{tool} costs differ from polars'");
        assert_eq!(f, features, "{tool} features differ from polars'");
    }
    // A header without rows is named as such, whichever tool wrote it (pandas' row group
    // with no rows was called a corrupt file).
    for tool in ["pandas", "polars"] {
        let config = format!("configs/empty_{tool}.yaml");
        p.write(
            &config,
            &format!(
                "domain: import\nsample:\n  format: long\n  costs: d/empty/costs_{tool}.parquet\n  features: d/polars/features.parquet\n"
            ),
        );
        p.lp(&["run", "-q", &config]).fails(
            1,
            &format!("costs_{tool}.parquet: no rows: the costs file has a header but no data"),
        );
    }
}

/// `scripts/ompl/compare.py`'s intervals against OMPL C++: identical runs give a difference
/// of 0 with an interval of width 0, an implementation that solves every run where OMPL
/// solves half of them gets a difference whose interval excludes 0, and runs only one side
/// made are left out.
#[test]
fn ompl_comparison_intervals_resample_environments() {
    let py = crate::util::python();
    let p = Project::new("ompl-compare");
    let run = |imp: &str, env: u32, seed: u32, first: Option<u32>| {
        format!(
            "{{\"impl\":\"{imp}\",\"env_id\":{env},\"seed\":{seed},\"planner\":\"LBTRRT\",\
             \"config\":1,\"budget_kind\":\"checks\",\"budget\":10000,\"solved\":{},\
             \"length\":{},\"checks\":10000,\"first_solution_checks\":{}}}\n",
            first.is_some(),
            first.map_or("null".into(), |_| "2100.0".to_string()),
            first.map_or("null".into(), |c| c.to_string()),
        )
    };
    let (mut ompl, mut same, mut better) = (String::new(), String::new(), String::new());
    for env in 0..12 {
        for seed in 1..=4 {
            // OMPL solves the odd seeds, at a number of checks that varies by environment.
            let first = (seed % 2 == 1).then_some(800 + 700 * env);
            ompl.push_str(&run("ompl-cpp", env, seed, first));
            same.push_str(&run("lp", env, seed, first));
            better.push_str(&run("lp", env, seed, Some(800 + 700 * env)));
        }
    }
    // Runs only one side made are left out of the comparison.
    better.push_str(&run("lp", 99, 1, Some(100)));
    better.push_str(&run("lp", 3, 7, Some(100)));
    let files = [
        ("ompl.jsonl", ompl),
        ("same.jsonl", same),
        ("better.jsonl", better),
    ];
    for (name, text) in &files {
        p.write(name, text);
    }
    let compare = |lp_file: &str| -> String {
        let out = std::process::Command::new(&py)
            .arg(crate::util::repo().join("scripts/ompl/compare.py"))
            .args(["ompl.jsonl", lp_file, "--bootstrap", "200"])
            .current_dir(&p.dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "compare.py failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let row = text
            .lines()
            .find(|l| l.starts_with("| LBTRRT | lp vs ompl-cpp"))
            .unwrap_or_else(|| panic!("no lp-against-OMPL row in:\n{text}"))
            .to_string();
        row
    };
    let row = compare("same.jsonl");
    // Within 1k, 5k and 10k checks: the same shares, difference 0, interval [0, 0].
    assert_eq!(row.matches("+0.0 [+0.0, +0.0]").count(), 3, "{row}");
    assert!(row.contains(": +0 [+0, +0]"), "{row}");
    let row = compare("better.jsonl");
    assert!(row.contains("| 48 (12) |"), "{row}");
    // Within 10k: lp 100% against OMPL 50%, +50 points, and resampling environments
    // cannot move it (every environment has the same split).
    assert!(
        row.contains("100.0% vs 50.0%: +50.0 [+50.0, +50.0]"),
        "{row}"
    );
    // Within 5k (environments 0-6 solve by then): lp's share is twice OMPL's, and the
    // interval, over resampled environments, lies above 0.
    let cell = row.split(" | ").nth(4).unwrap();
    let lo: f64 = cell
        .split('[')
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no interval in {cell}"));
    assert!(lo > 0.0, "{row}");
}

/// A long-format file's element ids (here 10, 20, 30) name the library's elements, and
/// `lp predict` takes phi(x, xi) rows by them: they were renumbered 0..L-1 without a word,
/// so predictions named elements the user's data does not have.
#[test]
fn imported_elements_keep_their_ids() {
    let p = Project::new("import-ids");
    // 40 environments' costs and phi(x, xi) features over the elements `ids`.
    let dataset = |ids: [u32; 3]| {
        let mut costs = String::from("env_id,element_id,cost,split\n");
        let mut features = String::from("env_id,element_id,a,b\n");
        for e in 0..40 {
            let split = ["train", "train", "validation", "test"][e % 4];
            for (k, j) in ids.iter().enumerate() {
                costs += &format!("{e},{j},{},{split}\n", (e * 7 + k * 3) % 5);
                features += &format!("{e},{j},{},{}\n", (e + k) % 3, (e * k) % 4);
            }
        }
        (costs, features)
    };
    let (costs, features) = dataset([10, 20, 30]);
    let train = "train:\n  budget: 2\n  lambdas: [1]\nevaluate:\n  bootstrap: 20\n";
    p.write_import(
        "configs/b.yaml",
        [("d/costs.csv", &costs), ("d/features.csv", &features)],
        train,
    );
    p.lp(&["run", "-q", "configs/b.yaml"]).ok();
    let library = p.artifact_dir("configs/b.yaml", "library", &[]);
    let t = lp::io::read_parquet(std::fs::read(library.join("data.parquet")).unwrap())
        .unwrap()
        .0;
    assert_eq!(t.u32("element_id").unwrap(), &[0, 1, 2]);
    assert_eq!(t.i64("source_element").unwrap(), &[10, 20, 30]);
    assert_eq!(
        t.str("name").unwrap(),
        &["element_10", "element_20", "element_30"]
    );
    let rows = |ids: [u32; 3]| -> String {
        let mut s = String::from("env_id,element_id,a,b\n");
        for (k, j) in ids.iter().enumerate() {
            s += &format!("0,{j},{},{}\n", k % 3, k % 4);
        }
        s
    };
    p.write("envs.csv", &rows([10, 20, 30]));
    let out = p.lp(&["predict", "configs/b.yaml", "--env", "envs.csv"]);
    out.ok();
    // The text table gives the file's id beside lp's.
    let head = out.stdout().lines().next().unwrap_or_default().to_string();
    assert!(head.contains("element_id  source_element  name"), "{head}");
    assert!(out.stdout().contains("element_"), "{}", out.stdout());
    // The sample table of a dataset with other elements (0, 1, 2) is not this one's.
    let (other, other_features) = dataset([0, 1, 2]);
    p.write_import(
        "configs/c.yaml",
        [("d/c.csv", &other), ("d/cf.csv", &other_features)],
        train,
    );
    p.lp(&["run", "-q", "configs/c.yaml"]).ok();
    let sample = p
        .artifact_dir("configs/c.yaml", "sample", &[])
        .join("data.parquet");
    p.lp(&[
        "predict",
        "configs/b.yaml",
        "--env",
        sample.to_str().unwrap(),
    ])
    .fails(
        2,
        "field `source_elements`: names the elements 0, 1, 2; the library's are 10, 20, 30",
    );
    p.write("zero.csv", &rows([0, 1, 2]));
    p.lp(&["predict", "configs/b.yaml", "--env", "zero.csv"])
        .fails(
            2,
            "zero.csv:2: field `element_id`: is 0; the library's elements are 10, 20, 30",
        );
}
