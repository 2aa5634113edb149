//! Configs and pipelines: YAML in, a checked, fully defaulted description out.
//!
//! A config (`configs/<case>.yaml`) names a domain and a pipeline and holds the
//! params, grouped by stage (`sample.*`, `library.*`, ..., `report.*`) plus the
//! top-level `name` and `seed`. `--set key=value` overrides are applied to the
//! parsed tree before anything is typed, so a value from the command line gets
//! exactly the checks a value from the file gets. Every error names the file and,
//! where the text allows, the line and column of the offending key.

use std::fmt;
use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::params::{kind, ParamError};

const TOP_LEVEL: &[&str] = &["name", "seed", "domain", "pipeline"];

/// Configs and pipelines are small files: anything larger is refused before the
/// YAML parser sees it, as is nesting deeper than [`MAX_DEPTH`] (a parser's time
/// on deeply nested flow collections grows faster than linearly).
pub const MAX_SOURCE_BYTES: usize = 1 << 20;
pub const MAX_DEPTH: usize = 64;

/// A config error: what, where (file, optional line:column), and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    pub file: PathBuf,
    pub line: Option<(usize, usize)>,
    pub message: String,
}

impl SpecError {
    pub fn new(file: &Path, message: impl Into<String>) -> Self {
        Self {
            file: file.to_path_buf(),
            line: None,
            message: message.into(),
        }
    }

    fn at(mut self, line: Option<(usize, usize)>) -> Self {
        self.line = line;
        self
    }
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some((l, c)) => write!(f, "{}:{l}:{c}: {}", self.file.display(), self.message),
            None => write!(f, "{}: {}", self.file.display(), self.message),
        }
    }
}

impl std::error::Error for SpecError {}

/// Finds the line and column of a dotted key in block-style YAML source.
/// Returns the deepest prefix of the path that was found (a flow mapping such as
/// `train: {lambdas: [1]}` resolves to the `train:` line).
pub fn locate(source: &str, path: &[&str]) -> Option<(usize, usize)> {
    let mut found = None;
    let mut parent_indent: isize = -1;
    let mut start = 0usize;
    let lines: Vec<&str> = source.lines().collect();
    'segments: for seg in path {
        let mut i = start;
        while i < lines.len() {
            let line = lines[i];
            let trimmed = line.trim_start();
            let indent = (line.len() - trimmed.len()) as isize;
            if trimmed.is_empty() || trimmed.starts_with('#') {
                i += 1;
                continue;
            }
            if indent <= parent_indent {
                break;
            }
            let key = trimmed.trim_start_matches("- ");
            if let Some(rest) = key.strip_prefix(seg) {
                if rest.trim_start().starts_with(':') {
                    found = Some((i + 1, indent as usize + 1));
                    parent_indent = indent;
                    start = i + 1;
                    continue 'segments;
                }
            }
            i += 1;
        }
        break;
    }
    found
}

/// Refuses a source that is too large or nests too deeply, with the place.
fn precheck(source: &str) -> Result<(), (String, Option<(usize, usize)>)> {
    if source.len() > MAX_SOURCE_BYTES {
        return Err((
            format!(
                "{} bytes: larger than the {} MiB a config or pipeline may be",
                source.len(),
                MAX_SOURCE_BYTES >> 20
            ),
            None,
        ));
    }
    let too_deep = |line: usize, col: usize| {
        Err((
            format!("nested deeper than {MAX_DEPTH} levels"),
            Some((line, col)),
        ))
    };
    let mut flow = 0usize;
    let mut blocks: Vec<usize> = Vec::new();
    for (i, line) in source.lines().enumerate() {
        let trimmed = line.trim_start_matches(' ');
        if flow == 0 && !trimmed.is_empty() && !trimmed.starts_with('#') {
            let mut indent = line.len() - trimmed.len();
            while blocks.last().is_some_and(|&b| b >= indent) {
                blocks.pop();
            }
            blocks.push(indent);
            // `- - - x` opens one level per dash.
            let mut rest = trimmed;
            while let Some(r) = rest.strip_prefix("- ") {
                indent += 2;
                blocks.push(indent);
                rest = r.trim_start_matches(' ');
            }
            if blocks.len() > MAX_DEPTH {
                return too_deep(i + 1, indent + 1);
            }
        }
        let (mut single, mut double, mut prev) = (false, false, ' ');
        for (col, ch) in line.chars().enumerate() {
            match ch {
                '\'' if !double => single = !single,
                '"' if !single && prev != '\\' => double = !double,
                '#' if !single && !double && prev.is_whitespace() => break,
                '[' | '{' if !single && !double => {
                    flow += 1;
                    if flow + blocks.len() > MAX_DEPTH {
                        return too_deep(i + 1, col + 1);
                    }
                }
                ']' | '}' if !single && !double => flow = flow.saturating_sub(1),
                _ => {}
            }
            prev = ch;
        }
    }
    Ok(())
}

