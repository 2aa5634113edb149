//! lp: list prediction for motion planning (CONSEQOPT), as cached YAML pipelines.
//!
//! Layers, imports pointing down only (see the README):
//! - [`pipeline`]: YAML spec -> resolved DAG, cache keys, artifact store, scheduling.
//! - [`stages`]: the shared stages, generic over a domain.
//! - [`domains`]: one folder per case study.
//! - [`predict`]: a trained list's predictions for new environments (`lp predict`).
//! - plain libraries with no IO: `learn`, `planning`, `features`, `plot`.

pub mod compare;
pub mod domains;
pub mod features;
pub mod io;
pub mod learn;
pub mod names;
pub mod params;
pub mod pipeline;
pub mod planning;
pub mod plot;
pub mod predict;
pub mod progress;
pub mod rng;
pub mod stages;
pub mod sweep;
pub mod table;
#[cfg(test)]
mod testing;
