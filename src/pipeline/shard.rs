//! Shards: a stage computed in parts over the rows of one input, by any executor.
//!
//! The contract (DESIGN.md, "Executors and shards"): a stage that can be split says
//! over which input's main table (`StageImpl::shard_input`: costs and features split
//! over the environments of `sample`); shard `i` of `n` gets the contiguous rows
//! [`ranges`]`(rows, n)[i]` and is computed by the same `StageImpl::run` on that slice
//! of the input; its output is a shard artifact under [`shard_key`], an ordinary
//! object of the store (so the same locks, repairs and verification apply). The merge
//! is a pure function of the shard artifacts in shard order ([`merge`]: each table
//! concatenated), so a stage computed whole, in shards on one machine, or in shards on
//! a cluster writes the same bytes.
//!
//! What a shard task needs to rebuild its part is a [`ShardJob`] file in
//! `artifacts/shards/<stage key>/job.json`: the config, its overrides and the project
//! root (the task resolves the DAG again and checks it finds the same key), the stage
//! instance, and the shard count. Where the work runs is not part of what is computed:
//! no executor setting enters a key.

use std::fs;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::stage::{Artifact, Output};
use super::store::{write_synced, Store, StoreError};
use crate::table::Table;

/// The most shards a stage can be split into (`--shards`, `LP_SHARDS`, `executor.yaml`, a
/// job file): far more than the cores of any cluster a stage is spread over, and few
/// enough that the lists of shards an executor and `lp status` walk stay small.
pub const MAX_SHARDS: usize = 10_000;

/// The row ranges of `n` shards of `rows` rows: contiguous, in order, sizes differing by
/// at most one. Empty shards (when `n > rows`) are empty ranges.
pub fn ranges(rows: usize, n: usize) -> Vec<Range<usize>> {
    let n = n.max(1);
    (0..n).map(|i| i * rows / n..(i + 1) * rows / n).collect()
}

#[derive(Serialize)]
struct ShardKey<'a> {
    shard_of: &'a str,
    shard: usize,
    of: usize,
}

/// The key of shard `i` of `n` of the stage artifact `stage_key`.
pub fn shard_key(stage_key: &str, i: usize, n: usize) -> String {
    let v = serde_json::to_value(ShardKey {
        shard_of: stage_key,
        shard: i,
        of: n,
    })
    .expect("plain values serialise");
    blake3::hash(super::spec::canonical_json(&v).as_bytes())
        .to_hex()
        .to_string()
}

/// Everything a shard task needs (see the module docs); also where an executor keeps
/// what it submitted, so that a run started again after its process died can find the
/// work still in flight.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ShardJob {
    pub stage_key: String,
    pub instance: String,
    pub shards: usize,
    /// The config file (absolute) and its `--set` overrides, as the run was given them.
    pub config: PathBuf,
    pub sets: Vec<String>,
    /// The project root holding `artifacts/`.
    pub root: PathBuf,
    /// The executor's handles of what it submitted (Slurm job ids), newest last.
    #[serde(default)]
    pub submitted: Vec<String>,
}

impl Store {
    /// `artifacts/shards/<stage key>/`: the job file and the executor's logs.
    pub fn shard_dir(&self, stage_key: &str) -> PathBuf {
        self.root().join("shards").join(stage_key)
    }

    pub fn write_shard_job(&self, job: &ShardJob) -> Result<PathBuf, StoreError> {
        let dir = self.shard_dir(&job.stage_key);
        fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            path: dir.clone(),
            source,
        })?;
        let path = dir.join("job.json");
        let tmp = dir.join(format!(".job.json.{}", std::process::id()));
        let text = serde_json::to_string_pretty(job).unwrap_or_default();
        write_synced(&tmp, text.as_bytes())?;
        fs::rename(&tmp, &path).map_err(|source| StoreError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }

    pub fn read_shard_job(&self, stage_key: &str) -> Option<ShardJob> {
        read_job(&self.shard_dir(stage_key).join("job.json")).ok()
    }

    /// How many of a sharded stage's shards are in the store, when it was sharded.
    pub fn shards_done(&self, stage_key: &str) -> Option<(usize, usize)> {
        let job = self.read_shard_job(stage_key)?;
        let done = (0..job.shards)
            .filter(|&i| self.exists(&shard_key(stage_key, i, job.shards)))
            .count();
        Some((done, job.shards))
    }
}

