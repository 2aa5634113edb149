//! Evaluation metrics of a predicted list: per-environment list loss (eq. 9), its mean, the
//! fraction of environments solved, the gap remaining against the static list (as ASlib
//! reports algorithm selection), and percentile bootstrap confidence intervals.
//!
//! Per-environment losses are returned rather than only means so that the bootstrap and the
//! prediction tables see the same numbers. The bootstrap draws from a small SplitMix64 kept
//! here so the learner stays self-contained and results depend only on the seed.

use super::data::{check_costs, check_predictions, check_rows};
use super::{LearnError, Result};

/// A loss at or below this fraction of its environment's cost span (largest minus smallest
/// cost) counts as solved: `loss == 0` up to rounding ([`solved_tol`]). Relative, so that
/// costs of 1e-13 are not all "solved" (an absolute 1e-12 made them so) and costs of 1e6
/// keep their rounding ties.
pub const SOLVED_TOL: f64 = 1e-12;

/// The loss at or below which an environment with costs `row` is solved: [`SOLVED_TOL`]
/// times its cost span (0 when every element costs the same, where every loss is 0).
pub fn solved_tol(row: &[f64]) -> f64 {
    let lo = row.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    solved_tol_of_span(lo, hi)
}

/// [`solved_tol`] of an environment whose costs run from `lo` to `hi`.
pub fn solved_tol_of_span(lo: f64, hi: f64) -> f64 {
    if hi > lo {
        SOLVED_TOL * (hi - lo)
    } else {
        0.0
    }
}

/// A bootstrap seed from a config's seed and a row's identity (`parts`, each ended by a
/// NUL so that `["ab", "c"]` and `["a", "bc"]` differ): a row's resampling depends on that
/// row alone.
pub fn seed_for(seed: u64, parts: &[&str]) -> u64 {
    let mut h = blake3::Hasher::new();
    h.update(&seed.to_le_bytes());
    for p in parts {
        h.update(p.as_bytes());
        h.update(&[0]);
    }
    u64::from_le_bytes(h.finalize().as_bytes()[..8].try_into().expect("8 bytes"))
}

/// SplitMix64 (Steele, Lea, Flood 2014): a tiny, fast, well-mixed 64-bit generator.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Loss of a predicted list for each of `rows` (eq. 9):
/// `min_k c(x_i, pi^k(x_i)) - min_j c_ij`.
///
/// `levels[k]` holds the level-(k+1) prediction for *every* environment (length n), as
/// [`crate::learn::LevelFit::predictions`] does; only the first `levels.len()` levels are used,
/// so pass `&levels[..b]` for the list of size b.
pub fn list_losses(
    costs: &[f64],
    l: usize,
    levels: &[Vec<u32>],
    rows: &[usize],
) -> Result<Vec<f64>> {
    let n = check_costs(costs, l)?;
    check_rows("list_losses rows", rows, n)?;
    if levels.is_empty() {
        return Err(LearnError::Empty("list_losses levels"));
    }
    for p in levels {
        check_predictions("list_losses levels", p, n, l)?;
    }
    Ok(rows
        .iter()
        .map(|&i| {
            let row = &costs[i * l..(i + 1) * l];
            let best = row.iter().copied().fold(f64::INFINITY, f64::min);
            let got = levels
                .iter()
                .map(|p| row[p[i] as usize])
                .fold(f64::INFINITY, f64::min);
            got - best
        })
        .collect())
}

/// Loss of a fixed list of elements (the same for every environment, e.g. the static list)
/// for each of `rows`.
pub fn static_list_losses(
    costs: &[f64],
    l: usize,
    list: &[u32],
    rows: &[usize],
) -> Result<Vec<f64>> {
    let n = check_costs(costs, l)?;
    check_rows("static_list_losses rows", rows, n)?;
    if list.is_empty() {
        return Err(LearnError::Empty("static_list_losses list"));
    }
    if let Some(&element) = list.iter().find(|&&e| e as usize >= l) {
        return Err(LearnError::ElementOutOfRange {
            what: "static list",
            element,
            l,
        });
    }
    Ok(rows
        .iter()
        .map(|&i| {
            let row = &costs[i * l..(i + 1) * l];
            let best = row.iter().copied().fold(f64::INFINITY, f64::min);
            list.iter()
                .map(|&e| row[e as usize])
                .fold(f64::INFINITY, f64::min)
                - best
        })
        .collect())
}

/// Arithmetic mean; NaN for an empty slice.
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.iter().sum::<f64>() / values.len() as f64
}

/// Fraction of environments whose loss is within its tolerance (`tols`, one per loss, from
/// [`solved_tol`]); NaN for an empty slice.
pub fn solved_fraction(losses: &[f64], tols: &[f64]) -> f64 {
    if losses.is_empty() {
        return f64::NAN;
    }
    let solved = losses.iter().zip(tols).filter(|(v, t)| v <= t).count();
    solved as f64 / losses.len() as f64
}

