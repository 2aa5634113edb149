//! Rasterising axis-aligned rectangles and discs into a float image, as the
//! input of image features (HoG) for the 2-D environments of the case studies.
//!
//! Why it is shaped this way: features must be a deterministic, smooth function
//! of the environment, so a shape paints the *fraction of each pixel's area it
//! covers* (times its value) rather than an on/off test of the pixel centre;
//! moving a block by a tenth of a pixel then changes the image, and the
//! features, a little instead of not at all or by a whole pixel. Interior
//! pixels get exactly the shape's value and pixels outside every shape stay
//! 0.0, so an environment of blocks renders as blocks = 1.0, free = 0.0 with
//! fractional values on the boundary pixels only.
//!
//! Coverage rule. A [`Frame`] maps world to pixels: pixel `(r, c)` (row 0 at
//! the top) is the closed square `x in [x_min + c p, x_min + (c + 1) p]`,
//! `y in [y_max - (r + 1) p, y_max - r p]` for pixel size `p`. All geometry is
//! done in pixel units `u = (x - x_min) / p`, `v = (y_max - y) / p`, where pixel
//! `(r, c)` is `[c, c + 1] x [r, r + 1]`, so full coverage is exactly 1.
//! - Rectangle: coverage is the exact overlap area, the product of the 1-D
//!   overlaps `min(u1, c + 1) - max(u0, c)` (clamped at 0).
//! - Disc: a pixel whose farthest corner is within the radius is covered (1),
//!   one whose nearest point is beyond it is untouched, and a boundary pixel
//!   gets the fraction of an 8 x 8 grid of sample points (at sub-pixel centres)
//!   inside the disc, so to within 1/64.
//!
//! Shapes combine by `max(old, value * coverage)`: exact while shapes do not
//! share a pixel, and never above the largest value where they overlap.

/// Sub-samples per axis for boundary pixels of discs.
const DISC_SAMPLES: usize = 8;
/// Largest image accepted, in pixels (guards against a huge `px_per_unit`).
pub const MAX_PIXELS: usize = 1 << 26;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RasterError {
    #[error("raster frame is invalid: {0}")]
    Frame(String),
    #[error("shape is not finite or is empty: {0}")]
    Shape(String),
}

/// The world-to-pixel map of an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// World x of the left edge of column 0.
    pub x_min: f64,
    /// World y of the top edge of row 0.
    pub y_max: f64,
    /// Pixel side in world units.
    pub pixel: f64,
    pub rows: usize,
    pub cols: usize,
}

impl Frame {
    /// The frame covering `[x_min, x_max] x [y_min, y_max]` at `px_per_unit`
    /// pixels per world unit (sizes rounded to whole pixels).
    pub fn covering(
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
        px_per_unit: f64,
    ) -> Result<Frame, RasterError> {
        if px_per_unit.is_nan() || px_per_unit <= 0.0 || px_per_unit.is_infinite() {
            return Err(RasterError::Frame(format!(
                "pixels per unit must be positive and finite, got {px_per_unit}"
            )));
        }
        let w = ((x_max - x_min) * px_per_unit).round();
        let h = ((y_max - y_min) * px_per_unit).round();
        if w.is_nan() || h.is_nan() || w < 1.0 || h < 1.0 || w * h > MAX_PIXELS as f64 {
            return Err(RasterError::Frame(format!(
                "{h} x {w} pixels (at most {MAX_PIXELS} pixels, at least 1 x 1)"
            )));
        }
        Ok(Frame {
            x_min,
            y_max,
            pixel: 1.0 / px_per_unit,
            rows: h as usize,
            cols: w as usize,
        })
    }

    fn u(&self, x: f64) -> f64 {
        (x - self.x_min) / self.pixel
    }

    fn v(&self, y: f64) -> f64 {
        (self.y_max - y) / self.pixel
    }
}

/// A row-major float image with its frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub frame: Frame,
    pub data: Vec<f64>,
}

