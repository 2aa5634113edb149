//! EST, expansive space trees (Hsu, Latombe & Motwani 1997), as OMPL 1.5.2's `geometric::EST`.
//!
//! Every node carries the weight `1 / (1 + neighbours)`, its neighbours being the nodes within
//! `range / 3` (OMPL's `nbrhoodRadius_`); the node to expand is drawn with probability
//! proportional to its weight (OMPL's `PDF`, here a Fenwick tree: the same distribution, with
//! O(log n) draws and updates). With probability `goal_bias` the candidate is the goal itself
//! (not truncated to `range`, as in OMPL); otherwise it is a valid state from OMPL's
//! `UniformValidStateSampler::sampleNear` (uniform in the box of half-side `range` around the
//! node, up to 100 attempts, one check each), rejected with probability `1 - 1/|N|` where `N`
//! is its neighbourhood. An accepted candidate joins the tree if the motion to it is valid, and
//! raises its neighbours' neighbour counts (weight `w -> w / (w + 1)`, i.e. `1/(1+k)` becomes
//! `1/(2+k)`). It stops at the first solution (the goal state itself joining the tree).
//!
//! **The default goal bias is 0.5** ([`OMPL_GOAL_BIAS`]), not the 0.05 of RRT and the other
//! planners: OMPL 1.5.2's `EST.h` initialises `double goalBias_{0.5};` (its `declareParam`
//! string `"0.:.05:1."` is the range and step of the parameter, not its default). The harness's
//! runs of Debian's OMPL 1.5.2 record `goal_bias = 0.5` for every EST configuration. OMPL
//! changed the default to 0.05 only in 1.7.0 (ompl/ompl#1139, "fix default value for goal bias
//! fraction in EST planner"); lp follows the version it is compared with. Table 11 does not set
//! the goal bias, so its EST planners take this default.
//!
//! Where lp differs from OMPL, and why: the random numbers (lp's [`Rng`], not OMPL's
//! Mersenne twister, so runs agree in distribution, not draw by draw); the PDF's tie-breaking
//! at an exact boundary between two elements' intervals (a measure-zero event); and the
//! nearest-neighbour structure (a kd-tree instead of GNAT, the same set of neighbours within
//! the radius). OMPL's EST also returns an approximate solution (the node nearest the goal)
//! when it times out; lp reports a timeout, as the comparison counts exact solutions only.

use super::nn::NearestNeighbors;
use super::space::{
    path_length, Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{resolve_range, start_is_valid, Tree, MAX_VALID_SAMPLE_ATTEMPTS, NONE};
use crate::rng::Rng;

/// OMPL's `EST` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstParams {
    /// The longest motion added to the tree (0: 20% of the space's maximum extent); the
    /// neighbourhood radius is a third of it.
    pub range: f64,
    /// Probability of trying the goal (OMPL 1.5.2's default is [`OMPL_GOAL_BIAS`], 0.5).
    pub goal_bias: f64,
}

/// OMPL 1.5.2's default goal bias for EST (`EST.h`: `double goalBias_{0.5};`); see the module
/// docs.
pub const OMPL_GOAL_BIAS: f64 = 0.5;

/// OMPL's `nbrhoodRadius_ = maxDistance_ / 3.0`: the radius within which nodes count as
/// neighbours, a third of the (resolved) range.
#[inline]
pub(crate) fn neighbourhood_radius(range: f64) -> f64 {
    range / 3.0
}

/// OMPL's `EST::addMotion` on the PDF: each neighbour's weight `w` becomes `w / (w + 1)` (one
/// more neighbour), and the new motion enters with `1 / (|neighbours| + 1)` (+1 for itself).
fn add_to_pdf(pdf: &mut Pdf, neighbours: &[(f64, u32)]) {
    for &(_, j) in neighbours {
        let w = pdf.weight(j as usize);
        pdf.update(j as usize, w / (w + 1.0));
    }
    pdf.add(1.0 / (neighbours.len() as f64 + 1.0));
}

/// A discrete distribution with updatable weights (a Fenwick tree of partial sums).
#[derive(Debug, Clone, Default)]
pub(crate) struct Pdf {
    weights: Vec<f64>,
    /// 1-based partial sums.
    tree: Vec<f64>,
}

impl Pdf {
    fn prefix(&self, mut i: usize) -> f64 {
        let mut s = 0.0;
        while i > 0 {
            s += self.tree[i];
            i &= i - 1;
        }
        s
    }

    pub fn total(&self) -> f64 {
        self.prefix(self.weights.len())
    }

