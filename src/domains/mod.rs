//! Case studies as domains, and the registry the pipeline looks them up in.
//!
//! Each domain is one folder implementing the typed [`Domain`] trait. The
//! pipeline works with untyped params (YAML turned into JSON values), so
//! [`AnyDomain`] erases the param types: it defaults and validates a section
//! (`resolve`), which is what the cache key hashes, and runs a stage on
//! already-resolved params.

pub mod contract;
pub mod envs;
pub mod heuristics;
pub mod import;
pub mod planners;
pub mod seeds2d;
pub mod synthetic;

pub use contract::*;
pub use envs::EnvRecord;

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::names::Named;
use crate::table::Table;

crate::named_enum! {
    /// The four stages a domain implements; each reads its config section of the
    /// same name.
    pub enum DomainStage: "domain stage" {
        Sample = "sample",
        Library = "library",
        Costs = "costs",
        Features = "features",
    }
}

impl DomainStage {
    pub fn name(self) -> &'static str {
        self.as_str()
    }

    /// The stages whose tables this one reads, in the order [`AnyDomain::run`]
    /// receives them: written here once, for the DAG and for the run.
    pub fn inputs(self) -> &'static [&'static str] {
        match self {
            DomainStage::Sample => &[],
            DomainStage::Library => &["sample"],
            DomainStage::Costs | DomainStage::Features => &["sample", "library"],
        }
    }
}

/// A domain with its param types erased.
pub trait AnyDomain: Send + Sync {
    fn name(&self) -> &'static str;
    fn version(&self, stage: DomainStage) -> u32;
    /// Defaults and validates a config section; the result is canonical JSON.
    /// Error paths are relative to the section.
    fn resolve(&self, stage: DomainStage, section: Value) -> Result<Value, ParamError>;
    /// The library size the resolved `library` params give, when known before
    /// the library is built (checks `train.budget` up front).
    fn library_size(&self, library_params: &Value) -> Option<usize>;
    /// See [`Domain::check_sections`], on the resolved sections (sections that do not
    /// parse are left to their own checks).
    fn check_sections(
        &self,
        library: &Value,
        costs: &Value,
        features: &Value,
    ) -> Result<(), ParamError>;
    /// See [`Domain::figure`]; `cost_params` are the resolved `costs` section.
    fn figure(
        &self,
        cost_params: &Value,
        envs: &Table,
        library: &Table,
        env_row: usize,
        elements: &[u32],
        seed: u64,
    ) -> Option<Result<crate::plot::Canvas, DomainError>>;
    /// See [`Domain::reproducible`]; `None` when the stage's output is a function of
    /// the config, else why not.
    fn not_reproducible(&self, stage: DomainStage, params: &Value) -> Option<String>;
    /// Files the sample stage reads, from its resolved params.
    fn data_files(&self, sample_params: &Value) -> Result<Vec<String>, DomainError>;
    /// See [`Domain::env_table`]; `sample_params` are the resolved `sample` section.
    /// Checks that the env ids are distinct.
    fn env_table(
        &self,
        sample_params: &Value,
        library: &Table,
        envs: &[EnvRecord],
    ) -> Result<Table, DomainError>;
    /// Runs a stage. `inputs` are the tables of [`DomainStage::inputs`], in that
    /// order; `files` go to the sample stage.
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

fn canonical<P: Params>(section: Value) -> Result<Value, ParamError> {
    let p: P = parse_params(section)?;
    serde_json::to_value(p).map_err(|e| ParamError::whole(e.to_string()))
}

fn parse<P: DeserializeOwned>(v: &Value) -> Result<P, DomainError> {
    serde_json::from_value(v.clone())
        .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))
}

