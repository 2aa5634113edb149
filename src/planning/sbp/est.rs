//! EST, expansive space trees (Hsu, Latombe & Motwani 1997), as OMPL's `geometric::EST`.
//!
//! Every node carries the weight `1 / (1 + neighbours)`, its neighbours being the nodes within
//! `range / 3` (OMPL's `nbrhoodRadius_`); the node to expand is drawn with probability
//! proportional to its weight (OMPL's `PDF`, here a Fenwick tree: the same distribution, with
//! O(log n) draws and updates). With probability `goal_bias` the candidate is the goal itself
//! (not truncated to `range`, as in OMPL); otherwise it is a valid state from OMPL's
//! `UniformValidStateSampler::sampleNear` (uniform in the box of half-side `range` around the
//! node, up to 100 attempts, one check each), rejected with probability `1 - 1/|N|` where `N`
//! is its neighbourhood. An accepted candidate joins the tree if the motion to it is valid, and
//! raises its neighbours' neighbour counts. It stops at the first solution.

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
    /// Probability of trying the goal (OMPL default 0.05).
    pub goal_bias: f64,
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
    let radius = range / 3.0;
    let mut tree = Tree::<D, N>::new();
    let mut pdf = Pdf::default();
    let mut neighbours: Vec<(f64, u32)> = Vec::new();

    let add =
        |tree: &mut Tree<D, N>, pdf: &mut Pdf, x: [f64; D], parent: u32, nb: &[(f64, u32)]| {
            for &(_, j) in nb {
                let w = pdf.weight(j as usize);
                pdf.update(j as usize, w / (w + 1.0));
            }
            pdf.add(1.0 / (nb.len() as f64 + 1.0));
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
    use super::*;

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
