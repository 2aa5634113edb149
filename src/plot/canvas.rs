//! An RGB8 canvas and the world-to-pixel [`Viewport`].
//!
//! Every shape is rasterised from an exact distance: pixel (i, j) covers
//! [i, i+1) x [j, j+1) and is sampled at its centre p = (i + 1/2, j + 1/2);
//! its coverage is `clamp(h - d(p) + 1/2, 0, 1)`, where d is the distance to the
//! disc centre (h = r), to the circle (h = w/2, d = |dist - r|) or to a segment
//! (h = w/2). So one formula gives thickness and anti-aliasing, and turning
//! anti-aliasing off just rounds the coverage to 0 or 1. A polyline's segments are
//! merged into one coverage mask (max over segments) before blending, so joints
//! are not painted twice. Pixel y grows downwards; the `Viewport` flips it so
//! world coordinates have y up, as in the paper's figures.

use super::PlotError;

/// An 8-bit RGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const WHITE: Rgb = Rgb(255, 255, 255);
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const GRAY: Rgb = Rgb(128, 128, 128);
    pub const LIGHT_GRAY: Rgb = Rgb(225, 225, 225);
    pub const RED: Rgb = Rgb(214, 39, 40);
    pub const GREEN: Rgb = Rgb(44, 160, 44);
    pub const BLUE: Rgb = Rgb(31, 119, 180);
    pub const CYAN: Rgb = Rgb(0, 190, 220);
    pub const MAGENTA: Rgb = Rgb(220, 0, 200);

    /// `0xRRGGBB` to a colour.
    pub const fn hex(v: u32) -> Rgb {
        Rgb((v >> 16) as u8, (v >> 8) as u8, v as u8)
    }

    /// Linear mix `(1 - t) * self + t * other`, t clamped to [0, 1].
    pub fn mix(self, other: Rgb, t: f64) -> Rgb {
        let t = t.clamp(0.0, 1.0);
        let m = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
        Rgb(m(self.0, other.0), m(self.1, other.1), m(self.2, other.2))
    }
}

/// Largest accepted canvas side, in pixels.
pub const MAX_SIDE: usize = 16384;

/// A rectangle in pixel coordinates (y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelRect {
    pub left: f64,
    pub top: f64,
    pub width: f64,
    pub height: f64,
}

/// Row-major RGB8 pixels, 3 bytes per pixel, no padding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Canvas {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
    antialias: bool,
}

