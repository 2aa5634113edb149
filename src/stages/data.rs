//! Reshaping artifacts into the learner's flat arrays, with the checks that make
//! a malformed upstream table an error rather than a wrong number.

use std::collections::HashMap;

use super::rows::{LevelPredictionRow, SplitRow};
use crate::learn::{Method, Phi, Split, Surrogate};
use crate::names::Named;
use crate::pipeline::stage::StageError;
use crate::table::Table;

/// A learned method's identity in tables: the method and, for the learned ones, the surrogate.
pub type MethodKey = (Method, Option<Surrogate>);

/// The cost matrix, environment-major, with the env ids and splits aligned to its rows.
pub struct Problem {
    pub env_ids: Vec<u32>,
    pub splits: Vec<Split>,
    pub l: usize,
    /// n x l.
    pub costs: Vec<f64>,
}

impl Problem {
    pub fn from_tables(costs: &Table, split: &Table) -> Result<Problem, StageError> {
        let rows = SplitRow::from_table(split)?;
        let env_ids: Vec<u32> = rows.iter().map(|r| r.env_id).collect();
        let splits: Vec<Split> = rows.iter().map(|r| r.split).collect();
        let n = env_ids.len();
        let index: HashMap<u32, usize> = env_ids.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        let ce = costs.u32("env_id")?;
        let cj = costs.u32("element_id")?;
        let cc = costs.f64("cost")?;
        let l = cj.iter().map(|&j| j as usize + 1).max().unwrap_or(0);
        if l == 0 || ce.len() != n * l {
            return Err(StageError(format!(
                "costs has {} rows; expected {n} environments x {l} elements",
                ce.len()
            )));
        }
        let mut m = vec![f64::NAN; n * l];
        for ((&e, &j), &c) in ce.iter().zip(cj).zip(cc) {
            let i = *index.get(&e).ok_or_else(|| {
                StageError(format!("costs names env {e}, which the split does not"))
            })?;
            let slot = &mut m[i * l + j as usize];
            if !slot.is_nan() {
                return Err(StageError(format!(
                    "costs has (env {e}, element {j}) twice"
                )));
            }
            *slot = c;
        }
        Ok(Problem {
            env_ids,
            splits,
            l,
            costs: m,
        })
    }

    pub fn n(&self) -> usize {
        self.env_ids.len()
    }

    pub fn rows(&self, split: Split) -> Vec<usize> {
        (0..self.n()).filter(|&i| self.splits[i] == split).collect()
    }
}

/// Features aligned to a problem's rows: phi(x) (`n x d`) or phi(x, xi) (`n x l x d`).
pub struct Features {
    pub pair: bool,
    pub d: usize,
    pub x: Vec<f64>,
}

impl Features {
    pub fn from_table(t: &Table, p: &Problem) -> Result<Features, StageError> {
        let (d, phi) = t.f64_fixed("phi")?;
        let env = t.u32("env_id")?;
        let index: HashMap<u32, usize> =
            p.env_ids.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        let pair = t.has("element_id");
        let n = p.n();
        let l = p.l;
        let rows = if pair { n * l } else { n };
        if env.len() != rows {
            return Err(StageError(format!(
                "features has {} rows; expected {rows}",
                env.len()
            )));
        }
        let mut x = vec![0.0; rows * d];
        let mut seen = vec![false; rows];
        let el = if pair {
            Some(t.u32("element_id")?)
        } else {
            None
        };
        for r in 0..env.len() {
            let i = *index.get(&env[r]).ok_or_else(|| {
                StageError(format!(
                    "features names env {}, unknown to the split",
                    env[r]
                ))
            })?;
            let slot = match el {
                Some(el) => {
                    let j = el[r] as usize;
                    if j >= l {
                        return Err(StageError(format!(
                            "features names element {j}; the library has {l}"
                        )));
                    }
                    i * l + j
                }
                None => i,
            };
            if std::mem::replace(&mut seen[slot], true) {
                return Err(StageError(format!(
                    "features has a duplicate row for env {}",
                    env[r]
                )));
            }
            x[slot * d..(slot + 1) * d].copy_from_slice(&phi[r * d..(r + 1) * d]);
        }
        Ok(Features { pair, d, x })
    }

