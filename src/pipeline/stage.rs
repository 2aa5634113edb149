//! What the pipeline needs to know of a stage, and nothing more.
//!
//! The engine schedules, caches and stores; the `stages` layer implements
//! [`StageImpl`] for each kind and provides a [`Registry`]. A stage receives its
//! resolved params and its input artifacts as tables and returns tables (and, for
//! `report`, files to publish). It never sees paths or YAML.

use std::sync::Arc;

use serde_json::{Map, Value};

use crate::params::ParamError;
use crate::progress::Progress;
use crate::table::Table;

/// A config after every section was defaulted and validated.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub name: String,
    pub seed: u64,
    pub domain: String,
    /// Section name -> fully defaulted params.
    pub sections: Map<String, Value>,
}

impl Resolved {
    pub fn section(&self, name: &str) -> Value {
        self.sections
            .get(name)
            .cloned()
            .unwrap_or(Value::Object(Map::new()))
    }
}

/// A stored artifact, loaded: its tables by name (the main one is `data`) and
/// its manifest.
#[derive(Debug, Clone)]
pub struct Artifact {
    pub key: String,
    pub stage: String,
    pub instance: String,
    pub tables: Vec<(String, Table)>,
    /// Extra files (report outputs), by relative name.
    pub files: Vec<(String, Vec<u8>)>,
    pub params: Value,
}

impl Artifact {
    pub fn table(&self, name: &str) -> Option<&Table> {
        self.tables.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    /// The main table.
    pub fn data(&self) -> &Table {
        self.table("data")
            .or_else(|| self.tables.first().map(|(_, t)| t))
            .expect("artifacts have at least one table")
    }
}

/// One input of a job.
#[derive(Debug, Clone)]
pub struct Input {
    pub instance: String,
    pub kind: String,
    pub level: Option<usize>,
    pub artifact: Arc<Artifact>,
}

/// Everything a stage run gets.
pub struct Job<'a> {
    pub instance: &'a str,
    pub level: Option<usize>,
    pub params: &'a Value,
    pub resolved: &'a Resolved,
    pub inputs: &'a [Input],
    /// The data files the stage declared (`StageImpl::files`), read and verified.
    pub files: &'a [(String, Vec<u8>)],
    pub progress: &'a dyn Progress,
}

impl Job<'_> {
    /// The single input of a kind.
    pub fn input(&self, kind: &str) -> Result<&Artifact, StageError> {
        self.inputs
            .iter()
            .find(|i| i.kind == kind)
            .map(|i| i.artifact.as_ref())
            .ok_or_else(|| StageError(format!("{}: missing input `{kind}`", self.instance)))
    }

    /// All inputs of a kind, in level order (the levels of a repeated stage).
    pub fn inputs_of(&self, kind: &str) -> Vec<&Input> {
        let mut v: Vec<&Input> = self.inputs.iter().filter(|i| i.kind == kind).collect();
        v.sort_by_key(|i| i.level);
        v
    }
}

/// What a stage produces.
#[derive(Debug, Clone, Default)]
pub struct Output {
    /// Named tables; the main one is `data`.
    pub tables: Vec<(String, Table)>,
    /// Files to publish (reports), by relative name.
    pub files: Vec<(String, Vec<u8>)>,
}

impl Output {
    pub fn table(t: Table) -> Output {
        Output {
            tables: vec![("data".into(), t)],
            files: Vec::new(),
        }
    }
}

/// A stage failure, already worded for the user.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct StageError(pub String);

impl From<crate::table::TableError> for StageError {
    fn from(e: crate::table::TableError) -> Self {
        StageError(e.to_string())
    }
}

pub trait StageImpl: Send + Sync {
    fn kind(&self) -> &'static str;
    /// Implementation version: part of the key; bump when output bytes change.
    fn version(&self, resolved: &Resolved) -> u32;
    /// Kinds of the inputs it consumes (a repeated stage's own earlier levels are implicit).
    fn inputs(&self) -> &'static [&'static str];
    /// The params that go into the key (fully defaulted, canonical JSON).
    fn params(&self, resolved: &Resolved, level: Option<usize>) -> Value;
    /// Data files the stage reads (imported datasets), as the config names them;
    /// their contents are hashed into the key. Paths are relative to the project root.
    fn files(&self, resolved: &Resolved) -> Result<Vec<String>, String> {
        let _ = resolved;
        Ok(Vec::new())
    }
    /// Provenance notes for the artifact, e.g. why its content is not reproducible:
    /// written to the manifest and to the Parquet metadata as `lp.note.<key>`.
    fn notes(&self, resolved: &Resolved) -> Vec<(String, String)> {
        let _ = resolved;
        Vec::new()
    }
    /// The input kind over whose main table's rows this stage can be computed in shards
    /// (see `pipeline::shard`): its output for a slice of those rows must be exactly
    /// the same rows of its output for all of them, every table concatenated in order.
    fn shard_input(&self) -> Option<&'static str> {
        None
    }
    /// The dotted config key whose value is this stage's number of instances
    /// (`train_level`: `train.budget`, one per list level), or None for a stage computed
    /// once. A pipeline entry of a repeated kind must say `levels: <that key>` and no other
    /// entry may say `levels`: stages read the count from that key (a level knows whether
    /// it is the last, `evaluate` how many levels to expect), so another count would give
    /// them instances that disagree with it.
    fn repeat(&self) -> Option<&'static str> {
        None
    }
    /// Whether the output is a report to publish under `reports/<name>/`.
    fn publishes(&self) -> bool {
        false
    }
    fn run(&self, job: &Job) -> Result<Output, StageError>;
}

/// What the engine knows of the stages: their kinds, the config sections they
/// read, the domains a config may name, and how to default and check params.
pub trait Registry: Sync {
    fn stage(&self, kind: &str) -> Option<&dyn StageImpl>;
    fn kinds(&self) -> Vec<&'static str>;
    /// The param sections a config may hold, in pipeline order.
    fn sections(&self) -> &'static [&'static str];
    /// The domains a config may name.
    fn domains(&self) -> Vec<&'static str>;
    /// Defaults and validates one config section for a domain; error paths are
    /// relative to the section.
    fn resolve_section(&self, domain: &str, section: &str, raw: Value)
        -> Result<Value, ParamError>;
    /// Checks across sections once each is resolved (e.g. the budget against the
    /// library size); error paths are absolute (`train.budget`).
    fn check(&self, resolved: &Resolved) -> Result<(), ParamError> {
        let _ = resolved;
        Ok(())
    }
}