impl Canvas {
    /// A `width` x `height` canvas filled with `background`; anti-aliasing on.
    pub fn new(width: usize, height: usize, background: Rgb) -> Result<Canvas, PlotError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(PlotError::BadSize {
                width,
                height,
                max: MAX_SIDE,
            });
        }
        let mut c = Canvas {
            width,
            height,
            pixels: vec![0; width * height * 3],
            antialias: true,
        };
        c.fill(background);
        Ok(c)
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major RGB bytes, `3 * width * height` of them.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    pub fn get(&self, x: usize, y: usize) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| {
            let i = 3 * (y * self.width + x);
            Rgb(self.pixels[i], self.pixels[i + 1], self.pixels[i + 2])
        })
    }

    /// With anti-aliasing off, every coverage is rounded to 0 or 1.
    pub fn set_antialias(&mut self, on: bool) {
        self.antialias = on;
    }

    pub fn fill(&mut self, c: Rgb) {
        for px in self.pixels.chunks_exact_mut(3) {
            px.copy_from_slice(&[c.0, c.1, c.2]);
        }
    }

    /// Sets one pixel; out-of-canvas coordinates are ignored.
    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        self.blend(x, y, c, 1.0);
    }

    /// `pixel = (1 - alpha) * pixel + alpha * c`; out-of-canvas coordinates are ignored.
    pub fn blend(&mut self, x: i64, y: i64, c: Rgb, alpha: f64) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        let a = if self.antialias {
            alpha.clamp(0.0, 1.0)
        } else if alpha >= 0.5 {
            1.0
        } else {
            0.0
        };
        self.mix_at(x, y, c, a);
    }

    /// `pixel = (1 - a) * pixel + a * c` at an in-canvas pixel, `a` as given.
    fn mix_at(&mut self, x: i64, y: i64, c: Rgb, a: f64) {
        if a <= 0.0 || x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        let i = 3 * (y as usize * self.width + x as usize);
        let old = Rgb(self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]);
        let new = old.mix(c, a);
        self.pixels[i..i + 3].copy_from_slice(&[new.0, new.1, new.2]);
    }

    /// Fills pixels x..x+w, y..y+h (clipped).
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Rgb) {
        let (x0, x1) = (x.max(0), (x + w).min(self.width as i64));
        let (y0, y1) = (y.max(0), (y + h).min(self.height as i64));
        for yy in y0..y1 {
            let row = 3 * yy as usize * self.width;
            for xx in x0..x1 {
                let i = row + 3 * xx as usize;
                self.pixels[i..i + 3].copy_from_slice(&[c.0, c.1, c.2]);
            }
        }
    }

    /// A rectangle outline `t` pixels thick, drawn inside x..x+w, y..y+h.
    pub fn stroke_rect(&mut self, x: i64, y: i64, w: i64, h: i64, t: i64, c: Rgb) {
        let t = t.max(1).min(w).min(h);
        self.fill_rect(x, y, w, t, c);
        self.fill_rect(x, y + h - t, w, t, c);
        self.fill_rect(x, y, t, h, c);
        self.fill_rect(x + w - t, y, t, h, c);
    }

    /// Filled disc of radius `r` centred at pixel coordinates (cx, cy).
    pub fn fill_circle(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        self.paint(cx - r, cy - r, cx + r, cy + r, c, |x, y| {
            r - (x - cx).hypot(y - cy)
        });
    }

    /// Circle outline of radius `r` and line width `w`.
    pub fn stroke_circle(&mut self, cx: f64, cy: f64, r: f64, w: f64, c: Rgb) {
        let e = r + w / 2.0;
        self.paint(cx - e, cy - e, cx + e, cy + e, c, |x, y| {
            w / 2.0 - ((x - cx).hypot(y - cy) - r).abs()
        });
    }

    /// Paints `c` with coverage `clamp(h(p) + 1/2, 0, 1)` over the pixels meeting
    /// the box [x0, x1] x [y0, y1], where `h` is a signed distance to the edge.
    fn paint(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb, h: impl Fn(f64, f64) -> f64) {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let (i0, i1) = self.clip_span(x0, x1, self.width);
        let (j0, j1) = self.clip_span(y0, y1, self.height);
        for j in j0..j1 {
            for i in i0..i1 {
                let cov = h(i as f64 + 0.5, j as f64 + 0.5) + 0.5;
                self.blend(i as i64, j as i64, c, cov);
            }
        }
    }

    /// Pixel indices whose cells meet [a - 1, b + 1], clipped to 0..n.
    fn clip_span(&self, a: f64, b: f64, n: usize) -> (usize, usize) {
        let lo = (a - 1.0).floor().clamp(0.0, n as f64) as usize;
        let hi = (b + 1.0).ceil().clamp(0.0, n as f64) as usize;
        (lo, hi.max(lo))
    }

    /// A segment of width `w` (>= 1 recommended) with round caps.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, w: f64, c: Rgb) {
        self.stroke(&[[x0, y0, x1, y1]], w, c);
    }

    /// Connected segments through `pts`, joints rounded.
    pub fn polyline(&mut self, pts: &[(f64, f64)], w: f64, c: Rgb) {
        let segs: Vec<[f64; 4]> = pts
            .windows(2)
            .map(|p| [p[0].0, p[0].1, p[1].0, p[1].1])
            .collect();
        self.stroke(&segs, w, c);
    }

    /// A polyline drawn as dashes `dash` pixels long separated by `gap` pixels,
    /// the pattern running on continuously across vertices. Dashes have round
    /// caps, so each inks `dash + w` pixels of line.
    pub fn dashed_polyline(&mut self, pts: &[(f64, f64)], w: f64, dash: f64, gap: f64, c: Rgb) {
        if !(dash > 0.0 && gap >= 0.0) {
            return self.polyline(pts, w, c);
        }
        let period = dash + gap;
        let mut segs = Vec::new();
        let mut phase = 0.0; // distance already travelled along the pattern
        for p in pts.windows(2) {
            let (ax, ay, bx, by) = (p[0].0, p[0].1, p[1].0, p[1].1);
            let len = (bx - ax).hypot(by - ay);
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let mut s = 0.0;
            while s < len {
                let pos = phase % period;
                let (on, left) = if pos < dash {
                    (true, dash - pos)
                } else {
                    (false, period - pos)
                };
                let e = (s + left).min(len);
                if on {
                    let (t0, t1) = (s / len, e / len);
                    segs.push([
                        ax + (bx - ax) * t0,
                        ay + (by - ay) * t0,
                        ax + (bx - ax) * t1,
                        ay + (by - ay) * t1,
                    ]);
                }
                phase += e - s;
                s = e;
            }
        }
        self.stroke(&segs, w, c);
    }

    /// Strokes segments `[x0, y0, x1, y1]` through one coverage mask: per pixel
    /// the max over segments of `clamp(w/2 - dist(p, segment) + 1/2, 0, 1)`.
    fn stroke(&mut self, segs: &[[f64; 4]], w: f64, c: Rgb) {
        let h = w.max(0.0) / 2.0;
        let ok: Vec<&[f64; 4]> = segs
            .iter()
            .filter(|s| s.iter().all(|v| v.is_finite()))
            .collect();
        if ok.is_empty() {
            return;
        }
        let fold = |f: fn(f64, f64) -> f64, init: f64, a: usize, b: usize| {
            ok.iter().fold(init, |m, s| f(m, f(s[a], s[b])))
        };
        let (i0, i1) = self.clip_span(
            fold(f64::min, f64::INFINITY, 0, 2) - h,
            fold(f64::max, f64::NEG_INFINITY, 0, 2) + h,
            self.width,
        );
        let (j0, j1) = self.clip_span(
            fold(f64::min, f64::INFINITY, 1, 3) - h,
            fold(f64::max, f64::NEG_INFINITY, 1, 3) + h,
            self.height,
        );
        let bw = i1 - i0;
        let mut mask = vec![0f32; bw * (j1 - j0)];
        for s in ok {
            let (si0, si1) = self.clip_span(s[0].min(s[2]) - h, s[0].max(s[2]) + h, self.width);
            let (sj0, sj1) = self.clip_span(s[1].min(s[3]) - h, s[1].max(s[3]) + h, self.height);
            let (dx, dy) = (s[2] - s[0], s[3] - s[1]);
            let len2 = dx * dx + dy * dy;
            for j in sj0..sj1 {
                for i in si0..si1 {
                    let (px, py) = (i as f64 + 0.5 - s[0], j as f64 + 0.5 - s[1]);
                    let t = if len2 > 0.0 {
                        ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let d = (px - t * dx).hypot(py - t * dy);
                    let cov = (h - d + 0.5).clamp(0.0, 1.0) as f32;
                    let m = &mut mask[(j - j0) * bw + (i - i0)];
                    *m = m.max(cov);
                }
            }
        }
        for (k, &m) in mask.iter().enumerate() {
            if m > 0.0 {
                self.blend((i0 + k % bw) as i64, (j0 + k / bw) as i64, c, m as f64);
            }
        }
    }

    /// Fills the polygon through `pts` (closed, even-odd rule) with `c` at opacity
    /// `alpha`: `pixel = (1 - alpha * cov) * pixel + alpha * cov * c`, where `cov` is
    /// the fraction of a 4 x 4 grid of samples in the pixel that fall inside (rounded
    /// to 0 or 1 with anti-aliasing off, so a translucent fill stays translucent).
    /// Non-finite vertices make it draw nothing.
    pub fn fill_polygon(&mut self, pts: &[(f64, f64)], c: Rgb, alpha: f64) {
        const SUB: usize = 4;
        if pts.len() < 3 || !pts.iter().all(|p| p.0.is_finite() && p.1.is_finite()) {
            return;
        }
        let fold = |f: fn(f64, f64) -> f64, init: f64, y: bool| {
            pts.iter()
                .fold(init, |m, p| f(m, if y { p.1 } else { p.0 }))
        };
        let (i0, i1) = self.clip_span(
            fold(f64::min, f64::INFINITY, false),
            fold(f64::max, f64::NEG_INFINITY, false),
            self.width,
        );
        let (j0, j1) = self.clip_span(
            fold(f64::min, f64::INFINITY, true),
            fold(f64::max, f64::NEG_INFINITY, true),
            self.height,
        );
        let bw = i1 - i0;
        let mut counts = vec![0u8; bw];
        let mut xs: Vec<f64> = Vec::new();
        for j in j0..j1 {
            counts.iter_mut().for_each(|c| *c = 0);
            for sj in 0..SUB {
                let y = j as f64 + (sj as f64 + 0.5) / SUB as f64;
                xs.clear();
                for (k, &(ax, ay)) in pts.iter().enumerate() {
                    let (bx, by) = pts[(k + 1) % pts.len()];
                    if (ay <= y) != (by <= y) {
                        xs.push(ax + (y - ay) / (by - ay) * (bx - ax));
                    }
                }
                xs.sort_by(f64::total_cmp);
                for span in xs.chunks_exact(2) {
                    // Samples at i + (si + 1/2) / SUB in [span[0], span[1]).
                    let first = ((span[0] * SUB as f64 - 0.5).ceil().max(0.0)) as usize;
                    let end = ((span[1] * SUB as f64 - 0.5).ceil().max(0.0)) as usize;
                    for s in first.max(i0 * SUB)..end.min(i1 * SUB) {
                        counts[s / SUB - i0] += 1;
                    }
                }
            }
            for (k, &n) in counts.iter().enumerate() {
                let mut cov = n as f64 / (SUB * SUB) as f64;
                if !self.antialias {
                    cov = if cov >= 0.5 { 1.0 } else { 0.0 };
                }
                self.mix_at((i0 + k) as i64, j as i64, c, alpha.clamp(0.0, 1.0) * cov);
            }
        }
    }

    /// Copies `src` with its top-left corner at (x, y), clipped.
    pub fn blit(&mut self, src: &Canvas, x: i64, y: i64) {
        for sy in 0..src.height {
            let ty = y + sy as i64;
            if ty < 0 || ty >= self.height as i64 {
                continue;
            }
            let sx0 = (-x).max(0) as usize;
            let sx1 = ((self.width as i64 - x).min(src.width as i64)).max(0) as usize;
            if sx0 >= sx1 {
                return;
            }
            let s = 3 * (sy * src.width + sx0);
            let t = 3 * (ty as usize * self.width + (x + sx0 as i64) as usize);
            let n = 3 * (sx1 - sx0);
            self.pixels[t..t + n].copy_from_slice(&src.pixels[s..s + n]);
        }
    }

    /// The sub-canvas x..x+w, y..y+h (clipped to this canvas; at least 1x1).
    pub fn crop(&self, x: i64, y: i64, w: usize, h: usize) -> Result<Canvas, PlotError> {
        let mut out = Canvas::new(w, h, Rgb::WHITE)?;
        out.antialias = self.antialias;
        out.blit(self, -x, -y);
        Ok(out)
    }

    /// Colours every pixel of the viewport's rectangle by `f(x, y)` evaluated at
    /// the world coordinates of the pixel centre (for cost fields, obstacle maps).
    pub fn shade(&mut self, vp: &Viewport, mut f: impl FnMut(f64, f64) -> Rgb) {
        let r = vp.rect;
        let (i0, i1) = (
            r.left.max(0.0) as usize,
            ((r.left + r.width).min(self.width as f64)).max(0.0) as usize,
        );
        let (j0, j1) = (
            r.top.max(0.0) as usize,
            ((r.top + r.height).min(self.height as f64)).max(0.0) as usize,
        );
        for j in j0..j1 {
            for i in i0..i1 {
                let (x, y) = vp.to_world(i as f64 + 0.5, j as f64 + 0.5);
                let c = f(x, y);
                let k = 3 * (j * self.width + i);
                self.pixels[k..k + 3].copy_from_slice(&[c.0, c.1, c.2]);
            }
        }
    }
}

