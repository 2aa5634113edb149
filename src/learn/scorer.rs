//! A trained scorer for one level: the training-split standardisation plus full-space weights.
//!
//! It holds nothing else (no basis, no training data), so it can be stored as a few columns
//! and rebuilt from them with [`Scorer::new`]; `scores` then reproduces the trained scores.

use super::data::{argmax_predict, check_rows, FeatureKind, Phi, Standardizer};
use super::design::{env_rows, pair_rows};
use super::linalg::gemm_nt;
use super::{LearnError, Result};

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
        match self.kind {
            FeatureKind::Env => {
                let x = env_rows(phi, &self.standardizer, rows);
                gemm_nt(&x, rows.len(), &self.weights, l, dw, &mut out);
            }
            FeatureKind::Pair => {
                let x = pair_rows(phi, l, &self.standardizer, rows);
                gemm_nt(&x, rows.len() * l, &self.weights, 1, dw, &mut out);
            }
        }
        Ok(out)
    }

    /// Predicted element `argmax_j s_ij` for each row (ties to the lowest id).
    pub fn predict(&self, phi: &Phi, rows: &[usize]) -> Result<Vec<u32>> {
        Ok(argmax_predict(&self.scores(phi, rows)?, self.l))
    }
}

/// Free-function form of [`Scorer::scores`].
pub fn scores(scorer: &Scorer, phi: &Phi, rows: &[usize]) -> Result<Vec<f64>> {
    scorer.scores(phi, rows)
}
