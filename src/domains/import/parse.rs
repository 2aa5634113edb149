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
            out.envs.extend(p.envs);
            out.costs.extend(p.costs);
            out.phi.extend(p.phi);
        }
        Ok(out)
    }

    /// The sample table: `env_id, split, source_file, source_env, costs f64[L], phi, pair_features`.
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
            .with("pair_features", Column::Bool(vec![self.pair; n]))?)
    }
}

/// Parses one split of Vowpal Wabbit text (see the module docs of `import`).
/// `namespace` selects the feature namespace (default: the first on each line).
pub fn parse_vw(
    file: &str,
    text: &str,
    split: &str,
    namespace: Option<&str>,
) -> Result<Dataset, DomainError> {
    let mut ds = Dataset {
        envs: Vec::new(),
        l: 0,
        d: 0,
        pair: true,
        costs: Vec::new(),
        phi: Vec::new(),
    };
    // The current environment: (first line, env id, costs, features).
    let mut cur: Option<(usize, i64, Vec<f64>, Vec<f64>)> = None;
    let flush = |cur: &mut Option<(usize, i64, Vec<f64>, Vec<f64>)>,
                 ds: &mut Dataset|
     -> Result<(), DomainError> {
        if let Some((line, id, c, f)) = cur.take() {
            if ds.l == 0 {
                ds.l = c.len();
            } else if c.len() != ds.l {
                return Err(data_err(
                    file,
                    line,
                    format!(
                        "environment {id} has {} elements, earlier environments have {}",
                        c.len(),
                        ds.l
                    ),
                ));
            }
            ds.envs.push((split.to_string(), file.to_string(), id));
            ds.costs.extend(c);
            ds.phi.extend(f);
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
        let h: Vec<&str> = header.split_whitespace().collect();
        if h.len() != 4 {
            return Err(data_err(
                file,
                lineno,
                format!(
                "expected `LABEL IMPORTANCE SIZE ENV_ID|namespace i:v ...`, found header {header:?}"
            ),
            ));
        }
        let label: f64 = h[0]
            .parse()
            .map_err(|_| data_err(file, lineno, format!("label {:?} is not a number", h[0])))?;
        if label != 0.0 && label != 1.0 {
            return Err(data_err(
                file,
                lineno,
                format!("label {label} is not 0 or 1"),
            ));
        }
        let env: i64 = h[3].parse().map_err(|_| {
            data_err(
                file,
                lineno,
                format!("environment id {:?} is not an integer", h[3]),
            )
        })?;
        let mut chosen = None;
        for ns in parts {
            let mut toks = ns.split_whitespace();
            let name = toks.next().unwrap_or_default();
            if namespace.is_none_or(|want| want == name) {
                chosen = Some((name, toks.collect::<Vec<&str>>()));
                break;
            }
        }
        let Some((_, toks)) = chosen else {
            return Err(data_err(
                file,
                lineno,
                match namespace {
                    Some(n) => format!("no namespace `{n}` on this line"),
                    None => "no feature namespace on this line".to_string(),
                },
            ));
        };
        let mut feats: BTreeMap<usize, f64> = BTreeMap::new();
        for t in toks {
            let (k, v) = t.split_once(':').ok_or_else(|| {
                data_err(file, lineno, format!("feature {t:?} is not INDEX:VALUE"))
            })?;
            let k: usize = k.parse().ok().filter(|&k| k >= 1).ok_or_else(|| {
                data_err(
                    file,
                    lineno,
                    format!("feature index {k:?} is not an integer >= 1"),
                )
            })?;
            let v: f64 = v
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    data_err(
                        file,
                        lineno,
                        format!("feature value {v:?} is not a finite number"),
                    )
                })?;
            if feats.insert(k, v).is_some() {
                return Err(data_err(
                    file,
                    lineno,
                    format!("feature index {k} appears twice"),
                ));
            }
        }
        let d = feats.keys().next_back().copied().unwrap_or(0);
        if ds.d == 0 {
            ds.d = d;
        } else if d != ds.d {
            return Err(data_err(
                file,
                lineno,
                format!(
                    "line has {d} feature dimensions, earlier lines have {}",
                    ds.d
                ),
            ));
        }
        let mut row = vec![0.0; ds.d];
        for (k, v) in feats {
            row[k - 1] = v;
        }
        match &mut cur {
            Some((_, id, c, f)) if *id == env => {
                c.push(1.0 - label);
                f.extend(row);
            }
            Some((_, id, _, _)) => {
                return Err(data_err(
                    file,
                    lineno,
                    format!("environment {env} starts without a blank line after environment {id}"),
                ))
            }
            None => cur = Some((lineno, env, vec![1.0 - label], row)),
        }
    }
    flush(&mut cur, &mut ds)?;
    if ds.envs.is_empty() {
        return Err(data_err(file, 0, "no environments in the file"));
    }
    Ok(ds)
}