/// Maps world [x_min, x_max] x [y_min, y_max] (y up) onto a pixel rectangle:
/// `px = left + (x - x_min) / (x_max - x_min) * width`,
/// `py = top + height - (y - y_min) / (y_max - y_min) * height`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewport {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
    pub rect: PixelRect,
}

impl Viewport {
    pub fn new(x: (f64, f64), y: (f64, f64), rect: PixelRect) -> Result<Viewport, PlotError> {
        let check = |axis, (a, b): (f64, f64)| {
            if a.is_finite() && b.is_finite() && a < b {
                Ok(())
            } else {
                Err(PlotError::BadRange {
                    axis,
                    min: a,
                    max: b,
                })
            }
        };
        check("x", x)?;
        check("y", y)?;
        check("pixel width", (0.0, rect.width))?;
        check("pixel height", (0.0, rect.height))?;
        Ok(Viewport {
            x_min: x.0,
            x_max: x.1,
            y_min: y.0,
            y_max: y.1,
            rect,
        })
    }

    /// Like [`Viewport::new`] but with equal scale on both axes (circles stay
    /// round), the world box centred in `rect`.
    pub fn fit(x: (f64, f64), y: (f64, f64), rect: PixelRect) -> Result<Viewport, PlotError> {
        let full = Viewport::new(x, y, rect)?;
        let s = (rect.width / (x.1 - x.0)).min(rect.height / (y.1 - y.0));
        let (w, h) = (s * (x.1 - x.0), s * (y.1 - y.0));
        let r = PixelRect {
            left: rect.left + (rect.width - w) / 2.0,
            top: rect.top + (rect.height - h) / 2.0,
            width: w,
            height: h,
        };
        Ok(Viewport { rect: r, ..full })
    }

