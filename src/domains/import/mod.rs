//! An imported dataset as a domain: costs and features read from user files.
//!
//! Two formats:
//! - `vw`: the Vowpal Wabbit text of the ConSeqOpt data (data/conseqopt_manipulator):
//!   one line per (environment, element), `LABEL IMPORTANCE SIZE ENV_ID|ns i:v ...`,
//!   environments separated by blank lines, one file per split; cost = 1 - LABEL.
//!   Feature indices run from 1 to [`MAX_FEATURE_DIM`]; UTF-8, with or without a
//!   byte-order mark.
//! - `long`: a costs file with columns `env_id, element_id, cost, split` and a
//!   features file with `env_id, [element_id], phi` (Parquet, `phi` a list or
//!   fixed-size list of floats) or `env_id, [element_id], <feature columns...>` (CSV
//!   or Parquet). Other columns of the costs file are ignored; every other column
//!   of the features file is a feature (an unnamed one is refused: it is usually
//!   a pandas index written by `to_csv` without `index=False`).
//!   - Parquet: as polars, pandas and pyarrow write it by default: any codec
//!     (snappy, zstd, lz4, gzip), integers of any width, `f32` or `f64`, plain,
//!     large or dictionary-encoded strings, lists or large lists of any numeric
//!     type, pandas' `__index_level_N__` index columns ignored
//!     (`crate::io::read_parquet_import`). Errors name `file: row N`.
//!   - CSV: a header row, RFC 4180 quoting (a quoted field may hold commas and
//!     quotes), LF or CRLF line ends, an optional UTF-8 byte-order mark, spaces
//!     around fields ignored, blank lines skipped. Errors name `file:LINE`, the
//!     physical line in the file.
//!   - Ids (`env_id`, `element_id`) are integers from 0 to 2^32 - 1, checked
//!     exactly (`7`, `7.0` and `7e0` are 7; nothing is rounded). Costs are any
//!     finite numbers (negative ones too: losses are relative). Duplicate column
//!     names are refused.
//!
//! Limits, so that no file, however small or malformed, makes lp allocate
//! without bound: a feature vector has at most [`MAX_FEATURE_DIM`] (1,000,000)
//! dimensions, and a dataset at most [`MAX_VALUES`] (100,000,000) feature values
//! (n x d, or n x L x d for phi(x, xi); 800 MB as f64). Every parser is linear
//! in its input apart from sorting ids.
//!
//! The whole dataset travels in the sample table (`costs` and `phi` as
//! fixed-width lists), so the `costs` and `features` stages only reshape it. The
//! pipeline reads the files and hashes their contents into the key; parsing here
//! is pure, and every error names the file, the line (or row) and what is wrong,
//! showing the offending value as it was written.

#[cfg(test)]
mod fuzz;
mod parse;

use serde::{Deserialize, Serialize};

use crate::domains::{DataFile, Domain, DomainError, ParamError, Params, Progress};
use crate::table::{Column, Table};

pub use parse::{parse_long, parse_vw, utf8, Dataset, MAX_FEATURE_DIM, MAX_VALUES};

pub struct Import;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    #[default]
    Vw,
    Long,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    pub format: Format,
    /// vw: one file per split.
    pub train: Option<String>,
    pub validation: Option<String>,
    pub test: Option<String>,
    /// vw: the namespace holding phi(x, xi) (default: the first one on each line).
    pub namespace: Option<String>,
    /// long: the costs file (CSV or Parquet).
    pub costs: Option<String>,
    /// long: the features file (CSV or Parquet).
    pub features: Option<String>,
}

