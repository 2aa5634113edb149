//! Environments a user describes (`lp predict --env FILE`), in a domain's own terms.
//!
//! Why it is shaped this way: a file of environments (YAML, JSON, CSV or Parquet) is
//! decoded elsewhere into [`EnvRecord`]s, one per environment (or per feature row, for
//! the import domain's phi(x, xi)), each a map from field name to a JSON value; the
//! domain then checks the fields it knows and builds the rows of its own `sample`
//! table ([`crate::domains::Domain::env_table`]), so the `features` stage's code computes
//! the features of a new environment exactly as it computed the trained ones. Every
//! error names the record (`envs.csv: row 3`) and the field.

use serde_json::{Map, Value};

use super::DomainError;

/// One described environment (or feature row): where it came from, and its fields.
/// `env_id` and `split` are taken out by the decoder; every other field is here.
#[derive(Debug, Clone)]
pub struct EnvRecord {
    /// `file: row N` (rows counted from 1) or `file` for a file of one environment.
    pub at: String,
    /// The `env_id` the record gave, if any.
    pub env_id: Option<u32>,
    /// The position of the record in its file, from 0.
    pub index: usize,
    pub fields: Map<String, Value>,
}

fn show(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}...", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}

impl EnvRecord {
    /// The environment id: the one given, else the record's position.
    pub fn id(&self) -> u32 {
        self.env_id.unwrap_or(self.index as u32)
    }

    /// An error about field `field` of this record.
    pub fn error(&self, field: &str, message: impl std::fmt::Display) -> DomainError {
        DomainError::Data(format!("{}: field `{field}`: {message}", self.at))
    }

    /// Refuses a field the domain does not know, naming the ones it does.
    pub fn check_fields(&self, known: &[&str]) -> Result<(), DomainError> {
        match self.fields.keys().find(|k| !known.contains(&k.as_str())) {
            Some(k) => Err(DomainError::Data(format!(
                "{}: unknown field `{k}` (known: env_id, split, {})",
                self.at,
                known.join(", ")
            ))),
            None => Ok(()),
        }
    }

    fn missing(&self, field: &str) -> DomainError {
        self.error(field, "is required")
    }

    /// An optional finite number.
    pub fn opt_f64(&self, field: &str) -> Result<Option<f64>, DomainError> {
        match self.fields.get(field) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(self.error(field, format!("expected a number, found {}", show(v)))),
            },
        }
    }

    /// A required finite number.
    pub fn f64(&self, field: &str) -> Result<f64, DomainError> {
        self.opt_f64(field)?.ok_or_else(|| self.missing(field))
    }

    /// An optional integer in `0..=u32::MAX` (`7` and `7.0` are 7).
    pub fn opt_u32(&self, field: &str) -> Result<Option<u32>, DomainError> {
        match self.fields.get(field) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => as_u32(v).map(Some).ok_or_else(|| {
                self.error(field, format!("expected an integer, found {}", show(v)))
            }),
        }
    }

    /// An optional list of finite numbers, flat (`[1, 2, 3]`) or nested one level
    /// (`[[1, 2], [3, 4]]`, flattened row by row).
    pub fn opt_f64_list(&self, field: &str) -> Result<Option<Vec<f64>>, DomainError> {
        let v = match self.fields.get(field) {
            None | Some(Value::Null) => return Ok(None),
            Some(v) => v,
        };
        let Value::Array(items) = v else {
            return Err(self.error(
                field,
                format!("expected a list of numbers, found {}", show(v)),
            ));
        };
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let mut push = |x: &Value, at: String| match x.as_f64() {
                Some(f) if f.is_finite() => {
                    out.push(f);
                    Ok(())
                }
                _ => Err(self.error(
                    field,
                    format!("item {at}: expected a number, found {}", show(x)),
                )),
            };
            match item {
                Value::Array(inner) => {
                    for (k, x) in inner.iter().enumerate() {
                        push(x, format!("{}.{}", i + 1, k + 1))?;
                    }
                }
                x => push(x, (i + 1).to_string())?,
            }
        }
        Ok(Some(out))
    }

    /// A required list of `N`-tuples: `[[x, y], ...]` or the flat `[x0, y0, x1, y1, ...]`
    /// (the sample table's own form). `what` names one tuple for the message (`x, y`).
    pub fn tuples<const N: usize>(
        &self,
        field: &str,
        what: &str,
    ) -> Result<Vec<[f64; N]>, DomainError> {
        if let Some(Value::Array(items)) = self.fields.get(field) {
            if let Some((i, bad)) = items
                .iter()
                .enumerate()
                .find(|(_, x)| matches!(x, Value::Array(a) if a.len() != N))
            {
                return Err(self.error(
                    field,
                    format!("item {} is {}, expected [{what}]", i + 1, show(bad)),
                ));
            }
        }
        let flat = self
            .opt_f64_list(field)?
            .ok_or_else(|| self.missing(field))?;
        if flat.len() % N != 0 {
            return Err(self.error(
                field,
                format!(
                    "has {} numbers, not a list of [{what}] ({N} numbers each)",
                    flat.len()
                ),
            ));
        }
        Ok(flat
            .chunks_exact(N)
            .map(|c| std::array::from_fn(|k| c[k]))
            .collect())
    }

    /// An optional boolean.
    pub fn opt_bool(&self, field: &str) -> Result<Option<bool>, DomainError> {
        match self.fields.get(field) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Bool(b)) => Ok(Some(*b)),
            Some(v) => Err(self.error(field, format!("expected true or false, found {}", show(v)))),
        }
    }
}

