//! Parsers for imported datasets: pure functions from file contents to a
//! [`Dataset`], with errors that name the file, the line and the problem.

use std::collections::BTreeMap;

use crate::domains::{DataFile, DomainError};
use crate::table::{Column, Table};

/// A dataset in memory: n environments x L elements.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Per environment: (split, source file, id in the source).
    pub envs: Vec<(String, String, i64)>,
    pub l: usize,
    /// Feature dimension.
    pub d: usize,
    /// phi(x, xi) (true) or phi(x) (false).
    pub pair: bool,
    /// n x l.
    pub costs: Vec<f64>,
    /// n x l x d (pair) or n x d.
    pub phi: Vec<f64>,
    /// The elements' ids in the source, in element order, where they are not 0..L-1 (a
    /// long-format costs file's `element_id`s, sorted; VW has none).
    pub elements: Option<Vec<i64>>,
}

fn data_err(file: &str, line: usize, msg: impl std::fmt::Display) -> DomainError {
    if line == 0 {
        DomainError::Data(format!("{file}: {msg}"))
    } else {
        DomainError::Data(format!("{file}:{line}: {msg}"))
    }
}

impl Dataset {
    /// Joins the per-split parts of a dataset; their shapes must agree.
    pub fn concat(parts: Vec<Dataset>) -> Result<Dataset, DomainError> {
        let mut it = parts.into_iter();
        let mut out = it
            .next()
            .ok_or_else(|| DomainError::Data("no data files".into()))?;
        for p in it {
            let file = p.envs.first().map(|e| e.1.clone()).unwrap_or_default();
            if p.l != out.l {
                return Err(data_err(
                    &file,
                    0,
                    format!(
                        "environments have {} elements, the first file's have {}",
                        p.l, out.l
                    ),
                ));
            }
            if p.d != out.d {
                return Err(data_err(
                    &file,
                    0,
                    format!(
                        "features have {} dimensions, the first file's have {}",
                        p.d, out.d
                    ),
                ));
            }
            if out.phi.len() + p.phi.len() > MAX_VALUES {
                return Err(data_err(
                    &file,
                    0,
                    format!("more than {MAX_VALUES} feature values in the dataset, lp's limit"),
                ));
            }
            out.envs.extend(p.envs);
            out.costs.extend(p.costs);
            out.phi.extend(p.phi);
        }
        Ok(out)
    }

    /// The sample table: `env_id, split, source_file, source_env, costs f64[L], phi,
    /// pair_features`, and `source_elements f64[L]` where the source's element ids are not
    /// 0..L-1.
    pub fn to_table(&self) -> Result<Table, DomainError> {
        let n = self.envs.len();
        Ok(Table::new()
            .with("env_id", Column::U32((0..n as u32).collect()))?
            .with(
                "split",
                Column::Str(self.envs.iter().map(|e| e.0.clone()).collect()),
            )?
            .with(
                "source_file",
                Column::Str(self.envs.iter().map(|e| e.1.clone()).collect()),
            )?
            .with(
                "source_env",
                Column::I64(self.envs.iter().map(|e| e.2).collect()),
            )?
            .with(
                "costs",
                Column::F64Fixed {
                    width: self.l,
                    values: self.costs.clone(),
                },
            )?
            .with(
                "phi",
                Column::F64Fixed {
                    width: if self.pair { self.l * self.d } else { self.d },
                    values: self.phi.clone(),
                },
            )?
            .with("pair_features", Column::Bool(vec![self.pair; n]))
            .and_then(|t| match &self.elements {
                // The library names the elements by these (an f64 holds every u32 id).
                Some(ids) => t.with(
                    "source_elements",
                    Column::F64Fixed {
                        width: self.l,
                        values: (0..n).flat_map(|_| ids.iter().map(|&j| j as f64)).collect(),
                    },
                ),
                None => Ok(t),
            })?)
    }
}

/// Decodes a text file (VW): UTF-8, with or without a byte-order mark; an
/// invalid byte is reported with its line.
pub fn utf8<'a>(file: &str, bytes: &'a [u8]) -> Result<&'a str, DomainError> {
    if bytes.starts_with(&[0xff, 0xfe]) || bytes.starts_with(&[0xfe, 0xff]) {
        return Err(data_err(
            file,
            0,
            "UTF-16 text; lp reads UTF-8 (save the file as UTF-8)",
        ));
    }
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        data_err(file, line, "not UTF-8 text")
    })
}

/// A value as the user wrote it, for error messages: text in quotes (control
/// characters escaped), numbers as numbers.
fn shown(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for (n, ch) in s.chars().enumerate() {
        if n == 80 {
            out.push_str("...");
            break;
        }
        if ch.is_control() {
            out.extend(ch.escape_default());
        } else {
            out.push(ch);
        }
    }
    out.push('"');
    out
}

/// A column name for messages: in backticks, control characters escaped.
fn col(name: &str) -> String {
    let mut out = String::from("`");
    for ch in name.chars() {
        if ch.is_control() {
            out.extend(ch.escape_default());
        } else {
            out.push(ch);
        }
    }
    out.push('`');
    out
}

/// Parses a VW feature index: an integer from 1 to [`MAX_FEATURE_DIM`].
fn vw_index(file: &str, line: usize, k: &str) -> Result<usize, DomainError> {
    let above = || {
        data_err(
            file,
            line,
            format!(
                "feature index {} is above lp's limit of {MAX_FEATURE_DIM} dimensions",
                shown(k)
            ),
        )
    };
    match k.parse::<u64>() {
        Ok(k) if k > MAX_FEATURE_DIM as u64 => Err(above()),
        Ok(k) if k >= 1 => Ok(k as usize),
        Err(e) if *e.kind() == std::num::IntErrorKind::PosOverflow => Err(above()),
        _ => Err(data_err(
            file,
            line,
            format!("feature index {} is not an integer >= 1", shown(k)),
        )),
    }
}

/// One environment of a VW file while it is read.
struct VwEnv {
    line: usize,
    id: i64,
    costs: Vec<f64>,
    phi: Vec<f64>,
}

