//! Table <-> Parquet: the thin IO module the pipeline and the stages call; the
//! only place lp touches the columnar format.
//!
//! Writes go through arrow-rs and parquet so the schema is exact (u32 ids stay
//! u32, fixed-width feature vectors become `FixedSizeList<Float64, d>`) and the
//! bytes are a pure function of the table and the metadata passed in: no
//! timestamps, one row group, fixed compression. Provenance travels in the
//! Parquet key-value metadata, so a file copied out of `artifacts/` still says
//! where it came from.
//!
//! Two readers: [`read_parquet`] for lp's own artifacts, strict about the types
//! lp writes, and [`read_parquet_import`] for files users bring (the `import`
//! domain), which takes whatever polars, pandas and pyarrow write by default.

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float64Array, Int64Array, LargeStringArray,
    ListArray, StringArray, StringViewArray, UInt32Array,
};
use arrow::buffer::OffsetBuffer;
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use crate::table::{Column, Table};

#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
    #[error("arrow: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
    #[error("column `{column}` has unsupported type {dtype}")]
    Unsupported { column: String, dtype: String },
    #[error("column `{0}` contains nulls, which lp tables do not allow")]
    Nulls(String),
    /// Import: an empty (null) cell.
    #[error("row {row}: `{column}` is empty (null); every cell needs a value")]
    NullCell { column: String, row: usize },
    /// Import: an empty (null) item inside a list cell.
    #[error("row {row}: `{column}` has an empty (null) item in its list")]
    NullItem { column: String, row: usize },
    /// Import: an unsigned 64-bit value above `i64::MAX`.
    #[error(
        "row {row}: `{column}` = {value} is larger than any value lp reads (at most 2^63 - 1)"
    )]
    OutOfRange {
        column: String,
        row: usize,
        value: u64,
    },
    /// Import: two columns with the same name.
    #[error("column `{0}` appears twice")]
    DuplicateColumn(String),
    /// Import: a column type lp does not read.
    #[error("column `{column}` has type {dtype}; lp reads integers, floats, booleans, strings and lists of numbers")]
    ImportUnsupported { column: String, dtype: String },
    /// Import: a file lp refuses for another reason (too large, inconsistent).
    #[error("{0}")]
    Import(String),
}

fn item_field() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float64, false))
}

fn to_arrow(col: &Column) -> Result<(DataType, ArrayRef), IoError> {
    Ok(match col {
        Column::U32(v) => (DataType::UInt32, Arc::new(UInt32Array::from(v.clone()))),
        Column::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
        Column::F64(v) => (DataType::Float64, Arc::new(Float64Array::from(v.clone()))),
        Column::Bool(v) => (DataType::Boolean, Arc::new(BooleanArray::from(v.clone()))),
        Column::Str(v) => (
            DataType::Utf8,
            Arc::new(StringArray::from_iter_values(v.iter())),
        ),
        Column::F64Fixed { width, values } => {
            let w = i32::try_from(*width).map_err(|_| IoError::Unsupported {
                column: String::new(),
                dtype: format!("f64[{width}]"),
            })?;
            let arr = FixedSizeListArray::try_new(
                item_field(),
                w,
                Arc::new(Float64Array::from(values.clone())),
                None,
            )?;
            (DataType::FixedSizeList(item_field(), w), Arc::new(arr))
        }
        Column::F64List { offsets, values } => {
            let offs: Vec<i32> = offsets.iter().map(|&o| o as i32).collect();
            let arr = ListArray::try_new(
                item_field(),
                OffsetBuffer::new(offs.into()),
                Arc::new(Float64Array::from(values.clone())),
                None,
            )?;
            (DataType::List(item_field()), Arc::new(arr))
        }
    })
}

