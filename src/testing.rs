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