/// Parses one split of Vowpal Wabbit text (see the module docs of `import`).
/// `namespace` selects the feature namespace (default: the first on each line).
/// Linear in the size of the text; refuses a feature index above
/// [`MAX_FEATURE_DIM`] and a dataset above [`MAX_VALUES`] feature values.
pub fn parse_vw(
    file: &str,
    text: &str,
    split: &str,
    namespace: Option<&str>,
) -> Result<Dataset, DomainError> {
    parse_vw_bounded(file, text, split, namespace, MAX_VALUES)
}

/// [`parse_vw`] with at most `max_values` feature values.
fn parse_vw_bounded(
    file: &str,
    text: &str,
    split: &str,
    namespace: Option<&str>,
    max_values: usize,
) -> Result<Dataset, DomainError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut ds = Dataset {
        envs: Vec::new(),
        l: 0,
        d: 0,
        pair: true,
        costs: Vec::new(),
        phi: Vec::new(),
        elements: None,
    };
    // The feature dimension, once the first line has set it (it may be 0 there).
    // With the line that set it, for the message when another line disagrees (the odd
    // one may be either).
    let mut dims: Option<(usize, usize)> = None;
    let mut cur: Option<VwEnv> = None;
    // The first environment's id and line, which set the library size.
    let mut first: Option<(i64, usize)> = None;
    // Each environment's first line: an id that comes back later in the file would
    // count its environment twice.
    let mut starts: std::collections::HashMap<i64, usize> = Default::default();
    let mut flush = |cur: &mut Option<VwEnv>, ds: &mut Dataset| -> Result<(), DomainError> {
        if let Some(env) = cur.take() {
            if let Some(&earlier) = starts.get(&env.id) {
                return Err(data_err(
                    file,
                    env.line,
                    format!(
                        "environment {} appears twice in the file (its first block starts at \
                         line {earlier})",
                        env.id
                    ),
                ));
            }
            starts.insert(env.id, env.line);
            if ds.l == 0 {
                ds.l = env.costs.len();
                first = Some((env.id, env.line));
            } else if env.costs.len() != ds.l {
                let (id0, line0) = first.unwrap_or_default();
                return Err(data_err(
                    file,
                    env.line,
                    format!(
                        "environment {} has {} elements, environment {id0} (line {line0}) has {}",
                        env.id,
                        env.costs.len(),
                        ds.l
                    ),
                ));
            }
            ds.envs.push((split.to_string(), file.to_string(), env.id));
            ds.costs.extend(env.costs);
            ds.phi.extend(env.phi);
        }
        Ok(())
    };
    for (i, raw) in text.lines().enumerate() {
        let lineno = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            flush(&mut cur, &mut ds)?;
            continue;
        }
        let mut parts = line.split('|');
        let header = parts.next().unwrap_or_default();
        let h: Vec<&str> = header.split_whitespace().take(5).collect();
        if h.len() != 4 {
            return Err(data_err(
                file,
                lineno,
                format!(
                    "expected `LABEL IMPORTANCE SIZE ENV_ID|namespace i:v ...`, found {}",
                    shown(header.trim())
                ),
            ));
        }
        let label: f64 = h[0].parse().map_err(|_| {
            data_err(
                file,
                lineno,
                format!("label {} is not a number", shown(h[0])),
            )
        })?;
        if label != 0.0 && label != 1.0 {
            return Err(data_err(
                file,
                lineno,
                format!("label {} is not 0 or 1", shown(h[0])),
            ));
        }
        // lp does not weight examples: a weight other than 1 would be dropped silently.
        if h[1].parse::<f64>().ok() != Some(1.0) {
            return Err(data_err(
                file,
                lineno,
                format!(
                    "importance {} is not 1 (lp gives every example the same weight)",
                    shown(h[1])
                ),
            ));
        }
        let env: i64 = h[3].parse().map_err(|_| {
            data_err(
                file,
                lineno,
                format!("environment id {} is not an integer", shown(h[3])),
            )
        })?;
        let mut chosen = None;
        for ns in parts {
            let mut toks = ns.split_whitespace();
            let name = toks.next().unwrap_or_default();
            if namespace.is_none_or(|want| want == name) {
                chosen = Some(toks);
                break;
            }
        }
        let Some(toks) = chosen else {
            return Err(data_err(
                file,
                lineno,
                match namespace {
                    Some(n) => format!("no namespace `{n}` on this line"),
                    None => "no feature namespace on this line".to_string(),
                },
            ));
        };
        let mut feats: Vec<(usize, f64)> = Vec::new();
        for t in toks {
            let (k, v) = t.split_once(':').ok_or_else(|| {
                data_err(
                    file,
                    lineno,
                    format!("feature {} is not INDEX:VALUE", shown(t)),
                )
            })?;
            let k = vw_index(file, lineno, k)?;
            let v: f64 = v
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    data_err(
                        file,
                        lineno,
                        format!("feature value {} is not a finite number", shown(v)),
                    )
                })?;
            feats.push((k, v));
        }
        feats.sort_unstable_by_key(|f| f.0);
        if let Some(w) = feats.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(data_err(
                file,
                lineno,
                format!("feature index {} appears twice", w[0].0),
            ));
        }
        let d = feats.last().map_or(0, |f| f.0);
        match dims {
            None => dims = Some((d, lineno)),
            Some((d0, line0)) if d0 != d => {
                return Err(data_err(
                    file,
                    lineno,
                    format!(
                        "line has {d} feature dimensions (its last index), line {line0} has \
                         {d0}: every line must end at the same index (write trailing zeros, \
                         as `{}:0`)",
                        d0.max(d)
                    ),
                ))
            }
            Some(_) => {}
        }
        // Bound what the dataset allocates before allocating it.
        let held = ds.phi.len() + cur.as_ref().map_or(0, |c| c.phi.len());
        if held + d > max_values {
            return Err(data_err(
                file,
                lineno,
                format!("more than {max_values} feature values in the dataset, lp's limit"),
            ));
        }
        let mut row = vec![0.0; d];
        for (k, v) in feats {
            row[k - 1] = v;
        }
        match &mut cur {
            Some(c) if c.id == env => {
                c.costs.push(1.0 - label);
                c.phi.extend(row);
            }
            Some(c) => {
                return Err(data_err(
                    file,
                    lineno,
                    format!(
                        "environment {env} starts without a blank line after environment {}",
                        c.id
                    ),
                ))
            }
            None => {
                cur = Some(VwEnv {
                    line: lineno,
                    id: env,
                    costs: vec![1.0 - label],
                    phi: row,
                })
            }
        }
    }
    flush(&mut cur, &mut ds)?;
    if ds.envs.is_empty() {
        return Err(data_err(file, 0, "no environments in the file"));
    }
    ds.d = dims.map_or(0, |(d, _)| d);
    if ds.d == 0 {
        return Err(data_err(file, 0, "no feature values on any line"));
    }
    Ok(ds)
}