/// Overlap of `[a, b]` with the unit interval `[k, k + 1]`.
fn overlap(a: f64, b: f64, k: usize) -> f64 {
    let k = k as f64;
    (b.min(k + 1.0) - a.max(k)).max(0.0)
}

/// The index range of unit intervals `[k, k + 1]` meeting `[a, b]`, clipped to `0..n`.
fn span(a: f64, b: f64, n: usize) -> std::ops::Range<usize> {
    let lo = a.floor().max(0.0).min(n as f64) as usize;
    let hi = b.ceil().max(0.0).min(n as f64) as usize;
    lo..hi.max(lo)
}

impl Image {
    /// An all-zero image.
    pub fn new(frame: Frame) -> Image {
        Image {
            frame,
            data: vec![0.0; frame.rows * frame.cols],
        }
    }

    pub fn rows(&self) -> usize {
        self.frame.rows
    }

    pub fn cols(&self) -> usize {
        self.frame.cols
    }

    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.frame.cols + c]
    }

    fn paint(&mut self, r: usize, c: usize, value: f64) {
        let px = &mut self.data[r * self.frame.cols + c];
        *px = px.max(value);
    }

    /// Paints the rectangle `[x_min, x_max] x [y_min, y_max]` with exact area coverage.
    pub fn fill_rect(
        &mut self,
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
        value: f64,
    ) -> Result<(), RasterError> {
        let all = [x_min, x_max, y_min, y_max, value];
        if all.iter().any(|v| !v.is_finite()) || x_min > x_max || y_min > y_max {
            return Err(RasterError::Shape(format!(
                "rectangle [{x_min}, {x_max}] x [{y_min}, {y_max}] value {value}"
            )));
        }
        let f = self.frame;
        let (u0, u1) = (f.u(x_min), f.u(x_max));
        let (v0, v1) = (f.v(y_max), f.v(y_min));
        for r in span(v0, v1, f.rows) {
            let oy = overlap(v0, v1, r);
            for c in span(u0, u1, f.cols) {
                let cov = oy * overlap(u0, u1, c);
                if cov > 0.0 {
                    self.paint(r, c, value * cov);
                }
            }
        }
        Ok(())
    }

    /// Paints the disc of centre `(cx, cy)` and `radius` (coverage rule in the module doc).
    pub fn fill_disc(
        &mut self,
        cx: f64,
        cy: f64,
        radius: f64,
        value: f64,
    ) -> Result<(), RasterError> {
        if [cx, cy, radius, value].iter().any(|v| !v.is_finite()) || radius < 0.0 {
            return Err(RasterError::Shape(format!(
                "disc at ({cx}, {cy}) radius {radius} value {value}"
            )));
        }
        let f = self.frame;
        let (uc, vc, rho) = (f.u(cx), f.v(cy), radius / f.pixel);
        let rho2 = rho * rho;
        let n = DISC_SAMPLES;
        for r in span(vc - rho, vc + rho, f.rows) {
            for c in span(uc - rho, uc + rho, f.cols) {
                let (cf, rf) = (c as f64, r as f64);
                let near_u = uc.clamp(cf, cf + 1.0) - uc;
                let near_v = vc.clamp(rf, rf + 1.0) - vc;
                if near_u * near_u + near_v * near_v > rho2 {
                    continue;
                }
                let far_u = (uc - cf).abs().max((cf + 1.0 - uc).abs());
                let far_v = (vc - rf).abs().max((rf + 1.0 - vc).abs());
                let cov = if far_u * far_u + far_v * far_v <= rho2 {
                    1.0
                } else {
                    let mut inside = 0;
                    for i in 0..n {
                        let dv = rf + (i as f64 + 0.5) / n as f64 - vc;
                        for j in 0..n {
                            let du = cf + (j as f64 + 0.5) / n as f64 - uc;
                            if du * du + dv * dv <= rho2 {
                                inside += 1;
                            }
                        }
                    }
                    inside as f64 / (n * n) as f64
                };
                if cov > 0.0 {
                    self.paint(r, c, value * cov);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_frame() -> Frame {
        Frame::covering(-0.4, 0.4, -0.3, 0.3, 1000.0).unwrap()
    }

    #[test]
    fn frame_of_the_paper_box() {
        let f = paper_frame();
        assert_eq!((f.rows, f.cols), (600, 800));
        assert!((f.pixel - 1e-3).abs() < 1e-18);
        assert!(Frame::covering(0.0, 1.0, 0.0, 1.0, -1.0).is_err());
        assert!(Frame::covering(0.0, 1.0, 0.0, 1.0, 1e6).is_err());
    }

    #[test]
    fn rectangles_have_exact_area_coverage_and_orientation() {
        let mut img = Image::new(paper_frame());
        // A block in the top-left corner: x in [-0.4, -0.39], y in [0.2955, 0.3]
        // covers columns 0..10 and rows 0..4 fully, row 4 half.
        img.fill_rect(-0.4, -0.39, 0.2955, 0.3, 1.0).unwrap();
        for c in 0..10 {
            for r in 0..4 {
                assert_eq!(img.get(r, c), 1.0);
            }
            assert!((img.get(4, c) - 0.5).abs() < 1e-9);
            assert_eq!(img.get(5, c), 0.0);
        }
        // Column 10 only catches round-off of the edge at x = -0.39.
        assert!(img.get(0, 10) < 1e-9);
        // Total painted area equals the rectangle's area in pixels.
        let mut img = Image::new(paper_frame());
        let (x0, x1, y0, y1) = (0.01234, 0.0873, -0.2501, 0.1337);
        img.fill_rect(x0, x1, y0, y1, 1.0).unwrap();
        let area: f64 = img.data.iter().sum();
        let want = (x1 - x0) * (y1 - y0) * 1e6;
        assert!((area - want).abs() < 1e-6 * want, "{area} vs {want}");
        // The lowest row of the block is near y0: row index (0.3 - y0) / 1e-3.
        let r = ((0.3 - y0) * 1000.0) as usize;
        let c = ((0.05 + 0.4) * 1000.0) as usize;
        assert!(img.get(r, c) > 0.0 && img.get(r, c) < 1.0 && img.get(r + 1, c) == 0.0);
        // Shapes partly outside are clipped; bad shapes are errors.
        img.fill_rect(0.39, 0.5, -0.5, 0.5, 1.0).unwrap();
        assert_eq!(img.get(599, 799), 1.0);
        assert!(img.fill_rect(0.0, f64::NAN, 0.0, 1.0, 1.0).is_err());
        assert!(img.fill_rect(0.1, 0.0, 0.0, 1.0, 1.0).is_err());
    }

    #[test]
    fn discs_cover_their_area() {
        let f = Frame::covering(0.0, 1.0, 0.0, 1.0, 200.0).unwrap();
        let mut img = Image::new(f);
        let (cx, cy, rad) = (0.4321, 0.5678, 0.123);
        img.fill_disc(cx, cy, rad, 1.0).unwrap();
        let area: f64 = img.data.iter().sum::<f64>() / (200.0 * 200.0);
        let want = std::f64::consts::PI * rad * rad;
        // Boundary pixels are sampled to 1/64 each, errors average out.
        assert!((area - want).abs() < 2e-3 * want, "{area} vs {want}");
        // The centre pixel is full, a pixel outside is empty.
        let (r, c) = (((1.0 - cy) * 200.0) as usize, (cx * 200.0) as usize);
        assert_eq!(img.get(r, c), 1.0);
        assert_eq!(img.get(r, c + 30), 0.0);
        // max-combination: a half-strength rectangle over the whole frame leaves every
        // pixel at the larger of the two (neither the sum nor the last painted).
        let before = img.clone();
        img.fill_rect(0.0, 1.0, 0.0, 1.0, 0.5).unwrap();
        for (after, was) in img.data.iter().zip(&before.data) {
            assert_eq!(*after, was.max(0.5));
        }
        assert_eq!(img.get(r, c), 1.0);
        assert_eq!(img.get(r, c + 30), 0.5);
        assert!(img.fill_disc(0.0, 0.0, -1.0, 1.0).is_err());
    }
}