/// The first key that repeats within one block mapping: (line, column, key).
/// serde's YAML error for a duplicate key points at the mapping, not at the key.
fn find_duplicate_key(source: &str) -> Option<(usize, usize, String)> {
    let mut levels: Vec<(usize, std::collections::HashSet<String>)> = Vec::new();
    let mut scalar_indent: Option<usize> = None;
    for (i, line) in source.lines().enumerate() {
        let trimmed = line.trim_start_matches(' ');
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let mut indent = line.len() - trimmed.len();
        if let Some(s) = scalar_indent {
            if indent > s {
                continue; // inside a block scalar (`key: |`)
            }
            scalar_indent = None;
        }
        let mut content = trimmed;
        while let Some(r) = content.strip_prefix("- ") {
            let item = indent + 2 + (r.len() - r.trim_start_matches(' ').len());
            while levels.last().is_some_and(|l| l.0 >= item) {
                levels.pop();
            }
            levels.push((item, Default::default()));
            indent = item;
            content = r.trim_start_matches(' ');
        }
        let Some(colon) = content.find(':') else {
            continue;
        };
        let after = &content[colon + 1..];
        if !(after.is_empty() || after.starts_with(' ')) || content.starts_with(['[', '{']) {
            continue;
        }
        let key = content[..colon]
            .trim()
            .trim_matches(['"', '\''])
            .to_string();
        while levels.last().is_some_and(|l| l.0 > indent) {
            levels.pop();
        }
        if levels.last().is_none_or(|l| l.0 < indent) {
            levels.push((indent, Default::default()));
        }
        let set = &mut levels.last_mut().expect("pushed above").1;
        if !set.insert(key.clone()) {
            return Some((i + 1, indent + 1, key));
        }
        let value = after.trim();
        if value.starts_with('|') || value.starts_with('>') {
            scalar_indent = Some(indent);
        }
    }
    None
}

/// Parses YAML source into JSON values, with errors placed in the file.
fn parse_yaml(path: &Path, source: &str) -> Result<Value, SpecError> {
    precheck(source).map_err(|(m, at)| SpecError::new(path, m).at(at))?;
    let yaml = read_yaml(source).map_err(|(m, at)| SpecError::new(path, m).at(at))?;
    to_json(yaml, &mut Vec::new()).map_err(|(at, e)| {
        if at.is_empty() {
            return SpecError::new(path, e);
        }
        // The line of the innermost key before any list item (`locate` reads keys only).
        let keys: Vec<&str> = at
            .iter()
            .map_while(|step| match step {
                PathStep::Key(k) => Some(k.as_str()),
                PathStep::Item(_) => None,
            })
            .collect();
        SpecError::new(path, format!("{}: {e}", KeyPath(&at))).at(locate(source, &keys))
    })
}

/// The YAML document of `source`, or the message and place of its syntax error.
fn read_yaml(source: &str) -> Result<serde_yaml_ng::Value, (String, Option<(usize, usize)>)> {
    serde_yaml_ng::from_str(source).map_err(|e| {
        let msg = e.to_string();
        if msg.contains("duplicate") {
            if let Some((l, c, key)) = find_duplicate_key(source) {
                return (format!("duplicate key `{key}`"), Some((l, c)));
            }
        }
        let loc = e.location().map(|l| (l.line(), l.column()));
        if msg.contains("u128") || msg.contains("i128") {
            // The parser's words for an integer beyond 64 bits; its message starts with
            // the key's path when it has one (`sample.n_train: invalid type: ...`).
            let at = msg
                .split_once(": invalid")
                .map(|(k, _)| format!("{k}: "))
                .unwrap_or_default();
            return (
                format!("{at}a number too large: integers must be from -2^63 to 2^64 - 1"),
                loc,
            );
        }
        (format!("malformed YAML: {e}"), loc)
    })
}

/// One step of the path to a value inside a YAML document.
#[derive(Clone, Debug)]
enum PathStep {
    /// A mapping's key.
    Key(String),
    /// A list's item, from 0.
    Item(usize),
}

/// A value's path as written in messages, list items counted from 1 as elsewhere in
/// lp's messages: `train.lambdas: item 2`, `library.planners: item 2: range`.
struct KeyPath<'a>(&'a [PathStep]);

impl fmt::Display for KeyPath<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, step) in self.0.iter().enumerate() {
            // Keys of nested mappings join with `.`, anything after a list item with `: `.
            let sep = match (i, step) {
                (0, _) => "",
                (_, PathStep::Key(_)) if matches!(self.0[i - 1], PathStep::Key(_)) => ".",
                _ => ": ",
            };
            match step {
                PathStep::Key(k) => write!(f, "{sep}{k}")?,
                PathStep::Item(index) => write!(f, "{sep}item {}", index + 1)?,
            }
        }
        Ok(())
    }
}

