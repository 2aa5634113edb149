//! Fuzzing the importers (CSV, VW text, Parquet) with proptest, a fixed number
//! of cases each: random and mutated inputs must never panic, never take long,
//! and every rejection must be one message naming the file; every dataset that
//! is accepted must be well formed. Valid datasets written in several ways
//! (Parquet with arrow-rs in random types and codecs, CSV) must give the same
//! dataset.

use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow::array::{
    ArrayRef, BooleanArray, DictionaryArray, FixedSizeListArray, Float32Array, Float64Array,
    Int16Array, Int32Array, Int64Array, Int8Array, LargeListArray, LargeStringArray, ListArray,
    StringArray, UInt16Array, UInt32Array, UInt64Array, UInt8Array,
};
use arrow::datatypes::{Field, Float32Type, Float64Type, Int32Type, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, GzipLevel, ZstdLevel};
use parquet::file::properties::WriterProperties;
use proptest::prelude::*;
use proptest::sample::{select, Index};

use super::parse::{parse_long, parse_vw, utf8, Dataset};
use crate::domains::{DataFile, DomainError};
use crate::io::read_parquet_import;
use crate::table::Column;

/// A case that takes longer than this is a hang (inputs are at most a few kB).
const SLOW: Duration = Duration::from_secs(2);

/// `cases` cases from a fixed seed, so CI runs the same inputs every time;
/// `PROPTEST_CASES=N PROPTEST_RNG_SEED=S` explore further (any failure prints
/// its minimal input; nothing is written to disk).
fn config(cases: u32) -> ProptestConfig {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
    ProptestConfig {
        cases: env("PROPTEST_CASES").map_or(cases, |n| n as u32),
        rng_seed: proptest::test_runner::RngSeed::Fixed(env("PROPTEST_RNG_SEED").unwrap_or(7)),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A rejection: one line naming one of the files, no Rust Debug text.
fn check_err(e: &DomainError, files: &[&str]) {
    let m = e.to_string();
    assert!(
        files.iter().any(|f| m.starts_with(&format!("{f}:"))),
        "error does not start with a file name: {m}"
    );
    for debug in [
        "Num(", "Str(", "Text(", "Float(", "Int(", "List(", "Some(", "ColVal",
    ] {
        assert!(!m.contains(debug), "Debug text in: {m}");
    }
    assert!(
        !m.contains('\n') && !m.contains('\r'),
        "not one line: {m:?}"
    );
}

/// An accepted dataset is consistent and becomes a table.
fn check_ok(ds: &Dataset) {
    let n = ds.envs.len();
    assert!(n >= 1 && ds.l >= 1 && ds.d >= 1, "{n} {} {}", ds.l, ds.d);
    assert_eq!(ds.costs.len(), n * ds.l);
    let per = if ds.pair { ds.l * ds.d } else { ds.d };
    assert_eq!(ds.phi.len(), n * per);
    assert!(ds.costs.iter().chain(&ds.phi).all(|x| x.is_finite()));
    let t = ds.to_table().expect("an accepted dataset becomes a table");
    assert_eq!(t.n_rows(), n);
}

fn timed<T>(f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let out = f();
    assert!(t0.elapsed() < SLOW, "took {:?}", t0.elapsed());
    out
}

/// Bytes that matter to the parsers, and any byte.
fn byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        select(b",\"\n\r 0123456789-.e:|\xef\xbb\xbf\xff\t+".to_vec()),
        any::<u8>(),
    ]
}

/// Edits of a byte string: (where, what, which edit).
fn edits() -> impl Strategy<Value = Vec<(Index, u8, u8)>> {
    prop_oneof![
        1 => Just(Vec::new()),
        2 => prop::collection::vec((any::<Index>(), byte(), 0u8..5), 1..4),
    ]
}