    pub fn add(&mut self, w: f64) {
        if self.tree.is_empty() {
            self.tree.push(0.0);
        }
        let i = self.weights.len() + 1;
        let low = i & i.wrapping_neg();
        let partial = self.prefix(i - 1) - self.prefix(i - low);
        self.weights.push(w);
        self.tree.push(w + partial);
    }

    pub fn weight(&self, i: usize) -> f64 {
        self.weights[i]
    }

    pub fn update(&mut self, i: usize, w: f64) {
        let delta = w - self.weights[i];
        self.weights[i] = w;
        let mut j = i + 1;
        while j < self.tree.len() {
            self.tree[j] += delta;
            j += j & j.wrapping_neg();
        }
    }

    /// The element whose cumulative-weight interval holds `u * total`, `u` in [0, 1).
    pub fn sample(&self, u: f64) -> usize {
        let n = self.weights.len();
        let mut target = u * self.total();
        let mut pos = 0;
        let mut step = if n == 0 {
            0
        } else {
            1 << (usize::BITS - 1 - n.leading_zeros())
        };
        while step > 0 {
            if pos + step <= n && self.tree[pos + step] <= target {
                pos += step;
                target -= self.tree[pos];
            }
            step >>= 1;
        }
        pos.min(n.saturating_sub(1))
    }
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &EstParams,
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
    let radius = neighbourhood_radius(range);
    let mut tree = Tree::<D, N>::new();
    let mut pdf = Pdf::default();
    let mut neighbours: Vec<(f64, u32)> = Vec::new();

    let add =
        |tree: &mut Tree<D, N>, pdf: &mut Pdf, x: [f64; D], parent: u32, nb: &[(f64, u32)]| {
            add_to_pdf(pdf, nb);
            tree.add(x, parent)
        };

    tree.nn.nearest_r(&problem.start, radius, &mut neighbours);
    add(&mut tree, &mut pdf, problem.start, NONE, &neighbours);

    let mut iterations = 0u64;
    let mut solution = None;
    while !si.should_stop_at(iterations) {
        iterations += 1;
        let existing = pdf.sample(rng.uniform()) as u32;
        let es = tree.states[existing as usize];
        let x = if rng.uniform() < p.goal_bias {
            tree.nn.nearest_r(&problem.goal, radius, &mut neighbours);
            problem.goal
        } else {
            let mut found = None;
            for _ in 0..MAX_VALID_SAMPLE_ATTEMPTS {
                let c = si.space.sample_uniform_near(rng, &es, range);
                if si.is_valid(&c) {
                    found = Some(c);
                    break;
                }
            }
            let Some(c) = found else { continue };
            tree.nn.nearest_r(&c, radius, &mut neighbours);
            if !neighbours.is_empty() {
                let reject = 1.0 - 1.0 / neighbours.len() as f64;
                if rng.uniform() < reject {
                    continue;
                }
            }
            c
        };
        if si.check_motion(&es, &x) {
            let m = add(&mut tree, &mut pdf, x, existing, &neighbours);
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
            progress.record(si, path_length(&path));
            progress.finish(si, Status::ExactSolution, path, iterations, edges)
        }
        None => progress.finish(si, Status::Timeout, Vec::new(), iterations, edges),
    }
}

#[cfg(test)]
mod tests {
    use super::super::space::{RealVectorSpace, SolveOptions};
    use super::super::{table11, Family, PlannerSpec};
    use super::*;

    /// No obstacles.
    struct Free;

    impl StateValidityChecker<2> for Free {
        fn is_valid(&self, _: &[f64; 2]) -> bool {
            true
        }
        fn clearance(&self, _: &[f64; 2]) -> f64 {
            f64::INFINITY
        }
    }

