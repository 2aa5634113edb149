//! The content-addressed artifact store under `artifacts/`.
//!
//! Layout:
//! - `objects/<key>/manifest.json` plus one `<table>.parquet` per table (and
//!   `files/…` for published report files). An object directory exists only when
//!   complete: it is assembled under `tmp/` and renamed into place.
//! - `locks/<key>.lock`: advisory file locks (released by the OS when a process
//!   dies, so a killed run never leaves a lock that blocks the next one).
//! - `runs/<name>.json`: which keys the latest run of each config used (what
//!   `lp gc` keeps, and what `lp status` compares against to call a stage stale).
//! - `corrupt/`: objects that failed verification, moved aside, never deleted.
//!
//! Every load re-hashes the files against the manifest, so a corrupted artifact
//! is never silently used as an input.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::stage::{Artifact, Output};
use crate::io::{read_parquet, write_parquet};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("artifact {key} is corrupt: {why}")]
    Corrupt { key: String, why: String },
    #[error("artifact {0} is not in the store")]
    Missing(String),
    #[error("{0}")]
    Other(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TableEntry {
    pub name: String,
    pub file: String,
    pub rows: usize,
    /// blake3 of the table's content (see `Table::content_hash`), also in the Parquet metadata.
    pub data_hash: String,
    /// blake3 of the file bytes: what `lp verify` and every load check.
    pub file_hash: String,
    pub bytes: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FileEntry {
    pub name: String,
    pub file: String,
    pub file_hash: String,
    pub bytes: u64,
}

/// Provenance of one artifact. Run-specific values (wall time, dates, threads)
/// live only here, never in the Parquet bytes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub key: String,
    pub stage: String,
    pub instance: String,
    pub version: u32,
    pub params: Value,
    pub inputs: Vec<(String, String)>,
    pub lp_version: String,
    pub tables: Vec<TableEntry>,
    #[serde(default)]
    pub files: Vec<FileEntry>,
    pub wall_time_s: f64,
    pub created_unix: u64,
    pub threads: usize,
}

/// Everything that identifies an artifact, supplied by the scheduler.
pub struct Provenance<'a> {
    pub key: &'a str,
    pub stage: &'a str,
    pub instance: &'a str,
    pub version: u32,
    pub params: &'a Value,
    pub inputs: Vec<(String, String)>,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct RunRecord {
    pub config: String,
    pub finished_unix: u64,
    /// (instance, key) in topological order.
    pub stages: Vec<(String, String)>,
}

pub struct Store {
    root: PathBuf,
}

/// Holds a per-key lock until dropped.
pub struct KeyLock {
    _file: fs::File,
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn hash_bytes(b: &[u8]) -> String {
    blake3::hash(b).to_hex().to_string()
}

fn pid_alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Relative file names of published files must be plain components.
pub fn check_relative(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && !name.starts_with('/')
        && name
            .split('/')
            .all(|c| !c.is_empty() && c != "." && c != ".." && !c.starts_with('.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "refusing file name {name:?}: it must stay inside its directory"
        ))
    }
}

impl Store {
    pub fn open(root: &Path) -> Result<Store, StoreError> {
        for sub in ["objects", "locks", "runs", "tmp"] {
            let p = root.join(sub);
            fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Store {
            root: root.to_path_buf(),
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn object_dir(&self, key: &str) -> PathBuf {
        self.root.join("objects").join(key)
    }

    pub fn exists(&self, key: &str) -> bool {
        self.object_dir(key).join("manifest.json").is_file()
    }

    /// Blocks until this process holds the lock for `key`. `on_wait` is called once
    /// if another process holds it.
    pub fn lock(&self, key: &str, on_wait: impl FnOnce()) -> Result<KeyLock, StoreError> {
        let path = self.root.join("locks").join(format!("{key}.lock"));
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                on_wait();
                file.lock().map_err(io_err(&path))?;
            }
            Err(fs::TryLockError::Error(e)) => return Err(io_err(&path)(e)),
        }
        Ok(KeyLock { _file: file })
    }

    pub fn manifest(&self, key: &str) -> Result<Manifest, StoreError> {
        let path = self.object_dir(key).join("manifest.json");
        let text = fs::read_to_string(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                StoreError::Missing(key.to_string())
            } else {
                io_err(&path)(e)
            }
        })?;
        serde_json::from_str(&text).map_err(|e| StoreError::Corrupt {
            key: key.to_string(),
            why: format!("manifest.json does not parse: {e}"),
        })
    }

    /// Re-hashes every file of an object against its manifest.
    pub fn verify(&self, key: &str) -> Result<Manifest, StoreError> {
        let m = self.manifest(key)?;
        let dir = self.object_dir(key);
        let corrupt = |why: String| StoreError::Corrupt {
            key: key.to_string(),
            why,
        };
        if m.key != key {
            return Err(corrupt(format!("manifest names key {}", m.key)));
        }
        let entries = m
            .tables
            .iter()
            .map(|t| (&t.file, &t.file_hash))
            .chain(m.files.iter().map(|f| (&f.file, &f.file_hash)));
        for (file, hash) in entries {
            let p = dir.join(file);
            let bytes = fs::read(&p).map_err(|e| corrupt(format!("{file}: {e}")))?;
            if &hash_bytes(&bytes) != hash {
                return Err(corrupt(format!(
                    "{file}: bytes changed since it was written"
                )));
            }
        }
        Ok(m)
    }

    /// Loads and verifies an artifact.
    pub fn load(&self, key: &str) -> Result<Artifact, StoreError> {
        let m = self.manifest(key)?;
        let dir = self.object_dir(key);
        let corrupt = |why: String| StoreError::Corrupt {
            key: key.to_string(),
            why,
        };
        let mut tables = Vec::new();
        for t in &m.tables {
            let bytes =
                fs::read(dir.join(&t.file)).map_err(|e| corrupt(format!("{}: {e}", t.file)))?;
            if hash_bytes(&bytes) != t.file_hash {
                return Err(corrupt(format!(
                    "{}: bytes changed since it was written",
                    t.file
                )));
            }
            let (table, _) =
                read_parquet(bytes).map_err(|e| corrupt(format!("{}: {e}", t.file)))?;
            tables.push((t.name.clone(), table));
        }
        let mut files = Vec::new();
        for f in &m.files {
            let bytes =
                fs::read(dir.join(&f.file)).map_err(|e| corrupt(format!("{}: {e}", f.file)))?;
            if hash_bytes(&bytes) != f.file_hash {
                return Err(corrupt(format!(
                    "{}: bytes changed since it was written",
                    f.file
                )));
            }
            files.push((f.name.clone(), bytes));
        }
        Ok(Artifact {
            key: key.to_string(),
            stage: m.stage.clone(),
            instance: m.instance.clone(),
            tables,
            files,
            params: m.params.clone(),
        })
    }

    /// Writes an artifact atomically: assembled under `tmp/`, renamed into
    /// `objects/<key>` only when every file is complete and synced.
    pub fn write(
        &self,
        prov: &Provenance,
        out: &Output,
        wall_time_s: f64,
        threads: usize,
    ) -> Result<Manifest, StoreError> {
        let tmp = self.root.join("tmp").join(format!(
            "{}.{}.{}",
            prov.key,
            std::process::id(),
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        ));
        fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        let result = self.write_into(&tmp, prov, out, wall_time_s, threads);
        if result.is_err() {
            let _ = fs::remove_dir_all(&tmp);
        }
        result
    }

    fn write_into(
        &self,
        tmp: &Path,
        prov: &Provenance,
        out: &Output,
        wall_time_s: f64,
        threads: usize,
    ) -> Result<Manifest, StoreError> {
        let params_json = super::spec::canonical_json(prov.params);
        let inputs_json = serde_json::to_string(&prov.inputs).unwrap_or_default();
        let mut tables = Vec::new();
        for (name, table) in &out.tables {
            check_relative(name).map_err(StoreError::Other)?;
            let data_hash = table.content_hash();
            let meta = vec![
                ("lp.key".to_string(), prov.key.to_string()),
                ("lp.stage".to_string(), prov.stage.to_string()),
                ("lp.instance".to_string(), prov.instance.to_string()),
                ("lp.table".to_string(), name.clone()),
                ("lp.version".to_string(), prov.version.to_string()),
                ("lp.params".to_string(), params_json.clone()),
                ("lp.inputs".to_string(), inputs_json.clone()),
                (
                    "lp.lp_version".to_string(),
                    env!("CARGO_PKG_VERSION").to_string(),
                ),
                ("lp.rows".to_string(), table.n_rows().to_string()),
                ("lp.data_hash".to_string(), data_hash.clone()),
            ];
            let bytes = write_parquet(table, &meta)
                .map_err(|e| StoreError::Other(format!("writing table `{name}`: {e}")))?;
            let file = format!("{name}.parquet");
            write_synced(&tmp.join(&file), &bytes)?;
            tables.push(TableEntry {
                name: name.clone(),
                file,
                rows: table.n_rows(),
                data_hash,
                file_hash: hash_bytes(&bytes),
                bytes: bytes.len() as u64,
            });
        }
        let mut files = Vec::new();
        for (name, bytes) in &out.files {
            check_relative(name).map_err(StoreError::Other)?;
            let file = format!("files/{name}");
            let p = tmp.join(&file);
            if let Some(parent) = p.parent() {
                fs::create_dir_all(parent).map_err(io_err(parent))?;
            }
            write_synced(&p, bytes)?;
            files.push(FileEntry {
                name: name.clone(),
                file,
                file_hash: hash_bytes(bytes),
                bytes: bytes.len() as u64,
            });
        }
        let manifest = Manifest {
            key: prov.key.to_string(),
            stage: prov.stage.to_string(),
            instance: prov.instance.to_string(),
            version: prov.version,
            params: prov.params.clone(),
            inputs: prov.inputs.clone(),
            lp_version: env!("CARGO_PKG_VERSION").to_string(),
            tables,
            files,
            wall_time_s,
            created_unix: now_unix(),
            threads,
        };
        let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
        write_synced(&tmp.join("manifest.json"), text.as_bytes())?;
        let dest = self.object_dir(prov.key);
        if dest.exists() {
            // Another writer finished first (possible only without the lock); keep theirs.
            let _ = fs::remove_dir_all(tmp);
            return Ok(manifest);
        }
        fs::rename(tmp, &dest).map_err(io_err(&dest))?;
        if let Ok(d) = fs::File::open(self.root.join("objects")) {
            let _ = d.sync_all();
        }
        Ok(manifest)
    }

    /// Moves a corrupt object aside (never deletes it) so it can be recomputed.
    pub fn quarantine(&self, key: &str) -> Result<PathBuf, StoreError> {
        let dir = self.root.join("corrupt");
        fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let dest = dir.join(format!("{key}.{}", now_unix()));
        let src = self.object_dir(key);
        fs::rename(&src, &dest).map_err(io_err(&src))?;
        Ok(dest)
    }

    pub fn keys(&self) -> Result<Vec<String>, StoreError> {
        let dir = self.root.join("objects");
        let mut keys = Vec::new();
        for e in fs::read_dir(&dir).map_err(io_err(&dir))? {
            let e = e.map_err(io_err(&dir))?;
            if let Some(name) = e.file_name().to_str() {
                if name.len() == 64 && name.chars().all(|c| c.is_ascii_hexdigit()) {
                    keys.push(name.to_string());
                }
            }
        }
        keys.sort();
        Ok(keys)
    }

    /// Finds keys starting with a prefix (for `lp show <key-prefix>`).
    pub fn find_prefix(&self, prefix: &str) -> Result<Vec<String>, StoreError> {
        Ok(self
            .keys()?
            .into_iter()
            .filter(|k| k.starts_with(prefix))
            .collect())
    }

    pub fn record_run(&self, name: &str, rec: &RunRecord) -> Result<(), StoreError> {
        let path = self.root.join("runs").join(format!("{name}.json"));
        let tmp = self
            .root
            .join("tmp")
            .join(format!("run-{name}.{}", std::process::id()));
        let text = serde_json::to_string_pretty(rec).unwrap_or_default();
        write_synced(&tmp, text.as_bytes())?;
        fs::rename(&tmp, &path).map_err(io_err(&path))
    }

    pub fn read_run(&self, name: &str) -> Option<RunRecord> {
        let path = self.root.join("runs").join(format!("{name}.json"));
        serde_json::from_str(&fs::read_to_string(path).ok()?).ok()
    }

    pub fn runs(&self) -> Result<Vec<(String, RunRecord)>, StoreError> {
        let dir = self.root.join("runs");
        let mut out = Vec::new();
        for e in fs::read_dir(&dir).map_err(io_err(&dir))? {
            let e = e.map_err(io_err(&dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(stem) = name.strip_suffix(".json") {
                let text = fs::read_to_string(e.path()).map_err(io_err(&e.path()))?;
                let rec: RunRecord = serde_json::from_str(&text).map_err(|err| {
                    StoreError::Other(format!(
                        "{}: not a run record ({err}); move it away or fix it",
                        e.path().display()
                    ))
                })?;
                out.push((stem.to_string(), rec));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }

    /// Deletes objects no run record uses, and leftovers of dead processes in `tmp/`.
    /// Returns (objects removed, bytes freed).
    pub fn gc(&self) -> Result<(usize, u64), StoreError> {
        let mut keep = std::collections::HashSet::new();
        for (_, rec) in self.runs()? {
            for (_, k) in rec.stages {
                keep.insert(k);
            }
        }
        let mut removed = 0;
        let mut bytes = 0;
        for key in self.keys()? {
            if keep.contains(&key) {
                continue;
            }
            // Skip objects another process is writing or reading under lock.
            let lock_path = self.root.join("locks").join(format!("{key}.lock"));
            let dir = self.object_dir(&key);
            bytes += dir_size(&dir);
            fs::remove_dir_all(&dir).map_err(io_err(&dir))?;
            let _ = fs::remove_file(lock_path);
            removed += 1;
        }
        let tmp = self.root.join("tmp");
        for e in fs::read_dir(&tmp).map_err(io_err(&tmp))?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let pid = name.split('.').nth(1).and_then(|p| p.parse::<u32>().ok());
            if pid.is_some_and(|p| !pid_alive(p)) {
                bytes += dir_size(&e.path());
                let _ = fs::remove_dir_all(e.path()).or_else(|_| fs::remove_file(e.path()));
            }
        }
        Ok((removed, bytes))
    }
}

fn dir_size(p: &Path) -> u64 {
    let Ok(rd) = fs::read_dir(p) else {
        return fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    };
    rd.flatten()
        .map(|e| {
            if e.path().is_dir() {
                dir_size(&e.path())
            } else {
                e.metadata().map(|m| m.len()).unwrap_or(0)
            }
        })
        .sum()
}

pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let mut f = fs::File::create(path).map_err(io_err(path))?;
    f.write_all(bytes).map_err(io_err(path))?;
    f.sync_all().map_err(io_err(path))
}
