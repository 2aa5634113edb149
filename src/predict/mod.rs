//! Using what lp learned: a trained list's predictions for new environments
//! (`lp predict`), as a small library API.
//!
//! Why it is shaped this way: a prediction must be what training would have predicted
//! for the same environment, so nothing here re-implements a stage. The environments
//! become rows of the domain's own `sample` table ([`crate::domains::Domain::env_table`]),
//! their features come from the domain's `features` code with the config's resolved
//! `features` params and the trained library, and the scores from the [`Scorer`](crate::learn::Scorer)s
//! rebuilt from the `train_level@k` weights ([`TrainedList`]). Loading reads the cache
//! only (through the [`Store`], which re-hashes what it reads); a missing level is an
//! error naming it, never a reason to compute.
//!
//! ```no_run
//! use lp::predict::Predictor;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // `dag` is a resolved config (`lp::pipeline::dag::resolve`), `store` its artifacts.
//! # let (store, dag): (lp::pipeline::store::Store, lp::pipeline::dag::Dag) = todo!();
//! let predictor = Predictor::load(&store, &dag)?;
//! let envs = predictor.env_table(&lp::predict::decode("envs.csv", std::fs::read("envs.csv")?)?)?;
//! for row in predictor.predict(&envs)? {
//!     println!("{} {} {:?} {} {}", row.env_id, row.method, row.surrogate, row.level, row.element_id);
//! }
//! # Ok(()) }
//! ```

mod envfile;
mod list;

pub use envfile::{decode, table_records, MAX_TEXT_BYTES};
pub use list::{ListError, MethodList, PredictionRow, TrainedList};

use serde_json::Value;

use crate::domains::{self, AnyDomain, DomainStage, EnvRecord, NoProgress};
use crate::pipeline::dag::Dag;
use crate::pipeline::store::Store;
use crate::table::{Column, Table};

#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    /// Stage instances whose artifacts are not in the cache (`lp run` computes them).
    #[error("not in the cache: {}", .0.join(", "))]
    Missing(Vec<String>),
    /// A cached artifact that cannot be used (corrupt, or not the schema expected).
    #[error("{0}")]
    Artifact(String),
    /// The environments or features given do not fit the domain or the list.
    #[error("{0}")]
    Input(String),
    /// The config's pipeline cannot predict (it has no library or no level stage).
    #[error("{0}")]
    Pipeline(String),
}

/// A trained list with what it needs to predict: the domain, its resolved sample and
/// features params, the library, the config seed.
pub struct Predictor {
    domain: Box<dyn AnyDomain>,
    sample_params: Value,
    feature_params: Value,
    seed: u64,
    pub library: Table,
    pub list: TrainedList,
    /// The keys of the artifacts read: `library`, `train_level@1..B`.
    pub keys: Vec<(String, String)>,
}

impl Predictor {
    /// Loads the library and every level of a resolved config from the store.
    pub fn load(store: &Store, dag: &Dag) -> Result<Predictor, PredictError> {
        let r = &dag.resolved;
        let domain = domains::lookup(&r.domain)
            .ok_or_else(|| PredictError::Artifact(format!("unknown domain `{}`", r.domain)))?;
        let library = dag
            .nodes
            .iter()
            .find(|n| n.kind == "library")
            .ok_or_else(|| PredictError::Pipeline("the pipeline has no library stage".into()))?;
        let mut levels: Vec<_> = dag
            .nodes
            .iter()
            .filter(|n| n.kind == "train_level")
            .collect();
        levels.sort_by_key(|n| n.level);
        if levels.is_empty() {
            return Err(PredictError::Pipeline(
                "the pipeline has no train_level stage".into(),
            ));
        }
        let wanted: Vec<_> = std::iter::once(library)
            .chain(levels.iter().copied())
            .collect();
        let missing: Vec<String> = wanted
            .iter()
            .filter(|n| !store.exists(&n.key))
            .map(|n| n.instance.clone())
            .collect();
        if !missing.is_empty() {
            return Err(PredictError::Missing(missing));
        }
        let load = |n: &crate::pipeline::dag::Node| {
            store
                .load(&n.key)
                .map_err(|e| PredictError::Artifact(format!("{}: {e}", n.instance)))
        };
        let lib = load(library)?;
        let level_artifacts = levels
            .iter()
            .map(|n| load(n))
            .collect::<Result<Vec<_>, _>>()?;
        let library_table = lib.data().clone();
        let element_weights = r.section("train")["element_weights"]
            .as_bool()
            .unwrap_or(false);
        let tables: Vec<&Table> = level_artifacts.iter().map(|a| a.data()).collect();
        let list = TrainedList::from_level_tables(&tables, library_table.n_rows(), element_weights)
            .map_err(|e| PredictError::Artifact(e.0))?;
        Ok(Predictor {
            domain,
            sample_params: r.section("sample"),
            feature_params: r.section("features"),
            seed: r.seed,
            library: library_table,
            list,
            keys: wanted
                .iter()
                .map(|n| (n.instance.clone(), n.key.clone()))
                .collect(),
        })
    }

