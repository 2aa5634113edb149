//! Progress of a long computation, counted in work items (e.g. cost evaluations).
//!
//! Neutral ground between the layers: domains report through it, the pipeline
//! hands one to each stage, the CLI draws it. None of them needs the others.

/// A sink for progress counts; implementations must be cheap and thread-safe
/// (domains call [`Progress::inc`] from rayon workers).
pub trait Progress: Sync {
    /// Announces the number of items (may be called again to re-announce).
    fn set_total(&self, total: u64);
    fn inc(&self, n: u64);
}

/// A progress sink that ignores everything (tests, library use).
pub struct NoProgress;

impl Progress for NoProgress {
    fn set_total(&self, _: u64) {}
    fn inc(&self, _: u64) {}
}