/// The largest feature dimension an imported dataset may have.
pub const MAX_FEATURE_DIM: usize = 1_000_000;

/// The most feature values (n x d, or n x L x d for phi(x, xi)) and the most
/// costs (n x L) an imported dataset may hold: 800 MB of f64 each.
pub const MAX_VALUES: usize = 100_000_000;

/// One cell of an imported table, borrowed: text as written (CSV, or a
/// Parquet string) or a typed Parquet value.
#[derive(Debug, Clone, Copy)]
enum Cell<'a> {
    Int(i64),
    Float(f64),
    Bool(bool),
    Text(&'a str),
    List(&'a [f64]),
}

impl std::fmt::Display for Cell<'_> {
    /// The value as the user wrote it (CSV) or as it is stored (Parquet).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cell::Int(i) => write!(f, "{i}"),
            Cell::Float(x) => write!(f, "{x:?}"),
            Cell::Bool(b) => write!(f, "{b}"),
            Cell::Text("") => f.write_str("an empty cell"),
            Cell::Text(s) => f.write_str(&shown(s)),
            Cell::List(v) => {
                let head: Vec<String> = v.iter().take(4).map(|x| format!("{x:?}")).collect();
                let more = if v.len() > 4 { ", ..." } else { "" };
                write!(f, "[{}{more}]", head.join(", "))
            }
        }
    }
}

/// The rows of an imported file.
enum Rows<'a> {
    /// CSV records after the header, and the line each starts on.
    Csv(Vec<csv::StringRecord>, Vec<usize>),
    Parquet(&'a Table),
}

/// An imported file's columns: from its Parquet table, or parsed as CSV with a
/// header. Cells are read in place, nothing is copied.
struct Columns<'a> {
    file: &'a str,
    names: Vec<String>,
    rows: Rows<'a>,
}

/// Line numbers from byte offsets, for records met in increasing order (so the
/// whole file is scanned once). The csv crate's own line count lags by one
/// after a CRLF line end, so lp counts itself: a line ends at LF, CRLF or a lone CR.
/// The message for a CSV record whose quoted field [`runs_to_the_end`].
pub(crate) const UNTERMINATED: &str =
    "a quoted field runs from here to the end of the file: a quote is not closed";

/// Whether an unclosed quote ran the last field of `last`, the CSV text `bytes`'s last
/// record, to the end of the file: that field holds a line end, and the file does not end
/// with the closing quote. (The csv crate reads an unclosed quote as a field of everything
/// after it, and reports nothing; a closed multi-line field ends in its quote, or has
/// fields after it.)
pub(crate) fn runs_to_the_end(bytes: &[u8], last: &csv::StringRecord) -> bool {
    let end = bytes.trim_ascii_end().last().copied();
    end != Some(b'"')
        && last
            .iter()
            .next_back()
            .is_some_and(|f| f.contains(['\n', '\r']))
}

#[derive(Default)]
pub(crate) struct LineCursor {
    byte: usize,
    line: usize,
}

impl LineCursor {
    /// The line of the first character at or after `byte` that is not a line end.
    pub(crate) fn line_at(&mut self, bytes: &[u8], byte: u64) -> usize {
        let mut start = (byte as usize).min(bytes.len());
        while start < bytes.len() && matches!(bytes[start], b'\r' | b'\n') {
            start += 1;
        }
        if start < self.byte {
            *self = LineCursor::default();
        }
        for i in self.byte..start {
            let b = bytes[i];
            if b == b'\n' || (b == b'\r' && bytes.get(i + 1) != Some(&b'\n')) {
                self.line += 1;
            }
        }
        self.byte = start;
        self.line + 1
    }
}

/// The largest id lp's tables hold (`env_id`, `element_id` are u32).
const MAX_ID: i64 = u32::MAX as i64;

impl<'a> Columns<'a> {
    fn read(f: &'a DataFile) -> Result<Self, DomainError> {
        match &f.table {
            Some(t) => Ok(Columns {
                file: &f.name,
                names: t.columns().iter().map(|(n, _)| n.clone()).collect(),
                rows: Rows::Parquet(t),
            }),
            None => Self::csv(f),
        }
    }