/// Reads a job file.
pub fn read_job(path: &Path) -> Result<ShardJob, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let job: ShardJob = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not a shard job file ({e})", path.display()))?;
    if !(1..=MAX_SHARDS).contains(&job.shards) {
        return Err(format!(
            "{}: not a shard job file (`shards` is {}, expected 1 to {MAX_SHARDS})",
            path.display(),
            job.shards
        ));
    }
    Ok(job)
}

/// The input a shard receives: the shard input's main table cut to `range`.
pub fn slice_input(artifact: &Artifact, range: Range<usize>) -> Artifact {
    let mut a = artifact.clone();
    for (name, t) in a.tables.iter_mut() {
        if name == "data" {
            *t = t.slice_rows(range.clone());
        }
    }
    a
}

/// The stage's output from its shards' outputs, in shard order.
pub fn merge(parts: &[Artifact]) -> Result<Output, String> {
    let Some(first) = parts.first() else {
        return Err("no shards to merge".into());
    };
    let mut tables = Vec::new();
    for (name, _) in &first.tables {
        let pieces: Vec<Table> = parts
            .iter()
            .map(|p| {
                p.table(name)
                    .cloned()
                    .ok_or_else(|| format!("shard {} has no table `{name}`", p.instance))
            })
            .collect::<Result<_, _>>()?;
        tables.push((
            name.clone(),
            Table::concat(&pieces).map_err(|e| format!("merging table `{name}`: {e}"))?,
        ));
    }
    if parts.iter().any(|p| !p.files.is_empty()) {
        return Err("a stage that publishes files cannot be sharded".into());
    }
    Ok(Output {
        tables,
        files: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_file_with_too_many_shards_is_refused() {
        let dir = std::env::temp_dir().join(format!("lp-shard-job-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("job.json");
        let job = |shards: usize| ShardJob {
            stage_key: "k".repeat(64),
            instance: "costs".into(),
            shards,
            config: "/c.yaml".into(),
            sets: Vec::new(),
            root: "/".into(),
            submitted: Vec::new(),
        };
        for (n, ok) in [
            (1, true),
            (MAX_SHARDS, true),
            (0, false),
            (MAX_SHARDS + 1, false),
        ] {
            fs::write(&path, serde_json::to_string(&job(n)).unwrap()).unwrap();
            let got = read_job(&path);
            assert_eq!(got.is_ok(), ok, "{n}: {got:?}");
            if !ok {
                let e = got.unwrap_err();
                assert!(
                    e.contains(&format!("`shards` is {n}, expected 1 to 10000")),
                    "{e}"
                );
            }
        }
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn ranges_cover_the_rows_in_order() {
        for rows in [0, 1, 7, 100, 964] {
            for n in [1, 2, 3, 4, 8, 1000] {
                let r = ranges(rows, n);
                assert_eq!(r.len(), n);
                assert_eq!(r[0].start, 0);
                assert_eq!(r[n - 1].end, rows);
                for w in r.windows(2) {
                    assert_eq!(w[0].end, w[1].start);
                }
                let (lo, hi) = r.iter().fold((usize::MAX, 0), |(lo, hi), x| {
                    (lo.min(x.len()), hi.max(x.len()))
                });
                assert!(hi - lo <= 1, "{rows} rows in {n}: {r:?}");
            }
        }
    }

    #[test]
    fn shard_keys_differ_by_shard_and_count() {
        let k = "a".repeat(64);
        let keys: std::collections::HashSet<String> = (0..4)
            .map(|i| shard_key(&k, i, 4))
            .chain((0..3).map(|i| shard_key(&k, i, 3)))
            .collect();
        assert_eq!(keys.len(), 7);
        assert_eq!(shard_key(&k, 1, 4), shard_key(&k, 1, 4));
    }
}
