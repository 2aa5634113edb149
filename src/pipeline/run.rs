//! The scheduler: runs the stages whose artifacts are missing, in dependency
//! order, independent stages in parallel.
//!
//! A run first registers itself (its active record names every key of its DAG,
//! so `lp gc` keeps them), then re-hashes every cached artifact of the DAG
//! against its manifest without parsing it (a flipped byte, a folder without
//! its manifest, a file in a folder's place): a damaged one is moved to
//! `artifacts/corrupt/`, reported, and recomputed, never used. Cached inputs a
//! computation will read are then loaded. Each computed stage takes its key's
//! lock, re-checks the store (another process may have finished it meanwhile),
//! runs, and writes atomically. A stage that panics fails the run like a stage
//! error: the other running stages finish, nothing is published, and the
//! message names the stage.

use std::collections::{HashMap, HashSet};
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;

use super::dag::{Dag, Node};
use super::executor::{Executor, ShardRequest};
use super::key::RunKey;
use super::shard::{self, shard_key};
use super::stage::{Artifact, Input, Job, Output, Registry, StageError};
use super::store::{
    check_relative, write_synced, ActiveRun, ObjectState, Provenance, RunRecord, Store, StoreError,
};
use crate::progress::Progress;

/// What the CLI is told while a run proceeds (progress bars, log lines).
pub trait Observer: Sync {
    fn started(&self, node: &Node);
    fn finished(&self, node: &Node, seconds: f64, rows: usize);
    /// Another process computed it while this one waited for the lock.
    fn computed_elsewhere(&self, node: &Node);
    /// A line about a stage's progress for the user (an executor's job id).
    fn note(&self, node: &Node, message: &str);
    fn waiting(&self, node: &Node);
    fn warn(&self, message: &str);
    fn progress<'a>(&'a self, node: &Node) -> Box<dyn Progress + 'a>;
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("stage {instance} failed: {message}")]
    Stage { instance: String, message: String },
    /// A stage panicked: a bug in lp (or a domain), reported like a failure.
    #[error("stage {instance} failed: internal error (a bug in lp, please report it): {message}")]
    Panic { instance: String, message: String },
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Locks a mutex, whatever a panicking holder left: the maps it guards are only
/// ever inserted into whole, so a poisoned one is still consistent.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The text of a panic payload (`panic!("...")` gives a `&str` or a `String`).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string())
}

#[derive(Debug, Default, Clone)]
pub struct Summary {
    pub computed: Vec<String>,
    pub cached: Vec<String>,
    pub published: Option<PathBuf>,
}

/// The record a run of this DAG writes: its run id and every (instance, key), and the
/// command (`config_path` with the `--set` overrides `set`) that ran it.
pub fn run_record(dag: &Dag, (config_path, set): (&Path, &[String])) -> RunRecord {
    let stages: Vec<(String, String)> = dag
        .nodes
        .iter()
        .map(|n| (n.instance.clone(), n.key.clone()))
        .collect();
    let run_id = RunKey {
        name: &dag.resolved.name,
        stages: stages
            .iter()
            .map(|(i, k)| (i.as_str(), k.as_str()))
            .collect(),
    }
    .hash();
    RunRecord {
        name: dag.resolved.name.clone(),
        run_id,
        config: config_path.display().to_string(),
        set: Some(set.to_vec()),
        finished_unix: 0,
        finished_unix_ms: 0,
        stages,
    }
}

/// The state of a node for `lp status`: `cached` when its artifact exists and looks
/// intact ([`Store::quick_state`]), `corrupt` when something at its place does not (a run
/// recomputes it), `stale` when the config's last recorded run (`last`, read once by the
/// caller) used another artifact for it that still exists, else `missing`.
pub fn state(store: &Store, last: Option<&RunRecord>, node: &Node) -> &'static str {
    match store.quick_state(&node.key) {
        ObjectState::Complete => return "cached",
        ObjectState::Incomplete(_) => return "corrupt",
        ObjectState::Absent => {}
    }
    match last {
        Some(rec)
            if rec
                .stages
                .iter()
                .any(|(i, k)| *i == node.instance && store.exists(k)) =>
        {
            "stale"
        }
        _ => "missing",
    }
}

