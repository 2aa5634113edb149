//! Figures for reports: the loss-against-list-size chart and figure composition.
//!
//! [`line_chart`] draws the paper's kind of result (mean loss at list sizes
//! 1..B per method, with bootstrap intervals) and little else, so it needs no
//! configuration language: the layout is computed from the text sizes, y ticks
//! are "nice" steps (1, 2 or 5 times a power of ten), integer x data gets integer
//! ticks, a log x axis (for lambda) gets decade ticks ([`log_ticks`]), and the
//! legend goes in the first corner of the plot (top right, top
//! left, bottom right, bottom left) where it hides no data, else outside on the
//! right, shrinking the plot, so it never hides a curve. When
//! intervals are drawn as error bars, series are dodged a few pixels sideways so
//! overlapping error bars stay readable; a series may instead draw its intervals
//! as a translucent band (a spread over sweep points), and ring chosen points.
//! Composition is two functions, [`panel_grid`] and
//! [`with_caption`], over plain canvases, so any drawing can become a panel.

use super::canvas::{Canvas, PixelRect, Rgb, Viewport};
use super::font::{self, metrics, text_width, LineMetrics};
use super::PlotError;

/// Series colours in order (Tableau 10: distinct, and legible on white).
pub const PALETTE: [Rgb; 10] = [
    Rgb::hex(0x4E79A7),
    Rgb::hex(0xF28E2B),
    Rgb::hex(0xE15759),
    Rgb::hex(0x59A14F),
    Rgb::hex(0xB07AA1),
    Rgb::hex(0x76B7B2),
    Rgb::hex(0xEDC948),
    Rgb::hex(0x9C755F),
    Rgb::hex(0xFF9DA7),
    Rgb::hex(0xBAB0AC),
];

/// The colour of list level `k` (0-based) in figures: red, blue, green as in
/// the paper's Figs. 3-5, then the palette.
pub fn level_colour(k: usize) -> Rgb {
    match k {
        0 => Rgb::RED,
        1 => Rgb::BLUE,
        2 => Rgb::GREEN,
        _ => PALETTE[(k - 3) % PALETTE.len()],
    }
}

const INK: Rgb = Rgb(40, 40, 40);
const GRID: Rgb = Rgb(228, 228, 228);

/// One data point; `ci` is an optional interval (low, high) drawn as an error bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub ci: Option<(f64, f64)>,
}

/// A named curve; `color` defaults to `PALETTE[index % 10]`.
///
/// With `band`, the points' intervals are drawn as one shaded band (the polygon
/// between the polylines through the lows and the highs, in the series' colour at
/// [`BAND_ALPHA`], behind every line) instead of error bars. `rings` are indices
/// into `points` circled with a ring (a chosen value, say).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<Point>,
    pub color: Option<Rgb>,
    pub dashed: bool,
    pub band: bool,
    pub rings: Vec<usize>,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<Point>) -> Series {
        Series {
            name: name.into(),
            points,
            color: None,
            dashed: false,
            band: false,
            rings: Vec::new(),
        }
    }
}

/// Opacity of a series' band over the background.
pub const BAND_ALPHA: f64 = 0.2;

/// What [`line_chart`] draws. `y_range: None` fits the data (from 0 when the
/// data are non-negative and reach down to at least half their maximum).
/// `x_log` puts x on a log scale (every x must be positive), ticked by
/// [`log_ticks`].
#[derive(Clone, Debug, PartialEq)]
pub struct LineChartSpec {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub width: usize,
    pub height: usize,
    pub series: Vec<Series>,
    pub y_range: Option<(f64, f64)>,
    pub x_log: bool,
}

impl Default for LineChartSpec {
    fn default() -> Self {
        LineChartSpec {
            title: String::new(),
            x_label: "list size".into(),
            y_label: "mean loss".into(),
            width: 800,
            height: 500,
            series: Vec::new(),
            y_range: None,
            x_log: false,
        }
    }
}

impl LineChartSpec {
    /// The colour series `i` is drawn in.
    pub fn color(&self, i: usize) -> Rgb {
        self.series
            .get(i)
            .and_then(|s| s.color)
            .unwrap_or(PALETTE[i % PALETTE.len()])
    }
}

/// A "nice" tick step for `span` split into about `target` intervals:
/// the value of {1, 2, 5} x 10^k nearest above `span / target`.
pub fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 {
        1.0
    } else if f < 3.0 {
        2.0
    } else if f < 7.0 {
        5.0
    } else {
        10.0
    }
}

/// Tick values k * step for k * step in [lo, hi] (with a little rounding slack).
fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (a, b) = (
        (lo / step - 1e-9).ceil() as i64,
        (hi / step + 1e-9).floor() as i64,
    );
    (a..=b).map(|k| k as f64 * step).collect()
}

/// The longest fixed-point tick label: longer ones (steps of 1e100 or 1e-100 give a
/// hundred digits, which leave no room to plot) are written in scientific notation.
const MAX_FIXED_LABEL: usize = 8;

/// `v` with as many decimals as `step` needs (in scientific notation, with as many
/// mantissa digits, when that is longer than [`MAX_FIXED_LABEL`]), never "-0".
fn label(v: f64, step: f64) -> String {
    let d = (-(step.log10() + 1e-9).floor()).max(0.0) as usize;
    let fixed = crate::params::fixed(v, d.min(400));
    if fixed.len() <= MAX_FIXED_LABEL || step.is_nan() || step <= 0.0 {
        return fixed;
    }
    if v.abs() < step * 1e-9 {
        return "0".into();
    }
    let digits = ((v.abs().log10() + 1e-9).floor() - (step.log10() + 1e-9).floor()).max(0.0);
    format!("{v:.*e}", digits as usize)
}

/// `10^k`, parsed from its decimal text so that it is the double nearest the power.
fn pow10(k: i32) -> f64 {
    format!("1e{k}").parse().unwrap_or(f64::NAN)
}

