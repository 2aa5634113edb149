//! Dense linear algebra the learner needs and nothing more: dot products, the matrix product
//! `A B^T` (both operands row-major; the packed kernel of `gemm.rs`), blocked Cholesky
//! factorisation and SPD inverse, a symmetric eigendecomposition, and the orthonormal basis
//! of a set of feature vectors.
//!
//! The project keeps its dependencies minimal, so this is written here: Householder
//! tridiagonalisation plus implicit QL (the EISPACK `tred2`/`tql2` pair, as in JAMA), stored
//! column-major so the Givens updates run along contiguous memory. Sizes are at most a few
//! thousand, where O(n^3) with a small constant is fine.

use super::gemm::{gemm_nt_acc, gemm_nt_acc_op, gemm_nt_op, Operand, PackedA, PackedB, Scratch};

/// `sum_k a_k b_k` with four independent accumulators (lets the compiler vectorise).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `y += alpha x`.
#[inline]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Whether the CPU has AVX2 and FMA (the packed kernel's fast path).
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Defines `$name` as `$body` compiled for AVX2 where the CPU has it, and as built (the
/// baseline x86-64: SSE2, two lanes) elsewhere. `$body` is `#[inline(always)]`, so that it
/// and what it inlines (`dot`, `axpy`, the divisions) compile inside the AVX2 function. The
/// same multiplications, additions, divisions and square roots in the same order (Rust fuses
/// none, and AVX2 alone has no FMA), four lanes to a register instead of two: the same bits.
macro_rules! avx2_where_available {
    (
        $(#[$doc:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $body:ident;
    ) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if has_avx2_fma() {
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                // SAFETY: the CPU has AVX2.
                return unsafe { avx2($($arg),*) };
            }
            $body($($arg),*)
        }
    };
}

/// `out = A B^T`: `out[i * n + j] = sum_t a[i * k + t] * b[j * k + t]`, A `m x k`, B `n x k`.
///
/// The packed kernel ([`gemm_nt_op`]), its blocks of output rows computed in parallel
/// when the product is large enough to pay for the threads. Every output element sums over t in
/// the same order whatever the split, so the result does not depend on the thread count.
pub(crate) fn gemm_nt(a: &[f64], m: usize, b: &[f64], n: usize, k: usize, out: &mut [f64]) {
    debug_assert_eq!(a.len(), m * k);
    debug_assert_eq!(b.len(), n * k);
    debug_assert_eq!(out.len(), m * n);
    gemm_nt_op((m, n, k), Operand::Rows(a, k), Operand::Rows(b, k), out);
}

/// Transpose of a row-major `m x n` matrix.
pub(crate) fn transpose(a: &[f64], m: usize, n: usize) -> Vec<f64> {
    let mut t = vec![0.0; m * n];
    transpose_into(a, m, n, &mut t);
    t
}

/// [`transpose`] into `t` (its first `m * n` values), for callers that reuse a buffer.
pub(crate) fn transpose_into(a: &[f64], m: usize, n: usize, t: &mut [f64]) {
    const B: usize = 32;
    for i0 in (0..m).step_by(B) {
        for j0 in (0..n).step_by(B) {
            for i in i0..(i0 + B).min(m) {
                for j in j0..(j0 + B).min(n) {
                    t[j * m + i] = a[i * n + j];
                }
            }
        }
    }
}

/// Eigendecomposition of a symmetric `n x n` matrix (row-major; only symmetry is assumed).
///
/// Returns `(values, vectors)` with values in descending order and `vectors[k * n ..]` the
/// unit eigenvector of `values[k]` (eigenvectors are rows). `A = sum_k values_k v_k v_k^T`.
pub(crate) fn sym_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    debug_assert_eq!(a.len(), n * n);
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    // Column-major V: v(r, c) = w[c * n + r]. For a symmetric input this is the same array.
    let mut w = a.to_vec();
    let mut d = vec![0.0; n];
    let mut e = vec![0.0; n];
    tred2(n, &mut w, &mut d, &mut e);
    tql2(n, &mut w, &mut d, &mut e);
    // Eigenvectors are the columns of V, i.e. the rows of w. Sort descending.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&x, &y| d[y].total_cmp(&d[x]));
    let values = order.iter().map(|&k| d[k]).collect();
    let mut vectors = vec![0.0; n * n];
    for (dst, &k) in order.iter().enumerate() {
        vectors[dst * n..(dst + 1) * n].copy_from_slice(&w[k * n..(k + 1) * n]);
    }
    (values, vectors)
}

