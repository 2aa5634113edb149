//! Property tests of the user-facing parsers (issue 9, item 9): configs,
//! pipelines and `--set` overrides. Random text and random edits of real
//! configs must never panic or hang, and every rejection must be a clear
//! message: it names the file (which `SpecError`'s display guarantees; checked
//! all the same), says something, and shows no Rust debug text of a parsed value.
//! Fixed case counts keep CI's time bounded.

use std::path::Path;
use std::time::{Duration, Instant};

use proptest::prelude::*;

use lp::pipeline::dag;
use lp::pipeline::spec::{Config, Override, PipelineSpec, SpecError};
use lp::pipeline::stage::Registry;
use lp::stages::Stages;

const PIPELINE: &str = include_str!("../pipelines/list_prediction.yaml");
const CONFIGS: &[&str] = &[
    include_str!("../configs/heuristics.yaml"),
    include_str!("../configs/ci/heuristics.yaml"),
    include_str!("../configs/seeds2d.yaml"),
    include_str!("../configs/ci/manipulator.yaml"),
    "domain: synthetic\nseed: 3\nsample:\n  n_train: 60\n  n_validation: 20\n  n_test: 20\nlibrary:\n  n_elements: 6\ntrain:\n  lambdas: [0.1, 1]\n",
];

/// The bytes YAML cares about, so edits produce near-valid documents often.
const ALPHABET: &[u8] = b" \n:-[]{},#'\"|>&*!%@`0123456789.eE+-abcdefghijklmnopqrstuvwxyz_";

/// Parses and resolves like `lp dag` (no files read: data files are not hashed
/// unless they exist, and the import configs name files relative to a root we
/// do not give), checking every error is worded and placed.
fn resolve(src: &str, sets: &[String]) -> Result<(), SpecError> {
    let registry = Stages::default();
    let path = Path::new("fuzz.yaml");
    let overrides = sets
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|m| SpecError::new(path, m))?;
    let cfg = Config::parse(path, src.to_string(), &overrides, registry.sections())?;
    let pipe = PipelineSpec::parse(Path::new("pipeline.yaml"), PIPELINE)?;
    dag::resolve(&cfg, &pipe, &registry, Path::new("/nonexistent-fuzz-root")).map(|_| ())
}

fn check(src: &str, sets: &[String]) {
    let t0 = Instant::now();
    let r = std::panic::catch_unwind(|| resolve(src, sets));
    let elapsed = t0.elapsed();
    let r = r.unwrap_or_else(|_| panic!("panicked on {src:?} with {sets:?}"));
    // A hang shows up as seconds; a normal parse takes microseconds.
    assert!(
        elapsed < Duration::from_secs(2),
        "{elapsed:?} on {} bytes",
        src.len()
    );
    if let Err(e) = r {
        check_message(&e);
    }
}

/// A rejection reads as a message: the file first, some words, and none of the debug
/// forms of a YAML value or an option (which the fuzzer's inputs cannot produce: its
/// edits use lower-case letters only, and random text has them with negligible odds).
fn check_message(e: &SpecError) {
    let shown = e.to_string();
    assert!(
        shown.starts_with("fuzz.yaml") || shown.starts_with("pipeline.yaml"),
        "an error that names no file: {shown}"
    );
    assert!(
        e.message.chars().filter(|c| c.is_alphabetic()).count() >= 3,
        "a message without words: {shown:?}"
    );
    for debug in [
        "Mapping {",
        "Sequence [",
        "String(\"",
        "Number(",
        "Tagged",
        "Value::",
        "Some(",
        "None,",
    ] {
        assert!(!shown.contains(debug), "debug text {debug:?} in: {shown}");
    }
    // Rust type names (serde's `expected usize`): the user wrote YAML.
    for rust in [
        " usize", " isize", " u8", " u16", " u32", " u64", " u128", " i32", " i64", " f32", " f64",
        " struct ", " enum ",
    ] {
        assert!(
            !shown.contains(&format!("expected{rust}")),
            "a Rust type in: {shown}"
        );
    }
}

fn mutate(base: &str, edits: &[(usize, u8, u8)]) -> String {
    let mut b = base.as_bytes().to_vec();
    for &(pos, op, byte) in edits {
        let c = ALPHABET[byte as usize % ALPHABET.len()];
        if b.is_empty() {
            b.push(c);
            continue;
        }
        let i = pos % b.len();
        match op % 3 {
            0 => b[i] = c,
            1 => b.insert(i, c),
            _ => {
                b.remove(i);
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(src in "(?s).{0,300}") {
        check(&src, &[]);
    }

    #[test]
    fn edited_configs_never_panic(
        which in 0..CONFIGS.len(),
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..8),
    ) {
        check(&mutate(CONFIGS[which], &edits), &[]);
    }

    #[test]
    fn overrides_never_panic(
        which in 0..CONFIGS.len(),
        key in "(sample|library|costs|features|split|train|evaluate|report|name|seed|domain|x)(\\.[a-z_]{1,12}){0,3}",
        value in "(?s).{0,40}",
    ) {
        check(CONFIGS[which], &[format!("{key}={value}")]);
    }

    #[test]
    fn edited_pipelines_never_panic(
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..8),
    ) {
        let src = mutate(PIPELINE, &edits);
        let t0 = Instant::now();
        let r = std::panic::catch_unwind(|| {
            let registry = Stages::default();
            let pipe = PipelineSpec::parse(Path::new("pipeline.yaml"), &src)?;
            let cfg = Config::parse(Path::new("fuzz.yaml"), CONFIGS[4].to_string(), &[], registry.sections())?;
            dag::resolve(&cfg, &pipe, &registry, Path::new("/nonexistent-fuzz-root")).map(|_| ())
        });
        prop_assert!(t0.elapsed() < Duration::from_secs(2));
        match r {
            Err(_) => prop_assert!(false, "panicked on pipeline {:?}", src),
            Ok(Err(e)) => check_message(&e),
            Ok(Ok(())) => {}
        }
    }
}
