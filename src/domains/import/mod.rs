//! An imported dataset as a domain: costs and features read from user files.
//!
//! Two formats:
//! - `vw`: the Vowpal Wabbit text of the ConSeqOpt data (data/conseqopt_manipulator):
//!   one line per (environment, element), `LABEL IMPORTANCE SIZE ENV_ID|ns i:v ...`,
//!   environments separated by blank lines, one file per split; cost = 1 - LABEL.
//!   Every IMPORTANCE must be 1 (lp does not weight examples), and an ENV_ID appears in
//!   one block of its file (ids may repeat across the split files).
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
pub(crate) use parse::{runs_to_the_end, LineCursor, UNTERMINATED};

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

    fn version(&self, stage: &str) -> u32 {
        match stage {
            // 2: the source's element ids kept (`source_elements`, the library's names and
            //    `source_element`): they were renumbered 0..L-1 without a word.
            "sample" | "library" => 2,
            _ => 1,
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
        // Losses are differences of costs, and means sum them over environments: each
        // loss is at most its environment's span, so spans that sum to a finite number
        // keep every loss and every mean finite.
        let mut total = 0.0_f64;
        for (i, (_, file, id)) in ds.envs.iter().enumerate() {
            let row = &ds.costs[i * ds.l..(i + 1) * ds.l];
            let lo = row.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            total += hi - lo;
            if !total.is_finite() {
                let what = if (hi - lo).is_finite() {
                    "the costs' spans (largest minus smallest per environment) add up beyond \
                     what a double can hold by here"
                } else {
                    "further apart than a double can hold"
                };
                return Err(DomainError::Data(format!(
                    "{file}: environment {id}: its costs run from {} to {}, {what} (losses are \
                     differences of costs, and means sum them); rescale the costs",
                    crate::params::short_number(lo),
                    crate::params::short_number(hi)
                )));
            }
        }
        ds.to_table()
    }

    /// Feature rows, as the `long` format's features file has them: phi(x) one record per
    /// environment, phi(x, xi) one per (environment, element) with `element_id` (and
    /// `env_id`), the features either as a list `phi` or as one field per feature (every
    /// other field, in the file's column order). The sample table's own rows (`costs`,
    /// `phi`, `pair_features`, ...) are accepted too. The library gives L.
    fn env_table(
        &self,
        _p: &SampleParams,
        library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let l = library.n_rows();
        let source: Vec<i64> = if library.has("source_element") {
            library.i64("source_element")?.to_vec()
        } else {
            (0..l as i64).collect()
        };
        let sample_form = envs.iter().any(|r| r.fields.contains_key("pair_features"));
        let pair_rows = !sample_form && envs.iter().any(|r| r.fields.contains_key("element_id"));
        // Each record's features: `phi`, or the other fields in order.
        let features = |r: &crate::domains::EnvRecord,
                        skip: &[&str],
                        names: &mut Option<Vec<String>>|
         -> Result<Vec<f64>, DomainError> {
            if r.fields.contains_key("phi") {
                if let Some(k) = r
                    .fields
                    .keys()
                    .find(|k| !skip.contains(&k.as_str()) && *k != "phi")
                {
                    return Err(DomainError::Data(format!(
                        "{}: unknown field `{k}` (with a `phi` list, the other fields are env_id, split{})",
                        r.at,
                        if pair_rows { ", element_id" } else { "" }
                    )));
                }
                return Ok(r.opt_f64_list("phi")?.unwrap_or_default());
            }
            let cols: Vec<String> = r
                .fields
                .keys()
                .filter(|k| !skip.contains(&k.as_str()))
                .cloned()
                .collect();
            match names {
                None => *names = Some(cols.clone()),
                Some(first) if *first != cols => {
                    return Err(DomainError::Data(format!(
                        "{}: the feature fields are [{}], the first record's [{}]",
                        r.at,
                        cols.join(", "),
                        first.join(", ")
                    )))
                }
                _ => {}
            }
            cols.iter().map(|c| r.f64(c)).collect()
        };
        let mut names = None;
        let (mut ids, mut phi, mut width) = (Vec::new(), Vec::new(), None);
        let mut check_width = |r: &crate::domains::EnvRecord, w: usize| match width {
            None if w == 0 => Err(r.error("phi", "has no features")),
            None => {
                width = Some(w);
                Ok(())
            }
            Some(first) if first != w => {
                Err(r.error("phi", format!("has {w} features, the first record {first}")))
            }
            _ => Ok(()),
        };
        let mut pair = pair_rows;
        if sample_form {
            for r in envs {
                r.check_fields(&[
                    "costs",
                    "phi",
                    "pair_features",
                    "source_file",
                    "source_env",
                    "source_elements",
                ])?;
                pair = r.opt_bool("pair_features")?.unwrap_or(false);
                // A sample table of another dataset names other elements.
                // (Without `source_elements` a sample's elements are 0..L-1.)
                let elems: Vec<i64> = match r.opt_f64_list("source_elements")? {
                    Some(ids) => ids.iter().map(|&j| j as i64).collect(),
                    None => (0..l as i64).collect(),
                };
                if elems != source {
                    return Err(r.error(
                        "source_elements",
                        format!(
                            "names the elements {}; the library's are {}",
                            shown_ids(&elems),
                            shown_ids(&source)
                        ),
                    ));
                }
                let v = r
                    .opt_f64_list("phi")?
                    .ok_or_else(|| r.error("phi", "is required"))?;
                if pair && v.len() % l != 0 {
                    return Err(r.error(
                        "phi",
                        format!("has {} values, not L = {l} feature vectors", v.len()),
                    ));
                }
                check_width(r, v.len())?;
                ids.push(r.id());
                phi.extend(v);
            }
        } else if pair_rows {
            // Rows grouped by env_id, in order of first appearance; every element once.
            let mut order: Vec<u32> = Vec::new();
            let mut rows: std::collections::HashMap<u32, Vec<Option<Vec<f64>>>> =
                Default::default();
            // Where each environment's first row is, for the message about a missing one.
            let mut first: std::collections::HashMap<u32, &str> = Default::default();
            for r in envs {
                let env = r.env_id.ok_or_else(|| {
                    r.error(
                        "env_id",
                        "is required with element_id (one row per environment and element)",
                    )
                })?;
                let given = r
                    .opt_u32("element_id")?
                    .ok_or_else(|| r.error("element_id", "is required"))?;
                // Elements are named by the source's ids (the training data's `element_id`).
                let Some(j) = source.iter().position(|&s| s == i64::from(given)) else {
                    return Err(r.error(
                        "element_id",
                        format!(
                            "is {given}; the library's elements are {}",
                            shown_ids(&source)
                        ),
                    ));
                };
                let j = j as u32;
                let v = features(r, &["element_id"], &mut names)?;
                check_width(r, v.len())?;
                let slots = rows.entry(env).or_insert_with(|| {
                    order.push(env);
                    first.insert(env, r.at.as_str());
                    vec![None; l]
                });
                if slots[j as usize].replace(v).is_some() {
                    return Err(r.error("element_id", format!("env {env} has element {j} twice")));
                }
            }
            for env in order {
                let slots = rows.remove(&env).unwrap_or_default();
                if let Some(j) = slots.iter().position(Option::is_none) {
                    return Err(DomainError::Data(format!(
                        "{}: env {env} has no feature row for element {j} (phi(x, xi) needs all \
                         {l}; its first row is here)",
                        first.get(&env).copied().unwrap_or("the environments")
                    )));
                }
                ids.push(env);
                phi.extend(slots.into_iter().flatten().flatten());
            }
            width = width.map(|d| d * l);
        } else {
            for r in envs {
                let v = features(r, &[], &mut names)?;
                check_width(r, v.len())?;
                ids.push(r.id());
                phi.extend(v);
            }
        }
        let n = ids.len();
        Ok(Table::new()
            .with("env_id", Column::U32(ids.clone()))?
            .with("source_file", Column::Str(vec![String::new(); n]))?
            .with(
                "source_env",
                Column::I64(ids.iter().map(|&e| e as i64).collect()),
            )?
            // The costs of a new environment are unknown; the features read only L.
            .with(
                "costs",
                Column::F64Fixed {
                    width: l,
                    values: vec![f64::NAN; n * l],
                },
            )?
            .with(
                "phi",
                Column::F64Fixed {
                    width: width.unwrap_or(1),
                    values: phi,
                },
            )?
            .with("pair_features", Column::Bool(vec![pair; n]))?)
    }

    fn library(
        &self,
        _p: &Empty,
        _seed: u64,
        envs: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let (l, _) = envs.f64_fixed("costs")?;
        // The source's element ids (a long-format file's `element_id`s), else 0..L-1.
        let source: Vec<i64> = if envs.has("source_elements") && envs.n_rows() > 0 {
            envs.f64_row("source_elements", 0)?
                .iter()
                .map(|&j| j as i64)
                .collect()
        } else {
            (0..l as i64).collect()
        };
        Ok(Table::new()
            .with("element_id", Column::U32((0..l as u32).collect()))?
            .with(
                "name",
                Column::Str(source.iter().map(|j| format!("element_{j}")).collect()),
            )?
            .with("source_element", Column::I64(source))?)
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

/// Element ids for a message: `10, 20, 30, 40`, or the first 8 and how many more.
fn shown_ids(ids: &[i64]) -> String {
    let mut s: Vec<String> = ids.iter().take(8).map(i64::to_string).collect();
    if ids.len() > 8 {
        s.push(format!("... ({} in all)", ids.len()));
    }
    s.join(", ")
}
