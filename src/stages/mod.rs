//! The stages every case study shares, each generic over a domain.
//!
//! `sample`, `library`, `costs` and `features` delegate to the config's domain;
//! `split`, `train_level`, `evaluate` and `report` are the same code for every
//! domain. Each stage states the params that enter its cache key, so changing a
//! learner param never invalidates the (expensive) costs.

pub mod data;
mod domain_stages;
mod evaluate;
pub use evaluate::MAX_BOOTSTRAP;
mod report;
pub mod rows;
mod split;
mod train;

use serde::Serialize;
use serde_json::Value;

use crate::domains::{self, DomainError, DomainStage};
use crate::names::Named;
use crate::params::{ParamError, Params};
use crate::pipeline::stage::{Registry, Resolved, StageError, StageImpl};

pub use evaluate::EvaluateParams;
pub use report::ReportParams;
pub(crate) use report::{dashed, method_label};
pub use split::SplitParams;
pub use train::{TrainParams, MAX_BUDGET};

impl From<DomainError> for StageError {
    fn from(e: DomainError) -> Self {
        StageError(e.to_string())
    }
}

/// The config sections, in pipeline order: the four domain stages' and the shared ones'.
const SECTIONS: &[&str] = &[
    "sample", "library", "costs", "features", "split", "train", "evaluate", "report",
];

/// Parses, defaults and validates a generic section.
fn typed_section<P: Params + Serialize>(raw: Value) -> Result<Value, ParamError> {
    let p: P = crate::params::parse_params(raw)?;
    serde_json::to_value(p).map_err(|e| ParamError::whole(e.to_string()))
}

/// The standard registry: every stage kind lp provides.
pub struct Stages {
    stages: Vec<Box<dyn StageImpl>>,
}

impl Default for Stages {
    fn default() -> Self {
        let mut stages: Vec<Box<dyn StageImpl>> = DomainStage::ALL
            .iter()
            .map(|&s| Box::new(domain_stages::DomainStageImpl(s)) as Box<dyn StageImpl>)
            .collect();
        stages.push(Box::new(split::Split));
        stages.push(Box::new(train::TrainLevel));
        stages.push(Box::new(evaluate::Evaluate));
        stages.push(Box::new(report::Report));
        Stages { stages }
    }
}

impl Registry for Stages {
    fn stage(&self, kind: &str) -> Option<&dyn StageImpl> {
        self.stages
            .iter()
            .find(|s| s.kind() == kind)
            .map(|s| s.as_ref())
    }

    fn kinds(&self) -> Vec<&'static str> {
        self.stages.iter().map(|s| s.kind()).collect()
    }

    fn sections(&self) -> &'static [&'static str] {
        SECTIONS
    }

    fn domains(&self) -> Vec<&'static str> {
        domains::names()
    }

    fn resolve_section(
        &self,
        domain: &str,
        section: &str,
        raw: Value,
    ) -> Result<Value, ParamError> {
        if let Some(stage) = DomainStage::parse(section) {
            let dom = domains::lookup(domain)
                .ok_or_else(|| ParamError::whole(format!("unknown domain `{domain}`")))?;
            return dom.resolve(stage, raw);
        }
        match section {
            "split" => typed_section::<SplitParams>(raw),
            "train" => typed_section::<TrainParams>(raw),
            "evaluate" => typed_section::<EvaluateParams>(raw),
            "report" => typed_section::<ReportParams>(raw),
            other => Err(ParamError::whole(format!("unknown section `{other}`"))),
        }
    }

    fn check(&self, resolved: &Resolved) -> Result<(), ParamError> {
        // The split stage needs every split (lambda is chosen on validation, the
        // report reads test): a generated domain's size of zero is refused here.
        let sample = resolved.section("sample");
        for &split in crate::learn::Split::ALL {
            let key = format!("n_{split}");
            if sample.get(&key).and_then(Value::as_u64) == Some(0) {
                return Err(ParamError::new(
                    &format!("sample.{key}"),
                    "must be at least 1",
                ));
            }
        }
        // Folds are fitted only for out-of-fold marginals; unused, their number is free.
        // (The section is resolved, so it parses; if it did not, its own check says why.)
        let train: Option<TrainParams> = serde_json::from_value(resolved.section("train")).ok();
        if let (Some(t), Some(n)) = (
            train.filter(TrainParams::out_of_fold),
            sample.get("n_train").and_then(Value::as_u64),
        ) {
            let folds = t.folds as u64;
            if folds > n {
                return Err(ParamError::new(
                    "train.folds",
                    format!("is {folds}, more than the {n} training environments (sample.n_train)"),
                ));
            }
        }
        let Some(dom) = domains::lookup(&resolved.domain) else {
            return Ok(());
        };
        let budget = resolved.section("train")["budget"].as_u64().unwrap_or(0) as usize;
        if let Some(l) = dom.library_size(&resolved.section("library")) {
            if budget > l {
                return Err(ParamError::new(
                    "train.budget",
                    format!(
                        "is {budget}, longer than the library (L = {l}): a list never needs \
                         more levels than there are elements"
                    ),
                ));
            }
        }
        dom.check_sections(
            &resolved.section("library"),
            &resolved.section("costs"),
            &resolved.section("features"),
        )
    }
}
