//! phi(x, xi) of case study A (paper section 5.6): 73 numbers per (environment, seed).
//!
//! The paper names three groups, "cost of the unoptimized seed, and the linear term in its
//! expected decrement (2)", "the sub-sampled signed distance gradient, and its hessian trace
//! (21)", "the sub-sampled cost around the trajectory, and its components with the gradient
//! (50)". The authors' code built them from 3 scalars and 7 signals sampled at every 10th
//! waypoint; this module follows that recipe, computed on the *unoptimised* seed xi in
//! environment x. With g_i = dG/dxi_i the exact CHOMP gradient (`planning::chomp`), t_i the
//! unit tangent (xi_{i+1} - xi_{i-1}) / |.| (xi_0 = start, xi_{n+1} = goal), nu_i = (-t_y, t_x)
//! its left normal, ghat_i = g_i / |g_i| (0 when g_i = 0), r = `probe_offset`, the samples at
//! the m = n / stride waypoints i_k = k * stride + stride / 2 (0-based; 5, 15, .., 95) and
//! w = w_obs of eq. (22):
//!
//! | index (m = 10)  | group | feature |
//! |-----------------|-------|---------|
//! | 0               | 1     | G(xi), the cost of the unoptimised seed |
//! | 1               | 1     | tr(g^T A^{-1} g): the decrease of G per unit step eta of eq. (23) to first order (the authors' "scaled" trace; the scale is immaterial after standardisation) |
//! | 2               | 2     | sum_{i=1..n-1} g_i . g_{i+1}, the product of consecutive gradient terms (the paper's "hessian trace") |
//! | 3 .. 3+m        | 2     | abs(d_k), d_k = g_{i_k} . nu_{i_k}: the gradient's component perpendicular to the path |
//! | 3+m .. 3+2m     | 2     | sign(d_k) in {-1, 0, 1} |
//! | 3+2m .. 3+3m    | 3     | w(xi_{i_k}), the obstacle cost on the path |
//! | 3+3m .. 3+4m    | 3     | w(xi_{i_k} + r nu_{i_k}) |
//! | 3+4m .. 3+5m    | 3     | w(xi_{i_k} - r nu_{i_k}) |
//! | 3+5m .. 3+6m    | 3     | w(xi_{i_k} + r ghat_{i_k}) |
//! | 3+6m .. 3+7m    | 3     | w(xi_{i_k} - r ghat_{i_k}) |
//!
//! d = 3 + 7 m = 73 for n = 100 and stride 10 (groups 2 + 21 + 50).

use crate::planning::chomp::{self, w_obs_at, ChompParams};
use crate::planning::squares2d::Squares;

/// What phi needs: G's weights (lambda_obs, epsilon), the probe offset and the stride.
#[derive(Debug, Clone)]
pub struct FeatureConfig {
    pub chomp: ChompParams,
    pub probe_offset: f64,
    pub stride: usize,
}

/// Number of sampled waypoints.
pub fn n_samples(n_waypoints: usize, stride: usize) -> usize {
    n_waypoints / stride
}

/// The dimension d = 3 + 7 m.
pub fn dim(n_waypoints: usize, stride: usize) -> usize {
    3 + 7 * n_samples(n_waypoints, stride)
}