/// A `--set key=value` override; the value is parsed as YAML (`[0.1, 1]`, `50`, `hinge`).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub path: Vec<String>,
    pub value: Value,
    pub raw: String,
}

/// The dotted key of a `KEY=VALUE` override, split into its segments (None without `=`).
pub fn key_path(s: &str) -> Option<Vec<String>> {
    let (k, _) = s.split_once('=')?;
    Some(split_key(k))
}

/// A dotted key (`train.lambdas`) split into its segments.
pub fn split_key(k: &str) -> Vec<String> {
    k.trim().split('.').map(|p| p.trim().to_string()).collect()
}

/// Whether two key paths overlap: one is the other, or a mapping holding it.
pub fn paths_overlap<A: AsRef<str>, B: AsRef<str>>(a: &[A], b: &[B]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.as_ref() == y.as_ref())
}

impl Override {
    pub fn parse(s: &str) -> Result<Override, String> {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| format!("--set {}: expected KEY=VALUE", shorten(s)))?;
        let (s, v_shown) = (&shorten(s), shorten(v));
        let path = split_key(k);
        if path.iter().any(|p| p.is_empty()) {
            return Err(format!("--set {s}: empty key segment in `{k}`"));
        }
        let bad = |m: String| format!("--set {s}: value `{v_shown}` is not valid YAML: {m}");
        precheck(v).map_err(|(m, _)| bad(m))?;
        let yaml = read_yaml(v).map_err(|(m, _)| bad(m))?;
        // Valid YAML whose value lp does not take: placed under the override's key.
        let mut at: Vec<PathStep> = path.iter().cloned().map(PathStep::Key).collect();
        let value = to_json(yaml, &mut at).map_err(|(at, e)| {
            format!(
                "--set {s}: value `{v_shown}` is not accepted: {}: {e}",
                KeyPath(&at)
            )
        })?;
        Ok(Override {
            path,
            value,
            raw: s.to_string(),
        })
    }
}

/// A user's text, cut to a length that fits in a message.
fn shorten(s: &str) -> String {
    const MAX: usize = 60;
    if s.chars().count() <= MAX {
        s.to_string()
    } else {
        let head: String = s.chars().take(MAX).collect();
        format!("{head}... ({} characters)", s.chars().count())
    }
}

/// A YAML mapping key as text (a string, a number or a boolean as written), or what it
/// is instead (`null`, `a list`, `a mapping`, `tagged !x`).
pub(crate) fn yaml_key(k: &serde_yaml_ng::Value) -> Result<String, String> {
    use serde_yaml_ng::Value as Y;
    match k {
        Y::String(s) => Ok(s.clone()),
        Y::Number(n) => Ok(n.to_string()),
        Y::Bool(b) => Ok(b.to_string()),
        Y::Null => Err("null".into()),
        Y::Sequence(_) => Err("a list".into()),
        Y::Mapping(_) => Err("a mapping".into()),
        Y::Tagged(t) => Err(format!("tagged {}", t.tag)),
    }
}

/// Converts YAML to JSON values (params are JSON-shaped: string keys, no tags), with the
/// path to the offending value on error (`path` is the path to `v` on entry, restored on
/// success).
fn to_json(
    v: serde_yaml_ng::Value,
    path: &mut Vec<PathStep>,
) -> Result<Value, (Vec<PathStep>, String)> {
    use serde_yaml_ng::Value as Y;
    let fail = |path: &Vec<PathStep>, e: String| (path.clone(), e);
    Ok(match v {
        Y::Null => Value::Null,
        Y::Bool(b) => Value::Bool(b),
        Y::Number(n) => {
            if let Some(i) = n.as_u64() {
                Value::from(i)
            } else if let Some(i) = n.as_i64() {
                Value::from(i)
            } else {
                let f = n.as_f64().unwrap_or(f64::NAN);
                serde_json::Number::from_f64(f)
                    .map(Value::Number)
                    .ok_or_else(|| fail(path, format!("number {f} is not finite")))?
            }
        }
        Y::String(s) => Value::String(s),
        Y::Sequence(s) => {
            let mut out = Vec::with_capacity(s.len());
            for (index, v) in s.into_iter().enumerate() {
                path.push(PathStep::Item(index));
                out.push(to_json(v, path)?);
                path.pop();
            }
            Value::Array(out)
        }
        Y::Mapping(m) => {
            let mut out = Map::new();
            for (k, v) in m {
                let key = yaml_key(&k).map_err(|what| {
                    fail(
                        path,
                        format!("a mapping key is {what}; keys must be plain names"),
                    )
                })?;
                path.push(PathStep::Key(key.clone()));
                let value = to_json(v, path)?;
                path.pop();
                out.insert(key, value);
            }
            Value::Object(out)
        }
        Y::Tagged(t) => return Err(fail(path, format!("YAML tag {} is not supported", t.tag))),
    })
}