/// Householder reduction to tridiagonal form (JAMA `tred2`), V column-major in `w`.
fn tred2(n: usize, w: &mut [f64], d: &mut [f64], e: &mut [f64]) {
    macro_rules! v {
        ($r:expr, $c:expr) => {
            w[($c) * n + ($r)]
        };
    }
    for j in 0..n {
        d[j] = v!(n - 1, j);
    }
    for i in (1..n).rev() {
        let mut scale = 0.0;
        let mut h = 0.0;
        for dk in d.iter().take(i) {
            scale += dk.abs();
        }
        if scale == 0.0 {
            e[i] = d[i - 1];
            for j in 0..i {
                d[j] = v!(i - 1, j);
                v!(i, j) = 0.0;
                v!(j, i) = 0.0;
            }
        } else {
            for dk in d.iter_mut().take(i) {
                *dk /= scale;
                h += *dk * *dk;
            }
            let mut f = d[i - 1];
            let mut g = h.sqrt();
            if f > 0.0 {
                g = -g;
            }
            e[i] = scale * g;
            h -= f * g;
            d[i - 1] = f - g;
            for ej in e.iter_mut().take(i) {
                *ej = 0.0;
            }
            for j in 0..i {
                f = d[j];
                v!(j, i) = f;
                g = e[j] + v!(j, j) * f;
                // Column j of V, rows j+1..i: contiguous in column-major storage.
                let col = &w[j * n + j + 1..j * n + i];
                for (off, &vkj) in col.iter().enumerate() {
                    let k = j + 1 + off;
                    g += vkj * d[k];
                    e[k] += vkj * f;
                }
                e[j] = g;
            }
            f = 0.0;
            for j in 0..i {
                e[j] /= h;
                f += e[j] * d[j];
            }
            let hh = f / (h + h);
            for j in 0..i {
                e[j] -= hh * d[j];
            }
            for j in 0..i {
                f = d[j];
                g = e[j];
                let col = &mut w[j * n + j..j * n + i];
                for (off, vkj) in col.iter_mut().enumerate() {
                    let k = j + off;
                    *vkj -= f * e[k] + g * d[k];
                }
                d[j] = v!(i - 1, j);
                v!(i, j) = 0.0;
            }
        }
        d[i] = h;
    }
    // Accumulate transformations.
    for i in 0..n - 1 {
        v!(n - 1, i) = v!(i, i);
        v!(i, i) = 1.0;
        let h = d[i + 1];
        if h != 0.0 {
            for k in 0..=i {
                d[k] = v!(k, i + 1) / h;
            }
            for j in 0..=i {
                let g = dot(
                    &w[(i + 1) * n..(i + 1) * n + i + 1],
                    &w[j * n..j * n + i + 1],
                );
                let (dk, col) = (&d[..=i], &mut w[j * n..j * n + i + 1]);
                axpy(-g, dk, col);
            }
        }
        for k in 0..=i {
            v!(k, i + 1) = 0.0;
        }
    }
    for j in 0..n {
        d[j] = v!(n - 1, j);
        v!(n - 1, j) = 0.0;
    }
    v!(n - 1, n - 1) = 1.0;
    e[0] = 0.0;
}

/// Symmetric tridiagonal QL with implicit shifts (JAMA `tql2`), V column-major in `w`.
fn tql2(n: usize, w: &mut [f64], d: &mut [f64], e: &mut [f64]) {
    for i in 1..n {
        e[i - 1] = e[i];
    }
    e[n - 1] = 0.0;
    let mut f = 0.0;
    let mut tst1: f64 = 0.0;
    let eps = f64::EPSILON;
    for l in 0..n {
        tst1 = tst1.max(d[l].abs() + e[l].abs());
        let mut m = l;
        while m < n {
            if e[m].abs() <= eps * tst1 {
                break;
            }
            m += 1;
        }
        if m == n {
            m = n - 1;
        }
        if m > l {
            let mut iter = 0;
            loop {
                iter += 1;
                let mut g = d[l];
                let mut p = (d[l + 1] - g) / (2.0 * e[l]);
                let mut r = p.hypot(1.0);
                if p < 0.0 {
                    r = -r;
                }
                d[l] = e[l] / (p + r);
                d[l + 1] = e[l] * (p + r);
                let dl1 = d[l + 1];
                let mut h = g - d[l];
                for di in d.iter_mut().skip(l + 2) {
                    *di -= h;
                }
                f += h;
                p = d[m];
                let mut c = 1.0;
                let mut c2 = c;
                let mut c3 = c;
                let el1 = e[l + 1];
                let mut s = 0.0;
                let mut s2 = 0.0;
                for i in (l..m).rev() {
                    c3 = c2;
                    c2 = c;
                    s2 = s;
                    g = c * e[i];
                    h = c * p;
                    r = p.hypot(e[i]);
                    e[i + 1] = s * r;
                    s = e[i] / r;
                    c = p / r;
                    p = c * d[i] - s * g;
                    d[i + 1] = h + s * (c * g + s * d[i]);
                    // Rotate columns i and i+1 of V (rows i and i+1 of w).
                    let (lo, hi) = w.split_at_mut((i + 1) * n);
                    let vi = &mut lo[i * n..];
                    let vi1 = &mut hi[..n];
                    for (a, b) in vi.iter_mut().zip(vi1.iter_mut()) {
                        let hb = *b;
                        *b = s * *a + c * hb;
                        *a = c * *a - s * hb;
                    }
                }
                p = -s * s2 * c3 * el1 * e[l] / dl1;
                e[l] = s * p;
                d[l] = c * p;
                if e[l].abs() <= eps * tst1 || iter > 60 {
                    break;
                }
            }
        }
        d[l] += f;
        e[l] = 0.0;
    }
}

/// An orthonormal basis of the span of m vectors of dimension `dim`, and their coordinates.
pub(crate) struct Basis {
    /// Rank kept.
    pub r: usize,
    /// `r x dim`, orthonormal rows spanning the vectors (up to the dropped directions).
    pub q: Vec<f64>,
    /// `m x r`, the coordinates `z_i = Q x_i` of the input vectors.
    pub z: Vec<f64>,
}

/// Relative eigenvalue threshold below which a direction of the Gram matrix is dropped.
const RANK_TOL: f64 = 1e-11;