fn mutate(mut b: Vec<u8>, edits: &[(Index, u8, u8)]) -> Vec<u8> {
    for (at, byte, op) in edits {
        let i = at.index(b.len() + 1);
        match op {
            0 => b.insert(i, *byte),
            1 if i < b.len() => {
                b.remove(i);
            }
            2 if i < b.len() => b[i] = *byte,
            3 => b.truncate(i),
            _ => {
                // Repeat a slice (a duplicated row or field).
                let j = (i + 1 + *byte as usize).min(b.len());
                let s = b[i.min(j)..j].to_vec();
                b.splice(i..i, s);
            }
        }
    }
    b
}

// ---------------------------------------------------------------- CSV

/// Cells that are valid, nearly valid, or hostile.
fn cell() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (0u32..5).prop_map(|i| i.to_string()),
        2 => select(vec!["train", "validation", "test"]).prop_map(String::from),
        2 => (-3.0f64..3.0).prop_map(|x| x.to_string()),
        2 => select(vec![
            "NaN", "inf", "-inf", "1e309", "4294967295", "4294967296", "-1", "-0",
            "9007199254740993", "99999999999999999999999", "5.0", "5.5", "1e3", "+2", "0x10",
            "\"a, b\"", "\"q\"\"q\"", "\"1\"", "", "  7  ", "\u{feff}", "é", "\"open", "\"\"",
            "Train", "true",
        ])
        .prop_map(String::from),
        1 => "[ -~]{0,6}",
    ]
}

fn header() -> impl Strategy<Value = Vec<String>> {
    prop_oneof![
        3 => Just(vec!["env_id", "element_id", "cost", "split"]),
        2 => Just(vec!["env_id", "a", "b"]),
        1 => Just(vec!["env_id", "element_id", "a"]),
        2 => prop::collection::vec(
            select(vec!["env_id", "element_id", "cost", "split", "a", "b", "", "\"cost\"", " env_id"]),
            1..6
        ),
    ]
    .prop_map(|h| h.into_iter().map(String::from).collect())
}

/// A CSV file: a header, rows of about the header's width, varied line ends.
fn csv_text() -> impl Strategy<Value = Vec<u8>> {
    (
        header(),
        prop::collection::vec((prop::collection::vec(cell(), 0..6), any::<bool>()), 0..8),
        select(vec!["\n", "\r\n", "\n\n", "\r"]),
        any::<bool>(),
        edits(),
    )
        .prop_map(|(h, rows, nl, bom, ed)| {
            let mut s = if bom {
                "\u{feff}".to_string()
            } else {
                String::new()
            };
            s.push_str(&h.join(","));
            for (mut r, keep_width) in rows {
                if keep_width {
                    r.resize(h.len(), "0".into());
                }
                s.push_str(nl);
                s.push_str(&r.join(","));
            }
            s.push_str(nl);
            mutate(s.into_bytes(), &ed)
        })
}

/// A valid long dataset (n envs x l elements, d features), as CSV text with
/// rows in any order, then mutated.
fn long_csv() -> impl Strategy<Value = (Vec<u8>, Vec<u8>)> {
    (
        1usize..5,
        1usize..4,
        1usize..4,
        any::<bool>(),
        any::<u64>(),
        edits(),
        edits(),
    )
        .prop_map(|(n, l, d, pair, seed, ec, ef)| {
            let (c, f) = long_dataset_csv(n, l, d, pair, seed);
            (mutate(c.into_bytes(), &ec), mutate(f.into_bytes(), &ef))
        })
}

/// A small deterministic generator for the dataset's numbers.
fn next(s: &mut u64) -> u64 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    *s >> 33
}