    /// phi(x, xi) only (a no-op for phi(x)): appends `e_j (x) (1, mean_l phi_il)`,
    /// the one-hot of the element id times the environment's mean feature vector
    /// and a constant. A shared weight vector on these columns is exactly the
    /// per-element weights of the phi(x) model (eq. 16) on the environment part
    /// of the features, with a per-element bias; without them, features that are
    /// constant over the library cancel in the centring, and a learner whose
    /// features do not identify the statically best element cannot fall back to it.
    pub fn with_element_weights(mut self, l: usize) -> Features {
        if !self.pair {
            return self;
        }
        let d = self.d;
        let n = self.x.len() / (d * l).max(1);
        let w = d + l * (d + 1);
        let mut x = vec![0.0; n * l * w];
        for i in 0..n {
            let mut mean = vec![0.0; d];
            for j in 0..l {
                for (m, v) in mean
                    .iter_mut()
                    .zip(&self.x[(i * l + j) * d..(i * l + j + 1) * d])
                {
                    *m += v / l as f64;
                }
            }
            for j in 0..l {
                let row = &mut x[(i * l + j) * w..(i * l + j + 1) * w];
                row[..d].copy_from_slice(&self.x[(i * l + j) * d..(i * l + j + 1) * d]);
                let block = &mut row[d + j * (d + 1)..d + (j + 1) * (d + 1)];
                block[0] = 1.0;
                block[1..].copy_from_slice(&mean);
            }
        }
        self.x = x;
        self.d = w;
        self
    }

    pub fn phi(&self, p: &Problem) -> Phi<'_> {
        if self.pair {
            Phi::Pair {
                n: p.n(),
                l: p.l,
                d: self.d,
                x: &self.x,
            }
        } else {
            Phi::Env {
                n: p.n(),
                d: self.d,
                x: &self.x,
            }
        }
    }
}

/// A level's predictions of one method: the full-data scorer's for every row, and the
/// out-of-fold ones (see `learn::Marginals`).
#[derive(Debug, Clone)]
pub struct LevelPredictions {
    pub full: Vec<u32>,
    pub oof: Vec<u32>,
}

/// Reads a level's `predictions` table into per-method vectors aligned to the
/// problem's rows.
pub fn predictions(
    t: &Table,
    p: &Problem,
) -> Result<HashMap<MethodKey, LevelPredictions>, StageError> {
    let index: HashMap<u32, usize> = p.env_ids.iter().enumerate().map(|(i, &e)| (e, i)).collect();
    let mut out: HashMap<MethodKey, LevelPredictions> = HashMap::new();
    for r in LevelPredictionRow::from_table(t)? {
        let v = out
            .entry((r.method, r.surrogate))
            .or_insert_with(|| LevelPredictions {
                full: vec![u32::MAX; p.n()],
                oof: vec![u32::MAX; p.n()],
            });
        let i = *index
            .get(&r.env_id)
            .ok_or_else(|| StageError(format!("predictions name unknown env {}", r.env_id)))?;
        for e in [r.element_id, r.oof_element_id] {
            if e as usize >= p.l {
                return Err(StageError(format!(
                    "predictions name element {e}; the library has {}",
                    p.l
                )));
            }
        }
        v.full[i] = r.element_id;
        v.oof[i] = r.oof_element_id;
    }
    for ((m, s), v) in &out {
        if v.full.contains(&u32::MAX) || v.oof.contains(&u32::MAX) {
            return Err(StageError(format!(
                "predictions of {m}/{} miss environments",
                s.map_or("none", |s| s.as_str())
            )));
        }
    }
    Ok(out)
}
