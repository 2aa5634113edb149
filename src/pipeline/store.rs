//! The content-addressed artifact store under `artifacts/`.
//!
//! Layout:
//! - `objects/<key>/manifest.json` plus one `<table>.parquet` per table (and
//!   `files/…` for published report files). An object directory exists only when
//!   complete: it is assembled under `tmp/` and renamed into place.
//! - `locks/<key>.lock`: advisory file locks (released by the OS when a process
//!   dies, so a killed run never leaves a lock that blocks the next one).
//!   `locks/gc.lock` orders run registration against `lp gc`.
//! - `runs/<name>/<run id>.json`: which keys a finished run used, one record per
//!   (config name, resolved params), so two configs that share a name, or one
//!   config run with different `--set` values, keep separate records (what
//!   `lp gc` keeps, and what `lp status` compares against to call a stage stale).
//! - `runs/active/<run id>.<pid>.json`: the keys of a run in progress, locked by
//!   its process for as long as it lives; `lp gc` keeps them too, and removes a
//!   record whose process is gone.
//! - `corrupt/`: objects that failed verification, moved aside, never deleted.
//!
//! Every load re-hashes the files against the manifest, and a run re-hashes
//! every cached artifact it names before trusting it, so a corrupted artifact is
//! never silently used. An object directory without its manifest (or a file in
//! its place) is incomplete: it is quarantined like a corrupt one, and a fresh
//! write replaces it.
//!
//! Why `lp gc` cannot delete what a run uses: a run writes its active record
//! (every key of its DAG) under a shared lock of `locks/gc.lock` *before* it
//! looks at the store; gc holds that lock exclusively while it reads the records
//! and deletes, and takes each key's own lock before deleting it (skipping keys
//! another process holds). So a run either registered before gc read the records
//! (its keys are kept) or registers after gc finished (it sees the store as gc
//! left it, and computes what is missing).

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
    /// The stage's provenance notes (see `StageImpl::notes`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<(String, String)>,
    /// blake3 of this manifest's own JSON with the digest left out (`digest_of`),
    /// checked by [`Store::manifest`] on the JSON as read (so fields a later lp adds are
    /// covered too): a manifest changed by hand (a table or file entry removed, a param
    /// edited) no longer matches, and its object counts as corrupt. Manifests written
    /// before lp had it have none, and are not checked for it.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub digest: String,
}

/// The digest of a manifest's JSON with its `digest` key left out: compact, in the order
/// written (serde_json's `preserve_order`), numbers as written (`float_roundtrip`), so a
/// manifest read back and hashed gives what its writer hashed.
fn digest_of(mut value: Value) -> String {
    if let Some(m) = value.as_object_mut() {
        m.shift_remove("digest");
    }
    hash_bytes(serde_json::to_string(&value).unwrap_or_default().as_bytes())
}

impl Manifest {
    /// The manifest's own checks (its digest is checked when it is read): it names `key`
    /// and lists a table (every stage writes one).
    pub fn check(&self, key: &str) -> Result<(), String> {
        if self.key != key {
            return Err(format!("manifest names key {}", self.key));
        }
        if self.tables.is_empty() {
            return Err("manifest.json lists no table".into());
        }
        Ok(())
    }

    /// Every file the object holds, tables first: `(file, file_hash, bytes)`.
    fn entries(&self) -> impl Iterator<Item = (&str, &str, u64)> {
        let tables = self.tables.iter().map(|t| (&t.file, &t.file_hash, t.bytes));
        let files = self.files.iter().map(|f| (&f.file, &f.file_hash, f.bytes));
        tables
            .chain(files)
            .map(|(f, h, b)| (f.as_str(), h.as_str(), b))
    }
}

/// A file of an object, read and checked against its hash (the message names the file).
fn read_checked(dir: &Path, file: &str, hash: &str) -> Result<Vec<u8>, String> {
    let bytes = fs::read(dir.join(file)).map_err(|e| format!("{file}: {e}"))?;
    if hash_bytes(&bytes) != hash {
        return Err(format!("{file}: bytes changed since it was written"));
    }
    Ok(bytes)
}

