//! Decoding an environment file into records (`lp predict --env FILE`).
//!
//! By extension: `.yaml`/`.yml`/`.json`, one environment (a mapping) or several (a list
//! of mappings); `.csv`, a header and one record per row (a cell is a number, `true` or
//! `false`, a JSON list such as `"[[0.2, 0.3], [0.5, 0.5]]"`, or else a string);
//! `.parquet`, one record per row, read as polars, pandas and pyarrow write it (lists
//! become JSON lists), so a `sample` artifact, or any subset of its rows with or without
//! `split`, is a file of environments. `env_id` (an integer) and `split` are taken out
//! of every record; the domain checks the rest.

use serde::Deserialize as _;
use serde_json::{Map, Value};

use crate::domains::envs::as_u32;
use crate::domains::EnvRecord;
use crate::table::{Column, Table};

/// A record before `env_id` and `split` are taken out: where it is, and its fields.
type Raw = (String, Map<String, Value>);

/// A YAML or JSON file of environments larger than this is refused before parsing
/// (use Parquet or CSV for many environments).
pub const MAX_TEXT_BYTES: usize = 64 << 20;

/// The records of an environment file; `name` is the file as the user wrote it.
pub fn decode(name: &str, bytes: Vec<u8>) -> Result<Vec<EnvRecord>, String> {
    let lower = name.to_ascii_lowercase();
    let ext = lower.rsplit('.').next().unwrap_or("");
    let raw: Vec<Raw> = match ext {
        "yaml" | "yml" | "json" => text_records(name, &bytes, ext == "json")?,
        "csv" => csv_records(name, &bytes)?,
        "parquet" => {
            let (t, _) = crate::io::read_parquet_import(bytes)
                .map_err(|e| format!("{name}: not an environment table lp can read: {e}"))?;
            // NaN and infinities have no JSON form (they would read as missing): named.
            if let Some(at) = non_finite_cell(&t) {
                return Err(format!("{name}: {at}"));
            }
            table_records(&t)
                .into_iter()
                .enumerate()
                .map(|(i, m)| (format!("{name}: row {}", i + 1), m))
                .collect()
        }
        _ => {
            return Err(format!(
                "{name}: unknown file type (expected .yaml, .yml, .json, .csv or .parquet)"
            ))
        }
    };
    if raw.is_empty() {
        return Err(format!("{name}: no environments"));
    }
    raw.into_iter()
        .enumerate()
        .map(|(index, (at, mut fields))| {
            let env_id = match fields.shift_remove("env_id") {
                None | Some(Value::Null) => None,
                Some(v) => Some(as_u32(&v).ok_or_else(|| {
                    format!(
                        "{at}: field `env_id`: expected an integer in 0..=4294967295, found {v}"
                    )
                })?),
            };
            if let Some(s) = fields.shift_remove("split") {
                if !(s.is_string() || s.is_null()) {
                    return Err(format!("{at}: field `split`: expected a string, found {s}"));
                }
            }
            Ok(EnvRecord {
                at,
                env_id,
                index,
                fields,
            })
        })
        .collect()
}

fn text_records(name: &str, bytes: &[u8], json: bool) -> Result<Vec<Raw>, String> {
    if bytes.len() > MAX_TEXT_BYTES {
        return Err(format!(
            "{name}: {} bytes, over the {MAX_TEXT_BYTES}-byte limit of a YAML or JSON \
             environment file (use Parquet or CSV for many environments)",
            bytes.len()
        ));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| format!("{name}: not UTF-8: {e}"))?;
    let text = crate::pipeline::strip_bom(text);
    let v: Value = if json {
        serde_json::from_str::<Strict>(text)
            .map_err(|e| format!("{name}: {e}"))?
            .0
    } else {
        let v = serde_yaml_ng::from_str::<Strict>(text)
            .map_err(|e| format!("{name}: {e}"))?
            .0;
        // YAML's .nan and .inf have no JSON form and read as null above: name them.
        if let Ok(y) = serde_yaml_ng::from_str::<serde_yaml_ng::Value>(text) {
            if let Some(at) = non_finite(&y) {
                return Err(format!("{name}: {at}"));
            }
        }
        v
    };
    let one = |v: Value, at: String| match v {
        Value::Object(m) => Ok((at, m)),
        other => Err(format!(
            "{at}: expected a mapping of fields (an environment), found {}",
            kind(&other)
        )),
    };
    match v {
        Value::Array(items) => items
            .into_iter()
            .enumerate()
            .map(|(i, v)| one(v, format!("{name}: environment {}", i + 1)))
            .collect(),
        v => Ok(vec![one(v, name.to_string())?]),
    }
}