/// A file's columns: from its Parquet table, or parsed as CSV with a header.
fn columns(f: &DataFile) -> Result<Vec<(String, Vec<ColVal>)>, DomainError> {
    if let Some(t) = &f.table {
        let n = t.n_rows();
        let mut out = Vec::new();
        for (name, col) in t.columns() {
            let vals: Vec<ColVal> = match col {
                Column::U32(v) => v.iter().map(|&x| ColVal::Num(x as f64)).collect(),
                Column::I64(v) => v.iter().map(|&x| ColVal::Num(x as f64)).collect(),
                Column::F64(v) => v.iter().map(|&x| ColVal::Num(x)).collect(),
                Column::Bool(v) => v.iter().map(|&x| ColVal::Num(x as u8 as f64)).collect(),
                Column::Str(v) => v.iter().map(|s| ColVal::Str(s.clone())).collect(),
                Column::F64Fixed { .. } | Column::F64List { .. } => (0..n)
                    .map(|r| {
                        ColVal::List(t.f64_row(name, r).map(<[f64]>::to_vec).unwrap_or_default())
                    })
                    .collect(),
            };
            out.push((name.clone(), vals));
        }
        return Ok(out);
    }
    let text = std::str::from_utf8(&f.bytes)
        .map_err(|e| DomainError::Data(format!("{}: not UTF-8 text: {e}", f.name)))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| data_err(&f.name, 0, "empty file"))?;
    let names: Vec<String> = header
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect();
    let mut cols: Vec<(String, Vec<ColVal>)> =
        names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for (i, line) in lines {
        let cells: Vec<&str> = line
            .split(',')
            .map(|s| s.trim().trim_matches('"'))
            .collect();
        if cells.len() != names.len() {
            return Err(data_err(
                &f.name,
                i + 1,
                format!("{} fields, the header has {}", cells.len(), names.len()),
            ));
        }
        for (c, cell) in cols.iter_mut().zip(cells) {
            c.1.push(match cell.parse::<f64>() {
                Ok(x) => ColVal::Num(x),
                Err(_) => ColVal::Str(cell.to_string()),
            });
        }
    }
    Ok(cols)
}

#[derive(Debug, Clone)]
enum ColVal {
    Num(f64),
    Str(String),
    List(Vec<f64>),
}

fn take<'a>(
    cols: &'a [(String, Vec<ColVal>)],
    file: &str,
    name: &str,
) -> Result<&'a [ColVal], DomainError> {
    cols.iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| v.as_slice())
        .ok_or_else(|| data_err(file, 0, format!("no column `{name}`")))
}

fn int(file: &str, row: usize, col: &str, v: &ColVal) -> Result<i64, DomainError> {
    match v {
        ColVal::Num(x) if x.fract() == 0.0 => Ok(*x as i64),
        other => Err(data_err(
            file,
            0,
            format!(
                "row {}: `{col}` must be an integer, found {other:?}",
                row + 1
            ),
        )),
    }
}

