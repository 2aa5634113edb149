//! The planning interfaces, as OMPL divides them: a state space, a state validity checker,
//! a motion validator, a problem and a termination condition.
//!
//! Why it is shaped this way:
//!
//! - **One concrete space, [`RealVectorSpace<D>`]**, a box in R^D with the Euclidean metric
//!   (OMPL's `RealVectorStateSpace`), generic over the dimension `D`, so a 3D point or an arm's
//!   joint box reuses every planner. It is a struct rather than a trait because the
//!   nearest-neighbour kd-tree, RRT*'s ball volume and the informed (ellipsoidal) sampler all
//!   assume that metric; a trait would promise an abstraction they cannot honour. States are
//!   `[f64; D]`, copied by value, so the planners' trees are flat arrays of states.
//! - **Validity is the only domain hook**: [`StateValidityChecker`] (`is_valid`, and
//!   `clearance`, which RRT* Obstacle's sampler needs). Everything a planner asks of the world
//!   goes through [`SpaceInformation`], which counts the questions: one *state check* per call
//!   of `is_valid` or `clearance`, exactly where OMPL would call its validity checker
//!   (start and goal checks of `PlannerInputStates`, valid-state samplers, and every state a
//!   motion validator tests).
//! - **The motion validator is OMPL's `DiscreteMotionValidator::checkMotion(s1, s2)`**: `s1` is
//!   assumed valid; `s2` is checked first, then the interior states `j / n` for
//!   `n = ceil(|s2 - s1| / longest_valid_segment)`, in the same bisection order (a FIFO of
//!   index ranges, testing each range's midpoint), stopping at the first invalid one. A valid
//!   motion costs `max(n, 1)` checks, and an invalid one the same number OMPL would spend.
//!   `longest_valid_segment = resolution * maximum_extent`, `resolution` being OMPL's
//!   `setStateValidityCheckingResolution` (a fraction of the space's diagonal).
//! - **The termination condition** is evaluated where OMPL's planners evaluate their
//!   `PlannerTerminationCondition` (at the top of each iteration), so a planner may overshoot a
//!   check budget by the checks of one iteration, as OMPL's overshoot a time limit.

use std::time::{Duration, Instant};

use crate::rng::Rng;

/// Why a space, problem or set of options is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    #[error("bound {axis} of the state space must be finite with low < high, got [{low}, {high}]")]
    Bounds { axis: usize, low: f64, high: f64 },
    #[error("the {which} state has a non-finite coordinate: {state:?}")]
    NonFinite {
        which: &'static str,
        state: Vec<f64>,
    },
    #[error("resolution must be a fraction of the space extent in (0, 1), got {0}")]
    Resolution(f64),
    #[error("wall-clock budget must be a finite number of seconds >= 0, got {0}")]
    WallClock(f64),
}

/// A box in R^D with the Euclidean metric (OMPL's `RealVectorStateSpace`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealVectorSpace<const D: usize> {
    low: [f64; D],
    high: [f64; D],
}

impl<const D: usize> RealVectorSpace<D> {
    /// The box `[low_i, high_i]` on each axis; every bound finite and `low_i < high_i`.
    pub fn new(low: [f64; D], high: [f64; D]) -> Result<Self, SpaceError> {
        for axis in 0..D {
            if !(low[axis].is_finite() && high[axis].is_finite() && low[axis] < high[axis]) {
                return Err(SpaceError::Bounds {
                    axis,
                    low: low[axis],
                    high: high[axis],
                });
            }
        }
        Ok(RealVectorSpace { low, high })
    }

    pub fn low(&self) -> &[f64; D] {
        &self.low
    }

    pub fn high(&self) -> &[f64; D] {
        &self.high
    }

    pub fn dimension(&self) -> usize {
        D
    }

    /// The length of the box's diagonal (OMPL's `getMaximumExtent`).
    pub fn maximum_extent(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..D {
            let d = self.high[i] - self.low[i];
            e += d * d;
        }
        e.sqrt()
    }

    /// The box's volume (OMPL's `getMeasure`).
    pub fn measure(&self) -> f64 {
        (0..D).map(|i| self.high[i] - self.low[i]).product()
    }

    #[inline]
    pub fn distance(&self, a: &[f64; D], b: &[f64; D]) -> f64 {
        distance2(a, b).sqrt()
    }

    /// `a + t (b - a)`, OMPL's `interpolate`.
    #[inline]
    pub fn interpolate(&self, a: &[f64; D], b: &[f64; D], t: f64) -> [f64; D] {
        let mut s = [0.0; D];
        for i in 0..D {
            s[i] = a[i] + (b[i] - a[i]) * t;
        }
        s
    }

