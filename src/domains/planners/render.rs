//! phi(x) of case study D: the HoG of the environment's image.
//!
//! The image covers the square `[0, 2000]^2` plus `margin` units on every side at
//! `px_per_unit` (defaults: 100 units, 0.2 px a unit, so 1 px = 5 units and 440 x 440
//! pixels; see `FeatureParams`), discs painted 1.0 with exact area coverage at their
//! edges (`features::raster`), free space 0.0, row 0 at the top (y = 2100). The HoG is
//! `features::hog` (scikit-image's algorithm, tested against it).

use crate::domains::{DomainError, ParamError};
use crate::features::hog::{hog, hog_layout, HogParams};
use crate::features::raster::{Frame, Image};
use crate::planning::discs2d::{DiscWorld, CASE_D_SIDE};

use super::FeatureParams;

fn frame(p: &FeatureParams) -> Result<Frame, DomainError> {
    Frame::covering(
        -p.margin,
        CASE_D_SIDE + p.margin,
        -p.margin,
        CASE_D_SIDE + p.margin,
        p.px_per_unit,
    )
    .map_err(|e| DomainError::Param(ParamError::new("px_per_unit", e.to_string())))
}

fn hog_params(p: &FeatureParams) -> HogParams {
    HogParams {
        orientations: p.bins,
        cell_rows: p.cell,
        cell_cols: p.cell,
        block_rows: p.block,
        block_cols: p.block,
    }
}

/// Length of phi for these params (1764 with the defaults).
pub fn dim(p: &FeatureParams) -> Result<usize, DomainError> {
    let f = frame(p)?;
    hog_layout(f.rows, f.cols, &hog_params(p))
        .map(|l| l.len)
        .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))
}

/// The environment's image.
pub fn render(w: &DiscWorld, p: &FeatureParams) -> Result<Image, DomainError> {
    let mut img = Image::new(frame(p)?);
    for d in w.discs() {
        img.fill_disc(d[0], d[1], d[2], 1.0)
            .map_err(|e| DomainError::Data(format!("disc {d:?}: {e}")))?;
    }
    Ok(img)
}

/// phi(x): the HoG of [`render`].
pub fn phi(w: &DiscWorld, p: &FeatureParams) -> Result<Vec<f64>, DomainError> {
    let img = render(w, p)?;
    hog(&img.data, img.rows(), img.cols(), &hog_params(p))
        .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))
}
