//! Table <-> Parquet: the thin IO module the pipeline and the stages call; the
//! only place lp touches the columnar format.
//!
//! Writes go through arrow-rs and parquet so the schema is exact (u32 ids stay
//! u32, fixed-width feature vectors become `FixedSizeList<Float64, d>`) and the
//! bytes are a pure function of the table and the metadata passed in: no
//! timestamps, one row group, fixed compression. Provenance travels in the
//! Parquet key-value metadata, so a file copied out of `artifacts/` still says
//! where it came from.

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

fn append(dst: &mut Column, src: Column) {
    match (dst, src) {
        (Column::U32(a), Column::U32(b)) => a.extend(b),
        (Column::I64(a), Column::I64(b)) => a.extend(b),
        (Column::F64(a), Column::F64(b)) => a.extend(b),
        (Column::Bool(a), Column::Bool(b)) => a.extend(b),
        (Column::Str(a), Column::Str(b)) => a.extend(b),
        (Column::F64Fixed { values: a, .. }, Column::F64Fixed { values: b, .. }) => a.extend(b),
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
            av.extend(bv);
        }
        _ => unreachable!("batches of one file share a schema"),
    }
}

/// Decodes Parquet bytes into a table and its key-value metadata.
pub fn read_parquet(bytes: Vec<u8>) -> Result<(Table, Vec<(String, String)>), IoError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes))?;
    let meta: Vec<(String, String)> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let schema = builder.schema().clone();
    let reader = builder.build()?;
    let mut cols: Vec<Option<Column>> = vec![None; schema.fields().len()];
    for batch in reader {
        let batch = batch?;
        for (i, field) in schema.fields().iter().enumerate() {
            let c = from_arrow(field.name(), batch.column(i))?;
            match &mut cols[i] {
                Some(dst) => append(dst, c),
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
}