/// Builds a [`Basis`] for the rows of `x` (`m x dim`, row-major).
///
/// Uses the eigendecomposition of the smaller Gram matrix: `X X^T` (m x m) when m <= dim,
/// giving `Q = Lambda^-1/2 V^T X`, else `X^T X` (dim x dim), giving `Q = W^T`. Directions with
/// eigenvalue below `1e-11` of the largest carry no usable signal and are dropped. The
/// coordinates are recomputed as `Z = X Q^T`, so training scores in the reduced space equal
/// those of the mapped-back weights exactly. When `m <= dim` one Gram-Schmidt pass
/// re-orthonormalises Q (the Gram route squares the condition number).
pub(crate) fn basis(x: &[f64], m: usize, dim: usize) -> Basis {
    debug_assert_eq!(x.len(), m * dim);
    if m == 0 || dim == 0 {
        return Basis {
            r: 0,
            q: Vec::new(),
            z: Vec::new(),
        };
    }
    let mut q;
    let r;
    if m <= dim {
        let mut k = vec![0.0; m * m];
        gemm_nt(x, m, x, m, dim, &mut k);
        let (vals, vecs) = sym_eigen(&k, m);
        let top = vals[0].max(0.0);
        r = vals
            .iter()
            .take_while(|&&v| v > RANK_TOL * top && v > 0.0)
            .count();
        let xt = transpose(x, m, dim);
        q = vec![0.0; r * dim];
        gemm_nt(&vecs[..r * m], r, &xt, dim, m, &mut q);
        for (row, &v) in q.chunks_exact_mut(dim).zip(&vals) {
            let s = 1.0 / v.sqrt();
            row.iter_mut().for_each(|t| *t *= s);
        }
        gram_schmidt(&mut q, r, dim);
    } else {
        let xt = transpose(x, m, dim);
        let mut c = vec![0.0; dim * dim];
        gemm_nt(&xt, dim, &xt, dim, m, &mut c);
        let (vals, vecs) = sym_eigen(&c, dim);
        let top = vals[0].max(0.0);
        r = vals
            .iter()
            .take_while(|&&v| v > RANK_TOL * top && v > 0.0)
            .count();
        q = vecs[..r * dim].to_vec();
    }
    let mut z = vec![0.0; m * r];
    gemm_nt(x, m, &q, r, dim, &mut z);
    Basis { r, q, z }
}

/// Modified Gram-Schmidt on the rows of `q` (`r x dim`), in place. Rows are already nearly
/// orthonormal, so one pass brings them to rounding level.
fn gram_schmidt(q: &mut [f64], r: usize, dim: usize) {
    for i in 0..r {
        let (done, rest) = q.split_at_mut(i * dim);
        let row = &mut rest[..dim];
        for j in 0..i {
            let qj = &done[j * dim..(j + 1) * dim];
            let c = dot(qj, row);
            axpy(-c, qj, row);
        }
        let nrm = dot(row, row).sqrt();
        if nrm > 0.0 {
            row.iter_mut().for_each(|t| *t /= nrm);
        }
    }
}

avx2_where_available! {
    /// In-place Cholesky factorisation `A = L L^T` of a symmetric positive definite `n x n`
    /// row-major matrix; the lower triangle of `a` becomes L. Returns false if a pivot is
    /// not positive (the matrix is not numerically SPD).
    pub(crate) fn cholesky(a: &mut [f64], n: usize) -> bool = cholesky_body;
}

#[inline(always)]
fn cholesky_body(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let rowj = &mut rest[..n];
        for k in 0..j {
            let rowk = &done[k * n..k * n + k + 1];
            let s = rowj[k] - dot(&rowj[..k], &rowk[..k]);
            rowj[k] = s / rowk[k];
        }
        let s = rowj[j] - dot(&rowj[..j], &rowj[..j]);
        if s.is_nan() || s <= 0.0 {
            return false;
        }
        rowj[j] = s.sqrt();
    }
    true
}

/// Block size of [`cholesky_blocked`].
const CHOL_BLOCK: usize = 64;

/// Columns per substitution step of [`cholesky_blocked`]'s panels.
const PANEL_SUB: usize = 16;

avx2_where_available! {
    /// [`cholesky`] by blocks of [`CHOL_BLOCK`] columns (right-looking): each block column
    /// is factored by the row method, its rows below the diagonal block by forward
    /// substitution, and the trailing lower triangle is updated by the packed product
    /// ([`gemm_nt_acc_op`], the panel packed once for all block rows) one block row at a
    /// time, so nearly all of the `n^3 / 6` multiply-adds run in the fast product. Same
    /// result as [`cholesky`] up to rounding; false on a non-positive pivot.
    pub(crate) fn cholesky_blocked(a: &mut [f64], n: usize) -> bool = cholesky_blocked_body;
}