fn long_dataset_csv(n: usize, l: usize, d: usize, pair: bool, seed: u64) -> (String, String) {
    let mut s = seed;
    let splits = ["train", "validation", "test"];
    let mut costs = vec!["env_id,element_id,cost,split,note".to_string()];
    let mut rows = Vec::new();
    for e in 0..n {
        for j in 0..l {
            let c = (next(&mut s) % 16) as f64 / 4.0 - 1.0;
            rows.push(format!(
                "{},{},{c},\"{}\",\"x, {e}\"",
                10 * e,
                3 + j,
                splits[e % 3]
            ));
        }
    }
    rows.sort_by_key(|_| next(&mut s));
    costs.extend(rows);
    let names: Vec<String> = (0..d).map(|k| format!("f{k}")).collect();
    let mut feats = vec![format!(
        "env_id,{}{}",
        if pair { "element_id," } else { "" },
        names.join(",")
    )];
    let mut rows = Vec::new();
    for e in 0..n {
        for j in 0..if pair { l } else { 1 } {
            let v: Vec<String> = (0..d)
                .map(|_| ((next(&mut s) % 8) as f64 * 0.5).to_string())
                .collect();
            let el = if pair {
                format!("{},", 3 + j)
            } else {
                String::new()
            };
            rows.push(format!("{},{el}{}", 10 * e, v.join(",")));
        }
    }
    rows.sort_by_key(|_| next(&mut s));
    feats.extend(rows);
    (costs.join("\r\n") + "\r\n", feats.join("\n") + "\n")
}

fn csv_file(name: &str, bytes: Vec<u8>) -> DataFile {
    DataFile {
        name: name.into(),
        bytes,
        table: None,
    }
}

fn run_long(costs: &DataFile, feats: &DataFile) {
    match timed(|| parse_long(costs, feats)) {
        Ok(ds) => check_ok(&ds),
        Err(e) => check_err(&e, &[&costs.name, &feats.name]),
    }
}

proptest! {
    #![proptest_config(config(1500))]

    #[test]
    fn csv_random_files_are_parsed_or_named(c in csv_text(), f in csv_text()) {
        run_long(&csv_file("c.csv", c), &csv_file("f.csv", f));
    }

    #[test]
    fn csv_mutated_datasets_are_parsed_or_named((c, f) in long_csv()) {
        run_long(&csv_file("c.csv", c), &csv_file("f.csv", f));
    }
}

// ---------------------------------------------------------------- VW

fn vw_token() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (1usize..5, -2.0f64..2.0).prop_map(|(k, v)| format!("{k}:{v}")),
        1 => select(vec![
            "99999999999:1", "1000000:1", "1000001:1", "0:1", "-1:1", "18446744073709551616:1",
            "1:NaN", "1:inf", "1:", ":1", "1", "2:1:1", "1:1e400", "+3:1",
        ])
        .prop_map(String::from),
    ]
}

fn vw_line() -> impl Strategy<Value = String> {
    (
        select(vec!["0", "1", "1.0", "0.5", "x", "-0"]),
        0u8..4,
        select(vec!["qf", "sf", "", "qf qf"]),
        prop::collection::vec(vw_token(), 0..5),
        any::<bool>(),
    )
        .prop_map(|(label, env, ns, toks, second)| {
            let mut s = format!("{label} 1 1 {env}|{ns} {}", toks.join(" "));
            if second {
                s.push_str(" |sf 1:0.5");
            }
            s
        })
}

/// VW text: environments of lines, blank lines between them, then mutated.
fn vw_text() -> impl Strategy<Value = Vec<u8>> {
    (
        prop::collection::vec(prop::collection::vec(vw_line(), 1..4), 0..5),
        select(vec!["\n", "\r\n"]),
        any::<bool>(),
        edits(),
    )
        .prop_map(|(envs, nl, bom, ed)| {
            let mut s = if bom {
                "\u{feff}".to_string()
            } else {
                String::new()
            };
            for lines in envs {
                for l in lines {
                    s.push_str(&l);
                    s.push_str(nl);
                }
                s.push_str(nl);
            }
            mutate(s.into_bytes(), &ed)
        })
}

/// Two well-formed VW splits of one shape: `n` environments each of `l` lines
/// with `d` features, mutated.
fn vw_valid() -> impl Strategy<Value = (Vec<u8>, Vec<u8>)> {
    (
        1usize..4,
        1usize..5,
        1usize..5,
        1usize..5,
        any::<u64>(),
        edits(),
        edits(),
    )
        .prop_map(|(l, d, n1, n2, seed, e1, e2)| {
            (
                vw_split(n1, l, d, seed, &e1),
                vw_split(n2, l, d, seed ^ 1, &e2),
            )
        })
}