    #[test]
    fn the_default_goal_bias_is_ompl_1_5_2s() {
        // EST.h in OMPL 1.5.2: `double goalBias_{0.5};` (RRT.h: `goalBias_{.05}`).
        let est = PlannerSpec::new("EST", &[]).unwrap();
        assert_eq!(est.get("goal_bias"), Some(0.5));
        let t = table11();
        for s in t.iter().filter(|s| s.family() == Family::Est) {
            assert_eq!(s.get("goal_bias"), Some(OMPL_GOAL_BIAS), "{}", s.label());
        }
        assert_eq!(
            PlannerSpec::new("RRT", &[]).unwrap().get("goal_bias"),
            Some(0.05)
        );
        // The default is used: in free space with a range beyond the goal, the first
        // iteration reaches the goal exactly when it tries the goal (otherwise the sample is
        // valid, the start is its only neighbour, so it is never rejected, and it is not the
        // goal). Over 2000 seeds the share solved at iteration 1 is the goal bias, 0.5
        // (standard error 0.011), where 0.05 would give about 0.05.
        let space = RealVectorSpace::new([0.0, 0.0], [100.0, 100.0]).unwrap();
        let problem = Problem::new([10.0, 10.0], [90.0, 90.0]).unwrap();
        let spec = PlannerSpec::new("EST", &[("range", 500.0)]).unwrap();
        let n = 2000;
        let first = (0..n)
            .filter(|&k| {
                let mut rng = Rng::derive(11, "est-goal-bias", &[k]);
                let r = spec
                    .solve(
                        &space,
                        &Free,
                        &problem,
                        &SolveOptions::checks(100_000),
                        &mut rng,
                    )
                    .unwrap();
                assert!(r.solved);
                r.iterations == 1
            })
            .count();
        let share = first as f64 / n as f64;
        assert!(
            (share - 0.5).abs() < 0.05,
            "share solved at iteration 1: {share}"
        );
    }

    #[test]
    fn the_neighbourhood_radius_is_a_third_of_the_range() {
        assert_eq!(neighbourhood_radius(600.0), 200.0);
        // Case D's 2000 x 2000 square with range 0: OMPL's default range, 20% of the
        // diagonal (565.69), and a radius of 188.56.
        let space = RealVectorSpace::new([0.0, 0.0], [2000.0, 2000.0]).unwrap();
        let si = SpaceInformation::new(space, &Free, &SolveOptions::checks(1)).unwrap();
        let r = neighbourhood_radius(resolve_range(0.0, &si));
        assert!((r - 0.2 * 2000.0 * 2f64.sqrt() / 3.0).abs() < 1e-9);
        assert!((r - 188.5618).abs() < 1e-4);
    }

    #[test]
    fn adding_a_motion_updates_weights_as_ompl_add_motion() {
        // Motions a, b, c, d; b's neighbours {a}, c's {a, b}, d's {a}. Every weight must be
        // 1 / (1 + neighbours so far), neighbours counted both ways: a has b, c, d (1/4),
        // b has a, c (1/3), c has a, b (1/3), d has a (1/2).
        let mut pdf = Pdf::default();
        add_to_pdf(&mut pdf, &[]);
        assert_eq!(pdf.weight(0), 1.0);
        add_to_pdf(&mut pdf, &[(1.0, 0)]);
        assert_eq!([pdf.weight(0), pdf.weight(1)], [0.5, 0.5]);
        add_to_pdf(&mut pdf, &[(1.0, 0), (2.0, 1)]);
        add_to_pdf(&mut pdf, &[(3.0, 0)]);
        let expected = [0.25, 1.0 / 3.0, 1.0 / 3.0, 0.5];
        for (i, e) in expected.iter().enumerate() {
            assert!((pdf.weight(i) - e).abs() < 1e-15, "{i}: {}", pdf.weight(i));
        }
        let total: f64 = expected.iter().sum();
        assert!((pdf.total() - total).abs() < 1e-15);
        // Cumulative weights 3/12, 7/12, 11/12, 17/12: c holds [7/12, 11/12), d the rest.
        assert_eq!(pdf.sample((7.0 / 12.0 + 1e-9) / total), 2);
        assert_eq!(pdf.sample((11.0 / 12.0 - 1e-9) / total), 2);
        assert_eq!(pdf.sample((11.0 / 12.0 + 1e-9) / total), 3);
    }

    #[test]
    fn pdf_draws_in_proportion_to_the_weights() {
        let mut pdf = Pdf::default();
        for i in 0..13 {
            pdf.add(1.0 + i as f64);
        }
        pdf.update(3, 10.0);
        pdf.update(12, 0.5);
        let total: f64 = (0..13).map(|i| pdf.weight(i)).sum();
        assert!((pdf.total() - total).abs() < 1e-12);
        // Deterministic sweep over u: each element's share of [0, 1) is its weight share.
        let n = 100_000;
        let mut counts = [0usize; 13];
        for k in 0..n {
            counts[pdf.sample((k as f64 + 0.5) / n as f64)] += 1;
        }
        for (i, &c) in counts.iter().enumerate() {
            let expected = pdf.weight(i) / total * n as f64;
            assert!((c as f64 - expected).abs() <= 1.0, "{i}: {c} vs {expected}");
        }
        assert_eq!(pdf.sample(0.0), 0);
        assert_eq!(pdf.sample(0.999_999_999), 12);
    }
}