/// Encodes a table as Parquet bytes with the given key-value metadata.
pub fn write_parquet(table: &Table, metadata: &[(String, String)]) -> Result<Vec<u8>, IoError> {
    let mut fields = Vec::new();
    let mut arrays = Vec::new();
    for (name, col) in table.columns() {
        let (dt, arr) = to_arrow(col).map_err(|e| match e {
            IoError::Unsupported { dtype, .. } => IoError::Unsupported {
                column: name.clone(),
                dtype,
            },
            e => e,
        })?;
        fields.push(Field::new(name, dt, false));
        arrays.push(arr);
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = if arrays.is_empty() {
        RecordBatch::new_empty(schema.clone())
    } else {
        RecordBatch::try_new(schema.clone(), arrays)?
    };
    let kv = metadata
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .set_created_by(format!("lp {}", env!("CARGO_PKG_VERSION")))
        .set_max_row_group_row_count(Some(usize::MAX))
        .build();
    let mut buf = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut buf, schema, Some(props))?;
        w.write(&batch)?;
        w.close()?;
    }
    Ok(buf)
}

fn f64_values(name: &str, arr: &dyn Array) -> Result<Vec<f64>, IoError> {
    let a = arr
        .as_any()
        .downcast_ref::<Float64Array>()
        .ok_or_else(|| IoError::Unsupported {
            column: name.to_string(),
            dtype: format!("list of {}", arr.data_type()),
        })?;
    if a.null_count() > 0 {
        return Err(IoError::Nulls(name.into()));
    }
    Ok(a.values().to_vec())
}

