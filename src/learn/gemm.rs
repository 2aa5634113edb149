//! `C += alpha A B^T` on strided row-major operands (or operands packed once for many
//! products, [`Packed`]), packed and cache-blocked in the loop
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
//! matrices) and in [`gemm_nt_op`] (parallel over blocks of rows for large products, for
//! `linalg::gemm_nt` and the designs' products) alike, and whether an operand comes packed
//! already ([`Packed`]) or not. The register kernel is chosen at run time ([`Kernel`]):
//! AVX-512F where the CPU has it (four A micro-panels per pass over a B micro-panel, about
//! twice the AVX2 kernel's rate on this machine's Zen 5: 34-35 against 14-21 GMA/s for a
//! serial 512^3 product), else AVX2 + FMA; both give the same bits.

use std::cell::Cell;

use rayon::prelude::*;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

use super::linalg::has_avx2_fma;

/// The register kernel a product runs, chosen at run time from the CPU's features. Every
/// kernel sums each output element in one chain over t (an FMA chain where the CPU has
/// FMA), so AVX2 and AVX-512 give the same bits; only the portable tile, without FMA,
/// rounds differently.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kernel {
    /// No AVX2 + FMA: the tile through a buffer.
    Portable,
    /// AVX2 + FMA: one `MR x NR` tile at a time, two 256-bit vectors per row.
    Avx2,
    /// AVX-512F: up to [`WIDE`] A micro-panels against one B micro-panel at a time, one
    /// 512-bit vector per row (`WIDE * MR` accumulators, of the 32 registers).
    Avx512,
}

/// A micro-panels per AVX-512 register tile (24 rows of C).
#[cfg(target_arch = "x86_64")]
const WIDE: usize = 4;
// The wide kernel holds one B micro-panel row in one 512-bit vector.
const _: () = assert!(NR == 8);

impl Kernel {
    /// Whether this CPU can run the kernel.
    fn available(self) -> bool {
        match self {
            Kernel::Portable => true,
            Kernel::Avx2 => has_avx2_fma(),
            Kernel::Avx512 => has_avx2_fma() && has_avx512f(),
        }
    }

    /// The fastest kernel this CPU can run.
    fn detect() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.available())
            .unwrap_or(Kernel::Portable)
    }
}

/// Whether the CPU has AVX-512F (the wide kernel).
fn has_avx512f() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Rows of the register tile.
const MR: usize = 6;
/// [`MR`], for callers that start pre-packed A operands at a row offset (which must be a
/// multiple of it).
pub(crate) const MR_ROWS: usize = MR;
/// Columns of the register tile (two 256-bit vectors).
const NR: usize = 8;
/// Depth of one packed slice.
const KC: usize = 256;
/// Rows of A packed at once (a multiple of MR): 96 x 256 doubles = 192 KiB.
const MC: usize = 96;

/// Rows of C per parallel task of [`gemm_nt_op`] (a multiple of MR, small so that a
/// product with few rows, such as the adjoint's l = 100, still splits over the threads).
const PAR_ROWS: usize = 24;

// Blocks of rows start at multiples of MR: a pre-packed A is read from panel `ic / MR`.
const _: () = assert!(MC.is_multiple_of(MR) && PAR_ROWS.is_multiple_of(MR));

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
    let (a, b) = (Operand::Rows(a, lda), Operand::Rows(b, ldb));
    gemm_nt_run((m, n, k), alpha, a, b, (c, ldc), false);
}

/// [`gemm_nt_acc`] for operands that may come packed already (serial).
pub(crate) fn gemm_nt_acc_op(
    (m, n, k): (usize, usize, usize),
    alpha: f64,
    a: Operand<'_, MR>,
    b: Operand<'_, NR>,
    (c, ldc): (&mut [f64], usize),
) {
    gemm_nt_run((m, n, k), alpha, a, b, (c, ldc), false);
}

/// Values of B per slice above which the parallel product packs B in parallel too.
const PAR_PACK: usize = 16 * 1024;

thread_local! {
    /// Buffers reused by the work run on this thread: one for the products' A panels, one
    /// for their B panels, and one for `linalg::spd_inverse_lower`'s triangular inverse.
    static SCRATCH: [Cell<Vec<f64>>; 3] =
        const { [Cell::new(Vec::new()), Cell::new(Vec::new()), Cell::new(Vec::new())] };
}

/// A buffer from this thread's [`SCRATCH`], given back when dropped: no product
/// allocates and zeroes its panels again. Its values are unspecified; every packing here
/// writes all the values a product then reads (padding included). It is taken out of the
/// thread's slot while in use, so a product that this thread runs while it waits inside
/// another's parallel loop finds the slot empty and gets a buffer of its own.
pub(crate) struct Scratch {
    slot: usize,
    buf: Vec<f64>,
}

impl Scratch {
    /// The slot of A panels.
    const A: usize = 0;
    /// The slot of B panels.
    const B: usize = 1;
    /// The slot of `linalg::spd_inverse_lower`'s triangular inverse (which runs products
    /// while it holds it).
    pub(crate) const INVERSE: usize = 2;

