//! Inputs of the learner: features ([`Phi`]), their training-split standardisation, and the
//! marginal losses of greedy list training.
//!
//! Everything is a borrowed flat row-major slice plus its shape, checked once here, so the
//! numerical code downstream can index without re-validating. Costs are always `n x l`
//! (environment-major), the layout the `costs` stage produces after a pivot.

use super::{LearnError, Result};

/// Features, row-major `f64`, in one of the paper's two cases.
#[derive(Clone, Copy, Debug)]
pub enum Phi<'a> {
    /// `phi(x)` (paper 3.1.2): one vector per environment, `x[i * d + c]`, `n x d`.
    Env { n: usize, d: usize, x: &'a [f64] },
    /// `phi(x, xi)` (paper 3.1.1): one vector per environment-element pair,
    /// `x[(i * l + j) * d + c]`, `n x l x d`.
    Pair {
        n: usize,
        l: usize,
        d: usize,
        x: &'a [f64],
    },
}

/// Which of the two feature cases a [`Phi`] or a [`crate::learn::Scorer`] belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeatureKind {
    /// `phi(x)`: per-element weights, centred over elements, plus a bias feature.
    Env,
    /// `phi(x, xi)`: one shared weight vector on features centred over the library.
    Pair,
}

impl<'a> Phi<'a> {
    /// Number of environments.
    pub fn n(&self) -> usize {
        match *self {
            Phi::Env { n, .. } | Phi::Pair { n, .. } => n,
        }
    }

    /// Raw feature dimension d (without the bias the Env case adds).
    pub fn d(&self) -> usize {
        match *self {
            Phi::Env { d, .. } | Phi::Pair { d, .. } => d,
        }
    }

    /// The feature case.
    pub fn kind(&self) -> FeatureKind {
        match self {
            Phi::Env { .. } => FeatureKind::Env,
            Phi::Pair { .. } => FeatureKind::Pair,
        }
    }

    /// Checks the slice length, finiteness, and (Pair case) that the library size is `l`.
    pub fn validate(&self, l: usize) -> Result<()> {
        let (expected, x) = match *self {
            Phi::Env { n, d, x } => (n * d, x),
            Phi::Pair { n, l: lp, d, x } => {
                if lp != l {
                    return Err(LearnError::Shape {
                        what: "Phi::Pair library size",
                        expected: l,
                        got: lp,
                    });
                }
                (n * lp * d, x)
            }
        };
        if x.len() != expected {
            return Err(LearnError::Shape {
                what: "phi",
                expected,
                got: x.len(),
            });
        }
        check_finite("phi", x)
    }

    /// The feature vector of environment `i` (Env) or pair `(i, j)` (Pair; `j` ignored for Env).
    pub(crate) fn row(&self, i: usize, j: usize) -> &'a [f64] {
        match *self {
            Phi::Env { d, x, .. } => &x[i * d..(i + 1) * d],
            Phi::Pair { l, d, x, .. } => &x[(i * l + j) * d..(i * l + j + 1) * d],
        }
    }
}

/// Per-feature affine standardisation `(x_c - mean_c) / scale_c`, fitted on training rows only.
///
/// `scale_c` is the population standard deviation, or 1 when the feature is constant on the
/// training rows (so a constant feature maps to 0 rather than to NaN). In the Pair case the
/// statistics are over all `(i, j)` pairs of the training rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Standardizer {
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
}