#[inline(always)]
fn cholesky_blocked_body(a: &mut [f64], n: usize) -> bool {
    if n <= 2 * CHOL_BLOCK {
        return cholesky_body(a, n);
    }
    let (mut panel, mut upd, mut sub, mut subt) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut k0 = 0;
    while k0 < n {
        let nb = CHOL_BLOCK.min(n - k0);
        // The diagonal block (already updated by the earlier blocks).
        for j in k0..k0 + nb {
            for k in k0..j {
                let s = a[j * n + k] - dot(&a[j * n + k0..j * n + k], &a[k * n + k0..k * n + k]);
                a[j * n + k] = s / a[k * n + k];
            }
            let s = a[j * n + j] - dot(&a[j * n + k0..j * n + j], &a[j * n + k0..j * n + j]);
            if s.is_nan() || s <= 0.0 {
                return false;
            }
            a[j * n + j] = s.sqrt();
        }
        let start = k0 + nb;
        if start == n {
            break;
        }
        // The panel below it: L_ic = (A_ic - L_i,<c . L_c,<c) / L_cc, by sub-blocks of
        // PANEL_SUB columns: the earlier columns' part by one product, the rest by
        // substitution within the sub-block.
        let m = n - start;
        panel.clear();
        for i in start..n {
            panel.extend_from_slice(&a[i * n + k0..i * n + k0 + nb]);
        }
        let mut s0 = 0;
        while s0 < nb {
            let s1 = (s0 + PANEL_SUB).min(nb);
            let w = s1 - s0;
            sub.clear();
            for p in 0..m {
                sub.extend_from_slice(&panel[p * nb + s0..p * nb + s1]);
            }
            gemm_nt_acc(
                (m, w, s0),
                -1.0,
                (&panel, nb),
                (&a[(k0 + s0) * n + k0..], n),
                (&mut sub, w),
            );
            // The substitution within the sub-block, a column at a time over all m rows
            // (long axpys, where a row at a time took a dot product of at most 15 terms
            // per entry): col_c = (col_c - sum_{t < c} L_ct col_t) / L_cc.
            subt.clear();
            subt.resize(w * m, 0.0);
            for (p, row) in sub.chunks_exact(w).enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    subt[c * m + p] = v;
                }
            }
            for c in 0..w {
                let kc = k0 + s0 + c;
                let (done, rest) = subt.split_at_mut(c * m);
                let col = &mut rest[..m];
                for t in 0..c {
                    axpy(-a[kc * n + k0 + s0 + t], &done[t * m..(t + 1) * m], col);
                }
                let d = a[kc * n + kc];
                col.iter_mut().for_each(|v| *v /= d);
            }
            for (p, row) in panel.chunks_exact_mut(nb).enumerate() {
                for (c, v) in row[s0..s1].iter_mut().enumerate() {
                    *v = subt[c * m + p];
                }
            }
            s0 = s1;
        }
        for (p, i) in (start..n).enumerate() {
            a[i * n + k0..i * n + k0 + nb].copy_from_slice(&panel[p * nb..(p + 1) * nb]);
        }
        // Trailing lower triangle: A_ij -= L_i . L_j over the panel, by block rows: the
        // part left of the diagonal block straight into A, the diagonal block's lower
        // triangle through a buffer (the strict upper triangle of A is left as it was).
        // The panel is every block row's B: packed once (block rows start at multiples of
        // CHOL_BLOCK, so at the start of a micro-panel).
        let packed = PackedB::new(&panel, m, nb, nb);
        let mut b0 = 0;
        while b0 < m {
            let rows = CHOL_BLOCK.min(m - b0);
            let pb = Operand::Rows(&panel[b0 * nb..(b0 + rows) * nb], nb);
            gemm_nt_acc_op(
                (rows, b0, nb),
                -1.0,
                pb,
                Operand::Packed(&packed, 0),
                (&mut a[(start + b0) * n + start..], n),
            );
            upd.clear();
            upd.resize(rows * rows, 0.0);
            let diag = Operand::Packed(&packed, b0);
            gemm_nt_acc_op((rows, rows, nb), 1.0, pb, diag, (&mut upd, rows));
            for q in 0..rows {
                let i = start + b0 + q;
                let row = &mut a[i * n + start + b0..i * n + start + b0 + q + 1];
                for (v, u) in row.iter_mut().zip(&upd[q * rows..q * rows + q + 1]) {
                    *v -= u;
                }
            }
            b0 += rows;
        }
        k0 += nb;
    }
    true
}

/// Solves `L L^T x = b` in place for a factor from [`cholesky`].
pub(crate) fn cholesky_solve(lower: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let s = b[i] - dot(&lower[i * n..i * n + i], &b[..i]);
        b[i] = s / lower[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= lower[k * n + i] * b[k];
        }
        b[i] = s / lower[i * n + i];
    }
}

/// `X^T` for `X = L^-1`, L lower triangular (row-major, as [`cholesky_blocked`] leaves it;
/// the strict upper triangle is ignored); the result is upper triangular with a zero strict
/// lower triangle. By block rows `J` of [`CHOL_BLOCK`]: the diagonal block `X_JJ = L_JJ^-1`
/// by forward substitution, then `X_J,<J = -X_JJ (L_J,<J X_<J,<J)`, both by the packed
/// product, the first over the non-zero part of the triangular `X_<J,<J` only, by slices of
/// [`CHOL_BLOCK`] of its columns, each packed once when its block row is done (packed again
/// for every block row, as before `train_level` version 29, the copies grew as
/// `n^3 / CHOL_BLOCK`). About `n^3 / 6` multiply-adds. Row c of the result is column c of
/// `L^-1`. Written into `xt` (`n x n`), which must be zero.
#[inline(always)]
fn lower_inverse_t_into(low: &[f64], n: usize, xt: &mut [f64]) {
    let (mut xii, mut mt) = (Vec::new(), Vec::new());
    let mut slices: Vec<PackedA> = Vec::new();
    let mut i0 = 0;
    while i0 < n {
        let nb = CHOL_BLOCK.min(n - i0);
        xii.clear();
        xii.resize(nb * nb, 0.0);
        // Row i of X_JJ from the rows before it: X_ic = -(sum_{c <= k < i} L_ik X_kc) / L_ii,
        // as axpys of those rows' non-zero parts (each sum in k order, from zero).
        for i in 0..nb {
            let ii = i0 + i;
            let (done, rest) = xii.split_at_mut(i * nb);
            let row = &mut rest[..nb];
            for k in 0..i {
                axpy(
                    low[ii * n + i0 + k],
                    &done[k * nb..k * nb + k + 1],
                    &mut row[..=k],
                );
            }
            let d = low[ii * n + ii];
            for v in &mut row[..i] {
                *v = -*v / d;
            }
            row[i] = 1.0 / d;
        }
        if i0 > 0 {
            // mt[c][q] = (L_J,<J X_<J,<J)[q][c] = sum_{t >= c} X^T[c][t] L[i0 + q][t], by
            // the finished slices of columns t of X^T (slice s: its rows c before the
            // slice's end; X^T[c][t] = 0 for t < c), each packed once for all block rows.
            mt.clear();
            mt.resize(i0 * nb, 0.0);
            for (s, a) in slices.iter().enumerate() {
                let s0 = s * CHOL_BLOCK;
                gemm_nt_acc_op(
                    (s0 + CHOL_BLOCK, nb, CHOL_BLOCK),
                    1.0,
                    Operand::Packed(a, 0),
                    Operand::Rows(&low[i0 * n + s0..], n),
                    (&mut mt, nb),
                );
            }
            // X^T[c][i0 + q] = X[i0 + q][c] = -sum_p X_JJ[q][p] mt[c][p].
            gemm_nt_acc(
                (i0, nb, nb),
                -1.0,
                (&mt, nb),
                (&xii, nb),
                (&mut xt[i0..], n),
            );
        }
        for q in 0..nb {
            for c in 0..=q {
                xt[(i0 + c) * n + i0 + q] = xii[q * nb + c];
            }
        }
        // This block's columns of X^T are final: packed as the next block rows' slice
        // (every block but the last is CHOL_BLOCK wide).
        if i0 + nb < n {
            slices.push(PackedA::new(&xt[i0..], i0 + nb, nb, n));
        }
        i0 += nb;
    }
}