/// Ticks for a log axis over [lo, hi] (0 < lo < hi, in data units): the decades
/// inside, every one when there are at most 9, else every 2nd, 3rd, ... decade
/// (multiples of the step, so 10^-6, 10^-3, 1, 10^3); when fewer than two decades
/// fall inside, 1, 2 and 5 times the powers of ten, then 1..9 times them, then
/// linear nice steps, so there are always at least two ticks unless the range is
/// empty.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Vec::new();
    }
    let (a, b) = (lo.log10(), hi.log10());
    let (k0, k1) = ((a - 1e-9).ceil() as i32, (b + 1e-9).floor() as i32);
    if k1 > k0 {
        let step = ((k1 - k0) as f64 / 8.0).ceil().max(1.0) as i32;
        return (k0..=k1)
            .filter(|k| k.rem_euclid(step) == 0)
            .map(pow10)
            .collect();
    }
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-9) && *v <= hi * (1.0 + 1e-9);
    for mantissas in [
        &[1.0, 2.0, 5.0][..],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    ] {
        let t: Vec<f64> = (k1 - 1..=k0 + 1)
            .flat_map(|k| mantissas.iter().map(move |m| m * pow10(k)))
            .filter(inside)
            .collect();
        if t.len() >= 2 {
            return t;
        }
    }
    ticks(lo, hi, nice_step(hi - lo, 4))
}

/// The label of a log-axis tick: plain decimals from 0.001 to 1000 (`0.01`, `20`),
/// powers of ten beyond (`10⁻⁴`, `2×10⁵`).
pub fn log_label(v: f64) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return format!("{v}");
    }
    let k = (v.log10() + 1e-9).floor() as i32;
    let m = v / pow10(k);
    if (-3..=3).contains(&k) {
        // The fewest decimals that give the value back (to rounding).
        let d = (0..12)
            .find(|&d| {
                (format!("{v:.d$}").parse::<f64>().unwrap_or(f64::NAN) - v).abs() <= 1e-9 * v
            })
            .unwrap_or(12);
        return format!("{v:.d$}");
    }
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let exp: String = k
        .to_string()
        .chars()
        .map(|c| match c.to_digit(10) {
            Some(d) => SUP[d as usize],
            None => '⁻',
        })
        .collect();
    if (m - 1.0).abs() < 1e-9 {
        format!("10{exp}")
    } else {
        let m = format!("{m:.1}");
        format!("{}×10{exp}", m.trim_end_matches('0').trim_end_matches('.'))
    }
}

/// The chart of `spec` (see the module doc for the layout rules).
pub fn line_chart(spec: &LineChartSpec) -> Result<Canvas, PlotError> {
    render(spec).map(|(canvas, _)| canvas)
}

/// The chart and the viewport its data were drawn through.
fn render(spec: &LineChartSpec) -> Result<(Canvas, Viewport), PlotError> {
    let ax = axes(spec)?;
    // An automatic y range may grow by up to two ticks to make room for the legend.
    let growth = if spec.y_range.is_none() { 2 } else { 0 };
    for extra in 0..=growth {
        let (cv, vp, hidden) = draw(spec, &ax, true, extra)?;
        if hidden == 0 {
            return Ok((cv, vp));
        }
    }
    draw(spec, &ax, false, 0).map(|(cv, vp, _)| (cv, vp))
}

/// World ranges and ticks of a chart. On a log x axis, the world x is log10 of
/// the data's (`to_x`), and so are `x` and `x_ticks`.
struct Axes {
    x: (f64, f64),
    x_step: f64,
    x_ticks: Vec<f64>,
    x_labels: Vec<String>,
    x_log: bool,
    y: (f64, f64),
    y_step: f64,
}

impl Axes {
    /// A data x in world coordinates.
    fn to_x(&self, x: f64) -> f64 {
        if self.x_log {
            x.log10()
        } else {
            x
        }
    }
}

/// Validates the data and picks ranges: integer x data get integer ticks and
/// half a step of padding; the automatic y range is the data's (intervals
/// included) rounded out to ticks.
fn axes(spec: &LineChartSpec) -> Result<Axes, PlotError> {
    let (inf, mut all_int) = (f64::INFINITY, true);
    let [mut x0, mut x1, mut lo, mut hi] = [inf, -inf, inf, -inf];
    for s in &spec.series {
        for (index, p) in s.points.iter().enumerate() {
            let (a, b) = p.ci.unwrap_or((p.y, p.y));
            if ![p.x, p.y, a, b].iter().all(|v| v.is_finite()) {
                let series = s.name.clone();
                return Err(PlotError::NonFinite { series, index });
            }
            (x0, x1) = (x0.min(p.x), x1.max(p.x));
            (lo, hi) = (lo.min(p.y.min(a).min(b)), hi.max(p.y.max(a).max(b)));
            all_int &= p.x.fract() == 0.0;
        }
    }
    if x0 > x1 {
        return Err(PlotError::NoData);
    }
    let (y0, y1) = spec.y_range.unwrap_or_else(|| {
        let lo = if lo >= 0.0 && lo <= 0.5 * hi { 0.0 } else { lo };
        let hi = if hi > lo {
            hi
        } else {
            lo + 0.1 * lo.abs().max(1.0)
        };
        let st = nice_step(hi - lo, 5);
        ((lo / st + 1e-9).floor() * st, (hi / st - 1e-9).ceil() * st)
    });
    if !(y0.is_finite() && y1.is_finite() && y0 < y1) {
        let (min, max) = (y0, y1);
        return Err(PlotError::BadRange {
            axis: "y",
            min,
            max,
        });
    }
    if spec.x_log {
        if x0 <= 0.0 {
            let (min, max) = (x0, x1);
            return Err(PlotError::BadRange {
                axis: "x (log scale)",
                min,
                max,
            });
        }
        let (l0, l1) = (x0.log10(), x1.log10());
        let pad = if l1 > l0 { 0.06 * (l1 - l0) } else { 0.5 };
        let x = (l0 - pad, l1 + pad);
        let t = log_ticks(10f64.powf(x.0), 10f64.powf(x.1));
        let y_step = nice_step(y1 - y0, 5);
        return Ok(Axes {
            x,
            x_step: 1.0,
            x_ticks: t.iter().map(|v| v.log10()).collect(),
            x_labels: t.iter().map(|&v| log_label(v)).collect(),
            x_log: true,
            y: (y0, y1),
            y_step,
        });
    }
    let span = x1 - x0;
    let (x_step, x_ticks, x_pad) = if all_int {
        let st = nice_step(span.max(1.0), 8).ceil();
        let t = (0..).map(|k| x0 + k as f64 * st).take_while(|&x| x <= x1);
        (st, t.collect(), 0.5 * st)
    } else {
        let wide = if span > 0.0 { span } else { x0.abs().max(1.0) };
        let st = nice_step(wide, 6);
        (
            st,
            ticks(x0, x1, st),
            if span > 0.0 { 0.05 * span } else { 0.5 * wide },
        )
    };
    let x = (x0 - x_pad, x1 + x_pad);
    let y_step = nice_step(y1 - y0, 5);
    let x_labels = x_ticks.iter().map(|&v| label(v, x_step)).collect();
    Ok(Axes {
        x,
        x_step,
        x_ticks,
        x_labels,
        x_log: false,
        y: (y0, y1),
        y_step,
    })
}