    pub(crate) fn take(slot: usize) -> Scratch {
        Scratch {
            slot,
            buf: SCRATCH.with(|s| s[slot].take()),
        }
    }

    /// The first `len` values, grown when needed.
    pub(crate) fn get(&mut self, len: usize) -> &mut [f64] {
        if self.buf.len() < len {
            self.buf.resize(len, 0.0);
        }
        &mut self.buf[..len]
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let buf = std::mem::take(&mut self.buf);
        SCRATCH.with(|s| {
            // Keep the larger of this buffer and one a nested product gave back meanwhile.
            let other = s[self.slot].take();
            s[self.slot].set(if other.len() > buf.len() { other } else { buf });
        });
    }
}

fn gemm_nt_run(
    mnk: (usize, usize, usize),
    alpha: f64,
    a: Operand<'_, MR>,
    b: Operand<'_, NR>,
    c: (&mut [f64], usize),
    parallel: bool,
) {
    gemm_nt_kernel(Kernel::detect(), mnk, alpha, (a, b), c, parallel);
}

/// [`gemm_nt_run`] with the given register kernel (which the CPU must have).
fn gemm_nt_kernel(
    kern: Kernel,
    (m, n, k): (usize, usize, usize),
    alpha: f64,
    (a, b): (Operand<'_, MR>, Operand<'_, NR>),
    (c, ldc): (&mut [f64], usize),
    parallel: bool,
) {
    // A kernel the CPU lacks would run instructions it does not have.
    assert!(kern.available(), "the CPU has no {kern:?} kernel");
    if m == 0 || n == 0 || k == 0 || alpha == 0.0 {
        return;
    }
    match a {
        Operand::Rows(a, lda) => assert!(a.len() >= (m - 1) * lda + k && lda >= k),
        Operand::Cols(a, lda) => assert!(a.len() >= (k - 1) * lda + m && lda >= m),
        // Packed once without a scale, at this depth.
        Operand::Packed(p, at) => {
            assert!(at % MR == 0 && at + m <= p.rows && p.k == k && alpha == 1.0)
        }
    }
    match b {
        Operand::Rows(b, ldb) => assert!(b.len() >= (n - 1) * ldb + k && ldb >= k),
        Operand::Cols(b, ldb) => assert!(b.len() >= (k - 1) * ldb + n && ldb >= n),
        Operand::Packed(p, at) => assert!(at % NR == 0 && at + n <= p.rows && p.k == k),
    }
    assert!(c.len() >= (m - 1) * ldc + n && ldc >= n);
    let npan = n.div_ceil(NR);
    // Taken only when B needs packing, so the slot stays free for nested products otherwise.
    let mut bbuf = match b {
        Operand::Packed(..) => None,
        Operand::Rows(..) | Operand::Cols(..) => Some(Scratch::take(Scratch::B)),
    };
    let mut pc = 0;
    while pc < k {
        let kc = KC.min(k - pc);
        let bp: &[f64] = match b {
            Operand::Rows(..) | Operand::Cols(..) => {
                let dst = bbuf.as_mut().expect("taken for B").get(npan * NR * kc);
                if parallel && n * kc >= PAR_PACK {
                    dst.par_chunks_mut(NR * kc)
                        .enumerate()
                        .for_each(|(q, panel)| {
                            let rows = NR.min(n - q * NR);
                            b.pack_rows(panel, (q * NR, rows), (pc, kc), 1.0)
                        });
                } else {
                    b.pack_rows(dst, (0, n), (pc, kc), 1.0);
                }
                dst
            }
            Operand::Packed(p, at) => &p.slice(pc, kc)[at * kc..],
        };
        // One block of rows of C (from row ic of A, a multiple of MR) against the packed B.
        let block = |ic: usize, rows: usize, cb: &mut [f64], abuf: &mut Scratch| {
            let mc = rows.min(m - ic);
            let width = mc.div_ceil(MR) * MR;
            let ap: &[f64] = match a {
                Operand::Packed(p, at) => &p.slice(pc, kc)[(at + ic) * kc..(at + ic + width) * kc],
                Operand::Rows(..) | Operand::Cols(..) => {
                    let dst = abuf.get(width * kc);
                    a.pack_rows(dst, (ic, mc), (pc, kc), alpha);
                    dst
                }
            };
            for q in 0..npan {
                let j0 = q * NR;
                let nr = NR.min(n - j0);
                let bq = &bp[q * NR * kc..(q + 1) * NR * kc];
                panels_acc(kern, kc, ap, bq, (&mut cb[j0..], ldc), (mc, nr));
            }
        };
        if parallel {
            // C may end right after its last row's n values (the asserted length).
            let len = c.len().min(m * ldc);
            c[..len]
                .par_chunks_mut(PAR_ROWS * ldc)
                .enumerate()
                .for_each_init(
                    || Scratch::take(Scratch::A),
                    |abuf, (blk, cb)| block(blk * PAR_ROWS, PAR_ROWS, cb, abuf),
                );
        } else {
            let mut abuf = Scratch::take(Scratch::A);
            let mut ic = 0;
            while ic < m {
                block(ic, MC, &mut c[ic * ldc..], &mut abuf);
                ic += MC;
            }
        }
        pc += kc;
    }
}