/// Everything that identifies an artifact, supplied by the scheduler.
pub struct Provenance<'a> {
    pub key: &'a str,
    pub stage: &'a str,
    pub instance: &'a str,
    pub version: u32,
    pub params: &'a Value,
    pub inputs: Vec<(String, String)>,
    pub notes: Vec<(String, String)>,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct RunRecord {
    /// The config's name (records before run ids carried it in the file name).
    #[serde(default)]
    pub name: String,
    /// See [`super::key::RunKey`].
    #[serde(default)]
    pub run_id: String,
    pub config: String,
    /// The run's `--set` overrides, as given (`train.lambdas=[1]`), so that messages can
    /// name the command that computes its artifacts again; None in records written before
    /// they were kept (December 2026), whose overrides are unknown.
    #[serde(default)]
    pub set: Option<Vec<String>>,
    pub finished_unix: u64,
    /// The same instant in milliseconds: orders runs finished within a second.
    #[serde(default)]
    pub finished_unix_ms: u64,
    /// (instance, key) in topological order.
    pub stages: Vec<(String, String)>,
}

/// Whether an object is there, complete, or a leftover to repair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ObjectState {
    Complete,
    /// Something is at the object's path but it is not a complete object.
    Incomplete(String),
    Absent,
}

/// How many times a live run's record that does not parse (caught while its run rewrites
/// it) is read again, 2 ms apart, before `lp status` leaves that run out.
const RECORD_READS: usize = 20;

/// A run in progress: its record is in `runs/active/` for as long as this lives.
pub struct ActiveRun {
    path: PathBuf,
    file: fs::File,
    record: RunRecord,
}

impl ActiveRun {
    /// Adds keys the run is producing beyond its DAG's (a sharded stage's shards),
    /// so that `lp gc` keeps them too. Rewritten under the shared gc lock, like the
    /// registration.
    pub fn add_keys(
        &mut self,
        store: &Store,
        instance: &str,
        keys: &[String],
    ) -> Result<(), StoreError> {
        let (gc, gc_path) = store.lock_file("gc")?;
        gc.lock_shared().map_err(io_err(&gc_path))?;
        for k in keys {
            self.record.stages.push((instance.to_string(), k.clone()));
        }
        let text = serde_json::to_string_pretty(&self.record).unwrap_or_default();
        self.file.set_len(0).map_err(io_err(&self.path))?;
        use std::io::Seek;
        self.file
            .seek(std::io::SeekFrom::Start(0))
            .map_err(io_err(&self.path))?;
        self.file
            .write_all(text.as_bytes())
            .map_err(io_err(&self.path))?;
        self.file.sync_all().map_err(io_err(&self.path))?;
        drop(gc);
        Ok(())
    }
}

impl Drop for ActiveRun {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// Which run records `lp gc` keeps before it deletes unused objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeepRuns {
    /// Every record: artifacts of any recorded run stay.
    All,
    /// Only the newest record of each config name (older records are removed).
    Latest,
}

/// What `lp gc` did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GcReport {
    pub removed: usize,
    pub bytes: u64,
    /// Unused objects left alone because another process held their lock.
    pub busy: usize,
    /// Run records dropped (`KeepRuns::Latest`) or found stale (dead processes).
    pub records_dropped: usize,
}

pub struct Store {
    root: PathBuf,
}