    /// Inside the closed box (OMPL's `satisfiesBounds`).
    #[inline]
    pub fn satisfies_bounds(&self, s: &[f64; D]) -> bool {
        (0..D).all(|i| s[i] >= self.low[i] && s[i] <= self.high[i])
    }

    /// Uniform in the box (OMPL's `RealVectorStateSampler::sampleUniform`).
    #[inline]
    pub fn sample_uniform(&self, rng: &mut Rng) -> [f64; D] {
        let mut s = [0.0; D];
        for (i, v) in s.iter_mut().enumerate() {
            *v = rng.range(self.low[i], self.high[i]);
        }
        s
    }

    /// Uniform in the box of half-side `d` around `near`, clipped to the space
    /// (OMPL's `sampleUniformNear`).
    #[inline]
    pub fn sample_uniform_near(&self, rng: &mut Rng, near: &[f64; D], d: f64) -> [f64; D] {
        let mut s = [0.0; D];
        for i in 0..D {
            let lo = self.low[i].max(near[i] - d);
            let hi = self.high[i].min(near[i] + d);
            s[i] = rng.range(lo, hi);
        }
        s
    }
}

/// Squared Euclidean distance.
#[inline]
pub fn distance2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for i in 0..D {
        let d = a[i] - b[i];
        s += d * d;
    }
    s
}

/// The domain's collision model: which states are valid, and how far a state is from the
/// nearest obstacle.
pub trait StateValidityChecker<const D: usize> {
    /// Whether the state is collision-free (and inside whatever the domain calls its bounds).
    fn is_valid(&self, s: &[f64; D]) -> bool;
    /// Signed distance from the state to the nearest obstacle boundary, negative inside an
    /// obstacle, `f64::INFINITY` when there are no obstacles (OMPL's `clearance`).
    fn clearance(&self, s: &[f64; D]) -> f64;
    /// An optional fast path for the motion validator: `true` only if *every* state of the
    /// closed segment `[a, b]` is valid (conservative; `false` when unsure). The default,
    /// `false`, makes the validator test the states one by one. Either way the validator
    /// counts exactly the checks OMPL's would spend; the fast path only skips evaluating
    /// states whose validity it has proved.
    fn segment_is_valid(&self, _a: &[f64; D], _b: &[f64; D]) -> bool {
        false
    }
}

/// A single start and a single goal state (OMPL's `ProblemDefinition` with a `GoalState`
/// whose threshold is machine epsilon, as `SimpleSetup::setStartAndGoalStates` sets it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Problem<const D: usize> {
    pub start: [f64; D],
    pub goal: [f64; D],
}

impl<const D: usize> Problem<D> {
    pub fn new(start: [f64; D], goal: [f64; D]) -> Result<Self, SpaceError> {
        for (which, s) in [("start", &start), ("goal", &goal)] {
            if s.iter().any(|v| !v.is_finite()) {
                return Err(SpaceError::NonFinite {
                    which,
                    state: s.to_vec(),
                });
            }
        }
        Ok(Problem { start, goal })
    }

    /// OMPL's `GoalState::isSatisfied`: distance to the goal below machine epsilon.
    #[inline]
    pub fn is_goal(&self, s: &[f64; D]) -> bool {
        distance2(s, &self.goal).sqrt() < f64::EPSILON
    }
}

/// When a planner stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// Deterministic: stop once this many state checks have been spent (the default of lp).
    Checks(u64),
    /// Stop once this many seconds of wall-clock time have passed (the paper's 0.05 s).
    WallClock(f64),
}

/// Motion-validation resolution lp uses by default: 0.1% of the space's diagonal
/// (about 2.83 units in case study D's 2000 x 2000 square). OMPL's default, 1%, is 28 units and
/// steps over the radius-7 disc at the centre of every environment.
pub const DEFAULT_RESOLUTION: f64 = 0.001;

/// How one solve runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    pub budget: Budget,
    /// OMPL's state validity checking resolution: the longest segment the motion validator
    /// does not subdivide, as a fraction of the space's maximum extent.
    pub resolution: f64,
    /// Return the final tree's edges (for figures).
    pub record_edges: bool,
}

impl SolveOptions {
    /// A check budget at the default resolution, without edges.
    pub fn checks(budget: u64) -> Self {
        SolveOptions {
            budget: Budget::Checks(budget),
            resolution: DEFAULT_RESOLUTION,
            record_edges: false,
        }
    }

    /// A wall-clock budget in seconds at the default resolution, without edges.
    pub fn wall_clock(seconds: f64) -> Self {
        SolveOptions {
            budget: Budget::WallClock(seconds),
            resolution: DEFAULT_RESOLUTION,
            record_edges: false,
        }
    }

