//! Text in DejaVu Sans, the open font bundled in `assets/fonts/` (licence beside
//! it) and embedded in the binary, rasterised with `ab_glyph`.
//!
//! Figures need proportional text that can show the paper's symbols (λ, φ, ξ),
//! measured so that layout can centre and wrap it; they do not need shaping, so
//! this is a single-line, left-to-right layout:
//!
//! - sizes are in pixels per em, as in CSS and FreeType (`font-size: 12px`);
//! - the pen advances by each glyph's `hmtx` advance at that size, unrounded,
//!   plus the font's `kern` pair adjustment, so a line is as wide as the font
//!   designs it (a test checks widths against FreeType and HarfBuzz through
//!   Pillow, within a pixel);
//! - each glyph is drawn with its origin at the whole pixel nearest the pen, so a
//!   letter has the same pixels wherever it is drawn; outlines are not hinted
//!   (ab_glyph has no hinter), so stems are anti-aliased over two pixels at small
//!   sizes, which is why figure text is 11 px or larger;
//! - no ligatures, no GPOS-only kerning, no bidirectional text; combining marks
//!   overlay the letter before them as the font places them; control characters
//!   are skipped, and characters the font lacks draw as its missing-glyph box.
//!
//! Coverage is clamped to [0, 1] and merged over the glyphs of a line (max) before
//! blending, like the strokes in [`super::canvas`], so touching glyphs do not
//! darken where their edge pixels overlap. Everything is a pure function of the
//! text, the size and the position: the same call gives the same pixels.

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, GlyphId, OutlinedGlyph, PxScale};

use super::canvas::{Canvas, Rgb};

/// DejaVu Sans 2.37, unmodified (assets/fonts/LICENSE).
const FONT_DATA: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The font file's name, for references that open the same file.
pub const FONT_FILE: &str = "assets/fonts/DejaVuSans.ttf";

/// Smallest and largest text size drawn, in pixels per em; sizes outside are clamped.
pub const MIN_PX: f64 = 1.0;
pub const MAX_PX: f64 = 512.0;

/// Pixels per em of text scale 1 in the integer-scale calls ([`Canvas::text`],
/// `with_caption`): scale k is `k * SCALE_PX`.
pub const SCALE_PX: f64 = 12.0;

/// The parsed font with the few numbers layout needs, parsed once.
struct Face {
    font: FontRef<'static>,
    units_per_em: f64,
    ascent: f64,
    descent: f64,
    cap_height: f64,
    x_height: f64,
}

fn face() -> Option<&'static Face> {
    static FACE: OnceLock<Option<Face>> = OnceLock::new();
    FACE.get_or_init(|| {
        let font = FontRef::try_from_slice(FONT_DATA).ok()?;
        let units_per_em = font.units_per_em()? as f64;
        // Outline bounds are (x_min, y_max) .. (x_max, y_min) in font units, y up.
        let top = |c: char| {
            font.outline(font.glyph_id(c))
                .map(|o| o.bounds.min.y as f64)
        };
        Some(Face {
            units_per_em,
            ascent: font.ascent_unscaled() as f64,
            descent: -font.descent_unscaled() as f64,
            cap_height: top('H')?,
            x_height: top('x')?,
            font,
        })
    })
    .as_ref()
}

/// `px` clamped to [MIN_PX, MAX_PX]; `None` when it is not a number.
fn size(px: f64) -> Option<f64> {
    (!px.is_nan()).then(|| px.clamp(MIN_PX, MAX_PX))
}

/// The size of integer text `scale` (0 counts as 1): `scale * SCALE_PX`, clamped.
pub fn scale_px(scale: usize) -> f64 {
    (scale.max(1) as f64 * SCALE_PX).min(MAX_PX)
}

/// Vertical metrics of a line of text, in pixels: `ascent` above the baseline
/// and `descent` below it are the font's `hhea` values (room for accents above
/// capitals and for descenders); capitals and digits reach `cap_height`, lower
/// case `x_height` above the baseline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineMetrics {
    pub ascent: f64,
    pub descent: f64,
    pub cap_height: f64,
    pub x_height: f64,
}

impl LineMetrics {
    /// The height of a line box, `ascent + descent`.
    pub fn height(&self) -> f64 {
        self.ascent + self.descent
    }
}

/// The line metrics at `px` pixels per em (all zero if `px` is NaN).
pub fn metrics(px: f64) -> LineMetrics {
    let zero = LineMetrics {
        ascent: 0.0,
        descent: 0.0,
        cap_height: 0.0,
        x_height: 0.0,
    };
    let (Some(f), Some(px)) = (face(), size(px)) else {
        return zero;
    };
    let k = px / f.units_per_em;
    LineMetrics {
        ascent: f.ascent * k,
        descent: f.descent * k,
        cap_height: f.cap_height * k,
        x_height: f.x_height * k,
    }
}

