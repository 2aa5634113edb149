//! The Domain contract: what differs between case studies.
//!
//! A domain samples environments, provides the element library, computes the
//! cost matrix c(x, xi) and the features phi. Everything a domain produces is a
//! [`Table`]; the pipeline stores it. A domain never touches files, YAML or
//! Parquet: its params arrive as typed, defaulted structs (one per stage) and its
//! randomness from [`crate::rng::Rng::derive`].
//!
//! Table schemas (column order as listed; domain columns follow the fixed ones):
//! - sample:   `env_id u32`, `split str` (train | validation | test), domain columns.
//! - library:  `element_id u32`, `name str`, domain columns.
//! - costs:    `env_id u32`, `element_id u32`, `cost f64`, diagnostics; env-major,
//!   every (env, element) pair exactly once.
//! - features: `env_id u32`, [`element_id u32`], `phi f64[d]`; with `element_id`
//!   the features are phi(x, xi) (paper 3.1.1), without it phi(x) (3.1.2).

use serde::Serialize;

use crate::table::{Table, TableError};

pub use crate::params::{parse_params, ParamError, Params};
pub use crate::progress::{NoProgress, Progress};

#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    /// A param value that passed parsing but cannot be used.
    #[error("invalid parameter {0}")]
    Param(ParamError),
    /// Input data (an imported file, an upstream table) that is malformed.
    #[error("{0}")]
    Data(String),
    #[error(transparent)]
    Table(#[from] TableError),
}

/// The most environments a generated domain samples: 10,000 times the largest case
/// study's (case A's 1,000), far beyond what its costs could be computed for. It bounds
/// the sizes so that they cannot overflow; it does not promise that their tables fit in
/// memory (10 million environments of a library of 100 are a billion cost rows).
pub const MAX_ENVIRONMENTS: usize = 10_000_000;

/// The split sizes of a generated domain; environments get contiguous blocks
/// (draws are i.i.d., so a contiguous split is a random split).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Sizes {
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
}

impl Sizes {
    pub fn total(&self) -> usize {
        self.n_train + self.n_validation + self.n_test
    }

    /// Training needs environments, and at most [`MAX_ENVIRONMENTS`] in all (env ids are
    /// u32, and every stage holds a row per environment). (The pipeline also needs a
    /// validation and a test environment; it checks that itself, so a library user may
    /// sample training environments only.)
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.n_train == 0 {
            return Err(ParamError::new("n_train", "must be at least 1"));
        }
        // Keyed on the first size whose addition crosses the bound (the one a `--set` or
        // a config line most likely made too large).
        let mut total = 0usize;
        for (key, n) in [
            ("n_train", self.n_train),
            ("n_validation", self.n_validation),
            ("n_test", self.n_test),
        ] {
            match total.checked_add(n) {
                Some(t) if t <= MAX_ENVIRONMENTS => total = t,
                _ => {
                    return Err(ParamError::new(
                        key,
                        format!(
                            "is {n}; the split sizes ({} + {} + {}) may add up to at most \
                             {MAX_ENVIRONMENTS} environments",
                            self.n_train, self.n_validation, self.n_test
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// The split label of each env_id 0..total.
    pub fn labels(&self) -> Vec<String> {
        let mut v = Vec::with_capacity(self.total());
        v.extend(std::iter::repeat_n("train".to_string(), self.n_train));
        v.extend(std::iter::repeat_n(
            "validation".to_string(),
            self.n_validation,
        ));
        v.extend(std::iter::repeat_n("test".to_string(), self.n_test));
        v
    }
}

/// One input file of an imported dataset: its name as the config wrote it, its
/// bytes, and, for Parquet files, the decoded table (decoding is IO's job).
#[derive(Debug, Clone)]
pub struct DataFile {
    pub name: String,
    pub bytes: Vec<u8>,
    pub table: Option<Table>,
}

/// A case study's environment sampler, library, cost and features.
pub trait Domain: Send + Sync {
    type SampleParams: Params;
    type LibraryParams: Params;
    type CostParams: Params;
    type FeatureParams: Params;

    /// The name configs use (`domain: heuristics`).
    fn name(&self) -> &'static str;

    /// Implementation version of a stage's output; bump it when the bytes a stage
    /// writes for the same params would change (it is part of the cache key).
    fn version(&self, stage: &str) -> u32 {
        let _ = stage;
        1
    }

    fn sample(&self, p: &Self::SampleParams, seed: u64) -> Result<Table, DomainError>;

    /// The library size L these params give, when it is known before the
    /// library stage runs (lets the config check `train.budget <= L` up front).
    fn library_size(&self, p: &Self::LibraryParams) -> Option<usize> {
        let _ = p;
        None
    }

    /// Files the sample stage reads (imported datasets), as written in the config.
    /// The pipeline hashes their contents into the cache key and hands them to
    /// [`Domain::sample_files`]; a domain that reads no files keeps the default.
    fn data_files(&self, p: &Self::SampleParams) -> Vec<String> {
        let _ = p;
        Vec::new()
    }

    /// `sample` for a domain with [`Domain::data_files`]; `files` are in that order.
    fn sample_files(
        &self,
        p: &Self::SampleParams,
        seed: u64,
        files: &[DataFile],
    ) -> Result<Table, DomainError> {
        let _ = files;
        self.sample(p, seed)
    }

    fn library(
        &self,
        p: &Self::LibraryParams,
        seed: u64,
        envs: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError>;

    fn costs(
        &self,
        p: &Self::CostParams,
        seed: u64,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError>;

    fn features(
        &self,
        p: &Self::FeatureParams,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError>;

    /// A picture of environment row `env_row` with what the listed elements do in
    /// it (level 1 first), for the report's figures (paper Figs. 3-5, 7); `seed`
    /// is the config's, for domains whose costs draw random numbers. `None`: this
    /// domain draws nothing.
    fn figure(
        &self,
        p: &Self::CostParams,
        envs: &Table,
        library: &Table,
        env_row: usize,
        elements: &[u32],
        seed: u64,
    ) -> Option<Result<crate::plot::Canvas, DomainError>> {
        let _ = (p, envs, library, env_row, elements, seed);
        None
    }

    /// The rows of this domain's `sample` table (`env_id` and the domain columns; no
    /// `split`) for environments a user describes (`lp predict --env FILE`), so the
    /// `features` code computes their features as it computed the trained ones. Each
    /// record is one environment in the domain's own terms, with defaults from the
    /// config's sample params; the sample table's own columns are always accepted as
    /// well. `library` is the trained library. Errors name the record and the field.
    fn env_table(
        &self,
        p: &Self::SampleParams,
        library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let _ = (p, library, envs);
        Err(DomainError::Data(format!(
            "the {} domain does not read environment files",
            self.name()
        )))
    }

    /// Whether the costs these params give are a function of the config alone. A
    /// domain whose costs depend on wall-clock time says why not; the costs artifact's
    /// provenance then records it.
    fn reproducible(&self, p: &Self::CostParams) -> Result<(), String> {
        let _ = p;
        Ok(())
    }

    /// Checks that the library, costs and features params agree with each other, for
    /// what a mismatch would otherwise fail in a stage, after the stages before it had
    /// run. Error paths are from the config's top (`costs.n_waypoints`).
    fn check_sections(
        &self,
        library: &Self::LibraryParams,
        costs: &Self::CostParams,
        features: &Self::FeatureParams,
    ) -> Result<(), ParamError> {
        let _ = (library, costs, features);
        Ok(())
    }
}