impl Params for SampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        match self.format {
            Format::Vw => {
                for (k, v) in [
                    ("train", &self.train),
                    ("validation", &self.validation),
                    ("test", &self.test),
                ] {
                    if v.is_none() {
                        return Err(ParamError::new(k, "is required with sample.format: vw"));
                    }
                }
                if self.costs.is_some() || self.features.is_some() {
                    return Err(ParamError::new(
                        "format",
                        "sample.costs and sample.features go with sample.format: long",
                    ));
                }
            }
            Format::Long => {
                if self.costs.is_none() || self.features.is_none() {
                    let k = if self.costs.is_none() {
                        "costs"
                    } else {
                        "features"
                    };
                    return Err(ParamError::new(k, "is required with sample.format: long"));
                }
                if self.train.is_some() || self.validation.is_some() || self.test.is_some() {
                    return Err(ParamError::new(
                        "format",
                        "sample.train/validation/test go with sample.format: vw",
                    ));
                }
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Empty {}

impl Params for Empty {}

impl Domain for Import {
    type SampleParams = SampleParams;
    type LibraryParams = Empty;
    type CostParams = Empty;
    type FeatureParams = Empty;

    fn name(&self) -> &'static str {
        "import"
    }

    fn data_files(&self, p: &SampleParams) -> Vec<String> {
        match p.format {
            Format::Vw => [&p.train, &p.validation, &p.test]
                .into_iter()
                .flatten()
                .cloned()
                .collect(),
            Format::Long => [&p.costs, &p.features]
                .into_iter()
                .flatten()
                .cloned()
                .collect(),
        }
    }

    fn sample(&self, _p: &SampleParams, _seed: u64) -> Result<Table, DomainError> {
        Err(DomainError::Param(ParamError::whole(
            "the import domain needs data files",
        )))
    }

    fn sample_files(
        &self,
        p: &SampleParams,
        _seed: u64,
        files: &[DataFile],
    ) -> Result<Table, DomainError> {
        let ds = match p.format {
            Format::Vw => {
                let mut parts = Vec::new();
                for (split, f) in ["train", "validation", "test"].iter().zip(files) {
                    let text = utf8(&f.name, &f.bytes)?;
                    parts.push(parse_vw(&f.name, text, split, p.namespace.as_deref())?);
                }
                Dataset::concat(parts)?
            }
            Format::Long => parse_long(&files[0], &files[1])?,
        };
        ds.to_table()
    }

    fn library(
        &self,
        _p: &Empty,
        _seed: u64,
        envs: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let (l, _) = envs.f64_fixed("costs")?;
        Ok(Table::new()
            .with("element_id", Column::U32((0..l as u32).collect()))?
            .with(
                "name",
                Column::Str((0..l).map(|j| format!("element_{j}")).collect()),
            )?)
    }

    fn costs(
        &self,
        _p: &Empty,
        _seed: u64,
        envs: &Table,
        _library: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let ids = envs.u32("env_id")?;
        let (l, c) = envs.f64_fixed("costs")?;
        let env: Vec<u32> = ids
            .iter()
            .flat_map(|&e| std::iter::repeat_n(e, l))
            .collect();
        let el: Vec<u32> = ids.iter().flat_map(|_| 0..l as u32).collect();
        Ok(Table::new()
            .with("env_id", Column::U32(env))?
            .with("element_id", Column::U32(el))?
            .with("cost", Column::F64(c.to_vec()))?)
    }

    fn features(
        &self,
        _p: &Empty,
        envs: &Table,
        _library: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let ids = envs.u32("env_id")?;
        let (l, _) = envs.f64_fixed("costs")?;
        let (w, phi) = envs.f64_fixed("phi")?;
        let pair = envs
            .bool("pair_features")?
            .first()
            .copied()
            .unwrap_or(false);
        let mut t = Table::new();
        if pair {
            let d = w / l;
            t.push(
                "env_id",
                Column::U32(
                    ids.iter()
                        .flat_map(|&e| std::iter::repeat_n(e, l))
                        .collect(),
                ),
            )?;
            t.push(
                "element_id",
                Column::U32(ids.iter().flat_map(|_| 0..l as u32).collect()),
            )?;
            t.push(
                "phi",
                Column::F64Fixed {
                    width: d,
                    values: phi.to_vec(),
                },
            )?;
        } else {
            t.push("env_id", Column::U32(ids.to_vec()))?;
            t.push(
                "phi",
                Column::F64Fixed {
                    width: w,
                    values: phi.to_vec(),
                },
            )?;
        }
        Ok(t)
    }
}