fn vw_split(n: usize, l: usize, d: usize, seed: u64, ed: &[(Index, u8, u8)]) -> Vec<u8> {
    {
        let mut s = seed;
        let mut text = String::new();
        for e in 0..n {
            for _ in 0..l {
                let f: Vec<String> = (1..=d)
                    .map(|k| format!("{k}:{}", (next(&mut s) % 5) as f64 / 2.0))
                    .collect();
                text.push_str(&format!(
                    "{} 1 1 {e}|qf {} |sf 1:1\n",
                    next(&mut s) % 2,
                    f.join(" ")
                ));
            }
            text.push('\n');
        }
        mutate(text.into_bytes(), ed)
    }
}

fn run_vw(parts: &[Vec<u8>], namespace: Option<&str>) {
    let names = ["t.txt", "v.txt"];
    let out = timed(|| {
        let mut ds = Vec::new();
        for (name, bytes) in names.iter().zip(parts) {
            let text = utf8(name, bytes)?;
            ds.push(parse_vw(name, text, "train", namespace)?);
        }
        Dataset::concat(ds)
    });
    match out {
        Ok(ds) => check_ok(&ds),
        Err(e) => check_err(&e, &names),
    }
}

proptest! {
    #![proptest_config(config(1500))]

    #[test]
    fn vw_random_text_is_parsed_or_named(a in vw_text(), b in vw_text(), ns in any::<bool>()) {
        run_vw(&[a, b], ns.then_some("qf"));
    }

    #[test]
    fn vw_mutated_datasets_are_parsed_or_named((a, b) in vw_valid(), ns in any::<bool>()) {
        run_vw(&[a, b], ns.then_some("qf"));
    }
}

// ---------------------------------------------------------------- Parquet

/// The Arrow types a column may be written as.
#[derive(Debug, Clone, Copy)]
enum Kind {
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
    Bool,
    Utf8,
    LargeUtf8,
    Dict,
    ListF64,
    LargeListF32,
    Fixed2F64,
}

const KINDS: [Kind; 17] = [
    Kind::I8,
    Kind::I16,
    Kind::I32,
    Kind::I64,
    Kind::U8,
    Kind::U16,
    Kind::U32,
    Kind::U64,
    Kind::F32,
    Kind::F64,
    Kind::Bool,
    Kind::Utf8,
    Kind::LargeUtf8,
    Kind::Dict,
    Kind::ListF64,
    Kind::LargeListF32,
    Kind::Fixed2F64,
];

const WORDS: [&str; 4] = ["train", "validation", "test", "x, y"];

fn word(x: i64) -> &'static str {
    WORDS[x.rem_euclid(4) as usize]
}

fn list(x: i64) -> Vec<f64> {
    (0..x.rem_euclid(3)).map(|k| k as f64 + 0.5).collect()
}