/// Parses the long format: a costs file and a features file (CSV or Parquet).
pub fn parse_long(costs: &DataFile, features: &DataFile) -> Result<Dataset, DomainError> {
    let cf = &costs.name;
    let cc = columns(costs)?;
    let env = take(&cc, cf, "env_id")?;
    let el = take(&cc, cf, "element_id")?;
    let cost = take(&cc, cf, "cost")?;
    let split = take(&cc, cf, "split")?;
    let mut by_env: BTreeMap<i64, (String, BTreeMap<i64, f64>)> = BTreeMap::new();
    let mut elements = std::collections::BTreeSet::new();
    for r in 0..env.len() {
        let e = int(cf, r, "env_id", &env[r])?;
        let j = int(cf, r, "element_id", &el[r])?;
        let c = match &cost[r] {
            ColVal::Num(x) if x.is_finite() => *x,
            other => {
                return Err(data_err(
                    cf,
                    0,
                    format!(
                        "row {}: cost must be a finite number, found {other:?}",
                        r + 1
                    ),
                ))
            }
        };
        let s = match &split[r] {
            ColVal::Str(s) if matches!(s.as_str(), "train" | "validation" | "test") => s.clone(),
            other => {
                return Err(data_err(
                    cf,
                    0,
                    format!(
                        "row {}: split must be train, validation or test, found {other:?}",
                        r + 1
                    ),
                ))
            }
        };
        elements.insert(j);
        let entry = by_env
            .entry(e)
            .or_insert_with(|| (s.clone(), BTreeMap::new()));
        if entry.0 != s {
            return Err(data_err(
                cf,
                0,
                format!("row {}: environment {e} is in two splits", r + 1),
            ));
        }
        if entry.1.insert(j, c).is_some() {
            return Err(data_err(
                cf,
                0,
                format!("row {}: (env {e}, element {j}) appears twice", r + 1),
            ));
        }
    }
    let l = elements.len();
    let el_index: BTreeMap<i64, usize> =
        elements.iter().enumerate().map(|(i, &j)| (j, i)).collect();
    let env_index: BTreeMap<i64, usize> = by_env.keys().enumerate().map(|(i, &e)| (e, i)).collect();
    let mut ds = Dataset {
        envs: Vec::new(),
        l,
        d: 0,
        pair: false,
        costs: Vec::new(),
        phi: Vec::new(),
    };
    for (e, (s, m)) in &by_env {
        if m.len() != l {
            return Err(data_err(
                cf,
                0,
                format!(
                    "environment {e} has costs for {} elements, the file has {l}",
                    m.len()
                ),
            ));
        }
        ds.envs.push((s.clone(), cf.clone(), *e));
        ds.costs.extend(m.values());
    }

    let ff = &features.name;
    let fc = columns(features)?;
    let fenv = take(&fc, ff, "env_id")?;
    let pair = fc.iter().any(|(n, _)| n == "element_id");
    let fel = if pair {
        Some(take(&fc, ff, "element_id")?)
    } else {
        None
    };
    let value_cols: Vec<&(String, Vec<ColVal>)> = fc
        .iter()
        .filter(|(n, _)| n != "env_id" && n != "element_id")
        .collect();
    let rows_needed = if pair { by_env.len() * l } else { by_env.len() };
    if fenv.len() != rows_needed {
        return Err(data_err(
            ff,
            0,
            format!(
                "{} rows, expected {rows_needed} (one per {})",
                fenv.len(),
                if pair {
                    "environment and element"
                } else {
                    "environment"
                }
            ),
        ));
    }
    let mut slots: Vec<Option<Vec<f64>>> = vec![None; rows_needed];
    for r in 0..fenv.len() {
        let e = int(ff, r, "env_id", &fenv[r])?;
        let ei = *env_index.get(&e).ok_or_else(|| {
            data_err(
                ff,
                0,
                format!("row {}: environment {e} has no costs", r + 1),
            )
        })?;
        let slot = match fel {
            Some(fel) => {
                let j = int(ff, r, "element_id", &fel[r])?;
                let ji = *el_index.get(&j).ok_or_else(|| {
                    data_err(ff, 0, format!("row {}: element {j} has no costs", r + 1))
                })?;
                ei * l + ji
            }
            None => ei,
        };
        let mut v = Vec::new();
        for (name, col) in &value_cols {
            match &col[r] {
                ColVal::Num(x) => v.push(*x),
                ColVal::List(xs) => v.extend(xs),
                ColVal::Str(s) => {
                    return Err(data_err(
                        ff,
                        0,
                        format!("row {}: `{name}` = {s:?} is not a number", r + 1),
                    ))
                }
            }
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(data_err(
                ff,
                0,
                format!("row {}: a feature is not finite", r + 1),
            ));
        }
        if ds.d == 0 {
            ds.d = v.len();
        } else if v.len() != ds.d {
            return Err(data_err(
                ff,
                0,
                format!(
                    "row {}: {} feature dimensions, earlier rows have {}",
                    r + 1,
                    v.len(),
                    ds.d
                ),
            ));
        }
        if slots[slot].replace(v).is_some() {
            return Err(data_err(
                ff,
                0,
                format!("row {}: duplicate features for env {e}", r + 1),
            ));
        }
    }
    if ds.d == 0 {
        return Err(data_err(ff, 0, "no feature columns"));
    }
    ds.pair = pair;
    for s in slots {
        ds.phi
            .extend(s.expect("every slot was filled: row count matched and no duplicates"));
    }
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
        let bad_label = VW.replace("0 1 1 8|qf 1:0.1", "x 1 1 8|qf 1:0.1");
        let e = parse_vw("t.txt", &bad_label, "train", None)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.txt:4:") && e.contains("label"), "{e}");
        let short = "1 1 1 7|qf 1:0.5 2:1.0\n\n0 1 1 8|qf 1:0.1 2:0.2\n0 1 1 8|qf 1:0.3 2:0.4\n";
        let e = parse_vw("t.txt", short, "train", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.txt:3:") && e.contains("has 2 elements"),
            "{e}"
        );
        let dims = VW.replace("1:0.3 2:0.4", "1:0.3");
        let e = parse_vw("t.txt", &dims, "train", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.txt:5:") && e.contains("feature dimensions"),
            "{e}"
        );
        let e = parse_vw("t.txt", "1 1 1 7|qf 1:zz\n", "train", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.txt:1:") && e.contains("not a finite number"),
            "{e}"
        );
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
}
