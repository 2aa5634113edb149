//! The reduced linear model a solver works on: a map `A` from a weight vector `w` to the
//! scores `s_ij` of the *active* training environments (those with some `l_ij > 0`), with
//! its adjoint, and a preconditioner for Hessians of the form `A^T C A + lambda I`.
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
//!
//! Preconditioning is what makes the Env case fast. In score space (`s_j = Z u_j`) the
//! Hessian block of element j is `C_j + lambda K^+` with `K = Z Z^T` the Gram matrix; when the
//! per-pair curvature `C` dominates `lambda K^+` its diagonal approximation
//! `e_ij = 1 / (c_ij + lambda (K^+)_ii)` is nearly exact, and the centring constraint then
//! reduces to an `e`-weighted mean over elements per environment. Mapping to and from score
//! space costs two products with `Z Lambda^-1` (columns of Z are orthogonal), about one
//! Hessian product. On a case C-sized square problem this takes CG from ~500 to ~10
//! iterations. When `lambda K^+` dominates (large lambda) a projected Jacobi preconditioner in
//! weight space is used instead.

use rayon::prelude::*;

use super::data::{Phi, Standardizer};
use super::gemm::{gemm_nt_op, Operand, PackedA, PackedB};
use super::linalg::{
    axpy, basis, cholesky_blocked, cholesky_solve, dot, gemm_nt, lower_submatrix, mirror_lower,
    spd_inverse_lower, symv_lower, transpose,
};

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
    /// Preconditioner data for the Hessian `A^T C A + lambda I` (per-pair curvature `c`,
    /// `rows x l`).
    type Pre: Sync;
    fn preconditioner(&self, c: &[f64], lambda: f64) -> Self::Pre;
    /// Applies the preconditioner to a feasible vector `r`; the result is feasible (centred
    /// for Env).
    fn precondition(&self, pre: &Self::Pre, r: &[f64], out: &mut [f64]);
    /// The diagonal of `A^T A` on the feasible subspace (length [`Design::dim`]). It is the
    /// whole of `A^T A`: [`super::linalg::basis`] makes the columns of Z orthogonal, so
    /// `A^T A w` is this diagonal times `w` for feasible `w` (up to rounding).
    fn gram_diag(&self) -> Vec<f64>;
    /// A factorisation of the dual Newton matrix `N = A A^T / lambda + diag(dg)` on the pairs
    /// with a positive loss (the others are fixed at 0 and never enter), for the interior-point
    /// method and the direct square solve (see `solvers.rs`). `dg` (`rows x l`) must be positive
    /// on those pairs. None when the matrix is not numerically positive definite. `spent`
    /// is an earlier factorisation of this design that is no longer needed (the interior-point
    /// method's previous iteration's): its buffers are reused where they fit, so an iteration
    /// does not allocate, and fault in, the per-element inverses again.
    type Kkt: Sync;
    fn kkt(&self, dg: &[f64], lambda: f64, spent: Option<Self::Kkt>) -> Option<Self::Kkt>;
    /// `x = N^-1 b` (`rows x l`; entries of zero-loss pairs are ignored in b and 0 in x).
    fn kkt_solve(&self, k: &Self::Kkt, b: &[f64], x: &mut [f64]);
    /// Multiply-adds of one [`Design::kkt`] and of one [`Design::kkt_solve`], and of one
    /// product with A and one with `A^T` (the unit in which solvers count their work). The
    /// Env design keeps the counts of `train_level` version 12 (its inverses' plain product,
    /// its solves' per-pair centring sums), so that products compare across versions.
    fn kkt_work(&self) -> (f64, f64, f64);
    /// This design as the Env design, for the solvers that use its per-environment block
    /// structure (`solvers::bcd_hinge`).
    fn as_env(&self) -> Option<&EnvDesign> {
        None
    }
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
    /// Z packed for the product kernel as the A of `s = Z U^T` ([`Design::scores`]), and
    /// `Z^T` as the B of `A^T g = g^T Z` ([`Design::adjoint`]) and of `R Z`
    /// ([`Design::kkt`]): every product of a fit shares them instead of packing the `n x r`
    /// coordinates again.
    pub zpack: PackedA,
    pub ztpack: PackedB,
    /// `Lambda^-1 Z^T` (`r x n`), `Lambda = diag(Z^T Z)`: the pseudo-inverse of Z when its
    /// columns are orthogonal, as those of `linalg::basis` are.
    pub zpinv: Vec<f64>,
    /// `Z Lambda^-1` (`n x r`).
    pub zl: Vec<f64>,
    /// `kappa_i = (K^+)_ii = sum_k z_ik^2 / Lambda_k^2`, the diagonal of the pseudo-inverse
    /// of the Gram matrix `K = Z Z^T`.
    pub kappa: Vec<f64>,
    /// `Lambda = diag(Z^T Z)` (`r`), the eigenvalues of K.
    pub colsq: Vec<f64>,
    /// The Gram matrix `K = Z Z^T` (`n x n`), for the dual Newton systems.
    pub gram: Vec<f64>,
    pub losses: Vec<f64>,
    /// `K^-1` and its row sums when K is invertible (r = n), built with the design (see
    /// [`EnvDesign::inverse_gram`]).
    pub inverse: Option<(Vec<f64>, Vec<f64>)>,
}