/// The column `vals` written as `kind` (None: a null).
fn arrow_array(kind: Kind, vals: &[Option<i64>]) -> ArrayRef {
    let it = || vals.iter().copied();
    match kind {
        Kind::I8 => Arc::new(Int8Array::from_iter(it().map(|v| v.map(|x| x as i8)))),
        Kind::I16 => Arc::new(Int16Array::from_iter(it().map(|v| v.map(|x| x as i16)))),
        Kind::I32 => Arc::new(Int32Array::from_iter(it().map(|v| v.map(|x| x as i32)))),
        Kind::I64 => Arc::new(Int64Array::from_iter(it())),
        Kind::U8 => Arc::new(UInt8Array::from_iter(it().map(|v| v.map(|x| x as u8)))),
        Kind::U16 => Arc::new(UInt16Array::from_iter(it().map(|v| v.map(|x| x as u16)))),
        Kind::U32 => Arc::new(UInt32Array::from_iter(it().map(|v| v.map(|x| x as u32)))),
        Kind::U64 => Arc::new(UInt64Array::from_iter(it().map(|v| v.map(|x| x as u64)))),
        Kind::F32 => Arc::new(Float32Array::from_iter(
            it().map(|v| v.map(|x| x as f32 / 4.0)),
        )),
        Kind::F64 => Arc::new(Float64Array::from_iter(
            it().map(|v| v.map(|x| x as f64 / 4.0)),
        )),
        Kind::Bool => Arc::new(BooleanArray::from_iter(it().map(|v| v.map(|x| x % 2 == 0)))),
        Kind::Utf8 => Arc::new(StringArray::from_iter(it().map(|v| v.map(word)))),
        Kind::LargeUtf8 => Arc::new(LargeStringArray::from_iter(it().map(|v| v.map(word)))),
        Kind::Dict => Arc::new(DictionaryArray::<Int32Type>::from_iter(
            it().map(|v| v.map(word)),
        )),
        Kind::ListF64 => Arc::new(ListArray::from_iter_primitive::<Float64Type, _, _>(
            it().map(|v| v.map(|x| list(x).into_iter().map(Some))),
        )),
        Kind::LargeListF32 => Arc::new(LargeListArray::from_iter_primitive::<Float32Type, _, _>(
            it().map(|v| v.map(|x| list(x).into_iter().map(|y| Some(y as f32)))),
        )),
        Kind::Fixed2F64 => Arc::new(
            FixedSizeListArray::from_iter_primitive::<Float64Type, _, _>(
                it().map(|v| v.map(|x| [Some(x as f64), Some(-0.25)])),
                2,
            ),
        ),
    }
}

/// What the import reader must give for `vals` written as `kind` (no nulls),
/// or None if it must refuse them.
fn expected(kind: Kind, vals: &[i64]) -> Option<Column> {
    let v = vals.iter().copied();
    let lists = |f: &dyn Fn(i64) -> Vec<f64>| Column::f64_list(vals.iter().map(|&x| f(x)));
    Some(match kind {
        Kind::I8 => Column::I64(v.map(|x| x as i8 as i64).collect()),
        Kind::I16 => Column::I64(v.map(|x| x as i16 as i64).collect()),
        Kind::I32 => Column::I64(v.map(|x| x as i32 as i64).collect()),
        Kind::I64 => Column::I64(v.collect()),
        Kind::U8 => Column::I64(v.map(|x| x as u8 as i64).collect()),
        Kind::U16 => Column::I64(v.map(|x| x as u16 as i64).collect()),
        Kind::U32 => Column::I64(v.map(|x| x as u32 as i64).collect()),
        Kind::U64 => {
            if vals.iter().any(|&x| x < 0) {
                return None;
            }
            Column::I64(v.collect())
        }
        Kind::F32 => Column::F64(v.map(|x| (x as f32 / 4.0) as f64).collect()),
        Kind::F64 => Column::F64(v.map(|x| x as f64 / 4.0).collect()),
        Kind::Bool => Column::Bool(v.map(|x| x % 2 == 0).collect()),
        Kind::Utf8 | Kind::LargeUtf8 | Kind::Dict => {
            Column::Str(v.map(|x| word(x).to_string()).collect())
        }
        Kind::ListF64 | Kind::LargeListF32 => lists(&list),
        Kind::Fixed2F64 => lists(&|x| vec![x as f64, -0.25]),
    })
}

fn compression() -> impl Strategy<Value = Compression> {
    select(vec![
        Compression::UNCOMPRESSED,
        Compression::SNAPPY,
        Compression::ZSTD(ZstdLevel::default()),
        Compression::LZ4,
        Compression::LZ4_RAW,
        Compression::GZIP(GzipLevel::default()),
    ])
}

/// Parquet bytes of the batch, in row groups of `group` rows.
fn write(batch: &RecordBatch, codec: Compression, group: usize, dict: bool) -> Vec<u8> {
    let props = WriterProperties::builder()
        .set_compression(codec)
        .set_dictionary_enabled(dict)
        .set_max_row_group_row_count(Some(group.max(1)))
        .build();
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props)).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
    buf
}

