//! A trained scorer for one level: the training-split standardisation plus full-space weights.
//!
//! It holds nothing else (no basis, no training data), so it can be stored as a few columns
//! and rebuilt from them with [`Scorer::new`]; `scores` then reproduces the trained scores.
//!
//! A score is a function of its environment alone, to the last bit: every `s_ij` is one
//! [`dot`] of fixed summation order, whatever the batch it is computed in (a blocked matrix
//! product rounds a row differently depending on its position in the block). So the
//! element `lp predict` gives a new environment is the element training gave it, ties
//! included (they go to the lowest id).

use super::data::{argmax_predict, check_rows, FeatureKind, Phi, Standardizer};
use super::design::{env_rows, pair_rows};
use super::{LearnError, Result};
use rayon::prelude::*;

/// A linear scorer `s_ij` for one level.
///
/// - Env (`phi(x)`): `weights` is `l x (d + 1)` row-major; row j is `beta_j` for the
///   standardised features followed by the bias weight (the constant feature 1).
///   `s_ij = beta_j . (std(phi_i), 1)`. Trained weights are centred (`sum_j beta_j = 0`), so
///   the scores of every environment sum to 0 (eq. 6).
/// - Pair (`phi(x, xi)`): `weights` is `beta` (length d) and
///   `s_ij = beta . (std(phi_ij) - mean_l std(phi_il))`, centred by construction.
#[derive(Clone, Debug, PartialEq)]
pub struct Scorer {
    pub kind: FeatureKind,
    /// Library size.
    pub l: usize,
    /// Standardisation fitted on the training rows (dimension d = raw feature dimension).
    pub standardizer: Standardizer,
    /// See the type doc for the layout.
    pub weights: Vec<f64>,
}

impl Scorer {
    /// Rebuilds a scorer from stored parts, checking shapes and finiteness.
    pub fn new(
        kind: FeatureKind,
        l: usize,
        standardizer: Standardizer,
        weights: Vec<f64>,
    ) -> Result<Scorer> {
        standardizer.validate()?;
        let s = Scorer {
            kind,
            l,
            standardizer,
            weights,
        };
        let expected = s.weight_rows() * s.weight_dim();
        if s.weights.len() != expected {
            return Err(LearnError::Shape {
                what: "Scorer weights",
                expected,
                got: s.weights.len(),
            });
        }
        if l == 0 {
            return Err(LearnError::Parameter {
                name: "l",
                value: "0".into(),
                why: "the library must have at least one element",
            });
        }
        super::data::check_finite("Scorer weights", &s.weights)?;
        Ok(s)
    }

    /// Raw feature dimension d.
    pub fn d(&self) -> usize {
        self.standardizer.dim()
    }

    /// Length of one weight vector: `d + 1` (Env, with bias) or `d` (Pair).
    pub fn weight_dim(&self) -> usize {
        match self.kind {
            FeatureKind::Env => self.d() + 1,
            FeatureKind::Pair => self.d(),
        }
    }

    /// Number of weight vectors: `l` (Env) or 1 (Pair).
    pub fn weight_rows(&self) -> usize {
        match self.kind {
            FeatureKind::Env => self.l,
            FeatureKind::Pair => 1,
        }
    }

    /// Scores of the given environments, `rows.len() x l` row-major.
    pub fn scores(&self, phi: &Phi, rows: &[usize]) -> Result<Vec<f64>> {
        if phi.kind() != self.kind || phi.d() != self.d() {
            return Err(LearnError::Mismatch(format!(
                "scorer is {:?} with d = {}, features are {:?} with d = {}",
                self.kind,
                self.d(),
                phi.kind(),
                phi.d()
            )));
        }
        phi.validate(self.l)?;
        check_rows("Scorer::scores rows", rows, phi.n())?;
        let (l, dw) = (self.l, self.weight_dim());
        let mut out = vec![0.0; rows.len() * l];
        if rows.is_empty() {
            return Ok(out);
        }
        // Environments in chunks (parallel when the product is large), each score one dot.
        let chunk = 16;
        let parallel = rows.len() * l * dw >= 2_000_000;
        let score_chunk = |(c, o): (usize, &mut [f64])| {
            let rs = &rows[c * chunk..(c * chunk + chunk).min(rows.len())];
            match self.kind {
                FeatureKind::Env => {
                    let x = env_rows(phi, &self.standardizer, rs);
                    for (k, xi) in x.chunks_exact(dw).enumerate() {
                        for (j, w) in self.weights.chunks_exact(dw).enumerate() {
                            o[k * l + j] = dot(xi, w);
                        }
                    }
                }
                FeatureKind::Pair => {
                    let x = pair_rows(phi, l, &self.standardizer, rs);
                    for (s, xij) in o.iter_mut().zip(x.chunks_exact(dw.max(1))) {
                        *s = dot(xij, &self.weights);
                    }
                }
            }
        };
        if parallel {
            out.par_chunks_mut(chunk * l)
                .enumerate()
                .for_each(score_chunk);
        } else {
            out.chunks_mut(chunk * l).enumerate().for_each(score_chunk);
        }
        // Finite features can still overflow once standardised and weighted (a value of
        // 1e308 where training saw values near 1): no element can be predicted from those.
        if let Some(k) = out.iter().position(|s| !s.is_finite()) {
            return Err(LearnError::NonFinite {
                what: SCORES_OVERFLOW,
                index: rows[k / l],
                value: out[k],
            });
        }
        Ok(out)
    }

    /// Predicted element `argmax_j s_ij` for each row (ties to the lowest id).
    pub fn predict(&self, phi: &Phi, rows: &[usize]) -> Result<Vec<u32>> {
        Ok(argmax_predict(&self.scores(phi, rows)?, self.l))
    }
}

/// The `what` of the [`LearnError::NonFinite`] that [`Scorer::scores`] returns when a
/// score overflows; its `index` is then the row (environment) whose scores did.
pub const SCORES_OVERFLOW: &str = "scores (the features are too far outside the training range)";

/// `sum_t a_t b_t` in a fixed order (four running sums, combined as `(s0 + s2) + (s1 + s3)`,
/// then the tail; `linalg::dot`): the one summation every score uses. A change to that
/// kernel changes stored predictions, so it needs a `train_level` version bump. `numpy`'s `@` sums in another order,
/// so its scores agree to rounding (about 1e-15 relative), not bit for bit.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    super::linalg::dot(a, b)
}

/// Free-function form of [`Scorer::scores`].
pub fn scores(scorer: &Scorer, phi: &Phi, rows: &[usize]) -> Result<Vec<f64>> {
    scorer.scores(phi, rows)
}