/// A parsed config: its file, source text, and the param tree after overrides.
#[derive(Debug, Clone)]
pub struct Config {
    pub path: PathBuf,
    pub source: String,
    pub name: String,
    pub seed: u64,
    pub domain: String,
    pub pipeline: String,
    /// Each section's raw (not yet defaulted) params, after overrides.
    pub sections: Map<String, Value>,
    /// Keys that came from `--set`, to word errors about them.
    pub overridden: Vec<Vec<String>>,
}

impl Config {
    /// Location of a dotted key in the file, if it is there.
    pub fn locate(&self, path: &[&str]) -> Option<(usize, usize)> {
        locate(&self.source, path)
    }

    /// A param error, placed at its key's line (or worded for `--set` when the
    /// key, or a mapping holding it, came from there).
    pub fn param_error(&self, e: &ParamError) -> SpecError {
        let from_set = self.overridden.iter().any(|o| {
            let n = o.len().min(e.path.len());
            n > 0 && o[..n] == e.path[..n]
        });
        if from_set {
            return SpecError::new(&self.path, format!("--set {e}"));
        }
        let path: Vec<&str> = e.path.iter().map(String::as_str).collect();
        SpecError::new(&self.path, e.to_string()).at(self.locate(&path))
    }

    /// An error about `section.key...`: worded for `--set` when the key came from there.
    pub fn error_at(&self, path: &[&str], message: impl Into<String>) -> SpecError {
        let message = message.into();
        if self
            .overridden
            .iter()
            .any(|o| o.iter().map(String::as_str).eq(path.iter().copied()))
        {
            return SpecError::new(&self.path, format!("--set {}: {message}", path.join(".")));
        }
        let place = self.locate(path);
        // A key the file does not have, made by a `--set` of a key inside it
        // (`--set nonexistent.key=5`): that override is what to fix.
        if place.is_none() {
            let inside = self
                .overridden
                .iter()
                .find(|o| o.len() > path.len() && paths_overlap(o, path));
            if let Some(o) = inside {
                return SpecError::new(&self.path, format!("--set {}: {message}", o.join(".")));
            }
        }
        SpecError::new(&self.path, message).at(place)
    }

    /// The raw params of a section (an empty map when absent).
    pub fn section(&self, name: &str) -> Value {
        self.sections
            .get(name)
            .cloned()
            .unwrap_or_else(|| Value::Object(Map::new()))
    }

    /// Reads and parses a config; `sections` are the param sections it may hold
    /// (the registry's).
    pub fn load(
        path: &Path,
        overrides: &[Override],
        sections: &[&str],
    ) -> Result<Config, SpecError> {
        let source = read_source(path, "config")?;
        Config::parse(path, source, overrides, sections)
    }

    pub fn parse(
        path: &Path,
        source: String,
        overrides: &[Override],
        sections: &[&str],
    ) -> Result<Config, SpecError> {
        let mut tree = match parse_yaml(path, &source)? {
            Value::Object(m) => m,
            Value::Null => Map::new(),
            other => {
                return Err(SpecError::new(
                    path,
                    format!("a config is a mapping of keys, found {}", kind(&other)),
                ))
            }
        };
        // Two overrides of one key, or of a key and a mapping holding it, would depend on
        // their order (the later one silently wins, or replaces the earlier's section).
        for (i, o) in overrides.iter().enumerate() {
            // (The same flag twice, value and all, says one thing: allowed.)
            if let Some(e) = overrides[..i].iter().find(|e| {
                paths_overlap(&e.path, &o.path) && !(e.path == o.path && e.value == o.value)
            }) {
                let (a, b) = (e.path.join("."), o.path.join("."));
                let why = if a == b {
                    format!(
                        "--set {a} is given twice (`{}` and `{}`); give it once",
                        e.raw, o.raw
                    )
                } else {
                    format!(
                        "--set {a} and --set {b} overlap (one sets a mapping holding the other); \
                         set the keys inside it one by one"
                    )
                };
                return Err(SpecError::new(path, why));
            }
        }
        // Overrides go into the tree first, so they get the same checks as the file.
        for o in overrides {
            set_path(&mut tree, &o.path, o.value.clone())
                .map_err(|e| SpecError::new(path, format!("--set {}: {e}", o.raw)))?;
        }
        let mut cfg = Config {
            path: path.to_path_buf(),
            source,
            name: String::new(),
            seed: 0,
            domain: String::new(),
            pipeline: "list_prediction".into(),
            sections: Map::new(),
            overridden: overrides.iter().map(|o| o.path.clone()).collect(),
        };
        for (k, v) in tree {
            match k.as_str() {
                "name" => match v {
                    Value::String(s) => cfg.name = s,
                    other => {
                        return Err(cfg.error_at(
                            &["name"],
                            format!("`name` must be a string, found {}", kind(&other)),
                        ))
                    }
                },
                "seed" => {
                    cfg.seed = v.as_u64().ok_or_else(|| {
                        cfg.error_at(
                            &["seed"],
                            format!("`seed` must be a non-negative integer, found {v}"),
                        )
                    })?
                }
                "domain" => match v {
                    Value::String(s) => cfg.domain = s,
                    other => {
                        return Err(cfg.error_at(
                            &["domain"],
                            format!("`domain` must be a string, found {}", kind(&other)),
                        ))
                    }
                },
                "pipeline" => match v {
                    Value::String(s) => cfg.pipeline = s,
                    other => {
                        return Err(cfg.error_at(
                            &["pipeline"],
                            format!("`pipeline` must be a string, found {}", kind(&other)),
                        ))
                    }
                },
                s if sections.contains(&s) => match v {
                    Value::Object(_) => {
                        cfg.sections.insert(k, v);
                    }
                    Value::Null => {
                        cfg.sections.insert(k, Value::Object(Map::new()));
                    }
                    other => {
                        return Err(cfg.error_at(
                            &[s],
                            format!("`{s}` must be a mapping of params, found {}", kind(&other)),
                        ))
                    }
                },
                _ => {
                    let mut all: Vec<&str> = TOP_LEVEL.to_vec();
                    all.extend(sections);
                    return Err(cfg.error_at(
                        &[k.as_str()],
                        format!("unknown key `{k}` (expected one of: {})", all.join(", ")),
                    ));
                }
            }
        }
        if cfg.domain.is_empty() {
            return Err(SpecError::new(path, "missing key `domain`"));
        }
        if cfg.name.is_empty() {
            cfg.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "config".into());
        }
        check_name(&cfg.name).map_err(|e| cfg.error_at(&["name"], e))?;
        Ok(cfg)
    }
}

