//! `C += alpha A B^T` on strided row-major operands, packed and cache-blocked in the loop
//! order of Goto and van de Geijn ("Anatomy of high-performance matrix multiplication",
//! 2008; BLIS): a `KC`-deep slice of B is packed once into `NR`-wide micro-panels, an
//! `MC x KC` block of A into `MR`-tall micro-panels (both k-major, zero-padded), and an
//! `MR x NR` register tile accumulates outer products, one FMA chain per output element
//! over each slice. The packed A block sits in L2, a B micro-panel in L1, so the kernel runs
//! from cache where the dot-product kernel it replaced streamed B from L3 for every four
//! rows of A.
//!
//! Deterministic: the sum over t runs in the same order for every output element, in
//! [`gemm_nt_acc`] (serial; the factorisations of `linalg` run in parallel over independent
//! matrices) and in [`gemm_nt_acc_par`] (parallel over blocks of rows, for `linalg::gemm_nt`)
//! alike. The AVX2 + FMA kernel is chosen at run time, as in `linalg`.

use rayon::prelude::*;

use super::linalg::has_avx2_fma;

/// Rows of the register tile.
const MR: usize = 6;
/// Columns of the register tile (two 256-bit vectors).
const NR: usize = 8;
/// Depth of one packed slice.
const KC: usize = 256;
/// Rows of A packed at once (a multiple of MR): 96 x 256 doubles = 192 KiB.
const MC: usize = 96;

/// Rows of C per parallel task of [`gemm_nt_acc_par`] (a multiple of MR, small so that a
/// product with few rows, such as the adjoint's l = 100, still splits over the threads).
const PAR_ROWS: usize = 24;

/// `C[i * ldc + j] += alpha * sum_t A[i * lda + t] * B[j * ldb + t]` for `i < m`, `j < n`,
/// `t < k`. The slices start at the first element of each operand; `lda`, `ldb` and `ldc`
/// are their row strides.
pub(crate) fn gemm_nt_acc(
    (m, n, k): (usize, usize, usize),
    alpha: f64,
    (a, lda): (&[f64], usize),
    (b, ldb): (&[f64], usize),
    (c, ldc): (&mut [f64], usize),
) {
    gemm_nt_run((m, n, k), alpha, (a, lda), (b, ldb), (c, ldc), false);
}

/// [`gemm_nt_acc`] for a contiguous `m x n` C (`ldc = n`), its blocks of [`PAR_ROWS`] rows in
/// parallel, sharing one packed B per slice. Every output element sums over t in the
/// same order as in [`gemm_nt_acc`], so the result is the same whatever the thread count.
pub(crate) fn gemm_nt_acc_par(
    (m, n, k): (usize, usize, usize),
    alpha: f64,
    (a, lda): (&[f64], usize),
    (b, ldb): (&[f64], usize),
    c: &mut [f64],
) {
    gemm_nt_run((m, n, k), alpha, (a, lda), (b, ldb), (c, n), true);
}

