//! A small columnar table: the one data model shared by domains, stages and the
//! artifact store.
//!
//! Domains and stages build and read `Table`s; only `pipeline::io` knows how a
//! table becomes Parquet (via arrow). Keeping this type free of arrow means the
//! library layers (`domains`, `learn`, `planning`) compile and test without any
//! columnar dependency, and that every artifact's schema is spelled out in plain
//! Rust at the place that produces it.

use std::fmt;

use crate::names::Named;

/// One column's values. Fixed-width lists (`F64Fixed`) become Parquet
/// `FixedSizeList<Float64, width>`; variable lists (`F64List`) become `List<Float64>`.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    U32(Vec<u32>),
    I64(Vec<i64>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
    Str(Vec<String>),
    /// Row-major values, `width` per row.
    F64Fixed {
        width: usize,
        values: Vec<f64>,
    },
    /// Variable-length lists: row `r` is `values[offsets[r]..offsets[r + 1]]`.
    F64List {
        offsets: Vec<usize>,
        values: Vec<f64>,
    },
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::U32(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::F64(v) => v.len(),
            Column::Bool(v) => v.len(),
            Column::Str(v) => v.len(),
            Column::F64Fixed { width, values } => {
                if *width == 0 {
                    0
                } else {
                    values.len() / width
                }
            }
            Column::F64List { offsets, .. } => offsets.len().saturating_sub(1),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Rows `range` of the column (clipped to its length).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Column {
        let n = self.len();
        let (a, b) = (range.start.min(n), range.end.min(n).max(range.start.min(n)));
        match self {
            Column::U32(v) => Column::U32(v[a..b].to_vec()),
            Column::I64(v) => Column::I64(v[a..b].to_vec()),
            Column::F64(v) => Column::F64(v[a..b].to_vec()),
            Column::Bool(v) => Column::Bool(v[a..b].to_vec()),
            Column::Str(v) => Column::Str(v[a..b].to_vec()),
            Column::F64Fixed { width, values } => Column::F64Fixed {
                width: *width,
                values: values[a * width..b * width].to_vec(),
            },
            Column::F64List { offsets, values } => Column::F64List {
                offsets: offsets[a..=b].iter().map(|o| o - offsets[a]).collect(),
                values: values[offsets[a]..offsets[b]].to_vec(),
            },
        }
    }

    /// Appends `other`'s rows; `None` when the two are not the same type (and width).
    pub fn extend(&mut self, other: &Column) -> Option<()> {
        match (self, other) {
            (Column::U32(a), Column::U32(b)) => a.extend_from_slice(b),
            (Column::I64(a), Column::I64(b)) => a.extend_from_slice(b),
            (Column::F64(a), Column::F64(b)) => a.extend_from_slice(b),
            (Column::Bool(a), Column::Bool(b)) => a.extend_from_slice(b),
            (Column::Str(a), Column::Str(b)) => a.extend_from_slice(b),
            (
                Column::F64Fixed {
                    width: wa,
                    values: a,
                },
                Column::F64Fixed {
                    width: wb,
                    values: b,
                },
            ) if wa == wb => a.extend_from_slice(b),
            (
                Column::F64List {
                    offsets: ao,
                    values: av,
                },
                Column::F64List {
                    offsets: bo,
                    values: bv,
                },
            ) => {
                let base = av.len();
                ao.extend(bo.iter().skip(1).map(|o| o + base));
                av.extend_from_slice(bv);
            }
            _ => return None,
        }
        Some(())
    }

    /// A short type name for error messages and `lp show`.
    pub fn type_name(&self) -> String {
        match self {
            Column::U32(_) => "u32".into(),
            Column::I64(_) => "i64".into(),
            Column::F64(_) => "f64".into(),
            Column::Bool(_) => "bool".into(),
            Column::Str(_) => "str".into(),
            Column::F64Fixed { width, .. } => format!("f64[{width}]"),
            Column::F64List { .. } => "list<f64>".into(),
        }
    }

    /// Builds a variable-list column from rows.
    pub fn f64_list<I, R>(rows: I) -> Column
    where
        I: IntoIterator<Item = R>,
        R: AsRef<[f64]>,
    {
        let mut offsets = vec![0];
        let mut values = Vec::new();
        for r in rows {
            values.extend_from_slice(r.as_ref());
            offsets.push(values.len());
        }
        Column::F64List { offsets, values }
    }
}

/// Why a table does not have the shape a reader expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("table has no column `{0}`")]
    Missing(String),
    #[error("column `{name}` is {found}, expected {expected}")]
    WrongType {
        name: String,
        found: String,
        expected: String,
    },
    #[error("column `{name}` has {found} rows, the table has {expected}")]
    Ragged {
        name: String,
        found: usize,
        expected: usize,
    },
    #[error("duplicate column `{0}`")]
    Duplicate(String),
    #[error("column `{name}`: {why}")]
    BadValue { name: String, why: String },
}