/// A JSON value read from JSON or YAML as `serde_json::Value` reads it, except that a key
/// given twice in one mapping is an error (serde_json keeps the last silently), as in
/// configs and CSV headers.
struct Strict(Value);

impl<'de> serde::Deserialize<'de> for Strict {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor).map(Strict)
    }
}

struct StrictVisitor;

impl<'de> serde::de::Visitor<'de> for StrictVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON or YAML value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_i128<E: serde::de::Error>(self, v: i128) -> Result<Value, E> {
        Err(E::custom(format!("number {v} out of range")))
    }
    fn visit_u128<E: serde::de::Error>(self, v: u128) -> Result<Value, E> {
        Err(E::custom(format!("number {v} out of range")))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        // As serde_json::Value: a non-finite number has no JSON form (YAML's are named by
        // `non_finite`).
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        Strict::deserialize(d).map(|s| s.0)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::new();
        while let Some(Strict(v)) = seq.next_element()? {
            items.push(v);
        }
        Ok(Value::Array(items))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let Strict(v) = map.next_value()?;
            if out.contains_key(&key) {
                return Err(serde::de::Error::custom(format!(
                    "field `{key}` given twice in one environment"
                )));
            }
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

/// Where the first non-finite number of a YAML environment file is, worded like the
/// field checks (`environment 2: field `discs`: item 2.2 is .nan, not a finite number`).
fn non_finite(v: &serde_yaml_ng::Value) -> Option<String> {
    use serde_yaml_ng::Value as Y;
    /// The path below a field: list items numbered from 1, joined by dots.
    fn below(v: &Y, items: &mut Vec<usize>) -> Option<f64> {
        match v {
            Y::Number(n) => n.as_f64().filter(|f| !f.is_finite()),
            Y::Sequence(s) => s.iter().enumerate().find_map(|(i, x)| {
                items.push(i + 1);
                let found = below(x, items);
                if found.is_none() {
                    items.pop();
                }
                found
            }),
            Y::Mapping(m) => m.values().find_map(|x| below(x, items)),
            Y::Tagged(t) => below(&t.value, items),
            Y::Null | Y::Bool(_) | Y::String(_) => None,
        }
    }
    let record = |r: &Y| -> Option<String> {
        let Y::Mapping(m) = r else { return None };
        m.iter().find_map(|(k, x)| {
            let mut items = Vec::new();
            let f = below(x, &mut items)?;
            let key = crate::pipeline::spec::yaml_key(k)
                .unwrap_or_else(|_| "(a key that is not text)".to_string());
            let spelt = if f.is_nan() {
                ".nan"
            } else if f > 0.0 {
                ".inf"
            } else {
                "-.inf"
            };
            let item = if items.is_empty() {
                String::new()
            } else {
                let path: Vec<String> = items.iter().map(usize::to_string).collect();
                format!(": item {}", path.join("."))
            };
            Some(format!(
                "field `{key}`{item} is {spelt}, not a finite number"
            ))
        })
    };
    match v {
        Y::Sequence(rs) => rs
            .iter()
            .enumerate()
            .find_map(|(i, r)| record(r).map(|m| format!("environment {}: {m}", i + 1))),
        r => record(r),
    }
}

/// Where the first NaN or infinity of a table is, worded as [`non_finite`]'s
/// (`row 2: field `x_upper` is NaN, not a finite number`; list items numbered from 1).
fn non_finite_cell(t: &Table) -> Option<String> {
    // (row, list item from 1, value) of each float column's first; the earliest row wins.
    let mut first: Option<(usize, String)> = None;
    for (name, col) in t.columns() {
        let bad = |v: &[f64]| v.iter().position(|x| !x.is_finite());
        let found = match col {
            Column::F64(v) => bad(v).map(|r| (r, None, v[r])),
            Column::F64Fixed { width, values } => {
                bad(values).map(|k| (k / width, Some(k % width + 1), values[k]))
            }
            Column::F64List { offsets, values } => bad(values).map(|k| {
                let r = offsets.partition_point(|&o| o <= k) - 1;
                (r, Some(k - offsets[r] + 1), values[k])
            }),
            _ => None,
        };
        if let Some((r, item, x)) = found.filter(|f| first.as_ref().is_none_or(|(r0, _)| f.0 < *r0))
        {
            // f64's Display spells NaN, inf and -inf.
            let what = match item {
                Some(i) => format!("field `{name}`: item {i} is {x}"),
                None => format!("field `{name}` is {x}"),
            };
            first = Some((r, what));
        }
    }
    first.map(|(r, what)| format!("row {}: {what}, not a finite number", r + 1))
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "nothing",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "a mapping",
    }
}