    /// Pixels per world unit along x and y.
    pub fn scale(&self) -> (f64, f64) {
        (
            self.rect.width / (self.x_max - self.x_min),
            self.rect.height / (self.y_max - self.y_min),
        )
    }

    pub fn to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let (sx, sy) = self.scale();
        (
            self.rect.left + (x - self.x_min) * sx,
            self.rect.top + self.rect.height - (y - self.y_min) * sy,
        )
    }

    pub fn to_world(&self, px: f64, py: f64) -> (f64, f64) {
        let (sx, sy) = self.scale();
        (
            self.x_min + (px - self.rect.left) / sx,
            self.y_min + (self.rect.top + self.rect.height - py) / sy,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sum over pixels of "how much of `c`" each holds, assuming a white background.
    fn ink(cv: &Canvas) -> f64 {
        cv.pixels()
            .iter()
            .map(|&b| (255 - b) as f64 / 255.0)
            .sum::<f64>()
            / 3.0
    }

    #[test]
    fn disc_and_line_areas_match_geometry() {
        let mut cv = Canvas::new(100, 100, Rgb::WHITE).unwrap();
        cv.fill_circle(50.3, 49.7, 20.0, Rgb::BLACK);
        let area = std::f64::consts::PI * 400.0;
        assert!(
            (ink(&cv) - area).abs() / area < 0.01,
            "disc ink {} vs {}",
            ink(&cv),
            area
        );

        let mut cv = Canvas::new(100, 100, Rgb::WHITE).unwrap();
        cv.line(10.0, 20.0, 90.0, 80.0, 3.0, Rgb::BLACK);
        // length 100, width 3, plus two half-disc caps.
        let area = 100.0 * 3.0 + std::f64::consts::PI * 2.25;
        assert!(
            (ink(&cv) - area).abs() / area < 0.02,
            "line ink {} vs {}",
            ink(&cv),
            area
        );
    }

    #[test]
    fn polyline_joints_are_not_painted_twice_and_aa_off_is_binary() {
        let mut cv = Canvas::new(60, 60, Rgb::WHITE).unwrap();
        cv.set_antialias(false);
        cv.polyline(&[(5.0, 5.0), (30.0, 40.0), (55.0, 5.0)], 4.0, Rgb::RED);
        assert!(cv
            .pixels()
            .chunks(3)
            .all(|p| p == [255, 255, 255] || p == [214, 39, 40]));
        assert_eq!(cv.get(30, 39), Some(Rgb::RED));
        let mut half = Canvas::new(60, 60, Rgb::WHITE).unwrap();
        half.polyline(&[(5.0, 30.5), (30.0, 30.5), (55.0, 30.5)], 1.0, Rgb::BLACK);
        // A 1-px line centred on a pixel row covers exactly that row, joint included.
        assert_eq!(half.get(30, 30), Some(Rgb::BLACK));
        assert_eq!(half.get(30, 29), Some(Rgb::WHITE));
        // Width 2: the rows beside are half covered (grey 128), also at the joint,
        // where blending both segments separately would give 64.
        let mut two = Canvas::new(60, 60, Rgb::WHITE).unwrap();
        two.polyline(&[(5.0, 30.5), (30.0, 30.5), (55.0, 30.5)], 2.0, Rgb::BLACK);
        assert_eq!(two.get(20, 29), Some(Rgb(128, 128, 128)));
        assert_eq!(two.get(30, 29), Some(Rgb(128, 128, 128)));
    }

    #[test]
    fn dashes_cover_the_dash_fraction() {
        let mut solid = Canvas::new(220, 20, Rgb::WHITE).unwrap();
        solid.set_antialias(false);
        solid.polyline(
            &[(10.0, 10.0), (110.0, 10.0), (210.0, 10.0)],
            2.0,
            Rgb::BLACK,
        );
        let mut dashed = Canvas::new(220, 20, Rgb::WHITE).unwrap();
        dashed.set_antialias(false);
        dashed.dashed_polyline(
            &[(10.0, 10.0), (110.0, 10.0), (210.0, 10.0)],
            2.0,
            6.0,
            4.0,
            Rgb::BLACK,
        );
        let ratio = ink(&dashed) / ink(&solid);
        // Dashes have round caps, so each 6 px dash inks 6 + w = 8 px of every 10.
        assert!((ratio - 0.8).abs() < 0.03, "dash ratio {ratio}");
    }

    #[test]
    fn polygon_fill_covers_its_area_at_its_opacity() {
        let mut cv = Canvas::new(100, 100, Rgb::WHITE).unwrap();
        // A triangle of area 0.5 * 80 * 60 = 2400 and a square hole-free quad.
        cv.fill_polygon(&[(10.3, 20.0), (90.3, 20.0), (50.0, 80.0)], Rgb::BLACK, 1.0);
        assert!(
            (ink(&cv) - 2400.0).abs() / 2400.0 < 0.01,
            "ink {}",
            ink(&cv)
        );
        assert_eq!(cv.get(50, 40), Some(Rgb::BLACK));
        assert_eq!(cv.get(50, 90), Some(Rgb::WHITE));
        // Opacity 0.25: a quarter of the way to the colour, inside only.
        let mut cv = Canvas::new(40, 40, Rgb::WHITE).unwrap();
        cv.fill_polygon(
            &[(10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)],
            Rgb::BLACK,
            0.25,
        );
        assert_eq!(cv.get(20, 20), Some(Rgb(191, 191, 191)));
        assert_eq!(cv.get(9, 20), Some(Rgb::WHITE));
        assert_eq!(cv.get(30, 20), Some(Rgb::WHITE));
        assert!((ink(&cv) - 0.25 * 400.0).abs() < 1.0, "ink {}", ink(&cv));
        // Anti-aliasing off rounds the coverage, not the opacity.
        let mut cv = Canvas::new(40, 40, Rgb::WHITE).unwrap();
        cv.set_antialias(false);
        cv.fill_polygon(
            &[(10.4, 10.0), (30.0, 10.0), (30.0, 30.0)],
            Rgb::BLACK,
            0.25,
        );
        assert!(cv
            .pixels()
            .chunks(3)
            .all(|p| p == [255; 3] || p == [191; 3]));
        // Degenerate input draws nothing.
        let before = cv.clone();
        cv.fill_polygon(&[(1.0, 1.0), (f64::NAN, 3.0), (5.0, 5.0)], Rgb::BLACK, 1.0);
        cv.fill_polygon(&[(1.0, 1.0), (3.0, 3.0)], Rgb::BLACK, 1.0);
        assert_eq!(cv, before);
    }

    #[test]
    fn viewport_maps_corners_and_round_trips() {
        let r = PixelRect {
            left: 10.0,
            top: 20.0,
            width: 200.0,
            height: 100.0,
        };
        let vp = Viewport::new((0.0, 2.0), (-1.0, 1.0), r).unwrap();
        assert_eq!(vp.to_pixel(0.0, -1.0), (10.0, 120.0));
        assert_eq!(vp.to_pixel(2.0, 1.0), (210.0, 20.0));
        let (x, y) = vp.to_world(vp.to_pixel(0.7, 0.3).0, vp.to_pixel(0.7, 0.3).1);
        assert!((x - 0.7).abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
        let fit = Viewport::fit((0.0, 2.0), (-1.0, 1.0), r).unwrap();
        assert_eq!(fit.scale(), (50.0, 50.0));
        assert_eq!(fit.to_pixel(1.0, 0.0), (110.0, 70.0));
        assert!(Viewport::new((1.0, 1.0), (0.0, 1.0), r).is_err());
        assert!(Viewport::new((0.0, f64::NAN), (0.0, 1.0), r).is_err());
        assert!(Canvas::new(0, 5, Rgb::WHITE).is_err());
    }

    #[test]
    fn blit_crop_and_shade_place_pixels() {
        let mut src = Canvas::new(3, 2, Rgb::BLUE).unwrap();
        src.set(2, 1, Rgb::RED);
        let mut dst = Canvas::new(10, 10, Rgb::WHITE).unwrap();
        dst.blit(&src, 8, 8);
        assert_eq!(dst.get(8, 8), Some(Rgb::BLUE));
        assert_eq!(dst.get(9, 9), Some(Rgb::BLUE));
        assert_eq!(dst.crop(7, 7, 3, 3).unwrap().get(1, 1), Some(Rgb::BLUE));
        let r = PixelRect {
            left: 0.0,
            top: 0.0,
            width: 10.0,
            height: 10.0,
        };
        let vp = Viewport::new((0.0, 1.0), (0.0, 1.0), r).unwrap();
        dst.shade(&vp, |x, y| {
            if x < 0.5 && y > 0.5 {
                Rgb::BLACK
            } else {
                Rgb::WHITE
            }
        });
        assert_eq!(dst.get(0, 0), Some(Rgb::BLACK)); // top-left pixel is world (0.05, 0.95)
        assert_eq!(dst.get(0, 9), Some(Rgb::WHITE));
    }
}
