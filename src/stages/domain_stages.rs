//! `sample`, `library`, `costs`, `features`: the domain's four stages.
//!
//! The key holds the domain's name, its fully defaulted section and, for the
//! stages that draw random numbers, the config seed. `features` draws none, so
//! its key does not depend on the seed except through its inputs.

use serde_json::{json, Value};

use crate::domains::{self, DomainStage};
use crate::learn::Split;
use crate::names::Named;
use crate::pipeline::stage::{Job, Output, Resolved, StageError, StageImpl};

pub struct DomainStageImpl(pub DomainStage);

impl DomainStageImpl {
    fn domain(resolved: &Resolved) -> Result<Box<dyn domains::AnyDomain>, StageError> {
        domains::lookup(&resolved.domain)
            .ok_or_else(|| StageError(format!("unknown domain `{}`", resolved.domain)))
    }

    fn seeded(&self) -> bool {
        self.0 != DomainStage::Features
    }
}

impl StageImpl for DomainStageImpl {
    fn kind(&self) -> &'static str {
        self.0.name()
    }

    fn version(&self, resolved: &Resolved) -> u32 {
        Self::domain(resolved).map_or(0, |d| d.version(self.0))
    }

    fn inputs(&self) -> &'static [&'static str] {
        self.0.inputs()
    }

    /// Costs and features are computed per environment (each environment's rows depend
    /// on it alone, with randomness drawn per (env, element)), so they split over the
    /// rows of `sample`.
    fn shard_input(&self) -> Option<&'static str> {
        match self.0 {
            DomainStage::Costs | DomainStage::Features => Some("sample"),
            _ => None,
        }
    }

    fn files(&self, resolved: &Resolved) -> Result<Vec<String>, String> {
        if self.0 != DomainStage::Sample {
            return Ok(Vec::new());
        }
        Self::domain(resolved)
            .map_err(|e| e.0)?
            .data_files(&resolved.section("sample"))
            .map_err(|e| stage_error(self.0, e).0)
    }

    fn notes(&self, resolved: &Resolved) -> Vec<(String, String)> {
        Self::domain(resolved)
            .ok()
            .and_then(|d| d.not_reproducible(self.0, &resolved.section(self.0.name())))
            .map(|why| vec![("reproducible".to_string(), format!("false: {why}"))])
            .unwrap_or_default()
    }

    fn params(&self, resolved: &Resolved, _level: Option<usize>) -> Value {
        let mut p = json!({
            "domain": resolved.domain,
            "params": resolved.section(self.0.name()),
        });
        if self.seeded() {
            p["seed"] = json!(resolved.seed);
        }
        p
    }

    fn run(&self, job: &Job) -> Result<Output, StageError> {
        let domain = Self::domain(job.resolved)?;
        let tables = self
            .0
            .inputs()
            .iter()
            .map(|kind| job.input(kind).map(|a| a.data()))
            .collect::<Result<Vec<_>, _>>()?;
        let files = job
            .files
            .iter()
            .map(|(name, bytes)| {
                let table = if name.ends_with(".parquet") {
                    Some(
                        crate::io::read_parquet_import(bytes.clone())
                            .map_err(|e| match e {
                                // The decoder's own errors: the file is not Parquet lp can read.
                                crate::io::IoError::Parquet(_) | crate::io::IoError::Arrow(_) => {
                                    StageError(format!("{name}: not a readable Parquet file: {e}"))
                                }
                                // A readable file with a bad value: the message names it.
                                e => StageError(format!("{name}: {e}")),
                            })?
                            .0,
                    )
                } else {
                    None
                };
                Ok(domains::DataFile {
                    name: name.clone(),
                    bytes: bytes.clone(),
                    table,
                })
            })
            .collect::<Result<Vec<_>, StageError>>()?;
        let table = domain
            .run(
                self.0,
                &job.params["params"],
                job.resolved.seed,
                &tables,
                &files,
                job.progress,
            )
            .map_err(|e| stage_error(self.0, e))?;
        check_schema(self.0, &table)?;
        Ok(Output::table(table))
    }
}

/// A domain's error, with a param error's key placed in the stage's section.
fn stage_error(stage: DomainStage, e: domains::DomainError) -> StageError {
    match e {
        domains::DomainError::Param(p) => {
            StageError(format!("invalid parameter {}", p.within(stage.name())))
        }
        other => other.into(),
    }
}

/// Enforces the contract's fixed leading columns, so a domain bug surfaces here
/// and not three stages later.
fn check_schema(stage: DomainStage, t: &crate::table::Table) -> Result<(), StageError> {
    let fail = |m: String| StageError(format!("domain broke the {} schema: {m}", stage.name()));
    match stage {
        DomainStage::Sample => {
            let ids = t.u32("env_id").map_err(|e| fail(e.to_string()))?;
            if ids.iter().enumerate().any(|(i, &id)| id as usize != i) {
                return Err(fail("env_id must be 0..n in order".into()));
            }
            let split = t.str("split").map_err(|e| fail(e.to_string()))?;
            if let Some(bad) = split.iter().find(|s| Split::parse(s).is_none()) {
                return Err(fail(format!("split value {bad:?}")));
            }
        }
        DomainStage::Library => {
            let ids = t.u32("element_id").map_err(|e| fail(e.to_string()))?;
            if ids.is_empty() || ids.iter().enumerate().any(|(i, &id)| id as usize != i) {
                return Err(fail("element_id must be 0..L in order, L >= 1".into()));
            }
        }
        DomainStage::Costs => {
            t.u32("env_id").map_err(|e| fail(e.to_string()))?;
            t.u32("element_id").map_err(|e| fail(e.to_string()))?;
            let c = t.f64("cost").map_err(|e| fail(e.to_string()))?;
            if let Some(bad) = c.iter().find(|c| !c.is_finite()) {
                return Err(fail(format!("cost {bad} is not finite")));
            }
        }
        DomainStage::Features => {
            t.u32("env_id").map_err(|e| fail(e.to_string()))?;
            let (_, v) = t.f64_fixed("phi").map_err(|e| fail(e.to_string()))?;
            if v.iter().any(|x| !x.is_finite()) {
                return Err(fail("phi has a non-finite value".into()));
            }
        }
    }
    Ok(())
}
