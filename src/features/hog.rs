//! Histogram of Oriented Gradients, equal to scikit-image's
//! `skimage.feature.hog(image, orientations, pixels_per_cell, cells_per_block,
//! block_norm='L2-Hys', feature_vector=True)` on a 2-D float image.
//!
//! Why it is shaped this way: the paper's features (case study C) came from
//! that function, so this module reproduces it operation by operation rather
//! than implementing HoG "in the spirit of" Dalal and Triggs, and it is tested
//! against scikit-image itself (`tests/python/hog_reference.py`). The steps:
//!
//! 1. Gradients by unnormalised central differences,
//!    `g_row[r, c] = I[r+1, c] - I[r-1, c]`, `g_col[r, c] = I[r, c+1] - I[r, c-1]`,
//!    zero on the first and last row (for `g_row`) and column (for `g_col`).
//! 2. Magnitude `hypot(g_col, g_row)`, orientation
//!    `deg(atan2(g_row, g_col)) mod 180` (numpy's floored modulo) in [0, 180).
//! 3. Hard binning: bin `i` takes orientations in `[b*i, b*(i+1))` with
//!    `b = 180 / orientations` held in single precision, as scikit-image's
//!    Cython does; the image is cut into `floor(rows / cell_rows) x
//!    floor(cols / cell_cols)` cells (leftover pixels are ignored) and each
//!    cell's bin is the sum of its pixels' magnitudes divided by the cell's
//!    pixel count. The sum is accumulated in single precision, pixel by pixel
//!    in row-major order, again as the Cython does, so the values agree bit
//!    for bit.
//! 4. Blocks of `block_rows x block_cols` cells with a stride of one cell;
//!    each block is L2-Hys normalised,
//!    `v <- v / sqrt(|v|^2 + eps^2)`, `v <- min(v, 0.2)`, `v <- v / sqrt(|v|^2 + eps^2)`,
//!    `eps = 1e-5`, with the squared norm summed in numpy's pairwise order.
//! 5. Output in block-row, block-column, cell-row, cell-column, bin order:
//!    `n_blocks_row * n_blocks_col * block_rows * block_cols * orientations`
//!    values (1620 for a 600 x 800 image, 100 x 75 cells, 2 x 2 blocks, 9 bins).
//!
//! Pixels with zero gradient contribute nothing and are skipped (adding +0.0
//! leaves a non-negative single-precision sum unchanged), which makes images
//! of a few flat shapes fast.

/// HoG layout parameters (pixels per cell, cells per block, bins).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HogParams {
    pub orientations: usize,
    pub cell_rows: usize,
    pub cell_cols: usize,
    pub block_rows: usize,
    pub block_cols: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HogError {
    #[error("image buffer has {len} values, expected {rows} x {cols}")]
    Shape {
        len: usize,
        rows: usize,
        cols: usize,
    },
    #[error("HoG parameter {0} must be at least 1")]
    Zero(&'static str),
    #[error(
        "the image ({rows} x {cols}) is too small for cells of {cell_rows} x {cell_cols} \
         pixels in blocks of {block_rows} x {block_cols} cells"
    )]
    TooSmall {
        rows: usize,
        cols: usize,
        cell_rows: usize,
        cell_cols: usize,
        block_rows: usize,
        block_cols: usize,
    },
    #[error("pixel ({row}, {col}) is not finite")]
    NotFinite { row: usize, col: usize },
}

/// Grid sizes implied by the image size and the parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HogLayout {
    pub n_cells_row: usize,
    pub n_cells_col: usize,
    pub n_blocks_row: usize,
    pub n_blocks_col: usize,
    /// Length of the feature vector.
    pub len: usize,
}