    pub fn validate(&self) -> Result<(), SpaceError> {
        if !(self.resolution > 0.0 && self.resolution < 1.0) {
            return Err(SpaceError::Resolution(self.resolution));
        }
        if let Budget::WallClock(s) = self.budget {
            if !(s.is_finite() && s >= 0.0) {
                return Err(SpaceError::WallClock(s));
            }
        }
        Ok(())
    }
}

/// What a planner sees of the world: the space, the counted validity checker and motion
/// validator, and the termination condition (OMPL's `SpaceInformation` plus the planner
/// termination condition).
pub struct SpaceInformation<'a, const D: usize, V: ?Sized> {
    pub space: RealVectorSpace<D>,
    checker: &'a V,
    longest_valid_segment: f64,
    checks: u64,
    budget: Budget,
    deadline: Option<Instant>,
    started: Instant,
    /// A safety valve for loops that could spin without spending checks (a degenerate range,
    /// rejection sampling that keeps failing): iterations are capped at
    /// `1000 * budget + 10^6` under a check budget. No sensible input comes near it.
    iteration_cap: u64,
    queue: Vec<(u64, u64)>,
}

impl<'a, const D: usize, V: StateValidityChecker<D> + ?Sized> SpaceInformation<'a, D, V> {
    pub fn new(
        space: RealVectorSpace<D>,
        checker: &'a V,
        opts: &SolveOptions,
    ) -> Result<Self, SpaceError> {
        opts.validate()?;
        let started = Instant::now();
        let (deadline, iteration_cap) = match opts.budget {
            Budget::Checks(n) => (None, n.saturating_mul(1000).saturating_add(1_000_000)),
            Budget::WallClock(s) => (
                Some(started + Duration::from_secs_f64(s.min(1e9))),
                u64::MAX,
            ),
        };
        Ok(SpaceInformation {
            space,
            checker,
            longest_valid_segment: opts.resolution * space.maximum_extent(),
            checks: 0,
            budget: opts.budget,
            deadline,
            started,
            iteration_cap,
            queue: Vec::new(),
        })
    }

    /// State checks spent so far.
    #[inline]
    pub fn checks(&self) -> u64 {
        self.checks
    }

    /// Seconds since this solve started.
    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    pub fn longest_valid_segment(&self) -> f64 {
        self.longest_valid_segment
    }

    /// The planner termination condition: true once the budget is spent.
    #[inline]
    pub fn should_stop(&self) -> bool {
        match self.budget {
            Budget::Checks(n) => self.checks >= n,
            Budget::WallClock(_) => match self.deadline {
                Some(d) => Instant::now() >= d,
                None => true,
            },
        }
    }

    /// The termination condition for the iteration loops of the RRT family, with the
    /// iteration safety valve.
    #[inline]
    pub fn should_stop_at(&self, iterations: u64) -> bool {
        iterations >= self.iteration_cap || self.should_stop()
    }

    /// One counted state check.
    #[inline]
    pub fn is_valid(&mut self, s: &[f64; D]) -> bool {
        self.checks += 1;
        self.checker.is_valid(s)
    }

    /// One counted clearance query.
    #[inline]
    pub fn clearance(&mut self, s: &[f64; D]) -> f64 {
        self.checks += 1;
        self.checker.clearance(s)
    }

    /// OMPL's `validSegmentCount`: `ceil(|b - a| / longest_valid_segment)`.
    #[inline]
    pub fn valid_segment_count(&self, a: &[f64; D], b: &[f64; D]) -> u64 {
        let q = self.space.distance(a, b) / self.longest_valid_segment;
        // `q.ceil()` without the library call (the baseline target has no SSE4.1 rounding
        // instruction): exact below 2^53, where every integer is a double.
        if q < 9.0e15 {
            let t = q as u64;
            return if (t as f64) < q { t + 1 } else { t };
        }
        let n = q.ceil();
        if n >= u64::MAX as f64 {
            u64::MAX
        } else {
            n as u64
        }
    }