const NAMES: [&str; 8] = [
    "env_id",
    "element_id",
    "cost",
    "split",
    "phi",
    "a",
    "__index_level_0__",
    "",
];

/// A random table: 1-5 columns of random kinds and names, 0-11 rows, some nulls.
type Spec = Vec<(usize, Kind, Vec<Option<i64>>)>;

fn spec() -> impl Strategy<Value = Spec> {
    (0usize..12).prop_flat_map(|n| {
        prop::collection::vec(
            (
                0..NAMES.len(),
                select(KINDS.to_vec()),
                prop::collection::vec(prop::option::weighted(0.97, -3i64..300), n..=n),
            ),
            1..6,
        )
    })
}

fn batch(spec: &Spec) -> RecordBatch {
    let fields: Vec<Field> = spec
        .iter()
        .map(|(name, kind, vals)| {
            let a = arrow_array(*kind, vals);
            Field::new(NAMES[*name], a.data_type().clone(), true)
        })
        .collect();
    let arrays = spec.iter().map(|(_, k, v)| arrow_array(*k, v)).collect();
    RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).unwrap()
}

fn parquet_file(name: &str, t: crate::table::Table) -> DataFile {
    DataFile {
        name: name.into(),
        bytes: Vec::new(),
        table: Some(t),
    }
}

proptest! {
    #![proptest_config(config(600))]

    /// Random tables in random types and codecs: the reader gives exactly the
    /// values written, or refuses what it must (nulls, duplicate names, u64
    /// above i64::MAX); mutated bytes never panic; a table it gives is parsed
    /// as a costs or features file or refused with the file's name.
    #[test]
    fn parquet_random_tables_read_exactly_or_are_refused(
        spec in spec(),
        codec in compression(),
        group in 1usize..6,
        dict in any::<bool>(),
        ed in edits(),
    ) {
        let bytes = write(&batch(&spec), codec, group, dict);
        let kept: Vec<&(usize, Kind, Vec<Option<i64>>)> =
            spec.iter().filter(|c| NAMES[c.0] != "__index_level_0__").collect();
        let dup = kept.iter().enumerate().any(|(i, c)| kept[..i].iter().any(|d| d.0 == c.0));
        let null = kept.iter().any(|c| c.2.iter().any(Option::is_none));
        let want: Option<Vec<(String, Column)>> = kept
            .iter()
            .map(|(name, kind, vals)| {
                let vals: Vec<i64> = vals.iter().flatten().copied().collect();
                expected(*kind, &vals).map(|c| (NAMES[*name].to_string(), c))
            })
            .collect();
        match timed(|| read_parquet_import(bytes.clone())) {
            Ok((t, _)) => {
                prop_assert!(!dup && !null, "accepted duplicates or nulls: {spec:?}");
                let want = want.expect("refused u64 accepted");
                prop_assert_eq!(t.columns(), &want[..]);
            }
            Err(e) => {
                prop_assert!(dup || null || want.is_none(), "refused a valid table: {e}");
                prop_assert!(!e.to_string().is_empty());
            }
        }
        // Mutated bytes: any outcome but a panic or a hang.
        let bad = mutate(bytes, &ed);
        if let Ok((t, _)) = timed(|| read_parquet_import(bad)) {
            let (c, f) = long_dataset_csv(2, 2, 1, false, 1);
            run_long(&parquet_file("c.parquet", t.clone()), &csv_file("f.csv", f.into_bytes()));
            run_long(&csv_file("c.csv", c.into_bytes()), &parquet_file("f.parquet", t));
        }
    }
}

