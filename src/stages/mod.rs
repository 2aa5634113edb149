//! The stages every case study shares, each generic over a domain.
//!
//! `sample`, `library`, `costs` and `features` delegate to the config's domain;
//! `split`, `train_level`, `evaluate` and `report` are the same code for every
//! domain. Each stage states the params that enter its cache key, so changing a
//! learner param never invalidates the (expensive) costs.

mod data;
mod domain_stages;
mod evaluate;
mod report;
mod split;
mod train;

use serde::{de::DeserializeOwned, Serialize};
use serde_json::Value;

use crate::domains;
use crate::pipeline::stage::{Registry, StageImpl};

pub use evaluate::EvaluateParams;
pub use report::ReportParams;
pub use split::SplitParams;
pub use train::TrainParams;

/// Parses, defaults and validates a generic section.
pub(crate) fn typed_section<P>(raw: Value) -> Result<Value, String>
where
    P: Serialize + DeserializeOwned + crate::domains::Params,
{
    let p: P = crate::domains::parse_params(raw)?;
    serde_json::to_value(p).map_err(|e| e.to_string())
}

/// The standard registry: every stage kind lp provides.
pub struct Stages {
    stages: Vec<Box<dyn StageImpl>>,
}

impl Default for Stages {
    fn default() -> Self {
        use domains::DomainStage::*;
        Stages {
            stages: vec![
                Box::new(domain_stages::DomainStageImpl(Sample)),
                Box::new(domain_stages::DomainStageImpl(Library)),
                Box::new(domain_stages::DomainStageImpl(Costs)),
                Box::new(domain_stages::DomainStageImpl(Features)),
                Box::new(split::Split),
                Box::new(train::TrainLevel),
                Box::new(evaluate::Evaluate),
                Box::new(report::Report),
            ],
        }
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

    fn resolve_section(&self, domain: &str, section: &str, raw: Value) -> Result<Value, String> {
        let dom = || {
            domains::lookup(domain).ok_or_else(|| {
                format!(
                    "unknown domain `{domain}` (known: {})",
                    domains::NAMES.join(", ")
                )
            })
        };
        match section {
            "sample" => dom()?.resolve(domains::DomainStage::Sample, raw),
            "library" => dom()?.resolve(domains::DomainStage::Library, raw),
            "costs" => dom()?.resolve(domains::DomainStage::Costs, raw),
            "features" => dom()?.resolve(domains::DomainStage::Features, raw),
            "split" => typed_section::<SplitParams>(raw),
            "train" => typed_section::<TrainParams>(raw),
            "evaluate" => typed_section::<EvaluateParams>(raw),
            "report" => typed_section::<ReportParams>(raw),
            other => Err(format!("unknown section `{other}`")),
        }
    }
}