impl<D: Domain> AnyDomain for D {
    fn name(&self) -> &'static str {
        Domain::name(self)
    }

    fn version(&self, stage: DomainStage) -> u32 {
        Domain::version(self, stage.name())
    }

    fn library_size(&self, library_params: &Value) -> Option<usize> {
        Domain::library_size(self, &parse(library_params).ok()?)
    }

    fn check_sections(
        &self,
        library: &Value,
        costs: &Value,
        features: &Value,
    ) -> Result<(), ParamError> {
        match (parse(library), parse(costs), parse(features)) {
            (Ok(l), Ok(c), Ok(f)) => Domain::check_sections(self, &l, &c, &f),
            _ => Ok(()),
        }
    }

    fn resolve(&self, stage: DomainStage, section: Value) -> Result<Value, ParamError> {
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
        seed: u64,
    ) -> Option<Result<crate::plot::Canvas, DomainError>> {
        match parse(cost_params) {
            Ok(p) => Domain::figure(self, &p, envs, library, env_row, elements, seed),
            Err(e) => Some(Err(e)),
        }
    }

    fn env_table(
        &self,
        sample_params: &Value,
        library: &Table,
        envs: &[EnvRecord],
    ) -> Result<Table, DomainError> {
        let t = Domain::env_table(self, &parse(sample_params)?, library, envs)?;
        let ids = t.u32("env_id")?;
        let mut seen = std::collections::HashMap::new();
        for (r, &id) in ids.iter().enumerate() {
            if let Some(first) = seen.insert(id, r) {
                // Where the two came from: their records when the table has one row per
                // record, else the file (records of one environment per row, as case B's
                // phi(x, xi) rows are, are one table row).
                let msg = if t.n_rows() == envs.len() {
                    // A record without `env_id` takes its position as its id.
                    let how = |e: &EnvRecord| match e.env_id {
                        Some(_) => e.at.clone(),
                        None => format!("{}, by its position", e.at),
                    };
                    let (a, b) = (&envs[first], &envs[r]);
                    match b.env_id {
                        Some(_) => {
                            format!("{}: env_id {id} is given twice (first at {})", b.at, how(a))
                        }
                        None => format!(
                            "{}: its position makes it env_id {id}, which {} also has",
                            b.at,
                            how(a)
                        ),
                    }
                } else {
                    let file = envs.first().map_or("", |e| record_file(&e.at));
                    format!(
                        "{file}: env_id {id} is given twice (environments {} and {})",
                        first + 1,
                        r + 1
                    )
                };
                return Err(DomainError::Data(msg));
            }
        }
        Ok(t)
    }

    fn not_reproducible(&self, stage: DomainStage, params: &Value) -> Option<String> {
        if stage != DomainStage::Costs {
            return None;
        }
        parse(params)
            .ok()
            .and_then(|p| Domain::reproducible(self, &p).err())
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
        if inputs.len() != stage.inputs().len() {
            return Err(DomainError::Data(format!(
                "stage {stage} reads {} input tables, got {}",
                stage.inputs().len(),
                inputs.len()
            )));
        }
        match stage {
            DomainStage::Sample => {
                let p = parse(params)?;
                if Domain::data_files(self, &p).is_empty() {
                    self.sample(&p, seed)
                } else {
                    self.sample_files(&p, seed, files)
                }
            }
            DomainStage::Library => self.library(&parse(params)?, seed, inputs[0], progress),
            DomainStage::Costs => self.costs(&parse(params)?, seed, inputs[0], inputs[1], progress),
            DomainStage::Features => self.features(&parse(params)?, inputs[0], inputs[1], progress),
        }
    }
}

/// Every domain lp knows: its config name and its constructor. The one place a
/// domain is registered.
type Constructor = fn() -> Box<dyn AnyDomain>;

const DOMAINS: &[(&str, Constructor)] = &[
    ("synthetic", || Box::new(synthetic::Synthetic)),
    ("import", || Box::new(import::Import)),
    ("heuristics", || Box::new(heuristics::Heuristics)),
    ("seeds2d", || Box::new(seeds2d::Seeds2d)),
    ("planners", || Box::new(planners::Planners)),
];

/// The domain a config names.
pub fn lookup(name: &str) -> Option<Box<dyn AnyDomain>> {
    DOMAINS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, make)| make())
}

/// The names [`lookup`] accepts, in registration order.
pub fn names() -> Vec<&'static str> {
    DOMAINS.iter().map(|(n, _)| *n).collect()
}

/// The file of an [`EnvRecord`]'s place: `file`, `file:LINE` (CSV), `file: row N`
/// (Parquet) or `file: environment N` (a YAML or JSON list).
fn record_file(at: &str) -> &str {
    let number = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_digit());
    for sep in [": row ", ": environment ", ":"] {
        if let Some((file, n)) = at.rsplit_once(sep) {
            if number(n) {
                return file;
            }
        }
    }
    at
}

#[cfg(test)]
mod tests {
    use super::record_file;

    #[test]
    fn a_records_place_gives_its_file() {
        for (at, file) in [
            ("e.csv:3", "e.csv"),
            ("dir/e.parquet: row 12", "dir/e.parquet"),
            ("e.yaml: environment 2", "e.yaml"),
            ("e.yaml", "e.yaml"),
            ("odd: name.yaml", "odd: name.yaml"),
            ("v2:x.csv:4", "v2:x.csv"),
        ] {
            assert_eq!(record_file(at), file, "{at}");
        }
    }
}
