//! Cache keys: what identifies an artifact, hashed in one place.
//!
//! A key is blake3 over the canonical JSON (object keys sorted at every level)
//! of a [`CacheKey`]: the stage kind, its implementation version, its fully
//! defaulted params and the keys of the inputs that determine it. Keys depend
//! only on params and upstream keys, never on data, so a fully cached pipeline
//! is recognised without reading any artifact. A data file enters through its
//! content hash in the params (`data_files`), so moving a dataset does not
//! invalidate its artifacts.
//!
//! A repeated stage's level k reads levels 1..k-1, but its key names only level
//! k-1 (whose key already covers the earlier ones), so the keys of B levels cost
//! O(B) to compute, not O(B^2).

use serde::Serialize;
use serde_json::Value;

/// Everything an artifact's content depends on.
#[derive(Debug, Serialize)]
pub struct CacheKey<'a> {
    /// The stage implementation (`costs`, `train_level`).
    pub stage: &'a str,
    /// Bumped when the bytes a stage writes for the same params change.
    pub version: u32,
    /// Fully defaulted params, as the stage declares them.
    pub params: &'a Value,
    /// (instance, key) of the inputs that determine this artifact.
    pub inputs: Vec<(&'a str, &'a str)>,
}

impl CacheKey<'_> {
    /// The key: 64 hex digits.
    pub fn hash(&self) -> String {
        hash_canonical(self)
    }
}

/// What identifies one run of a config: its name and the artifacts its DAG
/// names. Two configs that share a name but differ in any param (or the same
/// config with other `--set` values) get different run ids, so each keeps its
/// own record and `lp gc` keeps the artifacts of both.
#[derive(Debug, Serialize)]
pub struct RunKey<'a> {
    pub name: &'a str,
    pub stages: Vec<(&'a str, &'a str)>,
}

impl RunKey<'_> {
    pub fn hash(&self) -> String {
        hash_canonical(self)
    }
}

fn hash_canonical<T: Serialize>(v: &T) -> String {
    let json = serde_json::to_value(v).expect("keys serialise: plain strings and JSON values");
    blake3::hash(super::spec::canonical_json(&json).as_bytes())
        .to_hex()
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_is_blake3_of_the_canonical_json() {
        let params = serde_json::json!({"b": 1, "a": [1, 2]});
        let k = CacheKey {
            stage: "costs",
            version: 2,
            params: &params,
            inputs: vec![("sample", "abc")],
        };
        // Written out by hand: sorted keys at every level, no spaces.
        let text = r#"{"inputs":[["sample","abc"]],"params":{"a":[1,2],"b":1},"stage":"costs","version":2}"#;
        assert_eq!(k.hash(), blake3::hash(text.as_bytes()).to_hex().to_string());
    }
}