fn csv_records(name: &str, bytes: &[u8]) -> Result<Vec<Raw>, String> {
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(bytes);
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| format!("{name}: {e}"))?
        .iter()
        .map(str::to_string)
        .collect();
    if let Some(i) = header.iter().position(|h| h.is_empty()) {
        return Err(format!(
            "{name}:1: column {} has no name (a pandas index written without index=False?)",
            i + 1
        ));
    }
    let mut seen = std::collections::HashSet::new();
    if let Some(d) = header.iter().find(|h| !seen.insert(h.as_str())) {
        return Err(format!("{name}:1: column `{d}` appears twice"));
    }
    let mut out = Vec::new();
    // Lines counted by lp (the csv crate's count lags by one per CRLF line end).
    let mut cursor = crate::domains::import::LineCursor::default();
    let records: Vec<csv::StringRecord> = rdr
        .records()
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{name}: {e}"))?;
    let mut line_of = |rec: &csv::StringRecord| {
        rec.position()
            .map_or(0, |p| cursor.line_at(bytes, p.byte()))
    };
    // An unclosed quote reads as one field of the rest of the file: said where it opens.
    if let Some(last) = records
        .last()
        .filter(|r| crate::domains::import::runs_to_the_end(bytes, r))
    {
        let line = line_of(last);
        return Err(format!(
            "{name}:{line}: {}",
            crate::domains::import::UNTERMINATED
        ));
    }
    for rec in records {
        let line = line_of(&rec);
        let at = format!("{name}:{line}");
        let mut m = Map::new();
        for (h, cell) in header.iter().zip(rec.iter()) {
            m.insert(
                h.clone(),
                cell_value(cell).map_err(|e| format!("{at}: column `{h}`: {e}"))?,
            );
        }
        out.push((at, m));
    }
    Ok(out)
}

/// A CSV cell: a number, a boolean, a JSON list, nothing (empty) or a string.
fn cell_value(cell: &str) -> Result<Value, String> {
    if cell.is_empty() {
        return Ok(Value::Null);
    }
    if cell.starts_with('[') {
        return serde_json::from_str(cell).map_err(|e| format!("not a JSON list: {e}"));
    }
    if let Ok(i) = cell.parse::<i64>() {
        return Ok(Value::from(i));
    }
    if let Ok(f) = cell.parse::<f64>() {
        if let Some(n) = serde_json::Number::from_f64(f) {
            return Ok(Value::Number(n));
        }
    }
    Ok(match cell {
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        s => Value::String(s.to_string()),
    })
}

