//! A trained list as scorers, and its predictions from features: no IO.
//!
//! [`TrainedList::from_level_tables`] rebuilds every learned method's scorers from the
//! `data` (weights) tables of `train_level@1..B`; [`TrainedList::predict`] scores a
//! features table (the `features` stage's schema) level by level, exactly as training
//! predicted: the same standardisation, the same per-element weights (`train.element_weights`),
//! the same appended features (eq. 25) built from this list's own earlier levels, and the
//! same [`Scorer`], whose scores depend on the environment alone.

use std::collections::BTreeMap;

use crate::names::Named;

use crate::learn::{self, FeatureKind, Method, Scorer, Split, Standardizer, Surrogate};
use crate::stages::data::{Features, Problem};
use crate::stages::rows::{FeatureCase, WeightRow};
use crate::table::Table;

crate::table_row! {
    /// One prediction: the element a method puts at a level for an environment, and its
    /// score `s_ij` (the largest of the level's scores for that environment).
    pub struct PredictionRow {
        pub env_id: u32,
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub level: u32,
        pub element_id: u32,
        pub score: f64,
    }
}

/// One learned method's list: a scorer per level.
#[derive(Debug, Clone)]
pub struct MethodList {
    pub method: Method,
    pub surrogate: Option<Surrogate>,
    pub levels: Vec<Scorer>,
}

/// Every learned method's list, as `train_level@1..B` stored it.
#[derive(Debug, Clone)]
pub struct TrainedList {
    /// Library size L.
    pub l: usize,
    /// phi(x, xi) (one shared weight vector) or phi(x) (one per element).
    pub kind: FeatureKind,
    /// `train.element_weights`: the features were extended as in training.
    pub element_weights: bool,
    /// In the levels' row order (the methods' declaration order).
    pub methods: Vec<MethodList>,
}

/// A wrong table or a features table that does not fit the list.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct ListError(pub String);

impl From<crate::table::TableError> for ListError {
    fn from(e: crate::table::TableError) -> Self {
        ListError(e.to_string())
    }
}

impl From<crate::pipeline::stage::StageError> for ListError {
    fn from(e: crate::pipeline::stage::StageError) -> Self {
        ListError(e.0)
    }
}

impl TrainedList {
    /// Rebuilds the scorers from the weights tables of levels 1..B (in order). `l` is the
    /// library size. A method missing from some level is left out (as `evaluate` does).
    pub fn from_level_tables(
        levels: &[&Table],
        l: usize,
        element_weights: bool,
    ) -> Result<TrainedList, ListError> {
        if levels.is_empty() {
            return Err(ListError("a list needs at least one level".into()));
        }
        let mut kind = None;
        let mut by_method: BTreeMap<(Method, Option<Surrogate>), Vec<Scorer>> = BTreeMap::new();
        for (k, t) in levels.iter().enumerate() {
            let rows = WeightRow::from_table(t)?;
            let mut groups: BTreeMap<(Method, Option<Surrogate>), Vec<&WeightRow>> =
                BTreeMap::new();
            for r in &rows {
                groups.entry((r.method, r.surrogate)).or_default().push(r);
            }
            for ((m, s), mut rs) in groups {
                let what = format!(
                    "level {} of {m}/{}",
                    k + 1,
                    s.map_or("none", |s| s.as_str())
                );
                let case = rs[0].feature_case;
                let kd = match case {
                    FeatureCase::Pair => FeatureKind::Pair,
                    FeatureCase::Env => FeatureKind::Env,
                };
                if *kind.get_or_insert(kd) != kd {
                    return Err(ListError(format!(
                        "{what}: feature case {case}, other levels have the other"
                    )));
                }
                rs.sort_by_key(|r| r.element_id);
                let expected = if kd == FeatureKind::Pair { 1 } else { l };
                if rs.len() != expected
                    || rs
                        .iter()
                        .enumerate()
                        .any(|(j, r)| r.element_id as usize != j)
                {
                    return Err(ListError(format!(
                        "{what}: {} weight rows, expected {expected} (element ids 0..{expected})",
                        rs.len()
                    )));
                }
                let std = Standardizer {
                    mean: rs[0].mean.clone(),
                    scale: rs[0].scale.clone(),
                };
                let weights: Vec<f64> = rs.iter().flat_map(|r| r.beta.iter().copied()).collect();
                let scorer = Scorer::new(kd, l, std, weights)
                    .map_err(|e| ListError(format!("{what}: {e}")))?;
                let v = by_method.entry((m, s)).or_default();
                if v.len() == k {
                    v.push(scorer);
                }
            }
        }
        let methods = by_method
            .into_iter()
            .filter(|(_, v)| v.len() == levels.len())
            .map(|((method, surrogate), levels)| MethodList {
                method,
                surrogate,
                levels,
            })
            .collect();
        Ok(TrainedList {
            l,
            kind: kind.unwrap_or(FeatureKind::Env),
            element_weights,
            methods,
        })
    }