impl EnvDesign {
    /// `M = K^-1` (`n x n`) and its row sums, for the active-set method's solve over the
    /// fixed pairs (`active_set.rs`); None when K is singular (r < n). Built once with the
    /// design, like [`EnvDesign::gram`] (so every lambda fitted on it shares them and no
    /// solver counts their cost), and not lazily: the lambdas are fitted in parallel, and a
    /// lazy cell initialised inside a rayon task can be re-entered by a task the same thread
    /// steals while it waits.
    pub fn inverse_gram(&self) -> Option<&(Vec<f64>, Vec<f64>)> {
        self.inverse.as_ref()
    }
}

/// `K^-1 = (Z Lambda^-1)(Z Lambda^-1)^T` (Z's columns being orthogonal) and its row sums,
/// when K is invertible (r = n).
fn inverse_gram(zl: &[f64], n: usize, r: usize) -> Option<(Vec<f64>, Vec<f64>)> {
    if n == 0 || r < n {
        return None;
    }
    let mut m = vec![0.0; n * n];
    gemm_nt(zl, n, zl, n, r, &mut m);
    let m1 = m.chunks_exact(n).map(|row| row.iter().sum()).collect();
    Some((m, m1))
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
    /// The environment of each design row (the active ones of the rows it was built on).
    pub rows: Vec<usize>,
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

/// Maps full Env weights (`l x (d + 1)`) of a design built with bias feature `bias` to
/// the weights of the plain design (bias feature 1) that give the same scores.
pub(crate) fn scale_bias(w: &mut [f64], dp: usize, bias: f64) {
    for row in w.chunks_exact_mut(dp) {
        row[dp - 1] *= bias;
    }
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
    #[cfg(test)]
    pub fn env(phi: &Phi, std: &Standardizer, losses: &[f64], l: usize, rows: &[usize]) -> Self {
        Self::env_biased(phi, std, losses, l, rows, 1.0)
    }

    /// `Reduced::env` (a test helper) with the bias feature set to `bias` instead of 1
    /// (LIBLINEAR's `-B`): the larger it is, the less the regulariser holds back each
    /// element's bias, since the bias weight `b` costs `lambda b^2 / 2` for a score of
    /// `b * bias`. A weight vector of this design scores like one of the plain design whose
    /// bias weight is multiplied by `bias` ([`scale_bias`]).
    pub fn env_biased(
        phi: &Phi,
        std: &Standardizer,
        losses: &[f64],
        l: usize,
        rows: &[usize],
        bias: f64,
    ) -> Self {
        let (act, act_losses) = active(losses, l, rows);
        let dp = phi.d() + 1;
        let mut x = env_rows(phi, std, &act);
        if bias != 1.0 {
            for row in x.chunks_exact_mut(dp) {
                row[dp - 1] = bias;
            }
        }
        let b = basis(&x, act.len(), dp);
        let n = act.len();
        let zt = transpose(&b.z, n, b.r);
        let r = b.r;
        let colsq: Vec<f64> = zt
            .chunks_exact(n.max(1))
            .take(r)
            .map(|c| dot(c, c))
            .collect();
        let mut zpinv = zt.clone();
        for (row, &lk) in zpinv.chunks_exact_mut(n.max(1)).take(r).zip(&colsq) {
            row.iter_mut().for_each(|v| *v /= lk);
        }
        let zl = transpose(&zpinv, r, n);
        let inverse = inverse_gram(&zl, n, r);
        let kappa = (0..n)
            .map(|i| (0..r).map(|k| (b.z[i * r + k] / colsq[k]).powi(2)).sum())
            .collect();
        let mut gram = vec![0.0; n * n];
        gemm_nt(&b.z, n, &b.z, n, r, &mut gram);
        Reduced {
            design: EnvDesign {
                n,
                l,
                r: b.r,
                zpack: PackedA::new(&b.z, n, b.r, b.r),
                ztpack: PackedB::new(&zt, b.r, n, n),
                z: b.z,
                zt,
                zpinv,
                zl,
                kappa,
                colsq,
                gram,
                losses: act_losses,
                inverse,
            },
            q: b.q,
            full_dim: dp,
            rows: act,
        }
    }
}

/// The energy of a centred Pair design, relative to the uncentred one's, at or below which
/// it is rounding residue ([`Reduced::pair`]): residues are about 1e-32 of it, and a
/// feature's real variation over the library this small (1e-10 of its size) is below what
/// its doubles can tell apart from the centring's rounding anyway.
const CANCELLED: f64 = 1e-20;

impl Reduced<PairDesign> {
    /// Builds the Pair design from all-row losses (`n x l`) and training rows.
    pub fn pair(phi: &Phi, std: &Standardizer, losses: &[f64], l: usize, rows: &[usize]) -> Self {
        let (act, act_losses) = active(losses, l, rows);
        let d = phi.d();
        let x = pair_rows(phi, l, std, &act);
        // Features the same for every element centre to rounding residuals, about 1e-16 of
        // their size. When nothing else is left, the basis would be those residuals (the
        // rank test is relative to the largest of them) and the scores their noise: a
        // centred design below [`CANCELLED`] of the uncentred one's energy has no direction.
        let centred: f64 = x.iter().map(|v| v * v).sum();
        let uncentred = || {
            let mut out = vec![0.0; d];
            act.iter()
                .flat_map(|&i| (0..l).map(move |j| (i, j)))
                .map(|(i, j)| {
                    std.apply(phi.row(i, j), &mut out);
                    out.iter().map(|v| v * v).sum::<f64>()
                })
                .sum::<f64>()
        };
        let b = if centred > 0.0 && centred <= CANCELLED * uncentred() {
            basis(&[], 0, d)
        } else {
            basis(&x, act.len() * l, d)
        };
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
            rows: act,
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
    fn as_env(&self) -> Option<&EnvDesign> {
        Some(self)
    }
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
        debug_assert_eq!(w.len(), self.l * self.r);
        debug_assert_eq!(s.len(), self.n * self.l);
        let (a, b) = (Operand::Packed(&self.zpack, 0), Operand::Rows(w, self.r));
        gemm_nt_op((self.n, self.l, self.r), a, b, s);
    }
    fn adjoint(&self, g: &[f64], out: &mut [f64]) {
        debug_assert_eq!(g.len(), self.n * self.l);
        debug_assert_eq!(out.len(), self.l * self.r);
        // A = g^T, packed from g's columns without forming it.
        let (a, b) = (Operand::Cols(g, self.l), Operand::Packed(&self.ztpack, 0));
        gemm_nt_op((self.l, self.r, self.n), a, b, out);
        centre(out, self.l, self.r);
    }
    type Pre = EnvPre;
    fn preconditioner(&self, c: &[f64], lambda: f64) -> EnvPre {
        let (n, l, r) = (self.n, self.l, self.r);
        // Score space: in terms of s_j = Z u_j the Hessian block is C_j + lambda K^-1, whose
        // diagonal approximation is good when the curvature dominates lambda K^-1.
        let mut weight_dom = 0usize;
        let mut score_dom = 0usize;
        for i in 0..n {
            for j in 0..l {
                let cij = c[i * l + j];
                if cij > lambda * self.kappa[i] {
                    score_dom += 1;
                } else {
                    weight_dom += 1;
                }
            }
        }
        if score_dom >= weight_dom {
            let e = (0..n * l)
                .map(|k| 1.0 / (c[k] + lambda * self.kappa[k / l]))
                .collect();
            EnvPre::Score(e)
        } else {
            // Jacobi in weight space: diag(A^T C A) + lambda, out[j][k] = sum_i c_ij z_ik^2.
            let zsq_t: Vec<f64> = self.zt.iter().map(|v| v * v).collect();
            let ct = transpose(c, n, l);
            let mut h = vec![0.0; l * r];
            gemm_nt(&ct, l, &zsq_t, r, n, &mut h);
            h.iter_mut().for_each(|v| *v += lambda);
            EnvPre::Jacobi(h)
        }
    }
    fn precondition(&self, pre: &EnvPre, r: &[f64], out: &mut [f64]) {
        let (n, l, rr) = (self.n, self.l, self.r);
        match pre {
            EnvPre::Jacobi(h) => {
                // Minimise sum h y^2 / 2 - r.y subject to sum_j y_j = 0.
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
            EnvPre::Score(e) => {
                // rho_j = Z^+T r_j (env space), rho_ij <- e_ij (rho_ij - m_i) with m_i the
                // e-weighted mean over j (keeps sum_j y_j = 0), y_j = Z^+ rho_j.
                let mut rho = vec![0.0; l * n];
                gemm_nt(r, l, &self.zl, n, rr, &mut rho);
                let mut rt = transpose(&rho, l, n);
                for i in 0..n {
                    let row = &mut rt[i * l..(i + 1) * l];
                    let ei = &e[i * l..(i + 1) * l];
                    let m = dot(ei, row) / ei.iter().sum::<f64>();
                    for (v, &w) in row.iter_mut().zip(ei) {
                        *v = w * (*v - m);
                    }
                }
                let rho = transpose(&rt, n, l);
                gemm_nt(&rho, l, &self.zpinv, rr, n, out);
            }
        }
    }
    fn gram_diag(&self) -> Vec<f64> {
        // Block j of A^T A w is centre(Z^T Z u_j) = Lambda u_j for centred u.
        self.colsq.repeat(self.l)
    }
    type Kkt = EnvKkt;
    fn kkt(&self, dg: &[f64], lambda: f64, spent: Option<EnvKkt>) -> Option<EnvKkt> {
        // In block form, with x_j the duals of element j on its rows with a positive loss
        // (Z_j those rows of Z) and Y = mean_j Z_j^T x_j (the centring):
        //   B_j x_j - Z_j Y / lambda = b_j,  B_j = diag(dg_j) + Z_j Z_j^T / lambda,
        // so x_j = B_j^-1 (b_j + Z_j Y / lambda), and Y solves the r x r system
        //   S Y = lambda sum_j Z_j^T B_j^-1 b_j,  S = l lambda I - Z^T R Z,
        //   R = sum_j (B_j^-1 scattered to the rows of element j),
        // S being positive definite (Z_j^T B_j^-1 Z_j < lambda I).
        let (n, l, r) = (self.n, self.l, self.r);
        // The spent factorisation's inverses take the new ones (each element's rows, and so
        // its block's size, are the design's).
        let buffers = match spent {
            Some(k) if k.binv.len() == l => k.binv,
            _ => vec![Vec::new(); l],
        };
        // The per-element inverses are independent: computed in parallel.
        let blocks: Vec<Option<(Vec<usize>, Vec<f64>)>> = (0..l)
            .into_par_iter()
            .zip(buffers)
            .map(|(j, buffer)| {
                let v: Vec<usize> = (0..n).filter(|&i| self.losses[i * l + j] > 0.0).collect();
                let nj = v.len();
                if !v
                    .iter()
                    .all(|&i| dg[i * l + j] > 0.0 && dg[i * l + j].is_finite())
                {
                    return None;
                }
                // The lower triangle only (the factorisation reads nothing else), with
                // zeros above it.
                let mut b = lower_submatrix(&self.gram, n, &v, lambda, buffer);
                for (p, &i) in v.iter().enumerate() {
                    b[p * nj + p] += dg[i * l + j];
                }
                let inv = spd_inverse_lower(b, nj)?;
                Some((v, inv))
            })
            .collect();
        let mut vars = Vec::with_capacity(l);
        let mut binv = Vec::with_capacity(l);
        for blk in blocks {
            let (v, inv) = blk?;
            vars.push(v);
            binv.push(inv);
        }
        // R's lower triangle, by bands of rows in parallel, each entry summed over the
        // elements in order (so the sums do not depend on the split); then mirrored.
        let mut big_r = vec![0.0; n * n];
        big_r
            .par_chunks_mut(R_BAND * n.max(1))
            .enumerate()
            .for_each(|(band, rows)| {
                let (i0, i1) = (band * R_BAND, ((band + 1) * R_BAND).min(n));
                for (v, inv) in vars.iter().zip(&binv) {
                    let nj = v.len();
                    for p in v.partition_point(|&i| i < i0)..v.partition_point(|&i| i < i1) {
                        let dst = &mut rows[(v[p] - i0) * n..(v[p] - i0 + 1) * n];
                        for (&k, &x) in v.iter().zip(&inv[p * nj..p * nj + p + 1]) {
                            dst[k] += x;
                        }
                    }
                }
            });
        mirror_lower(&mut big_r, n);
        // Z^T R Z via R Z (n x r) and Z^T (R Z).
        let mut rz = vec![0.0; n * r];
        let zt = Operand::Packed(&self.ztpack, 0);
        gemm_nt_op((n, r, n), Operand::Rows(&big_r, n), zt, &mut rz);
        let rzt = transpose(&rz, n, r);
        let mut schur = vec![0.0; r * r];
        gemm_nt(&self.zt, r, &rzt, r, n, &mut schur);
        for (k, v) in schur.iter_mut().enumerate() {
            *v = -*v;
            if k % (r + 1) == 0 {
                *v += l as f64 * lambda;
            }
        }
        if r > 0 && !cholesky_blocked(&mut schur, r) {
            return None;
        }
        Some(EnvKkt {
            vars,
            binv,
            schur,
            lambda,
        })
    }
    fn kkt_solve(&self, k: &EnvKkt, b: &[f64], x: &mut [f64]) {
        let (n, l, r) = (self.n, self.l, self.r);
        // t_j = B_j^-1 b_j per element (in parallel), then the centring's right-hand side
        // lambda sum_j Z_j^T t_j = lambda Z^T T with T_i = sum_j t_ij (summed in element
        // order, so the result does not depend on the thread count).
        let solve = |j: usize, rhs: &dyn Fn(usize) -> f64| -> Vec<f64> {
            let v = &k.vars[j];
            let bj: Vec<f64> = v.iter().map(|&i| rhs(i * l + j)).collect();
            let mut tj = vec![0.0; v.len()];
            symv_lower(&k.binv[j], v.len(), &bj, &mut tj);
            tj
        };
        let t: Vec<Vec<f64>> = (0..l)
            .into_par_iter()
            .map(|j| solve(j, &|q| b[q]))
            .collect();
        let mut tsum = vec![0.0; n];
        for (v, tj) in k.vars.iter().zip(&t) {
            for (&i, &ti) in v.iter().zip(tj) {
                tsum[i] += ti;
            }
        }
        let mut c = vec![0.0; r];
        for (i, &ti) in tsum.iter().enumerate() {
            axpy(ti, &self.z[i * r..(i + 1) * r], &mut c);
        }
        c.iter_mut().for_each(|v| *v *= k.lambda);
        if r > 0 {
            cholesky_solve(&k.schur, r, &mut c);
        }
        // c is now Y; x_j = B_j^-1 (b_j + Z_j Y / lambda), with (Z Y)_i once per row.
        let zy: Vec<f64> = (0..n)
            .map(|i| dot(&self.z[i * r..(i + 1) * r], &c) / k.lambda)
            .collect();
        let t: Vec<Vec<f64>> = (0..l)
            .into_par_iter()
            .map(|j| solve(j, &|q| b[q] + zy[q / l]))
            .collect();
        x.fill(0.0);
        for (j, (v, tj)) in k.vars.iter().zip(&t).enumerate() {
            for (&i, &ti) in v.iter().zip(tj) {
                x[i * l + j] = ti;
            }
        }
    }
    fn kkt_work(&self) -> (f64, f64, f64) {
        let (n, l, r) = (self.n as f64, self.l, self.r as f64);
        let (mut cube, mut sq, mut lin) = (0.0, 0.0, 0.0);
        for j in 0..l {
            let nj = (0..self.n)
                .filter(|&i| self.losses[i * l + j] > 0.0)
                .count() as f64;
            cube += nj * nj * nj * 1.5 + nj * nj;
            sq += 2.0 * nj * nj;
            lin += 2.0 * nj * r;
        }
        let factor = cube + 2.0 * n * n * r + r * r * r / 3.0;
        (factor, sq + lin + r * r, 2.0 * n * l as f64 * r)
    }
}

/// Rows of R per parallel task of [`EnvDesign`]'s [`Design::kkt`].
const R_BAND: usize = 16;

/// The dual Newton factorisation of the Env design (see its [`Design::kkt`]).
pub(crate) struct EnvKkt {
    /// Per element, the rows with a positive loss.
    vars: Vec<Vec<usize>>,
    /// Per element, `B_j^-1` on those rows (its lower triangle: the strict upper one is
    /// not kept up to date, see [`spd_inverse_lower`]).
    binv: Vec<Vec<f64>>,
    /// Cholesky factor of the centring system S (`r x r`).
    schur: Vec<f64>,
    lambda: f64,
}

/// Preconditioner of the Env design.
pub(crate) enum EnvPre {
    /// Diagonal of the Hessian in weight coordinates (`l x r`).
    Jacobi(Vec<f64>),
    /// Inverse diagonal of the score-space Hessian `C + lambda K^-1` (`n x l`).
    Score(Vec<f64>),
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
    type Pre = Vec<f64>;
    fn preconditioner(&self, c: &[f64], lambda: f64) -> Vec<f64> {
        let mut out = vec![lambda; self.r];
        if self.r == 0 {
            return out;
        }
        for (&ci, zi) in c.iter().zip(self.z.chunks_exact(self.r)) {
            if ci != 0.0 {
                for (ok, zk) in out.iter_mut().zip(zi) {
                    *ok += ci * zk * zk;
                }
            }
        }
        out
    }
    fn precondition(&self, h: &Vec<f64>, r: &[f64], out: &mut [f64]) {
        for ((o, ri), hi) in out.iter_mut().zip(r).zip(h) {
            *o = ri / hi;
        }
    }
    fn gram_diag(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.r];
        for zi in self.z.chunks_exact(self.r.max(1)) {
            for (o, v) in out.iter_mut().zip(zi) {
                *o += v * v;
            }
        }
        out
    }
    type Kkt = PairKkt;
    fn kkt(&self, dg: &[f64], lambda: f64, _spent: Option<PairKkt>) -> Option<PairKkt> {
        // Woodbury in weight space: N^-1 = E - E Z (lambda I + Z^T E Z)^-1 Z^T E, E = diag(dg)^-1,
        // over the pairs with a positive loss.
        let r = self.r;
        let vars: Vec<usize> = (0..self.losses.len())
            .filter(|&k| self.losses[k] > 0.0)
            .collect();
        let mut einv = vec![0.0; self.losses.len()];
        let mut scaled_t = vec![0.0; r * vars.len()];
        for (p, &k) in vars.iter().enumerate() {
            let d = dg[k];
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            einv[k] = 1.0 / d;
            let s = einv[k].sqrt();
            for c in 0..r {
                scaled_t[c * vars.len() + p] = s * self.z[k * r + c];
            }
        }
        let mut h = vec![0.0; r * r];
        gemm_nt(&scaled_t, r, &scaled_t, r, vars.len(), &mut h);
        for c in 0..r {
            h[c * r + c] += lambda;
        }
        if r > 0 && !cholesky_blocked(&mut h, r) {
            return None;
        }
        Some(PairKkt { vars, einv, h })
    }
    fn kkt_solve(&self, k: &PairKkt, b: &[f64], x: &mut [f64]) {
        let r = self.r;
        x.fill(0.0);
        let mut t = vec![0.0; r];
        for &p in &k.vars {
            if r > 0 {
                axpy(k.einv[p] * b[p], &self.z[p * r..(p + 1) * r], &mut t);
            }
        }
        if r > 0 {
            cholesky_solve(&k.h, r, &mut t);
        }
        for &p in &k.vars {
            let zt = if r > 0 {
                dot(&self.z[p * r..(p + 1) * r], &t)
            } else {
                0.0
            };
            x[p] = k.einv[p] * (b[p] - zt);
        }
    }
    fn kkt_work(&self) -> (f64, f64, f64) {
        let r = self.r as f64;
        let mv = self.losses.iter().filter(|&&v| v > 0.0).count() as f64;
        (
            mv * r * r + r * r * r / 3.0,
            2.0 * mv * r + r * r,
            2.0 * (self.n * self.l) as f64 * r,
        )
    }
}

/// The dual Newton factorisation of the Pair design (see its [`Design::kkt`]).
pub(crate) struct PairKkt {
    vars: Vec<usize>,
    /// `1 / dg` on the pairs with a positive loss, 0 elsewhere.
    einv: Vec<f64>,
    /// Cholesky factor of `lambda I + Z^T E Z` (`r x r`).
    h: Vec<f64>,
}