/// [`lower_inverse_t_into`] into a fresh buffer.
#[cfg(test)]
fn lower_inverse_t(low: &[f64], n: usize) -> Vec<f64> {
    let mut xt = vec![0.0; n * n];
    lower_inverse_t_into(low, n, &mut xt);
    xt
}

/// The inverse of a symmetric positive definite `n x n` row-major matrix, from its Cholesky
/// factor ([`cholesky_blocked`]): `A^-1 = L^-T L^-1 = T T^T` with `T = (L^-1)^T` from
/// [`lower_inverse_t_into`], the product `T T^T` by [`upper_gram_lower_acc`] (into the
/// factor's buffer), then mirrored. Returns
/// None when the factorisation
/// finds a non-positive pivot. About `n^3 / 6` multiply-adds for each of the three (for
/// `T T^T` a quarter more with its blocks' diagonal parts: 64.3 M at n = 675; the solvers'
/// work accounting, `Design::kkt_work`, still counts the `1.5 n^3` of the plain product, so
/// that products compare across versions).
pub(crate) fn spd_inverse(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut out = spd_inverse_lower(a.to_vec(), n)?;
    mirror_lower(&mut out, n);
    Some(out)
}

avx2_where_available! {
    /// [`spd_inverse`] without its last step, the copy of the lower triangle into the
    /// upper: the lower triangle is the inverse's, the strict upper one is not (for callers
    /// that read only the lower triangle, as [`symv_lower`] does). Reads only the lower
    /// triangle of `a`, which it factors in place (no copy). Its products run in the packed
    /// kernel whatever the build; the AVX2 build speeds up the rest: the factorisation's
    /// diagonal blocks (dot products), its panels' substitution and the triangular
    /// inverse's diagonal blocks (axpys), and the divisions
    /// (`avx2_factorisations_give_the_portable_bits`).
    pub(crate) fn spd_inverse_lower(a: Vec<f64>, n: usize) -> Option<Vec<f64>> =
        spd_inverse_lower_body;
}

#[inline(always)]
fn spd_inverse_lower_body(mut a: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    if !cholesky_blocked_body(&mut a, n) {
        return None;
    }
    // The triangular inverse in this thread's buffer, zeroed (the strict lower triangle
    // must be), where a fresh one took new pages for every inverse.
    let mut scratch = Scratch::take(Scratch::INVERSE);
    let t = scratch.get(n * n);
    t.fill(0.0);
    lower_inverse_t_into(&a, n, t);
    // The factor is spent: its buffer, just read and so in cache, takes the product.
    a.fill(0.0);
    upper_gram_lower_acc(t, n, &mut a);
    Some(a)
}

avx2_where_available! {
    /// The rows and columns `v` (increasing) of the symmetric row-major `n x n` matrix
    /// `g`, divided by `div`, as an `nj x nj` row-major matrix (`nj = v.len()`): its lower
    /// triangle `g[v_p][v_q] / div` for `q <= p`, zeros above. Copied by runs of
    /// consecutive indices in `v` (one contiguous slice of a row of `g` each), where an
    /// index at a time gathered every value. Written into `b`'s allocation (its values are
    /// dropped).
    pub(crate) fn lower_submatrix(
        g: &[f64],
        n: usize,
        v: &[usize],
        div: f64,
        b: Vec<f64>,
    ) -> Vec<f64> = lower_submatrix_body;
}

#[inline(always)]
fn lower_submatrix_body(g: &[f64], n: usize, v: &[usize], div: f64, mut b: Vec<f64>) -> Vec<f64> {
    let nj = v.len();
    // Runs of consecutive indices: (position in v, first index, length).
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    for (p, &i) in v.iter().enumerate() {
        match runs.last_mut() {
            Some((_, i0, len)) if *i0 + *len == i => *len += 1,
            _ => runs.push((p, i, 1)),
        }
    }
    b.clear();
    b.reserve(nj * nj);
    for (p, &i) in v.iter().enumerate() {
        let row = &g[i * n..(i + 1) * n];
        for &(p0, i0, len) in runs.iter().take_while(|r| r.0 <= p) {
            let take = len.min(p + 1 - p0);
            b.extend(row[i0..i0 + take].iter().map(|&x| x / div));
        }
        b.resize((p + 1) * nj, 0.0);
    }
    b
}