    /// CSV as Excel, pandas, polars and R write it: RFC 4180 quoting, LF or CRLF
    /// line ends, an optional UTF-8 byte-order mark, spaces around fields
    /// ignored, blank lines skipped.
    fn csv(f: &'a DataFile) -> Result<Self, DomainError> {
        let file = f.name.as_str();
        let bytes = &f.bytes[..];
        if bytes.starts_with(&[0xff, 0xfe]) || bytes.starts_with(&[0xfe, 0xff]) {
            return Err(data_err(
                file,
                0,
                "UTF-16 text; lp reads CSV as UTF-8 (save the file as UTF-8)",
            ));
        }
        let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let mut names: Option<Vec<String>> = None;
        let mut records = Vec::new();
        let mut lines = Vec::new();
        let mut cursor = LineCursor::default();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| {
                let line = e
                    .position()
                    .map_or(0, |p| LineCursor::default().line_at(bytes, p.byte()));
                match e.kind() {
                    csv::ErrorKind::Utf8 { .. } => data_err(file, line, "not UTF-8 text"),
                    _ => data_err(file, line, e),
                }
            })?;
            let line = rec
                .position()
                .map_or(0, |p| cursor.line_at(bytes, p.byte()));
            if rec.len() == 1 && rec[0].is_empty() {
                continue; // a blank line
            }
            match &names {
                None => {
                    let h: Vec<String> = rec.iter().map(str::to_string).collect();
                    // Column name -> its first column (a map: a header may be wide).
                    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
                    for (i, n) in h.iter().enumerate() {
                        if n.is_empty() {
                            continue;
                        }
                        if let Some(&j) = seen.get(n.as_str()) {
                            return Err(data_err(
                                file,
                                line,
                                format!(
                                    "columns {} and {} are both named {}",
                                    j + 1,
                                    i + 1,
                                    col(n)
                                ),
                            ));
                        }
                        seen.insert(n, i);
                    }
                    names = Some(h);
                }
                Some(h) => {
                    if rec.len() != h.len() {
                        return Err(data_err(
                            file,
                            line,
                            format!("{} fields, the header has {}", rec.len(), h.len()),
                        ));
                    }
                    records.push(rec);
                    lines.push(line);
                }
            }
        }
        let names = names.ok_or_else(|| data_err(file, 0, "empty file"))?;
        if let Some(line) = records
            .last()
            .zip(lines.last())
            .filter(|(r, _)| runs_to_the_end(bytes, r))
            .map(|(_, &l)| l)
        {
            return Err(data_err(file, line, UNTERMINATED));
        }
        Ok(Columns {
            file,
            names,
            rows: Rows::Csv(records, lines),
        })
    }

    fn n_rows(&self) -> usize {
        match &self.rows {
            Rows::Csv(r, _) => r.len(),
            Rows::Parquet(t) => t.n_rows(),
        }
    }

    fn has(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    fn need(&self, name: &str) -> Result<usize, DomainError> {
        self.names.iter().position(|n| n == name).ok_or_else(|| {
            let mut found: Vec<String> = self.names.iter().take(8).map(|n| col(n)).collect();
            if self.names.len() > 8 {
                found.push("...".into());
            }
            data_err(
                self.file,
                0,
                format!("no column `{name}` (the columns are {})", found.join(", ")),
            )
        })
    }

    fn cell(&self, c: usize, r: usize) -> Cell<'_> {
        match &self.rows {
            Rows::Csv(recs, _) => Cell::Text(recs[r].get(c).unwrap_or_default()),
            Rows::Parquet(t) => match &t.columns()[c].1 {
                Column::U32(v) => Cell::Int(v[r] as i64),
                Column::I64(v) => Cell::Int(v[r]),
                Column::F64(v) => Cell::Float(v[r]),
                Column::Bool(v) => Cell::Bool(v[r]),
                Column::Str(v) => Cell::Text(&v[r]),
                Column::F64Fixed { width, values } => {
                    Cell::List(&values[r * width..(r + 1) * width])
                }
                Column::F64List { offsets, values } => {
                    Cell::List(&values[offsets[r]..offsets[r + 1]])
                }
            },
        }
    }

    /// Where row `r` is: `file:LINE` (CSV, the line in the file) or `file: row N` (Parquet).
    fn at(&self, r: usize) -> String {
        match &self.rows {
            Rows::Csv(_, lines) => format!("{}:{}", self.file, lines[r]),
            Rows::Parquet(_) => format!("{}: row {}", self.file, r + 1),
        }
    }

    fn err(&self, r: usize, msg: impl std::fmt::Display) -> DomainError {
        DomainError::Data(format!("{}: {msg}", self.at(r)))
    }

    /// An id (`env_id`, `element_id`): an integer from 0 to 2^32 - 1, exactly
    /// (`5`, `5.0` and `5e0` are 5; a float id beyond 2^53 is out of range).
    fn id(&self, c: usize, r: usize) -> Result<i64, DomainError> {
        fn float_int(x: f64) -> Option<i128> {
            (x.is_finite() && x.fract() == 0.0).then_some(x as i128)
        }
        let name = &self.names[c];
        let cell = self.cell(c, r);
        let exact: Option<i128> = match cell {
            Cell::Int(i) => Some(i as i128),
            Cell::Float(x) => float_int(x),
            Cell::Text(s) => s
                .parse::<i128>()
                .ok()
                .or_else(|| s.parse::<f64>().ok().and_then(float_int)),
            Cell::Bool(_) | Cell::List(_) => None,
        };
        match exact {
            Some(i) if (0..=MAX_ID as i128).contains(&i) => Ok(i as i64),
            Some(_) => Err(self.err(
                r,
                format!(
                    "{} = {cell} is out of range: ids are integers from 0 to {MAX_ID}",
                    col(name)
                ),
            )),
            None => Err(self.err(
                r,
                format!(
                    "{} must be an integer from 0 to {MAX_ID}, found {cell}",
                    col(name)
                ),
            )),
        }
    }

    /// A number (a cost or a feature): finite.
    fn number(&self, c: usize, r: usize) -> Result<f64, DomainError> {
        let cell = self.cell(c, r);
        let x = match cell {
            Cell::Int(i) => Some(i as f64),
            Cell::Float(x) => Some(x),
            Cell::Bool(b) => Some(b as u8 as f64),
            Cell::Text(s) => s.parse::<f64>().ok(),
            Cell::List(_) => None,
        };
        match x {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(self.err(
                r,
                format!(
                    "{} must be a finite number, found {cell}",
                    col(&self.names[c])
                ),
            )),
        }
    }
}

