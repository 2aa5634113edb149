//! Motion planning algorithms and geometry, as plain library code (no IO):
//! CHOMP over square obstacles (case A), a planar arm on a lattice searched by
//! MHA* (case C).

pub mod arm2d;
pub mod chomp;
pub mod discs2d;
pub mod mha_star;
pub mod sbp;
pub mod squares2d;