/// The layout of the HoG of a `rows x cols` image, or why there is none.
pub fn hog_layout(rows: usize, cols: usize, p: &HogParams) -> Result<HogLayout, HogError> {
    for (name, v) in [
        ("orientations", p.orientations),
        ("cell_rows", p.cell_rows),
        ("cell_cols", p.cell_cols),
        ("block_rows", p.block_rows),
        ("block_cols", p.block_cols),
    ] {
        if v == 0 {
            return Err(HogError::Zero(name));
        }
    }
    let n_cells_row = rows / p.cell_rows;
    let n_cells_col = cols / p.cell_cols;
    if n_cells_row < p.block_rows || n_cells_col < p.block_cols {
        return Err(HogError::TooSmall {
            rows,
            cols,
            cell_rows: p.cell_rows,
            cell_cols: p.cell_cols,
            block_rows: p.block_rows,
            block_cols: p.block_cols,
        });
    }
    let n_blocks_row = n_cells_row - p.block_rows + 1;
    let n_blocks_col = n_cells_col - p.block_cols + 1;
    Ok(HogLayout {
        n_cells_row,
        n_cells_col,
        n_blocks_row,
        n_blocks_col,
        len: n_blocks_row * n_blocks_col * p.block_rows * p.block_cols * p.orientations,
    })
}

/// numpy's `a % b` for floats (`np.remainder`): the result takes the sign of
/// `b`, and an exact zero is +0.
fn numpy_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) {
            m + b
        } else {
            m
        }
    } else {
        0.0f64.copysign(b)
    }
}

/// numpy's pairwise summation of a contiguous float64 array (`np.sum`): eight
/// interleaved partial sums in blocks of at most 128, split in halves above that.
fn numpy_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        numpy_sum(&a[..n2]) + numpy_sum(&a[n2..])
    }
}

/// L2-Hys normalisation of one block in place (`scratch` has the block's length).
fn l2_hys(v: &mut [f64], scratch: &mut [f64]) {
    const EPS: f64 = 1e-5;
    let norm = |v: &[f64], scratch: &mut [f64]| {
        for (s, x) in scratch.iter_mut().zip(v) {
            *s = x * x;
        }
        (numpy_sum(scratch) + EPS * EPS).sqrt()
    };
    let n1 = norm(v, scratch);
    for x in v.iter_mut() {
        *x = (*x / n1).min(0.2);
    }
    let n2 = norm(v, scratch);
    for x in v.iter_mut() {
        *x /= n2;
    }
}

