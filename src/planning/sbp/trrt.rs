//! T-RRT, transition-based RRT (Jaillet, Cortés & Siméon 2010), as OMPL's `geometric::TRRT`.
//!
//! An RRT whose extensions pass two filters after the motion check: *minimum expansion
//! control* (an extension no longer than `frontier_threshold` refines rather than explores, and
//! is refused while refining nodes exceed `frontier_node_ratio` times the exploring ones) and
//! the *transition test* (a motion of cost `dc` is accepted with probability `exp(-dc / T)`:
//! above 1/2 it passes and cools `T` by `exp(dc / (0.1 * cost range))`, below it fails and heats
//! `T` by `exp(temp_change_factor)`; a cost below 1e-4 always passes). It stops at the first
//! solution.
//!
//! **The cost map** (*decision*): OMPL's TRRT, given no optimisation objective, uses
//! `MechanicalWorkOptimizationObjective(path_length_weight = 1e-5)`, whose state cost is 1
//! everywhere, with motion cost `max(c(s2) - c(s1), 0) + path_length_weight * |s2 - s1|`. A disc
//! world has no cost field beyond collision, so lp uses that objective unchanged: every state
//! costs 1, a motion costs `path_length_weight * length`, and the cost range (worst minus best
//! state cost in the tree) is 0. Consequence, as in OMPL: with the default weight a motion of
//! case study D costs at most 0.02, `exp(-0.02 / T) > 1/2` for every temperature of Table 11, so
//! the transition test always passes and never changes `T`; T-RRT behaves as RRT with minimum
//! expansion control. `path_length_weight = 1` reproduces OMPL's TRRT under a
//! `PathLengthOptimizationObjective` (state cost 0, motion cost = length), where the temperature
//! matters: it rises from `init_temperature` until motions of about `range` pass.

use super::nn::NearestNeighbors;
use super::space::{
    path_length, Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{resolve_range, start_is_valid, Tree, NONE};
use crate::rng::Rng;

/// OMPL's cost-planner range factor (`magic::COST_MAX_MOTION_LENGTH_AS_SPACE_EXTENT_FRACTION`).
const COST_RANGE_FRACTION: f64 = 0.175;

/// OMPL's `TRRT` parameters (all declared with OMPL's names and defaults), plus the weight of
/// its default objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrrtParams {
    /// The longest motion (0: OMPL's default for cost planners, 0.175 * 0.2 * extent).
    pub range: f64,
    pub goal_bias: f64,
    /// Initial temperature (OMPL default 100; Table 11 sets it).
    pub init_temperature: f64,
    /// Refining-to-exploring node ratio bound (OMPL default 0.1).
    pub frontier_node_ratio: f64,
    /// Extensions longer than this explore (0: 1% of the space's maximum extent).
    pub frontier_threshold: f64,
    /// Failed transitions heat `T` by `exp(temp_change_factor)` (OMPL default 0.1).
    pub temp_change_factor: f64,
    /// Motions whose cost is not below this are refused (OMPL default infinity).
    pub cost_threshold: f64,
    /// `MechanicalWorkOptimizationObjective`'s path-length weight (OMPL default 1e-5).
    pub path_length_weight: f64,
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &TrrtParams,
    rng: &mut Rng,
    record_edges: bool,
) -> SolveResult<D>
where
    V: StateValidityChecker<D> + ?Sized,
    N: NearestNeighbors<D> + Default,
{
    let mut progress = Progress::new();
    if !start_is_valid(si, problem) {
        return progress.finish(si, Status::InvalidStart, Vec::new(), 0, Vec::new());
    }
    let range = if p.range < f64::EPSILON {
        resolve_range(0.0, si) * COST_RANGE_FRACTION
    } else {
        p.range
    };
    let frontier_threshold = if p.frontier_threshold < f64::EPSILON {
        si.space.maximum_extent() * 0.01
    } else {
        p.frontier_threshold
    };
    let temp_change = p.temp_change_factor.exp();
    let mut temp = p.init_temperature;
    let (mut frontier, mut nonfrontier) = (1u64, 1u64);
    // The constant cost map: every state costs 1, so the best and worst state costs in the
    // tree are both 1 and no motion climbs (c(new) - c(near) = 0).
    let (best_cost, worst_cost) = (1.0_f64, 1.0_f64);
    let cost_rise = 0.0_f64;

    let mut tree = Tree::<D, N>::new();
    tree.add(problem.start, NONE);
    let mut iterations = 0u64;
    let mut solution = None;
    while !si.should_stop_at(iterations) {
        iterations += 1;
        let r = if rng.uniform() < p.goal_bias {
            problem.goal
        } else {
            si.space.sample_uniform(rng)
        };
        let n = tree.nearest(&r);
        let ns = tree.states[n as usize];
        let mut d = si.space.distance(&ns, &r);
        let x = if d > range {
            let x = si.space.interpolate(&ns, &r, range / d);
            d = si.space.distance(&ns, &x);
            x
        } else {
            r
        };
        if !si.check_motion(&ns, &x) {
            continue;
        }
        // Minimum expansion control.
        if d > frontier_threshold {
            frontier += 1;
        } else {
            if nonfrontier as f64 / frontier as f64 > p.frontier_node_ratio {
                continue;
            }
            nonfrontier += 1;
        }
        // Transition test on the mechanical-work motion cost.
        let dc = cost_rise + p.path_length_weight * d;
        let pass = if dc >= p.cost_threshold {
            false
        } else if dc < 1e-4 {
            true
        } else if (-dc / temp).exp() > 0.5 {
            let cost_range = worst_cost - best_cost;
            if cost_range.abs() > 1e-4 {
                temp /= (dc / (0.1 * cost_range)).exp();
            }
            true
        } else {
            temp *= temp_change;
            false
        };
        if !pass {
            continue;
        }
        let m = tree.add(x, n);
        if problem.is_goal(&x) {
            solution = Some(m);
            break;
        }
    }
    let edges = if record_edges {
        tree.edges()
    } else {
        Vec::new()
    };
    match solution {
        Some(m) => {
            let path = tree.path_from_root(m);
            progress.record(si, path_length(&path));
            progress.finish(si, Status::ExactSolution, path, iterations, edges)
        }
        None => progress.finish(si, Status::Timeout, Vec::new(), iterations, edges),
    }
}