/// Parses the long format: a costs file and a features file (CSV or Parquet).
pub fn parse_long(costs: &DataFile, features: &DataFile) -> Result<Dataset, DomainError> {
    let cf = &costs.name;
    let cc = Columns::read(costs)?;
    let env = cc.need("env_id")?;
    let el = cc.need("element_id")?;
    let cost = cc.need("cost")?;
    let split = cc.need("split")?;
    if cc.n_rows() == 0 {
        return Err(data_err(
            cf,
            0,
            "no rows: the costs file has a header but no data",
        ));
    }
    let mut by_env: BTreeMap<i64, (String, BTreeMap<i64, f64>)> = BTreeMap::new();
    let mut elements = std::collections::BTreeSet::new();
    for r in 0..cc.n_rows() {
        let e = cc.id(env, r)?;
        let j = cc.id(el, r)?;
        let c = cc.number(cost, r)?;
        let s = match cc.cell(split, r) {
            Cell::Text(s) if matches!(s, "train" | "validation" | "test") => s,
            other => {
                return Err(cc.err(
                    r,
                    format!("`split` must be train, validation or test, found {other}"),
                ))
            }
        };
        elements.insert(j);
        let entry = by_env
            .entry(e)
            .or_insert_with(|| (s.to_string(), BTreeMap::new()));
        if entry.0 != s {
            return Err(cc.err(
                r,
                format!(
                    "environment {e} is in two splits ({} here, {} before)",
                    shown(s),
                    shown(&entry.0)
                ),
            ));
        }
        if entry.1.insert(j, c).is_some() {
            return Err(cc.err(r, format!("(env {e}, element {j}) appears twice")));
        }
    }
    let l = elements.len();
    let el_index: BTreeMap<i64, usize> =
        elements.iter().enumerate().map(|(i, &j)| (j, i)).collect();
    let env_index: BTreeMap<i64, usize> = by_env.keys().enumerate().map(|(i, &e)| (e, i)).collect();
    let ids: Vec<i64> = elements.iter().copied().collect();
    let mut ds = Dataset {
        envs: Vec::new(),
        l,
        d: 0,
        pair: false,
        costs: Vec::new(),
        phi: Vec::new(),
        elements: (!ids.iter().copied().eq(0..l as i64)).then_some(ids),
    };
    for (e, (s, m)) in &by_env {
        if m.len() != l {
            let missing = elements.iter().find(|j| !m.contains_key(j));
            return Err(data_err(
                cf,
                0,
                format!(
                    "environment {e} has costs for {} elements, the file has {l}{}",
                    m.len(),
                    missing.map_or(String::new(), |j| format!(" (element {j} is missing)"))
                ),
            ));
        }
        ds.envs.push((s.clone(), cf.clone(), *e));
        ds.costs.extend(m.values());
    }

    let ff = &features.name;
    let fc = Columns::read(features)?;
    let fenv = fc.need("env_id")?;
    let pair = fc.has("element_id");
    let fel = if pair {
        Some(fc.need("element_id")?)
    } else {
        None
    };
    let value_cols: Vec<usize> = (0..fc.names.len())
        .filter(|&c| c != fenv && Some(c) != fel)
        .collect();
    if let Some(&c) = value_cols.iter().find(|&&c| fc.names[c].is_empty()) {
        return Err(data_err(
            ff,
            0,
            format!(
                "column {} has no name; every column but env_id and element_id is a feature \
                 (pandas writes its index so: use to_csv(..., index=False))",
                c + 1
            ),
        ));
    }
    if value_cols.is_empty() {
        return Err(data_err(ff, 0, "no feature columns"));
    }
    if fc.n_rows() == 0 {
        return Err(data_err(
            ff,
            0,
            "no rows: the features file has a header but no data",
        ));
    }
    let rows_needed = if pair { by_env.len() * l } else { by_env.len() };
    if fc.n_rows() != rows_needed {
        return Err(data_err(
            ff,
            0,
            format!(
                "{} rows, expected {rows_needed} (one per {} in {cf})",
                fc.n_rows(),
                if pair {
                    "environment and element"
                } else {
                    "environment"
                }
            ),
        ));
    }
    // Row-major phi, filled as rows arrive in any order.
    let mut filled = vec![false; rows_needed];
    let mut dims: Option<usize> = None;
    let mut v = Vec::new();
    for r in 0..fc.n_rows() {
        let e = fc.id(fenv, r)?;
        let ei = *env_index
            .get(&e)
            .ok_or_else(|| fc.err(r, format!("environment {e} has no costs in {cf}")))?;
        let slot = match fel {
            Some(fel) => {
                let j = fc.id(fel, r)?;
                let ji = *el_index
                    .get(&j)
                    .ok_or_else(|| fc.err(r, format!("element {j} has no costs in {cf}")))?;
                ei * l + ji
            }
            None => ei,
        };
        v.clear();
        for &c in &value_cols {
            match fc.cell(c, r) {
                Cell::List(xs) => {
                    if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                        return Err(fc.err(
                            r,
                            format!("{} has {x:?}, features must be finite", col(&fc.names[c])),
                        ));
                    }
                    v.extend_from_slice(xs);
                }
                _ => v.push(fc.number(c, r)?),
            }
            if v.len() > MAX_FEATURE_DIM {
                return Err(fc.err(
                    r,
                    format!("more than {MAX_FEATURE_DIM} feature dimensions, lp's limit"),
                ));
            }
        }
        let d = match dims {
            None => {
                let d = v.len();
                if rows_needed.saturating_mul(d) > MAX_VALUES {
                    return Err(data_err(
                        ff,
                        0,
                        format!(
                            "{rows_needed} rows of {d} features is more than {MAX_VALUES} \
                             feature values, lp's limit"
                        ),
                    ));
                }
                ds.phi = vec![0.0; rows_needed * d];
                dims = Some(d);
                d
            }
            Some(d) if v.len() != d => {
                return Err(fc.err(
                    r,
                    format!("{} feature dimensions, earlier rows have {d}", v.len()),
                ))
            }
            Some(d) => d,
        };
        if std::mem::replace(&mut filled[slot], true) {
            return Err(fc.err(
                r,
                match fel {
                    Some(fel) => format!(
                        "features for environment {e}, element {} appear twice",
                        fc.id(fel, r)?
                    ),
                    None => format!("features for environment {e} appear twice"),
                },
            ));
        }
        ds.phi[slot * d..(slot + 1) * d].copy_from_slice(&v);
    }
    ds.d = dims.unwrap_or(0);
    if ds.d == 0 {
        return Err(data_err(
            ff,
            0,
            "no feature values (the feature lists are empty)",
        ));
    }
    ds.pair = pair;
    Ok(ds)
}

#[cfg(test)]
mod tests {
    use super::*;

    const VW: &str = "1 1 1 7|qf 1:0.5 2:1.0 |sf 1:0.5 2:1.0\n0 1 1 7|qf 1:0.25 2:0.0 |sf 1:0 2:0\n\n0 1 1 8|qf 1:0.1 2:0.2\n0 1 1 8|qf 1:0.3 2:0.4\n";

    #[test]
    fn vw_parses_costs_and_features() {
        let ds = parse_vw("t.txt", VW, "train", None).unwrap();
        assert_eq!((ds.envs.len(), ds.l, ds.d), (2, 2, 2));
        assert_eq!(ds.costs, vec![0.0, 1.0, 1.0, 1.0]);
        assert_eq!(&ds.phi[..4], &[0.5, 1.0, 0.25, 0.0]);
        assert_eq!(ds.envs[1].2, 8);
    }

