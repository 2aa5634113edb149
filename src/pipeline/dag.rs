//! Config + pipeline -> a checked DAG of stage instances with cache keys.
//!
//! Resolution happens before anything runs: every section is defaulted and
//! validated by the stage registry, repeated stages (`levels: train.budget`) are
//! expanded into one instance per level, `needs` are checked against what each
//! stage implementation consumes, cycles are reported as `a -> b -> a`, and each
//! instance gets its key (see [`super::key`]).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use serde_json::{json, Map, Value};

use super::key::CacheKey;
use super::spec::{Config, PipelineSpec, SpecError, StageSpec};
use super::stage::{Registry, Resolved};
use crate::params::ParamError;

/// The most instances a repeated stage may have (a list of 1000 levels is far
/// beyond any library; the bound keeps a DAG's size, O(levels^2) edges, small).
pub const MAX_LEVELS: u64 = 1000;

/// One runnable instance of a stage.
#[derive(Debug, Clone)]
pub struct Node {
    /// `costs`, `train_level@2`.
    pub instance: String,
    /// The pipeline entry it came from.
    pub entry: String,
    /// The stage implementation.
    pub kind: String,
    pub level: Option<usize>,
    pub version: u32,
    pub params: Value,
    /// Indices of input nodes, in the order the stage receives them.
    pub inputs: Vec<usize>,
    /// The inputs whose keys enter this node's key: `inputs`, except that a
    /// level names only the level before it (see [`super::key`]).
    pub key_inputs: Vec<usize>,
    /// Data files it reads: (path as written, resolved path, blake3 of the contents).
    pub files: Vec<(String, std::path::PathBuf, String)>,
    pub key: String,
}

/// A resolved pipeline: nodes in topological order.
#[derive(Debug, Clone)]
pub struct Dag {
    pub nodes: Vec<Node>,
    pub resolved: Resolved,
}

impl Dag {
    pub fn find(&self, instance: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.instance == instance)
    }

    /// Human-readable graph, one line per instance: `name [key] <- inputs`.
    pub fn render(&self) -> String {
        let mut s = String::new();
        for n in &self.nodes {
            let ins: Vec<&str> = n
                .inputs
                .iter()
                .map(|&i| self.nodes[i].instance.as_str())
                .collect();
            s.push_str(&format!("{:<16} {}", n.instance, &n.key[..12]));
            if !ins.is_empty() {
                s.push_str(&format!("  <- {}", ins.join(", ")));
            }
            s.push('\n');
        }
        s
    }
}

/// Looks up a dotted key (`train.budget`) in resolved sections.
fn lookup<'a>(sections: &'a Map<String, Value>, dotted: &str) -> Option<&'a Value> {
    let mut parts = dotted.split('.');
    let mut cur = sections.get(parts.next()?)?;
    for p in parts {
        cur = cur.get(p)?;
    }
    Some(cur)
}

fn cycle_check(pipe: &PipelineSpec) -> Result<(), SpecError> {
    let idx: HashMap<&str, usize> = pipe
        .stages
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name.as_str(), i))
        .collect();
    // 0 = unvisited, 1 = on the stack, 2 = done.
    fn visit(
        i: usize,
        pipe: &PipelineSpec,
        idx: &HashMap<&str, usize>,
        color: &mut [u8],
        stack: &mut Vec<usize>,
    ) -> Result<(), Vec<usize>> {
        color[i] = 1;
        stack.push(i);
        for need in &pipe.stages[i].needs {
            let Some(&j) = idx.get(need.as_str()) else {
                continue;
            };
            if color[j] == 1 {
                let pos = stack.iter().position(|&x| x == j).unwrap();
                let mut cyc = stack[pos..].to_vec();
                cyc.push(j);
                return Err(cyc);
            }
            if color[j] == 0 {
                visit(j, pipe, idx, color, stack)?;
            }
        }
        stack.pop();
        color[i] = 2;
        Ok(())
    }
    let mut color = vec![0u8; pipe.stages.len()];
    for i in 0..pipe.stages.len() {
        if color[i] == 0 {
            let mut stack = Vec::new();
            if let Err(cyc) = visit(i, pipe, &idx, &mut color, &mut stack) {
                // Report in dependency direction: a needs b needs ... a.
                let names: Vec<&str> = cyc.iter().map(|&k| pipe.stages[k].name.as_str()).collect();
                let first = &pipe.stages[cyc[0]];
                return Err(SpecError {
                    file: pipe.path.clone(),
                    line: first.line,
                    message: format!("cycle in pipeline: {}", names.join(" -> ")),
                });
            }
        }
    }
    Ok(())
}