impl Standardizer {
    /// Fits mean and scale on the given rows (environment indices).
    pub fn fit(phi: &Phi, rows: &[usize]) -> Result<Standardizer> {
        let d = phi.d();
        check_rows("Standardizer::fit rows", rows, phi.n())?;
        if rows.is_empty() {
            return Err(LearnError::Empty("Standardizer::fit"));
        }
        let per_row = match *phi {
            Phi::Env { .. } => 1,
            Phi::Pair { l, .. } => l,
        };
        let count = (rows.len() * per_row) as f64;
        let mut mean = vec![0.0; d];
        for &i in rows {
            for j in 0..per_row {
                for (m, v) in mean.iter_mut().zip(phi.row(i, j)) {
                    *m += v;
                }
            }
        }
        mean.iter_mut().for_each(|m| *m /= count);
        let mut var = vec![0.0; d];
        for &i in rows {
            for j in 0..per_row {
                for ((s, v), m) in var.iter_mut().zip(phi.row(i, j)).zip(&mean) {
                    *s += (v - m) * (v - m);
                }
            }
        }
        // Constant up to rounding (relative to the feature's magnitude): scale 1.
        let scale_of = |sd: f64, m: f64| {
            if sd <= 1e-12 * m.abs().max(1e-300) || sd == 0.0 {
                1.0
            } else {
                sd
            }
        };
        let mut scale: Vec<f64> = var
            .iter()
            .zip(&mean)
            .map(|(s, &m)| scale_of((s / count).sqrt(), m))
            .collect();
        // A column whose sums overflow (finite values beyond about 1e154) is summed again
        // in units of its largest magnitude; the others keep the plain sums' bits.
        for k in 0..d {
            if mean[k].is_finite() && scale[k].is_finite() {
                continue;
            }
            let column = || {
                rows.iter()
                    .flat_map(move |&i| (0..per_row).map(move |j| phi.row(i, j)[k]))
            };
            let c = column().fold(0.0_f64, |a, v| a.max(v.abs()));
            let m = column().map(|v| v / c).sum::<f64>() / count;
            let v = column().map(|v| (v / c - m) * (v / c - m)).sum::<f64>() / count;
            mean[k] = m * c;
            scale[k] = scale_of(v.sqrt() * c, mean[k]);
        }
        Ok(Standardizer { mean, scale })
    }

