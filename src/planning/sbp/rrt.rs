//! RRT (LaValle 1998), as OMPL's `geometric::RRT::solve`.
//!
//! Each iteration samples the goal with probability `goal_bias`, else a uniform state;
//! extends the nearest node towards it by at most `range`; and adds the new state if the
//! motion is valid. It stops at the first node that reaches the goal (a goal sample within
//! `range` of the tree), like OMPL's, which is not an optimising planner.

use super::nn::NearestNeighbors;
use super::space::{
    Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{resolve_range, start_is_valid, Tree, NONE};
use crate::rng::Rng;

/// OMPL's `RRT` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtParams {
    /// The longest motion added to the tree (0: 20% of the space's maximum extent).
    pub range: f64,
    /// Probability of sampling the goal (OMPL default 0.05).
    pub goal_bias: f64,
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &RrtParams,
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
    let range = resolve_range(p.range, si);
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
        let d = si.space.distance(&ns, &r);
        let x = if d > range {
            si.space.interpolate(&ns, &r, range / d)
        } else {
            r
        };
        if si.check_motion(&ns, &x) {
            let m = tree.add(x, n);
            if problem.is_goal(&x) {
                solution = Some(m);
                break;
            }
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
            progress.record(si, super::space::path_length(&path));
            progress.finish(si, Status::ExactSolution, path, iterations, edges)
        }
        None => progress.finish(si, Status::Timeout, Vec::new(), iterations, edges),
    }
}
