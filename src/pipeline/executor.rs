//! Executors: where the shards of a shardable stage are computed.
//!
//! Where to compute is not part of what is computed: an executor never enters a key,
//! and every executor's shards are merged by the same pure function (see
//! [`super::shard`]), so the artifacts are the same bytes whichever ran them.
//! [`Local`] computes every stage whole in this process (rayon inside the stage), or,
//! given a shard count, its shards side by side in this process;
//! [`super::slurm::Slurm`] submits one job array per sharded stage and waits. Another
//! engine (a Kubernetes Indexed Job, Ray) is one more implementation of [`Executor`]:
//! it gets the shard indices that are missing and must make each one appear in the
//! store, by running `lp shard JOB_FILE INDEX` (or calling
//! [`super::run::compute_shard`]) wherever it likes.

use super::run::RunError;
use super::store::Store;
use crate::progress::Progress;

/// What an executor is told about the stage whose shards it runs.
pub struct ShardRequest<'a> {
    pub stage_key: &'a str,
    pub instance: &'a str,
    pub shards: usize,
    /// The shard indices not yet in the store.
    pub missing: &'a [usize],
    /// Counts finished shards (its total is the shard count).
    pub progress: &'a dyn Progress,
    /// Lines for the user (a job id, a resubmission).
    pub note: &'a (dyn Fn(&str) + Sync),
    /// Computes one shard here, in this process (what a task's `lp shard` does).
    pub compute_here: &'a (dyn Fn(usize) -> Result<bool, RunError> + Sync),
}

pub trait Executor: Sync {
    /// `local`, `slurm`.
    fn name(&self) -> &'static str;

    /// Shards per shardable stage; 1 computes every stage whole, here.
    fn shards(&self) -> usize {
        1
    }

    /// Makes every shard of `req.missing` exist in `store`, or fails naming the shard.
    fn run_shards(&self, store: &Store, req: &ShardRequest) -> Result<(), RunError>;
}

/// This process: every stage whole (`shards` 1, the default), or each shardable
/// stage's shards on rayon.
pub struct Local {
    pub shards: usize,
}

impl Default for Local {
    fn default() -> Self {
        Local { shards: 1 }
    }
}

impl Executor for Local {
    fn name(&self) -> &'static str {
        "local"
    }

    fn shards(&self) -> usize {
        self.shards
    }

    fn run_shards(&self, _: &Store, req: &ShardRequest) -> Result<(), RunError> {
        use rayon::prelude::*;
        req.missing
            .par_iter()
            .map(|&s| {
                (req.compute_here)(s)?;
                req.progress.inc(1);
                Ok(())
            })
            .collect()
    }
}