/// Defaults and validates every section of the config.
pub fn resolve_config(cfg: &Config, registry: &dyn Registry) -> Result<Resolved, SpecError> {
    let domains = registry.domains();
    if !domains.contains(&cfg.domain.as_str()) {
        return Err(cfg.error_at(
            &["domain"],
            format!(
                "unknown domain `{}` (known: {})",
                cfg.domain,
                domains.join(", ")
            ),
        ));
    }
    let mut sections = Map::new();
    for s in registry.sections() {
        let v = registry
            .resolve_section(&cfg.domain, s, cfg.section(s))
            .map_err(|e| cfg.param_error(&e.within(s)))?;
        sections.insert((*s).to_string(), v);
    }
    let resolved = Resolved {
        name: cfg.name.clone(),
        seed: cfg.seed,
        domain: cfg.domain.clone(),
        sections,
    };
    registry.check(&resolved).map_err(|e| cfg.param_error(&e))?;
    Ok(resolved)
}

pub fn resolve(
    cfg: &Config,
    pipe: &PipelineSpec,
    registry: &dyn Registry,
    root: &Path,
) -> Result<Dag, SpecError> {
    let resolved = resolve_config(cfg, registry)?;
    build(
        &resolved,
        pipe,
        registry,
        &|e: ParamError| cfg.param_error(&e),
        root,
    )
}

/// Reads and hashes a stage's data files; errors name the file, at the key of the stage's
/// section that gives it (`sample.train`) when there is one.
fn hash_files(
    files: Vec<String>,
    root: &Path,
    section: (&str, &Value),
) -> Result<Vec<(String, std::path::PathBuf, String)>, ParamError> {
    files
        .into_iter()
        .map(|f| {
            let p = root.join(&f);
            let bytes = super::read_input_file(&p, super::MAX_INPUT_FILE_BYTES).map_err(|e| {
                // Relative data paths are read under the project root (`--root`): where
                // that is not the working directory, the path read is named too.
                let message = if Path::new(&f).is_relative()
                    && root != Path::new(".")
                    && !root.as_os_str().is_empty()
                {
                    format!(
                        "cannot read data file {f} (read as {}, under the project root): {e}",
                        p.display()
                    )
                } else {
                    format!("cannot read data file {f}: {e}")
                };
                let key = section.1.as_object().and_then(|m| {
                    m.iter()
                        .find(|(_, v)| v.as_str() == Some(f.as_str()))
                        .map(|(k, _)| format!("{}.{k}", section.0))
                });
                match key {
                    Some(key) => ParamError::new(&key, message),
                    None => ParamError::whole(message).within(section.0),
                }
            })?;
            Ok((f, p, blake3::hash(&bytes).to_hex().to_string()))
        })
        .collect()
}

/// The repeated stage kinds with their keys, for messages (`train_level: levels:
/// train.budget`).
fn repeated(registry: &dyn Registry) -> String {
    let v: Vec<String> = registry
        .kinds()
        .into_iter()
        .filter_map(|k| {
            let key = registry.stage(k)?.repeat()?;
            Some(format!("{k}, with `levels: {key}`"))
        })
        .collect();
    if v.is_empty() {
        "this registry has none".into()
    } else {
        v.join("; ")
    }
}