/// The longest `name` (it names a folder and a file, and sweeps add to it).
pub const MAX_NAME_CHARS: usize = 100;

/// `name` becomes a directory under `reports/` and a file under `artifacts/runs/`:
/// it must be one plain path component.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.chars().count() > MAX_NAME_CHARS {
        let shown: String = name.chars().take(40).collect();
        return Err(format!(
            "`name` {shown:?}... is {} characters long; a name may have at most {MAX_NAME_CHARS} \
             (a config without `name` is named after its file)",
            name.chars().count()
        ));
    }
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.');
    if ok && name.ends_with(".sweep") {
        Err(format!(
            "`name` {name:?} ends in `.sweep`, which is kept for sweeps' reports \
             (`lp run CONFIG --sweep ...` writes reports/<name>.sweep/; a config without \
             `name` is named after its file)"
        ))
    } else if ok {
        Ok(())
    } else {
        Err(format!(
            "`name` {name:?} must be a plain name (letters, digits, `-`, `_`, `.`; not starting with `.`): \
             it names reports/<name>/ and nothing may be written outside reports/ and artifacts/"
        ))
    }
}

fn set_path(tree: &mut Map<String, Value>, path: &[String], value: Value) -> Result<(), String> {
    let (last, parents) = path.split_last().expect("override paths are non-empty");
    let mut cur = tree;
    for p in parents {
        let entry = cur
            .entry(p.clone())
            .or_insert_with(|| Value::Object(Map::new()));
        if entry.is_null() {
            *entry = Value::Object(Map::new());
        }
        cur = entry
            .as_object_mut()
            .ok_or_else(|| format!("`{p}` is not a mapping, cannot set a key inside it"))?;
    }
    cur.insert(last.clone(), value);
    Ok(())
}

/// Reads a config or pipeline file, refusing one too large before reading it.
fn read_source(path: &Path, what: &str) -> Result<String, SpecError> {
    use super::InputFileError as E;
    let bytes = super::read_input_file(path, MAX_SOURCE_BYTES as u64).map_err(|e| {
        let why = match e {
            E::Io(e) => format!("cannot read {what}: {e}"),
            E::NotAFile => format!("cannot read {what}: not a file"),
            E::TooLarge { bytes, max } => format!(
                "{bytes} bytes: larger than the {} MiB a {what} may be",
                max >> 20
            ),
        };
        SpecError::new(path, why)
    })?;
    let text = String::from_utf8(bytes)
        .map_err(|e| SpecError::new(path, format!("cannot read {what}: not UTF-8 text ({e})")))?;
    Ok(super::strip_bom(&text).to_string())
}

/// Serialises JSON with object keys sorted at every level: the canonical form the
/// cache key hashes (independent of insertion order and of serde_json features).
pub fn canonical_json(v: &Value) -> String {
    fn write(v: &Value, out: &mut String) {
        match v {
            Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                out.push('{');
                for (i, k) in keys.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push_str(&Value::String((*k).clone()).to_string());
                    out.push(':');
                    write(&m[*k], out);
                }
                out.push('}');
            }
            Value::Array(a) => {
                out.push('[');
                for (i, x) in a.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    write(x, out);
                }
                out.push(']');
            }
            other => out.push_str(&other.to_string()),
        }
    }
    let mut s = String::new();
    write(v, &mut s);
    s
}