fn gemm_nt_run(
    (m, n, k): (usize, usize, usize),
    alpha: f64,
    (a, lda): (&[f64], usize),
    (b, ldb): (&[f64], usize),
    (c, ldc): (&mut [f64], usize),
    parallel: bool,
) {
    if m == 0 || n == 0 || k == 0 || alpha == 0.0 {
        return;
    }
    assert!(a.len() >= (m - 1) * lda + k && b.len() >= (n - 1) * ldb + k);
    assert!(c.len() >= (m - 1) * ldc + n && lda >= k && ldb >= k && ldc >= n);
    let npan = n.div_ceil(NR);
    let mut bp = vec![0.0; npan * NR * KC.min(k)];
    let fma = has_avx2_fma();
    let mut pc = 0;
    while pc < k {
        let kc = KC.min(k - pc);
        pack::<NR>(&mut bp, (b, ldb), n, (pc, kc), 1.0);
        let bp = &bp[..];
        // One block of rows of C (from row ic of A) against the packed B.
        let block = |ic: usize, rows: usize, cb: &mut [f64], ap: &mut Vec<f64>| {
            let mc = rows.min(m - ic);
            ap.resize(mc.div_ceil(MR) * MR * kc, 0.0);
            pack::<MR>(ap, (&a[ic * lda..], lda), mc, (pc, kc), alpha);
            for q in 0..npan {
                let j0 = q * NR;
                let nr = NR.min(n - j0);
                let bq = &bp[q * NR * kc..(q + 1) * NR * kc];
                for p in 0..mc.div_ceil(MR) {
                    let i0 = p * MR;
                    let mr = MR.min(mc - i0);
                    let tile = micro_tile(fma, kc, &ap[p * MR * kc..(p + 1) * MR * kc], bq);
                    for (r, t) in tile.chunks_exact(NR).take(mr).enumerate() {
                        let off = (i0 + r) * ldc + j0;
                        if nr == NR {
                            // A whole row of the tile: fixed length, so it vectorises.
                            for (v, t) in cb[off..off + NR].iter_mut().zip(t) {
                                *v += t;
                            }
                        } else {
                            for (v, t) in cb[off..off + nr].iter_mut().zip(t) {
                                *v += t;
                            }
                        }
                    }
                }
            }
        };
        if parallel {
            c[..m * ldc]
                .par_chunks_mut(PAR_ROWS * ldc)
                .enumerate()
                .for_each_init(Vec::new, |ap, (blk, cb)| {
                    block(blk * PAR_ROWS, PAR_ROWS, cb, ap)
                });
        } else {
            let mut ap = Vec::new();
            let mut ic = 0;
            while ic < m {
                block(ic, MC, &mut c[ic * ldc..], &mut ap);
                ic += MC;
            }
        }
        pc += kc;
    }
}

/// Packs `rows` rows of a strided operand, columns `pc..pc + kc`, scaled by `alpha`, into
/// micro-panels of `W` rows, each stored k-major (`W` values per t, written in order) and
/// zero-padded.
fn pack<const W: usize>(
    dst: &mut [f64],
    (src, ld): (&[f64], usize),
    rows: usize,
    (pc, kc): (usize, usize),
    alpha: f64,
) {
    for (p, panel) in dst
        .chunks_exact_mut(W * kc)
        .take(rows.div_ceil(W))
        .enumerate()
    {
        let live = W.min(rows - p * W);
        if live < W {
            panel.fill(0.0);
        }
        let mut srcs: [&[f64]; W] = [&[]; W];
        for (r, s) in srcs.iter_mut().enumerate().take(live) {
            let i = p * W + r;
            *s = &src[i * ld + pc..i * ld + pc + kc];
        }
        if live == W {
            for (t, out) in panel.chunks_exact_mut(W).enumerate() {
                for (o, s) in out.iter_mut().zip(&srcs) {
                    *o = alpha * s[t];
                }
            }
        } else {
            for (t, out) in panel.chunks_exact_mut(W).enumerate() {
                for (o, s) in out.iter_mut().zip(&srcs[..live]) {
                    *o = alpha * s[t];
                }
            }
        }
    }
}

