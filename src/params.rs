//! Typed parameters: the contract every config section satisfies, and the error
//! that says which key is wrong.
//!
//! Why it is shaped this way: a config error must point at the offending key's
//! line in the file, so an error carries the key's *path* as data
//! (`["sample", "n_train"]`), never only as words to be parsed back. Sections are
//! plain serde structs (`#[serde(default)]`); three checks run in order, each
//! producing a [`ParamError`] with a path:
//! 1. unknown keys, found by comparing the raw mapping with the struct's field
//!    names (read once from the `Deserialize` impl, see [`field_names`]);
//! 2. wrong types, located by `serde_path_to_error`;
//! 3. ranges and consistency, by [`Params::validate`].
//!
//! This module is neutral ground: domains, stages and the pipeline all use it,
//! and it knows none of them.

use std::fmt;

use serde::de::{self, DeserializeOwned, Visitor};
use serde::Serialize;
use serde_json::Value;

/// A bad parameter: the path of the key (relative to whoever reports it; the
/// resolver prefixes the section) and what is wrong with its value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamError {
    /// Map keys from the outside in, e.g. `["train", "lambdas"]`; empty when the
    /// error is about the section as a whole.
    pub path: Vec<String>,
    pub message: String,
}

impl ParamError {
    /// An error about `key` (a dotted path relative to the section, e.g. `x_range`).
    pub fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            path: key.split('.').map(str::to_string).collect(),
            message: message.into(),
        }
    }

    /// An error about the section (or config) as a whole.
    pub fn whole(message: impl Into<String>) -> Self {
        Self {
            path: Vec::new(),
            message: message.into(),
        }
    }

    /// The same error seen from one level up: `n_train` inside `sample`.
    pub fn within(mut self, parent: &str) -> Self {
        self.path.insert(0, parent.to_string());
        self
    }

    /// The dotted key, e.g. `sample.n_train` (empty for a whole-section error).
    pub fn key(&self) -> String {
        self.path.join(".")
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.key(), self.message)
        }
    }
}

impl std::error::Error for ParamError {}