/// Writes phi(x, xi) into `out` (length [`dim`]); see the module doc for the layout.
pub fn phi(
    squares: &Squares,
    seed: &[[f64; 2]],
    start: [f64; 2],
    goal: [f64; 2],
    cfg: &FeatureConfig,
    out: &mut [f64],
) {
    let n = seed.len();
    let m = n_samples(n, cfg.stride);
    assert_eq!(out.len(), 3 + 7 * m, "feature buffer length");
    let eps = cfg.chomp.epsilon;
    let mut g = vec![[0.0; 2]; n];
    let obj = chomp::objective_and_gradient(squares, seed, start, goal, &cfg.chomp, &mut g);
    let mut ainv_g = g.clone();
    chomp::solve_a(&mut ainv_g);
    out[0] = obj.total;
    out[1] = g
        .iter()
        .zip(&ainv_g)
        .map(|(a, b)| a[0] * b[0] + a[1] * b[1])
        .sum();
    out[2] = g
        .windows(2)
        .map(|w| w[0][0] * w[1][0] + w[0][1] * w[1][1])
        .sum();
    let r = cfg.probe_offset;
    for k in 0..m {
        let i = k * cfg.stride + cfg.stride / 2;
        let x = seed[i];
        let prev = if i == 0 { start } else { seed[i - 1] };
        let next = if i + 1 == n { goal } else { seed[i + 1] };
        let t = [next[0] - prev[0], next[1] - prev[1]];
        let tl = (t[0] * t[0] + t[1] * t[1]).sqrt();
        let nu = if tl > 0.0 {
            [-t[1] / tl, t[0] / tl]
        } else {
            [0.0, 0.0]
        };
        let gi = g[i];
        let gl = (gi[0] * gi[0] + gi[1] * gi[1]).sqrt();
        let gh = if gl > 0.0 {
            [gi[0] / gl, gi[1] / gl]
        } else {
            [0.0, 0.0]
        };
        let d = gi[0] * nu[0] + gi[1] * nu[1];
        let w =
            |dir: [f64; 2], s: f64| w_obs_at(squares, [x[0] + s * dir[0], x[1] + s * dir[1]], eps);
        out[3 + k] = d.abs();
        out[3 + m + k] = if d > 0.0 {
            1.0
        } else if d < 0.0 {
            -1.0
        } else {
            0.0
        };
        out[3 + 2 * m + k] = w_obs_at(squares, x, eps);
        out[3 + 3 * m + k] = w(nu, r);
        out[3 + 4 * m + k] = w(nu, -r);
        out[3 + 5 * m + k] = w(gh, r);
        out[3 + 6 * m + k] = w(gh, -r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::chomp::straight_line;

    fn cfg() -> FeatureConfig {
        FeatureConfig {
            chomp: ChompParams::default(),
            probe_offset: 0.1,
            stride: 10,
        }
    }

    #[test]
    fn paper_dimension_is_73_in_groups_2_21_50() {
        assert_eq!(dim(100, 10), 73);
        assert_eq!(n_samples(100, 10), 10);
    }

    #[test]
    fn far_from_obstacles_only_smoothness_remains() {
        let sq = Squares::new(&[[5.0, 5.0]], 0.1, 0.05).unwrap();
        let seed = straight_line([0.0, 0.0], [1.0, 1.0], 100);
        let mut out = vec![0.0; 73];
        phi(&sq, &seed, [0.0, 0.0], [1.0, 1.0], &cfg(), &mut out);
        // The straight line minimises G_smooth: G = 2 / (2 * 101), zero gradient.
        assert!((out[0] - 1.0 / 101.0).abs() < 1e-14);
        assert!(out[1..].iter().all(|v| v.abs() < 1e-12), "{out:?}");
    }

    #[test]
    fn probes_and_perpendicular_gradient_see_a_square_beside_the_path() {
        // A square centred 0.08 to the left of the diagonal, beside sample k = 4 (waypoint
        // 45): its nearest corner is 0.0093 from the path, within epsilon; the left probe is
        // inside the square, the right one free.
        let seed = straight_line([0.0, 0.0], [1.0, 1.0], 100);
        let k = 4;
        let x = seed[45];
        let nu = [-(0.5f64.sqrt()), 0.5f64.sqrt()];
        let c = [x[0] + 0.08 * nu[0], x[1] + 0.08 * nu[1]];
        let sq = Squares::new(&[c], 0.1, 0.05).unwrap();
        let mut out = vec![0.0; 73];
        phi(&sq, &seed, [0.0, 0.0], [1.0, 1.0], &cfg(), &mut out);
        let w = |p: [f64; 2]| chomp::w_obs(sq.signed_distance(p), 0.05).0;
        assert!((out[23 + k] - w(x)).abs() < 1e-15 && out[23 + k] > 0.0);
        let left = w([x[0] + 0.1 * nu[0], x[1] + 0.1 * nu[1]]);
        assert!((out[33 + k] - left).abs() < 1e-15 && left > 0.025);
        assert_eq!(out[43 + k], 0.0);
        // The gradient pushes the path away from the square (to the right): G decreases
        // along -g, so g points left, d = g . nu > 0.
        assert_eq!(out[13 + k], 1.0);
        assert!(out[3 + k] > 0.0);
        // Probes along +g (towards the square) see a larger cost than along -g.
        assert!(out[53 + k] > out[63 + k]);
        assert!(out[1] > 0.0);
    }
}