    /// The domain's sample rows for described environments (see [`decode`]).
    pub fn env_table(&self, envs: &[EnvRecord]) -> Result<Table, PredictError> {
        self.domain
            .env_table(&self.sample_params, &self.library, envs)
            .map_err(|e| PredictError::Input(e.to_string()))
    }

    /// The features of sample rows, computed by the domain's `features` code.
    pub fn features(&self, envs: &Table) -> Result<Table, PredictError> {
        self.domain
            .run(
                DomainStage::Features,
                &self.feature_params,
                self.seed,
                &[envs, &self.library],
                &[],
                &NoProgress,
            )
            .map_err(|e| PredictError::Input(format!("computing the features: {e}")))
    }

    /// Every learned method's list for the environments of a sample table.
    pub fn predict(&self, envs: &Table) -> Result<Vec<PredictionRow>, PredictError> {
        let f = self.features(envs)?;
        self.predict_features(&f)
    }

    /// Every learned method's list from a features table (`env_id, [element_id], phi`).
    pub fn predict_features(&self, features: &Table) -> Result<Vec<PredictionRow>, PredictError> {
        self.list
            .predict(features)
            .map_err(|e| PredictError::Input(e.0))
    }

    /// The predictions with each element's library row: `env_id, method, surrogate,
    /// level, element_id, score`, then `name` and the library's domain columns (one
    /// named like a prediction column as `element_<name>`).
    pub fn output_table(&self, rows: &[PredictionRow]) -> Result<Table, PredictError> {
        let mut t =
            PredictionRow::to_table(rows).map_err(|e| PredictError::Artifact(e.to_string()))?;
        let ids: Vec<usize> = rows.iter().map(|r| r.element_id as usize).collect();
        for (name, col) in self.library.columns() {
            if name == "element_id" {
                continue;
            }
            // A library column named like a prediction column (seeds2d's `method`, how
            // the seed was made) is `element_<name>`.
            let name = if t.has(name) {
                format!("element_{name}")
            } else {
                name.clone()
            };
            t.push(name, take(col, &ids))
                .map_err(|e| PredictError::Artifact(e.to_string()))?;
        }
        Ok(t)
    }
}

/// Rows `ids` of a column, in that order.
fn take(col: &Column, ids: &[usize]) -> Column {
    match col {
        Column::U32(v) => Column::U32(ids.iter().map(|&i| v[i]).collect()),
        Column::I64(v) => Column::I64(ids.iter().map(|&i| v[i]).collect()),
        Column::F64(v) => Column::F64(ids.iter().map(|&i| v[i]).collect()),
        Column::Bool(v) => Column::Bool(ids.iter().map(|&i| v[i]).collect()),
        Column::Str(v) => Column::Str(ids.iter().map(|&i| v[i].clone()).collect()),
        Column::F64Fixed { width, values } => Column::F64Fixed {
            width: *width,
            values: ids
                .iter()
                .flat_map(|&i| values[i * width..(i + 1) * width].iter().copied())
                .collect(),
        },
        Column::F64List { offsets, values } => {
            Column::f64_list(ids.iter().map(|&i| &values[offsets[i]..offsets[i + 1]]))
        }
    }
}