/// Params of one section: defaulted (`#[serde(default)]`) and validated once,
/// before anything runs.
pub trait Params: Serialize + DeserializeOwned + Default + Clone + Send + Sync {
    /// Checks what serde cannot (ranges, consistency); the error names the key.
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// Parses, checks and validates a section (see the module docs for the order).
pub fn parse_params<P: Params>(raw: Value) -> Result<P, ParamError> {
    check_keys::<P>(&raw)?;
    let p: P = serde_path_to_error::deserialize(raw).map_err(|e| {
        let mut path = Vec::new();
        let mut index = None;
        for seg in e.path().iter() {
            match seg {
                serde_path_to_error::Segment::Map { key } => path.push(key.clone()),
                serde_path_to_error::Segment::Seq { index: i } => index = Some(*i),
                _ => {}
            }
        }
        let what = plain_types(&e.into_inner().to_string());
        let message = match index {
            Some(i) => format!("item {}: {what}", i + 1),
            None => what,
        };
        ParamError { path, message }
    })?;
    p.validate()?;
    Ok(p)
}

/// `v` with `decimals` decimals, without the sign of a value that rounds to zero (a
/// sum's rounding gives `-1e-17`, printed `0.0000`, not `-0.0000`).
pub fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// Whether `v` needs scientific notation in a table of `decimals` decimals: it is nonzero
/// and would print as zero there, or it is a billion or more. Costs of any scale are
/// valid, and a table of `0.0000` or of 200-digit numbers says nothing.
fn needs_scientific(v: f64, decimals: usize) -> bool {
    v.is_finite()
        && v != 0.0
        && (v.abs() < 0.5 * 10f64.powi(-(decimals.min(300) as i32)) || v.abs() >= 1e9)
}

/// Whether a table of these values is written in scientific notation: where any of them
/// needs it (`needs_scientific`), all of them, so that the table's cells share one
/// format and none shows fewer significant digits than its neighbours.
pub fn table_is_scientific(values: impl IntoIterator<Item = f64>, decimals: usize) -> bool {
    values.into_iter().any(|v| needs_scientific(v, decimals))
}

/// A table cell: `v` with `decimals` decimals ([`fixed`]), or with `scientific` in
/// scientific notation to four significant digits (`2.500e-7`, `1.887e200`; 0 stays `0`
/// written with `decimals` decimals). `signed` puts a `+` before values that are not
/// negative. NaN and infinities are written as Rust writes them.
pub fn cell_in(v: f64, decimals: usize, signed: bool, scientific: bool) -> String {
    if !v.is_finite() {
        return fixed(v, decimals);
    }
    let s = match (scientific && v != 0.0, signed) {
        (true, true) => format!("{v:+.3e}"),
        (true, false) => format!("{v:.3e}"),
        (false, _) => fixed(v, decimals),
    };
    if signed && !s.starts_with(['-', '+']) {
        format!("+{s}")
    } else {
        s
    }
}

/// A number as a user would write it in a message: `1e20` and `1e-300`, not twenty or
/// three hundred digits.
pub fn short_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-3..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// serde's messages name Rust types (`expected usize`, `expected struct Params`); users
/// wrote YAML, so those are put in words ("expected a whole number, 0 or more").
pub fn plain_types(message: &str) -> String {
    const WORDS: [(&[&str], &str); 9] = [
        (&["usize", "u128", "u64"], "a whole number, 0 or more"),
        (&["u32"], "a whole number from 0 to 4294967295"),
        (&["u16"], "a whole number from 0 to 65535"),
        (&["u8"], "a whole number from 0 to 255"),
        (&["isize", "i128", "i64"], "a whole number"),
        (&["i32"], "a whole number from -2147483648 to 2147483647"),
        (&["i16", "i8"], "a smaller whole number"),
        (&["f64", "f32"], "a number"),
        (&["a sequence"], "a list"),
    ];
    // Only serde's own words: the name ends the message or is followed by a space, a comma
    // or a parenthesis. A value the user wrote is quoted (`"expected u64"`, `` `x` ``),
    // so it is left as written.
    let ends = |tail: &str| tail.is_empty() || tail.starts_with([' ', ',', ')', ';', '.']);
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    'scan: while let Some(at) = rest.find("expected ") {
        let (before, after) = rest.split_at(at + "expected ".len());
        out.push_str(before);
        for (names, words) in WORDS {
            for name in names {
                let Some(tail) = after.strip_prefix(name) else {
                    continue;
                };
                if !ends(tail) {
                    continue; // a longer word (`u8x`), or inside a quoted value
                }
                out.push_str(words);
                rest = tail;
                continue 'scan;
            }
        }
        // `expected struct FileSettings`, `expected enum Kind`: the Rust name goes.
        for (prefix, words) in [("struct ", "a mapping"), ("enum ", "one of its names")] {
            if let Some(tail) = after.strip_prefix(prefix) {
                let end = tail
                    .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .unwrap_or(tail.len());
                if end > 0 && ends(&tail[end..]) {
                    out.push_str(words);
                    rest = &tail[end..];
                    continue 'scan;
                }
            }
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

/// Rejects keys the struct does not have, with the list of those it has.
fn check_keys<P: DeserializeOwned>(raw: &Value) -> Result<(), ParamError> {
    let Value::Object(m) = raw else {
        return match raw {
            Value::Null => Ok(()),
            other => Err(ParamError::whole(format!(
                "must be a mapping of params, found {}",
                kind(other)
            ))),
        };
    };
    let Some(fields) = field_names::<P>() else {
        return Ok(());
    };
    for k in m.keys() {
        if !fields.contains(&k.as_str()) {
            return Err(ParamError::new(
                k,
                if fields.is_empty() {
                    "unknown key (this section takes no params)".to_string()
                } else {
                    format!("unknown key (expected one of: {})", fields.join(", "))
                },
            ));
        }
    }
    Ok(())
}

/// A short description of a JSON value's type, for messages.
pub fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "a mapping",
    }
}

/// The field names of a struct, read from its `Deserialize` impl: a deserializer
/// that answers `deserialize_struct` by recording the names serde passes it.
/// `None` for a type that is not a struct.
pub fn field_names<T: DeserializeOwned>() -> Option<&'static [&'static str]> {
    struct Probe(Option<&'static [&'static str]>);
    #[derive(Debug)]
    struct Stop;
    impl fmt::Display for Stop {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("field probe")
        }
    }
    impl std::error::Error for Stop {}
    impl de::Error for Stop {
        fn custom<M: fmt::Display>(_: M) -> Self {
            Stop
        }
    }
    impl<'de> de::Deserializer<'de> for &mut Probe {
        type Error = Stop;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Stop> {
            Err(Stop)
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Stop> {
            self.0 = Some(fields);
            Err(Stop)
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map enum identifier ignored_any
        }
    }
    let mut probe = Probe(None);
    let _ = T::deserialize(&mut probe);
    probe.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[test]
    fn table_cells_are_fixed_unless_they_would_read_zero_or_huge() {
        let cases = [
            (0.0123456, false, "0.0123"),
            (0.0, false, "0.0000"),
            (-1e-17, false, "-1.000e-17"),
            (2.5e-7, false, "2.500e-7"),
            (0.00005, false, "0.0001"),
            (0.00004999, false, "4.999e-5"),
            (123456.0, false, "123456.0000"),
            (1.8873e200, false, "1.887e200"),
            (-3e9, false, "-3.000e9"),
            (f64::NAN, false, "NaN"),
            (0.0123456, true, "+0.0123"),
            (-0.0123456, true, "-0.0123"),
            (0.0, true, "+0.0000"),
            (-0.0, true, "+0.0000"),
            (2.5e-7, true, "+2.500e-7"),
            (-2.5e-7, true, "-2.500e-7"),
        ];
        for (v, signed, want) in cases {
            let one = cell_in(v, 4, signed, table_is_scientific([v], 4));
            assert_eq!(one, want, "{v} signed {signed}");
        }
        // A table takes one format for all its cells: scientific where any needs it.
        assert!(!table_is_scientific([0.0009, 0.0, 0.0023], 4));
        assert!(table_is_scientific([3.87e-5, 1e-4, 0.0], 4));
        assert!(table_is_scientific([2e9, 1.0], 4));
        assert_eq!(cell_in(1e-4, 4, false, true), "1.000e-4");
        assert_eq!(cell_in(0.0, 4, false, true), "0.0000");
        assert_eq!(cell_in(0.0123, 4, true, false), "+0.0123");
    }

    #[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
    #[serde(default)]
    struct P {
        n: usize,
        range: [f64; 2],
        name: String,
    }

    impl Params for P {
        fn validate(&self) -> Result<(), ParamError> {
            if self.n > 10 {
                return Err(ParamError::new("n", "must be at most 10"));
            }
            Ok(())
        }
    }

    #[test]
    fn errors_carry_the_key_path() {
        let e = parse_params::<P>(serde_json::json!({"n": 3, "nn": 1})).unwrap_err();
        assert_eq!(e.path, vec!["nn"]);
        assert!(e.message.contains("expected one of: n, range, name"), "{e}");
        let e = parse_params::<P>(serde_json::json!({"n": "many"})).unwrap_err();
        assert_eq!(e.path, vec!["n"]);
        assert!(e.message.contains("invalid type"), "{e}");
        let e = parse_params::<P>(serde_json::json!({"range": [1.0, "x"]})).unwrap_err();
        assert_eq!(e.path, vec!["range"]);
        assert!(e.message.starts_with("item 2:"), "{e}");
        let e = parse_params::<P>(serde_json::json!({"n": 11})).unwrap_err();
        assert_eq!(
            e.within("sample").to_string(),
            "sample.n: must be at most 10"
        );
        let e = parse_params::<P>(serde_json::json!([1])).unwrap_err();
        assert!(e.path.is_empty() && e.message.contains("a list"), "{e}");
        let p = parse_params::<P>(serde_json::json!({"n": 2})).unwrap();
        assert_eq!(p.n, 2);
    }

    #[test]
    fn numbers_are_shown_short() {
        assert_eq!(short_number(1e20), "1e20");
        assert_eq!(short_number(1e-300), "1e-300");
        assert_eq!(short_number(0.5), "0.5");
        assert_eq!(short_number(42.0), "42");
        assert_eq!(short_number(0.0), "0");
    }

    #[test]
    fn messages_name_no_rust_types() {
        let e = parse_params::<P>(serde_json::json!({"n": null})).unwrap_err();
        assert_eq!(
            e.to_string(),
            "n: invalid type: null, expected a whole number, 0 or more"
        );
        let e = parse_params::<P>(serde_json::json!({"n": -1})).unwrap_err();
        assert_eq!(
            e.to_string(),
            "n: invalid value: integer `-1`, expected a whole number, 0 or more"
        );
        let e = parse_params::<P>(serde_json::json!({"range": [1.0, "x"]})).unwrap_err();
        assert_eq!(
            e.to_string(),
            "range: item 2: invalid type: string \"x\", expected a number"
        );
        for (rust, words) in [
            ("expected u64", "expected a whole number, 0 or more"),
            ("expected i64 or so", "expected a whole number or so"),
            ("expected f32", "expected a number"),
            ("expected a sequence", "expected a list"),
            ("expected struct FileSettings", "expected a mapping"),
            (
                "expected enum Kind at line 2",
                "expected one of its names at line 2",
            ),
            // Not a type name: left alone.
            (
                "expected u8x, expected one of: a, b",
                "expected u8x, expected one of: a, b",
            ),
            ("nothing expected", "nothing expected"),
            // Ranges where the type has a small one.
            (
                "invalid value: integer `5000000000`, expected u32",
                "invalid value: integer `5000000000`, expected a whole number from 0 to 4294967295",
            ),
            // A value the user wrote, quoted by serde, is left as written.
            (
                "invalid type: string \"expected u64\", expected u64",
                "invalid type: string \"expected u64\", expected a whole number, 0 or more",
            ),
            (
                "unknown variant `expected struct X`, expected one of `a`",
                "unknown variant `expected struct X`, expected one of `a`",
            ),
        ] {
            assert_eq!(plain_types(rust), words);
        }
    }

    #[test]
    fn field_names_reads_the_struct() {
        assert_eq!(field_names::<P>(), Some(&["n", "range", "name"][..]));
        assert_eq!(field_names::<u32>(), None);
    }
}