/// The `MR x NR` tile `sum_t a_t b_t^T` of one A and one B micro-panel, row-major.
#[inline]
fn micro_tile(fma: bool, kc: usize, ap: &[f64], bp: &[f64]) -> [f64; MR * NR] {
    // The AVX2 tile reads kc * MR and kc * NR values through raw pointers.
    assert!(ap.len() >= kc * MR && bp.len() >= kc * NR);
    #[cfg(target_arch = "x86_64")]
    if fma {
        // SAFETY: the CPU has AVX2 and FMA (the caller passes `has_avx2_fma()`), and the
        // panels hold kc * MR and kc * NR values (asserted above).
        return unsafe { micro_tile_avx2(kc, ap, bp) };
    }
    let _ = fma;
    let mut acc = [0.0; MR * NR];
    for t in 0..kc {
        let (at, bt) = (&ap[t * MR..(t + 1) * MR], &bp[t * NR..(t + 1) * NR]);
        for r in 0..MR {
            for c in 0..NR {
                acc[r * NR + c] += at[r] * bt[c];
            }
        }
    }
    acc
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn micro_tile_avx2(kc: usize, ap: &[f64], bp: &[f64]) -> [f64; MR * NR] {
    use std::arch::x86_64::*;
    let (a, b) = (ap.as_ptr(), bp.as_ptr());
    let mut acc = [[_mm256_setzero_pd(); 2]; MR];
    for t in 0..kc {
        // SAFETY: t < kc, so t * NR + 8 <= kc * NR and t * MR + r < kc * MR.
        let b0 = _mm256_loadu_pd(b.add(t * NR));
        let b1 = _mm256_loadu_pd(b.add(t * NR + 4));
        for (r, row) in acc.iter_mut().enumerate() {
            let x = _mm256_broadcast_sd(&*a.add(t * MR + r));
            row[0] = _mm256_fmadd_pd(x, b0, row[0]);
            row[1] = _mm256_fmadd_pd(x, b1, row[1]);
        }
    }
    let mut out = [0.0; MR * NR];
    for (r, row) in acc.iter().enumerate() {
        _mm256_storeu_pd(out.as_mut_ptr().add(r * NR), row[0]);
        _mm256_storeu_pd(out.as_mut_ptr().add(r * NR + 4), row[1]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::metrics::SplitMix64;

    /// A uniform value in [-0.5, 0.5).
    fn uniform(g: &mut SplitMix64) -> f64 {
        g.next_f64() - 0.5
    }

    #[test]
    fn portable_and_avx2_tiles_agree() {
        // The portable tile is what a CPU without AVX2 + FMA runs; compare it with the
        // plain sum (and with the AVX2 tile where the CPU has one).
        let mut s = SplitMix64::new(11);
        let kc = 37;
        let ap: Vec<f64> = (0..kc * MR).map(|_| uniform(&mut s)).collect();
        let bp: Vec<f64> = (0..kc * NR).map(|_| uniform(&mut s)).collect();
        let portable = micro_tile(false, kc, &ap, &bp);
        for r in 0..MR {
            for c in 0..NR {
                let want: f64 = (0..kc).map(|t| ap[t * MR + r] * bp[t * NR + c]).sum();
                assert!((portable[r * NR + c] - want).abs() <= 1e-14 * kc as f64);
            }
        }
        if has_avx2_fma() {
            let fast = micro_tile(true, kc, &ap, &bp);
            for (x, y) in fast.iter().zip(&portable) {
                assert!((x - y).abs() <= 1e-14 * kc as f64, "{x} vs {y}");
            }
        }
    }

    #[test]
    fn parallel_product_is_the_serial_one_bit_for_bit() {
        let mut s = SplitMix64::new(5);
        let (m, n, k) = (131, 45, 600);
        let a: Vec<f64> = (0..m * k).map(|_| uniform(&mut s)).collect();
        let b: Vec<f64> = (0..n * k).map(|_| uniform(&mut s)).collect();
        let (mut serial, mut parallel) = (vec![0.0; m * n], vec![0.0; m * n]);
        gemm_nt_acc((m, n, k), 1.0, (&a, k), (&b, k), (&mut serial, n));
        gemm_nt_acc_par((m, n, k), 1.0, (&a, k), (&b, k), &mut parallel);
        assert_eq!(serial, parallel);
    }

    #[test]
    fn packed_product_matches_the_plain_sum_on_strided_views() {
        let mut s = SplitMix64::new(7);
        // Sizes around the tile, panel and slice edges; strides larger than the widths.
        for &(m, n, k) in &[
            (1, 1, 1),
            (5, 7, 3),
            (6, 8, 256),
            (7, 9, 257),
            (97, 17, 300),
            (200, 130, 513),
        ] {
            let (lda, ldb, ldc) = (k + 3, k + 1, n + 5);
            let a: Vec<f64> = (0..m * lda).map(|_| uniform(&mut s)).collect();
            let b: Vec<f64> = (0..n * ldb).map(|_| uniform(&mut s)).collect();
            let c0: Vec<f64> = (0..m * ldc).map(|_| uniform(&mut s)).collect();
            let mut c = c0.clone();
            gemm_nt_acc((m, n, k), -0.75, (&a, lda), (&b, ldb), (&mut c, ldc));
            for i in 0..m {
                for j in 0..ldc {
                    let want = if j < n {
                        let sum: f64 = (0..k).map(|t| a[i * lda + t] * b[j * ldb + t]).sum();
                        c0[i * ldc + j] - 0.75 * sum
                    } else {
                        c0[i * ldc + j]
                    };
                    let got = c[i * ldc + j];
                    assert!(
                        (got - want).abs() <= 1e-13 * (1.0 + want.abs()) * k as f64,
                        "{m}x{n}x{k} at ({i}, {j}): {got} vs {want}"
                    );
                }
            }
        }
    }
}