/// One JSON object per row of a table (lists as lists, non-finite floats as null).
pub fn table_records(t: &Table) -> Vec<Map<String, Value>> {
    let num = |x: f64| serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number);
    let mut rows = vec![Map::new(); t.n_rows()];
    for (name, col) in t.columns() {
        for (r, row) in rows.iter_mut().enumerate() {
            let v = match col {
                Column::U32(v) => Value::from(v[r]),
                Column::I64(v) => Value::from(v[r]),
                Column::F64(v) => num(v[r]),
                Column::Bool(v) => Value::Bool(v[r]),
                Column::Str(v) => Value::String(v[r].clone()),
                Column::F64Fixed { width, values } => Value::Array(
                    values[r * width..(r + 1) * width]
                        .iter()
                        .map(|&x| num(x))
                        .collect(),
                ),
                Column::F64List { offsets, values } => Value::Array(
                    values[offsets[r]..offsets[r + 1]]
                        .iter()
                        .map(|&x| num(x))
                        .collect(),
                ),
            };
            row.insert(name.clone(), v);
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_csv_and_bad_files() {
        let r = decode(
            "e.yaml",
            b"x_upper: 0.1\nx_lower: -0.1\nenv_id: 4\n".to_vec(),
        )
        .unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].env_id, Some(4));
        assert_eq!(r[0].at, "e.yaml");
        assert!(!r[0].fields.contains_key("env_id"));
        let r = decode(
            "e.json",
            br#"[{"a": 1}, {"a": 2, "split": "test"}]"#.to_vec(),
        )
        .unwrap();
        assert_eq!(r[1].at, "e.json: environment 2");
        assert!(r[1].fields.get("split").is_none());
        // A byte-order mark is skipped in JSON as in YAML and CSV.
        for f in ["b.json", "b.yaml"] {
            let r = decode(f, b"\xef\xbb\xbf{\"a\": 1}".to_vec()).unwrap();
            assert_eq!(r[0].fields["a"], serde_json::json!(1), "{f}");
        }
        let r = decode(
            "e.csv",
            b"env_id,x,c\n1,0.5,\"[[1, 2], [3, 4]]\"\n2,abc,[]\n".to_vec(),
        )
        .unwrap();
        assert_eq!(r[0].at, "e.csv:2");
        assert_eq!(r[0].fields["c"], serde_json::json!([[1, 2], [3, 4]]));
        // Numbers are read to the f64 they name, in JSON as in YAML (float_roundtrip).
        let x = "0.10000000000000002776";
        for (f, text) in [
            ("e.json", format!("{{\"x\": {x}}}")),
            ("e.yaml", format!("x: {x}")),
        ] {
            let r = decode(f, text.into_bytes()).unwrap();
            assert_eq!(
                r[0].fields["x"].as_f64(),
                Some(x.parse::<f64>().unwrap()),
                "{f}"
            );
        }
        assert_eq!(r[1].fields["x"], serde_json::json!("abc"));
        let e = decode("e.csv", b"env_id,x\n-1,2\n".to_vec()).unwrap_err();
        assert!(e.contains("e.csv:2: field `env_id`"), "{e}");
        let e = decode("e.yaml", b"- 3\n".to_vec()).unwrap_err();
        assert!(
            e.contains("e.yaml: environment 1: expected a mapping"),
            "{e}"
        );
        let e = decode("e.txt", b"".to_vec()).unwrap_err();
        assert!(e.contains("unknown file type"), "{e}");
        let e = decode("e.csv", b"a,b\n1,2,3\n".to_vec()).unwrap_err();
        assert!(e.starts_with("e.csv"), "{e}");
        let e = decode("e.parquet", b"not parquet".to_vec()).unwrap_err();
        assert!(e.starts_with("e.parquet: not an environment table"), "{e}");
        let e = decode("e.json", b"[]".to_vec()).unwrap_err();
        assert!(e.contains("no environments"), "{e}");
        // A field given twice is refused (serde_json alone keeps the last), at any depth.
        for (f, text) in [
            ("d.yaml", "{obs: [1, 2], group: 0, group: 1}"),
            ("d.yaml", "- a: 1\n- a: 2\n  b: {c: 1, c: 2}\n"),
            ("d.json", r#"{"obs": [1, 2], "obs": [9, 9]}"#),
            ("d.json", r#"[{"a": 1}, {"a": 2, "a": 3}]"#),
        ] {
            let e = decode(f, text.as_bytes().to_vec()).unwrap_err();
            assert!(
                e.starts_with(f) && e.contains("given twice"),
                "{f} {text}: {e}"
            );
        }
        // NaN and infinities in a Parquet file are named where they are (they read as
        // missing fields).
        let f64s = |col: Column| {
            let t = Table::new().with("x", col).unwrap();
            let bytes = crate::io::write_parquet(&t, &[]).unwrap();
            decode("n.parquet", bytes).unwrap_err()
        };
        let e = f64s(Column::F64(vec![0.1, f64::NAN]));
        assert_eq!(e, "n.parquet: row 2: field `x` is NaN, not a finite number");
        let e = f64s(Column::F64List {
            offsets: vec![0, 2, 5],
            values: vec![1.0, 2.0, 3.0, f64::NEG_INFINITY, 4.0],
        });
        assert_eq!(
            e,
            "n.parquet: row 2: field `x`: item 2 is -inf, not a finite number"
        );
        // Integers beyond 64 bits are out of range, in YAML as in JSON.
        let e = decode("b.yaml", b"a: 18446744073709551616\n".to_vec()).unwrap_err();
        assert!(
            e.contains("number 18446744073709551616 out of range"),
            "{e}"
        );
        // Lines of a CRLF file (the csv crate's own count lags by one per line end).
        for ends in ["\n", "\r\n"] {
            let text = ["obs", "\"[1, 2]\"", "\"[1, x]\"", ""].join(ends);
            let e = decode("c.csv", text.into_bytes()).unwrap_err();
            assert!(e.starts_with("c.csv:3: column `obs`"), "{ends:?}: {e}");
        }
    }
}
