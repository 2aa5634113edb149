//! `lp predict` (issue 13, item 1): the trained list for new environments gives exactly
//! the predictions `evaluate` stored for the test split, from the sample table or from
//! files in each domain's own terms; the README's numpy lines give the same elements;
//! bad input is a clear message and exit 2.

use std::collections::BTreeMap;
use std::path::Path;

use lp::table::{Column, Table};

use crate::util::Project;

/// (env_id, method, surrogate, level).
type Key = (u32, String, String, u32);

pub fn read(path: &Path) -> Table {
    lp::io::read_parquet(std::fs::read(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .0
}

fn stage_dir(p: &Project, config: &str, stage: &str) -> std::path::PathBuf {
    p.artifact_dir(config, stage, &[])
}

/// The test rows of the sample table (contiguous), with or without `split`.
pub fn test_envs(p: &Project, config: &str, keep_split: bool) -> Table {
    let t = read(&stage_dir(p, config, "sample").join("data.parquet"));
    let split = t.str("split").unwrap();
    let rows: Vec<usize> = (0..t.n_rows()).filter(|&r| split[r] == "test").collect();
    let (lo, hi) = (rows[0], rows[rows.len() - 1] + 1);
    assert_eq!(rows.len(), hi - lo, "test rows are contiguous");
    let t = t.slice_rows(lo..hi);
    let mut out = Table::new();
    for (name, col) in t.columns() {
        if keep_split || name != "split" {
            out.push(name.clone(), col.clone()).unwrap();
        }
    }
    out
}

pub fn write_table(p: &Project, rel: &str, t: &Table) -> String {
    std::fs::write(p.dir.join(rel), lp::io::write_parquet(t, &[]).unwrap()).unwrap();
    rel.to_string()
}

/// Learned methods' test predictions as `evaluate` stored them.
pub fn stored(p: &Project, config: &str) -> BTreeMap<Key, u32> {
    let t = read(&stage_dir(p, config, "evaluate").join("predictions.parquet"));
    let (env, split, m, s, k, e) = (
        t.u32("env_id").unwrap(),
        t.str("split").unwrap(),
        t.str("method").unwrap(),
        t.str("surrogate").unwrap(),
        t.u32("level").unwrap(),
        t.u32("element_id").unwrap(),
    );
    (0..t.n_rows())
        .filter(|&r| {
            split[r] == "test" && ["conseqopt", "loss_regression", "appended"].contains(&&*m[r])
        })
        .map(|r| ((env[r], m[r].clone(), s[r].clone(), k[r]), e[r]))
        .collect()
}

/// `lp predict --method all --out`, read back: key -> (element, score).
pub fn predict(p: &Project, config: &str, env: &str, extra: &[&str]) -> BTreeMap<Key, (u32, f64)> {
    let out = format!("pred-{}.parquet", p.objects().len());
    let mut args = vec![
        "predict", config, "--env", env, "--method", "all", "--out", &out,
    ];
    args.extend_from_slice(extra);
    p.lp(&args).ok();
    let t = read(&p.dir.join(&out));
    let (env, m, s, k, e, sc) = (
        t.u32("env_id").unwrap(),
        t.str("method").unwrap(),
        t.str("surrogate").unwrap(),
        t.u32("level").unwrap(),
        t.u32("element_id").unwrap(),
        t.f64("score").unwrap(),
    );
    assert!(t.has("name"), "the output names the elements");
    (0..t.n_rows())
        .map(|r| ((env[r], m[r].clone(), s[r].clone(), k[r]), (e[r], sc[r])))
        .collect()
}

/// `lp predict` on the test split's environments (the sample table's rows, with and
/// without `split`) gives exactly `evaluate`'s predictions; returns them.
#[track_caller]
pub fn assert_predict_matches_evaluate(p: &Project, config: &str) -> BTreeMap<Key, (u32, f64)> {
    let want = stored(p, config);
    assert!(!want.is_empty());
    let with = write_table(p, "test-envs.parquet", &test_envs(p, config, true));
    let without = write_table(p, "test-envs-nosplit.parquet", &test_envs(p, config, false));
    let got = predict(p, config, &with, &[]);
    let elements: BTreeMap<Key, u32> = got.iter().map(|(k, v)| (k.clone(), v.0)).collect();
    let diff: Vec<_> = want
        .iter()
        .filter(|(k, e)| elements.get(*k) != Some(e))
        .take(5)
        .collect();
    assert!(
        diff.is_empty() && elements.len() == want.len(),
        "{config}: lp predict differs from evaluate ({} vs {} rows), e.g. {diff:?}",
        elements.len(),
        want.len()
    );
    assert_eq!(predict(p, config, &without, &[]), got, "without `split`");
    got
}

/// The rows of one environment, without its id.
pub fn of_env(rows: &BTreeMap<Key, (u32, f64)>, env: u32) -> Vec<(String, String, u32, u32, f64)> {
    rows.iter()
        .filter(|(k, _)| k.0 == env)
        .map(|(k, v)| (k.1.clone(), k.2.clone(), k.3, v.0, v.1))
        .collect()
}

/// The README's numpy lines (tests/python/predict_numpy.py) give lp's elements.
#[track_caller]
pub fn assert_numpy_agrees(p: &Project, config: &str, got: &BTreeMap<Key, (u32, f64)>) {
    let py = crate::util::python();
    let st = p.lp(&["status", config, "--json"]);
    st.ok();
    let status = p.write("status-numpy.json", &st.stdout());
    let out = std::process::Command::new(py)
        .arg(crate::util::repo().join("tests/python/predict_numpy.py"))
        .arg(&status)
        .arg(&p.dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("\"ok\": true"),
        "predict_numpy.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let lists = v["lists"].as_object().unwrap();
    assert!(!lists.is_empty());
    let mut checked = 0;
    for (key, envs) in lists {
        let parts: Vec<&str> = key.split('/').collect();
        let level: u32 = parts[2].parse().unwrap();
        for ((env, m, s, k), (e, score)) in got {
            if m != parts[0] || s != parts[1] || *k != level {
                continue;
            }
            let np = &envs[env.to_string()];
            assert_eq!(
                np[0].as_u64(),
                Some(*e as u64),
                "{key} env {env}: numpy {np}, lp {e}"
            );
            let ns = np[1].as_f64().unwrap();
            assert!(
                (ns - score).abs() <= 1e-9 * score.abs().max(1.0),
                "{key} env {env}: numpy score {ns}, lp {score}"
            );
            checked += 1;
        }
    }
    assert!(checked > 0, "numpy checked nothing");
}

const SYNTH: &str = "domain: synthetic\nseed: 5\nsample:\n  n_train: 80\n  n_validation: 30\n  n_test: 30\nlibrary:\n  n_elements: 6\ntrain:\n  lambdas: [0.01, 1]\nevaluate:\n  bootstrap: 20\n";

#[test]
fn predict_gives_evaluates_test_predictions_and_numpy_agrees() {
    let p = Project::new("predict-synth");
    p.write("configs/s.yaml", SYNTH);
    p.write(
        "configs/pair.yaml",
        &format!("{SYNTH}features:\n  kind: pair\n"),
    );
    for config in ["configs/s.yaml", "configs/pair.yaml"] {
        p.lp(&["run", "-q", config]).ok();
        let got = assert_predict_matches_evaluate(&p, config);
        assert_numpy_agrees(&p, config, &got);
        if config.ends_with("pair.yaml") {
            assert!(
                got.keys().any(|k| k.1 == "appended"),
                "appended lists predicted"
            );
        }
        // The domain's own terms: one environment in YAML, several in CSV and JSON.
        let t = test_envs(&p, config, false);
        let (ng, obs) = t.f64_fixed("obs").unwrap();
        let ids = t.u32("env_id").unwrap();
        let list = |r: usize| {
            let v: Vec<String> = obs[r * ng..(r + 1) * ng]
                .iter()
                .map(|x| format!("{x:?}"))
                .collect();
            format!("[{}]", v.join(", "))
        };
        p.write(
            "one.yaml",
            &format!("env_id: {}\nobs: {}\n", ids[0], list(0)),
        );
        let one = predict(&p, config, "one.yaml", &[]);
        assert_eq!(of_env(&one, ids[0]), of_env(&got, ids[0]));
        let mut csv = "env_id,obs\n".to_string();
        let mut json = Vec::new();
        for (r, id) in ids.iter().enumerate().take(3) {
            csv.push_str(&format!("{id},\"{}\"\n", list(r)));
            json.push(format!("{{\"env_id\": {id}, \"obs\": {}}}", list(r)));
        }
        p.write("three.csv", &csv);
        p.write("three.json", &format!("[{}]", json.join(", ")));
        for f in ["three.csv", "three.json"] {
            let rows = predict(&p, config, f, &[]);
            for &id in &ids[..3] {
                assert_eq!(of_env(&rows, id), of_env(&got, id), "{f}");
            }
        }
    }
    // Stdout forms: the default table and --json.
    let r = p.lp(&["predict", "configs/s.yaml", "--env", "one.yaml"]);
    r.ok();
    assert!(r.stdout().contains("conseqopt") && r.stdout().contains("specialist_"));
    assert!(
        !r.stdout().contains("loss_regression"),
        "default: conseqopt only"
    );
    let r = p.lp(&[
        "predict",
        "configs/s.yaml",
        "--env",
        "one.yaml",
        "--json",
        "--surrogate",
        "square",
    ]);
    r.ok();
    let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "one row per level");
    assert!(rows
        .iter()
        .all(|r| r["surrogate"] == "square" && r["name"].is_string()));
}

#[test]
fn predict_refuses_bad_input_with_exit_2() {
    let p = Project::new("predict-bad");
    p.write("configs/s.yaml", SYNTH);
    p.write("ok.yaml", "obs: [1, 0, 0, 0]\n");
    // Nothing trained yet: the message says which run computes it, and nothing is created.
    p.lp(&["predict", "configs/s.yaml", "--env", "ok.yaml"]).fails(
        2,
        "train_level@1, train_level@2, train_level@3 are not in the cache; `lp run configs/s.yaml` computes them",
    );
    assert!(!p.dir.join("artifacts").exists(), "predict creates nothing");
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    // (Level 3 too: as the last level it fitted no folds; under B = 4 it needs them.)
    p.lp(&["predict", "configs/s.yaml", "--env", "ok.yaml", "--set", "train.budget=4"])
        .fails(2, "train_level@3, train_level@4 are not in the cache; `lp run configs/s.yaml --set train.budget=4` computes them");
    let cases: &[(&str, &str, &str)] = &[
        (
            "a.yaml",
            "obs: [1, 0, 0, 0]\ncolour: red\n",
            "a.yaml: unknown field `colour` (known: env_id, split, obs, group)",
        ),
        (
            "b.yaml",
            "obs: [1, zero, 0, 0]\n",
            "b.yaml: field `obs`: item 2: expected a number, found \"zero\"",
        ),
        (
            "c.yaml",
            "obs: [1, 0]\n",
            "c.yaml: field `obs`: has 2 values; the config's sample.n_groups is 4",
        ),
        (
            "d.csv",
            "env_id,obs\n1,\"[1,0,0,0]\"\n2,\n",
            "d.csv:3: field `obs`: is required",
        ),
        (
            "e.json",
            "[{\"obs\": [1,0,0,0], \"env_id\": 3}, {\"obs\": [0,1,0,0], \"env_id\": 3}]",
            "e.json: environment 2: env_id 3 is given twice (first at e.json: environment 1)",
        ),
        (
            "f.yaml",
            "obs: [1, 0, 0, 0]\nenv_id: -2\n",
            "f.yaml: field `env_id`: expected an integer",
        ),
        ("g.yaml", "obs: [1, 0, 0, 0\n", "g.yaml:"),
        ("h.txt", "obs: [1]\n", "h.txt: unknown file type"),
        (
            "i.parquet",
            "not parquet",
            "i.parquet: not an environment table lp can read",
        ),
        ("j.yaml", "[]\n", "j.yaml: no environments"),
        (
            "n.yaml",
            "- {obs: [1, 0, 0, 0]}\n- {obs: [1, .nan, 0, -.inf]}\n",
            "n.yaml: environment 2: field `obs`: item 2 is .nan, not a finite number",
        ),
        (
            "k.yaml",
            "- {env_id: 1, obs: [1, 0, 0, 0]}\n- {obs: [0, 1, 0, 0]}\n",
            "k.yaml: environment 2: its position makes it env_id 1, which k.yaml: environment 1 also has",
        ),
        (
            // Finite, but the scores overflow: no element can be predicted.
            "o.yaml",
            "obs: [1e308, 1e308, 0, 0]\n",
            "o.yaml: level 1 of conseqopt/hinge: env_id 0: scores (the features are too far \
             outside the training range): ",
        ),
    ];
    for (name, text, needle) in cases {
        p.write(name, text);
        p.lp(&["predict", "configs/s.yaml", "--env", name])
            .fails(2, needle);
    }
    p.lp(&["predict", "configs/s.yaml", "--env", "missing.yaml"])
        .fails(2, "--env missing.yaml: cannot read the file");
    // Only the list asked for is scored: the hinge list's overflow is not square's.
    let square = p.lp(&[
        "predict",
        "configs/s.yaml",
        "--env",
        "o.yaml",
        "--surrogate",
        "square",
    ]);
    let said = format!("{}{}", square.stdout(), square.stderr());
    assert!(!said.contains("conseqopt/hinge"), "{said}");
    // It predicts, or refuses over the square list's own scores.
    assert!(
        square.0.status.success() || said.contains("level 1 of conseqopt/square: env_id 0"),
        "{said}"
    );
    // A pipeline with no level stage has no list to predict with: named, exit 2.
    p.write(
        "pipelines/nolevels.yaml",
        "stages:\n  sample: {}\n  library:\n    needs: [sample]\n",
    );
    p.write(
        "configs/nolevels.yaml",
        &format!("{SYNTH}pipeline: nolevels\n"),
    );
    p.lp(&["predict", "configs/nolevels.yaml", "--env", "ok.yaml"])
        .fails(
            2,
            "configs/nolevels.yaml: the pipeline has no train_level stage (pipeline `nolevels`)",
        );
    // --out must not be the --env file, and its folder must exist.
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let to =
        |env: &str, out: &str| p.lp(&["predict", "configs/s.yaml", "--env", env, "--out", out]);
    let envs = p.dir.join("envs.parquet");
    to("ok.yaml", "envs.parquet").ok();
    let before = std::fs::read(&envs).unwrap();
    to("envs.parquet", "./envs.parquet").fails(2, "--out ./envs.parquet is the --env file");
    assert_eq!(std::fs::read(&envs).unwrap(), before, "the input was kept");
    to("ok.yaml", "no/such/p.parquet").fails(2, "--out no/such/p.parquet: no such folder no/such");
    std::fs::create_dir_all(p.dir.join("dir.parquet")).unwrap();
    to("ok.yaml", "dir.parquet").fails(2, "--out dir.parquet is a folder");
    // Nor inside the store, over an artifact or beside one: the store stays whole.
    let object = std::fs::read_dir(p.dir.join("artifacts/objects"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|d| d.join("data.parquet").is_file())
        .expect("a stored artifact");
    let data = object.join("data.parquet");
    let kept = std::fs::read(&data).unwrap();
    let over = data.to_str().unwrap().to_string();
    to("ok.yaml", &over).fails(2, "inside the store");
    assert_eq!(std::fs::read(&data).unwrap(), kept, "the artifact was kept");
    to("ok.yaml", "artifacts/p.parquet").fails(2, "inside the store");
    p.lp(&["verify"]).ok();
    // A device that never ends (it used to fill memory) and a folder.
    p.lp(&["predict", "configs/s.yaml", "--env", "/dev/zero"])
        .fails(
            2,
            "--env /dev/zero: cannot read the file: not a regular file",
        );
    p.lp(&["predict", "configs/s.yaml", "--env", "configs"])
        .fails(2, "--env configs: cannot read the file: not a regular file");
    p.lp(&[
        "predict",
        "configs/s.yaml",
        "--env",
        "ok.yaml",
        "--out",
        "x.csv",
    ])
    .fails(2, "the file must end in .parquet");
    p.lp(&[
        "predict",
        "configs/s.yaml",
        "--env",
        "ok.yaml",
        "--method",
        "static",
    ])
    .fails(
        2,
        "--method static: a baseline, not a trained list to predict with; --method takes \
         conseqopt, loss_regression, appended or all",
    );
    p.lp(&[
        "predict",
        "configs/s.yaml",
        "--env",
        "ok.yaml",
        "--method",
        "nope",
    ])
    .fails(
        2,
        "--method: unknown method `nope` (expected conseqopt, loss_regression, appended or all)",
    );
    // A sample table of another domain's rows: the missing field is named.
    let other = Table::new()
        .with("env_id", Column::U32(vec![0]))
        .unwrap()
        .with("x_upper", Column::F64(vec![0.1]))
        .unwrap();
    let f = write_table(&p, "other.parquet", &other);
    p.lp(&["predict", "configs/s.yaml", "--env", &f])
        .fails(2, "other.parquet: row 1: unknown field `x_upper`");
}