/// Copies the lower triangle of a square `n x n` row-major matrix into its upper one.
pub(crate) fn mirror_lower(a: &mut [f64], n: usize) {
    for i in 0..n {
        for k in 0..i {
            a[k * n + i] = a[i * n + k];
        }
    }
}

/// `T T^T` for an upper triangular `n x n` row-major `T` (its strict lower triangle must be
/// zero), exactly symmetric: [`upper_gram_lower`]'s lower triangle, mirrored. About
/// `1.25 n^3 / 6` multiply-adds at n = 675 (row `i` of T is zero before column `i`),
/// against `n^3` for the plain product.
#[cfg(test)]
fn upper_gram(t: &[f64], n: usize) -> Vec<f64> {
    let mut out = upper_gram_lower(t, n);
    mirror_lower(&mut out, n);
    out
}

/// Rows per product of [`upper_gram_lower_acc`] (a multiple of the kernel's register tile
/// height, `gemm::MR_ROWS`, so that a block starts at a micro-panel of the packed slice).
const GRAM_ROWS: usize = 48;
const _: () = assert!(GRAM_ROWS.is_multiple_of(super::gemm::MR_ROWS));

/// [`upper_gram_lower_acc`] into zeros.
#[cfg(test)]
fn upper_gram_lower(t: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    upper_gram_lower_acc(t, n, &mut out);
    out
}

/// `upper_gram`'s lower triangle added into `out` (`n x n`; its strict upper triangle
/// gets values that are not the product's). By
/// slices `S` of [`CHOL_BLOCK`] columns: each adds `T_iS . T_jS` for the rows with
/// non-zeros there (those before the slice's end), packed once per slice as both operands,
/// by blocks of [`GRAM_ROWS`] rows against the columns up to the block's end. (Before
/// `train_level` version 29 it went by block rows, each packing all the rows above it
/// again: copies growing as `n^3 / CHOL_BLOCK`, where these grow as `n^2`.)
fn upper_gram_lower_acc(t: &[f64], n: usize, out: &mut [f64]) {
    let mut pc = 0;
    while pc < n {
        let kc = CHOL_BLOCK.min(n - pc);
        let rows = pc + kc;
        let a = PackedA::new(&t[pc..], rows, kc, n);
        let b = PackedB::new(&t[pc..], rows, kc, n);
        let mut i0 = 0;
        while i0 < rows {
            let i1 = (i0 + GRAM_ROWS).min(rows);
            gemm_nt_acc_op(
                (i1 - i0, i1, kc),
                1.0,
                Operand::Packed(&a, i0),
                Operand::Packed(&b, 0),
                (&mut out[i0 * n..], n),
            );
            i0 = i1;
        }
        pc += kc;
    }
}

/// `y = A x` for a row-major `m x n` matrix.
pub(crate) fn matvec(a: &[f64], m: usize, n: usize, x: &[f64], y: &mut [f64]) {
    for (yi, row) in y.iter_mut().zip(a.chunks_exact(n.max(1))).take(m) {
        *yi = if n == 0 { 0.0 } else { dot(row, x) };
    }
}

avx2_where_available! {
    /// `y = A x` for a symmetric row-major `n x n` matrix, reading only its lower triangle:
    /// row i's part left of the diagonal serves both `y_i` (a dot product) and `y_j`, j < i
    /// (an axpy), in one pass. Half the memory traffic of [`matvec`], which is what bounds
    /// the interior-point method's solves with its per-element inverses. The AVX2 build
    /// runs at about twice the rate where the matrix is in cache (the solves' passes over
    /// C's 100 inverses are then bound by memory instead of by the SSE2 arithmetic).
    pub(crate) fn symv_lower(a: &[f64], n: usize, x: &[f64], y: &mut [f64]) = symv_lower_body;
}

