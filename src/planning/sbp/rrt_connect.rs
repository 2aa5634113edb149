//! RRT-Connect (Kuffner & LaValle 2000), as OMPL's `geometric::RRTConnect::solve`.
//!
//! Two trees, rooted at the start and at the goal, take turns: the active tree extends by at
//! most `range` towards a uniform sample, then the other tree extends towards the new state
//! repeatedly ("connect") until it reaches it or is trapped. The trees are joined when the
//! connect reaches the new state; the path is the start tree's branch, then the goal tree's
//! (one of the two coincident states dropped, as OMPL does). It stops at the first solution.
//!
//! Check counts follow OMPL: the goal state costs one check when it enters the goal tree
//! (`PlannerInputStates::nextGoal`); an extension of the start tree is
//! `checkMotion(near, new)`; an extension of the goal tree is `isValid(new)` followed by
//! `checkMotion(new, near)` (which checks `near` again), because motions into the goal tree run
//! backwards.

use super::nn::NearestNeighbors;
use super::space::{
    path_length, Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{goal_is_valid, resolve_range, start_is_valid, Tree, NONE};
use crate::rng::Rng;

/// OMPL's `RRTConnect` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtConnectParams {
    /// The longest motion added to either tree (0: 20% of the space's maximum extent).
    pub range: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Grow {
    Trapped,
    Advanced,
    Reached,
}

/// OMPL's `growTree`: extends `tree` towards `r`; returns the outcome and the new node.
fn grow<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    tree: &mut Tree<D, N>,
    from_start: bool,
    r: &[f64; D],
    range: f64,
) -> (Grow, u32, [f64; D])
where
    V: StateValidityChecker<D> + ?Sized,
    N: NearestNeighbors<D> + Default,
{
    let n = tree.nearest(r);
    let ns = tree.states[n as usize];
    let d = si.space.distance(&ns, r);
    let (x, reach) = if d > range {
        let x = si.space.interpolate(&ns, r, range / d);
        if x == ns {
            return (Grow::Trapped, n, x);
        }
        (x, false)
    } else {
        (*r, true)
    };
    let valid = if from_start {
        si.check_motion(&ns, &x)
    } else {
        si.is_valid(&x) && si.check_motion(&x, &ns)
    };
    if !valid {
        return (Grow::Trapped, n, x);
    }
    let m = tree.add(x, n);
    (if reach { Grow::Reached } else { Grow::Advanced }, m, x)
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &RrtConnectParams,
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
    let mut t_start = Tree::<D, N>::new();
    let mut t_goal = Tree::<D, N>::new();
    t_start.add(problem.start, NONE);
    let mut start_tree = true;
    let mut goal_tried = false;
    let mut iterations = 0u64;
    let mut solution: Option<(u32, u32)> = None;
    let mut status = Status::Timeout;
    while !si.should_stop_at(iterations) {
        iterations += 1;
        let grow_start = start_tree;
        start_tree = !start_tree;
        if t_goal.len() == 0 {
            // The single goal state is offered once (`nextGoal`, one check).
            if !goal_tried {
                goal_tried = true;
                if goal_is_valid(si, problem) {
                    t_goal.add(problem.goal, NONE);
                }
            }
            if t_goal.len() == 0 {
                status = Status::InvalidGoal;
                break;
            }
        }
        let r = si.space.sample_uniform(rng);
        let (gs, added, xs) = if grow_start {
            grow(si, &mut t_start, true, &r, range)
        } else {
            grow(si, &mut t_goal, false, &r, range)
        };
        if gs == Grow::Trapped {
            continue;
        }
        // If not reached, connect towards the new state instead of the sample.
        let target = if gs == Grow::Reached { r } else { xs };
        // The other tree grows from the other end, towards the target, until it reaches it
        // or is trapped (OMPL's connect loop, which does not test the termination condition).
        let other_from_start = !grow_start;
        let last = loop {
            let (g, m, _) = if other_from_start {
                grow(si, &mut t_start, true, &target, range)
            } else {
                grow(si, &mut t_goal, false, &target, range)
            };
            if g != Grow::Advanced {
                break (g, m);
            }
        };
        if last.0 == Grow::Reached {
            // tgi.start is the side of the connecting tree.
            let (mut s_node, mut g_node) = if other_from_start {
                (last.1, added)
            } else {
                (added, last.1)
            };
            // Step back once to avoid the duplicated state.
            let sp = t_start.parent[s_node as usize];
            if sp != NONE {
                s_node = sp;
            } else {
                g_node = t_goal.parent[g_node as usize];
            }
            solution = Some((s_node, g_node));
            break;
        }
    }
    let edges = if record_edges {
        let mut e = t_start.edges();
        e.extend(t_goal.edges().into_iter().map(|(p, c)| (c, p)));
        e
    } else {
        Vec::new()
    };
    match solution {
        Some((s_node, g_node)) => {
            let mut path = t_start.path_from_root(s_node);
            let mut back = t_goal.path_from_root(g_node);
            back.reverse();
            path.extend(back);
            progress.record(si, path_length(&path));
            progress.finish(si, Status::ExactSolution, path, iterations, edges)
        }
        None => progress.finish(si, status, Vec::new(), iterations, edges),
    }
}