/// Packs `rows` rows of a strided operand, columns `pc..pc + kc`, scaled by `alpha`, into
/// micro-panels of `W` rows, each stored k-major (`W` values per t) and zero-padded. The
/// operand is `src` itself (row i of the operand is row i of `src`, row stride `ld`) or,
/// with `cols`, its transpose (row i of the operand is column i of `src`). Either way the
/// source is read contiguously: a row per panel row, or for the transpose a row of `src`
/// per t (each panel's `W` values for one t are adjacent there). A panel, at most 16 KiB,
/// stays in L1 while it is written.
fn pack<const W: usize>(
    dst: &mut [f64],
    (src, ld, cols): (&[f64], usize, bool),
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
        if cols {
            for (t, out) in panel.chunks_exact_mut(W).enumerate() {
                let s = &src[(pc + t) * ld + p * W..(pc + t) * ld + p * W + live];
                for (o, &v) in out.iter_mut().zip(s) {
                    *o = alpha * v;
                }
            }
        } else {
            for r in 0..live {
                let i = p * W + r;
                let s = &src[i * ld + pc..i * ld + pc + kc];
                for (out, &v) in panel.chunks_exact_mut(W).zip(s) {
                    out[r] = alpha * v;
                }
            }
        }
    }
}

/// `C += A_p B^T` for the A micro-panels `p < mc.div_ceil(MR)` of `ap` (each `MR x kc`,
/// k-major, one after the other) against the B micro-panel `bp`, into the `mc x nr` block
/// at the start of `c` (row stride `ldc`): panel `p` gives C's rows `p * MR..`. With
/// AVX-512 up to [`WIDE`] panels share one pass over `bp`; otherwise a tile at a time
/// ([`tile_acc`]). Each element of C gets the same sum either way.
fn panels_acc(
    kern: Kernel,
    kc: usize,
    ap: &[f64],
    bp: &[f64],
    (c, ldc): (&mut [f64], usize),
    (mc, nr): (usize, usize),
) {
    let np = mc.div_ceil(MR);
    #[cfg(target_arch = "x86_64")]
    if kern == Kernel::Avx512 && nr <= NR {
        // The wide kernel reads g * MR * kc values of A from panel p0 on, kc * NR of B, and
        // writes `rows` rows of nr values.
        assert!(ap.len() >= np * MR * kc && bp.len() >= kc * NR);
        assert!(mc > 0 && nr > 0 && c.len() >= (mc - 1) * ldc + nr);
        let mut p0 = 0;
        while p0 < np {
            let g = WIDE.min(np - p0);
            let i0 = p0 * MR;
            let rows = (g * MR).min(mc - i0);
            let (a, cp) = (ap[p0 * MR * kc..].as_ptr(), c[i0 * ldc..].as_mut_ptr());
            // SAFETY: the CPU has AVX-512F (`Kernel::detect`); panels p0..p0 + g lie in ap
            // and C holds (rows - 1) * ldc + nr values from row i0 (asserted above, since
            // i0 + rows <= mc).
            unsafe {
                match g {
                    4 => panels_acc_avx512::<4>(kc, a, bp.as_ptr(), (cp, ldc), (rows, nr)),
                    3 => panels_acc_avx512::<3>(kc, a, bp.as_ptr(), (cp, ldc), (rows, nr)),
                    2 => panels_acc_avx512::<2>(kc, a, bp.as_ptr(), (cp, ldc), (rows, nr)),
                    _ => panels_acc_avx512::<1>(kc, a, bp.as_ptr(), (cp, ldc), (rows, nr)),
                }
            }
            p0 += g;
        }
        return;
    }
    let fma = kern != Kernel::Portable;
    for p in 0..np {
        let i0 = p * MR;
        let mr = MR.min(mc - i0);
        let aq = &ap[p * MR * kc..(p + 1) * MR * kc];
        tile_acc(fma, kc, aq, bp, (&mut c[i0 * ldc..], ldc), (mr, nr));
    }
}

/// `G` A micro-panels (from `a`, `MR * kc` values each, one after the other) against one B
/// micro-panel (`b`, `kc * NR` values), added into the first `rows` rows and `nr` columns
/// of C at `c` (row stride `ldc`): `G * MR` accumulators of 8 doubles, each one FMA chain
/// over t from zero and then added to C's value, as [`micro_tile_acc_avx2`] does.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn panels_acc_avx512<const G: usize>(
    kc: usize,
    a: *const f64,
    b: *const f64,
    (c, ldc): (*mut f64, usize),
    (rows, nr): (usize, usize),
) {
    let mut acc = [[_mm512_setzero_pd(); MR]; G];
    for t in 0..kc {
        // SAFETY (caller): B holds kc * NR values and each panel MR * kc.
        let bt = _mm512_loadu_pd(b.add(t * NR));
        for (g, tile) in acc.iter_mut().enumerate() {
            let at = a.add(g * MR * kc + t * MR);
            for (r, row) in tile.iter_mut().enumerate() {
                *row = _mm512_fmadd_pd(_mm512_set1_pd(*at.add(r)), bt, *row);
            }
        }
    }
    // Lanes of live columns.
    let mask: __mmask8 = if nr >= NR { 0xff } else { (1u8 << nr) - 1 };
    for (i, row) in acc.iter().flatten().enumerate().take(rows) {
        // SAFETY (caller): C holds (rows - 1) * ldc + nr values from `c`; masked lanes are
        // neither read nor written.
        let p = c.add(i * ldc);
        _mm512_mask_storeu_pd(p, mask, _mm512_add_pd(_mm512_maskz_loadu_pd(mask, p), *row));
    }
}