    /// The list size B.
    pub fn budget(&self) -> usize {
        self.methods.first().map_or(0, |m| m.levels.len())
    }

    /// The raw feature dimension the list was trained on (before per-element weights
    /// or appended features).
    pub fn feature_dim(&self) -> Option<usize> {
        let d = self.methods.first()?.levels.first()?.d();
        Some(if self.element_weights && self.kind == FeatureKind::Pair {
            // d + L (d + 1) columns after `Features::with_element_weights`.
            (d - self.l) / (self.l + 1)
        } else {
            d
        })
    }

    /// Predictions for the environments of a features table (`env_id, [element_id], phi`):
    /// for every method, every environment (in order of first appearance) and every level.
    /// Rows are method-major, then environment, then level.
    pub fn predict(&self, features: &Table) -> Result<Vec<PredictionRow>, ListError> {
        let env = features.u32("env_id")?;
        let mut env_ids: Vec<u32> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for &e in env {
            if seen.insert(e) {
                env_ids.push(e);
            }
        }
        let pair = features.has("element_id");
        if pair != (self.kind == FeatureKind::Pair) {
            return Err(ListError(format!(
                "the features are {}, the list was trained on {}",
                if pair { "phi(x, xi)" } else { "phi(x)" },
                if pair { "phi(x)" } else { "phi(x, xi)" }
            )));
        }
        let (d, _) = features.f64_fixed("phi")?;
        if let Some(want) = self.feature_dim() {
            if d != want {
                return Err(ListError(format!(
                    "the features have {d} dimensions, the list was trained on {want}"
                )));
            }
        }
        let n = env_ids.len();
        let problem = Problem {
            splits: vec![Split::Test; n],
            env_ids,
            l: self.l,
            costs: Vec::new(),
        };
        let mut f = Features::from_table(features, &problem)?;
        if self.element_weights {
            f = f.with_element_weights(self.l);
        }
        let phi = f.phi(&problem);
        let all: Vec<usize> = (0..n).collect();
        let ids = &problem.env_ids;
        let err = |m: &MethodList, k: usize| {
            let (method, surrogate) = (m.method, m.surrogate);
            move |e: learn::LearnError| {
                let e = match e {
                    // Scores name their row: said as the environment's id.
                    learn::LearnError::NonFinite { what, index, value }
                        if what == learn::SCORES_OVERFLOW && index < ids.len() =>
                    {
                        format!("env_id {}: {what}: {value}", ids[index])
                    }
                    e => e.to_string(),
                };
                ListError(format!(
                    "level {} of {method}/{}: {e}",
                    k + 1,
                    surrogate.map_or("none", |s| s.as_str())
                ))
            }
        };
        let mut out = Vec::with_capacity(self.methods.len() * n * self.budget());
        for m in &self.methods {
            let mut chosen: Vec<Vec<u32>> = Vec::new();
            let mut scores_at: Vec<Vec<f64>> = Vec::new();
            for (k, scorer) in m.levels.iter().enumerate() {
                let scores = if m.method == Method::Appended {
                    let (x, dk) = learn::append_features(&phi, &chosen).map_err(err(m, k))?;
                    let phi_k = learn::Phi::Pair {
                        n,
                        l: self.l,
                        d: dk,
                        x: &x,
                    };
                    scorer.scores(&phi_k, &all).map_err(err(m, k))?
                } else {
                    scorer.scores(&phi, &all).map_err(err(m, k))?
                };
                let e = learn::argmax_predict(&scores, self.l);
                scores_at.push(
                    e.iter()
                        .enumerate()
                        .map(|(i, &j)| scores[i * self.l + j as usize])
                        .collect(),
                );
                chosen.push(e);
            }
            for (i, &env_id) in problem.env_ids.iter().enumerate() {
                for k in 0..chosen.len() {
                    out.push(PredictionRow {
                        env_id,
                        method: m.method,
                        surrogate: m.surrogate,
                        level: k as u32 + 1,
                        element_id: chosen[k][i],
                        score: scores_at[k][i],
                    });
                }
            }
        }
        Ok(out)
    }
}