    /// The identity standardisation of dimension d.
    pub fn identity(d: usize) -> Standardizer {
        Standardizer {
            mean: vec![0.0; d],
            scale: vec![1.0; d],
        }
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Writes the standardised `x` into `out` (both of length d).
    pub fn apply(&self, x: &[f64], out: &mut [f64]) {
        for (((o, v), m), s) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.scale) {
            *o = (v - m) / s;
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.scale.len() != self.mean.len() {
            return Err(LearnError::Shape {
                what: "Standardizer scale",
                expected: self.mean.len(),
                got: self.scale.len(),
            });
        }
        check_finite("Standardizer mean", &self.mean)?;
        check_finite("Standardizer scale", &self.scale)?;
        if let Some(k) = self.scale.iter().position(|&s| s <= 0.0) {
            return Err(LearnError::Parameter {
                name: "Standardizer scale",
                value: format!("{} at {k}", self.scale[k]),
                why: "must be positive",
            });
        }
        Ok(())
    }
}

/// `m_i`: the lowest cost among the elements `previous[0][i], previous[1][i], ...` predicted
/// for environment i at the earlier levels; `+inf` when `previous` is empty (level 1).
///
/// Each `previous[m]` holds one element id per environment (length n).
pub fn best_so_far(costs: &[f64], l: usize, previous: &[Vec<u32>]) -> Result<Vec<f64>> {
    let n = check_costs(costs, l)?;
    let mut m = vec![f64::INFINITY; n];
    for pred in previous {
        check_predictions("previous predictions", pred, n, l)?;
        for (i, &e) in pred.iter().enumerate() {
            m[i] = m[i].min(costs[i * l + e as usize]);
        }
    }
    Ok(m)
}

/// Marginal losses at a level, `l^k_ij = min(c_ij, m_i) - min_j c_ij` (n x l).
///
/// `best_so_far[i] = m_i` is the lowest cost predicted for environment i at the earlier
/// levels (`+inf` at level 1, where this is the plain loss of equation (1)); see
/// [`best_so_far`]. Environments whose earlier list already reached `min_j c_ij` get all-zero
/// rows and drop out of the level's objective (paper 4.1).
pub fn marginal_losses(costs: &[f64], l: usize, best_so_far: &[f64]) -> Result<Vec<f64>> {
    let n = check_costs(costs, l)?;
    if best_so_far.len() != n {
        return Err(LearnError::Shape {
            what: "best_so_far",
            expected: n,
            got: best_so_far.len(),
        });
    }
    if let Some(k) = best_so_far.iter().position(|v| v.is_nan()) {
        return Err(LearnError::NonFinite {
            what: "best_so_far",
            index: k,
            value: f64::NAN,
        });
    }
    let mut out = vec![0.0; n * l];
    for i in 0..n {
        let row = &costs[i * l..(i + 1) * l];
        let best = row.iter().copied().fold(f64::INFINITY, f64::min);
        for (o, &c) in out[i * l..(i + 1) * l].iter_mut().zip(row) {
            *o = c.min(best_so_far[i]) - best;
        }
    }
    Ok(out)
}

/// `pi(x_i) = argmax_j s_ij` for each row of a `rows x l` score matrix; ties (and NaN
/// scores, which never win) go to the lowest element id.
pub fn argmax_predict(scores: &[f64], l: usize) -> Vec<u32> {
    if l == 0 {
        return Vec::new();
    }
    scores
        .chunks_exact(l)
        .map(|row| {
            let mut best = 0usize;
            let mut best_v = f64::NEG_INFINITY;
            for (j, &v) in row.iter().enumerate() {
                if v > best_v {
                    best_v = v;
                    best = j;
                }
            }
            best as u32
        })
        .collect()
}

pub(crate) fn check_finite(what: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(LearnError::NonFinite {
            what,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Checks a cost matrix (n x l, finite) and returns n.
pub(crate) fn check_costs(costs: &[f64], l: usize) -> Result<usize> {
    if l == 0 {
        return Err(LearnError::Parameter {
            name: "l",
            value: "0".into(),
            why: "the library must have at least one element",
        });
    }
    if costs.len() / l * l != costs.len() {
        return Err(LearnError::Shape {
            what: "costs (n x l)",
            expected: (costs.len() / l + 1) * l,
            got: costs.len(),
        });
    }
    check_finite("costs", costs)?;
    Ok(costs.len() / l)
}

pub(crate) fn check_rows(what: &'static str, rows: &[usize], n: usize) -> Result<()> {
    match rows.iter().find(|&&r| r >= n) {
        Some(&row) => Err(LearnError::RowOutOfRange { what, row, n }),
        None => Ok(()),
    }
}

pub(crate) fn check_predictions(
    what: &'static str,
    pred: &[u32],
    n: usize,
    l: usize,
) -> Result<()> {
    if pred.len() != n {
        return Err(LearnError::Shape {
            what,
            expected: n,
            got: pred.len(),
        });
    }
    match pred.iter().find(|&&e| e as usize >= l) {
        Some(&element) => Err(LearnError::ElementOutOfRange { what, element, l }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marginal_losses_hand_checked() {
        // 2 environments, 3 elements.
        let costs = [3.0, 1.0, 2.0, 0.0, 5.0, 4.0];
        let l1 = marginal_losses(&costs, 3, &[f64::INFINITY; 2]).unwrap();
        assert_eq!(l1, vec![2.0, 0.0, 1.0, 0.0, 5.0, 4.0]);
        // Level 2 after predicting element 2 in env 0 (cost 2) and element 2 in env 1 (cost 4).
        let m = best_so_far(&costs, 3, &[vec![2, 2]]).unwrap();
        assert_eq!(m, vec![2.0, 4.0]);
        let l2 = marginal_losses(&costs, 3, &m).unwrap();
        assert_eq!(l2, vec![1.0, 0.0, 1.0, 0.0, 4.0, 4.0]);
        // Level 3 after also predicting element 1 in env 0 (solved) and 1 in env 1 (cost 5).
        let m = best_so_far(&costs, 3, &[vec![2, 2], vec![1, 1]]).unwrap();
        let l3 = marginal_losses(&costs, 3, &m).unwrap();
        assert_eq!(l3, vec![0.0, 0.0, 0.0, 0.0, 4.0, 4.0]);
    }

    #[test]
    fn argmax_ties_go_to_lowest_id() {
        assert_eq!(
            argmax_predict(&[1.0, 3.0, 3.0, 0.0, 0.0, 0.0], 3),
            vec![1, 0]
        );
        assert_eq!(argmax_predict(&[f64::NAN, -1.0], 2), vec![1]);
    }

    #[test]
    fn standardizer_constant_feature_has_unit_scale() {
        let x = [1.0, 5.0, 3.0, 5.0, 5.0, 5.0];
        let phi = Phi::Env { n: 3, d: 2, x: &x };
        let s = Standardizer::fit(&phi, &[0, 1]).unwrap();
        assert_eq!(s.mean, vec![2.0, 5.0]);
        assert_eq!(s.scale, vec![1.0, 1.0]);
        let s = Standardizer::fit(&phi, &[0, 1, 2]).unwrap();
        assert!((s.mean[0] - 3.0).abs() < 1e-15);
        assert!((s.scale[0] - (8.0f64 / 3.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(marginal_losses(&[1.0, 2.0, 3.0], 2, &[0.0]).is_err());
        assert!(marginal_losses(&[1.0, f64::NAN], 2, &[0.0]).is_err());
        assert!(best_so_far(&[1.0, 2.0], 2, &[vec![2]]).is_err());
        let phi = Phi::Env {
            n: 2,
            d: 2,
            x: &[0.0; 3],
        };
        assert!(phi.validate(2).is_err());
    }
}
