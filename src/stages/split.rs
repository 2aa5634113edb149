//! `split`: which environments train, validate and test.
//!
//! Domains label each environment in their sample table (generated domains by
//! contiguous blocks of i.i.d. draws, imported ones as their files say); this
//! stage checks the labels and writes the `env_id, split` table every learner
//! stage reads, so the split is an artifact of its own that a user can inspect.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::domains::Params;
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};
use crate::table::{Column, Table};

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitParams {}

impl Params for SplitParams {}

pub struct Split;

impl StageImpl for Split {
    fn kind(&self) -> &'static str {
        "split"
    }
    fn version(&self, _: &Resolved) -> u32 {
        1
    }
    fn inputs(&self) -> &'static [&'static str] {
        &["sample"]
    }
    fn params(&self, resolved: &Resolved, _: Option<usize>) -> Value {
        json!({ "params": resolved.section("split") })
    }
    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let sample = job.input("sample")?.data();
        let ids = sample.u32("env_id")?;
        let split = sample.str("split")?;
        for want in ["train", "validation", "test"] {
            if !split.iter().any(|s| s == want) {
                return Err(StageError(format!(
                    "split: no environment is in `{want}`; every split needs at least one (check sample.n_{want})"
                )));
            }
        }
        Ok(Output::table(
            Table::new()
                .with("env_id", Column::U32(ids.to_vec()))?
                .with("split", Column::Str(split.to_vec()))?,
        ))
    }
}
