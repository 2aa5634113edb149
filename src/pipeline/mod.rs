//! The pipeline engine: YAML spec -> resolved DAG -> cached, parallel execution.
//!
//! This layer knows how stages connect, how artifacts are keyed, stored, locked
//! and verified, but not what any stage computes: stage implementations arrive
//! through the [`stage::Registry`] trait.

pub mod dag;
pub mod executor;
pub mod key;
pub mod run;
pub mod shard;
pub mod slurm;
pub mod spec;
pub mod stage;
pub mod store;