/// An integer in `0..=u32::MAX`, exactly (`7`, `7.0`); anything else is `None`.
pub fn as_u32(v: &Value) -> Option<u32> {
    if let Some(u) = v.as_u64() {
        return u32::try_from(u).ok();
    }
    let f = v.as_f64()?;
    (f.fract() == 0.0 && (0.0..=u32::MAX as f64).contains(&f)).then_some(f as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn rec(v: Value) -> EnvRecord {
        EnvRecord {
            at: "e.csv: row 2".into(),
            env_id: None,
            index: 1,
            fields: v.as_object().unwrap().clone(),
        }
    }

    #[test]
    fn fields_are_checked_by_name_and_type() {
        let r = rec(json!({"x": 1.5, "c": [[0.1, 0.2], [0.3, 0.4]], "s": "a", "n": 7.0}));
        assert_eq!(r.f64("x").unwrap(), 1.5);
        assert_eq!(
            r.tuples::<2>("c", "x, y").unwrap(),
            vec![[0.1, 0.2], [0.3, 0.4]]
        );
        assert_eq!(r.opt_u32("n").unwrap(), Some(7));
        assert_eq!(r.id(), 1);
        let e = r.f64("s").unwrap_err().to_string();
        assert_eq!(e, "e.csv: row 2: field `s`: expected a number, found \"a\"");
        let e = r.f64("y").unwrap_err().to_string();
        assert!(e.contains("field `y`: is required"), "{e}");
        let e = r.tuples::<3>("c", "x, y, r").unwrap_err().to_string();
        assert!(e.contains("item 1 is [0.1,0.2], expected [x, y, r]"), "{e}");
        let e = r.check_fields(&["x", "c", "n"]).unwrap_err().to_string();
        assert!(e.contains("unknown field `s`"), "{e}");
        let flat = rec(json!({"c": [1, 2, 3]}));
        let e = flat.tuples::<2>("c", "x, y").unwrap_err().to_string();
        assert!(e.contains("has 3 numbers"), "{e}");
        assert_eq!(as_u32(&json!(-1)), None);
        assert_eq!(as_u32(&json!(1.5)), None);
        assert_eq!(as_u32(&json!(4294967296u64)), None);
    }
}