    /// OMPL's `DiscreteMotionValidator::checkMotion(s1, s2)`: `a` is assumed valid; `b` is
    /// checked first, then the interior states in bisection order. A motion the checker proves
    /// free ([`StateValidityChecker::segment_is_valid`]) is counted as the `max(n, 1)` checks
    /// OMPL spends on it without evaluating them.
    pub fn check_motion(&mut self, a: &[f64; D], b: &[f64; D]) -> bool {
        let nd = self.valid_segment_count(a, b);
        if self.checker.segment_is_valid(a, b) {
            self.checks = self.checks.saturating_add(nd.max(1));
            return true;
        }
        if !self.is_valid(b) {
            return false;
        }
        if nd < 2 {
            return true;
        }
        let inv = 1.0 / nd as f64;
        // The FIFO of index ranges [lo, hi] of OMPL's bisection, in a buffer kept across calls.
        let mut queue = std::mem::take(&mut self.queue);
        queue.clear();
        queue.push((1, nd - 1));
        let mut head = 0;
        let mut valid = true;
        while head < queue.len() {
            let (lo, hi) = queue[head];
            head += 1;
            let mid = lo + (hi - lo) / 2;
            let s = self.space.interpolate(a, b, mid as f64 * inv);
            if !self.is_valid(&s) {
                valid = false;
                break;
            }
            if lo < mid {
                queue.push((lo, mid - 1));
            }
            if hi > mid {
                queue.push((mid + 1, hi));
            }
        }
        self.queue = queue;
        valid
    }
}

/// Why a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// An exact solution was found (and, for the optimising planners, improved until the
    /// budget ran out).
    ExactSolution,
    /// The budget ran out without a solution.
    Timeout,
    /// The start state is invalid or out of bounds.
    InvalidStart,
    /// The goal state is invalid or out of bounds (reported by the planners that check it).
    InvalidGoal,
}

/// What a solve returns.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveResult<const D: usize> {
    pub status: Status,
    /// An exact solution was found.
    pub solved: bool,
    /// The best path, start first and goal last (empty when unsolved).
    pub path: Vec<[f64; D]>,
    /// Its length (infinite when unsolved).
    pub length: f64,
    /// State checks spent.
    pub checks: u64,
    /// Wall-clock seconds spent.
    pub time_s: f64,
    /// State checks spent when the first solution was found.
    pub first_solution_checks: Option<u64>,
    pub first_solution_time_s: Option<f64>,
    /// `(checks, best length)` each time the best solution improved (the optimising planners;
    /// one entry for the others).
    pub progress: Vec<(u64, f64)>,
    /// Planner iterations (each planner's main-loop count).
    pub iterations: u64,
    /// The final tree's edges `(parent, child)` when `SolveOptions::record_edges` is set.
    pub edges: Vec<([f64; D], [f64; D])>,
}

/// Length of a polyline.
pub fn path_length<const D: usize>(path: &[[f64; D]]) -> f64 {
    path.windows(2)
        .map(|w| distance2(&w[0], &w[1]).sqrt())
        .sum()
}

/// Tracks the first and best solutions of a solve.
#[derive(Debug, Clone, Default)]
pub(crate) struct Progress {
    pub first_checks: Option<u64>,
    pub first_time: Option<f64>,
    pub trace: Vec<(u64, f64)>,
    pub best: f64,
}

impl Progress {
    pub fn new() -> Self {
        Progress {
            best: f64::INFINITY,
            ..Default::default()
        }
    }

