//! Image features of environments: rasterising shapes and Histograms of Oriented
//! Gradients (HoG, equal to scikit-image's), as plain library code.

pub mod hog;
pub mod raster;