/// The HoG feature vector of a row-major `rows x cols` image (module doc).
pub fn hog(image: &[f64], rows: usize, cols: usize, p: &HogParams) -> Result<Vec<f64>, HogError> {
    if image.len() != rows * cols {
        return Err(HogError::Shape {
            len: image.len(),
            rows,
            cols,
        });
    }
    let layout = hog_layout(rows, cols, p)?;
    if let Some(i) = image.iter().position(|v| !v.is_finite()) {
        return Err(HogError::NotFinite {
            row: i / cols,
            col: i % cols,
        });
    }
    let nb = p.orientations;
    // Bin edges as scikit-image's Cython computes them, in single precision.
    let per_bin = (180.0 / nb as f64) as f32;
    let edges: Vec<f64> = (0..=nb).map(|i| (per_bin * i as f32) as f64).collect();
    let (ncr, ncc) = (layout.n_cells_row, layout.n_cells_col);
    let mut sums = vec![0.0f32; ncr * ncc * nb];
    let at = |r: usize, c: usize| image[r * cols + c];
    for r in 0..ncr * p.cell_rows {
        let cell_r = r / p.cell_rows;
        for c in 0..ncc * p.cell_cols {
            let g_row = if r == 0 || r + 1 == rows {
                0.0
            } else {
                at(r + 1, c) - at(r - 1, c)
            };
            let g_col = if c == 0 || c + 1 == cols {
                0.0
            } else {
                at(r, c + 1) - at(r, c - 1)
            };
            if g_row == 0.0 && g_col == 0.0 {
                continue;
            }
            let magnitude = g_col.hypot(g_row);
            let orientation = numpy_mod(g_row.atan2(g_col) * (180.0 / std::f64::consts::PI), 180.0);
            // Bin i holds edges[i] <= orientation < edges[i + 1]; an orientation
            // at or past the last edge (round-off near 180) falls in no bin.
            let mut bin = ((orientation / per_bin as f64) as usize).min(nb - 1);
            while bin > 0 && orientation < edges[bin] {
                bin -= 1;
            }
            while bin < nb && orientation >= edges[bin + 1] {
                bin += 1;
            }
            if bin == nb || orientation < edges[bin] {
                continue;
            }
            let cell = cell_r * ncc + c / p.cell_cols;
            let s = &mut sums[cell * nb + bin];
            *s = (*s as f64 + magnitude) as f32;
        }
    }
    let area = (p.cell_rows * p.cell_cols) as f32;
    let hist: Vec<f64> = sums.iter().map(|s| (s / area) as f64).collect();

    let block_len = p.block_rows * p.block_cols * nb;
    let mut out = Vec::with_capacity(layout.len);
    let mut scratch = vec![0.0; block_len];
    for br in 0..layout.n_blocks_row {
        for bc in 0..layout.n_blocks_col {
            let start = out.len();
            for r in br..br + p.block_rows {
                for c in bc..bc + p.block_cols {
                    let cell = r * ncc + c;
                    out.extend_from_slice(&hist[cell * nb..(cell + 1) * nb]);
                }
            }
            l2_hys(&mut out[start..], &mut scratch);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn params(orientations: usize, cell: (usize, usize), block: (usize, usize)) -> HogParams {
        HogParams {
            orientations,
            cell_rows: cell.0,
            cell_cols: cell.1,
            block_rows: block.0,
            block_cols: block.1,
        }
    }

    #[test]
    fn layout_of_the_paper_image_has_1620_values() {
        let l = hog_layout(600, 800, &params(9, (100, 75), (2, 2))).unwrap();
        assert_eq!((l.n_cells_row, l.n_cells_col), (6, 10));
        assert_eq!((l.n_blocks_row, l.n_blocks_col), (5, 9));
        assert_eq!(l.len, 1620);
        assert!(matches!(
            hog_layout(100, 100, &params(9, (60, 60), (2, 2))),
            Err(HogError::TooSmall { .. })
        ));
        assert!(matches!(
            hog_layout(100, 100, &params(0, (10, 10), (2, 2))),
            Err(HogError::Zero("orientations"))
        ));
        assert!(matches!(
            hog(&[0.0; 5], 2, 3, &params(9, (1, 1), (1, 1))),
            Err(HogError::Shape { .. })
        ));
        let mut img = vec![0.0; 16];
        img[6] = f64::NAN;
        assert!(matches!(
            hog(&img, 4, 4, &params(9, (2, 2), (1, 1))),
            Err(HogError::NotFinite { row: 1, col: 2 })
        ));
    }

    /// An 8 x 8 image with a vertical step between columns 3 and 4, in cells of
    /// 4 x 4 and single-cell blocks: hand-computed histograms.
    #[test]
    fn step_edges_land_in_the_right_bins() {
        let (rows, cols) = (8, 8);
        let p = params(9, (4, 4), (1, 1));
        let vertical: Vec<f64> = (0..rows * cols)
            .map(|i| if i % cols >= 4 { 1.0 } else { 0.0 })
            .collect();
        let f = hog(&vertical, rows, cols, &p).unwrap();
        assert_eq!(f.len(), 4 * 9);
        // Columns 3 and 4 have g_col = 1 (orientation 0, bin 0). Cell (0,0)
        // holds column 3 in 4 rows, cell (0,1) column 4: each bin 0 sum is
        // 4 / 16; alone in its block it normalises to ~1.
        for cell in 0..4 {
            let v = &f[cell * 9..cell * 9 + 9];
            let want = 0.25 / (0.25f64 * 0.25 + 1e-10).sqrt();
            let want = want.min(0.2) / ((want.min(0.2)).powi(2) + 1e-10).sqrt();
            assert!((v[0] - want).abs() < 1e-12, "{v:?}");
            assert!(v[1..].iter().all(|x| *x == 0.0));
        }
        // The transposed image: a horizontal edge, orientation 90, bin 4.
        let horizontal: Vec<f64> = (0..rows * cols)
            .map(|i| if i / cols >= 4 { 1.0 } else { 0.0 })
            .collect();
        let f = hog(&horizontal, rows, cols, &p).unwrap();
        for cell in 0..4 {
            let v = &f[cell * 9..cell * 9 + 9];
            assert!(
                v[4] > 0.99 && (0..9).all(|b| b == 4 || v[b] == 0.0),
                "{v:?}"
            );
        }
        // A falling edge (1 above, 0 below) has g_row = -1: atan2 = -90,
        // which numpy's modulo maps to 90, the same bin.
        let falling: Vec<f64> = horizontal.iter().map(|v| 1.0 - v).collect();
        assert_eq!(hog(&falling, rows, cols, &p).unwrap(), f);
        // A diagonal staircase: gradients at 45 (bin 2) or 135 (bin 6) degrees.
        let diag: Vec<f64> = (0..rows * cols)
            .map(|i| if i / cols + i % cols >= 8 { 1.0 } else { 0.0 })
            .collect();
        let f = hog(&diag, rows, cols, &p).unwrap();
        let anti: Vec<f64> = (0..rows * cols)
            .map(|i| if i / cols >= i % cols { 1.0 } else { 0.0 })
            .collect();
        let g = hog(&anti, rows, cols, &p).unwrap();
        let bin_mass = |f: &[f64], b: usize| (0..4).map(|c| f[c * 9 + b]).sum::<f64>();
        assert!(bin_mass(&f, 2) > 1.0 && bin_mass(&f, 6) == 0.0);
        assert!(bin_mass(&g, 6) > 1.0 && bin_mass(&g, 2) == 0.0);
    }

    #[test]
    fn l2_hys_clips_and_renormalises() {
        // Block [1, 0.1]: L2 gives [0.995, 0.0995]; clipping at 0.2 gives
        // [0.2, 0.0995]; renormalising gives [0.8953, 0.4454].
        let mut v = [1.0, 0.1];
        l2_hys(&mut v, &mut [0.0; 2]);
        let n = (1.01f64 + 1e-10).sqrt();
        let (a, b) = (0.2f64, 0.1 / n);
        let m = (a * a + b * b + 1e-10).sqrt();
        assert!((v[0] - a / m).abs() < 1e-15 && (v[1] - b / m).abs() < 1e-15);
        assert!((v[0] - 0.8953).abs() < 1e-4 && (v[1] - 0.4454).abs() < 1e-4);
        // An empty block stays zero (eps keeps the division finite).
        let mut z = [0.0; 4];
        l2_hys(&mut z, &mut [0.0; 4]);
        assert_eq!(z, [0.0; 4]);
    }

    #[test]
    fn pairwise_sum_matches_a_plain_sum_and_numpy_mod_floors() {
        let mut rng = Rng::derive(3, "test-sum", &[]);
        for n in [0, 3, 8, 36, 129, 1000] {
            let v: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
            let plain: f64 = v.iter().sum();
            assert!((numpy_sum(&v) - plain).abs() <= 1e-12 * (1.0 + plain));
        }
        // numpy's order, where it differs from a left-to-right sum: worked by hand,
        // eight accumulators then ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)).
        // Left to right, each 2^53 + 1 rounds back to 2^53 and the sum is 7; numpy
        // (np.sum(np.array(v))) gives 14.
        let big = 9007199254740992.0; // 2^53
        let mut v = vec![big, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        v.extend([-big, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!(v.iter().sum::<f64>(), 7.0);
        assert_eq!(numpy_sum(&v), 14.0);
        // Beyond 128 numpy splits in halves (at a multiple of 8): the same pattern
        // in each half of 256 values gives 14 per 16-value block, 16 blocks.
        let w: Vec<f64> = v.iter().copied().cycle().take(256).collect();
        assert_eq!(numpy_sum(&w), 14.0 * 16.0);
        assert_eq!(numpy_mod(-90.0, 180.0), 90.0);
        assert_eq!(numpy_mod(-180.0, 180.0), 0.0);
        assert_eq!(numpy_mod(45.0, 180.0), 45.0);
        assert_eq!(numpy_mod(-0.0, 180.0).to_bits(), 0.0f64.to_bits());
        // A tiny negative angle rounds up to exactly 180: in no bin.
        assert_eq!(numpy_mod(-1e-300, 180.0), 180.0);
    }

    #[test]
    fn invariant_to_contrast_and_blind_to_flat_images() {
        let mut rng = Rng::derive(9, "test-hog", &[]);
        let (rows, cols) = (40, 50);
        let img: Vec<f64> = (0..rows * cols).map(|_| rng.uniform()).collect();
        let p = params(9, (8, 10), (2, 2));
        let f = hog(&img, rows, cols, &p).unwrap();
        // Scaling the image by a power of two scales every gradient exactly;
        // the normalisation removes it up to eps and single-precision sums.
        let scaled: Vec<f64> = img.iter().map(|v| 4.0 * v).collect();
        let g = hog(&scaled, rows, cols, &p).unwrap();
        for (a, b) in f.iter().zip(&g) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // Adding a constant changes the differences only by round-off.
        let shifted: Vec<f64> = img.iter().map(|v| v + 0.5).collect();
        let h = hog(&shifted, rows, cols, &p).unwrap();
        assert!(f.iter().zip(&h).all(|(a, b)| (a - b).abs() < 1e-6));
        // Every block of a textured image has unit norm (up to eps).
        for block in f.chunks(36) {
            let n: f64 = block.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-6 && block.iter().all(|x| *x <= 1.0));
        }
        let flat = vec![0.3; rows * cols];
        assert!(hog(&flat, rows, cols, &p)
            .unwrap()
            .iter()
            .all(|x| *x == 0.0));
    }

    /// Writes a row-major float64 image as .npy (format version 1.0).
    fn write_npy(path: &std::path::Path, img: &[f64], rows: usize, cols: usize) {
        let mut header =
            format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        for v in img {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::write(path, bytes).unwrap();
    }

    /// The interpreter for reference tests: `LP_PYTHON`, or `None` (skip) when
    /// unset, except under CI, where a skipped reference test is a failure.
    fn reference(python: &str, img: &[f64], rows: usize, cols: usize, p: &HogParams) -> Vec<f64> {
        let path = std::env::temp_dir().join(format!(
            "lp-hog-{}-{rows}x{cols}-{}.npy",
            std::process::id(),
            p.orientations
        ));
        write_npy(&path, img, rows, cols);
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/hog_reference.py");
        let out = std::process::Command::new(python)
            .arg(script)
            .arg(&path)
            .args(
                [
                    p.orientations,
                    p.cell_rows,
                    p.cell_cols,
                    p.block_rows,
                    p.block_cols,
                ]
                .map(|v| v.to_string()),
            )
            .output()
            .expect("run LP_PYTHON");
        std::fs::remove_file(&path).ok();
        assert!(
            out.status.success(),
            "hog_reference.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("hog_reference.py prints a JSON list")
    }

    /// Against scikit-image itself. Tolerance 1e-12 absolute on values in
    /// [0, 1]: the algorithm is replicated operation by operation (including
    /// the single-precision cell sums and numpy's summation order), so only
    /// libm differences in atan2/hypot could separate the two, by an ulp; a
    /// wrong bin, cell or block order would differ by 1e-3 or more.
    #[test]
    fn matches_scikit_image() {
        let python = crate::testing::python();
        use crate::features::raster::{Frame, Image};
        let mut cases: Vec<(Vec<f64>, usize, usize, HogParams)> = Vec::new();
        // The paper's setting on a rendered environment: blocks with fractional
        // edges, and a disc for curved boundaries.
        let mut img = Image::new(Frame::covering(-0.4, 0.4, -0.3, 0.3, 1000.0).unwrap());
        img.fill_rect(0.01234, 0.08734, 0.05, 0.25, 1.0).unwrap();
        img.fill_rect(-0.20071, -0.12571, -0.25, -0.05, 1.0)
            .unwrap();
        img.fill_disc(0.25, 0.1, 0.04321, 1.0).unwrap();
        cases.push((img.data, 600, 800, params(9, (100, 75), (2, 2))));
        // Random texture: every bin, leftover pixels, 7 bins (edges not
        // integers), non-square cells and blocks.
        let mut rng = Rng::derive(4, "test-hog-ref", &[]);
        let (r, c) = (97, 131);
        cases.push((
            (0..r * c).map(|_| rng.uniform()).collect(),
            r,
            c,
            params(7, (10, 12), (3, 2)),
        ));
        // A smooth pattern with large dynamic range.
        let (r, c) = (64, 72);
        cases.push((
            (0..r * c)
                .map(|i| 50.0 * ((i / c) as f64 * 0.21).sin() * ((i % c) as f64 * 0.13).cos())
                .collect(),
            r,
            c,
            params(9, (8, 8), (2, 2)),
        ));
        for (img, rows, cols, p) in &cases {
            let ours = hog(img, *rows, *cols, p).unwrap();
            let theirs = reference(&python, img, *rows, *cols, p);
            assert_eq!(ours.len(), theirs.len());
            let worst = ours
                .iter()
                .zip(&theirs)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-12, "{rows}x{cols}: max |difference| {worst}");
            assert!(ours.iter().any(|v| *v > 0.0));
        }
    }
}
