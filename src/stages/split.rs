//! `split`: which environments train, validate and test.
//!
//! Domains label each environment in their sample table (generated domains by
//! contiguous blocks of i.i.d. draws, imported ones as their files say); this
//! stage checks the labels and writes the `env_id, split` table every learner
//! stage reads, so the split is an artifact of its own that a user can inspect.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::rows::SplitRow;
use crate::learn::Split as SplitName;
use crate::names::Named;
use crate::params::Params;
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};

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
        let rows = SplitRow::from_table(job.input("sample")?.data())?;
        for &want in SplitName::ALL {
            if !rows.iter().any(|r| r.split == want) {
                return Err(StageError(format!(
                    "split: no environment is in `{want}`; every split needs at least one \
                     (for an imported dataset, check its {want} rows)"
                )));
            }
        }
        Ok(Output::table(SplitRow::to_table(&rows)?))
    }
}
