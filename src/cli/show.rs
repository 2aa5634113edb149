//! `lp show`: an artifact's provenance, schema and first rows (read with polars,
//! the same way a user would inspect it).

use polars::prelude::{ParquetReader, SerReader};

use lp::pipeline::store::{ObjectState, Store};

use super::progress::short;
use super::{failed, usage, Failure};

/// The key a `lp show` target names without a config's stage: a key prefix of 4 or more
/// hex digits (either case). `stages` are the config's instances when one was given, for
/// the message.
pub fn key_from_prefix(
    store: &Store,
    prefix: &str,
    stages: Option<&[String]>,
) -> Result<String, Failure> {
    if prefix.len() < 4 || !prefix.chars().all(|c| c.is_ascii_hexdigit()) {
        let what = match stages {
            Some(names) => format!("a stage of the config (its stages: {})", names.join(", ")),
            None => "a key prefix, and without --config CONFIG not a stage name".into(),
        };
        return Err(usage(format!(
            "`{prefix}` is not {what}; a key prefix has 4 or more hex digits"
        )));
    }
    let prefix = prefix.to_ascii_lowercase();
    let keys = store.find_prefix(&prefix).map_err(failed)?;
    match keys.as_slice() {
        [k] => Ok(k.clone()),
        [] => Err(usage(format!(
            "no artifact has a key starting with {prefix}"
        ))),
        many => {
            let shown: Vec<&str> = many.iter().take(5).map(|k| short(k)).collect();
            let more = if many.len() > 5 { ", ..." } else { "" };
            Err(usage(format!(
                "key prefix {prefix} is ambiguous ({} artifacts: {}{more}); give more digits",
                many.len(),
                shown.join(", ")
            )))
        }
    }
}

/// A shard's name as `lp show` and the manifests give it, `costs[2/8]`: the stage
/// instance, the shard index and the count.
pub fn shard_target(target: &str) -> Option<(&str, usize, usize)> {
    let (name, rest) = target.strip_suffix(']')?.split_once('[')?;
    let (i, n) = rest.split_once('/')?;
    Some((name, i.parse().ok()?, n.parse().ok()?))
}

pub fn show(store: &Store, key: &str, table: Option<&str>, rows: usize) -> Result<(), Failure> {
    match store.state(key) {
        ObjectState::Complete => {}
        ObjectState::Absent => {
            return Err(usage(format!(
                "artifact {} is not computed yet (run `lp run` first)",
                short(key)
            )))
        }
        // What `lp status` and `lp verify` call it, with what repairs it.
        ObjectState::Incomplete(why) => {
            return Err(failed(format!(
                "artifact {} is corrupt ({why}); `lp run` moves it to artifacts/corrupt/ and \
                 computes it again",
                short(key)
            )))
        }
    }
    let m = store.verify(key).map_err(failed)?;
    if let Some(name) = table {
        if !m.tables.iter().any(|t| t.name == name) {
            let names: Vec<&str> = m.tables.iter().map(|t| t.name.as_str()).collect();
            return Err(usage(format!(
                "--table {name}: {} has no such table (it has: {})",
                m.instance,
                names.join(", ")
            )));
        }
    }
    println!("artifact  {}", m.key);
    println!(
        "stage     {} ({}, version {})",
        m.instance, m.stage, m.version
    );
    println!("path      {}", store.object_dir(key).display());
    println!("lp        {}", m.lp_version);
    println!(
        "computed  in {:.2}s with {} thread(s)",
        m.wall_time_s, m.threads
    );
    println!(
        "params    {}",
        lp::pipeline::spec::canonical_json(&m.params)
    );
    for (k, v) in &m.notes {
        println!("note      {k}: {v}");
    }
    for (inst, k) in &m.inputs {
        println!("input     {inst:<16} {}", short(k));
    }
    for f in &m.files {
        println!("file      {} ({} bytes)", f.name, f.bytes);
    }
    for t in &m.tables {
        if table.is_some_and(|n| n != t.name) {
            continue;
        }
        println!();
        println!(
            "table {} ({} rows, data hash {})",
            t.name,
            t.rows,
            short(&t.data_hash)
        );
        let path = store.object_dir(key).join(&t.file);
        let file =
            std::fs::File::open(&path).map_err(|e| failed(format!("{}: {e}", path.display())))?;
        let df = ParquetReader::new(file)
            .finish()
            .map_err(|e| failed(format!("{}: {e}", path.display())))?;
        for (name, dtype) in df.schema().iter() {
            println!("  {name}: {dtype}");
        }
        println!("{}", df.head(Some(rows)));
    }
    Ok(())
}
