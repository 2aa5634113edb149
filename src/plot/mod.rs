//! A small raster plotting library for lp's reports.
//!
//! Reports need a handful of PNG figures (loss against list size, environments
//! with coloured trajectories), not a plotting framework, so this module owns the
//! drawing and the layout, and leaves the file format and the font to libraries:
//!
//! - [`canvas`]: an RGB8 [`Canvas`] with anti-aliased shapes and a world-to-pixel
//!   [`Viewport`] (y up), enough to draw obstacles and trajectories;
//! - [`font`]: proportional, anti-aliased text in the bundled DejaVu Sans
//!   (`assets/fonts/`, embedded), rasterised by `ab_glyph`, with the widths that
//!   layout needs; it covers Greek, so labels can use the paper's symbols;
//! - [`png`]: PNG encoding through the `png` crate, byte-deterministic;
//! - [`chart`]: [`line_chart`] (mean loss against list size with confidence
//!   intervals as error bars or a shaded band; a log x axis for lambda),
//!   [`panel_grid`] and [`with_caption`] for composing figures.
//!
//! Everything is pure: no files, no printing. Bad input (zero-sized canvases,
//! degenerate ranges, non-finite data) is a [`PlotError`]; drawing calls clip
//! silently, as a pen leaving the paper would.

pub mod canvas;
pub mod chart;
pub mod font;
pub mod png;

pub use self::png::encode_png;
pub use canvas::{Canvas, PixelRect, Rgb, Viewport};
pub use chart::{
    level_colour, line_chart, log_label, log_ticks, panel_grid, with_caption, CaptionPos,
    LineChartSpec, Point, Series, BAND_ALPHA, PALETTE,
};
pub use font::{metrics, text_width, LineMetrics};

/// What can go wrong when building a figure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    #[error("canvas size {width}x{height} is invalid (each side must be 1..={max})")]
    BadSize {
        width: usize,
        height: usize,
        max: usize,
    },
    #[error("the axis labels of a {width}x{height} chart leave no room to plot in")]
    NoRoom { width: usize, height: usize },
    #[error("{axis} range [{min}, {max}] is empty or not finite")]
    BadRange {
        axis: &'static str,
        min: f64,
        max: f64,
    },
    #[error("series `{series}` point {index} has a non-finite value")]
    NonFinite { series: String, index: usize },
    #[error("the chart has no data points")]
    NoData,
    #[error("panel grid: {0}")]
    BadGrid(&'static str),
}