/// Chart text at one size: `fs` pixels per em, its line metrics, the height
/// of its line box and the padding that goes with it, in pixels.
struct TextStyle {
    fs: f64,
    m: LineMetrics,
    /// A line box, `ceil(ascent + descent)`.
    th: i64,
    pad: i64,
}

impl TextStyle {
    fn new(fs: f64) -> TextStyle {
        let m = metrics(fs);
        TextStyle {
            fs,
            m,
            th: m.height().ceil() as i64,
            pad: (0.4 * fs).round() as i64,
        }
    }

    fn width(&self, s: &str) -> i64 {
        text_width(s, self.fs).ceil() as i64
    }

    /// The baseline of a line whose box has its top at `top`.
    fn baseline(&self, top: i64) -> f64 {
        top as f64 + self.m.ascent.round()
    }
}

/// Draws the chart with the legend inside the plot (`inside`) or right of it,
/// the y range raised by `extra` ticks; also returns how many data pixels the
/// legend hides.
fn draw(
    spec: &LineChartSpec,
    ax: &Axes,
    inside: bool,
    extra: usize,
) -> Result<(Canvas, Viewport, usize), PlotError> {
    let mut cv = Canvas::new(spec.width, spec.height, Rgb::WHITE)?;
    let (width, n) = (spec.width as i64, spec.series.len());
    // Layout in pixels: text of 14 px per em (11 below 400 px), s the weight of
    // lines and markers.
    let big = spec.width.min(spec.height) >= 400;
    let (s, ty) = if big {
        (2, TextStyle::new(14.0))
    } else {
        (1, TextStyle::new(11.0))
    };
    let (th, pad, tick) = (ty.th, ty.pad, 5);
    let (y0, y1) = (ax.y.0, ax.y.1 + extra as f64 * ax.y_step);
    let y_ticks = ticks(y0, y1, ax.y_step);
    let y_labels: Vec<String> = y_ticks.iter().map(|&v| label(v, ax.y_step)).collect();
    // The title is one size up when that fits on a line, and wrapped.
    let large = TextStyle::new((ty.fs * 1.25).round());
    let tt = if large.width(&spec.title) + 4 * pad <= width {
        large
    } else {
        TextStyle::new(ty.fs)
    };
    let title = wrap(&spec.title, (width - 2 * pad) as f64, |l| {
        text_width(l, tt.fs)
    });
    let title_line = tt.th;
    let top = 3 * pad + (!spec.title.is_empty()) as i64 * title.len() as i64 * title_line;
    let label_room = |l: &str| if l.is_empty() { 0 } else { th + pad };
    let max_label = y_labels.iter().map(|l| ty.width(l)).max().unwrap_or(0);
    let left = 2 * pad + label_room(&spec.y_label) + max_label + tick;
    let bottom = tick + pad + th + label_room(&spec.x_label) + pad;
    let names = spec
        .series
        .iter()
        .map(|x| ty.width(&x.name))
        .max()
        .unwrap_or(0);
    let (sample, row) = (14 * s as i64, th + pad / 2);
    let (bw, bh) = (3 * pad + sample + names, n as i64 * row + pad);
    let right = if inside { 3 * pad } else { bw + 4 * pad };
    let (pw, ph) = (width - left - right, spec.height as i64 - top - bottom);
    if pw < 20 || ph < 20 {
        let (width, height) = (spec.width, spec.height);
        return Err(PlotError::NoRoom { width, height });
    }
    let (l, t, w, h) = (left as f64, top as f64, pw as f64, ph as f64);
    let rect = PixelRect {
        left: l,
        top: t,
        width: w,
        height: h,
    };
    let vp = Viewport::new(ax.x, (y0, y1), rect)?;

    // Grid and axes.
    let ypx = |v: f64| vp.to_pixel(0.0, v).1.round().min(t + h) as i64;
    let xpx = |v: f64| vp.to_pixel(v, 0.0).0.floor() as i64;
    for &v in &y_ticks {
        cv.fill_rect(left, ypx(v), pw, 1, GRID);
        cv.fill_rect(left - tick, ypx(v), tick, 1, INK);
    }
    for &v in &ax.x_ticks {
        cv.fill_rect(xpx(v), top, 1, ph, GRID);
        cv.fill_rect(xpx(v), top + ph, 1, tick, INK);
    }
    cv.fill_rect(left - 1, top, 1, ph + 1, INK);
    cv.fill_rect(left - 1, top + ph, pw + 1, 1, INK);

    // Series, on a crop of the plot area with room for markers (and rings), so
    // that data outside a user-given y range are clipped.
    let lw = 1.25 * s as f64;
    let ringed = spec.series.iter().any(|x| !x.rings.is_empty());
    let m = if ringed {
        8.max((5.0 * lw).ceil() as i64 + 1)
    } else {
        8
    };
    let (cw, ch) = ((pw + 2 * m) as usize, (ph + 2 * m) as usize);
    let mut plot = cv.crop(left - m, top - m, cw, ch)?;
    let base = plot.clone();
    let local_rect = PixelRect {
        left: m as f64,
        top: m as f64,
        ..rect
    };
    let local = Viewport {
        rect: local_rect,
        ..vp
    };
    let any_ci = spec
        .series
        .iter()
        .any(|x| !x.band && x.points.iter().any(|p| p.ci.is_some()));
    let px_per_step = w * ax.x_step / (ax.x.1 - ax.x.0);
    let dodge = if any_ci && n > 1 {
        (0.35 * px_per_step / n as f64).min(6.0)
    } else {
        0.0
    };
    // Bands first, so that every line is drawn over every band.
    for (i, ser) in spec.series.iter().enumerate().filter(|(_, x)| x.band) {
        let mut pts: Vec<(f64, f64, f64)> = ser
            .points
            .iter()
            .map(|p| {
                let (lo, hi) = p.ci.unwrap_or((p.y, p.y));
                (ax.to_x(p.x), lo, hi)
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let upper = pts.iter().map(|&(x, _, hi)| local.to_pixel(x, hi));
        let lower = pts.iter().rev().map(|&(x, lo, _)| local.to_pixel(x, lo));
        let polygon: Vec<(f64, f64)> = upper.chain(lower).collect();
        plot.fill_polygon(&polygon, spec.color(i), BAND_ALPHA);
    }
    for (i, ser) in spec.series.iter().enumerate() {
        let (c, off) = (spec.color(i), (i as f64 - (n as f64 - 1.0) / 2.0) * dodge);
        let off = if ser.band { 0.0 } else { off };
        let at = |x: f64, y: f64| {
            let (px, py) = local.to_pixel(ax.to_x(x), y);
            (px + off, py)
        };
        for p in ser.points.iter().filter(|_| !ser.band) {
            if let Some((lo, hi)) = p.ci {
                let ((x, a), (_, b), cap) = (at(p.x, lo), at(p.x, hi), 2.0 * s as f64);
                for [x0, y0, x1, y1] in [
                    [x, a, x, b],
                    [x - cap, a, x + cap, a],
                    [x - cap, b, x + cap, b],
                ] {
                    plot.line(x0, y0, x1, y1, 0.75 * lw, c);
                }
            }
        }
        let mut pts: Vec<(f64, f64)> = ser.points.iter().map(|p| at(p.x, p.y)).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        series_stroke(&mut plot, &pts, ser.dashed, lw, c);
        for &(x, y) in &pts {
            plot.fill_circle(x, y, 2.5 * lw, Rgb::WHITE);
            plot.fill_circle(x, y, 2.0 * lw, c);
        }
        for p in ser.rings.iter().filter_map(|&k| ser.points.get(k)) {
            let (x, y) = at(p.x, p.y);
            plot.stroke_circle(x, y, 4.5 * lw, 0.8 * lw, c);
        }
    }
    // Legend box: the inside corner hiding the fewest data pixels, first on ties.
    let hidden = |(bx, by): (i64, i64)| {
        let (x0, y0) = ((bx - left + m) as usize, (by - top + m) as usize);
        let cells =
            (y0..y0 + bh as usize).flat_map(|y| (x0..x0 + bw as usize).map(move |x| (x, y)));
        cells
            .filter(|&(x, y)| plot.get(x, y) != base.get(x, y))
            .count()
    };
    let (bx, by, hid) = if inside {
        let (l, r, t, b) = (
            left + pad,
            left + pw - bw - pad,
            top + pad,
            top + ph - bh - pad,
        );
        let corners = [(r, t), (l, t), (r, b), (l, b)];
        let scored = corners.map(|c| (c.0, c.1, hidden(c)));
        scored.into_iter().min_by_key(|c| c.2).unwrap_or((r, t, 0))
    } else {
        (left + pw + 3 * pad, top - pad, 0)
    };
    cv.blit(&plot, left - m, top - m);

    // Text: tick labels (digits centred on their tick by the capital height),
    // axis labels, title, legend.
    let fs = ty.fs;
    let mid = (ty.m.cap_height / 2.0).round();
    for (&v, l) in y_ticks.iter().zip(&y_labels) {
        let x = left - tick - pad - ty.width(l);
        cv.text_px(x as f64, ypx(v) as f64 + mid, l, fs, INK);
    }
    let below = ty.baseline(top + ph + tick + pad);
    for (&v, l) in ax.x_ticks.iter().zip(&ax.x_labels) {
        let x = xpx(v) - ty.width(l) / 2;
        cv.text_px(x as f64, below, l, fs, INK);
    }
    let xl = &spec.x_label;
    let x = left + (pw - ty.width(xl)) / 2;
    cv.text_px(x as f64, below + (th + pad) as f64, xl, fs, INK);
    // The y label reads upwards, its line box pad from the left edge.
    let yl = &spec.y_label;
    let y = top + (ph + ty.width(yl)) / 2;
    cv.text_up_px(ty.baseline(pad), y as f64, yl, fs, INK);
    for (k, line) in title.iter().enumerate() {
        let w = tt.width(line);
        let x = (left + (pw - w) / 2).min(width - w - pad).max(pad);
        let y = tt.baseline(2 * pad + k as i64 * title_line);
        cv.text_px(x as f64, y, line, tt.fs, Rgb::BLACK);
    }
    if n > 0 {
        cv.fill_rect(bx, by, bw, bh, Rgb::WHITE);
        cv.stroke_rect(bx, by, bw, bh, 1, GRID);
    }
    for (i, ser) in spec.series.iter().enumerate() {
        let (row_top, c) = (by + pad + i as i64 * row, spec.color(i));
        let baseline = ty.baseline(row_top);
        // The sample line runs through the middle of the lower-case letters.
        let (a, b, cy) = (
            (bx + pad) as f64,
            (bx + pad + sample) as f64,
            baseline - (ty.m.x_height / 2.0).round() + 0.5,
        );
        if ser.band {
            let (t, u) = (cy - 0.4 * th as f64, cy + 0.4 * th as f64);
            cv.fill_polygon(&[(a, t), (b, t), (b, u), (a, u)], c, BAND_ALPHA);
        }
        series_stroke(&mut cv, &[(a, cy), (b, cy)], ser.dashed, lw, c);
        cv.fill_circle((a + b) / 2.0, cy, 2.0 * lw, c);
        cv.text_px((bx + 2 * pad + sample) as f64, baseline, &ser.name, fs, INK);
    }
    Ok((cv, vp, hid))
}

/// A series' line: solid, or dashed 5 line widths on and 3 off.
fn series_stroke(cv: &mut Canvas, pts: &[(f64, f64)], dashed: bool, lw: f64, c: Rgb) {
    if dashed {
        cv.dashed_polyline(pts, lw, 5.0 * lw, 3.0 * lw, c);
    } else {
        cv.polyline(pts, lw, c);
    }
}

/// Panels in a grid of `cols` columns, row by row, each centred in a cell as
/// large as the largest panel, with `gap` pixels between cells and around them.
pub fn panel_grid(
    panels: &[Canvas],
    cols: usize,
    gap: usize,
    background: Rgb,
) -> Result<Canvas, PlotError> {
    if panels.is_empty() || cols == 0 {
        return Err(PlotError::BadGrid("need at least one panel and one column"));
    }
    let cols = cols.min(panels.len());
    let rows = panels.len().div_ceil(cols);
    let cw = panels.iter().map(Canvas::width).max().unwrap_or(1);
    let ch = panels.iter().map(Canvas::height).max().unwrap_or(1);
    let mut out = Canvas::new(
        cols * cw + (cols + 1) * gap,
        rows * ch + (rows + 1) * gap,
        background,
    )?;
    for (k, p) in panels.iter().enumerate() {
        let x = gap + (k % cols) * (cw + gap) + (cw - p.width()) / 2;
        let y = gap + (k / cols) * (ch + gap) + (ch - p.height()) / 2;
        out.blit(p, x as i64, y as i64);
    }
    Ok(out)
}

/// Where [`with_caption`] puts its text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptionPos {
    Top,
    Bottom,
}

/// Greedy word wrap into lines at most `max` wide as measured by `width`; `\n`
/// forces a break and a word wider than a line is split between characters
/// (each line holds at least one).
fn wrap(text: &str, max: f64, width: impl Fn(&str) -> f64) -> Vec<String> {
    let mut lines = Vec::new();
    for para in text.split('\n') {
        let mut line = String::new();
        for word in para.split_whitespace() {
            let joined = if line.is_empty() {
                word.to_string()
            } else {
                format!("{line} {word}")
            };
            if width(&joined) <= max {
                line = joined;
                continue;
            }
            if !line.is_empty() {
                lines.push(std::mem::take(&mut line));
            }
            for ch in word.chars() {
                line.push(ch);
                if width(&line) > max && line.chars().count() > 1 {
                    line.pop();
                    lines.push(std::mem::replace(&mut line, ch.to_string()));
                }
            }
        }
        lines.push(line);
    }
    lines
}

/// `canvas` with a strip of centred, word-wrapped `text` above or below it, at
/// text scale `scale` (12 px per em per step, see [`font::scale_px`]).
pub fn with_caption(
    canvas: &Canvas,
    text: &str,
    scale: usize,
    pos: CaptionPos,
) -> Result<Canvas, PlotError> {
    let px = font::scale_px(scale);
    let m = metrics(px);
    let pad = (0.4 * px).round() as usize;
    let leading = (0.25 * px).round() as usize;
    let max = canvas.width().saturating_sub(2 * pad) as f64;
    let lines = wrap(text, max, |l| text_width(l, px));
    let line_h = m.height().ceil() as usize + leading;
    let strip = lines.len() * line_h - leading + 2 * pad;
    let mut out = Canvas::new(canvas.width(), canvas.height() + strip, Rgb::WHITE)?;
    let (img_y, text_y) = match pos {
        CaptionPos::Top => (strip, pad),
        CaptionPos::Bottom => (0, canvas.height() + pad),
    };
    out.blit(canvas, 0, img_y as i64);
    for (k, l) in lines.iter().enumerate() {
        let x = ((canvas.width() as f64 - text_width(l, px)) / 2.0).round();
        let y = (text_y + k * line_h) as f64 + m.ascent.round();
        out.text_px(x, y, l, px, Rgb::BLACK);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> LineChartSpec {
        let pt = |x: f64, y: f64, w: f64| Point {
            x,
            y,
            ci: Some((y - w, y + w)),
        };
        LineChartSpec {
            title: "Case A: CHOMP seed prediction".into(),
            series: vec![
                Series::new(
                    "learned (hinge)",
                    vec![
                        pt(1.0, 0.107, 0.01),
                        pt(2.0, 0.085, 0.01),
                        pt(3.0, 0.0715, 0.008),
                    ],
                ),
                Series::new(
                    "static list",
                    vec![
                        pt(1.0, 0.124, 0.012),
                        pt(2.0, 0.096, 0.01),
                        pt(3.0, 0.0785, 0.009),
                    ],
                ),
                Series {
                    dashed: true,
                    ..Series::new("oracle", vec![pt(1.0, 0.0, 0.0), pt(3.0, 0.0, 0.0)])
                },
            ],
            ..LineChartSpec::default()
        }
    }

    #[test]
    fn nice_steps_are_1_2_5_and_ticks_cover_the_range() {
        for &(lo, hi) in &[
            (0.0, 0.1234),
            (3.0, 17.0),
            (-2.5, 2.5),
            (0.0071, 0.0093),
            (1.0, 1e6),
        ] {
            let st = nice_step(hi - lo, 5);
            let mant = st / 10f64.powf(st.log10().floor());
            assert!(
                [1.0, 2.0, 5.0, 10.0]
                    .iter()
                    .any(|m| (mant - m).abs() < 1e-9),
                "step {st}"
            );
            let n = (hi - lo) / st;
            assert!((2.5..=10.0).contains(&n), "{n} intervals for [{lo}, {hi}]");
            let t = ticks((lo / st).floor() * st, (hi / st).ceil() * st, st);
            assert!(t[0] <= lo && *t.last().unwrap() >= hi);
        }
        assert_eq!(label(0.15000000000000002, 0.05), "0.15");
        assert_eq!(label(-1e-17, 0.05), "0.00");
        assert_eq!(label(3.0, 1.0), "3");
        // Far from 1, scientific notation with the digits the step needs.
        assert_eq!(label(2.5e100, 5e99), "2.5e100");
        assert_eq!(label(3e-300, 1e-300), "3e-300");
        assert_eq!(label(1e-317, 1e-300), "0");
        assert_eq!(label(-4e6, 2e6), "-4000000");
        assert_eq!(label(-4e8, 2e8), "-4e8");
        // A narrow axis around 1 keeps its fixed labels.
        assert_eq!(label(0.9999, 5e-5), "0.99990");
    }

    #[test]
    fn chart_draws_every_series_at_its_data() {
        let sp = spec();
        let (cv, vp) = render(&sp).unwrap();
        assert_eq!((cv.width(), cv.height()), (800, 500));
        for (i, ser) in sp.series.iter().enumerate() {
            let c = sp.color(i);
            let count = cv
                .pixels()
                .chunks(3)
                .filter(|p| p == &[c.0, c.1, c.2])
                .count();
            assert!(
                count > 200,
                "series {i} has only {count} pixels of its colour"
            );
            // The marker of every point (shifted by at most the dodge) has the colour.
            for p in &ser.points {
                let (x, y) = vp.to_pixel(p.x, p.y);
                let hit =
                    (-8..=8).any(|dx| cv.get((x as i64 + dx) as usize, y as usize) == Some(c));
                assert!(hit, "series {i}: no marker at ({x}, {y})");
            }
        }
        // A chart with nothing or bad values is an error, not a panic.
        let empty = LineChartSpec::default();
        assert_eq!(line_chart(&empty), Err(PlotError::NoData));
        let mut bad = spec();
        bad.series[1].points[2].y = f64::NAN;
        assert!(matches!(
            line_chart(&bad),
            Err(PlotError::NonFinite { index: 2, .. })
        ));
        assert!(line_chart(&LineChartSpec {
            width: 60,
            height: 40,
            ..spec()
        })
        .is_err());
        assert!(line_chart(&LineChartSpec {
            y_range: Some((1.0, 1.0)),
            ..spec()
        })
        .is_err());
    }

    #[test]
    fn clipped_series_stay_inside_the_plot() {
        let sp = LineChartSpec {
            y_range: Some((0.08, 0.1)),
            ..spec()
        };
        let (cv, vp) = render(&sp).unwrap();
        let c = sp.color(0);
        let r = vp.rect;
        let legend_x = (r.left + r.width) as usize;
        for y in 0..cv.height() {
            for x in 0..legend_x {
                if cv.get(x, y) == Some(c) {
                    assert!(
                        y as f64 >= r.top - 8.0 && y as f64 <= r.top + r.height + 8.0,
                        "({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn legend_moves_out_only_when_every_corner_holds_data() {
        let (_, roomy) = render(&spec()).unwrap();
        let pt = |x: f64, y: f64| Point { x, y, ci: None };
        let zigzag = vec![
            pt(1.0, 0.0),
            pt(1.0, 1.0),
            pt(2.0, 0.0),
            pt(3.0, 1.0),
            pt(3.0, 0.0),
        ];
        let full = LineChartSpec {
            // A name wide enough that the legend cannot sit between the data and an edge.
            series: vec![Series::new("a zigzag through every corner", zigzag)],
            y_range: Some((0.0, 1.0)),
            ..spec()
        };
        let (cv, crowded) = render(&full).unwrap();
        // Outside, the legend takes room from the plot; the curve stays complete.
        let legend = 28.0 + text_width(&full.series[0].name, 14.0); // sample line and name
        assert!(crowded.rect.width + legend < roomy.rect.width);
        let right = (crowded.rect.left + crowded.rect.width) as usize;
        let c = full.color(0);
        let legend_ink = (0..cv.height())
            .flat_map(|y| (right + 9..cv.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| cv.get(x, y) == Some(c))
            .count();
        assert!(legend_ink > 0, "no legend sample right of the plot");
    }

    #[test]
    fn the_same_chart_gives_the_same_png_bytes() {
        let sp = spec();
        let (a, b) = (line_chart(&sp).unwrap(), line_chart(&sp.clone()).unwrap());
        assert_eq!(a, b);
        assert_eq!(super::super::encode_png(&a), super::super::encode_png(&b));
    }

    /// Dark text pixels (ink of the title, labels, ticks) in columns x0..x1 and rows y0..y1.
    fn dark(
        cv: &Canvas,
        x: std::ops::Range<usize>,
        y: std::ops::Range<usize>,
    ) -> Vec<(usize, usize)> {
        y.flat_map(|y| x.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| {
                cv.get(x, y)
                    .is_some_and(|c| c.0 < 160 && c.0 == c.1 && c.1 == c.2)
            })
            .collect()
    }

    /// Pixels where two canvases of one size differ.
    fn changed(a: &Canvas, b: &Canvas) -> Vec<(usize, usize)> {
        let w = a.width();
        (0..w * a.height())
            .filter(|&k| a.pixels()[3 * k..3 * k + 3] != b.pixels()[3 * k..3 * k + 3])
            .map(|k| (k % w, k / w))
            .collect()
    }

    #[test]
    fn title_and_axis_labels_sit_centred_in_their_margins() {
        for (width, height) in [(800, 500), (380, 260)] {
            // Blank labels keep the layout (a label's room depends only on it
            // being non-empty), so the difference to a chart with text is its ink.
            let blank = LineChartSpec {
                width,
                height,
                title: " ".into(),
                x_label: " ".into(),
                y_label: " ".into(),
                ..spec()
            };
            let (base, vp) = render(&blank).unwrap();
            let r = vp.rect;
            let (left, top) = (r.left as usize, r.top as usize);
            let (right, bottom) = ((r.left + r.width) as usize, (r.top + r.height) as usize);
            let (cx, cy) = (r.left + r.width / 2.0, r.top + r.height / 2.0);
            let ticks_x = dark(&base, 0..left - 5, 0..height);
            let ticks_y = dark(&base, 0..width, bottom + 5..height);
            assert!(!ticks_x.is_empty() && !ticks_y.is_empty());
            let centre = |ink: &[(usize, usize)], axis: fn(&(usize, usize)) -> usize| {
                let lo = ink.iter().map(axis).min().unwrap() as f64;
                let hi = ink.iter().map(axis).max().unwrap() as f64 + 1.0;
                (lo + hi) / 2.0
            };
            let cases = [
                ("title", "Case A: λ, φ(x, ξ)", 0),
                ("x", "list size", 1),
                ("y", "mean test loss", 2),
            ];
            for (what, text, k) in cases {
                let mut sp = blank.clone();
                *[&mut sp.title, &mut sp.x_label, &mut sp.y_label][k] = text.into();
                let (cv, vp2) = render(&sp).unwrap();
                assert_eq!(vp2.rect, r, "{what}: the layout moved");
                let ink = changed(&base, &cv);
                assert!(ink.len() > 30, "{what}: {} pixels of ink", ink.len());
                let (x0, x1) = (
                    ink.iter().map(|p| p.0).min().unwrap(),
                    ink.iter().map(|p| p.0).max().unwrap(),
                );
                let (y0, y1) = (
                    ink.iter().map(|p| p.1).min().unwrap(),
                    ink.iter().map(|p| p.1).max().unwrap(),
                );
                let msg = format!(
                    "{width}x{height} {what}: ink x {x0}..={x1}, y {y0}..={y1}, plot {r:?}"
                );
                match what {
                    "title" => {
                        assert!(y0 >= 2 && y1 < top, "{msg}");
                        assert!((centre(&ink, |p| p.0) - cx).abs() <= 2.0, "{msg}");
                    }
                    "x" => {
                        let below_ticks = ticks_y.iter().map(|p| p.1).max().unwrap();
                        assert!(y0 > below_ticks + 1 && y1 < height - 1, "{msg}");
                        assert!((centre(&ink, |p| p.0) - cx).abs() <= 2.0, "{msg}");
                    }
                    _ => {
                        let ticks_left = ticks_x.iter().map(|p| p.0).min().unwrap();
                        assert!(x0 >= 2 && x1 + 1 < ticks_left, "{msg}");
                        assert!((centre(&ink, |p| p.1) - cy).abs() <= 2.0, "{msg}");
                    }
                }
                assert!(x1 < right || what == "title", "{msg}");
            }
        }
    }

    #[test]
    fn a_band_tints_the_plot_between_its_bounds_only() {
        let pt = |x: f64, y: f64| Point {
            x,
            y,
            ci: Some((y - 0.2, y + 0.2)),
        };
        let banded = Series {
            band: true,
            ..Series::new("mean ± sd", vec![pt(1.0, 1.0), pt(2.0, 2.0), pt(3.0, 1.5)])
        };
        let sp = LineChartSpec {
            series: vec![banded],
            y_range: Some((0.0, 3.0)),
            ..LineChartSpec::default()
        };
        let (cv, vp) = render(&sp).unwrap();
        let c = sp.color(0);
        let tint = Rgb::WHITE.mix(c, BAND_ALPHA);
        // Inside the band, away from the line and its markers: the tint exactly
        // (a grid line could cross it, so look at a few pixels).
        let inside = |x: f64, y: f64| {
            let (px, py) = vp.to_pixel(x, y);
            (0..6).map(move |d| (px as usize + d, py as usize))
        };
        let tinted = inside(1.5, 1.65)
            .chain(inside(2.5, 1.55))
            .filter(|&(x, y)| cv.get(x, y) == Some(tint))
            .count();
        assert!(tinted >= 6, "{tinted} tinted pixels inside the band");
        // Outside the band: background (or a grid line), never the series' tint.
        for (x, y) in [(1.5, 2.2), (1.5, 0.9), (2.5, 2.1), (2.5, 1.1)] {
            let (px, py) = vp.to_pixel(x, y);
            let got = cv.get(px as usize, py as usize).unwrap();
            assert!(got == Rgb::WHITE || got == GRID, "({x}, {y}) is {got:?}");
        }
        // The line is drawn over the band, and no error bars are.
        let (px, py) = vp.to_pixel(2.0, 2.0);
        assert_eq!(cv.get(px as usize, py as usize), Some(c));
        let (px, py) = vp.to_pixel(2.05, 2.17);
        assert_eq!(cv.get(px as usize, py as usize), Some(tint));
        // The legend's sample has the tint too.
        let legend = (0..cv.height())
            .flat_map(|y| (0..cv.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let (wx, wy) = vp.to_world(x as f64, y as f64);
                cv.get(x, y) == Some(tint) && (wy > 2.6 || wx > 3.2)
            })
            .count();
        assert!(legend > 20, "{legend} tinted pixels in the legend");
    }

    #[test]
    fn log_ticks_are_decades_or_1_2_5_and_labels_read_plainly() {
        let t = log_ticks(4e-4, 2.3e3);
        assert_eq!(t, vec![1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3]);
        let l: Vec<String> = t.iter().map(|&v| log_label(v)).collect();
        assert_eq!(l, ["0.001", "0.01", "0.1", "1", "10", "100", "1000"]);
        // Many decades: every k-th, at multiples of k.
        assert_eq!(
            log_ticks(1e-9, 1e9),
            vec![1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9]
        );
        assert_eq!(log_ticks(2e-11, 3e6).len(), 9);
        assert_eq!(log_label(1e-6), "10⁻⁶");
        assert_eq!(log_label(2e5), "2×10⁵");
        assert_eq!(log_label(1e12), "10¹²");
        // Less than two decades: 1, 2, 5; less still: 1..9; then linear steps.
        assert_eq!(log_ticks(0.3, 3.0), vec![0.5, 1.0, 2.0]);
        assert_eq!(log_ticks(2.0, 40.0), vec![2.0, 5.0, 10.0, 20.0]);
        assert_eq!(log_ticks(3.0, 4.5), vec![3.0, 4.0]);
        assert_eq!(log_ticks(3.1, 3.9).len(), 4);
        assert_eq!(log_label(0.002), "0.002");
        assert_eq!(log_label(50.0), "50");
        assert_eq!(log_label(3.5), "3.5");
        assert!(log_ticks(0.0, 1.0).is_empty() && log_ticks(2.0, 1.0).is_empty());
    }

    #[test]
    fn a_log_x_chart_places_points_by_their_logarithm_and_rings_them() {
        let pts = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0];
        let ser = Series {
            rings: vec![3],
            ..Series::new(
                "hinge",
                pts.iter()
                    .enumerate()
                    .map(|(i, &x)| Point {
                        x,
                        y: 0.1 + 0.01 * (i as f64 - 3.0).powi(2),
                        ci: None,
                    })
                    .collect(),
            )
        };
        let sp = LineChartSpec {
            x_log: true,
            x_label: "λ".into(),
            series: vec![ser],
            ..LineChartSpec::default()
        };
        let (cv, vp) = render(&sp).unwrap();
        let c = sp.color(0);
        // Equal ratios are equal steps in pixels.
        let px: Vec<f64> = pts.iter().map(|&x| vp.to_pixel(x.log10(), 0.0).0).collect();
        for w in px.windows(2) {
            assert!(((w[1] - w[0]) - (px[1] - px[0])).abs() < 1e-9);
        }
        for (p, &x) in sp.series[0].points.iter().zip(&px) {
            let (_, y) = vp.to_pixel(0.0, p.y);
            assert_eq!(
                cv.get(x as usize, y as usize),
                Some(c),
                "no marker at λ = {}",
                p.x
            );
        }
        // The ring around λ = 1: the colour on a circle 4.5 line widths out.
        let (_, y) = vp.to_pixel(0.0, sp.series[0].points[3].y);
        let r = 4.5 * 2.5;
        let near = |x: f64, y: f64| {
            (-1..=1).any(|dx| {
                (-1..=1)
                    .any(|dy| cv.get((x as i64 + dx) as usize, (y as i64 + dy) as usize) == Some(c))
            })
        };
        let on_ring = (0..16)
            .map(|k| k as f64 * std::f64::consts::PI / 8.0)
            .filter(|a| near(px[3] + r * a.cos(), y + r * a.sin()))
            .count();
        assert_eq!(on_ring, 16, "{on_ring} of 16 ring samples have the colour");
        // No ring at the other points: halfway between the ring's radius and the
        // marker's, above the point, is background.
        let (_, y0) = vp.to_pixel(0.0, sp.series[0].points[0].y);
        assert!(!near(px[0], y0 - r), "a ring at an unringed point");
        // The decade labels are drawn: ink below the plot under each tick.
        let bottom = (vp.rect.top + vp.rect.height) as usize;
        for &x in &px {
            let ink = dark(&cv, x as usize - 6..x as usize + 6, bottom + 6..bottom + 24);
            assert!(!ink.is_empty(), "no tick label at x = {x}");
        }
        // A log axis needs positive x.
        let mut bad = sp.clone();
        bad.series[0].points[0].x = 0.0;
        assert!(matches!(
            line_chart(&bad),
            Err(PlotError::BadRange {
                axis: "x (log scale)",
                ..
            })
        ));
        // One lambda: half a decade either side, still ticked.
        let mut one = sp.clone();
        one.series[0].points.truncate(1);
        one.series[0].rings = vec![0];
        assert!(line_chart(&one).is_ok());
    }

    #[test]
    fn grid_places_panels_and_caption_adds_text() {
        let red = Canvas::new(10, 10, Rgb::RED).unwrap();
        let blue = Canvas::new(6, 10, Rgb::BLUE).unwrap();
        let g = panel_grid(&[red.clone(), blue, red], 2, 4, Rgb::WHITE).unwrap();
        assert_eq!((g.width(), g.height()), (2 * 10 + 3 * 4, 2 * 10 + 3 * 4));
        assert_eq!(g.get(4, 4), Some(Rgb::RED));
        assert_eq!(g.get(18 + 2, 4), Some(Rgb::BLUE)); // centred: 2 px in
        assert_eq!(g.get(18, 4), Some(Rgb::WHITE));
        assert_eq!(g.get(4, 18), Some(Rgb::RED));
        assert_eq!(g.get(20, 18), Some(Rgb::WHITE)); // no fourth panel
        assert!(panel_grid(&[], 2, 4, Rgb::WHITE).is_err());

        let cap = with_caption(&g, "Figure 1: panels", 1, CaptionPos::Bottom).unwrap();
        assert!(cap.height() > g.height());
        assert_eq!(cap.crop(0, 0, g.width(), g.height()).unwrap(), g);
        let strip = &cap.pixels()[3 * g.width() * g.height()..];
        assert!(strip.chunks(3).any(|p| p[0] < 64), "caption has no ink");
        assert_eq!(
            wrap("aa bb cc\ndddddd", 5.0, |l| l.chars().count() as f64),
            vec!["aa bb", "cc", "ddddd", "d"]
        );
    }
}
