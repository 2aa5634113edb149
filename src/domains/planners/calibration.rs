//! The default work budget of case study D: for each planner of Table 11, the state
//! checks OMPL's C++ implementation performs in the paper's 0.05 s.
//!
//! Measured with `scripts/ompl/run` (OMPL 1.5.2, this repository's 2-core machine,
//! 50 environments x 2 seeds per planner; see scripts/ompl/README.md, "Calibration"):
//! the median over the runs that used the whole 0.05 s of `checks x 0.05 / cpu seconds`
//! (the checks an unshared core does in 0.05 s), rounded to 1,000. The machine was
//! loaded while it was measured (load average about 2.6 on 2 cores); the CPU-time
//! normalisation corrects for that, so the figures are the best estimate this machine
//! gives, not a fresh measurement on an idle core.
//!
//! Why one budget per planner and not one for all: a check budget is not a time budget.
//! The work a planner does between checks differs by family and configuration (RRT*'s
//! neighbourhoods grow with `rewire_factor`, BIT* spends most of its time on its graph),
//! so in 0.05 s OMPL's RRT* with a long range does 440k checks, its BIT* about 20k. One
//! shared budget would give BIT* eight times the work the paper's planners had, and RRT*
//! a third of it.
//!
//! The non-optimising planners (RRT, RRT-Connect, EST, T-RRT) stop at their first
//! solution, which they find in a few thousand checks; their budget matters only where
//! they find none, and there OMPL's runs give one figure per family (all 10
//! configurations alike).

use crate::planning::sbp::Family;

/// Checks in 0.05 s of OMPL 1.5 C++ for Table 11's configuration `config` (1..=10) of
/// `family`.
pub fn checks_in_50ms(family: Family, config: u32) -> u64 {
    let per_config: [u64; 10] = match family {
        Family::Rrt => [110_000; 10],
        Family::RrtConnect => [119_000; 10],
        Family::Est => [237_000; 10],
        Family::Trrt => [140_000; 10],
        Family::LbtRrt => [
            57_000, 236_000, 141_000, 48_000, 248_000, 150_000, 50_000, 243_000, 147_000, 51_000,
        ],
        Family::RrtStar => [
            440_000, 177_000, 98_000, 96_000, 420_000, 321_000, 298_000, 436_000, 382_000, 387_000,
        ],
        Family::InformedRrtStar => [
            316_000, 315_000, 288_000, 275_000, 278_000, 282_000, 277_000, 279_000, 276_000,
            278_000,
        ],
        Family::RrtStarTunnel => [
            280_000, 180_000, 85_000, 97_000, 135_000, 303_000, 215_000, 330_000, 179_000, 382_000,
        ],
        Family::RrtStarObstacle => [
            366_000, 144_000, 71_000, 85_000, 353_000, 299_000, 278_000, 393_000, 335_000, 349_000,
        ],
        Family::BitStar => [
            19_000, 32_000, 47_000, 91_000, 19_000, 20_000, 21_000, 31_000, 27_000, 21_000,
        ],
    };
    per_config[(config.clamp(1, 10) - 1) as usize]
}

/// The family's median, for planners that are not one of Table 11's configurations.
pub fn family_median(family: Family) -> u64 {
    match family {
        Family::Rrt => 110_000,
        Family::RrtConnect => 119_000,
        Family::Est => 237_000,
        Family::Trrt => 140_000,
        Family::LbtRrt => 134_000,
        Family::RrtStar => 330_000,
        Family::InformedRrtStar => 286_000,
        Family::RrtStarTunnel => 213_000,
        Family::RrtStarObstacle => 302_000,
        Family::BitStar => 26_000,
    }
}