pub fn build(
    resolved: &Resolved,
    pipe: &PipelineSpec,
    registry: &dyn Registry,
    config_error: &dyn Fn(ParamError) -> SpecError,
    root: &Path,
) -> Result<Dag, SpecError> {
    let err = |s: &StageSpec, msg: String| SpecError {
        file: pipe.path.clone(),
        line: s.line,
        message: msg,
    };
    let entries: HashMap<&str, &StageSpec> =
        pipe.stages.iter().map(|s| (s.name.as_str(), s)).collect();
    let mut kinds: HashMap<&str, &str> = HashMap::new();
    for s in &pipe.stages {
        // `@` separates an entry's name from its level (`train_level@2`): a name holding
        // one would collide with another entry's instances.
        if s.name.is_empty() || s.name.contains('@') {
            return Err(err(
                s,
                format!(
                    "stage name `{}` must be non-empty and without `@` (instances of repeated \
                     stages are named `name@k`)",
                    s.name
                ),
            ));
        }
        // `lp predict`, `lp report` and `lp compare` find a pipeline's stages by kind.
        if let Some(first) = kinds.insert(s.uses.as_str(), s.name.as_str()) {
            return Err(err(
                s,
                format!(
                    "stage `{}` uses `{}`, as `{first}` does: a pipeline uses each stage kind \
                     once",
                    s.name, s.uses
                ),
            ));
        }
        if registry.stage(&s.uses).is_none() {
            return Err(err(
                s,
                format!(
                    "stage `{}` uses unknown stage `{}` (known: {})",
                    s.name,
                    s.uses,
                    registry.kinds().join(", ")
                ),
            ));
        }
        for n in &s.needs {
            if !entries.contains_key(n.as_str()) {
                return Err(err(
                    s,
                    format!(
                        "stage `{}` needs `{n}`, which the pipeline does not define",
                        s.name
                    ),
                ));
            }
        }
    }
    cycle_check(pipe)?;
    for s in &pipe.stages {
        let imp = registry.stage(&s.uses).expect("checked above");
        match (&s.levels, imp.repeat()) {
            (None, None) => {}
            (Some(key), Some(want)) if key == want => {}
            (Some(key), Some(want)) => {
                return Err(err(
                    s,
                    format!(
                        "stage `{}` ({}): `levels: {key}`, but {} has one instance per \
                         `{want}` (write `levels: {want}`)",
                        s.name, s.uses, s.uses
                    ),
                ))
            }
            (None, Some(want)) => {
                return Err(err(
                    s,
                    format!(
                        "stage `{}` ({}) needs `levels: {want}` (one instance per level)",
                        s.name, s.uses
                    ),
                ))
            }
            (Some(key), None) => {
                return Err(err(
                    s,
                    format!(
                        "stage `{}` ({}) is computed once: `levels: {key}` is only for a \
                         repeated stage ({})",
                        s.name,
                        s.uses,
                        repeated(registry)
                    ),
                ))
            }
        }
        let mut have: Vec<&str> = s
            .needs
            .iter()
            .map(|n| entries[n.as_str()].uses.as_str())
            .collect();
        have.sort();
        have.dedup();
        let mut want: Vec<&str> = imp.inputs().to_vec();
        want.sort();
        if have != want {
            return Err(err(
                s,
                format!(
                    "stage `{}` ({}) needs exactly the stages of kinds [{}], the pipeline gives [{}]",
                    s.name,
                    s.uses,
                    want.join(", "),
                    have.join(", ")
                ),
            ));
        }
    }

    // Expand repeated entries into instances.
    let mut counts: HashMap<&str, usize> = HashMap::new();
    for s in &pipe.stages {
        let n = match &s.levels {
            None => 1,
            Some(key) => {
                let v = lookup(&resolved.sections, key).ok_or_else(|| {
                    err(
                        s,
                        format!(
                            "stage `{}`: levels key `{key}` is not a config param",
                            s.name
                        ),
                    )
                })?;
                let k = v
                    .as_u64()
                    .filter(|&k| (1..=MAX_LEVELS).contains(&k))
                    .ok_or_else(|| {
                        err(
                            s,
                            format!(
                                "stage `{}`: `{key}` must be an integer in 1..={MAX_LEVELS}, found {v}",
                                s.name
                            ),
                        )
                    })?;
                k as usize
            }
        };
        counts.insert(&s.name, n);
    }

    // Topological order over entries (already acyclic), then instances.
    let mut order: Vec<&StageSpec> = Vec::new();
    let mut placed: HashMap<&str, bool> = HashMap::new();
    while order.len() < pipe.stages.len() {
        for s in &pipe.stages {
            if placed.contains_key(s.name.as_str()) {
                continue;
            }
            if s.needs.iter().all(|n| placed.contains_key(n.as_str())) {
                placed.insert(&s.name, true);
                order.push(s);
            }
        }
    }

    let mut nodes: Vec<Node> = Vec::new();
    let mut index: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for s in order {
        let imp = registry.stage(&s.uses).expect("checked above");
        let n = counts[s.name.as_str()];
        for k in 1..=n {
            let level = s.levels.as_ref().map(|_| k);
            let instance = match level {
                Some(k) => format!("{}@{k}", s.name),
                None => s.name.clone(),
            };
            let mut inputs = Vec::new();
            for need in &s.needs {
                inputs.extend(index[need.as_str()].iter().copied());
            }
            let mut key_inputs = inputs.clone();
            if level.is_some() {
                let earlier = index.get(&s.name).map(Vec::as_slice).unwrap_or_default();
                inputs.extend(earlier.iter().copied());
                key_inputs.extend(earlier.last().copied());
            }
            let mut params = imp.params(resolved, level);
            let section = resolved.section(&s.uses);
            let files = imp
                .files(resolved)
                .map_err(|e| ParamError::whole(e).within(&s.uses))
                .and_then(|f| hash_files(f, root, (&s.uses, &section)))
                .map_err(config_error)?;
            if !files.is_empty() {
                // Content, not path: moving a dataset does not invalidate its artifacts.
                params["data_files"] = Value::Array(files.iter().map(|f| json!(f.2)).collect());
            }
            let version = imp.version(resolved);
            let key = CacheKey {
                stage: &s.uses,
                version,
                params: &params,
                inputs: key_inputs
                    .iter()
                    .map(|&i| (nodes[i].instance.as_str(), nodes[i].key.as_str()))
                    .collect(),
            }
            .hash();
            index.entry(s.name.clone()).or_default().push(nodes.len());
            nodes.push(Node {
                instance,
                entry: s.name.clone(),
                kind: s.uses.clone(),
                level,
                version,
                params,
                inputs,
                key_inputs,
                files,
                key,
            });
        }
    }
    Ok(Dag {
        nodes,
        resolved: resolved.clone(),
    })
}

