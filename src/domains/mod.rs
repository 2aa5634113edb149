//! Case studies as domains, and the registry the pipeline looks them up in.
//!
//! Each domain is one folder implementing the typed [`Domain`] trait. The
//! pipeline works with untyped params (YAML turned into JSON values), so
//! [`AnyDomain`] erases the param types: it defaults and validates a section
//! (`resolve`), which is what the cache key hashes, and runs a stage on
//! already-resolved params.

pub mod contract;
pub mod heuristics;
pub mod import;
pub mod seeds2d;
pub mod synthetic;

pub use contract::*;

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::table::Table;

/// The four stages a domain implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DomainStage {
    Sample,
    Library,
    Costs,
    Features,
}

impl DomainStage {
    pub fn name(self) -> &'static str {
        match self {
            DomainStage::Sample => "sample",
            DomainStage::Library => "library",
            DomainStage::Costs => "costs",
            DomainStage::Features => "features",
        }
    }
}

/// A domain with its param types erased.
pub trait AnyDomain: Send + Sync {
    fn name(&self) -> &'static str;
    fn version(&self, stage: DomainStage) -> u32;
    /// Defaults and validates a config section; the result is canonical JSON.
    fn resolve(&self, stage: DomainStage, section: Value) -> Result<Value, String>;
    /// See [`Domain::figure`]; `cost_params` are the resolved `costs` section.
    fn figure(
        &self,
        cost_params: &Value,
        envs: &Table,
        library: &Table,
        env_row: usize,
        elements: &[u32],
    ) -> Option<Result<crate::plot::Canvas, DomainError>>;
    /// Files the sample stage reads, from its resolved params.
    fn data_files(&self, sample_params: &Value) -> Result<Vec<String>, DomainError>;
    /// Runs a stage. `inputs` are: sample: none; library: [sample];
    /// costs and features: [sample, library]. `files` go to the sample stage.
    fn run(
        &self,
        stage: DomainStage,
        params: &Value,
        seed: u64,
        inputs: &[&Table],
        files: &[DataFile],
        progress: &dyn Progress,
    ) -> Result<Table, DomainError>;
}

fn canonical<P: Params>(section: Value) -> Result<Value, String> {
    let p: P = parse_params(section)?;
    serde_json::to_value(p).map_err(|e| e.to_string())
}

fn parse<P: DeserializeOwned>(v: &Value) -> Result<P, DomainError> {
    serde_json::from_value(v.clone()).map_err(|e| DomainError::Param(e.to_string()))
}

impl<D: Domain> AnyDomain for D {
    fn name(&self) -> &'static str {
        Domain::name(self)
    }

    fn version(&self, stage: DomainStage) -> u32 {
        Domain::version(self, stage.name())
    }

    fn resolve(&self, stage: DomainStage, section: Value) -> Result<Value, String> {
        match stage {
            DomainStage::Sample => canonical::<D::SampleParams>(section),
            DomainStage::Library => canonical::<D::LibraryParams>(section),
            DomainStage::Costs => canonical::<D::CostParams>(section),
            DomainStage::Features => canonical::<D::FeatureParams>(section),
        }
    }

    fn data_files(&self, sample_params: &Value) -> Result<Vec<String>, DomainError> {
        Ok(Domain::data_files(self, &parse(sample_params)?))
    }

    fn figure(
        &self,
        cost_params: &Value,
        envs: &Table,
        library: &Table,
        env_row: usize,
        elements: &[u32],
    ) -> Option<Result<crate::plot::Canvas, DomainError>> {
        match parse(cost_params) {
            Ok(p) => Domain::figure(self, &p, envs, library, env_row, elements),
            Err(e) => Some(Err(e)),
        }
    }

    fn run(
        &self,
        stage: DomainStage,
        params: &Value,
        seed: u64,
        inputs: &[&Table],
        files: &[DataFile],
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let need = |n: usize| {
            if inputs.len() < n {
                Err(DomainError::Data(format!(
                    "stage {} needs {n} input tables, got {}",
                    stage.name(),
                    inputs.len()
                )))
            } else {
                Ok(())
            }
        };
        match stage {
            DomainStage::Sample => {
                let p = parse(params)?;
                if Domain::data_files(self, &p).is_empty() {
                    self.sample(&p, seed)
                } else {
                    self.sample_files(&p, seed, files)
                }
            }
            DomainStage::Library => {
                need(1)?;
                self.library(&parse(params)?, seed, inputs[0], progress)
            }
            DomainStage::Costs => {
                need(2)?;
                self.costs(&parse(params)?, seed, inputs[0], inputs[1], progress)
            }
            DomainStage::Features => {
                need(2)?;
                self.features(&parse(params)?, inputs[0], inputs[1], progress)
            }
        }
    }
}

/// Every domain lp knows, by config name.
pub fn lookup(name: &str) -> Option<Box<dyn AnyDomain>> {
    match name {
        "synthetic" => Some(Box::new(synthetic::Synthetic)),
        "import" => Some(Box::new(import::Import)),
        "heuristics" => Some(Box::new(heuristics::Heuristics)),
        "seeds2d" => Some(Box::new(seeds2d::Seeds2d)),
        _ => None,
    }
}

/// The names [`lookup`] accepts, for error messages.
pub const NAMES: &[&str] = &["synthetic", "import", "heuristics", "seeds2d"];
