//! phi(x) of case study C: the HoG of the environment's image.
//!
//! Why it is shaped this way: the paper renders the box at 1 px = 1e-3 units
//! (600 rows x 800 columns) and takes a HoG with cells of 100 x 75 pixels; the
//! rendering ([`crate::features::raster`], blocks = 1.0 with exact area coverage
//! at their edges, free = 0.0, row 0 at y = +0.3, column 0 at x = -0.4) and the
//! HoG ([`crate::features::hog`], scikit-image's algorithm) are shared library
//! code, and this module only fixes the frame and the parameters.

use crate::domains::{DomainError, ParamError};
use crate::features::hog::{hog, hog_layout, HogParams};
use crate::features::raster::{Frame, Image};

use super::env::{ArmEnv, BOUNDS};
use super::FeatureParams;

/// The image frame of the box at `px_per_unit`.
pub fn frame(px_per_unit: f64) -> Result<Frame, DomainError> {
    Frame::covering(
        BOUNDS.x_min,
        BOUNDS.x_max,
        BOUNDS.y_min,
        BOUNDS.y_max,
        px_per_unit,
    )
    .map_err(|e| DomainError::Param(ParamError::new("px_per_unit", e.to_string())))
}

impl FeatureParams {
    pub fn hog_params(&self) -> HogParams {
        HogParams {
            orientations: self.bins,
            cell_rows: self.cell_rows,
            cell_cols: self.cell_cols,
            block_rows: self.block,
            block_cols: self.block,
        }
    }

    /// Length of phi for these params.
    pub fn dim(&self) -> Result<usize, DomainError> {
        let f = frame(self.px_per_unit)?;
        hog_layout(f.rows, f.cols, &self.hog_params())
            .map(|l| l.len)
            .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))
    }
}

/// The environment's image: both blocks painted 1.0 on 0.0.
pub fn render(env: &ArmEnv, px_per_unit: f64) -> Result<Image, DomainError> {
    let mut img = Image::new(frame(px_per_unit)?);
    for b in env.blocks() {
        img.fill_rect(b.x_min, b.x_max, b.y_min, b.y_max, 1.0)
            .map_err(|e| DomainError::Data(format!("env {}: {e}", env.env_id)))?;
    }
    Ok(img)
}

/// phi(x): the HoG of [`render`].
pub fn phi(env: &ArmEnv, p: &FeatureParams) -> Result<Vec<f64>, DomainError> {
    let img = render(env, p.px_per_unit)?;
    hog(&img.data, img.rows(), img.cols(), &p.hog_params())
        .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))
}