    #[test]
    fn vw_errors_name_file_and_line() {
        let err = |text: &str| {
            parse_vw("t.txt", text, "train", None)
                .unwrap_err()
                .to_string()
        };
        let bad_label = VW.replace("0 1 1 8|qf 1:0.1", "x 1 1 8|qf 1:0.1");
        let e = err(&bad_label);
        assert!(e.starts_with("t.txt:4:") && e.contains("label"), "{e}");
        let short = "1 1 1 7|qf 1:0.5 2:1.0\n\n0 1 1 8|qf 1:0.1 2:0.2\n0 1 1 8|qf 1:0.3 2:0.4\n";
        let e = err(short);
        assert!(
            e.contains("t.txt:3:") && e.contains("has 2 elements"),
            "{e}"
        );
        let dims = VW.replace("1:0.3 2:0.4", "1:0.3");
        let e = err(&dims);
        assert!(
            e.contains("t.txt:5:") && e.contains("feature dimensions"),
            "{e}"
        );
        let e = err("1 1 1 7|qf 1:zz\n");
        assert!(
            e.contains("t.txt:1:") && e.contains("not a finite number"),
            "{e}"
        );
        // An environment whose block comes back later in the file would count twice.
        let again = format!("{VW}\n1 1 1 7|qf 1:0.5 2:1.0\n0 1 1 7|qf 1:0.25 2:0.0\n");
        let e = err(&again);
        assert!(
            e.contains("t.txt:7:")
                && e.contains("environment 7 appears twice")
                && e.contains("line 1"),
            "{e}"
        );
        // Example weights are not used, so a weight other than 1 is refused.
        for w in ["0", "5", "x"] {
            let weighted = VW.replace("0 1 1 8|qf 1:0.3", &format!("0 {w} 1 8|qf 1:0.3"));
            let e = err(&weighted);
            assert!(
                e.contains("t.txt:5:") && e.contains("importance"),
                "{w}: {e}"
            );
        }
    }

    #[test]
    fn long_csv_round_trip_and_errors() {
        let costs = DataFile {
            name: "c.csv".into(),
            bytes: b"env_id,element_id,cost,split\n5,0,1.0,train\n5,1,0.0,train\n9,0,0.5,test\n9,1,2.0,test\n".to_vec(),
            table: None,
        };
        let feats = DataFile {
            name: "f.csv".into(),
            bytes: b"env_id,a,b\n9,1,2\n5,3,4\n".to_vec(),
            table: None,
        };
        let ds = parse_long(&costs, &feats).unwrap();
        assert_eq!(ds.costs, vec![1.0, 0.0, 0.5, 2.0]);
        assert_eq!(ds.phi, vec![3.0, 4.0, 1.0, 2.0]);
        assert!(!ds.pair);
        let missing = DataFile {
            name: "c.csv".into(),
            bytes: b"env_id,element_id,cost,split\n5,0,1.0,train\n5,1,0.0,train\n9,0,0.5,test\n"
                .to_vec(),
            table: None,
        };
        let e = parse_long(&missing, &feats).unwrap_err().to_string();
        assert!(
            e.contains("c.csv") && e.contains("environment 9 has costs for 1 elements"),
            "{e}"
        );
        let feats_bad = DataFile {
            name: "f.csv".into(),
            bytes: b"env_id,a,b\n9,1,2\n5,3\n".to_vec(),
            table: None,
        };
        let e = parse_long(&costs, &feats_bad).unwrap_err().to_string();
        assert!(e.contains("f.csv:3") && e.contains("fields"), "{e}");
    }

    fn file(name: &str, text: &str) -> DataFile {
        DataFile {
            name: name.into(),
            bytes: text.as_bytes().to_vec(),
            table: None,
        }
    }

    const COSTS: &str =
        "env_id,element_id,cost,split\n5,0,1.0,train\n5,1,0.0,train\n9,0,0.5,test\n9,1,-2.0,test\n";
    const FEATS: &str = "env_id,a,b\n9,1,2\n5,3,4\n";

    fn long(c: &str, f: &str) -> Result<Dataset, String> {
        parse_long(&file("c.csv", c), &file("f.csv", f)).map_err(|e| e.to_string())
    }

    #[test]
    fn csv_quoted_fields_may_hold_commas_quotes_and_line_breaks() {
        let c = "env_id,element_id,cost,split,note\n5,0,1.0,\"train\",\"a, b\"\n\"5\",1,0.0,train,\"say \"\"hi\"\"\"\n9,0,0.5,test,x\n9,1,-2.0,test,\"two\nlines\"\n";
        let f = "\"env_id\",\"a\",\"b\"\n9,\"1\",2\n5,3,4\n";
        assert_eq!(long(c, f).unwrap(), long(COSTS, FEATS).unwrap());
    }

    #[test]
    fn csv_unclosed_quote_is_named_where_it_opens() {
        // The csv crate reads the rest of the file into the field, and says nothing.
        let f = "env_id,a,b\n9,1,\"2\n5,3,4\n";
        let e = long(COSTS, f).unwrap_err();
        assert!(
            e.starts_with("f.csv:2: a quoted field runs from here"),
            "{e}"
        );
        let e = crate::predict::decode("e.csv", b"obs,x\n1,\"a\n2,b\n".to_vec()).unwrap_err();
        assert!(
            e.starts_with("e.csv:2: a quoted field runs from here"),
            "{e}"
        );
        // A closed multi-line field is a field, at the end (see the test above) or before
        // the last.
        let c = "env_id,element_id,cost,split,note\n5,0,1.0,train,x\n5,1,0.0,train,x\n9,0,0.5,test,x\n9,1,-2.0,\"te\nst\",x\n";
        let e = long(c, FEATS).unwrap_err();
        assert!(
            e.contains("`split` must be train, validation or test"),
            "{e}"
        );
    }

    #[test]
    fn csv_byte_order_mark_and_crlf_line_ends_are_read() {
        let want = long(COSTS, FEATS).unwrap();
        let bom = |s: &str| format!("\u{feff}{s}");
        assert_eq!(long(&bom(COSTS), &bom(FEATS)).unwrap(), want);
        let crlf = |s: &str| s.replace('\n', "\r\n");
        assert_eq!(long(&crlf(COSTS), &crlf(FEATS)).unwrap(), want);
        assert_eq!(long(&bom(&crlf(COSTS)), &crlf(FEATS)).unwrap(), want);
    }

