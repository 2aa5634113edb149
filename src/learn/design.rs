//! The reduced linear model a solver works on: a map `A` from a weight vector `w` to the
//! scores `s_ij` of the *active* training environments (those with some `l_ij > 0`), with
//! its adjoint, and a diagonal preconditioner.
//!
//! Both feature cases become one of these after projection onto an orthonormal basis `Q` of
//! the active training features (representer theorem, see `linalg::basis`):
//! - Env (`phi(x)`, eq. 16): `x_i = (std(phi_i), 1)`, `z_i = Q x_i` (r dims), weights `U`
//!   (`l x r`, rows `u_j`) kept centred (`sum_j u_j = 0`), `s_ij = u_j . z_i`. The paper
//!   penalises the uncentred `beta_j` and scores with the centred ones; its optimum is centred
//!   (the loss gradient is centred over j, so `lambda beta = -grad` is too), so solving over
//!   centred weights is the same problem, and every iterate here stays centred exactly.
//! - Pair (`phi(x, xi)`, eq. 15): `x_ij = std(phi_ij) - mean_l std(phi_il)`, `z_ij = Q x_ij`,
//!   one weight vector `w` (r dims), `s_ij = w . z_ij`.
//!
//! Inactive environments contribute nothing to the objective and are left out, so deep levels
//! (most environments solved) are cheap. Full-space weights are `Q^T u_j` / `Q^T w`.

use super::data::{Phi, Standardizer};
use super::linalg::{axpy, basis, dot, gemm_nt, transpose};

/// What a solver needs from a feature case.
pub(crate) trait Design: Sync {
    /// Active environments (rows of the score matrix).
    fn rows(&self) -> usize;
    /// Library size.
    fn l(&self) -> usize;
    /// Length of the weight vector.
    fn dim(&self) -> usize;
    /// Number of weight vectors the weights hold (Env: l, Pair: 1).
    fn blocks(&self) -> usize;
    /// Marginal losses of the active rows, `rows x l`.
    fn losses(&self) -> &[f64];
    /// `s = A w` (`rows x l`).
    fn scores(&self, w: &[f64], s: &mut [f64]);
    /// `out = A^T g` for `g` of shape `rows x l` (the gradient of `sum g_ij s_ij`), already in
    /// the feasible subspace (centred for Env).
    fn adjoint(&self, g: &[f64], out: &mut [f64]);
    /// `diag(A^T C A)` for per-pair weights `c` (`rows x l`), in weight coordinates.
    fn curvature_diag(&self, c: &[f64], out: &mut [f64]);
    /// Applies the inverse of the diagonal preconditioner `h` to a feasible vector `r`,
    /// restricted to the feasible subspace (for Env: minimise `sum h y^2/2 - r.y` subject to
    /// `sum_j y_j = 0`, i.e. `y_jk = (r_jk - mu_k) / h_jk`).
    fn precondition(&self, h: &[f64], r: &[f64], out: &mut [f64]);
}

/// phi(x): per-element weights `U` (`l x r`).
pub(crate) struct EnvDesign {
    pub n: usize,
    pub l: usize,
    pub r: usize,
    /// `n x r` coordinates.
    pub z: Vec<f64>,
    /// `r x n`.
    pub zt: Vec<f64>,
    pub losses: Vec<f64>,
}

/// phi(x, xi): shared weights `w` (r).
pub(crate) struct PairDesign {
    pub n: usize,
    pub l: usize,
    pub r: usize,
    /// `(n * l) x r` coordinates of the centred pair features.
    pub z: Vec<f64>,
    pub losses: Vec<f64>,
}

/// A design plus what is needed to map its weights back to the full feature space.
pub(crate) struct Reduced<D> {
    pub design: D,
    /// `r x d'`, orthonormal rows.
    pub q: Vec<f64>,
    /// Full feature dimension d' (Env: d + 1 for the bias).
    pub full_dim: usize,
}

/// Rows (of `rows`) whose marginal losses are not all zero, with their loss rows.
fn active(losses: &[f64], l: usize, rows: &[usize]) -> (Vec<usize>, Vec<f64>) {
    let mut act = Vec::new();
    let mut out = Vec::new();
    for &i in rows {
        let row = &losses[i * l..(i + 1) * l];
        if row.iter().any(|&v| v > 0.0) {
            act.push(i);
            out.extend_from_slice(row);
        }
    }
    (act, out)
}

/// Standardised Env features with the bias appended: `(std(phi_i), 1)`, for the given rows.
pub(crate) fn env_rows(phi: &Phi, std: &Standardizer, rows: &[usize]) -> Vec<f64> {
    let d = phi.d();
    let dp = d + 1;
    let mut x = vec![0.0; rows.len() * dp];
    for (k, &i) in rows.iter().enumerate() {
        let out = &mut x[k * dp..(k + 1) * dp];
        std.apply(phi.row(i, 0), &mut out[..d]);
        out[d] = 1.0;
    }
    x
}

/// Standardised Pair features centred over the library: `rows * l x d`.
pub(crate) fn pair_rows(phi: &Phi, l: usize, std: &Standardizer, rows: &[usize]) -> Vec<f64> {
    let d = phi.d();
    let mut x = vec![0.0; rows.len() * l * d];
    let mut mean = vec![0.0; d];
    for (k, &i) in rows.iter().enumerate() {
        let block = &mut x[k * l * d..(k + 1) * l * d];
        mean.fill(0.0);
        for j in 0..l {
            let out = &mut block[j * d..(j + 1) * d];
            std.apply(phi.row(i, j), out);
            axpy(1.0 / l as f64, out, &mut mean);
        }
        for out in block.chunks_exact_mut(d.max(1)).take(l) {
            if d > 0 {
                axpy(-1.0, &mean, out);
            }
        }
    }
    x
}