/// A valid dataset as Parquet in random types: ids of any integer kind (or
/// f64), costs f32/f64, split plain/large/dictionary, phi a list kind or wide
/// columns; the same dataset as CSV.
fn long_parquet(
    n: usize,
    l: usize,
    ids: [Kind; 2],
    cost32: bool,
    split: Kind,
    phi: Kind,
    seed: u64,
) -> (RecordBatch, RecordBatch, String, String) {
    let mut s = seed;
    let mut rows: Vec<(i64, i64, f64, &str)> = Vec::new();
    for e in 0..n as i64 {
        for j in 0..l as i64 {
            rows.push((
                7 * e,
                2 + j,
                (next(&mut s) % 16) as f64 / 4.0 - 1.0,
                WORDS[(e % 3) as usize],
            ));
        }
    }
    rows.sort_by_key(|_| next(&mut s));
    let id_col = |k: Kind, v: Vec<i64>| -> ArrayRef {
        match k {
            Kind::F64 => Arc::new(Float64Array::from_iter_values(v.iter().map(|&x| x as f64))),
            k => arrow_array(k, &v.into_iter().map(Some).collect::<Vec<_>>()),
        }
    };
    let cost: ArrayRef = if cost32 {
        Arc::new(Float32Array::from_iter_values(
            rows.iter().map(|r| r.2 as f32),
        ))
    } else {
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.2)))
    };
    let split_vals: Vec<Option<i64>> = rows
        .iter()
        .map(|r| Some(WORDS.iter().position(|w| *w == r.3).unwrap() as i64))
        .collect();
    let costs = RecordBatch::try_from_iter([
        ("env_id", id_col(ids[0], rows.iter().map(|r| r.0).collect())),
        (
            "element_id",
            id_col(ids[1], rows.iter().map(|r| r.1).collect()),
        ),
        ("cost", cost),
        ("split", arrow_array(split, &split_vals)),
    ])
    .unwrap();
    let mut csv_c = vec!["env_id,element_id,cost,split".to_string()];
    csv_c.extend(
        rows.iter()
            .map(|r| format!("{},{},{},{}", r.0, r.1, r.2, r.3)),
    );
    // phi(x): one row per environment, d = 2 features in [-1, 1] (exact in f32).
    let mut envs: Vec<i64> = (0..n as i64).map(|e| 7 * e).collect();
    envs.sort_by_key(|_| next(&mut s));
    let feats: Vec<[f64; 2]> = envs
        .iter()
        .map(|_| {
            [
                (next(&mut s) % 9) as f64 / 4.0 - 1.0,
                (next(&mut s) % 9) as f64 / 4.0 - 1.0,
            ]
        })
        .collect();
    let env_col = id_col(ids[0], envs.clone());
    let features = match phi {
        Kind::ListF64 => RecordBatch::try_from_iter([
            ("env_id", env_col),
            (
                "phi",
                Arc::new(ListArray::from_iter_primitive::<Float64Type, _, _>(
                    feats.iter().map(|f| Some(f.map(Some))),
                )) as ArrayRef,
            ),
        ]),
        Kind::LargeListF32 => RecordBatch::try_from_iter([
            ("env_id", env_col),
            (
                "phi",
                Arc::new(LargeListArray::from_iter_primitive::<Float32Type, _, _>(
                    feats.iter().map(|f| Some(f.map(|x| Some(x as f32)))),
                )) as ArrayRef,
            ),
        ]),
        Kind::Fixed2F64 => RecordBatch::try_from_iter([
            ("env_id", env_col),
            (
                "phi",
                Arc::new(
                    FixedSizeListArray::from_iter_primitive::<Float64Type, _, _>(
                        feats.iter().map(|f| Some(f.map(Some))),
                        2,
                    ),
                ) as ArrayRef,
            ),
        ]),
        _ => RecordBatch::try_from_iter([
            ("env_id", env_col),
            (
                "a",
                Arc::new(Float32Array::from_iter_values(
                    feats.iter().map(|f| f[0] as f32),
                )) as ArrayRef,
            ),
            (
                "b",
                Arc::new(Float64Array::from_iter_values(feats.iter().map(|f| f[1]))) as ArrayRef,
            ),
        ]),
    }
    .unwrap();
    let mut csv_f = vec!["env_id,a,b".to_string()];
    csv_f.extend(
        envs.iter()
            .zip(&feats)
            .map(|(e, f)| format!("{e},{},{}", f[0], f[1])),
    );
    (costs, features, csv_c.join("\n"), csv_f.join("\n"))
}