/// The glyphs of `s` with their origins in whole pixels from the line's start,
/// and the line's advance width in pixels.
fn layout(f: &Face, s: &str, px: f64) -> (Vec<(GlyphId, i64)>, f64) {
    let k = px / f.units_per_em;
    let (mut pen, mut prev) = (0.0f64, None);
    let mut glyphs = Vec::with_capacity(s.len());
    for ch in s.chars().filter(|c| !c.is_control()) {
        let id = f.font.glyph_id(ch);
        if let Some(p) = prev {
            pen += f.font.kern_unscaled(p, id) as f64 * k;
        }
        glyphs.push((id, pen.round() as i64));
        pen += f.font.h_advance_unscaled(id) as f64 * k;
        prev = Some(id);
    }
    (glyphs, pen)
}

/// The advance width of `s` at `px` pixels per em, in pixels: where the next
/// character would start. Ink may reach a pixel or so beyond either end.
pub fn text_width(s: &str, px: f64) -> f64 {
    match (face(), size(px)) {
        (Some(f), Some(px)) => layout(f, s, px).1,
        _ => 0.0,
    }
}

/// Text origins are clamped to this many pixels either side of the canvas, far
/// beyond anything visible, so pixel arithmetic cannot overflow.
const FAR: f64 = (1u64 << 40) as f64;