/// Gap remaining `(m - oracle) / (static - oracle)` with oracle = 0.
///
/// `None` when the static list already has zero loss (within `tol`, [`SOLVED_TOL`] times
/// the environments' mean cost span), where the ratio is undefined; 0 means the method
/// closed the whole gap to the oracle, 1 means it is no better than the static list.
pub fn gap_remaining(mean_loss: f64, static_loss: f64, tol: f64) -> Option<f64> {
    if static_loss.is_nan() || static_loss.abs() <= tol || !mean_loss.is_finite() {
        return None;
    }
    Some(mean_loss / static_loss)
}

/// Percentile bootstrap CI of the mean: `resamples` resamples with replacement of the
/// environments, interval `[q_(1-c)/2, q_(1+c)/2]` of the resampled means (linear
/// interpolation between order statistics). `None` when `values` is empty, `resamples` is 0
/// or `confidence` is not in (0, 1).
pub fn bootstrap_ci_with(
    values: &[f64],
    resamples: usize,
    confidence: f64,
    next_u64: &mut impl FnMut() -> u64,
) -> Option<(f64, f64)> {
    if values.is_empty() || resamples == 0 || !(confidence > 0.0 && confidence < 1.0) {
        return None;
    }
    let n = values.len();
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| {
            let mut s = 0.0;
            for _ in 0..n {
                // Lemire-style multiply-shift: uniform enough for n << 2^32.
                let k = ((next_u64() >> 32) * n as u64) >> 32;
                s += values[k as usize];
            }
            s / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (resamples - 1) as f64;
        let lo = x.floor() as usize;
        let hi = x.ceil() as usize;
        means[lo] + (x - lo as f64) * (means[hi] - means[lo])
    };
    let a = (1.0 - confidence) / 2.0;
    Some((q(a), q(1.0 - a)))
}

/// [`bootstrap_ci_with`] drawing from `SplitMix64::new(seed)`.
pub fn bootstrap_ci(
    values: &[f64],
    resamples: usize,
    confidence: f64,
    seed: u64,
) -> Option<(f64, f64)> {
    let mut rng = SplitMix64::new(seed);
    bootstrap_ci_with(values, resamples, confidence, &mut || rng.next_u64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // First outputs for seed 1234567 from the reference C implementation (Vigna).
        let mut r = SplitMix64::new(1234567);
        assert_eq!(r.next_u64(), 6457827717110365317);
        assert_eq!(r.next_u64(), 3203168211198807973);
    }

    #[test]
    fn list_losses_take_min_over_levels() {
        let costs = [3.0, 1.0, 2.0, 0.0, 5.0, 4.0];
        let levels = vec![vec![0, 1], vec![2, 2]];
        assert_eq!(
            list_losses(&costs, 3, &levels[..1], &[0, 1]).unwrap(),
            vec![2.0, 5.0]
        );
        assert_eq!(
            list_losses(&costs, 3, &levels, &[0, 1]).unwrap(),
            vec![1.0, 4.0]
        );
        assert_eq!(
            static_list_losses(&costs, 3, &[2, 0], &[1, 0]).unwrap(),
            vec![0.0, 1.0]
        );
        assert!(list_losses(&costs, 3, &[vec![0, 3]], &[0]).is_err());
    }

    #[test]
    fn solved_gap_and_mean() {
        assert_eq!(solved_fraction(&[0.0, 1e-13, 0.5, 2.0], &[1e-12; 4]), 0.5);
        // Relative to each environment's span: costs of 1e-13 are not all solved.
        assert_eq!(solved_tol(&[1e-13, 3e-13]), SOLVED_TOL * (3e-13 - 1e-13));
        assert_eq!(solved_tol(&[5.0, 5.0]), 0.0);
        assert_eq!(solved_fraction(&[1e-13, 0.0], &[2e-25, 2e-25]), 0.5);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(gap_remaining(0.25, 1.0, 1e-12), Some(0.25));
        assert_eq!(gap_remaining(0.0, 0.0, 1e-12), None);
        assert!(mean(&[]).is_nan());
    }

    #[test]
    fn bootstrap_brackets_the_mean_and_is_deterministic() {
        let mut g = SplitMix64::new(9);
        let v: Vec<f64> = (0..200).map(|_| g.next_f64()).collect();
        let (lo, hi) = bootstrap_ci(&v, 2000, 0.95, 42).unwrap();
        let m = mean(&v);
        assert!(lo < m && m < hi, "{lo} {m} {hi}");
        // The 95% CI of the mean of U(0,1) with n = 200 has half-width ~ 1.96 * 0.289 / 14.1.
        let half = 1.96 * (1.0f64 / 12.0).sqrt() / (200f64).sqrt();
        assert!(
            ((hi - lo) / 2.0 - half).abs() < 0.2 * half,
            "{}",
            (hi - lo) / 2.0
        );
        assert_eq!(bootstrap_ci(&v, 2000, 0.95, 42), Some((lo, hi)));
        assert_eq!(bootstrap_ci(&[], 10, 0.95, 1), None);
        // A constant sample has a degenerate interval.
        assert_eq!(bootstrap_ci(&[2.0; 5], 100, 0.9, 1), Some((2.0, 2.0)));
    }
}
