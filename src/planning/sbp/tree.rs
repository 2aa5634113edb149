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

/// Each node's children as an intrusive doubly linked list over the node indices (RRT*'s
/// tree, LBT-RRT's `T_apx`, BIT*'s tree): O(1) link and unlink, a node's children in the
/// order last linked first. The parent of each node is the caller's (each planner keeps its
/// own), so `unlink` is told it.
#[derive(Debug, Clone, Default)]
pub(crate) struct Children {
    first: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
}

impl Children {
    pub fn with_capacity(n: usize) -> Self {
        Children {
            first: Vec::with_capacity(n),
            next: Vec::with_capacity(n),
            prev: Vec::with_capacity(n),
        }
    }

    /// Room for one more node, with no children and in no list.
    pub fn push(&mut self) {
        self.first.push(NONE);
        self.next.push(NONE);
        self.prev.push(NONE);
    }

    /// `c` (in no list) becomes `p`'s first child.
    pub fn link(&mut self, c: u32, p: u32) {
        let (ci, pi) = (c as usize, p as usize);
        let head = self.first[pi];
        self.next[ci] = head;
        self.prev[ci] = NONE;
        if head != NONE {
            self.prev[head as usize] = c;
        }
        self.first[pi] = c;
    }

    /// `c` leaves the list of its parent `p`.
    pub fn unlink(&mut self, c: u32, p: u32) {
        let ci = c as usize;
        let (prev, next) = (self.prev[ci], self.next[ci]);
        if prev != NONE {
            self.next[prev as usize] = next;
        } else {
            self.first[p as usize] = next;
        }
        if next != NONE {
            self.prev[next as usize] = prev;
        }
        self.next[ci] = NONE;
        self.prev[ci] = NONE;
    }

    pub fn has_children(&self, p: u32) -> bool {
        self.first[p as usize] != NONE
    }

    /// `p`'s first child (`NONE`: none).
    pub fn first(&self, p: u32) -> u32 {
        self.first[p as usize]
    }

    /// The child after `c` in its parent's list (`NONE`: the last).
    pub fn next(&self, c: u32) -> u32 {
        self.next[c as usize]
    }

    /// Appends `p`'s children to `out`, in list order.
    pub fn append(&self, p: u32, out: &mut Vec<u32>) {
        let mut c = self.first[p as usize];
        while c != NONE {
            out.push(c);
            c = self.next[c as usize];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kids(ch: &Children, p: u32) -> Vec<u32> {
        let mut out = Vec::new();
        ch.append(p, &mut out);
        out
    }

    #[test]
    fn child_lists_link_first_and_unlink_anywhere() {
        let mut ch = Children::with_capacity(0);
        for _ in 0..6 {
            ch.push();
        }
        for c in 1..=4 {
            ch.link(c, 0);
        }
        assert_eq!(kids(&ch, 0), [4, 3, 2, 1]);
        ch.unlink(3, 0); // the middle
        assert_eq!(kids(&ch, 0), [4, 2, 1]);
        ch.unlink(4, 0); // the head
        ch.unlink(1, 0); // the tail
        assert_eq!(kids(&ch, 0), [2]);
        ch.link(4, 5); // moved under another parent
        ch.link(3, 5);
        assert_eq!(kids(&ch, 5), [3, 4]);
        assert_eq!((ch.first(5), ch.next(3), ch.next(4)), (3, 4, NONE));
        ch.unlink(2, 0);
        assert!(!ch.has_children(0) && ch.has_children(5));
        ch.link(1, 0); // an unlinked node links again cleanly
        assert_eq!(kids(&ch, 0), [1]);
        assert_eq!(kids(&ch, 5), [3, 4]);
    }
}
