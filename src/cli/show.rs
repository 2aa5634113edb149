//! `lp show`: an artifact's provenance, schema and first rows (read with polars,
//! the same way a user would inspect it).

use polars::prelude::{ParquetReader, SerReader};

use lp::pipeline::store::Store;

use super::progress::short;
use super::{failed, usage, Failure};

pub fn key_from_prefix(store: &Store, prefix: &str) -> Result<String, Failure> {
    if prefix.len() < 4 || !prefix.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(usage(format!(
            "`{prefix}` is not a stage of the config (pass --config CONFIG) nor a key prefix (4+ hex digits)"
        )));
    }
    let keys = store.find_prefix(prefix).map_err(failed)?;
    match keys.as_slice() {
        [k] => Ok(k.clone()),
        [] => Err(usage(format!(
            "no artifact has a key starting with {prefix}"
        ))),
        many => Err(usage(format!(
            "key prefix {prefix} is ambiguous ({} artifacts)",
            many.len()
        ))),
    }
}

pub fn show(store: &Store, key: &str, table: Option<&str>, rows: usize) -> Result<(), Failure> {
    if !store.exists(key) {
        return Err(usage(format!(
            "artifact {} is not computed yet (run `lp run` first)",
            short(key)
        )));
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