/// Named columns of equal length, in a fixed order (the order is part of the
/// artifact's bytes, so it never depends on hashing).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    columns: Vec<(String, Column)>,
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a column; every column must have the same number of rows.
    pub fn push(&mut self, name: impl Into<String>, col: Column) -> Result<(), TableError> {
        let name = name.into();
        if self.columns.iter().any(|(n, _)| *n == name) {
            return Err(TableError::Duplicate(name));
        }
        if let Some((_, first)) = self.columns.first() {
            if first.len() != col.len() {
                return Err(TableError::Ragged {
                    name,
                    found: col.len(),
                    expected: first.len(),
                });
            }
        }
        self.columns.push((name, col));
        Ok(())
    }

    /// Builder form of [`Table::push`] for code that constructs columns it knows are consistent.
    pub fn with(mut self, name: impl Into<String>, col: Column) -> Result<Self, TableError> {
        self.push(name, col)?;
        Ok(self)
    }

    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.len())
    }

    pub fn columns(&self) -> &[(String, Column)] {
        &self.columns
    }

    pub fn column(&self, name: &str) -> Result<&Column, TableError> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c)
            .ok_or_else(|| TableError::Missing(name.to_string()))
    }

    pub fn has(&self, name: &str) -> bool {
        self.columns.iter().any(|(n, _)| n == name)
    }

    fn wrong(&self, name: &str, expected: &str) -> TableError {
        TableError::WrongType {
            name: name.into(),
            found: self.column(name).map(|c| c.type_name()).unwrap_or_default(),
            expected: expected.into(),
        }
    }

    pub fn u32(&self, name: &str) -> Result<&[u32], TableError> {
        match self.column(name)? {
            Column::U32(v) => Ok(v),
            _ => Err(self.wrong(name, "u32")),
        }
    }

    pub fn i64(&self, name: &str) -> Result<&[i64], TableError> {
        match self.column(name)? {
            Column::I64(v) => Ok(v),
            _ => Err(self.wrong(name, "i64")),
        }
    }

    pub fn f64(&self, name: &str) -> Result<&[f64], TableError> {
        match self.column(name)? {
            Column::F64(v) => Ok(v),
            _ => Err(self.wrong(name, "f64")),
        }
    }

    pub fn bool(&self, name: &str) -> Result<&[bool], TableError> {
        match self.column(name)? {
            Column::Bool(v) => Ok(v),
            _ => Err(self.wrong(name, "bool")),
        }
    }

    pub fn str(&self, name: &str) -> Result<&[String], TableError> {
        match self.column(name)? {
            Column::Str(v) => Ok(v),
            _ => Err(self.wrong(name, "str")),
        }
    }

    /// A fixed-width list column as (width, row-major values).
    pub fn f64_fixed(&self, name: &str) -> Result<(usize, &[f64]), TableError> {
        match self.column(name)? {
            Column::F64Fixed { width, values } => Ok((*width, values)),
            _ => Err(self.wrong(name, "f64[width]")),
        }
    }

    /// Row `r` of a list column (fixed or variable width).
    pub fn f64_row(&self, name: &str, r: usize) -> Result<&[f64], TableError> {
        match self.column(name)? {
            Column::F64Fixed { width, values } => Ok(&values[r * width..(r + 1) * width]),
            Column::F64List { offsets, values } => Ok(&values[offsets[r]..offsets[r + 1]]),
            _ => Err(self.wrong(name, "list<f64>")),
        }
    }

    /// Rows `range` of every column.
    pub fn slice_rows(&self, range: std::ops::Range<usize>) -> Table {
        Table {
            columns: self
                .columns
                .iter()
                .map(|(n, c)| (n.clone(), c.slice(range.clone())))
                .collect(),
        }
    }

    /// The tables' rows one after another; they must have the same columns (names,
    /// types, order). The inverse of splitting a table by [`Table::slice_rows`].
    pub fn concat(parts: &[Table]) -> Result<Table, TableError> {
        let Some(first) = parts.first() else {
            return Ok(Table::new());
        };
        let mut out = first.clone();
        for t in &parts[1..] {
            let same = t.columns.len() == out.columns.len()
                && t.columns.iter().zip(&out.columns).all(|(a, b)| a.0 == b.0);
            if !same {
                return Err(TableError::BadValue {
                    name: t.columns.first().map(|c| c.0.clone()).unwrap_or_default(),
                    why: "the parts to concatenate have different columns".into(),
                });
            }
            for ((name, dst), (_, src)) in out.columns.iter_mut().zip(&t.columns) {
                let (found, expected) = (src.type_name(), dst.type_name());
                dst.extend(src).ok_or(TableError::WrongType {
                    name: name.clone(),
                    found,
                    expected,
                })?;
            }
        }
        Ok(out)
    }

    /// A canonical byte serialisation of the content (names, types, values), used
    /// for the `data_hash` provenance field. Independent of the Parquet encoding.
    pub fn content_hash(&self) -> String {
        let mut h = blake3::Hasher::new();
        for (name, col) in &self.columns {
            h.update(name.as_bytes());
            h.update(&[0]);
            h.update(col.type_name().as_bytes());
            h.update(&[0]);
            match col {
                Column::U32(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Column::I64(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Column::F64(v) | Column::F64Fixed { values: v, .. } => v.iter().for_each(|x| {
                    h.update(&x.to_bits().to_le_bytes());
                }),
                Column::F64List { offsets, values } => {
                    offsets.iter().for_each(|x| {
                        h.update(&(*x as u64).to_le_bytes());
                    });
                    values.iter().for_each(|x| {
                        h.update(&x.to_bits().to_le_bytes());
                    });
                }
                Column::Bool(v) => v.iter().for_each(|x| {
                    h.update(&[*x as u8]);
                }),
                Column::Str(v) => v.iter().for_each(|s| {
                    h.update(&(s.len() as u64).to_le_bytes());
                    h.update(s.as_bytes());
                }),
            }
        }
        h.finalize().to_hex().to_string()
    }
}

/// A type that can be one column's values: what [`table_row!`](crate::table_row) builds on.
pub trait Cell: Sized + Clone {
    fn column(values: Vec<Self>) -> Column;
    fn read(t: &Table, name: &str) -> Result<Vec<Self>, TableError>;
}

macro_rules! plain_cell {
    ($ty:ty, $variant:ident, $getter:ident) => {
        impl Cell for $ty {
            fn column(values: Vec<Self>) -> Column {
                Column::$variant(values)
            }
            fn read(t: &Table, name: &str) -> Result<Vec<Self>, TableError> {
                Ok(t.$getter(name)?.to_vec())
            }
        }
    };
}
plain_cell!(u32, U32, u32);
plain_cell!(i64, I64, i64);
plain_cell!(f64, F64, f64);
plain_cell!(bool, Bool, bool);
plain_cell!(String, Str, str);

/// Variable-length lists of floats (`List<Float64>`); reads fixed-width lists too.
impl Cell for Vec<f64> {
    fn column(values: Vec<Self>) -> Column {
        Column::f64_list(values)
    }
    fn read(t: &Table, name: &str) -> Result<Vec<Self>, TableError> {
        (0..t.n_rows())
            .map(|r| t.f64_row(name, r).map(<[f64]>::to_vec))
            .collect()
    }
}

/// A [`Named`] enum is stored as its string form.
impl<T: Named> Cell for T {
    fn column(values: Vec<Self>) -> Column {
        Column::Str(values.into_iter().map(|v| v.as_str().to_string()).collect())
    }
    fn read(t: &Table, name: &str) -> Result<Vec<Self>, TableError> {
        t.str(name)?
            .iter()
            .map(|s| {
                T::parse_or_explain(s).map_err(|why| TableError::BadValue {
                    name: name.to_string(),
                    why,
                })
            })
            .collect()
    }
}

/// An optional [`Named`] value is its string form, or `none`.
impl<T: Named> Cell for Option<T> {
    fn column(values: Vec<Self>) -> Column {
        Column::Str(
            values
                .into_iter()
                .map(|v| v.map_or("none", |v| v.as_str()).to_string())
                .collect(),
        )
    }
    fn read(t: &Table, name: &str) -> Result<Vec<Self>, TableError> {
        t.str(name)?
            .iter()
            .map(|s| match s.as_str() {
                "none" => Ok(None),
                s => T::parse_or_explain(s)
                    .map(Some)
                    .map_err(|why| TableError::BadValue {
                        name: name.to_string(),
                        why,
                    }),
            })
            .collect()
    }
}

/// Declares a row struct and its conversions to and from a [`Table`] with one
/// column per field, named as the field, in declaration order. Stages write and
/// read their tables through such rows, so a table's schema is written once.
#[macro_export]
macro_rules! table_row {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $( $(#[$fmeta:meta])* $fvis:vis $field:ident : $ty:ty ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $name {
            $( $(#[$fmeta])* $fvis $field: $ty ),+
        }

        impl $name {
            /// The table of these rows.
            #[allow(dead_code)]
            pub fn to_table(rows: &[Self]) -> Result<$crate::table::Table, $crate::table::TableError> {
                let mut t = $crate::table::Table::new();
                $(
                    t.push(
                        stringify!($field),
                        <$ty as $crate::table::Cell>::column(
                            rows.iter().map(|r| r.$field.clone()).collect(),
                        ),
                    )?;
                )+
                Ok(t)
            }

            /// The rows of a table with (at least) these columns.
            #[allow(dead_code)]
            pub fn from_table(t: &$crate::table::Table) -> Result<Vec<Self>, $crate::table::TableError> {
                $(
                    let mut $field = <$ty as $crate::table::Cell>::read(t, stringify!($field))?
                        .into_iter();
                )+
                let mut rows = Vec::with_capacity(t.n_rows());
                for _ in 0..t.n_rows() {
                    rows.push($name {
                        $(
                            $field: $field.next().ok_or_else(|| $crate::table::TableError::Ragged {
                                name: stringify!($field).to_string(),
                                found: rows.len(),
                                expected: t.n_rows(),
                            })?,
                        )+
                    });
                }
                Ok(rows)
            }
        }
    };
}

impl fmt::Display for Table {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cols: Vec<String> = self
            .columns
            .iter()
            .map(|(n, c)| format!("{n}: {}", c.type_name()))
            .collect();
        write!(f, "{} rows [{}]", self.n_rows(), cols.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ragged_and_duplicate_columns_are_refused() {
        let mut t = Table::new();
        t.push("env_id", Column::U32(vec![0, 1])).unwrap();
        assert!(matches!(
            t.push("cost", Column::F64(vec![1.0])),
            Err(TableError::Ragged { .. })
        ));
        assert!(matches!(
            t.push("env_id", Column::U32(vec![0, 1])),
            Err(TableError::Duplicate(_))
        ));
        assert_eq!(t.u32("env_id").unwrap(), &[0, 1]);
        assert!(matches!(t.f64("env_id"), Err(TableError::WrongType { .. })));
    }

    crate::named_enum! {
        enum Side: "side" { Left = "left", Right = "right" }
    }

    crate::table_row! {
        struct Row {
            id: u32,
            side: Side,
            other: Option<Side>,
            cost: f64,
            path: Vec<f64>,
        }
    }

    #[test]
    fn typed_rows_round_trip_and_name_bad_values() {
        let rows = vec![
            Row {
                id: 3,
                side: Side::Left,
                other: None,
                cost: 0.5,
                path: vec![1.0],
            },
            Row {
                id: 1,
                side: Side::Right,
                other: Some(Side::Left),
                cost: -1.0,
                path: vec![],
            },
        ];
        let t = Row::to_table(&rows).unwrap();
        let names: Vec<&str> = t.columns().iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["id", "side", "other", "cost", "path"]);
        assert_eq!(t.str("other").unwrap(), &["none", "left"]);
        assert_eq!(Row::from_table(&t).unwrap(), rows);
        let bad = Table::new()
            .with("id", Column::U32(vec![0]))
            .unwrap()
            .with("side", Column::Str(vec!["up".into()]))
            .unwrap();
        let e = Row::from_table(&bad).unwrap_err().to_string();
        assert!(e.contains("unknown side `up`"), "{e}");
    }

    #[test]
    fn slicing_and_concatenating_give_back_the_table() {
        let t = Table::new()
            .with("id", Column::U32(vec![0, 1, 2, 3, 4]))
            .unwrap()
            .with("x", Column::F64(vec![0.5, 1.5, 2.5, 3.5, 4.5]))
            .unwrap()
            .with(
                "name",
                Column::Str(vec![
                    "a".into(),
                    "b".into(),
                    "c".into(),
                    "d".into(),
                    "e".into(),
                ]),
            )
            .unwrap()
            .with(
                "phi",
                Column::F64Fixed {
                    width: 2,
                    values: (0..10).map(f64::from).collect(),
                },
            )
            .unwrap()
            .with(
                "path",
                Column::f64_list([vec![1.0], vec![], vec![2.0, 3.0], vec![4.0], vec![]]),
            )
            .unwrap();
        for cuts in [
            vec![0, 5],
            vec![0, 2, 5],
            vec![0, 1, 1, 3, 5],
            vec![0, 0, 5, 5],
        ] {
            let parts: Vec<Table> = cuts.windows(2).map(|w| t.slice_rows(w[0]..w[1])).collect();
            let back = Table::concat(&parts).unwrap();
            assert_eq!(back, t, "{cuts:?}");
            assert_eq!(back.content_hash(), t.content_hash());
        }
        assert_eq!(t.slice_rows(2..4).f64_row("path", 0).unwrap(), &[2.0, 3.0]);
        let other = Table::new().with("id", Column::F64(vec![1.0])).unwrap();
        assert!(Table::concat(&[t.slice_rows(0..1), other]).is_err());
    }

    #[test]
    fn list_rows_and_hash() {
        let t = Table::new()
            .with("phi", Column::f64_list([vec![1.0, 2.0], vec![3.0]]))
            .unwrap();
        assert_eq!(t.f64_row("phi", 1).unwrap(), &[3.0]);
        let t2 = Table::new()
            .with("phi", Column::f64_list([vec![1.0], vec![2.0, 3.0]]))
            .unwrap();
        assert_ne!(t.content_hash(), t2.content_hash());
    }
}