impl Canvas {
    /// Draws `s` at integer `scale` ([`scale_px`]: 12 px per em at scale 1) with
    /// the top-left corner of its line box (height `metrics(px).height()`) at (x, y).
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: usize, c: Rgb) {
        let px = scale_px(scale);
        let baseline = y as f64 + metrics(px).ascent;
        self.text_px(x as f64, baseline, s, px, c);
    }

    /// Draws `s` at `px` pixels per em from (x, y) on its baseline, both rounded
    /// to whole pixels; text off the canvas is clipped.
    pub fn text_px(&mut self, x: f64, y: f64, s: &str, px: f64, c: Rgb) {
        self.draw_text(x, y, s, px, c, false);
    }

    /// Draws `s` rotated a quarter turn counter-clockwise, reading upwards from
    /// (x, y): the baseline runs up the column x, the glyphs' tops point left.
    pub fn text_up_px(&mut self, x: f64, y: f64, s: &str, px: f64, c: Rgb) {
        self.draw_text(x, y, s, px, c, true);
    }

    fn draw_text(&mut self, x: f64, y: f64, s: &str, px: f64, c: Rgb, up: bool) {
        let (Some(f), Some(px)) = (face(), size(px)) else {
            return;
        };
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let (ox, oy) = (
            x.round().clamp(-FAR, FAR) as i64,
            y.round().clamp(-FAR, FAR) as i64,
        );
        let (w, h) = (self.width() as i64, self.height() as i64);
        // The text's frame: u along the baseline from the origin, v down from it.
        // Upright, canvas (X, Y) = (ox + u, oy + v); rotated, (ox + v, oy - u).
        // [u0, u1) x [v0, v1) is the part of that frame the canvas shows.
        let (u0, u1, v0, v1) = if up {
            (oy - h + 1, oy + 1, -ox, w - ox)
        } else {
            (-ox, w - ox, -oy, h - oy)
        };
        let scale = PxScale::from((px * (f.ascent + f.descent) / f.units_per_em) as f32);
        let reach = 3 * px.ceil() as i64; // no glyph's ink is this far from its origin
        let (glyphs, _) = layout(f, s, px);
        let outlined: Vec<OutlinedGlyph> = glyphs
            .iter()
            .filter(|&&(_, gx)| gx + reach >= u0 && gx - reach < u1)
            .filter_map(|&(id, gx)| {
                f.font
                    .outline_glyph(id.with_scale_and_position(scale, point(gx as f32, 0.0)))
            })
            .collect();
        // The mask covers the glyphs' pixel bounds within the visible part.
        let (mut b0, mut b1) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for g in &outlined {
            let r = g.px_bounds();
            b0 = (b0.0.min(r.min.x as i64), b0.1.min(r.min.y as i64));
            b1 = (b1.0.max(r.max.x as i64), b1.1.max(r.max.y as i64));
        }
        let (mu0, mu1) = (b0.0.max(u0), b1.0.min(u1));
        let (mv0, mv1) = (b0.1.max(v0), b1.1.min(v1));
        if mu0 >= mu1 || mv0 >= mv1 {
            return;
        }
        let mw = (mu1 - mu0) as usize;
        let mut mask = vec![0f32; mw * (mv1 - mv0) as usize];
        for g in &outlined {
            let r = g.px_bounds();
            let (gx, gy) = (r.min.x as i64, r.min.y as i64);
            g.draw(|i, j, cov| {
                let (u, v) = (gx + i as i64, gy + j as i64);
                if (mu0..mu1).contains(&u) && (mv0..mv1).contains(&v) {
                    let m = &mut mask[(v - mv0) as usize * mw + (u - mu0) as usize];
                    *m = m.max(cov.clamp(0.0, 1.0));
                }
            });
        }
        for (k, &m) in mask.iter().enumerate() {
            if m > 0.0 {
                let (u, v) = (mu0 + (k % mw) as i64, mv0 + (k / mw) as i64);
                let (cx, cy) = if up {
                    (ox + v, oy - u)
                } else {
                    (ox + u, oy + v)
                };
                self.blend(cx, cy, c, m as f64);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Per pixel darkness (0 white .. 1 black) of a white canvas after drawing.
    fn ink(cv: &Canvas) -> Vec<f64> {
        cv.pixels()
            .chunks(3)
            .map(|p| 1.0 - p[0] as f64 / 255.0)
            .collect()
    }

    /// The box [x0, x1) x [y0, y1) of pixels darker than white, if any.
    fn ink_box(cv: &Canvas) -> Option<(usize, usize, usize, usize)> {
        let w = cv.width();
        let inked: Vec<usize> = (0..w * cv.height())
            .filter(|&k| cv.pixels()[3 * k] < 255)
            .collect();
        let xs = inked.iter().map(|k| k % w);
        let ys = inked.iter().map(|k| k / w);
        Some((
            xs.clone().min()?,
            xs.max()? + 1,
            ys.clone().min()?,
            ys.max()? + 1,
        ))
    }

    fn drawn(s: &str, px: f64) -> Canvas {
        let mut cv = Canvas::new(200, 60, Rgb::WHITE).unwrap();
        cv.text_px(10.0, 40.0, s, px, Rgb::BLACK);
        cv
    }

    #[test]
    fn the_bundled_font_parses_and_has_sane_metrics() {
        let f = face().expect("the embedded DejaVu Sans parses");
        // DejaVu Sans: 2048 units per em, hhea ascender 1901, descender -483,
        // H and x 1493 and 1120 units tall.
        assert_eq!(f.units_per_em, 2048.0);
        assert_eq!((f.ascent, f.descent), (1901.0, 483.0));
        assert_eq!((f.cap_height, f.x_height), (1493.0, 1120.0));
        let m = metrics(2048.0 / 4.0);
        assert_eq!(m.ascent, 1901.0 / 4.0);
        assert_eq!(metrics(f64::NAN).height(), 0.0);
        assert_eq!(scale_px(0), 12.0);
        assert_eq!(scale_px(2), 24.0);
        assert_eq!(scale_px(usize::MAX), MAX_PX);
    }

    #[test]
    fn greek_comes_from_the_font_not_the_missing_glyph_box() {
        let greek = drawn("λ φ ξ", 24.0);
        let unknown = drawn("???", 24.0);
        let missing = drawn("漢字か", 24.0); // not in the font: three missing-glyph boxes
        let total = |cv: &Canvas| ink(cv).iter().sum::<f64>();
        assert!(total(&greek) > 40.0, "too little ink: {}", total(&greek));
        assert_ne!(greek, unknown);
        assert_ne!(greek, missing);
        // Each Greek letter is its own glyph: distinct ids, none the missing glyph 0.
        let f = face().unwrap();
        let ids: Vec<GlyphId> = "λφξπ".chars().map(|c| f.font.glyph_id(c)).collect();
        assert!(ids.iter().all(|id| id.0 != 0), "{ids:?}");
        let distinct: std::collections::BTreeSet<u16> = ids.iter().map(|id| id.0).collect();
        assert_eq!(distinct.len(), 4);
        assert!("漢字か".chars().all(|c| f.font.glyph_id(c).0 == 0));
        // phi descends below the baseline (y = 40) and rises above lambda's x-height.
        let (_, _, y0, y1) = ink_box(&drawn("φ", 24.0)).unwrap();
        assert!(y1 > 43 && y0 <= 40 - 12, "phi spans rows {y0}..{y1}");
    }

    #[test]
    fn ink_stays_near_the_measured_box_and_rotation_is_exact() {
        let s = "Loss=0.25 (k<3) λ";
        for px in [11.0, 14.0, 30.0] {
            let m = metrics(px);
            let w = text_width(s, px);
            let mut cv = Canvas::new(400, 80, Rgb::WHITE).unwrap();
            cv.text_px(5.0, 50.0, s, px, Rgb::BLACK);
            let (x0, x1, y0, y1) = ink_box(&cv).unwrap();
            // Side bearings are small: ink starts within a pixel or two of x = 5
            // and ends within two of the advance width.
            assert!((4..=8).contains(&x0), "{px}: ink starts at {x0}");
            assert!(
                (x1 as f64 - (5.0 + w)).abs() <= 2.0,
                "{px}: ink ends at {x1}, width {w}"
            );
            assert!(y0 as f64 >= 50.0 - m.ascent - 1.0 && y1 as f64 <= 50.0 + m.descent + 1.0);
            // Rotated a quarter turn, the same pixels: (x, y) -> (y', 399 - x')
            let mut up = Canvas::new(80, 400, Rgb::WHITE).unwrap();
            up.text_up_px(50.0, 394.0, s, px, Rgb::BLACK);
            for y in 0..80 {
                for x in 0..400 {
                    // upright (5 + u, 50 + v) is rotated (50 + v, 394 - u)
                    let rot = up.get(y, 394 + 5 - x);
                    assert_eq!(rot, cv.get(x, y), "{px}: ({x}, {y})");
                }
            }
        }
        // Scale 1 is 12 px with the line box's top at y.
        let mut a = Canvas::new(100, 30, Rgb::WHITE).unwrap();
        a.text(3, 4, "Hg", 1, Rgb::BLACK);
        let mut b = Canvas::new(100, 30, Rgb::WHITE).unwrap();
        b.text_px(3.0, 4.0 + metrics(12.0).ascent, "Hg", 12.0, Rgb::BLACK);
        assert_eq!(a, b);
    }

    #[test]
    fn widths_add_up_and_bad_input_draws_nothing() {
        // Without kerning between them, the width of a concatenation is the sum.
        for px in [11.0, 12.0, 17.0] {
            let (a, b) = (text_width("mean ", px), text_width("loss", px));
            assert_eq!(text_width("mean loss", px), a + b);
            assert_eq!(text_width("", px), 0.0);
            assert_eq!(text_width("a\nb", px), text_width("ab", px));
        }
        assert_eq!(text_width("abc", f64::NAN), 0.0);
        assert_eq!(text_width("abc", 1e9), text_width("abc", MAX_PX));
        let blank = Canvas::new(50, 20, Rgb::WHITE).unwrap();
        let mut cv = blank.clone();
        cv.text_px(f64::NAN, 10.0, "abc", 12.0, Rgb::BLACK);
        cv.text_px(10.0, 10.0, "abc", f64::NAN, Rgb::BLACK);
        cv.text_px(1e300, -1e300, "abc", 12.0, Rgb::BLACK);
        cv.text_up_px(-1e12, 1e12, "abc", 12.0, Rgb::BLACK);
        cv.text_px(-100_000.0, 10.0, &"wide ".repeat(2000), 12.0, Rgb::BLACK);
        assert_eq!(cv, blank);
        // A long line partly on the canvas draws only the visible glyphs.
        cv.text_px(-3000.0, 15.0, &"x".repeat(1000), 12.0, Rgb::BLACK);
        assert_ne!(cv, blank);
        // Huge sizes are clamped, not allocated.
        let mut big = Canvas::new(64, 64, Rgb::WHITE).unwrap();
        big.text_px(0.0, 60.0, "l", 1e12, Rgb::BLACK); // the stem of l is x 48..94 at 512 px
        assert!(ink(&big).iter().sum::<f64>() > 100.0);
    }

    /// Advance widths against Pillow's default layout (tests/python/font_metrics.py):
    /// HarfBuzz shaping over FreeType's unhinted advances, with the font's GPOS
    /// kerning, which for these pairs (AV, To, Wa, ...) has the `kern` table's values.
    #[test]
    fn widths_match_freetype_within_a_pixel() {
        let strings = [
            "mean test loss",
            "list size",
            "λ φ ξ π",
            "ξ(x, φ) ≤ λ",
            "Case A: CHOMP seed prediction",
            "AVAVAV To Wa",
            "0.0123 -1.5e-3",
            "env 17: loss by level 0.012 / 0.004 / 0.000",
        ];
        let font = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/fonts/DejaVuSans.ttf");
        let mut worst = 0.0f64;
        for px in [11u32, 12, 14, 16, 24, 40] {
            let mut args = vec![font.to_string(), px.to_string()];
            args.extend(strings.iter().map(|s| s.to_string()));
            let out = crate::testing::python_reference("font_metrics.py", &args);
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            for (i, s) in strings.iter().enumerate() {
                let reference = v["raqm"][i].as_f64().unwrap_or_else(|| {
                    panic!("Pillow was built without raqm (HarfBuzz), the reference: {out}")
                });
                let ours = text_width(s, px as f64);
                let d = (ours - reference).abs();
                worst = worst.max(d);
                assert!(d <= 1.0, "{px} px {s:?}: lp {ours}, Pillow {reference}");
            }
        }
        eprintln!("largest width difference from Pillow/HarfBuzz: {worst} px");
    }
}