/// `C += sum_t a_t b_t^T` for one A and one B micro-panel, into the `mr x nr` corner of the
/// tile at the start of `c` (row stride `ldc`). With AVX2 the tile is added in registers
/// (an edge tile through masked loads and stores); on a CPU without AVX2, through a
/// buffer. Both add the tile's sums to C's values, the same additions either way.
#[inline]
fn tile_acc(
    fma: bool,
    kc: usize,
    ap: &[f64],
    bp: &[f64],
    (c, ldc): (&mut [f64], usize),
    (mr, nr): (usize, usize),
) {
    #[cfg(target_arch = "x86_64")]
    if fma && mr <= MR && nr <= NR {
        // The AVX2 kernel reads kc * MR and kc * NR values and writes mr rows of nr.
        assert!(ap.len() >= kc * MR && bp.len() >= kc * NR);
        assert!(mr > 0 && nr > 0 && c.len() >= (mr - 1) * ldc + nr);
        // SAFETY: the CPU has AVX2 and FMA (the caller passes `has_avx2_fma()`), and the
        // lengths were asserted above.
        unsafe { micro_tile_acc_avx2(kc, ap, bp, (c.as_mut_ptr(), ldc), (mr, nr)) };
        return;
    }
    let tile = micro_tile(fma, kc, ap, bp);
    for (r, t) in tile.chunks_exact(NR).take(mr).enumerate() {
        for (v, t) in c[r * ldc..r * ldc + nr].iter_mut().zip(t) {
            *v += t;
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

/// The register tile's sums (one FMA chain per element over t, as in
/// [`micro_tile_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn tile_sums_avx2(kc: usize, a: *const f64, b: *const f64) -> [[__m256d; 2]; MR] {
    let mut acc = [[_mm256_setzero_pd(); 2]; MR];
    for t in 0..kc {
        // SAFETY (caller): the panels hold kc * MR and kc * NR values, so t * NR + 8 <=
        // kc * NR and t * MR + r < kc * MR.
        let b0 = _mm256_loadu_pd(b.add(t * NR));
        let b1 = _mm256_loadu_pd(b.add(t * NR + 4));
        for (r, row) in acc.iter_mut().enumerate() {
            let x = _mm256_broadcast_sd(&*a.add(t * MR + r));
            row[0] = _mm256_fmadd_pd(x, b0, row[0]);
            row[1] = _mm256_fmadd_pd(x, b1, row[1]);
        }
    }
    acc
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn micro_tile_avx2(kc: usize, ap: &[f64], bp: &[f64]) -> [f64; MR * NR] {
    let acc = tile_sums_avx2(kc, ap.as_ptr(), bp.as_ptr());
    let mut out = [0.0; MR * NR];
    for (r, row) in acc.iter().enumerate() {
        _mm256_storeu_pd(out.as_mut_ptr().add(r * NR), row[0]);
        _mm256_storeu_pd(out.as_mut_ptr().add(r * NR + 4), row[1]);
    }
    out
}

/// [`micro_tile_avx2`] added into the `mr x nr` corner of C's tile at `c` (row stride
/// `ldc`) in registers: `c + sum`, the addition the buffered path makes. An edge tile
/// (`mr < MR` or `nr < NR`) loads and stores only its live values (masked columns).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn micro_tile_acc_avx2(
    kc: usize,
    ap: &[f64],
    bp: &[f64],
    (c, ldc): (*mut f64, usize),
    (mr, nr): (usize, usize),
) {
    let acc = tile_sums_avx2(kc, ap.as_ptr(), bp.as_ptr());
    if nr == NR {
        for (r, row) in acc.iter().take(mr).enumerate() {
            // SAFETY (caller): C holds (mr - 1) * ldc + NR values from `c`.
            let p = c.add(r * ldc);
            _mm256_storeu_pd(p, _mm256_add_pd(_mm256_loadu_pd(p), row[0]));
            _mm256_storeu_pd(p.add(4), _mm256_add_pd(_mm256_loadu_pd(p.add(4)), row[1]));
        }
        return;
    }
    // Lanes of the two vectors that hold live columns (all bits set where live).
    let lane = |j: usize| if j < nr { -1i64 } else { 0 };
    let m0 = _mm256_setr_epi64x(lane(0), lane(1), lane(2), lane(3));
    let m1 = _mm256_setr_epi64x(lane(4), lane(5), lane(6), lane(7));
    for (r, row) in acc.iter().take(mr).enumerate() {
        // SAFETY (caller): C holds (mr - 1) * ldc + nr values from `c`; masked lanes are
        // neither read nor written.
        let p = c.add(r * ldc);
        _mm256_maskstore_pd(p, m0, _mm256_add_pd(_mm256_maskload_pd(p, m0), row[0]));
        if nr > 4 {
            let q = p.add(4);
            _mm256_maskstore_pd(q, m1, _mm256_add_pd(_mm256_maskload_pd(q, m1), row[1]));
        }
    }
}

/// A `rows x k` operand packed once for every slice of a product, in the layout the kernel
/// reads (`W`-row micro-panels, k-major, zero-padded; slice after slice): for an operand
/// that many products share, such as a design's coordinates, so that no product packs it
/// again. `W` is [`MR`] for an A operand, [`NR`] for a B operand.
pub(crate) struct Packed<const W: usize> {
    rows: usize,
    k: usize,
    data: Vec<f64>,
}

/// A pre-packed A operand (its rows are the rows of C).
pub(crate) type PackedA = Packed<MR>;
/// A pre-packed B operand (its rows are the columns of C).
pub(crate) type PackedB = Packed<NR>;

impl<const W: usize> Packed<W> {
    /// Packs the row-major `rows x k` matrix `src` (row stride `ld`).
    pub(crate) fn new(src: &[f64], rows: usize, k: usize, ld: usize) -> Self {
        let data = vec![0.0; Self::width(rows) * k];
        let mut packed = Packed { rows, k, data };
        packed.repack(src, ld);
        packed
    }

    /// Rows of `rows` rounded up to whole micro-panels.
    fn width(rows: usize) -> usize {
        rows.div_ceil(W) * W
    }

    /// The packed slice of columns `pc..pc + kc` (a slice of the product's loop).
    fn slice(&self, pc: usize, kc: usize) -> &[f64] {
        let width = Self::width(self.rows);
        &self.data[width * pc..width * (pc + kc)]
    }

    /// Packs `src` (`rows x k`, row stride `ld`, the shape this operand was made with)
    /// into this operand's storage again, without allocating.
    pub(crate) fn repack(&mut self, src: &[f64], ld: usize) {
        let (rows, k) = (self.rows, self.k);
        assert!(rows == 0 || k == 0 || (src.len() >= (rows - 1) * ld + k && ld >= k));
        let width = Self::width(rows);
        let mut pc = 0;
        while pc < k {
            let kc = KC.min(k - pc);
            let dst = &mut self.data[width * pc..width * (pc + kc)];
            pack::<W>(dst, (src, ld, false), rows, (pc, kc), 1.0);
            pc += kc;
        }
    }

    /// The operand as a row-major `rows x k` matrix (row stride `k`) in `dst`.
    #[cfg(test)]
    pub(crate) fn unpack_into(&self, dst: &mut [f64]) {
        let (rows, k) = (self.rows, self.k);
        assert!(dst.len() >= rows * k);
        let mut pc = 0;
        while pc < k {
            let kc = KC.min(k - pc);
            let slice = self.slice(pc, kc);
            for i in 0..rows {
                let panel = &slice[(i / W) * W * kc..(i / W + 1) * W * kc];
                for t in 0..kc {
                    dst[i * k + pc + t] = panel[t * W + i % W];
                }
            }
            pc += kc;
        }
    }
}

/// `P += C Z` on a packed B operand in place: `P[j][t] += sum_q c[j * ldc + q] *
/// z[q * ldz + t]` for `j < P.rows`, `t < P.k`, `q < kq` (C is `P.rows x kq`, Z is
/// `kq x P.k`, both strided row-major). Each of P's values gets the same sum, in the same
/// order and added once per `KC`-deep slice of q, as `gemm_nt_acc` with `Z^T` gives the
/// row-major matrix (for `kq <= KC`, one FMA chain over q and one addition), so an operand
/// updated here and one packed afresh after a row-major update hold the same bits; the
/// difference is that P is never unpacked or packed again. Serial.
pub(crate) fn packed_add_nn(
    p: &mut PackedB,
    kq: usize,
    (c, ldc): (&[f64], usize),
    (z, ldz): (&[f64], usize),
) {
    let (rows, k) = (p.rows, p.k);
    if rows == 0 || k == 0 || kq == 0 {
        return;
    }
    assert!(c.len() >= (rows - 1) * ldc + kq && ldc >= kq);
    assert!(z.len() >= (kq - 1) * ldz + k && ldz >= k);
    let kern = Kernel::detect();
    let npan = rows.div_ceil(NR);
    let width = npan * NR;
    let (mut cscratch, mut zscratch) = (Scratch::take(Scratch::B), Scratch::take(Scratch::A));
    let mut qc = 0;
    while qc < kq {
        let qk = KC.min(kq - qc);
        // C's rows as the B micro-panels (P's rows are C's rows), Z's columns as the A ones.
        let cbuf = cscratch.get(width * qk);
        pack::<NR>(cbuf, (c, ldc, false), rows, (qc, qk), 1.0);
        let cbuf = &*cbuf;
        let mut pc = 0;
        while pc < k {
            let kc = KC.min(k - pc);
            let zbuf = zscratch.get(kc.div_ceil(MR) * MR * qk);
            pack::<MR>(zbuf, (&z[pc..], ldz, true), kc, (qc, qk), 1.0);
            // This slice of P: panel after panel, each `kc x NR` row-major (row t holds
            // the panel's NR rows of P at column pc + t).
            let slice = &mut p.data[width * pc..width * (pc + kc)];
            for (q, block) in slice.chunks_exact_mut(NR * kc).enumerate() {
                let nr = NR.min(rows - q * NR);
                let cq = &cbuf[q * NR * qk..(q + 1) * NR * qk];
                panels_acc(kern, qk, zbuf, cq, (block, NR), (kc, nr));
            }
            pc += kc;
        }
        qc += qk;
    }
}

/// An operand of [`gemm_nt_op`]: strided rows (packed by the product), or packed already.
#[derive(Clone, Copy)]
pub(crate) enum Operand<'a, const W: usize> {
    /// Row-major rows with the given row stride.
    Rows(&'a [f64], usize),
    /// The columns of a row-major matrix with the given row stride (the operand is that
    /// matrix's transpose, packed without forming it).
    Cols(&'a [f64], usize),
    /// The rows of a packed operand from the given one on (a multiple of `W`).
    Packed(&'a Packed<W>, usize),
}

impl<const W: usize> Operand<'_, W> {
    /// Packs the operand's rows `from..from + rows`, columns `pc..pc + kc`, scaled by
    /// `alpha` ([`pack`]); a packed operand is read where it lies instead.
    fn pack_rows(
        &self,
        dst: &mut [f64],
        (from, rows): (usize, usize),
        (pc, kc): (usize, usize),
        alpha: f64,
    ) {
        match *self {
            Operand::Rows(x, ld) => {
                pack::<W>(dst, (&x[from * ld..], ld, false), rows, (pc, kc), alpha)
            }
            Operand::Cols(x, ld) => pack::<W>(dst, (&x[from..], ld, true), rows, (pc, kc), alpha),
            Operand::Packed(..) => unreachable!("a packed operand is not packed again"),
        }
    }
}

/// `out = A B^T` (`m x n`, contiguous) for operands of inner dimension `k`, either packed
/// already or strided: [`gemm_nt_acc`] on a zeroed `out`, in parallel
/// (blocks of [`PAR_ROWS`] rows sharing one packed B per slice) when the product is large
/// enough to pay for the threads. The same numbers whatever the operands' form and the
/// thread count.
pub(crate) fn gemm_nt_op(
    (m, n, k): (usize, usize, usize),
    a: Operand<'_, MR>,
    b: Operand<'_, NR>,
    out: &mut [f64],
) {
    assert!(out.len() >= m * n);
    out[..m * n].fill(0.0);
    let parallel = (m as f64) * (n as f64) * (k as f64) >= 2e6;
    gemm_nt_run((m, n, k), 1.0, a, b, (out, n), parallel);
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
    fn edge_tiles_add_in_registers_as_through_a_buffer() {
        // Every corner shape: the masked register path must add the tile's sums to exactly
        // the live values (the buffered path's additions) and leave the rest untouched.
        if !has_avx2_fma() {
            // Without AVX2 + FMA every tile goes through the buffer: nothing to compare.
            eprintln!("edge_tiles_add_in_registers_as_through_a_buffer: no AVX2 + FMA, skipped");
            return;
        }
        let mut s = SplitMix64::new(13);
        let kc = 29;
        let ap: Vec<f64> = (0..kc * MR).map(|_| uniform(&mut s)).collect();
        let bp: Vec<f64> = (0..kc * NR).map(|_| uniform(&mut s)).collect();
        let tile = micro_tile(true, kc, &ap, &bp);
        let ldc = NR + 3;
        for mr in 1..=MR {
            for nr in 1..=NR {
                let c0: Vec<f64> = (0..MR * ldc).map(|_| uniform(&mut s)).collect();
                let mut c = c0.clone();
                // Only the corner's extent, as a caller at the edge of C passes it.
                let len = (mr - 1) * ldc + nr;
                tile_acc(true, kc, &ap, &bp, (&mut c[..len], ldc), (mr, nr));
                for i in 0..MR {
                    for j in 0..ldc {
                        let want = if i < mr && j < nr {
                            c0[i * ldc + j] + tile[i * NR + j]
                        } else {
                            c0[i * ldc + j]
                        };
                        assert_eq!(
                            c[i * ldc + j].to_bits(),
                            want.to_bits(),
                            "{mr}x{nr} ({i}, {j})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn updating_a_packed_operand_gives_the_bits_of_packing_the_updated_matrix() {
        let mut s = SplitMix64::new(17);
        // P rows x k, updated with C (rows x kq) Z (kq x k): rows off the panel width,
        // k across slices and off the tile height, kq within one slice and across two.
        for &(rows, k, kq) in &[(1, 1, 1), (100, 580, 16), (13, 257, 5), (9, 40, 300)] {
            let p0: Vec<f64> = (0..rows * k).map(|_| uniform(&mut s)).collect();
            let (ldc, ldz) = (kq + 2, k + 1);
            let c: Vec<f64> = (0..rows * ldc).map(|_| uniform(&mut s)).collect();
            let z: Vec<f64> = (0..kq * ldz).map(|_| uniform(&mut s)).collect();
            let mut zt = vec![0.0; k * kq];
            for (q, row) in z.chunks(ldz).enumerate() {
                for t in 0..k {
                    zt[t * kq + q] = row[t];
                }
            }
            let mut plain = p0.clone();
            gemm_nt_acc((rows, k, kq), 1.0, (&c, ldc), (&zt, kq), (&mut plain, k));
            let mut packed = PackedB::new(&p0, rows, k, k);
            packed_add_nn(&mut packed, kq, (&c, ldc), (&z, ldz));
            let fresh = PackedB::new(&plain, rows, k, k);
            assert_eq!(packed.data, fresh.data, "{rows}x{k}, kq {kq}");
            let mut back = vec![f64::NAN; rows * k];
            packed.unpack_into(&mut back);
            assert_eq!(back, plain, "{rows}x{k}, kq {kq}: unpacked");
            // Repacking in place is packing afresh.
            packed.repack(&p0, k);
            assert_eq!(packed.data, PackedB::new(&p0, rows, k, k).data);
        }
    }

    #[test]
    fn parallel_product_is_the_serial_one_bit_for_bit() {
        let mut s = SplitMix64::new(5);
        // Large enough for gemm_nt_op's parallel path, and n * KC above PAR_PACK so that B
        // is packed in parallel too.
        let (m, n, k) = (131, 70, 600);
        assert!(m * n * k >= 2_000_000 && n * KC >= PAR_PACK);
        let a: Vec<f64> = (0..m * k).map(|_| uniform(&mut s)).collect();
        let b: Vec<f64> = (0..n * k).map(|_| uniform(&mut s)).collect();
        let (mut serial, mut parallel) = (vec![0.0; m * n], vec![0.0; m * n]);
        gemm_nt_acc((m, n, k), 1.0, (&a, k), (&b, k), (&mut serial, n));
        gemm_nt_op(
            (m, n, k),
            Operand::Rows(&a, k),
            Operand::Rows(&b, k),
            &mut parallel,
        );
        assert_eq!(serial, parallel);
    }

    #[test]
    fn wide_kernel_gives_the_avx2_kernels_bits() {
        // The AVX-512 kernel (up to WIDE panels of A per pass) against the AVX2 one, tile by
        // tile: the same FMA chain per element, so the same bits, for every edge (rows not
        // a multiple of MR or of WIDE * MR, columns not a multiple of NR), strided C with
        // values in it, serial and parallel, several slices.
        if Kernel::detect() != Kernel::Avx512 {
            eprintln!("wide_kernel_gives_the_avx2_kernels_bits: no AVX-512F, skipped");
            return;
        }
        let mut s = SplitMix64::new(17);
        // Rows left per pass of 1, 2, 3 and 4 panels (13-18 rows give 3), in serial blocks
        // of 96 rows and parallel ones of 24.
        let shapes = [
            (1, 1, 1),
            (5, 3, 7),
            (6, 8, 37),
            (7, 9, 256),
            (13, 5, 3),
            (17, 7, 1),
            (23, 15, 257),
            (24, 16, 64),
            (25, 17, 300),
            (40, 9, 300),
            (49, 1, 5),
            (88, 23, 257),
            (97, 70, 600),
        ];
        // Bit patterns, so that NaN compares equal to itself.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for &(m, n, k) in &shapes {
            let a: Vec<f64> = (0..(m + MR) * k).map(|_| uniform(&mut s)).collect();
            let b: Vec<f64> = (0..(n + NR) * k).map(|_| uniform(&mut s)).collect();
            // Packed from a panel boundary on, as the designs' operands are read.
            let (pa, pb) = (
                PackedA::new(&a, m + MR, k, k),
                PackedB::new(&b, n + NR, k, k),
            );
            let ldc = n + 2;
            // C ends right after its last row's n values, then a NaN tail that no kernel
            // may touch, as no kernel may touch the two columns past n in each row.
            let mut c0: Vec<f64> = (0..(m - 1) * ldc + n).map(|_| uniform(&mut s)).collect();
            c0.extend([f64::NAN; 9]);
            let len = (m - 1) * ldc + n;
            let operands = [
                (
                    Operand::Rows(&a[MR * k..], k),
                    Operand::Rows(&b[NR * k..], k),
                ),
                (Operand::Packed(&pa, MR), Operand::Packed(&pb, NR)),
            ];
            for (which, &(ao, bo)) in operands.iter().enumerate() {
                for parallel in [false, true] {
                    let alpha = if which == 0 { -0.75 } else { 1.0 };
                    let run = |kern: Kernel| {
                        let mut c = c0.clone();
                        let ops = (ao, bo);
                        let cc = (&mut c[..len], ldc);
                        gemm_nt_kernel(kern, (m, n, k), alpha, ops, cc, parallel);
                        c
                    };
                    let (wide, avx2) = (run(Kernel::Avx512), run(Kernel::Avx2));
                    let what = format!("{m}x{n}x{k}, operands {which}, parallel {parallel}");
                    assert_eq!(bits(&wide), bits(&avx2), "{what}");
                    assert_eq!(bits(&wide[len..]), bits(&c0[len..]), "{what}: tail");
                    for i in 0..m - 1 {
                        let pad = &wide[i * ldc + n..(i + 1) * ldc];
                        assert_eq!(bits(pad), bits(&c0[i * ldc + n..(i + 1) * ldc]), "{what}");
                    }
                }
            }
        }
    }

    #[test]
    fn prepacked_operands_give_the_same_bits() {
        let mut s = SplitMix64::new(9);
        // Serial and parallel sizes, edge tiles, one and several slices.
        for &(m, n, k) in &[(5, 7, 3), (24, 9, 256), (97, 17, 300), (131, 70, 600)] {
            let a: Vec<f64> = (0..m * k).map(|_| uniform(&mut s)).collect();
            let b: Vec<f64> = (0..n * k).map(|_| uniform(&mut s)).collect();
            let (pa, pb) = (PackedA::new(&a, m, k, k), PackedB::new(&b, n, k, k));
            let mut plain = vec![0.0; m * n];
            gemm_nt_op(
                (m, n, k),
                Operand::Rows(&a, k),
                Operand::Rows(&b, k),
                &mut plain,
            );
            let mut want = vec![0.0; m * n];
            gemm_nt_acc((m, n, k), 1.0, (&a, k), (&b, k), (&mut want, n));
            assert_eq!(plain, want, "{m}x{n}x{k}");
            // The operands as the columns of their transposes (`Operand::Cols`).
            let trans = |x: &[f64], rows: usize| {
                let mut t = vec![0.0; rows * k];
                for i in 0..rows {
                    for c in 0..k {
                        t[c * rows + i] = x[i * k + c];
                    }
                }
                t
            };
            let (at, bt) = (trans(&a, m), trans(&b, n));
            for (ao, bo) in [
                (Operand::Packed(&pa, 0), Operand::Rows(&b, k)),
                (Operand::Rows(&a, k), Operand::Packed(&pb, 0)),
                (Operand::Packed(&pa, 0), Operand::Packed(&pb, 0)),
                (Operand::Cols(&at, m), Operand::Rows(&b, k)),
                (Operand::Rows(&a, k), Operand::Cols(&bt, n)),
                (Operand::Cols(&at, m), Operand::Packed(&pb, 0)),
                (Operand::Cols(&at, m), Operand::Cols(&bt, n)),
            ] {
                // Stale values in out must not leak through.
                let mut got = vec![f64::NAN; m * n];
                gemm_nt_op((m, n, k), ao, bo, &mut got);
                assert_eq!(got, want, "{m}x{n}x{k}");
            }
            // Rows of the packed operands from a panel boundary on: to their end, and ending
            // before it, in mid-panel.
            let from_boundary = |sm: usize, sn: usize| {
                let mut want = vec![0.0; sm * sn];
                let (ra, rb) = (
                    Operand::Rows(&a[MR * k..], k),
                    Operand::Rows(&b[NR * k..], k),
                );
                gemm_nt_op((sm, sn, k), ra, rb, &mut want);
                let mut got = vec![f64::NAN; sm * sn];
                let (qa, qb) = (Operand::Packed(&pa, MR), Operand::Packed(&pb, NR));
                gemm_nt_op((sm, sn, k), qa, qb, &mut got);
                assert_eq!(got, want, "{m}x{n}x{k}, {sm} x {sn} from row {MR} / {NR}");
            };
            if m > MR && n > NR {
                from_boundary(m - MR, n - NR);
            }
            if m > MR + 5 && n > NR + 3 {
                from_boundary(m - MR - 5, n - NR - 3);
            }
            // A scaled product into a strided C with a packed B (the Cholesky's case).
            let ldc = n + 3;
            let c0: Vec<f64> = (0..m * ldc).map(|_| uniform(&mut s)).collect();
            let (mut plain_c, mut packed_c) = (c0.clone(), c0.clone());
            gemm_nt_acc((m, n, k), -0.5, (&a, k), (&b, k), (&mut plain_c, ldc));
            let (ra, qb) = (Operand::Rows(&a, k), Operand::Packed(&pb, 0));
            gemm_nt_acc_op((m, n, k), -0.5, ra, qb, (&mut packed_c, ldc));
            assert_eq!(packed_c, plain_c, "{m}x{n}x{k}, alpha -0.5, ldc {ldc}");
        }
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