fn from_arrow(name: &str, arr: &ArrayRef) -> Result<Column, IoError> {
    if arr.null_count() > 0 {
        return Err(IoError::Nulls(name.into()));
    }
    let any = arr.as_any();
    let unsupported = || IoError::Unsupported {
        column: name.to_string(),
        dtype: arr.data_type().to_string(),
    };
    Ok(match arr.data_type() {
        DataType::UInt32 => Column::U32(
            any.downcast_ref::<UInt32Array>()
                .ok_or_else(unsupported)?
                .values()
                .to_vec(),
        ),
        DataType::Int64 => Column::I64(
            any.downcast_ref::<Int64Array>()
                .ok_or_else(unsupported)?
                .values()
                .to_vec(),
        ),
        DataType::Float64 => Column::F64(f64_values(name, arr.as_ref())?),
        DataType::Boolean => Column::Bool(
            any.downcast_ref::<BooleanArray>()
                .ok_or_else(unsupported)?
                .iter()
                .map(|b| b.unwrap_or(false))
                .collect(),
        ),
        DataType::Utf8 => Column::Str(
            any.downcast_ref::<StringArray>()
                .ok_or_else(unsupported)?
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::LargeUtf8 => Column::Str(
            any.downcast_ref::<LargeStringArray>()
                .ok_or_else(unsupported)?
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::Utf8View => Column::Str(
            any.downcast_ref::<StringViewArray>()
                .ok_or_else(unsupported)?
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::FixedSizeList(_, w) => {
            let a = any
                .downcast_ref::<FixedSizeListArray>()
                .ok_or_else(unsupported)?;
            let start = a.offset() * *w as usize;
            let vals = f64_values(name, a.values().as_ref())?;
            Column::F64Fixed {
                width: *w as usize,
                values: vals[start..start + a.len() * *w as usize].to_vec(),
            }
        }
        DataType::List(_) => {
            let a = any.downcast_ref::<ListArray>().ok_or_else(unsupported)?;
            let vals = f64_values(name, a.values().as_ref())?;
            let offs = a.value_offsets();
            let base = offs[0] as usize;
            let end = offs[offs.len() - 1] as usize;
            Column::F64List {
                offsets: offs.iter().map(|&o| o as usize - base).collect(),
                values: vals[base..end].to_vec(),
            }
        }
        _ => return Err(unsupported()),
    })
}

/// Appends a batch's column to the file's so far (batches of one file share a schema).
fn append(dst: &mut Column, src: Column) -> Result<(), IoError> {
    let dtype = src.type_name();
    dst.extend(&src).ok_or(IoError::Unsupported {
        column: String::new(),
        dtype: format!("batches of {} and {dtype}", dst.type_name()),
    })
}

/// Decodes Parquet bytes into a table and its key-value metadata. A panic of the Parquet
/// decoder (see `quiet_catch`) becomes an error: the store checks an artifact's bytes
/// against its manifest's hash first, but a file replaced together with its hash is
/// still the user's data. Only the decoder's calls are guarded, so that a bug in lp's own
/// conversion stays an internal error instead of marking a good artifact corrupt.
pub fn read_parquet(bytes: Vec<u8>) -> Result<(Table, Vec<(String, String)>), IoError> {
    let builder = quiet_catch(|| {
        Ok(ParquetRecordBatchReaderBuilder::try_new(
            bytes::Bytes::from(bytes),
        )?)
    })?;
    let meta = key_values(builder.metadata());
    let schema = builder.schema().clone();
    let mut reader = quiet_catch(|| Ok(builder.build()?))?;
    let mut cols: Vec<Option<Column>> = vec![None; schema.fields().len()];
    while let Some(batch) = quiet_catch(|| Ok(reader.next()))? {
        let batch = batch?;
        for (i, field) in schema.fields().iter().enumerate() {
            let c = from_arrow(field.name(), batch.column(i))?;
            match &mut cols[i] {
                Some(dst) => append(dst, c)?,
                slot => *slot = Some(c),
            }
        }
    }
    let mut table = Table::new();
    for (i, field) in schema.fields().iter().enumerate() {
        let col = match cols[i].take() {
            Some(c) => c,
            None => from_arrow(
                field.name(),
                &arrow::array::new_empty_array(field.data_type()),
            )?,
        };
        table
            .push(field.name().clone(), col)
            .map_err(|e| IoError::Unsupported {
                column: field.name().clone(),
                dtype: e.to_string(),
            })?;
    }
    Ok((table, meta))
}

/// The most values an imported Parquet file may decode to: cells plus the items
/// of list cells. Checked against the footer before decoding and again as the
/// row batches arrive, so a small file that claims (or decompresses to) more is
/// refused instead of exhausting memory. Well above the import domain's own
/// dataset limit (`domains::import::MAX_VALUES`, 100,000,000 feature values).
pub const MAX_IMPORT_VALUES: usize = 200_000_000;

fn key_values(meta: &parquet::file::metadata::ParquetMetaData) -> Vec<(String, String)> {
    meta.file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default()
}

/// pandas writes a DataFrame's index, when it is not the default range, as a
/// column named `__index_level_N__`; it is not data.
fn is_pandas_index(name: &str) -> bool {
    name.strip_prefix("__index_level_")
        .and_then(|r| r.strip_suffix("__"))
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// The index of the first null, if any.
fn first_null(arr: &dyn Array) -> Option<usize> {
    let nulls = arr.logical_nulls()?;
    if nulls.null_count() == 0 {
        return None;
    }
    nulls.iter().position(|valid| !valid)
}

fn import_unsupported(name: &str, dt: &DataType) -> IoError {
    IoError::ImportUnsupported {
        column: name.to_string(),
        dtype: dt.to_string(),
    }
}

/// A numeric array (any integer or float width, possibly dictionary-encoded)
/// as f64 values; `None` if it is not numeric.
fn numeric_as_f64(arr: &ArrayRef) -> Result<Option<Float64Array>, IoError> {
    use arrow::array::AsArray;
    let arr = match arr.data_type() {
        DataType::Dictionary(_, v) => arrow::compute::cast(arr, v)?,
        _ => arr.clone(),
    };
    if !(arr.data_type().is_integer() || arr.data_type().is_floating()) {
        return Ok(None);
    }
    let f = arrow::compute::cast(&arr, &DataType::Float64)?;
    Ok(Some(
        f.as_primitive::<arrow::datatypes::Float64Type>().clone(),
    ))
}

fn check_slice(name: &str, first: usize, last: usize, len: usize) -> Result<(), IoError> {
    if first > last || last > len {
        return Err(IoError::Import(format!(
            "column `{name}`: inconsistent list offsets (a corrupt file?)"
        )));
    }
    Ok(())
}

/// A list column (List, LargeList or FixedSizeList of any numeric type) as
/// `F64List`; `base` is the number of rows before this batch.
fn import_list(name: &str, arr: &ArrayRef, base: usize) -> Result<Column, IoError> {
    use arrow::array::AsArray;
    // Per-row offsets into `child`, starting at 0.
    let (offsets, child): (Vec<usize>, ArrayRef) = match arr.data_type() {
        DataType::List(_) => {
            let a = arr.as_list::<i32>();
            let o = a.value_offsets();
            let first = o.first().copied().unwrap_or(0).max(0) as usize;
            let last = o.last().copied().unwrap_or(0).max(0) as usize;
            check_slice(name, first, last, a.values().len())?;
            (
                o.iter()
                    .map(|&x| (x.max(0) as usize).saturating_sub(first))
                    .collect(),
                a.values().slice(first, last.saturating_sub(first)),
            )
        }
        DataType::LargeList(_) => {
            let a = arr.as_list::<i64>();
            let o = a.value_offsets();
            let first = o.first().copied().unwrap_or(0).max(0) as usize;
            let last = o.last().copied().unwrap_or(0).max(0) as usize;
            check_slice(name, first, last, a.values().len())?;
            (
                o.iter()
                    .map(|&x| (x.max(0) as usize).saturating_sub(first))
                    .collect(),
                a.values().slice(first, last.saturating_sub(first)),
            )
        }
        DataType::FixedSizeList(_, w) => {
            let a = arr.as_fixed_size_list();
            let w = (*w).max(0) as usize;
            let first = a.offset().saturating_mul(w);
            check_slice(
                name,
                first,
                first.saturating_add(a.len().saturating_mul(w)),
                a.values().len(),
            )?;
            (
                (0..=a.len()).map(|i| i * w).collect(),
                a.values().slice(a.offset() * w, a.len() * w),
            )
        }
        dt => return Err(import_unsupported(name, dt)),
    };
    let offsets = if offsets.is_empty() { vec![0] } else { offsets };
    if offsets.windows(2).any(|w| w[0] > w[1]) || offsets.last() != Some(&child.len()) {
        return Err(IoError::Import(format!(
            "column `{name}`: inconsistent list offsets (a corrupt file?)"
        )));
    }
    let Some(values) = numeric_as_f64(&child)? else {
        return Err(import_unsupported(name, arr.data_type()));
    };
    if let Some(i) = first_null(&values) {
        // The row holding item i: the last offset <= i.
        let row = offsets.partition_point(|&o| o <= i).saturating_sub(1);
        return Err(IoError::NullItem {
            column: name.to_string(),
            row: base + row + 1,
        });
    }
    Ok(Column::F64List {
        offsets,
        values: values.values().to_vec(),
    })
}

/// One column of an imported file as an lp column: integers of any width as
/// `I64`, floats of any width as `F64`, strings of any layout (dictionary,
/// large, view) as `Str`, lists of numbers as `F64List`.
fn import_column(name: &str, arr: &ArrayRef, base: usize) -> Result<Column, IoError> {
    use arrow::array::AsArray;
    use arrow::datatypes::{Float64Type, Int64Type, UInt64Type};
    let arr = match arr.data_type() {
        DataType::Dictionary(_, v) => arrow::compute::cast(arr, v)?,
        _ => arr.clone(),
    };
    if let Some(r) = first_null(arr.as_ref()) {
        return Err(IoError::NullCell {
            column: name.to_string(),
            row: base + r + 1,
        });
    }
    let dt = arr.data_type();
    Ok(match dt {
        DataType::Int8
        | DataType::Int16
        | DataType::Int32
        | DataType::Int64
        | DataType::UInt8
        | DataType::UInt16
        | DataType::UInt32 => Column::I64(
            arrow::compute::cast(&arr, &DataType::Int64)?
                .as_primitive::<Int64Type>()
                .values()
                .to_vec(),
        ),
        DataType::UInt64 => {
            let a = arr.as_primitive::<UInt64Type>();
            let mut v = Vec::with_capacity(a.len());
            for (r, &x) in a.values().iter().enumerate() {
                v.push(i64::try_from(x).map_err(|_| IoError::OutOfRange {
                    column: name.to_string(),
                    row: base + r + 1,
                    value: x,
                })?);
            }
            Column::I64(v)
        }
        DataType::Float16 | DataType::Float32 | DataType::Float64 => Column::F64(
            arrow::compute::cast(&arr, &DataType::Float64)?
                .as_primitive::<Float64Type>()
                .values()
                .to_vec(),
        ),
        DataType::Boolean => Column::Bool(arr.as_boolean().values().iter().collect()),
        DataType::Utf8 => Column::Str(
            arr.as_string::<i32>()
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::LargeUtf8 => Column::Str(
            arr.as_string::<i64>()
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::Utf8View => Column::Str(
            arr.as_string_view()
                .iter()
                .map(|s| s.unwrap_or_default().to_string())
                .collect(),
        ),
        DataType::List(_) | DataType::LargeList(_) | DataType::FixedSizeList(_, _) => {
            import_list(name, &arr, base)?
        }
        dt => return Err(import_unsupported(name, dt)),
    })
}

/// The number of values a decoded column holds (cells, plus list items).
fn n_values(c: &Column) -> usize {
    match c {
        Column::F64Fixed { values, .. } | Column::F64List { values, .. } => c.len() + values.len(),
        _ => c.len(),
    }
}

/// Checks what the parquet crate trusts in a footer (it panics on a negative
/// offset, found by fuzzing): row counts are not negative and every column
/// chunk lies inside the file.
fn check_footer(
    meta: &parquet::file::metadata::ParquetMetaData,
    file_len: i128,
) -> Result<(), IoError> {
    let corrupt = |what: String| IoError::Import(format!("corrupt file: {what}"));
    for (g, rg) in meta.row_groups().iter().enumerate() {
        if rg.num_rows() < 0 {
            return Err(corrupt(format!("row group {g} has {} rows", rg.num_rows())));
        }
        for c in rg.columns() {
            let start = c.dictionary_page_offset().unwrap_or(c.data_page_offset()) as i128;
            let data = c.data_page_offset() as i128;
            let len = c.compressed_size() as i128;
            // pyarrow writes an empty chunk (no values) with a dictionary page and a data
            // page offset of 0: nothing is read from it.
            if start < 0
                || (data < start && c.num_values() > 0)
                || len < 0
                || start + len > file_len
                || c.uncompressed_size() < 0
                || c.num_values() < 0
            {
                return Err(corrupt(format!(
                    "column `{}` of row group {g} does not lie inside the file",
                    c.column_path()
                )));
            }
        }
    }
    Ok(())
}

/// Decodes a Parquet file a user brought (the `import` domain), leniently:
/// every codec the parquet crate has (snappy, zstd, lz4, gzip), integers of any
/// width that fit an `i64` (as `I64`), `f16`/`f32`/`f64` (as `F64`), strings
/// plain, large, view or dictionary-encoded (as `Str`), and lists, large lists
/// and fixed-size lists of any numeric type (as `F64List`). pandas' index
/// columns (`__index_level_N__`) are dropped. Refused with a message naming the
/// column (and the row, counted from 1): nulls, u64 values above `i64::MAX`,
/// other types, duplicate column names, and files above [`MAX_IMPORT_VALUES`].
/// lp's own artifacts go through the strict [`read_parquet`].
pub fn read_parquet_import(bytes: Vec<u8>) -> Result<(Table, Vec<(String, String)>), IoError> {
    quiet_catch(|| import_unguarded(bytes))
}

/// Runs `f`, turning a panic into an error. The parquet crate still panics on
/// some corrupt files instead of returning an error (fuzzing found
/// "Decoder for dict should have been set" in its column reader; upstream has
/// had others, e.g. apache/arrow-rs#9434); a user's file must get a message,
/// not a crash. (What a panic prints is the binary's business: `lp` installs a
/// hook that prints nothing and reports errors itself.)
fn quiet_catch<T>(f: impl FnOnce() -> Result<T, IoError>) -> Result<T, IoError> {
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    out.unwrap_or_else(|payload| {
        let msg = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(IoError::Import(format!(
            "corrupt file: the Parquet decoder failed ({msg})"
        )))
    })
}

fn import_unguarded(bytes: Vec<u8>) -> Result<(Table, Vec<(String, String)>), IoError> {
    let file_len = bytes.len() as i128;
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes))?;
    check_footer(builder.metadata(), file_len)?;
    let meta = key_values(builder.metadata());
    let schema = builder.schema().clone();
    let keep: Vec<usize> = (0..schema.fields().len())
        .filter(|&i| !is_pandas_index(schema.field(i).name()))
        .collect();
    let mut seen = std::collections::BTreeSet::new();
    for &i in &keep {
        let name = schema.field(i).name();
        if !seen.insert(name.as_str()) {
            return Err(IoError::DuplicateColumn(name.clone()));
        }
    }
    let too_large = || {
        IoError::Import(format!(
            "more than {MAX_IMPORT_VALUES} values, lp's limit for an imported file"
        ))
    };
    let rows: u128 = builder
        .metadata()
        .row_groups()
        .iter()
        .map(|rg| rg.num_rows().max(0) as u128)
        .sum();
    if rows * keep.len() as u128 > MAX_IMPORT_VALUES as u128 {
        return Err(too_large());
    }
    let reader = builder.build()?;
    let mut cols: Vec<Option<Column>> = vec![None; keep.len()];
    let (mut row, mut values) = (0usize, 0usize);
    for batch in reader {
        let batch = batch?;
        for (k, &i) in keep.iter().enumerate() {
            let c = import_column(schema.field(i).name(), batch.column(i), row)?;
            values = values.saturating_add(n_values(&c));
            if values > MAX_IMPORT_VALUES {
                return Err(too_large());
            }
            match &mut cols[k] {
                Some(dst) => append(dst, c)?,
                slot => *slot = Some(c),
            }
        }
        row += batch.num_rows();
    }
    let mut table = Table::new();
    for (k, &i) in keep.iter().enumerate() {
        let field = schema.field(i);
        let col = match cols[k].take() {
            Some(c) => c,
            None => import_column(
                field.name(),
                &arrow::array::new_empty_array(field.data_type()),
                0,
            )?,
        };
        table
            .push(field.name().clone(), col)
            .map_err(|e| IoError::Import(e.to_string()))?;
    }
    Ok((table, meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new()
            .with("env_id", Column::U32(vec![0, 1, 2]))
            .unwrap()
            .with(
                "split",
                Column::Str(vec!["train".into(), "test".into(), "x".into()]),
            )
            .unwrap()
            .with("cost", Column::F64(vec![0.5, f64::INFINITY, -1.0]))
            .unwrap()
            .with("ok", Column::Bool(vec![true, false, true]))
            .unwrap()
            .with("n", Column::I64(vec![-3, 0, 9]))
            .unwrap()
            .with(
                "phi",
                Column::F64Fixed {
                    width: 2,
                    values: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                },
            )
            .unwrap()
            .with(
                "path",
                Column::f64_list([vec![1.0], vec![], vec![2.0, 3.0]]),
            )
            .unwrap()
    }

    #[test]
    fn round_trip_keeps_types_values_and_metadata() {
        let t = sample();
        let meta = vec![("lp.stage".to_string(), "costs".to_string())];
        let bytes = write_parquet(&t, &meta).unwrap();
        let (back, kv) = read_parquet(bytes.clone()).unwrap();
        assert_eq!(back, t);
        assert!(kv.contains(&meta[0]));
        // Byte-determinism: the same table and metadata give the same bytes.
        assert_eq!(write_parquet(&t, &meta).unwrap(), bytes);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(read_parquet(b"PAR1 not really".to_vec()).is_err());
        let mut bytes = write_parquet(&sample(), &[]).unwrap();
        let n = bytes.len();
        bytes.truncate(n / 2);
        assert!(read_parquet(bytes).is_err());
    }

    mod import {
        use super::super::*;
        use arrow::array::{
            DictionaryArray, Float32Array, Int16Array, Int8Array, LargeListArray, UInt16Array,
            UInt64Array, UInt8Array,
        };
        use arrow::datatypes::{Float32Type, Float64Type, Int32Type};
        use parquet::basic::{GzipLevel, ZstdLevel};

        fn write(batch: &RecordBatch, codec: Compression, group: usize) -> Vec<u8> {
            let props = WriterProperties::builder()
                .set_compression(codec)
                .set_max_row_group_row_count(Some(group))
                .build();
            let mut buf = Vec::new();
            let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props)).unwrap();
            w.write(batch).unwrap();
            w.close().unwrap();
            buf
        }

        /// A costs-and-features table in the small and dictionary types users' tools write.
        fn small_types() -> RecordBatch {
            let split: DictionaryArray<Int32Type> =
                ["train", "train", "test"].into_iter().collect();
            RecordBatch::try_from_iter([
                (
                    "env_id",
                    Arc::new(Int8Array::from(vec![0, 0, 1])) as ArrayRef,
                ),
                (
                    "element_id",
                    Arc::new(UInt16Array::from(vec![0, 1, 0])) as ArrayRef,
                ),
                (
                    "rank",
                    Arc::new(Int16Array::from(vec![-3, 2, 1])) as ArrayRef,
                ),
                ("n", Arc::new(UInt8Array::from(vec![255, 0, 7])) as ArrayRef),
                (
                    "cost",
                    Arc::new(Float32Array::from(vec![0.5, -1.25, 2.0])) as ArrayRef,
                ),
                ("split", Arc::new(split) as ArrayRef),
                (
                    "phi",
                    Arc::new(LargeListArray::from_iter_primitive::<Float32Type, _, _>([
                        Some([Some(1.0), Some(0.5)]),
                        Some([Some(-2.0), Some(0.0)]),
                        Some([Some(0.25), Some(4.0)]),
                    ])) as ArrayRef,
                ),
            ])
            .unwrap()
        }

        fn small_types_table() -> Table {
            Table::new()
                .with("env_id", Column::I64(vec![0, 0, 1]))
                .unwrap()
                .with("element_id", Column::I64(vec![0, 1, 0]))
                .unwrap()
                .with("rank", Column::I64(vec![-3, 2, 1]))
                .unwrap()
                .with("n", Column::I64(vec![255, 0, 7]))
                .unwrap()
                .with("cost", Column::F64(vec![0.5, -1.25, 2.0]))
                .unwrap()
                .with(
                    "split",
                    Column::Str(vec!["train".into(), "train".into(), "test".into()]),
                )
                .unwrap()
                .with(
                    "phi",
                    Column::f64_list([vec![1.0, 0.5], vec![-2.0, 0.0], vec![0.25, 4.0]]),
                )
                .unwrap()
        }

        #[test]
        fn every_codec_and_small_and_dictionary_types_are_read() {
            for codec in [
                Compression::UNCOMPRESSED,
                Compression::SNAPPY,
                Compression::ZSTD(ZstdLevel::default()),
                Compression::LZ4,
                Compression::LZ4_RAW,
                Compression::GZIP(GzipLevel::default()),
            ] {
                for group in [1, 2, 1024] {
                    let bytes = write(&small_types(), codec, group);
                    let (t, _) = read_parquet_import(bytes.clone())
                        .unwrap_or_else(|e| panic!("{codec:?}: {e}"));
                    assert_eq!(t, small_types_table(), "{codec:?}");
                    // lp's own reader stays strict about types.
                    let e = read_parquet(bytes).unwrap_err().to_string();
                    assert!(e.contains("unsupported type"), "{e}");
                }
            }
        }

        #[test]
        fn nulls_big_u64_duplicates_and_odd_types_are_named() {
            let one = |name: &str, a: ArrayRef| {
                let b = RecordBatch::try_from_iter([
                    (
                        "env_id",
                        Arc::new(Int8Array::from(vec![0, 1, 2, 3, 4])) as ArrayRef,
                    ),
                    (name, a),
                ])
                .unwrap();
                read_parquet_import(write(&b, Compression::SNAPPY, 2))
                    .unwrap_err()
                    .to_string()
            };
            let e = one(
                "cost",
                Arc::new(Float64Array::from(vec![Some(1.0), None, None, None, None])),
            );
            assert_eq!(e, "row 2: `cost` is empty (null); every cell needs a value");
            // In a later row group the row still counts from the file's start.
            let e = one(
                "cost",
                Arc::new(Float64Array::from(vec![
                    Some(1.0),
                    Some(1.0),
                    Some(1.0),
                    Some(1.0),
                    None,
                ])),
            );
            assert!(e.starts_with("row 5: `cost`"), "{e}");
            let e = one(
                "id",
                Arc::new(UInt64Array::from(vec![0, 1, 2, u64::MAX, 4])),
            );
            assert!(e.starts_with("row 4: `id` = 18446744073709551615"), "{e}");
            let e = one(
                "phi",
                Arc::new(ListArray::from_iter_primitive::<Float64Type, _, _>([
                    Some(vec![Some(1.0)]),
                    Some(vec![Some(1.0)]),
                    Some(vec![Some(1.0), None]),
                    Some(vec![Some(1.0)]),
                    Some(vec![Some(1.0)]),
                ])),
            );
            assert_eq!(e, "row 3: `phi` has an empty (null) item in its list");
            let e = one("env_id", Arc::new(Int8Array::from(vec![0, 1, 2, 3, 4])));
            assert_eq!(e, "column `env_id` appears twice");
            let e = one(
                "when",
                Arc::new(arrow::array::Date32Array::from(vec![0, 1, 2, 3, 4])),
            );
            assert!(
                e.starts_with("column `when` has type Date32; lp reads"),
                "{e}"
            );
        }

        #[test]
        fn a_panic_while_decoding_is_an_error_with_the_panics_message() {
            // A formatted panic carries a String, a literal one a &str: both are kept.
            let e = quiet_catch(|| -> Result<(), IoError> { panic!("boom {}", 7) }).unwrap_err();
            assert_eq!(
                e.to_string(),
                "corrupt file: the Parquet decoder failed (boom 7)"
            );
            let e = quiet_catch(|| -> Result<(), IoError> { panic!("plain") }).unwrap_err();
            assert_eq!(
                e.to_string(),
                "corrupt file: the Parquet decoder failed (plain)"
            );
            // No panic: the closure's own result, error or not.
            assert_eq!(quiet_catch(|| Ok(5)).unwrap(), 5);
        }

        #[test]
        fn pandas_index_columns_are_dropped() {
            let b = RecordBatch::try_from_iter([
                ("env_id", Arc::new(Int64Array::from(vec![3, 4])) as ArrayRef),
                (
                    "__index_level_0__",
                    Arc::new(Int64Array::from(vec![7, 2])) as ArrayRef,
                ),
            ])
            .unwrap();
            let (t, _) = read_parquet_import(write(&b, Compression::SNAPPY, 10)).unwrap();
            assert_eq!(t.columns().len(), 1);
            assert_eq!(t.i64("env_id").unwrap(), &[3, 4]);
            assert!(!is_pandas_index("__index_level__") && !is_pandas_index("index"));
        }

        #[test]
        fn empty_files_and_garbage() {
            let b = RecordBatch::new_empty(small_types().schema());
            let (t, _) =
                read_parquet_import(write(&b, Compression::ZSTD(ZstdLevel::default()), 10))
                    .unwrap();
            assert_eq!((t.n_rows(), t.columns().len()), (0, 7));
            assert!(read_parquet_import(b"PAR1 not really".to_vec()).is_err());
        }
    }
}