/// Runs the DAG (all nodes, or only those `targets` need, when given).
#[allow(clippy::too_many_arguments)]
pub fn run(
    dag: &Dag,
    store: &Store,
    registry: &dyn Registry,
    observer: &dyn Observer,
    command: (&Path, &[String]),
    reports_root: &Path,
    threads: usize,
    executor: &dyn Executor,
) -> Result<Summary, RunError> {
    let n = dag.nodes.len();
    let mut record = run_record(dag, command);
    let active = Mutex::new(store.begin_run(&record)?);
    let ctx = &RunContext {
        executor,
        active: Some(&active),
        registry,
        threads,
    };

    // Re-hash every cached artifact; a damaged one is quarantined and recomputed.
    let quarantine = |i: usize, why: &str| -> Result<(), RunError> {
        let node = &dag.nodes[i];
        set_aside(
            store,
            observer,
            ("artifact", &node.key, &node.instance),
            why,
        )
    };
    // Hashing is the cost of a no-op run: the artifacts are hashed in parallel.
    let checks: Vec<Result<Option<String>, StoreError>> = dag
        .nodes
        .par_iter()
        .map(|node| match store.state(&node.key) {
            ObjectState::Absent => Ok(None),
            ObjectState::Incomplete(why) => Ok(Some(why)),
            ObjectState::Complete => match store.verify(&node.key) {
                Ok(_) => Ok(Some(String::new())),
                Err(StoreError::Corrupt { why, .. }) => Ok(Some(why)),
                Err(e) => Err(e),
            },
        })
        .collect();
    let mut todo: HashSet<usize> = HashSet::new();
    for (i, check) in checks.into_iter().enumerate() {
        match check? {
            None => {
                todo.insert(i);
            }
            Some(why) if !why.is_empty() => {
                quarantine(i, &why)?;
                todo.insert(i);
            }
            Some(_) => {}
        }
    }
    let mut loaded: HashMap<usize, Arc<Artifact>> = HashMap::new();

    // Load every cached input a computation will read (a file that changed since
    // the check above is caught here too, and recomputed).
    loop {
        let mut changed = false;
        let mut need: Vec<usize> = todo
            .iter()
            .flat_map(|&i| dag.nodes[i].inputs.iter().copied())
            .filter(|i| !todo.contains(i) && !loaded.contains_key(i))
            .collect();
        need.sort();
        need.dedup();
        for i in need {
            let node = &dag.nodes[i];
            match store.load(&node.key) {
                Ok(a) => {
                    loaded.insert(i, Arc::new(a));
                }
                Err(StoreError::Corrupt { why, .. }) => {
                    quarantine(i, &why)?;
                    todo.insert(i);
                    changed = true;
                }
                Err(e) => return Err(e.into()),
            }
        }
        if !changed {
            break;
        }
    }

    let mut summary = Summary {
        cached: (0..n)
            .filter(|i| !todo.contains(i))
            .map(|i| dag.nodes[i].instance.clone())
            .collect(),
        ..Default::default()
    };

    let loaded = Mutex::new(loaded);
    let failure: Mutex<Option<RunError>> = Mutex::new(None);
    let mut done: HashSet<usize> = (0..n).filter(|i| !todo.contains(i)).collect();
    let mut started: HashSet<usize> = HashSet::new();
    let (tx, rx) = mpsc::channel::<(usize, Result<bool, RunError>)>();

    std::thread::scope(|scope| {
        let mut running = 0usize;
        loop {
            let stop = failure.lock().unwrap_or_else(|p| p.into_inner()).is_some();
            if !stop {
                for i in 0..n {
                    if todo.contains(&i)
                        && !started.contains(&i)
                        && dag.nodes[i].inputs.iter().all(|j| done.contains(j))
                    {
                        started.insert(i);
                        running += 1;
                        let tx = tx.clone();
                        let loaded = &loaded;
                        scope.spawn(move || {
                            // A panicking stage must still report, or the scheduler
                            // would wait for it forever.
                            let r = catch_unwind(AssertUnwindSafe(|| {
                                compute(dag, i, store, registry, observer, loaded, threads, ctx)
                            }))
                            .unwrap_or_else(|payload| {
                                Err(RunError::Panic {
                                    instance: dag.nodes[i].instance.clone(),
                                    message: panic_message(payload.as_ref()),
                                })
                            });
                            let _ = tx.send((i, r));
                        });
                    }
                }
            }
            if running == 0 {
                break;
            }
            let (i, r) = rx.recv().expect("workers hold a sender");
            running -= 1;
            match r {
                Ok(computed_here) => {
                    done.insert(i);
                    if computed_here {
                        summary.computed.push(dag.nodes[i].instance.clone());
                    } else {
                        summary.cached.push(dag.nodes[i].instance.clone());
                    }
                }
                Err(e) => {
                    let mut f = failure.lock().unwrap_or_else(|p| p.into_inner());
                    if f.is_none() {
                        *f = Some(e);
                    }
                }
            }
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }

    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    record.finished_unix = now.as_secs();
    record.finished_unix_ms = now.as_millis() as u64;
    store.finish_run(
        active.into_inner().unwrap_or_else(|p| p.into_inner()),
        &record,
    )?;

    for (i, node) in dag.nodes.iter().enumerate() {
        if registry.stage(&node.kind).is_some_and(|s| s.publishes()) {
            let cached = lock(&loaded).get(&i).cloned();
            summary.published = publish(store, node, cached, reports_root, &dag.resolved.name)?;
        }
    }
    Ok(summary)
}

/// The shards a stage is split into: as many as asked, but never more than the rows of
/// its shard input (the rest would be empty tasks). None without that input.
fn shard_count(asked: usize, inputs: &[Input], shard_input: &str) -> Option<usize> {
    let over = inputs.iter().find(|i| i.kind == shard_input)?;
    Some(asked.min(over.artifact.data().n_rows().max(1)))
}

/// Computes a sharded stage: the executor makes its missing shards exist (each an
/// object of the store), then they are merged in order (see `pipeline::shard`).
fn compute_sharded(
    dag: &Dag,
    node: &Node,
    store: &Store,
    ctx: &RunContext,
    observer: &dyn Observer,
    (shard_input, n): (&str, usize),
    progress: &dyn Progress,
) -> Result<Output, RunError> {
    let stage_err = |message: String| RunError::Stage {
        instance: node.instance.clone(),
        message,
    };
    if n < ctx.executor.shards() {
        observer.note(
            node,
            &format!(
                "{} shards asked for, one per row of `{shard_input}`: {n}",
                ctx.executor.shards()
            ),
        );
    }
    let keys: Vec<String> = (0..n).map(|s| shard_key(&node.key, s, n)).collect();
    // The shards are this run's until merged: gc must keep them meanwhile.
    if let Some(active) = ctx.active {
        lock(active).add_keys(store, &node.instance, &keys)?;
    }
    let mut missing: Vec<usize> = (0..n).filter(|&s| !store.exists(&keys[s])).collect();
    progress.set_total(n as u64);
    progress.inc((n - missing.len()) as u64);
    let note = |m: &str| observer.note(node, m);
    let here =
        |s: usize| compute_shard(dag, &node.instance, s, n, store, ctx.registry, ctx.threads);
    // A shard left corrupt (a changed byte, an edited manifest) would fail the merge on
    // every run: found by its load (which re-hashes it anyway), moved aside and computed
    // again once, as a stage's object is.
    for repair in [false, true] {
        if !missing.is_empty() {
            ctx.executor.run_shards(
                store,
                &ShardRequest {
                    stage_key: &node.key,
                    instance: &node.instance,
                    shards: n,
                    missing: &missing,
                    progress,
                    note: &note,
                    compute_here: &here,
                },
            )?;
        }
        let mut parts = Vec::with_capacity(n);
        missing.clear();
        for (s, k) in keys.iter().enumerate() {
            match store.load(k) {
                Ok(a) => parts.push(a),
                Err(StoreError::Corrupt { why, .. }) if !repair => {
                    set_aside(store, observer, ("shard", k, &node.instance), &why)?;
                    missing.push(s);
                }
                Err(e) => return Err(e.into()),
            }
        }
        if missing.is_empty() {
            return shard::merge(&parts).map_err(stage_err);
        }
        // The bar counts the shards computed again as well.
        progress.set_total((n + missing.len()) as u64);
    }
    unreachable!("the second round returns or fails")
}

/// Moves a corrupt object aside (`artifacts/corrupt/`) and says so: `what` is `artifact`
/// or `shard`, with its key and its stage's instance.
fn set_aside(
    store: &Store,
    observer: &dyn Observer,
    (what, key, instance): (&str, &str, &str),
    why: &str,
) -> Result<(), RunError> {
    let short = &key[..12.min(key.len())];
    let moved = store.quarantine(key).map_err(|e| RunError::Stage {
        instance: instance.to_string(),
        message: format!(
            "its {what} {short} is corrupt ({why}), and moving it aside to artifacts/corrupt/ \
             failed: {e}"
        ),
    })?;
    observer.warn(&format!(
        "{what} {short} of stage {instance} is corrupt ({why}); moved it to {} and recomputing",
        moved.display()
    ));
    Ok(())
}

/// Computes shard `index` of `n` of the stage `instance` of `dag` into the store (the
/// work of `lp shard`, wherever an executor runs it); Ok(false) when it was there
/// already (another task, or an earlier attempt, computed it).
pub fn compute_shard(
    dag: &Dag,
    instance: &str,
    index: usize,
    n: usize,
    store: &Store,
    registry: &dyn Registry,
    threads: usize,
) -> Result<bool, RunError> {
    let node = dag.find(instance).ok_or_else(|| RunError::Stage {
        instance: instance.to_string(),
        message: "no such stage in the config's pipeline".into(),
    })?;
    let stage_err = |message: String| RunError::Stage {
        instance: format!("{instance}[{index}/{n}]"),
        message,
    };
    let imp = registry
        .stage(&node.kind)
        .ok_or_else(|| stage_err(format!("unknown stage kind {}", node.kind)))?;
    let Some(kind) = imp.shard_input() else {
        return Err(stage_err("this stage cannot be sharded".into()));
    };
    if index >= n {
        return Err(stage_err(format!("shard {index} of {n} does not exist")));
    }
    let key = shard_key(&node.key, index, n);
    let _lock = store.lock(&key, || {})?;
    if store.exists(&key) {
        return Ok(false);
    }
    let mut inputs = Vec::new();
    for &j in &node.inputs {
        let input = &dag.nodes[j];
        let a = store.load(&input.key)?;
        let artifact = if input.kind == kind {
            let rows = a.data().n_rows();
            shard::slice_input(&a, shard::ranges(rows, n)[index].clone())
        } else {
            a
        };
        inputs.push(Input {
            instance: input.instance.clone(),
            kind: input.kind.clone(),
            level: input.level,
            artifact: Arc::new(artifact),
        });
    }
    let t0 = Instant::now();
    let job = Job {
        instance: &node.instance,
        level: node.level,
        params: &node.params,
        resolved: &dag.resolved,
        inputs: &inputs,
        files: &[],
        progress: &crate::progress::NoProgress,
    };
    let out = imp.run(&job).map_err(|StageError(m)| stage_err(m))?;
    let shard_instance = format!("{}[{index}/{n}]", node.instance);
    let prov = provenance(dag, node, imp, &key, &shard_instance);
    store.write(&prov, &out, t0.elapsed().as_secs_f64(), threads)?;
    Ok(true)
}

/// What a run needs beyond the DAG: where to compute shards, and the run's record.
pub struct RunContext<'a> {
    pub executor: &'a dyn Executor,
    active: Option<&'a Mutex<ActiveRun>>,
    registry: &'a dyn Registry,
    threads: usize,
}

/// Computes one node; Ok(false) when another process had produced it meanwhile.
#[allow(clippy::too_many_arguments)]
fn compute(
    dag: &Dag,
    i: usize,
    store: &Store,
    registry: &dyn Registry,
    observer: &dyn Observer,
    loaded: &Mutex<HashMap<usize, Arc<Artifact>>>,
    threads: usize,
    ctx: &RunContext,
) -> Result<bool, RunError> {
    let node = &dag.nodes[i];
    let _lock = store.lock(&node.key, || observer.waiting(node))?;
    if store.exists(&node.key) {
        observer.computed_elsewhere(node);
        return Ok(false);
    }
    let stage_err = |message: String| RunError::Stage {
        instance: node.instance.clone(),
        message,
    };
    let imp = registry
        .stage(&node.kind)
        .ok_or_else(|| stage_err(format!("unknown stage kind {}", node.kind)))?;
    let mut inputs = Vec::new();
    for &j in &node.inputs {
        let cached = lock(loaded).get(&j).cloned();
        let artifact = match cached {
            Some(a) => a,
            None => {
                let a = Arc::new(store.load(&dag.nodes[j].key)?);
                lock(loaded).insert(j, a.clone());
                a
            }
        };
        inputs.push(Input {
            instance: dag.nodes[j].instance.clone(),
            kind: dag.nodes[j].kind.clone(),
            level: dag.nodes[j].level,
            artifact,
        });
    }
    let mut files = Vec::new();
    for (name, path, hash) in &node.files {
        let bytes = super::read_input_file(path, super::MAX_INPUT_FILE_BYTES)
            .map_err(|e| stage_err(format!("cannot read {name}: {e}")))?;
        if blake3::hash(&bytes).to_hex().as_str() != hash {
            return Err(stage_err(format!(
                "data file {name} changed while lp was running; run again"
            )));
        }
        files.push((name.clone(), bytes));
    }
    observer.started(node);
    let t0 = Instant::now();
    let progress = observer.progress(node);
    let job = Job {
        instance: &node.instance,
        level: node.level,
        params: &node.params,
        resolved: &dag.resolved,
        inputs: &inputs,
        files: &files,
        progress: progress.as_ref(),
    };
    // Into how many shards, when the executor splits stages (never more than rows).
    let shards = match imp.shard_input() {
        Some(kind) if ctx.executor.shards() > 1 => {
            let n = shard_count(ctx.executor.shards(), &inputs, kind)
                .ok_or_else(|| stage_err(format!("no `{kind}` input to shard over")))?;
            Some((kind, n))
        }
        _ => None,
    };
    // Only a stage split into two or more shards goes to the executor.
    let out = match shards {
        Some(split) if split.1 > 1 => {
            compute_sharded(dag, node, store, ctx, observer, split, progress.as_ref())?
        }
        _ => imp.run(&job).map_err(|StageError(m)| stage_err(m))?,
    };
    drop(progress);
    let secs = t0.elapsed().as_secs_f64();
    let prov = provenance(dag, node, imp, &node.key, &node.instance);
    let rows = out.tables.first().map_or(0, |(_, t)| t.n_rows());
    store.write(&prov, &out, secs, threads)?;
    lock(loaded).insert(
        i,
        Arc::new(Artifact {
            key: node.key.clone(),
            stage: node.kind.clone(),
            instance: node.instance.clone(),
            tables: out.tables,
            files: out.files,
            params: node.params.clone(),
        }),
    );
    observer.finished(node, secs, rows);
    Ok(true)
}

/// Publishes a report artifact's files to `reports/<name>/`, replacing the
/// directory as a whole; a no-op when it already holds this key's files.
pub fn publish(
    store: &Store,
    node: &Node,
    cached: Option<Arc<Artifact>>,
    reports_root: &Path,
    name: &str,
) -> Result<Option<PathBuf>, RunError> {
    let dest = reports_root.join(name);
    let stamp = dest.join(".lp-key");
    if fs::read_to_string(&stamp).is_ok_and(|k| k.trim() == node.key) {
        return Ok(Some(dest));
    }
    // Two processes publishing the same report take turns; the second finds it done.
    let _lock = store.lock(&format!("publish-{name}"), || {})?;
    if fs::read_to_string(&stamp).is_ok_and(|k| k.trim() == node.key) {
        return Ok(Some(dest));
    }
    let artifact = match cached {
        Some(a) => a,
        None => Arc::new(store.load(&node.key)?),
    };
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| StoreError::Io { path: p, source }
    };
    fs::create_dir_all(reports_root).map_err(io(reports_root))?;
    // Under the lock no one else publishes this name: any `.tmp-`/`.old-` of it
    // is a leftover of an interrupted publish (a full disk, a kill).
    if let Ok(rd) = fs::read_dir(reports_root) {
        for e in rd.flatten() {
            let f = e.file_name().to_string_lossy().into_owned();
            if f.starts_with(&format!(".tmp-{name}.")) || f.starts_with(&format!(".old-{name}.")) {
                let _ = fs::remove_dir_all(e.path());
            }
        }
    }
    let tmp = reports_root.join(format!(".tmp-{name}.{}", std::process::id()));
    let staged = (|| -> Result<(), RunError> {
        fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        for (file, bytes) in &artifact.files {
            check_relative(file).map_err(StoreError::Other)?;
            let p = tmp.join(file);
            if let Some(parent) = p.parent() {
                fs::create_dir_all(parent).map_err(io(parent))?;
            }
            write_synced(&p, bytes)?;
        }
        write_synced(&tmp.join(".lp-key"), node.key.as_bytes())?;
        Ok(())
    })();
    if let Err(e) = staged {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let old = reports_root.join(format!(".old-{name}.{}", std::process::id()));
    if dest.exists() {
        fs::rename(&dest, &old).map_err(io(&dest))?;
    }
    fs::rename(&tmp, &dest).map_err(io(&dest))?;
    let _ = fs::remove_dir_all(&old);
    Ok(Some(dest))
}

/// The provenance of `node`'s artifact (or of one of its shards, under `key` and
/// `instance`): its stage, version, params, inputs and the stage's notes.
fn provenance<'a>(
    dag: &Dag,
    node: &'a Node,
    imp: &dyn super::stage::StageImpl,
    key: &'a str,
    instance: &'a str,
) -> Provenance<'a> {
    Provenance {
        key,
        stage: &node.kind,
        instance,
        version: node.version,
        params: &node.params,
        inputs: node
            .inputs
            .iter()
            .map(|&j| (dag.nodes[j].instance.clone(), dag.nodes[j].key.clone()))
            .collect(),
        notes: imp.notes(&dag.resolved),
    }
}