    #[test]
    fn csv_errors_name_the_physical_line() {
        // Line 2 is blank, the record on lines 3-4 has a quoted line break.
        let c = "env_id,element_id,cost,split,note\n\n5,0,1.0,train,\"two\nlines\"\n5,1,0.0,train,x\n9,0,abc,test,x\n9,1,2.0,test,x\n";
        let e = long(c, FEATS).unwrap_err();
        assert!(e.starts_with("c.csv:6: "), "{e}");
        let e = long(COSTS, "env_id,a,b\r\n9,1,2\r\n5,3,x\r\n").unwrap_err();
        assert!(e.starts_with("f.csv:3: ") && e.contains("`b`"), "{e}");
        let e = long(COSTS, "env_id,a,b\n9,1,2\n\n5,3\n").unwrap_err();
        assert!(e.starts_with("f.csv:4: ") && e.contains("2 fields"), "{e}");
    }

    #[test]
    fn errors_show_the_value_as_written() {
        let e = long(&COSTS.replace("0.5", "NaN"), FEATS).unwrap_err();
        assert_eq!(e, "c.csv:4: `cost` must be a finite number, found \"NaN\"");
        let e = long(&COSTS.replace("0.5", "1e999"), FEATS).unwrap_err();
        assert!(e.ends_with("found \"1e999\""), "{e}");
        let e = long(&COSTS.replace("9,0,0.5,test", "9,0,0.5,Test"), FEATS).unwrap_err();
        assert_eq!(
            e,
            "c.csv:4: `split` must be train, validation or test, found \"Test\""
        );
        let e = long(&COSTS.replace("9,0,", "9.5,0,"), FEATS).unwrap_err();
        assert!(
            e.starts_with("c.csv:4: `env_id` must be an integer") && e.ends_with("found \"9.5\""),
            "{e}"
        );
        let e = long(COSTS, "env_id,a,b\n9,1,inf\n5,3,4\n").unwrap_err();
        assert_eq!(e, "f.csv:2: `b` must be a finite number, found \"inf\"");
        let e = long(COSTS, "env_id,a,b\n9,1,\n5,3,4\n").unwrap_err();
        assert!(e.ends_with("found an empty cell"), "{e}");
        // A list cell in a costs file (Parquet) is shown as a list.
        let mut c = parquet_costs(vec!["train", "train", "test", "test"]);
        let t = c.table.take().unwrap();
        let mut t2 = Table::new();
        for (name, col) in t.columns() {
            let col = if name == "cost" {
                Column::f64_list([vec![1.0], vec![0.5, 2.0], vec![], vec![1.0]])
            } else {
                col.clone()
            };
            t2.push(name.clone(), col).unwrap();
        }
        c.table = Some(t2);
        let e = parse_long(&c, &file("f.csv", FEATS))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "c.parquet: row 1: `cost` must be a finite number, found [1.0]"
        );
    }

    #[test]
    fn ids_beyond_2_pow_53_are_refused_not_rounded() {
        let big = "9007199254740993"; // 2^53 + 1: rounds to 2^53 as f64
        let c = COSTS.replace("9,", &format!("{big},"));
        let f = FEATS.replace("9,", &format!("{big},"));
        let e = long(&c, &f).unwrap_err();
        assert!(
            e.starts_with("c.csv:4: `env_id` = \"9007199254740993\" is out of range"),
            "{e}"
        );
        let e = long(&COSTS.replace("9,1,", "9,1e300,"), FEATS).unwrap_err();
        assert!(
            e.contains("`element_id` = \"1e300\" is out of range"),
            "{e}"
        );
    }

    #[test]
    fn ids_outside_u32_are_refused() {
        let ok = long(
            &COSTS.replace("9,", "4294967295,"),
            &FEATS.replace("9,", "4294967295,"),
        );
        assert_eq!(ok.unwrap().envs[1].2, 4294967295);
        for bad in ["4294967296", "-1", "99999999999999999999999"] {
            let e = long(&COSTS.replace("9,", &format!("{bad},")), FEATS).unwrap_err();
            assert!(
                e.starts_with("c.csv:4: `env_id`") && e.contains("out of range") && e.contains(bad),
                "{e}"
            );
        }
        let e = long(&COSTS.replace("5,1,", "5,4294967296,"), FEATS).unwrap_err();
        assert!(e.starts_with("c.csv:3: `element_id`"), "{e}");
        // An id written as a float is fine when it is an exact integer.
        let f = FEATS.replace("9,", "9.0,").replace("5,", "5e0,");
        assert_eq!(long(COSTS, &f).unwrap(), long(COSTS, FEATS).unwrap());
    }

    #[test]
    fn duplicate_column_names_are_refused() {
        let c = COSTS
            .replace("split\n", "split,cost\n")
            .replace("train\n", "train,1\n")
            .replace("test\n", "test,1\n");
        let e = long(&c, FEATS).unwrap_err();
        assert_eq!(e, "c.csv:1: columns 3 and 5 are both named `cost`");
        let e = long(COSTS, "env_id,a,a\n9,1,2\n5,3,4\n").unwrap_err();
        assert_eq!(e, "f.csv:1: columns 2 and 3 are both named `a`");
    }

    #[test]
    fn an_empty_costs_file_is_blamed_on_itself() {
        let e = long("env_id,element_id,cost,split\n", FEATS).unwrap_err();
        assert!(e.starts_with("c.csv: no rows"), "{e}");
        let e = long("", FEATS).unwrap_err();
        assert_eq!(e, "c.csv: empty file");
        let e = long(COSTS, "env_id,a,b\r\n").unwrap_err();
        assert!(e.starts_with("f.csv: no rows"), "{e}");
    }

    #[test]
    fn an_unnamed_pandas_index_column_is_explained() {
        let f = ",env_id,a,b\n0,9,1,2\n1,5,3,4\n";
        let e = long(COSTS, f).unwrap_err();
        assert!(
            e.starts_with("f.csv: column 1 has no name") && e.contains("index=False"),
            "{e}"
        );
        // In the costs file it is one more ignored column.
        let c = ",env_id,element_id,cost,split\n0,5,0,1.0,train\n1,5,1,0.0,train\n2,9,0,0.5,test\n3,9,1,-2.0,test\n";
        assert_eq!(long(c, FEATS).unwrap(), long(COSTS, FEATS).unwrap());
    }

    #[test]
    fn non_utf8_text_names_the_line() {
        let mut c = COSTS.as_bytes().to_vec();
        c.splice(45..45, [0xff]);
        let e = parse_long(
            &DataFile {
                name: "c.csv".into(),
                bytes: c,
                table: None,
            },
            &file("f.csv", FEATS),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("c.csv:3: not UTF-8"), "{e}");
        let e = utf8("t.txt", b"1 1 1 7|qf 1:1\n1 1 1 7|qf \xff1:1\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.txt:2: not UTF-8 text");
        assert_eq!(utf8("t.txt", b"\xef\xbb\xbfab").unwrap(), "ab");
        let e = utf8("t.txt", b"\xff\xfea\x00").unwrap_err().to_string();
        assert!(e.starts_with("t.txt: UTF-16"), "{e}");
    }

    fn parquet_costs(split: Vec<&str>) -> DataFile {
        let n = split.len();
        DataFile {
            name: "c.parquet".into(),
            bytes: Vec::new(),
            table: Some(
                Table::new()
                    .with(
                        "env_id",
                        Column::I64((0..n as i64).map(|i| i / 2).collect()),
                    )
                    .unwrap()
                    .with(
                        "element_id",
                        Column::U32((0..n as u32).map(|i| i % 2).collect()),
                    )
                    .unwrap()
                    .with("cost", Column::F64(vec![0.25; n]))
                    .unwrap()
                    .with(
                        "split",
                        Column::Str(split.into_iter().map(String::from).collect()),
                    )
                    .unwrap(),
            ),
        }
    }

    #[test]
    fn parquet_errors_name_the_row() {
        let feats = DataFile {
            name: "f.parquet".into(),
            bytes: Vec::new(),
            table: Some(
                Table::new()
                    .with("env_id", Column::I64(vec![1, 0]))
                    .unwrap()
                    .with("phi", Column::f64_list([vec![1.0, 2.0], vec![3.0, 4.0]]))
                    .unwrap(),
            ),
        };
        let ds = parse_long(
            &parquet_costs(vec!["train", "train", "test", "test"]),
            &feats,
        )
        .unwrap();
        assert_eq!(ds.phi, vec![3.0, 4.0, 1.0, 2.0]);
        let e = parse_long(
            &parquet_costs(vec!["train", "train", "tset", "test"]),
            &feats,
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "c.parquet: row 3: `split` must be train, validation or test, found \"tset\""
        );
        // A list of another length, after an empty one: the dimension is the first row's.
        let ragged = DataFile {
            table: Some(
                Table::new()
                    .with("env_id", Column::I64(vec![1, 0]))
                    .unwrap()
                    .with("phi", Column::f64_list([vec![], vec![3.0, 4.0]]))
                    .unwrap(),
            ),
            ..feats
        };
        let e = parse_long(
            &parquet_costs(vec!["train", "train", "test", "test"]),
            &ragged,
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "f.parquet: row 2: 2 feature dimensions, earlier rows have 0"
        );
    }

    #[test]
    fn vw_huge_feature_index_is_refused_with_file_and_line() {
        for k in ["99999999999", "1000001", "18446744073709551616"] {
            let text = format!("1 1 1 7|qf 1:0.5\n0 1 1 7|qf {k}:1\n");
            let e = parse_vw("t.txt", &text, "train", None)
                .unwrap_err()
                .to_string();
            assert_eq!(
                e,
                format!("t.txt:2: feature index \"{k}\" is above lp's limit of 1000000 dimensions")
            );
        }
        let ds = parse_vw("t.txt", "1 1 1 7|qf 1000000:1\n", "train", None).unwrap();
        assert_eq!(
            (ds.d, ds.phi.len(), ds.phi[999_999]),
            (1_000_000, 1_000_000, 1.0)
        );
    }

    #[test]
    fn vw_total_feature_values_are_bounded() {
        let text = "1 1 1 7|qf 4:1\n0 1 1 7|qf 4:1\n\n1 1 1 8|qf 4:1\n0 1 1 8|qf 4:1\n";
        assert!(parse_vw_bounded("t.txt", text, "train", None, 16).is_ok());
        let e = parse_vw_bounded("t.txt", text, "train", None, 15)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.txt:5: more than 15 feature values in the dataset, lp's limit"
        );
    }

    #[test]
    fn vw_a_disagreeing_size_names_the_line_or_environment_that_set_it() {
        // The odd one out may be the first: both are named.
        let text = "1 1 1 7|qf 1:0.5\n0 1 1 7|qf 1:0.5\n\n1 1 1 8|qf 1:0.5\n";
        let e = parse_vw("t.txt", text, "train", None)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.txt:4: environment 8 has 1 elements, environment 7 (line 1) has 2"
        );
    }

    #[test]
    fn vw_a_first_line_without_features_fixes_the_dimension() {
        let e = parse_vw("t.txt", "1 1 1 7|qf\n0 1 1 7|qf 1:0.5 2:1\n", "train", None)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.txt:2: line has 2 feature dimensions (its last index), line 1 has 0: every \
             line must end at the same index (write trailing zeros, as `2:0`)"
        );
        let e = parse_vw("t.txt", "1 1 1 7|qf\n", "train", None)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.txt: no feature values on any line");
    }

    #[test]
    fn vw_reads_a_byte_order_mark_and_crlf() {
        let want = parse_vw("t.txt", VW, "train", None).unwrap();
        let text = format!("\u{feff}{}", VW.replace('\n', "\r\n"));
        assert_eq!(parse_vw("t.txt", &text, "train", None).unwrap(), want);
    }

    #[test]
    fn a_wide_header_is_checked_in_linear_time() {
        let k = 200_000;
        let names: Vec<String> = (0..k).map(|i| format!("x{i}")).collect();
        let pad = ",0".repeat(k);
        let rows: String = COSTS
            .lines()
            .skip(1)
            .map(|r| format!("{r}{pad}\n"))
            .collect();
        let c = format!("env_id,element_id,cost,split,{}\n{rows}", names.join(","));
        let t0 = std::time::Instant::now();
        assert_eq!(long(&c, FEATS).unwrap(), long(COSTS, FEATS).unwrap());
        let dup = c.replacen("x199999", "x7", 1);
        let e = long(&dup, FEATS).unwrap_err();
        assert_eq!(
            e,
            format!("c.csv:1: columns 12 and {} are both named `x7`", k + 4)
        );
        assert!(t0.elapsed().as_secs() < 2, "{:?}", t0.elapsed());
    }
}
