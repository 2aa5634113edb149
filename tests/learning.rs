//! The learner end to end on the synthetic domain: the paper's effect, and the
//! guarantees a list must keep.

use crate::util::{loss, Project};

const PLANTED: &str = "domain: synthetic\nseed: 11\nsample:\n  n_train: 300\n  n_validation: 100\n  n_test: 200\ntrain:\n  lambdas: [0.01, 1, 100]\nevaluate:\n  bootstrap: 100\n";

#[test]
fn a_learned_list_beats_the_static_list_and_a_single_prediction() {
    for kind in ["env", "pair"] {
        let p = Project::new("planted");
        p.write("configs/s.yaml", PLANTED);
        let set = format!("features.kind={kind}");
        p.lp(&["run", "-q", "configs/s.yaml", "--set", &set]).ok();
        let m = p.metrics("configs/s.yaml", &[&set]);
        for s in ["hinge", "square"] {
            let list = loss(&m, "conseqopt", s, 3, "test");
            let single = loss(&m, "conseqopt", s, 1, "test");
            let stat = loss(&m, "static", "none", 3, "test");
            // The planted groups are identifiable from the features: the learned
            // list must close most of the static list's gap and improve on its
            // own first level.
            assert!(
                list < 0.5 * stat,
                "{kind}/{s}: list {list} vs static {stat}"
            );
            assert!(list <= single, "{kind}/{s}: list {list} vs single {single}");
            // Sanity (true by construction: eq. 9 is a min over the list), not a
            // learned property: a longer list is never worse on train.
            for k in 1..3 {
                assert!(
                    loss(&m, "conseqopt", s, k + 1, "train")
                        <= loss(&m, "conseqopt", s, k, "train"),
                    "{kind}/{s}: train loss rose from list size {k}"
                );
            }
        }
        // The last level fits no folds (no later level reads its out-of-fold
        // predictions): they are its full-data predictions.
        let dir = p.artifact_dir("configs/s.yaml", "train_level@3", &[&set]);
        let bytes = std::fs::read(dir.join("predictions.parquet")).unwrap();
        let (t, _) = lp::io::read_parquet(bytes).unwrap();
        let (full, oof) = (
            t.u32("element_id").unwrap(),
            t.u32("oof_element_id").unwrap(),
        );
        assert!(!full.is_empty());
        assert_eq!(full, oof, "{kind}: last level's out-of-fold predictions");
        // The oracle is 0 by definition (a sanity check of the table).
        assert_eq!(loss(&m, "oracle", "none", 1, "test"), 0.0);
        assert!(loss(&m, "random", "none", 1, "test") > loss(&m, "static", "none", 1, "test"));
    }
}

#[test]
fn without_features_the_learner_falls_back_to_the_static_list() {
    let p = Project::new("featureless");
    p.write("configs/s.yaml", PLANTED);
    p.lp(&["run", "-q", "configs/s.yaml", "--set", "features.kind=none"])
        .ok();
    let m = p.metrics("configs/s.yaml", &["features.kind=none"]);
    for split in ["train", "test"] {
        for k in 1..=3 {
            let stat = loss(&m, "static", "none", k, split);
            for s in ["hinge", "square"] {
                let got = loss(&m, "conseqopt", s, k, split);
                assert!(
                    (got - stat).abs() < 1e-12,
                    "{s} k={k} {split}: {got} vs static {stat}"
                );
            }
        }
    }
}

#[test]
fn the_report_has_the_paper_table_and_a_plot() {
    let p = Project::new("report");
    p.write("configs/s.yaml", PLANTED);
    p.lp(&["run", "-q", "configs/s.yaml"]).ok();
    let md = std::fs::read_to_string(p.dir.join("reports/s/results.md")).unwrap();
    for needle in [
        "| single element |",
        "| 3 elements |",
        "static list (SeqOpt)",
        "random list",
        "loss regression",
        "oracle",
        "Lambda chosen per level",
    ] {
        assert!(
            md.contains(needle),
            "{needle} missing from results.md:\n{md}"
        );
    }
    let png = std::fs::read(p.dir.join("reports/s/loss_vs_list_size.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // Fits stopped before their certificate are said so under the lambdas table.
    p.lp(&[
        "run",
        "-q",
        "configs/s.yaml",
        "--set",
        "train.max_iterations=1",
        "--set",
        "name=s1",
    ])
    .ok();
    let md1 = std::fs::read_to_string(p.dir.join("reports/s1/results.md")).unwrap();
    assert!(
        md1.contains("fits did not reach their certificate** (`converged = false`"),
        "{md1}"
    );
    // `lp report` rebuilds from the cache; with a stage missing it refuses.
    std::fs::remove_dir_all(p.dir.join("reports/s")).unwrap();
    p.lp(&["report", "configs/s.yaml"]).ok();
    assert!(p.dir.join("reports/s/results.md").is_file());
    // The suggested command keeps the overrides, quoted to paste into a shell.
    p.lp(&["report", "configs/s.yaml", "--set", "seed=12"])
        .fails(2, "not computed yet")
        .fails(2, "; run `lp run configs/s.yaml --set seed=12` first");
    p.lp(&["report", "configs/s.yaml", "--set", "train.lambdas=[5, 6]"])
        .fails(
            2,
            "run `lp run configs/s.yaml --set 'train.lambdas=[5, 6]'` first",
        );
}