/// Finds the pipeline file a config names: `<root>/pipelines/<name>.yaml`, else the
/// nearest `pipelines/<name>.yaml` above the config file; a value ending in
/// `.yaml` is a path relative to the config file.
pub fn find_pipeline(cfg: &Config, root: &Path) -> Result<std::path::PathBuf, SpecError> {
    let name = &cfg.pipeline;
    if name.ends_with(".yaml") || name.ends_with(".yml") {
        let p = cfg.path.parent().unwrap_or(Path::new(".")).join(name);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(cfg.error_at(
                &["pipeline"],
                format!("pipeline file {} does not exist", p.display()),
            ))
        };
    }
    // A name is one file name under pipelines/; a path is written with its extension.
    if name.is_empty() || name.starts_with('.') || name.contains(['/', '\\']) {
        return Err(cfg.error_at(
            &["pipeline"],
            format!(
                "pipeline `{name}` is not a pipeline name (one file name under pipelines/, \
                 without `.yaml`); for a file elsewhere give its path, ending in .yaml, \
                 relative to the config"
            ),
        ));
    }
    let file = format!("{name}.yaml");
    let mut candidates = vec![root.join("pipelines").join(&file)];
    let abs = std::fs::canonicalize(&cfg.path).unwrap_or_else(|_| cfg.path.clone());
    let mut dir = abs.parent();
    while let Some(d) = dir {
        candidates.push(d.join("pipelines").join(&file));
        dir = d.parent();
    }
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| {
            cfg.error_at(
                &["pipeline"],
                format!(
                    "pipeline `{name}` not found (looked for {})",
                    candidates[0].display()
                ),
            )
        })
}
