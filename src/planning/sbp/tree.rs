//! The flat tree the RRT family grows: states, parent indices and a nearest-neighbour
//! structure, indexed by `u32`; plus the helpers every planner shares (the start check,
//! OMPL's default range).

use super::nn::NearestNeighbors;
use super::space::{Problem, SpaceInformation, StateValidityChecker};

/// No parent / no node.
pub(crate) const NONE: u32 = u32::MAX;

/// OMPL's `magic::MAX_MOTION_LENGTH_AS_SPACE_EXTENT_FRACTION`: a range of 0 means 20% of the
/// space's maximum extent (`SelfConfig::configurePlannerRange`).
pub(crate) const DEFAULT_RANGE_FRACTION: f64 = 0.2;

/// OMPL's `magic::MAX_VALID_SAMPLE_ATTEMPTS`.
pub(crate) const MAX_VALID_SAMPLE_ATTEMPTS: u64 = 100;

/// The range a planner uses: `range`, or OMPL's default when `range` is (near) zero.
pub(crate) fn resolve_range<const D: usize, V: StateValidityChecker<D> + ?Sized>(
    range: f64,
    si: &SpaceInformation<'_, D, V>,
) -> f64 {
    if range < f64::EPSILON {
        si.space.maximum_extent() * DEFAULT_RANGE_FRACTION
    } else {
        range
    }
}

/// OMPL's `PlannerInputStates::nextStart`: the start counts if it is inside the bounds and
/// valid (one state check, skipped when out of bounds).
pub(crate) fn start_is_valid<const D: usize, V: StateValidityChecker<D> + ?Sized>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
) -> bool {
    si.space.satisfies_bounds(&problem.start) && si.is_valid(&problem.start)
}

/// `PlannerInputStates::nextGoal` for a single goal state: the same test for the goal.
pub(crate) fn goal_is_valid<const D: usize, V: StateValidityChecker<D> + ?Sized>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
) -> bool {
    si.space.satisfies_bounds(&problem.goal) && si.is_valid(&problem.goal)
}

/// States, parents and a nearest-neighbour structure over them.
pub(crate) struct Tree<const D: usize, N> {
    pub states: Vec<[f64; D]>,
    pub parent: Vec<u32>,
    pub nn: N,
}

impl<const D: usize, N: NearestNeighbors<D> + Default> Tree<D, N> {
    pub fn new() -> Self {
        Tree {
            states: Vec::with_capacity(1024),
            parent: Vec::with_capacity(1024),
            nn: N::default(),
        }
    }

    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Adds a node (and indexes it for nearest-neighbour queries).
    pub fn add(&mut self, s: [f64; D], parent: u32) -> u32 {
        let i = self.states.len() as u32;
        self.states.push(s);
        self.parent.push(parent);
        self.nn.add(&s, i);
        i
    }

    /// The nearest node to `q` (the tree must not be empty).
    pub fn nearest(&self, q: &[f64; D]) -> u32 {
        self.nn.nearest(q).map(|(i, _)| i).unwrap_or(0)
    }

    /// The states from the root to `i`, root first.
    pub fn path_from_root(&self, i: u32) -> Vec<[f64; D]> {
        let mut path = Vec::new();
        let mut at = i;
        while at != NONE && (at as usize) < self.states.len() {
            path.push(self.states[at as usize]);
            at = self.parent[at as usize];
            if path.len() > self.states.len() {
                break; // a cycle cannot happen, but never loop forever
            }
        }
        path.reverse();
        path
    }

    /// Every `(parent, child)` edge.
    pub fn edges(&self) -> Vec<([f64; D], [f64; D])> {
        self.parent
            .iter()
            .enumerate()
            .filter(|&(_, &p)| p != NONE)
            .map(|(c, &p)| (self.states[p as usize], self.states[c]))
            .collect()
    }
}
