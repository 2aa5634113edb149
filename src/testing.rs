//! Helpers shared by the unit tests.

/// The Python with the reference libraries (tests/python/requirements.txt).
/// A cross-check never passes without checking: without `LP_PYTHON` it fails,
/// saying how to run it.
#[track_caller]
pub fn python() -> String {
    match std::env::var("LP_PYTHON") {
        Ok(p) if !p.is_empty() => p,
        _ => panic!(
            "LP_PYTHON is not set: this test checks lp against Python reference libraries. \
             Run the tests with ./scripts/test (it creates the venv), or set LP_PYTHON to a \
             Python with tests/python/requirements.txt installed"
        ),
    }
}

/// Runs `tests/python/<script>` with `args` under the interpreter in `LP_PYTHON`
/// (set by `scripts/test` to a venv with the reference libraries) and returns
/// its standard output. Without `LP_PYTHON` the calling test fails: a reference
/// comparison that silently does not run is worse than none.
pub fn python_reference(script: &str, args: &[String]) -> String {
    let python = python();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/");
    let out = std::process::Command::new(&python)
        .arg(format!("{path}{script}"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run LP_PYTHON={python:?}: {e}"));
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("the reference prints UTF-8")
}