#[inline(always)]
fn symv_lower_body(a: &[f64], n: usize, x: &[f64], y: &mut [f64]) {
    y[..n].fill(0.0);
    for i in 0..n {
        let row = &a[i * n..i * n + i];
        let xi = x[i];
        let (left, rest) = y.split_at_mut(i);
        let mut acc = [0.0f64; 4];
        let mut rc = row.chunks_exact(4);
        let mut xc = x[..i].chunks_exact(4);
        let mut yc = left.chunks_exact_mut(4);
        for ((r, xs), ys) in (&mut rc).zip(&mut xc).zip(&mut yc) {
            for q in 0..4 {
                acc[q] += r[q] * xs[q];
                ys[q] += r[q] * xi;
            }
        }
        let mut v = (acc[0] + acc[2]) + (acc[1] + acc[3]);
        for ((r, xs), ys) in rc
            .remainder()
            .iter()
            .zip(xc.remainder())
            .zip(yc.into_remainder())
        {
            v += r * xs;
            *ys += r * xi;
        }
        rest[0] += v + a[i * n + i] * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_product_from_the_lower_triangle_matches_the_full_one() {
        let mut s = 13u64;
        for n in [1, 2, 3, 5, 8, 61, 200] {
            let g: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = g[i * n + j] + g[j * n + i];
                }
            }
            // Garbage above the diagonal must not be read.
            let mut lower = a.clone();
            for i in 0..n {
                for j in i + 1..n {
                    lower[i * n + j] = f64::NAN;
                }
            }
            let x: Vec<f64> = (0..n).map(|_| lcg(&mut s)).collect();
            let (mut want, mut got) = (vec![0.0; n], vec![7.0; n]);
            matvec(&a, n, n, &x, &mut want);
            symv_lower(&lower, n, &x, &mut got);
            for (w, g) in want.iter().zip(&got) {
                assert!(
                    (w - g).abs() <= 1e-12 * (1.0 + w.abs()),
                    "n = {n}: {g} vs {w}"
                );
            }
            // The AVX2 build of the loop (where the CPU has it) and the portable one give
            // the same bits.
            let mut portable = vec![7.0; n];
            symv_lower_body(&lower, n, &x, &mut portable);
            assert_eq!(got, portable, "n = {n}");
        }
    }

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn blocked_cholesky_matches_the_row_method() {
        let mut s = 5;
        for &n in &[1usize, 130, 200, 301] {
            let g: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            let mut a = vec![0.0; n * n];
            gemm_nt(&g, n, &g, n, n, &mut a);
            for i in 0..n {
                a[i * n + i] += 0.5;
            }
            let (mut x, mut y) = (a.clone(), a.clone());
            assert!(cholesky(&mut x, n) && cholesky_blocked(&mut y, n));
            for i in 0..n {
                for j in 0..=i {
                    let (u, v) = (x[i * n + j], y[i * n + j]);
                    assert!(
                        (u - v).abs() <= 1e-9 * u.abs().max(1.0),
                        "n {n}: {i},{j}: {u} vs {v}"
                    );
                }
            }
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_blocked(&mut bad, 2));
    }

    #[test]
    fn upper_gram_matches_the_plain_product() {
        let mut s = 11;
        for &n in &[1usize, 2, 63, 64, 65, 200, 301] {
            let mut t: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            for i in 0..n {
                for k in 0..i {
                    t[i * n + k] = 0.0;
                }
            }
            let mut plain = vec![0.0; n * n];
            gemm_nt(&t, n, &t, n, n, &mut plain);
            let fast = upper_gram(&t, n);
            for i in 0..n {
                for k in 0..n {
                    let (x, y) = (fast[i * n + k], plain[i * n + k]);
                    assert!(
                        (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                        "n {n} ({i},{k}): {x} {y}"
                    );
                    assert_eq!(x, fast[k * n + i]);
                }
            }
        }
    }

    #[test]
    fn spd_inverse_is_an_inverse() {
        let mut s = 11;
        for &n in &[0usize, 1, 2, 7, 40, 128, 129, 150, 301] {
            let g: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            let mut a = vec![0.0; n * n];
            gemm_nt(&g, n, &g, n, n, &mut a);
            for i in 0..n {
                a[i * n + i] += 0.1;
            }
            let inv = spd_inverse(&a, n).unwrap();
            let mut prod = vec![0.0; n * n];
            let inv_t = transpose(&inv, n, n);
            gemm_nt(&a, n, &inv_t, n, n, &mut prod);
            for i in 0..n {
                for j in 0..n {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((prod[i * n + j] - want).abs() < 1e-8, "n {n}: {i},{j}");
                }
            }
        }
        assert!(spd_inverse(&[-1.0], 1).is_none());
    }

    #[test]
    fn avx2_factorisations_give_the_portable_bits() {
        if !has_avx2_fma() {
            eprintln!("SKIPPED avx2_factorisations_give_the_portable_bits: this CPU has no AVX2");
            return;
        }
        let mut s = 5;
        // The row method (n <= 128) and the blocked one, with a ragged last block.
        for &n in &[1usize, 7, 100, 129, 301] {
            let g: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            let mut a = vec![0.0; n * n];
            gemm_nt(&g, n, &g, n, n, &mut a);
            for i in 0..n {
                a[i * n + i] += 1e-3;
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
            // The AVX2 builds (this CPU has it) against the portable bodies.
            let wide = spd_inverse_lower(a.clone(), n).unwrap();
            let portable = spd_inverse_lower_body(a.clone(), n).unwrap();
            assert_eq!(bits(&wide), bits(&portable), "inverse, n = {n}");
            let (mut x, mut y) = (a.clone(), a.clone());
            assert!(cholesky_blocked(&mut x, n) && cholesky_blocked_body(&mut y, n));
            assert_eq!(bits(&x), bits(&y), "factor, n = {n}");
            // Every other index, runs of three, and a lone last one.
            let v: Vec<usize> = (0..n).filter(|i| i % 2 == 0 || i % 7 < 3).collect();
            let wide = lower_submatrix(&a, n, &v, 0.3, Vec::new());
            let portable = lower_submatrix_body(&a, n, &v, 0.3, vec![f64::NAN; 3 * n * n]);
            assert_eq!(bits(&wide), bits(&portable));
            // Against the gather, one index at a time.
            let nj = v.len();
            for (p, &i) in v.iter().enumerate() {
                for (q, &k) in v.iter().enumerate() {
                    let want = if q <= p { a[i * n + k] / 0.3 } else { 0.0 };
                    assert_eq!(wide[p * nj + q].to_bits(), want.to_bits(), "{p},{q}");
                }
            }
        }
    }

    #[test]
    fn gemm_matches_naive() {
        let mut s = 7;
        for &(m, n, k) in &[(1, 1, 1), (5, 3, 7), (17, 9, 33), (40, 41, 3), (3, 0, 2)] {
            let a: Vec<f64> = (0..m * k).map(|_| lcg(&mut s)).collect();
            let b: Vec<f64> = (0..n * k).map(|_| lcg(&mut s)).collect();
            let mut out = vec![0.0; m * n];
            gemm_nt(&a, m, &b, n, k, &mut out);
            for i in 0..m {
                for j in 0..n {
                    let e: f64 = (0..k).map(|t| a[i * k + t] * b[j * k + t]).sum();
                    assert!((out[i * n + j] - e).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn eigen_reconstructs() {
        let mut s = 3;
        for &n in &[1usize, 2, 5, 30] {
            let b: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = b[i * n + j] + b[j * n + i];
                }
            }
            let (vals, vecs) = sym_eigen(&a, n);
            for k in 1..n {
                assert!(vals[k - 1] >= vals[k]);
            }
            for i in 0..n {
                for j in 0..n {
                    let rec: f64 = (0..n)
                        .map(|k| vals[k] * vecs[k * n + i] * vecs[k * n + j])
                        .sum();
                    assert!((rec - a[i * n + j]).abs() < 1e-10, "n={n}");
                    let g = dot(&vecs[i * n..(i + 1) * n], &vecs[j * n..(j + 1) * n]);
                    assert!((g - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn cholesky_solves() {
        let mut s = 5;
        let n = 9;
        let b: Vec<f64> = (0..n * n).map(|_| lcg(&mut s)).collect();
        let mut a = vec![0.0; n * n];
        gemm_nt(&b, n, &b, n, n, &mut a);
        for i in 0..n {
            a[i * n + i] += 0.1;
        }
        let x: Vec<f64> = (0..n).map(|_| lcg(&mut s)).collect();
        let mut rhs: Vec<f64> = (0..n).map(|i| dot(&a[i * n..(i + 1) * n], &x)).collect();
        let mut f = a.clone();
        assert!(cholesky(&mut f, n));
        cholesky_solve(&f, n, &mut rhs);
        for i in 0..n {
            assert!((rhs[i] - x[i]).abs() < 1e-9);
        }
        let mut neg = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut neg, 2));
    }

    #[test]
    fn basis_spans_and_is_orthonormal() {
        let mut s = 11;
        // Rank-3 vectors in dimension 8 (both branches: m < dim and m > dim).
        for &(m, dim) in &[(5usize, 8usize), (20, 8)] {
            let c: Vec<f64> = (0..m * 3).map(|_| lcg(&mut s)).collect();
            let g: Vec<f64> = (0..3 * dim).map(|_| lcg(&mut s)).collect();
            let mut x = vec![0.0; m * dim];
            for i in 0..m {
                for t in 0..dim {
                    x[i * dim + t] = (0..3).map(|a| c[i * 3 + a] * g[a * dim + t]).sum();
                }
            }
            let b = basis(&x, m, dim);
            assert_eq!(b.r, 3);
            for a in 0..b.r {
                for bb in 0..b.r {
                    let v = dot(&b.q[a * dim..(a + 1) * dim], &b.q[bb * dim..(bb + 1) * dim]);
                    assert!((v - if a == bb { 1.0 } else { 0.0 }).abs() < 1e-12);
                }
            }
            // x_i = Q^T z_i.
            for i in 0..m {
                for t in 0..dim {
                    let rec: f64 = (0..b.r).map(|a| b.z[i * b.r + a] * b.q[a * dim + t]).sum();
                    assert!((rec - x[i * dim + t]).abs() < 1e-12);
                }
            }
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    #[test]
    #[ignore]
    fn time_spd_inverse() {
        let n = 500;
        let mut s = 3u64;
        let g: Vec<f64> = (0..n * n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
            })
            .collect();
        let mut a = vec![0.0; n * n];
        gemm_nt(&g, n, &g, n, n, &mut a);
        for i in 0..n {
            a[i * n + i] += 1.0;
        }
        // The least of 30 runs: this machine's neighbours make single runs vary by 2x.
        fn least(mut f: impl FnMut()) -> std::time::Duration {
            (0..30)
                .map(|_| {
                    let t = std::time::Instant::now();
                    f();
                    t.elapsed()
                })
                .min()
                .unwrap()
        }
        let mut x = a.clone();
        let row = least(|| {
            x.copy_from_slice(&a);
            cholesky(&mut x, n);
        });
        println!("row cholesky {row:?}");
        let blocked = least(|| {
            x.copy_from_slice(&a);
            cholesky_blocked(&mut x, n);
        });
        println!("blocked cholesky {blocked:?}");
        println!("spd_inverse {:?}", least(|| drop(spd_inverse(&a, n))));
        for threads in [1usize, 2] {
            let t = std::time::Instant::now();
            std::thread::scope(|sc| {
                for _ in 0..threads {
                    sc.spawn(|| {
                        for _ in 0..50 {
                            drop(spd_inverse_lower(a.clone(), n));
                        }
                    });
                }
            });
            println!(
                "{threads} threads x 50 inverses: {:?} per inverse per thread",
                t.elapsed() / 50
            );
        }
        let portable = least(|| drop(spd_inverse_lower_body(a.clone(), n)));
        println!("spd_inverse_lower, portable build {portable:?}");
        println!(
            "spd_inverse_lower {:?}",
            least(|| drop(spd_inverse_lower(a.clone(), n)))
        );
        let portable = least(|| {
            x.copy_from_slice(&a);
            cholesky_blocked_body(&mut x, n);
        });
        println!("blocked cholesky, portable build {portable:?}");
        let tt = lower_inverse_t(&x, n);
        println!(
            "lower_inverse_t {:?}",
            least(|| drop(lower_inverse_t(&x, n)))
        );
        println!("upper_gram {:?}", least(|| drop(upper_gram(&tt, n))));
        let mut out = vec![0.0; n * n];
        println!(
            "gemm_nt n^3 {:?}",
            least(|| gemm_nt(&a, n, &a, n, n, &mut out))
        );
        let serial = least(|| {
            out.fill(0.0);
            gemm_nt_acc((n, n, n), 1.0, (&a, n), (&a, n), (&mut out, n));
        });
        println!("gemm_nt_acc n^3 (serial) {serial:?}");
    }
}