    /// Records a solution of cost `c` found after `checks` checks, if it is an improvement.
    pub fn record<const D: usize, V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &SpaceInformation<'_, D, V>,
        c: f64,
    ) {
        if self.first_checks.is_none() {
            self.first_checks = Some(si.checks());
            self.first_time = Some(si.elapsed());
        }
        if c < self.best {
            self.best = c;
            self.trace.push((si.checks(), c));
        }
    }

    pub fn finish<const D: usize, V: StateValidityChecker<D> + ?Sized>(
        self,
        si: &SpaceInformation<'_, D, V>,
        status: Status,
        path: Vec<[f64; D]>,
        iterations: u64,
        edges: Vec<([f64; D], [f64; D])>,
    ) -> SolveResult<D> {
        let solved = status == Status::ExactSolution && !path.is_empty();
        let length = if solved {
            path_length(&path)
        } else {
            f64::INFINITY
        };
        SolveResult {
            status: if solved || status != Status::ExactSolution {
                status
            } else {
                Status::Timeout
            },
            solved,
            path: if solved { path } else { Vec::new() },
            length,
            checks: si.checks(),
            time_s: si.elapsed(),
            first_solution_checks: self.first_checks,
            first_solution_time_s: self.first_time,
            progress: self.trace,
            iterations,
            edges,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Valid where x < wall or x > wall + width (a vertical slab obstacle).
    struct Slab {
        lo: f64,
        hi: f64,
    }

    impl StateValidityChecker<2> for Slab {
        fn is_valid(&self, s: &[f64; 2]) -> bool {
            !(s[0] >= self.lo && s[0] <= self.hi)
        }
        fn clearance(&self, s: &[f64; 2]) -> f64 {
            (self.lo - s[0]).max(s[0] - self.hi)
        }
    }

    fn si<'a>(checker: &'a Slab, resolution: f64) -> SpaceInformation<'a, 2, Slab> {
        let space = RealVectorSpace::new([0.0, 0.0], [100.0, 100.0]).unwrap();
        let opts = SolveOptions {
            resolution,
            ..SolveOptions::checks(1000)
        };
        SpaceInformation::new(space, checker, &opts).unwrap()
    }

    #[test]
    fn a_valid_motion_costs_one_check_per_segment() {
        let none = Slab {
            lo: 200.0,
            hi: 300.0,
        };
        // Diagonal sqrt(2) * 100; resolution 0.01 -> segments of sqrt(2).
        let mut si = si(&none, 0.01);
        // Length 10 / 1.41421 -> ceil(7.07) = 8 segments: 7 interior states + the end state.
        assert!(si.check_motion(&[0.0, 0.0], &[10.0, 0.0]));
        assert_eq!(si.checks(), 8);
        // A zero-length motion checks its end state only.
        assert!(si.check_motion(&[5.0, 5.0], &[5.0, 5.0]));
        assert_eq!(si.checks(), 9);
        // Shorter than one segment: the end state only.
        assert!(si.check_motion(&[5.0, 5.0], &[6.0, 5.0]));
        assert_eq!(si.checks(), 10);
    }

    #[test]
    fn an_invalid_motion_stops_where_ompl_bisection_stops() {
        // Segments of at most sqrt(2) along x from 0 to 13.5: n = ceil(9.55) = 10, interior
        // states at x = 1.35 k, k = 1..9.
        let wall = Slab { lo: 9.0, hi: 9.3 };
        let mut si = si(&wall, 0.01);
        let b = [13.5, 0.0];
        // No state (x = 1.35 k) falls in [9, 9.3]: the motion steps over the wall.
        assert!(si.check_motion(&[0.0, 0.0], &b));
        assert_eq!(si.checks(), 10);
        // A wall at the first bisection midpoint, k = 5 (x = 6.75): end state, then k = 5.
        let wall = Slab { lo: 6.7, hi: 6.8 };
        let mut si = super::tests::si(&wall, 0.01);
        assert!(!si.check_motion(&[0.0, 0.0], &b));
        assert_eq!(si.checks(), 2);
        // A wall at k = 8 (x = 10.8): the FIFO tests 5, then [1,4] -> 2, [6,9] -> 7,
        // [1,1] -> 1, [3,4] -> 3, [6,6] -> 6, [8,9] -> 8: end + 7 interior = 8 checks.
        let wall = Slab { lo: 10.7, hi: 10.9 };
        let mut si = super::tests::si(&wall, 0.01);
        assert!(!si.check_motion(&[0.0, 0.0], &b));
        assert_eq!(si.checks(), 8);
    }

    #[test]
    fn long_motions_count_one_check_per_segment() {
        let none = Slab {
            lo: 200.0,
            hi: 300.0,
        };
        let mut si = si(&none, 0.0005);
        // Segment length 0.0707; a motion of 99 -> ceil(1400.3) = 1401 checks.
        assert!(si.check_motion(&[0.5, 0.5], &[99.5, 0.5]));
        assert_eq!(si.checks(), 1401);
    }

    #[test]
    fn budgets_and_options_are_validated() {
        let none = Slab { lo: 1.0, hi: 2.0 };
        let space = RealVectorSpace::new([0.0, 0.0], [1.0, 1.0]).unwrap();
        for bad in [0.0, 1.0, -0.1, f64::NAN] {
            let opts = SolveOptions {
                resolution: bad,
                ..SolveOptions::checks(1)
            };
            assert!(matches!(
                SpaceInformation::new(space, &none, &opts),
                Err(SpaceError::Resolution(_))
            ));
        }
        assert!(SpaceInformation::new(space, &none, &SolveOptions::wall_clock(-1.0)).is_err());
        assert!(RealVectorSpace::new([0.0, 1.0], [1.0, 1.0]).is_err());
        assert!(RealVectorSpace::new([0.0, f64::NAN], [1.0, 1.0]).is_err());
        assert!(Problem::new([0.0, f64::INFINITY], [1.0, 1.0]).is_err());
        let mut si = SpaceInformation::new(space, &none, &SolveOptions::checks(2)).unwrap();
        assert!(!si.should_stop());
        si.is_valid(&[0.5, 0.5]);
        si.clearance(&[0.5, 0.5]);
        assert!(si.should_stop());
    }
}