fn is_key(name: &str) -> bool {
    name.len() == 64 && name.chars().all(|c| c.is_ascii_hexdigit())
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
    /// Opens the store at `root`, creating its folders (for commands that write).
    pub fn open(root: &Path) -> Result<Store, StoreError> {
        for sub in ["objects", "locks", "runs/active", "tmp"] {
            let p = root.join(sub);
            fs::create_dir_all(&p).map_err(|source| {
                // "File exists" for a file or a dangling link where a folder must be.
                let what = match fs::symlink_metadata(&p) {
                    Ok(m) if m.file_type().is_symlink() && !p.is_dir() => {
                        Some("a symbolic link to no folder")
                    }
                    Ok(m) if !m.is_dir() && !m.file_type().is_symlink() => Some("not a folder"),
                    _ => None,
                };
                match what {
                    Some(what) => StoreError::Other(format!(
                        "{}: {what}; the store needs a folder there",
                        p.display()
                    )),
                    None => StoreError::Io {
                        path: p.clone(),
                        source,
                    },
                }
            })?;
        }
        Ok(Store {
            root: root.to_path_buf(),
        })
    }

    /// Whether a store is at `root` (its objects folder is), for a command that must not
    /// start a new one where it expected an old one (`lp shard`).
    pub fn is_at(root: &Path) -> bool {
        root.join("objects").is_dir()
    }

    /// The store at `root` as it is, creating nothing (for commands that only
    /// read: a missing store reads as empty).
    pub fn at(root: &Path) -> Store {
        Store {
            root: root.to_path_buf(),
        }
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

    pub fn state(&self, key: &str) -> ObjectState {
        let dir = self.object_dir(key);
        match fs::symlink_metadata(&dir) {
            Err(_) => ObjectState::Absent,
            Ok(m) if m.file_type().is_symlink() => ObjectState::Incomplete(
                "a symbolic link stands where the object folder should be (objects are real \
                 folders)"
                    .into(),
            ),
            Ok(m) if !m.is_dir() => {
                ObjectState::Incomplete("a file stands where the object folder should be".into())
            }
            Ok(_) if !dir.join("manifest.json").is_file() => {
                ObjectState::Incomplete("incomplete object: it has no manifest.json".into())
            }
            Ok(_) => ObjectState::Complete,
        }
    }

    fn lock_file(&self, name: &str) -> Result<(fs::File, PathBuf), StoreError> {
        let dir = self.root.join("locks");
        fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let path = dir.join(format!("{name}.lock"));
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err(&path))?;
        Ok((file, path))
    }

    /// Blocks until this process holds the lock for `key`. `on_wait` is called once
    /// if another process holds it.
    pub fn lock(&self, key: &str, on_wait: impl FnOnce()) -> Result<KeyLock, StoreError> {
        let (file, path) = self.lock_file(key)?;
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

    /// The lock for `key` if no other process holds it, else `None`.
    pub fn try_lock(&self, key: &str) -> Result<Option<KeyLock>, StoreError> {
        let (file, path) = self.lock_file(key)?;
        match file.try_lock() {
            Ok(()) => Ok(Some(KeyLock { _file: file })),
            Err(fs::TryLockError::WouldBlock) => Ok(None),
            Err(fs::TryLockError::Error(e)) => Err(io_err(&path)(e)),
        }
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
        let corrupt = |e: serde_json::Error| StoreError::Corrupt {
            key: key.to_string(),
            why: format!(
                "manifest.json does not parse: {}",
                crate::params::plain_types(&e.to_string())
            ),
        };
        let value: Value = serde_json::from_str(&text).map_err(corrupt)?;
        let m = Manifest::deserialize(&value).map_err(corrupt)?;
        if !m.digest.is_empty() && m.digest != digest_of(value) {
            return Err(StoreError::Corrupt {
                key: key.to_string(),
                why: "manifest.json was changed after it was written: its digest does not match"
                    .into(),
            });
        }
        Ok(m)
    }

    /// A complete object's manifest, read and passing [`Manifest::check`]: what
    /// [`Store::verify`] and [`Store::quick_state`] start from. An incomplete object is
    /// corrupt; an absent one is `Missing`.
    fn complete_manifest(&self, key: &str) -> Result<Manifest, StoreError> {
        let corrupt = |why: String| StoreError::Corrupt {
            key: key.to_string(),
            why,
        };
        match self.state(key) {
            ObjectState::Absent => return Err(StoreError::Missing(key.to_string())),
            ObjectState::Incomplete(why) => return Err(corrupt(why)),
            ObjectState::Complete => {}
        }
        let m = self.manifest(key)?;
        m.check(key).map_err(corrupt)?;
        Ok(m)
    }

    /// Re-hashes every file of an object against its manifest. An incomplete
    /// object is corrupt; an absent one is `Missing`.
    pub fn verify(&self, key: &str) -> Result<Manifest, StoreError> {
        let m = self.complete_manifest(key)?;
        let dir = self.object_dir(key);
        for (file, hash, _) in m.entries() {
            read_checked(&dir, file, hash).map_err(|why| StoreError::Corrupt {
                key: key.to_string(),
                why,
            })?;
        }
        Ok(m)
    }

    /// Whether an object looks intact without reading its data: complete, its manifest
    /// parses and passes [`Manifest::check`], and every file it lists is there at its size
    /// (what `lp status` reports; [`Store::verify`] also rehashes the bytes).
    pub fn quick_state(&self, key: &str) -> ObjectState {
        let m = match self.complete_manifest(key) {
            Ok(m) => m,
            Err(StoreError::Missing(_)) => return ObjectState::Absent,
            Err(StoreError::Corrupt { why, .. }) => return ObjectState::Incomplete(why),
            Err(e) => return ObjectState::Incomplete(e.to_string()),
        };
        let dir = self.object_dir(key);
        for (file, _, bytes) in m.entries() {
            match fs::metadata(dir.join(file)) {
                Ok(md) if md.is_file() && md.len() == bytes => {}
                Ok(md) if md.is_file() => {
                    return ObjectState::Incomplete(format!(
                        "{file}: {} bytes where its manifest says {bytes}",
                        md.len()
                    ))
                }
                Ok(_) => return ObjectState::Incomplete(format!("{file}: not a file")),
                Err(e) => return ObjectState::Incomplete(format!("{file}: {e}")),
            }
        }
        ObjectState::Complete
    }

    /// Loads and verifies an artifact.
    pub fn load(&self, key: &str) -> Result<Artifact, StoreError> {
        let m = self.manifest(key)?;
        let dir = self.object_dir(key);
        let corrupt = |why: String| StoreError::Corrupt {
            key: key.to_string(),
            why,
        };
        m.check(key).map_err(corrupt)?;
        let mut tables = Vec::new();
        for t in &m.tables {
            let bytes = read_checked(&dir, &t.file, &t.file_hash).map_err(corrupt)?;
            let (table, _) =
                read_parquet(bytes).map_err(|e| corrupt(format!("{}: {e}", t.file)))?;
            tables.push((t.name.clone(), table));
        }
        let mut files = Vec::new();
        for f in &m.files {
            let bytes = read_checked(&dir, &f.file, &f.file_hash).map_err(corrupt)?;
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
        if out.tables.is_empty() {
            return Err(StoreError::Other(format!(
                "stage {} produced no table (a bug in lp)",
                prov.instance
            )));
        }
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
            let mut meta = meta;
            meta.extend(
                prov.notes
                    .iter()
                    .map(|(k, v)| (format!("lp.note.{k}"), v.clone())),
            );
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
        let mut manifest = Manifest {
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
            notes: prov.notes.clone(),
            digest: String::new(),
        };
        manifest.digest = digest_of(serde_json::to_value(&manifest).unwrap_or_default());
        let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
        write_synced(&tmp.join("manifest.json"), text.as_bytes())?;
        let dest = self.object_dir(prov.key);
        match self.state(prov.key) {
            ObjectState::Complete => {
                // Another writer finished first (possible only without the lock); keep theirs.
                let _ = fs::remove_dir_all(tmp);
                return Ok(manifest);
            }
            // A leftover in the way (a folder without its manifest, a file): move it
            // aside, as a corrupt object, and put the complete one in its place.
            ObjectState::Incomplete(_) => {
                self.quarantine(prov.key)?;
            }
            ObjectState::Absent => {}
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
        let stamp = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dest = dir.join(format!("{key}.{stamp}"));
        let src = self.object_dir(key);
        fs::rename(&src, &dest).map_err(io_err(&src))?;
        Ok(dest)
    }

    /// Every key with something at its object path (complete or not).
    pub fn keys(&self) -> Result<Vec<String>, StoreError> {
        let dir = self.root.join("objects");
        let rd = match fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_err(&dir)(e)),
        };
        let mut keys = Vec::new();
        for e in rd {
            let e = e.map_err(io_err(&dir))?;
            if let Some(name) = e.file_name().to_str() {
                if is_key(name) {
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

    fn record_path(&self, rec: &RunRecord) -> PathBuf {
        self.root
            .join("runs")
            .join(&rec.name)
            .join(format!("{}.json", rec.run_id))
    }

    /// Registers a run before it looks at the store (see the module docs): its
    /// record, with every key of its DAG, under `runs/active/`, locked by this
    /// process until the returned guard is dropped.
    pub fn begin_run(&self, rec: &RunRecord) -> Result<ActiveRun, StoreError> {
        let (gc, gc_path) = self.lock_file("gc")?;
        gc.lock_shared().map_err(io_err(&gc_path))?;
        let dir = self.root.join("runs").join("active");
        fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let path = dir.join(format!("{}.{}.json", rec.run_id, std::process::id()));
        let text = serde_json::to_string_pretty(rec).unwrap_or_default();
        let mut file = fs::File::create(&path).map_err(io_err(&path))?;
        file.lock().map_err(io_err(&path))?;
        file.write_all(text.as_bytes()).map_err(io_err(&path))?;
        file.sync_all().map_err(io_err(&path))?;
        drop(gc);
        Ok(ActiveRun {
            path,
            file,
            record: rec.clone(),
        })
    }

    /// Writes a finished run's record (replacing an earlier run of the same
    /// config and params) and ends its registration.
    pub fn finish_run(&self, active: ActiveRun, rec: &RunRecord) -> Result<(), StoreError> {
        let path = self.record_path(rec);
        let dir = path.parent().expect("records live in runs/<name>/");
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let tmp = self
            .root
            .join("tmp")
            .join(format!("run-{}.{}", rec.run_id, std::process::id()));
        let text = serde_json::to_string_pretty(rec).unwrap_or_default();
        write_synced(&tmp, text.as_bytes())?;
        fs::rename(&tmp, &path).map_err(io_err(&path))?;
        drop(active);
        Ok(())
    }

    /// The newest finished record of a config name.
    pub fn latest_run(&self, name: &str) -> Result<Option<RunRecord>, StoreError> {
        Ok(self
            .runs()?
            .into_iter()
            .filter(|(_, r)| r.name == name)
            .max_by_key(|(_, r)| (r.finished_unix, r.finished_unix_ms))
            .map(|(_, r)| r))
    }

    /// Every finished run record, with its file, by name then age. Records of
    /// lp before run ids (`runs/<name>.json`) are read too.
    pub fn runs(&self) -> Result<Vec<(PathBuf, RunRecord)>, StoreError> {
        let dir = self.root.join("runs");
        let mut files = Vec::new();
        let rd = match fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_err(&dir)(e)),
        };
        for e in rd {
            let e = e.map_err(io_err(&dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            if name == "active" {
                continue;
            }
            if path.is_dir() {
                for f in fs::read_dir(&path).map_err(io_err(&path))? {
                    let f = f.map_err(io_err(&path))?;
                    if f.file_name().to_string_lossy().ends_with(".json") {
                        files.push((f.path(), name.clone()));
                    }
                }
            } else if let Some(stem) = name.strip_suffix(".json") {
                files.push((path, stem.to_string()));
            }
        }
        let mut out = Vec::new();
        for (path, name) in files {
            let text = fs::read_to_string(&path).map_err(io_err(&path))?;
            let mut rec: RunRecord = serde_json::from_str(&text).map_err(|err| {
                StoreError::Other(format!(
                    "{}: not a run record ({}); move it away or fix it",
                    path.display(),
                    crate::params::plain_types(&err.to_string())
                ))
            })?;
            if rec.name.is_empty() {
                rec.name = name;
            }
            out.push((path, rec));
        }
        out.sort_by(|a, b| {
            let order = |x: &(PathBuf, RunRecord)| {
                (
                    x.1.name.clone(),
                    x.1.finished_unix,
                    x.1.finished_unix_ms,
                    x.0.clone(),
                )
            };
            order(a).cmp(&order(b))
        });
        Ok(out)
    }

    /// Every key some run in progress (of any process, this one's included) will hold when
    /// it ends: what `lp status` calls `running`. Read only: the records of processes that
    /// are gone are skipped, not removed.
    pub fn running_keys(&self) -> Result<std::collections::HashSet<String>, StoreError> {
        let (live, _) = self.active_runs(false)?;
        Ok(live
            .into_iter()
            .flat_map(|r| r.stages.into_iter().map(|(_, k)| k))
            .collect())
    }

    /// The records of runs in progress; records of processes that are gone (their lock
    /// is free) are counted, and removed when `tidy`. Returns (records, stale ones).
    fn active_runs(&self, tidy: bool) -> Result<(Vec<RunRecord>, usize), StoreError> {
        let dir = self.root.join("runs").join("active");
        let rd = match fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
            Err(e) => return Err(io_err(&dir)(e)),
        };
        let (mut live, mut stale) = (Vec::new(), 0);
        for e in rd {
            let path = e.map_err(io_err(&dir))?.path();
            let Ok(file) = fs::File::open(&path) else {
                continue; // finished meanwhile
            };
            match file.try_lock_shared() {
                Ok(()) => {
                    // Nobody holds it: the run's process is gone.
                    if tidy {
                        let _ = fs::remove_file(&path);
                    }
                    stale += 1;
                }
                Err(fs::TryLockError::WouldBlock) => {
                    // A live run rewrites its record in place (when it starts, and when a
                    // stage is sharded), so a read can catch it empty or half written:
                    // read again a few times. (`gc` cannot: it excludes registrations.)
                    for attempt in 0..RECORD_READS {
                        let text = fs::read_to_string(&path).unwrap_or_default();
                        if let Ok(rec) = serde_json::from_str::<RunRecord>(&text) {
                            live.push(rec);
                            break;
                        }
                        if attempt + 1 < RECORD_READS {
                            std::thread::sleep(std::time::Duration::from_millis(2));
                        }
                    }
                }
                Err(fs::TryLockError::Error(err)) => return Err(io_err(&path)(err)),
            }
        }
        Ok((live, stale))
    }

    /// Deletes objects no run record (finished or in progress) uses, and
    /// leftovers of dead processes in `tmp/` (see the module docs for why this
    /// is safe while runs are in progress).
    pub fn gc(&self, keep_runs: KeepRuns) -> Result<GcReport, StoreError> {
        let (gc, gc_path) = self.lock_file("gc")?;
        gc.lock().map_err(io_err(&gc_path))?;
        let mut report = GcReport::default();
        let mut records = self.runs()?;
        if keep_runs == KeepRuns::Latest {
            // Sorted by name then age: keep the last of each name.
            let mut kept: Vec<(PathBuf, RunRecord)> = Vec::new();
            for (path, rec) in records {
                if let Some(prev) = kept.last() {
                    if prev.1.name == rec.name {
                        let old = kept.pop().expect("checked");
                        fs::remove_file(&old.0).map_err(io_err(&old.0))?;
                        report.records_dropped += 1;
                    }
                }
                kept.push((path, rec));
            }
            records = kept;
        }
        let (active, stale) = self.active_runs(true)?;
        report.records_dropped += stale;
        let keep: std::collections::HashSet<String> = records
            .into_iter()
            .map(|(_, r)| r)
            .chain(active)
            .flat_map(|r| r.stages.into_iter().map(|(_, k)| k))
            .collect();
        for key in self.keys()? {
            if keep.contains(&key) {
                continue;
            }
            // Skip objects another process is writing or reading under its lock.
            let Some(lock) = self.try_lock(&key)? else {
                report.busy += 1;
                continue;
            };
            let dir = self.object_dir(&key);
            report.bytes += dir_size(&dir);
            fs::remove_dir_all(&dir)
                .or_else(|_| fs::remove_file(&dir))
                .map_err(io_err(&dir))?;
            let _ = fs::remove_file(self.root.join("locks").join(format!("{key}.lock")));
            drop(lock);
            report.removed += 1;
        }
        let tmp = self.root.join("tmp");
        if let Ok(rd) = fs::read_dir(&tmp) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let pid = name.split('.').nth(1).and_then(|p| p.parse::<u32>().ok());
                if pid.is_some_and(|p| !pid_alive(p)) {
                    report.bytes += dir_size(&e.path());
                    let _ = fs::remove_dir_all(e.path()).or_else(|_| fs::remove_file(e.path()));
                }
            }
        }
        Ok(report)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{Column, Table};

    fn temp_store(name: &str) -> (PathBuf, Store) {
        let dir = std::env::temp_dir().join(format!("lp-store-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let store = Store::open(&dir).unwrap();
        (dir, store)
    }

    fn write(store: &Store, key: &str) -> Manifest {
        let out = Output::table(Table::new().with("x", Column::U32(vec![1, 2])).unwrap());
        let params = serde_json::json!({});
        let prov = Provenance {
            key,
            stage: "s",
            instance: "s",
            version: 1,
            params: &params,
            inputs: Vec::new(),
            notes: Vec::new(),
        };
        store.write(&prov, &out, 0.0, 1).unwrap()
    }

    #[test]
    fn a_write_replaces_an_incomplete_leftover_and_keeps_it_aside() {
        let (dir, store) = temp_store("leftover");
        let key = "a".repeat(64);
        // A folder without its manifest, as an interrupted copy would leave.
        fs::create_dir_all(store.object_dir(&key)).unwrap();
        fs::write(store.object_dir(&key).join("data.parquet"), b"half").unwrap();
        assert!(matches!(store.state(&key), ObjectState::Incomplete(_)));
        assert!(matches!(
            store.verify(&key),
            Err(StoreError::Corrupt { .. })
        ));
        write(&store, &key);
        assert_eq!(store.state(&key), ObjectState::Complete);
        store.load(&key).unwrap();
        assert_eq!(fs::read_dir(dir.join("corrupt")).unwrap().count(), 1);
        // A file in the folder's place.
        let key2 = "b".repeat(64);
        fs::write(store.object_dir(&key2), b"junk").unwrap();
        write(&store, &key2);
        assert_eq!(store.state(&key2), ObjectState::Complete);
        assert_eq!(fs::read_dir(dir.join("corrupt")).unwrap().count(), 2);
        // A complete object is never replaced.
        let before = fs::read(store.object_dir(&key).join("manifest.json")).unwrap();
        write(&store, &key);
        assert_eq!(
            fs::read(store.object_dir(&key).join("manifest.json")).unwrap(),
            before
        );
        let _ = fs::remove_dir_all(&dir);
    }

    fn corrupt_why(r: Result<impl std::fmt::Debug, StoreError>) -> String {
        match r {
            Err(StoreError::Corrupt { why, .. }) => why,
            other => panic!("expected a corrupt object, got {other:?}"),
        }
    }

    #[test]
    fn a_manifest_changed_by_hand_makes_its_object_corrupt() {
        let (dir, store) = temp_store("edited");
        let key = "e".repeat(64);
        let m = write(&store, &key);
        assert_eq!(m.digest.len(), 64);
        store.verify(&key).unwrap();
        assert_eq!(store.quick_state(&key), ObjectState::Complete);
        let path = store.object_dir(&key).join("manifest.json");
        let original = fs::read_to_string(&path).unwrap();
        let edit = |f: &dyn Fn(&mut serde_json::Value)| {
            let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
            f(&mut v);
            fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        };
        let digest = "manifest.json was changed after it was written: its digest does not match";
        // A table entry removed, a param edited: caught by every reader.
        let edits: [&dyn Fn(&mut serde_json::Value); 2] =
            [&|v| v["tables"] = serde_json::json!([]), &|v| {
                v["params"] = serde_json::json!({"lambda": 2})
            }];
        for e in edits {
            edit(e);
            assert_eq!(corrupt_why(store.verify(&key)), digest);
            assert_eq!(corrupt_why(store.load(&key)), digest);
            assert_eq!(
                store.quick_state(&key),
                ObjectState::Incomplete(digest.into())
            );
        }
        // Rewritten as written (pretty or compact), it is intact again.
        edit(&|_| {});
        store.verify(&key).unwrap();
        // A field a later lp adds, with that lp's digest over it: intact here too.
        edit(&|v| {
            let m = v.as_object_mut().unwrap();
            m.insert("future_field".into(), serde_json::json!({"x": [1.5, "é"]}));
            let d = digest_of(v.clone());
            v["digest"] = serde_json::json!(d);
        });
        store.verify(&key).unwrap();
        store.load(&key).unwrap();
        assert_eq!(store.quick_state(&key), ObjectState::Complete);
        // ... and caught when it is edited afterwards.
        edit(&|v| {
            let m = v.as_object_mut().unwrap();
            m.insert("future_field".into(), serde_json::json!(1));
        });
        assert_eq!(corrupt_why(store.verify(&key)), digest);
        // A manifest from before the digest is not checked for it, but must still list a
        // table.
        edit(&|v| {
            v.as_object_mut().unwrap().remove("digest");
            v["params"] = serde_json::json!({"lambda": 2});
        });
        store.verify(&key).unwrap();
        edit(&|v| {
            v.as_object_mut().unwrap().remove("digest");
            v["tables"] = serde_json::json!([]);
        });
        assert_eq!(
            corrupt_why(store.verify(&key)),
            "manifest.json lists no table"
        );
        fs::write(&path, &original).unwrap();
        // The cheap check sees a file of the wrong size without reading it.
        let data = store.object_dir(&key).join("data.parquet");
        let bytes = fs::read(&data).unwrap();
        fs::write(&data, &bytes[..bytes.len() - 1]).unwrap();
        assert_eq!(
            store.quick_state(&key),
            ObjectState::Incomplete(format!(
                "data.parquet: {} bytes where its manifest says {}",
                bytes.len() - 1,
                bytes.len()
            ))
        );
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_object_folder_that_is_a_symbolic_link_is_named_as_one() {
        let (dir, store) = temp_store("symlink");
        let key = "f".repeat(64);
        write(&store, &key);
        let moved = dir.join("elsewhere");
        fs::rename(store.object_dir(&key), &moved).unwrap();
        std::os::unix::fs::symlink(&moved, store.object_dir(&key)).unwrap();
        let why = "a symbolic link stands where the object folder should be (objects are real \
                   folders)";
        assert_eq!(store.state(&key), ObjectState::Incomplete(why.into()));
        assert_eq!(corrupt_why(store.verify(&key)), why);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_or_a_dangling_link_where_a_store_folder_must_be_is_named() {
        let (dir, store) = temp_store("not-a-folder");
        let tmp = store.root().join("tmp");
        fs::remove_dir_all(&tmp).unwrap();
        std::os::unix::fs::symlink(dir.join("nowhere"), &tmp).unwrap();
        let e = Store::open(store.root()).err().unwrap().to_string();
        assert!(
            e.ends_with("tmp: a symbolic link to no folder; the store needs a folder there"),
            "{e}"
        );
        fs::remove_file(&tmp).unwrap();
        fs::write(&tmp, "").unwrap();
        let e = Store::open(store.root()).err().unwrap().to_string();
        assert!(
            e.ends_with("tmp: not a folder; the store needs a folder there"),
            "{e}"
        );
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_active_run_protects_its_keys_until_it_ends() {
        let (dir, store) = temp_store("active");
        let (k1, k2) = ("c".repeat(64), "d".repeat(64));
        write(&store, &k1);
        write(&store, &k2);
        let rec = RunRecord {
            name: "n".into(),
            run_id: "r".repeat(64),
            stages: vec![("s".into(), k1.clone())],
            ..RunRecord::default()
        };
        let active = store.begin_run(&rec).unwrap();
        assert!(store.running_keys().unwrap().contains(&k1));
        let r = store.gc(KeepRuns::All).unwrap();
        assert_eq!((r.removed, r.busy), (1, 0));
        assert!(store.exists(&k1) && !store.exists(&k2));
        // Ending without a final record leaves the key unprotected.
        drop(active);
        assert!(store.running_keys().unwrap().is_empty());
        assert_eq!(store.gc(KeepRuns::All).unwrap().removed, 1);
        assert!(!store.exists(&k1));
        let _ = fs::remove_dir_all(&dir);
    }
}
