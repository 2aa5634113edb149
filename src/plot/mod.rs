//! A tiny, dependency-free raster plotting library for lp's reports.
//!
//! Reports need a handful of PNG figures (loss against list size, environments
//! with coloured trajectories), not a plotting framework, so this module owns the
//! whole path from shapes to bytes in a few hundred lines instead of pulling in an
//! image or font stack:
//!
//! - [`canvas`]: an RGB8 [`Canvas`] with anti-aliased shapes and a world-to-pixel
//!   [`Viewport`] (y up), enough to draw obstacles and trajectories;
//! - [`font`]: an embedded 5x7 ASCII bitmap font scaled by an integer factor;
//! - [`png`]: a PNG encoder with its own CRC-32, Adler-32 and DEFLATE (LZ77 with
//!   fixed Huffman codes, stored blocks when those are shorter), byte-deterministic;
//! - [`chart`]: [`line_chart`] (mean loss against list size with confidence
//!   intervals), [`panel_grid`] and [`with_caption`] for composing figures.
//!
//! Everything is pure: no files, no printing. Bad input (zero-sized canvases,
//! degenerate ranges, non-finite data) is a [`PlotError`]; drawing calls clip
//! silently, as a pen leaving the paper would.

pub mod canvas;
pub mod chart;
pub mod font;
pub mod png;

pub use canvas::{Canvas, PixelRect, Rgb, Viewport};
pub use chart::{
    level_colour, line_chart, panel_grid, with_caption, CaptionPos, LineChartSpec, Point, Series,
    PALETTE,
};
pub use png::encode_png;

/// What can go wrong when building a figure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    #[error("canvas size {width}x{height} is invalid (each side must be 1..={max})")]
    BadSize {
        width: usize,
        height: usize,
        max: usize,
    },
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