impl Reduced<EnvDesign> {
    /// Builds the Env design from all-row losses (`n x l`) and training rows.
    pub fn env(phi: &Phi, std: &Standardizer, losses: &[f64], l: usize, rows: &[usize]) -> Self {
        let (act, act_losses) = active(losses, l, rows);
        let dp = phi.d() + 1;
        let x = env_rows(phi, std, &act);
        let b = basis(&x, act.len(), dp);
        let n = act.len();
        let zt = transpose(&b.z, n, b.r);
        Reduced {
            design: EnvDesign {
                n,
                l,
                r: b.r,
                z: b.z,
                zt,
                losses: act_losses,
            },
            q: b.q,
            full_dim: dp,
        }
    }
}

impl Reduced<PairDesign> {
    /// Builds the Pair design from all-row losses (`n x l`) and training rows.
    pub fn pair(phi: &Phi, std: &Standardizer, losses: &[f64], l: usize, rows: &[usize]) -> Self {
        let (act, act_losses) = active(losses, l, rows);
        let d = phi.d();
        let x = pair_rows(phi, l, std, &act);
        let b = basis(&x, act.len() * l, d);
        Reduced {
            design: PairDesign {
                n: act.len(),
                l,
                r: b.r,
                z: b.z,
                losses: act_losses,
            },
            q: b.q,
            full_dim: d,
        }
    }
}

impl<D: Design> Reduced<D> {
    /// Full-space weights: Env `l x d'` (`beta_j = Q^T u_j`), Pair `d` (`beta = Q^T w`).
    pub fn full_weights(&self, w: &[f64]) -> Vec<f64> {
        let blocks = self.design.blocks();
        let r = self.design.dim() / blocks;
        let dp = self.full_dim;
        let mut out = vec![0.0; blocks * dp];
        if r == 0 {
            return out;
        }
        let qt = transpose(&self.q, r, dp);
        gemm_nt(w, blocks, &qt, dp, r, &mut out);
        out
    }
}

impl Design for EnvDesign {
    fn rows(&self) -> usize {
        self.n
    }
    fn l(&self) -> usize {
        self.l
    }
    fn dim(&self) -> usize {
        self.l * self.r
    }
    fn blocks(&self) -> usize {
        self.l
    }
    fn losses(&self) -> &[f64] {
        &self.losses
    }
    fn scores(&self, w: &[f64], s: &mut [f64]) {
        gemm_nt(&self.z, self.n, w, self.l, self.r, s);
    }
    fn adjoint(&self, g: &[f64], out: &mut [f64]) {
        let gt = transpose(g, self.n, self.l);
        gemm_nt(&gt, self.l, &self.zt, self.r, self.n, out);
        centre(out, self.l, self.r);
    }
    fn curvature_diag(&self, c: &[f64], out: &mut [f64]) {
        // out[j][k] = sum_i c_ij z_ik^2, as a product (C^T)(Z o Z).
        let zsq_t: Vec<f64> = self.zt.iter().map(|v| v * v).collect();
        let ct = transpose(c, self.n, self.l);
        gemm_nt(&ct, self.l, &zsq_t, self.r, self.n, out);
    }
    fn precondition(&self, h: &[f64], r: &[f64], out: &mut [f64]) {
        let (l, rr) = (self.l, self.r);
        let mut num = vec![0.0; rr];
        let mut den = vec![0.0; rr];
        for j in 0..l {
            for k in 0..rr {
                num[k] += r[j * rr + k] / h[j * rr + k];
                den[k] += 1.0 / h[j * rr + k];
            }
        }
        for k in 0..rr {
            num[k] /= den[k];
        }
        for j in 0..l {
            for k in 0..rr {
                out[j * rr + k] = (r[j * rr + k] - num[k]) / h[j * rr + k];
            }
        }
    }
}

/// Subtracts the mean row from a `l x r` matrix, in place (exact centring over elements).
pub(crate) fn centre(w: &mut [f64], l: usize, r: usize) {
    if l == 0 || r == 0 {
        return;
    }
    let mut mean = vec![0.0; r];
    for row in w.chunks_exact(r) {
        axpy(1.0 / l as f64, row, &mut mean);
    }
    for row in w.chunks_exact_mut(r) {
        axpy(-1.0, &mean, row);
    }
}

impl Design for PairDesign {
    fn rows(&self) -> usize {
        self.n
    }
    fn l(&self) -> usize {
        self.l
    }
    fn dim(&self) -> usize {
        self.r
    }
    fn blocks(&self) -> usize {
        1
    }
    fn losses(&self) -> &[f64] {
        &self.losses
    }
    fn scores(&self, w: &[f64], s: &mut [f64]) {
        if self.r == 0 {
            s.fill(0.0);
            return;
        }
        for (si, zi) in s.iter_mut().zip(self.z.chunks_exact(self.r)) {
            *si = dot(zi, w);
        }
    }
    fn adjoint(&self, g: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        if self.r == 0 {
            return;
        }
        for (&gi, zi) in g.iter().zip(self.z.chunks_exact(self.r)) {
            if gi != 0.0 {
                axpy(gi, zi, out);
            }
        }
    }
    fn curvature_diag(&self, c: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        if self.r == 0 {
            return;
        }
        for (&ci, zi) in c.iter().zip(self.z.chunks_exact(self.r)) {
            if ci != 0.0 {
                for (ok, zk) in out.iter_mut().zip(zi) {
                    *ok += ci * zk * zk;
                }
            }
        }
    }
    fn precondition(&self, h: &[f64], r: &[f64], out: &mut [f64]) {
        for ((o, ri), hi) in out.iter_mut().zip(r).zip(h) {
            *o = ri / hi;
        }
    }
}