/// One stage entry of a pipeline file.
#[derive(Debug, Clone, PartialEq)]
pub struct StageSpec {
    /// The entry's name in the pipeline (`costs`, `train_level`).
    pub name: String,
    /// The stage implementation it runs (defaults to `name`).
    pub uses: String,
    pub needs: Vec<String>,
    /// For repeated stages: the dotted config key giving the number of instances
    /// (`train.budget`); instance k also needs instances 1..k-1.
    pub levels: Option<String>,
    pub line: Option<(usize, usize)>,
}

/// A pipeline file: named stage entries, in file order.
#[derive(Debug, Clone)]
pub struct PipelineSpec {
    pub path: PathBuf,
    pub stages: Vec<StageSpec>,
}

impl PipelineSpec {
    pub fn load(path: &Path) -> Result<PipelineSpec, SpecError> {
        let source = read_source(path, "pipeline")?;
        Self::parse(path, &source)
    }

    pub fn parse(path: &Path, source: &str) -> Result<PipelineSpec, SpecError> {
        let tree = parse_yaml(path, source)?;
        let err = |keys: &[&str], msg: String| SpecError::new(path, msg).at(locate(source, keys));
        let top = tree
            .as_object()
            .ok_or_else(|| SpecError::new(path, "a pipeline is a mapping with key `stages`"))?;
        for k in top.keys() {
            if k != "stages" && k != "description" {
                return Err(err(
                    &[k],
                    format!("unknown key `{k}` (expected `stages`, `description`)"),
                ));
            }
        }
        if let Some(d) = top
            .get("description")
            .filter(|d| !(d.is_string() || d.is_null()))
        {
            return Err(err(
                &["description"],
                format!("`description` must be a string, found {}", kind(d)),
            ));
        }
        let stages = top
            .get("stages")
            .and_then(Value::as_object)
            .ok_or_else(|| {
                err(
                    &["stages"],
                    "`stages` must be a mapping of stage entries".into(),
                )
            })?;
        if stages.is_empty() {
            return Err(err(
                &["stages"],
                "`stages` is empty: a pipeline runs at least one stage".into(),
            ));
        }
        let mut out = Vec::new();
        for (name, entry) in stages {
            let entry = match entry {
                Value::Null => Map::new(),
                Value::Object(m) => m.clone(),
                _ => {
                    return Err(err(
                        &["stages", name],
                        format!("stage `{name}` must be a mapping"),
                    ))
                }
            };
            let mut spec = StageSpec {
                name: name.clone(),
                uses: name.clone(),
                needs: Vec::new(),
                levels: None,
                line: locate(source, &["stages", name]),
            };
            for (k, v) in entry {
                match (k.as_str(), v) {
                    ("uses", Value::String(s)) => spec.uses = s,
                    ("levels", Value::String(s)) => spec.levels = Some(s),
                    ("needs", Value::Array(a)) => {
                        for x in a {
                            match x {
                                Value::String(s) if spec.needs.contains(&s) => {
                                    return Err(err(
                                        &["stages", name, "needs"],
                                        format!("stage `{name}`: needs `{s}` twice"),
                                    ))
                                }
                                Value::String(s) => spec.needs.push(s),
                                other => {
                                    return Err(err(
                                        &["stages", name, "needs"],
                                        format!("stage `{name}`: needs entries are stage names, found {other}"),
                                    ))
                                }
                            }
                        }
                    }
                    ("uses" | "levels" | "needs", other) => {
                        return Err(err(
                            &["stages", name, &k],
                            format!(
                                "stage `{name}`: `{k}` has the wrong type ({})",
                                kind(&other)
                            ),
                        ))
                    }
                    _ => {
                        return Err(err(
                            &["stages", name, &k],
                            format!(
                                "stage `{name}`: unknown key `{k}` (expected uses, needs, levels)"
                            ),
                        ))
                    }
                }
            }
            out.push(spec);
        }
        Ok(PipelineSpec {
            path: path.to_path_buf(),
            stages: out,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SECTIONS: &[&str] = &["sample", "train"];

    const SRC: &str = "name: demo\nseed: 3\ndomain: synthetic\nsample:\n  n_train: 10\n  # note\n  n_test: 5\ntrain:\n  lambdas: [1, 2]\n";

    #[test]
    fn locate_finds_nested_keys() {
        assert_eq!(locate(SRC, &["sample", "n_test"]), Some((7, 3)));
        assert_eq!(locate(SRC, &["train", "lambdas"]), Some((9, 3)));
        assert_eq!(locate(SRC, &["seed"]), Some((2, 1)));
        // A key that is not inside `sample` resolves to `sample` itself.
        assert_eq!(locate(SRC, &["sample", "lambdas"]), Some((4, 1)));
    }

    #[test]
    fn overrides_and_errors() {
        let p = Path::new("configs/demo.yaml");
        let o = Override::parse("train.lambdas=[0.1,1]").unwrap();
        let cfg = Config::parse(p, SRC.into(), &[o], SECTIONS).unwrap();
        assert_eq!(cfg.section("train")["lambdas"], serde_json::json!([0.1, 1]));
        assert_eq!(cfg.seed, 3);

        let e = Config::parse(p, "domain: x\nbogus: 1\n".into(), &[], SECTIONS).unwrap_err();
        assert_eq!(e.line, Some((2, 1)));
        assert!(e.to_string().contains("unknown key `bogus`"));

        let e = Config::parse(p, "domain: x\nseed: -4\n".into(), &[], SECTIONS).unwrap_err();
        assert!(e.to_string().contains("configs/demo.yaml:2:1"), "{e}");

        let e = Config::parse(p, "domain: [x\n".into(), &[], SECTIONS).unwrap_err();
        assert!(e.message.contains("malformed YAML") && e.line.is_some());

        let bad = Override::parse("name=../../x").unwrap();
        let e = Config::parse(p, SRC.into(), &[bad], SECTIONS).unwrap_err();
        assert!(e.to_string().contains("--set name"), "{e}");
        assert!(Override::parse("novalue").is_err());

        // An unknown section made by a deeper --set is worded for that --set.
        let deep = Override::parse("nonexistent.key=5").unwrap();
        let e = Config::parse(p, SRC.into(), &[deep], SECTIONS).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("configs/demo.yaml: --set nonexistent.key: unknown key `nonexistent`"),
            "{e}"
        );
        // One key twice, or a key and a mapping holding it: order-dependent, refused.
        let with_sets = |sets: &[&str]| {
            let o: Vec<Override> = sets.iter().map(|s| Override::parse(s).unwrap()).collect();
            Config::parse(p, SRC.into(), &o, SECTIONS)
        };
        let e = with_sets(&["seed=1", "seed=2"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "configs/demo.yaml: --set seed is given twice (`seed=1` and `seed=2`); give it once"
        );
        let e = with_sets(&["train.lambdas=[1]", "train={budget: 3}"]).unwrap_err();
        assert!(
            e.to_string()
                .contains("--set train.lambdas and --set train overlap"),
            "{e}"
        );
        assert_eq!(with_sets(&["seed=1", "seed=1"]).unwrap().seed, 1);
        with_sets(&["train.lambdas=[1]", "train.budget=3"]).unwrap();
        // In the file, the file's line is named, whatever --set adds inside it.
        let inside = Override::parse("bogus.key=5").unwrap();
        let e = Config::parse(p, "domain: x\nbogus: {a: 1}\n".into(), &[inside], SECTIONS);
        let e = e.unwrap_err();
        assert_eq!(e.line, Some((2, 1)), "{e}");
    }

    #[test]
    fn deep_nesting_and_huge_sources_are_refused_fast() {
        let p = Path::new("c.yaml");
        let deep = format!(
            "domain: x\nsample: {}{}\n",
            "[".repeat(100_000),
            "]".repeat(100_000)
        );
        let t0 = std::time::Instant::now();
        let e = Config::parse(p, deep, &[], SECTIONS).unwrap_err();
        assert!(e.message.contains("nested deeper than 64"), "{e}");
        assert_eq!(e.line, Some((2, 72)));
        // Far below the 41 s the parser took on this input (a bound, not a benchmark).
        assert!(t0.elapsed().as_secs() < 5);
        let mut block = String::from("domain: x\n");
        for d in 0..70 {
            block.push_str(&format!("{}k{d}:\n", " ".repeat(d)));
        }
        let e = Config::parse(p, block, &[], SECTIONS).unwrap_err();
        assert!(e.message.contains("nested deeper"), "{e}");
        // 64 levels of flow nesting are fine.
        let ok = format!("x: {}1{}\n", "[".repeat(60), "]".repeat(60));
        assert!(precheck(&ok).is_ok());
        // Brackets inside quotes and comments do not count.
        assert!(precheck(&format!("x: '{}' # {}\n", "[".repeat(100), "{".repeat(100))).is_ok());
        let big = "#".repeat(MAX_SOURCE_BYTES + 1);
        assert!(Config::parse(p, big, &[], SECTIONS)
            .unwrap_err()
            .message
            .contains("larger than"));
    }

    #[test]
    fn a_long_name_is_refused_with_the_rule() {
        assert!(check_name(&"a".repeat(100)).is_ok());
        let e = check_name(&"a".repeat(101)).unwrap_err();
        assert!(
            e.contains("is 101 characters long; a name may have at most 100"),
            "{e}"
        );
        assert!(check_name("ci-seeds2d.seed-3").is_ok());
        let e = check_name("ci-seeds2d.sweep").unwrap_err();
        assert!(e.contains("kept for sweeps"), "{e}");
        let e = check_name("a/b").unwrap_err();
        assert!(e.contains("must be a plain name"), "{e}");
    }

    #[test]
    fn keys_that_are_not_names_are_refused_in_words() {
        // A tagged key once came back as Rust debug text (found by tests/fuzz.rs).
        let p = Path::new("c.yaml");
        for (src, what) in [
            ("domain: x\n!x lambdas: 1\n", "tagged !x"),
            ("domain: x\n? [a, b]\n: 1\n", "a list"),
            ("domain: x\n? {a: 1}\n: 1\n", "a mapping"),
            ("domain: x\n~: 1\n", "null"),
        ] {
            let e = Config::parse(p, src.into(), &[], SECTIONS).unwrap_err();
            let want = format!("a mapping key is {what}; keys must be plain names");
            assert_eq!(e.message, want, "{src:?}");
        }
    }

    #[test]
    fn duplicate_keys_are_placed_at_their_line() {
        let p = Path::new("c.yaml");
        let src = "domain: x\nsample:\n  n_train: 1\n  n_test: 2\n  n_train: 3\n";
        let e = Config::parse(p, src.into(), &[], SECTIONS).unwrap_err();
        assert_eq!(e.line, Some((5, 3)), "{e}");
        assert!(e.message.contains("duplicate key `n_train`"), "{e}");
        // Same key names in different mappings, sequences and block scalars are fine.
        let fine = "a:\n  x: 1\nb:\n  x: 2\nc:\n  - x: 1\n  - x: 2\nd: |\n  x: 1\n  x: 1\n";
        assert_eq!(find_duplicate_key(fine), None);
        assert_eq!(
            find_duplicate_key("top: 1\nlist:\n  - a: 1\n    a: 2\n"),
            Some((4, 5, "a".into()))
        );
    }

    #[test]
    fn non_finite_and_too_large_numbers_are_placed_at_their_key() {
        let p = Path::new("c.yaml");
        let src = "domain: x\ntrain:\n  lambdas: [0.1, .nan]\n";
        let e = Config::parse(p, src.into(), &[], SECTIONS).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.yaml:3:3: train.lambdas: item 2: number NaN is not finite"
        );
        let e = Config::parse(p, "domain: x\nseed: .inf\n".into(), &[], SECTIONS).unwrap_err();
        assert_eq!(e.to_string(), "c.yaml:2:1: seed: number inf is not finite");
        // Inside a list of mappings the line is the list's (locate reads keys only).
        let src = "domain: x\ntrain:\n  grid:\n    - {x: 1}\n    - {x: .nan}\n";
        let e = Config::parse(p, src.into(), &[], SECTIONS).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.yaml:3:3: train.grid: item 2: x: number NaN is not finite"
        );
        let src = "domain: x\nsample:\n  n_train: 18446744073709551616\n";
        let e = Config::parse(p, src.into(), &[], SECTIONS).unwrap_err();
        assert_eq!(e.line.map(|l| l.0), Some(3), "{e}");
        assert_eq!(
            e.message,
            "sample.n_train: a number too large: integers must be from -2^63 to 2^64 - 1"
        );
        // An override's value: its path starts at the override's key.
        let e = Override::parse("train.lambdas=[1, .nan]").unwrap_err();
        assert_eq!(
            e,
            "--set train.lambdas=[1, .nan]: value `[1, .nan]` is not accepted: \
             train.lambdas: item 2: number NaN is not finite"
        );
        // The largest integer still parses (and is then the section's to judge).
        let src = "domain: x\nsample:\n  n_train: 18446744073709551615\n";
        assert!(Config::parse(p, src.into(), &[], SECTIONS).is_ok());
    }

    #[test]
    fn a_byte_order_mark_is_not_part_of_the_config() {
        let dir = std::env::temp_dir().join(format!("lp-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bom.yaml");
        std::fs::write(&path, b"\xef\xbb\xbfdomain: x\nseed: 3\n").unwrap();
        // Left in, the parser would read the mark as a document of its own.
        let raw = String::from_utf8(std::fs::read(&path).unwrap()).unwrap();
        assert!(Config::parse(&path, raw, &[], SECTIONS).is_err());
        let source = read_source(&path, "config").unwrap();
        assert_eq!(source, "domain: x\nseed: 3\n");
        let cfg = Config::parse(&path, source, &[], SECTIONS).unwrap();
        assert_eq!((cfg.domain.as_str(), cfg.seed), ("x", 3));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn canonical_json_sorts_keys() {
        let a: Value = serde_json::from_str(r#"{"b":1,"a":{"d":[1,2],"c":null}}"#).unwrap();
        assert_eq!(canonical_json(&a), r#"{"a":{"c":null,"d":[1,2]},"b":1}"#);
    }
}