proptest! {
    #![proptest_config(config(300))]

    /// The same dataset as Parquet (random types, codecs, row groups) and as
    /// CSV parses to the same dataset; mutated, it never panics.
    #[test]
    fn parquet_datasets_match_csv(
        n in 1usize..6,
        l in 1usize..4,
        ids in [select(vec![Kind::I8, Kind::I16, Kind::I32, Kind::I64, Kind::U8, Kind::U16, Kind::U32, Kind::U64, Kind::F64]), select(vec![Kind::I8, Kind::U16, Kind::I64, Kind::U64, Kind::F64])],
        cost32 in any::<bool>(),
        split in select(vec![Kind::Utf8, Kind::LargeUtf8, Kind::Dict]),
        phi in select(vec![Kind::ListF64, Kind::LargeListF32, Kind::Fixed2F64, Kind::F64]),
        codec in compression(),
        group in 1usize..8,
        dict in any::<bool>(),
        seed in any::<u64>(),
        ec in edits(),
        ef in edits(),
    ) {
        let (cb, fb, cc, fc) = long_parquet(n, l, ids, cost32, split, phi, seed);
        let cbytes = write(&cb, codec, group, dict);
        let fbytes = write(&fb, codec, group, dict);
        let read = |b: &[u8]| timed(|| read_parquet_import(b.to_vec()));
        let ct = read(&cbytes).unwrap().0;
        let ft = read(&fbytes).unwrap().0;
        let from_parquet = parse_long(&parquet_file("c.parquet", ct), &parquet_file("f.parquet", ft)).unwrap();
        let from_csv = parse_long(&csv_file("c.csv", cc.into_bytes()), &csv_file("f.csv", fc.into_bytes())).unwrap();
        prop_assert_eq!(&from_parquet.costs, &from_csv.costs);
        prop_assert_eq!(&from_parquet.phi, &from_csv.phi);
        prop_assert_eq!(
            from_parquet.envs.iter().map(|e| (&e.0, e.2)).collect::<Vec<_>>(),
            from_csv.envs.iter().map(|e| (&e.0, e.2)).collect::<Vec<_>>()
        );
        check_ok(&from_parquet);
        // Mutated: any outcome but a panic or a hang.
        let c = read(&mutate(cbytes, &ec));
        let f = read(&mutate(fbytes, &ef));
        if let (Ok((c, _)), Ok((f, _))) = (c, f) {
            run_long(&parquet_file("c.parquet", c), &parquet_file("f.parquet", f));
        }
    }
}

/// Two one-byte corruptions the fuzzer found that make the parquet crate
/// (60.2) panic inside its column reader (a dictionary-encoded page without a
/// dictionary; an encoding byte turned into BYTE_STREAM_SPLIT, then an index out
/// of bounds). The import reader turns them into errors, printing nothing.
#[test]
fn parquet_decoder_panics_become_errors() {
    for (seed, at, byte) in [(16u64, 1109usize, 1u8), (1939, 101, 18)] {
        let split = if seed % 2 == 0 {
            Kind::Utf8
        } else {
            Kind::Dict
        };
        let (costs, ..) = long_parquet(
            4,
            3,
            [Kind::I64, Kind::I32],
            false,
            split,
            Kind::ListF64,
            seed,
        );
        let codec = if seed % 2 == 0 {
            Compression::UNCOMPRESSED
        } else {
            Compression::SNAPPY
        };
        let mut bytes = write(&costs, codec, 7, seed % 3 != 0);
        bytes[at] = byte;
        // The store's strict reader catches the same panic.
        let strict = crate::io::read_parquet(bytes.clone())
            .unwrap_err()
            .to_string();
        assert!(
            strict.starts_with("corrupt file: the Parquet decoder failed ("),
            "{strict}"
        );
        let e = read_parquet_import(bytes).unwrap_err().to_string();
        // The decoder's panic, caught (not one of the footer checks' own errors).
        assert!(
            e.starts_with("corrupt file: the Parquet decoder failed ("),
            "{e}"
        );
    }
}
