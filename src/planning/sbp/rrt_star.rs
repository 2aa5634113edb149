//! RRT* (Karaman & Frazzoli 2011) and the planners built on it: Informed RRT* (Gammell et al.
//! 2014), RRT* Tunnel and RRT* Obstacle, as OMPL's `geometric::RRTstar::solve` with its
//! defaults (`use_k_nearest`, `delay_collision_checking`).
//!
//! Each iteration samples the goal with probability `goal_bias` (until the goal is in the
//! tree), else a state from the planner's sampler; steers from the nearest node by at most
//! `range`; and, if that motion is valid, connects the new node to the neighbour that gives it
//! the lowest cost (neighbours sorted by cost, checked in that order until one motion is
//! valid; motions longer than `range` are not tried) and rewires every neighbour it can
//! improve. The neighbourhood is the `k = ceil(k_rrt * ln(n + 1))` nearest nodes with
//! `k_rrt = rewire_factor * 2^(d+1) * e * (1 + 1/d)`, or (with `use_k_nearest = 0`) the ball of
//! radius `min(range, r_rrt * (ln(n + 1) / (n + 1))^(1/d))` with
//! `r_rrt = rewire_factor * (2 (1 + 1/d) * measure / unit_ball_measure)^(1/d)`. Like OMPL's, the
//! planner never stops early: it keeps improving its best solution until the budget runs out.
//!
//! The samplers (see [`super::sampling`]):
//! - RRT*: uniform.
//! - Informed RRT* (OMPL's `InformedRRTstar`: RRT* with informed sampling, tree pruning and the
//!   pruned measure): once a solution exists, samples come from the informed ellipse (100
//!   attempts, else the iteration is skipped), and whenever the best cost improves by more than
//!   `prune_threshold` (5%) since the last pruning, the nodes whose heuristic
//!   `|start - x| + |x - goal|` exceeds the best cost are removed (from the leaves up).
//! - RRT* Tunnel: uniform in the tunnel of half-width `tunnel_half_width` around the straight
//!   start-goal segment.
//! - RRT* Obstacle: uniform in the free band within `obstacle_threshold` of an obstacle
//!   boundary, each candidate one counted clearance query, 100 attempts.

use std::collections::VecDeque;

use super::nn::{order_key, NearestNeighbors};
use super::sampling::{sample_informed, sample_near_obstacles, unit_ball_measure, Phs, Tunnel};
use super::space::{
    distance2, Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{resolve_range, start_is_valid, Children, NONE};
use crate::rng::Rng;

/// OMPL's `number_sampling_attempts` default.
const SAMPLING_ATTEMPTS: u64 = 100;

/// Where RRT*'s non-goal samples come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RrtStarSampler {
    Uniform,
    /// Informed RRT*: informed sampling, tree pruning and the pruned measure.
    Informed {
        /// Prune when the best cost improved by more than this fraction (OMPL default 0.05).
        prune_threshold: f64,
    },
    Tunnel {
        half_width: f64,
    },
    Obstacle {
        threshold: f64,
    },
}

/// OMPL's `RRTstar` parameters, and the sampler of the variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtStarParams {
    /// The longest motion (0: 20% of the space's maximum extent).
    pub range: f64,
    pub goal_bias: f64,
    /// Scales the k-nearest count or the rewiring radius (OMPL default 1.1).
    pub rewire_factor: f64,
    /// k-nearest (OMPL default) rather than r-disc neighbourhoods.
    pub use_k_nearest: bool,
    pub sampler: RrtStarSampler,
}

/// The tree of RRT*: flat arrays, children as doubly linked sibling lists.
struct StarTree<const D: usize, N> {
    states: Vec<[f64; D]>,
    parent: Vec<u32>,
    cost: Vec<f64>,
    inc_cost: Vec<f64>,
    children: Children,
    alive: Vec<bool>,
    nn: N,
}

impl<const D: usize, N: NearestNeighbors<D> + Default> StarTree<D, N> {
    fn new() -> Self {
        StarTree {
            states: Vec::with_capacity(1024),
            parent: Vec::with_capacity(1024),
            cost: Vec::with_capacity(1024),
            inc_cost: Vec::with_capacity(1024),
            children: Children::with_capacity(1024),
            alive: Vec::with_capacity(1024),
            nn: N::default(),
        }
    }

    fn push(&mut self, s: [f64; D], parent: u32, inc: f64, cost: f64) -> u32 {
        let i = self.states.len() as u32;
        self.states.push(s);
        self.parent.push(parent);
        self.cost.push(cost);
        self.inc_cost.push(inc);
        self.children.push();
        self.alive.push(true);
        i
    }

    fn link(&mut self, c: u32, p: u32) {
        self.parent[c as usize] = p;
        self.children.link(c, p);
    }

    fn unlink(&mut self, c: u32) {
        let p = self.parent[c as usize];
        if p != NONE {
            self.children.unlink(c, p);
            self.parent[c as usize] = NONE;
        }
    }

    fn children(&self, p: u32, out: &mut Vec<u32>) {
        out.clear();
        self.children.append(p, out);
    }

    /// OMPL's `updateChildCosts`, iteratively.
    fn update_child_costs(&mut self, m: u32, stack: &mut Vec<u32>) {
        stack.clear();
        stack.push(m);
        while let Some(v) = stack.pop() {
            let mut c = self.children.first(v);
            while c != NONE {
                self.cost[c as usize] = self.cost[v as usize] + self.inc_cost[c as usize];
                stack.push(c);
                c = self.children.next(c);
            }
        }
    }

    fn path_from_root(&self, i: u32) -> Vec<[f64; D]> {
        let mut path = Vec::new();
        let mut at = i;
        while at != NONE && path.len() <= self.states.len() {
            path.push(self.states[at as usize]);
            at = self.parent[at as usize];
        }
        path.reverse();
        path
    }

    fn edges(&self) -> Vec<([f64; D], [f64; D])> {
        (0..self.states.len())
            .filter(|&c| self.alive[c] && self.parent[c] != NONE)
            .map(|c| (self.states[self.parent[c] as usize], self.states[c]))
            .collect()
    }
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &RrtStarParams,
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
    let dim = D as f64;
    let k_rrt = p.rewire_factor * (2f64.powf(dim + 1.0) * std::f64::consts::E * (1.0 + 1.0 / dim));
    let r_rrt_of = |measure: f64| {
        p.rewire_factor
            * (2.0 * (1.0 + 1.0 / dim) * (measure / unit_ball_measure(D))).powf(1.0 / dim)
    };
    let mut r_rrt = r_rrt_of(si.space.measure());
    let phs = Phs::new(problem.start, problem.goal);
    let tunnel = match p.sampler {
        RrtStarSampler::Tunnel { half_width } => Some(Tunnel::new(
            &si.space,
            problem.start,
            problem.goal,
            half_width,
        )),
        _ => None,
    };
    let prune_threshold = match p.sampler {
        RrtStarSampler::Informed { prune_threshold } => Some(prune_threshold),
        _ => None,
    };

    let mut t = StarTree::<D, N>::new();
    t.push(problem.start, NONE, 0.0, 0.0);
    t.nn.add(&problem.start, 0);

    let mut goal_motions: Vec<u32> = Vec::new();
    let mut best_goal = NONE;
    let mut best_cost = f64::INFINITY;
    let mut pruned_cost = f64::INFINITY;

    let mut nbh: Vec<(f64, u32)> = Vec::new();
    let mut costs: Vec<f64> = Vec::new();
    let mut inc_costs: Vec<f64> = Vec::new();
    let mut order: Vec<std::cmp::Reverse<u128>> = Vec::new();
    let mut rewire: Vec<u128> = Vec::new();
    let mut valid: Vec<i8> = Vec::new();
    let mut stack: Vec<u32> = Vec::new();
    let mut scratch: Vec<u32> = Vec::new();

    let mut iterations = 0u64;
    while !si.should_stop_at(iterations) {
        iterations += 1;
        let r = if goal_motions.is_empty() && rng.uniform() < p.goal_bias {
            problem.goal
        } else {
            let s = match p.sampler {
                RrtStarSampler::Uniform => Some(si.space.sample_uniform(rng)),
                RrtStarSampler::Informed { .. } => {
                    sample_informed(&si.space, &phs, best_cost, SAMPLING_ATTEMPTS, rng)
                }
                RrtStarSampler::Tunnel { .. } => match &tunnel {
                    Some(tn) => tn.sample(rng, SAMPLING_ATTEMPTS),
                    None => None,
                },
                RrtStarSampler::Obstacle { threshold } => {
                    sample_near_obstacles(si, threshold, SAMPLING_ATTEMPTS, rng)
                }
            };
            match s {
                Some(s) => s,
                None => continue,
            }
        };
        let Some((n, _)) = t.nn.nearest(&r) else {
            break;
        };
        let ns = t.states[n as usize];
        let d = si.space.distance(&ns, &r);
        let x = if d > range {
            si.space.interpolate(&ns, &r, range / d)
        } else {
            r
        };
        if !si.check_motion(&ns, &x) {
            continue;
        }
        let inc = si.space.distance(&ns, &x);
        let mut parent = n;
        let mut m_inc = inc;
        let mut m_cost = t.cost[n as usize] + inc;

        // The neighbourhood, before the new node joins the structure.
        let card = (t.nn.len() + 1) as f64;
        if p.use_k_nearest {
            let k = (k_rrt * card.ln()).ceil().max(0.0) as usize;
            // In no order: the parent is chosen by cost and the rewiring sorts its
            // (few) candidates by distance below, which is the order OMPL's sorted
            // neighbourhood would give them. Only the ball that holds the neighbours within
            // range and the nearest node is asked for (the others leave just below); its
            // slack keeps both inside it whatever the distances' last bits.
            let ball = range.max(inc) * (1.0 + 1e-9) + 1e-9;
            t.nn.nearest_k_within(&x, k, ball, &mut nbh);
            // A neighbour at `range` or farther is never tried as the parent nor rewired
            // (below), so it leaves now, except the nearest node, the parent of last resort.
            // The test is `sqrt(d2) < range`, as below; squared distances clear of range^2 by
            // far more than rounding decide it without the square root.
            let range2 = range * range;
            let (lo2, hi2) = (range2 * (1.0 - 1e-12), range2 * (1.0 + 1e-12));
            nbh.retain(|&(d2, j)| j == n || d2 < lo2 || (d2 <= hi2 && d2.sqrt() < range));
        } else {
            let radius = range.min(r_rrt * (card.ln() / card).powf(1.0 / dim));
            t.nn.nearest_r(&x, radius, &mut nbh);
        }
        let len = nbh.len();
        inc_costs.clear();
        inc_costs.extend(nbh.iter().map(|&(d2, _)| d2.sqrt()));
        costs.clear();
        costs.extend(
            nbh.iter()
                .zip(&inc_costs)
                .map(|(&(_, j), &c)| t.cost[j as usize] + c),
        );
        valid.clear();
        valid.resize(len, 0);
        // By cost, ties by node index (OMPL sorts the neighbours by cost). Delayed
        // collision checking stops at the cheapest neighbour with a valid motion, usually
        // among the first few, so the order is drawn lazily from a heap instead of a full
        // sort.
        // (cost, node index, position) in one integer: one comparison each.
        let key = |i: usize| (order_key(costs[i], nbh[i].1) << 32) | i as u128;
        // The nearest node, when it is a neighbour, is always accepted (its motion was
        // checked above), so nothing after it in this order is ever tried: it is left out.
        let last = nbh.iter().position(|&(_, j)| j == n).map_or(u128::MAX, key);
        order.clear();
        order.extend(
            (0..len)
                .map(key)
                .filter(|&k| k <= last)
                .map(std::cmp::Reverse),
        );
        let mut heap = std::collections::BinaryHeap::from(std::mem::take(&mut order));
        while let Some(std::cmp::Reverse(key)) = heap.pop() {
            let i = (key & 0xffff_ffff) as usize;
            let j = nbh[i].1;
            let js = t.states[j as usize];
            // Every neighbour but the nearest node lies within range (the cut above).
            if j == n || si.check_motion(&js, &x) {
                parent = j;
                m_inc = inc_costs[i];
                m_cost = costs[i];
                valid[i] = 1;
                break;
            }
            valid[i] = -1;
        }
        order = heap.into_vec();
        let m = t.push(x, NONE, m_inc, m_cost);
        t.link(m, parent);
        t.nn.add(&x, m);

        // Rewiring, in order of distance (then node index). Rewiring only lowers costs,
        // so a neighbour that cannot improve now cannot later: only the candidates are
        // sorted, and each is tested again when its turn comes.
        let mut check_for_solution = false;
        rewire.clear();
        for i in 0..len {
            let j = nbh[i].1;
            if j != parent && m_cost + inc_costs[i] < t.cost[j as usize] {
                rewire.push((order_key(nbh[i].0, j) << 32) | i as u128);
            }
        }
        rewire.sort_unstable();
        for &key in &rewire {
            let i = (key & 0xffff_ffff) as usize;
            let j = nbh[i].1;
            let new_cost = m_cost + inc_costs[i];
            if new_cost < t.cost[j as usize] {
                let motion_valid = if valid[i] == 0 {
                    let js = t.states[j as usize];
                    // Only the nearest node can lie at range or beyond (k-nearest).
                    (!p.use_k_nearest || inc_costs[i] < range) && si.check_motion(&x, &js)
                } else {
                    valid[i] == 1
                };
                if motion_valid {
                    t.unlink(j);
                    t.link(j, m);
                    t.inc_cost[j as usize] = inc_costs[i];
                    t.cost[j as usize] = new_cost;
                    t.update_child_costs(j, &mut stack);
                    check_for_solution = true;
                }
            }
        }
        if problem.is_goal(&x) {
            goal_motions.push(m);
            check_for_solution = true;
        }
        if check_for_solution {
            let mut updated = false;
            if best_goal == NONE {
                if let Some(&g) = goal_motions.first() {
                    best_goal = g;
                    best_cost = t.cost[g as usize];
                    updated = true;
                }
            } else {
                for &g in &goal_motions {
                    if t.cost[g as usize] < best_cost {
                        best_goal = g;
                        best_cost = t.cost[g as usize];
                        updated = true;
                    }
                }
            }
            if updated {
                progress.record(si, best_cost);
                if let Some(threshold) = prune_threshold {
                    let frac = if pruned_cost.is_finite() {
                        ((best_cost - pruned_cost) / pruned_cost).abs()
                    } else {
                        1.0
                    };
                    if frac > threshold {
                        prune(
                            &mut t,
                            problem,
                            best_cost,
                            best_goal,
                            &mut goal_motions,
                            &mut scratch,
                        );
                        pruned_cost = best_cost;
                        if !p.use_k_nearest {
                            let measure = si.space.measure().min(phs.measure(pruned_cost));
                            r_rrt = r_rrt_of(measure);
                        }
                    }
                }
            }
        }
    }
    let edges = if record_edges { t.edges() } else { Vec::new() };
    if best_goal == NONE {
        return progress.finish(si, Status::Timeout, Vec::new(), iterations, edges);
    }
    let path = t.path_from_root(best_goal);
    progress.finish(si, Status::ExactSolution, path, iterations, edges)
}

/// OMPL's `RRTstar::pruneTree`: keep every node whose heuristic `|start - x| + |x - goal|` is
/// at most `cost` (and the best goal), and every node with a kept descendant; remove the rest,
/// leaves first; rebuild the nearest-neighbour structure from what is kept.
fn prune<const D: usize, N: NearestNeighbors<D> + Default>(
    t: &mut StarTree<D, N>,
    problem: &Problem<D>,
    cost: f64,
    best_goal: u32,
    goal_motions: &mut Vec<u32>,
    scratch: &mut Vec<u32>,
) {
    let keep = |t: &StarTree<D, N>, m: u32| -> bool {
        if m == best_goal {
            return true;
        }
        let s = &t.states[m as usize];
        let h = distance2(&problem.start, s).sqrt() + distance2(s, &problem.goal).sqrt();
        h <= cost
    };
    t.nn.clear();
    t.nn.add(&t.states[0], 0);
    let mut queue: VecDeque<u32> = VecDeque::new();
    t.children(0, scratch);
    queue.extend(scratch.iter().copied());
    let mut leaves: Vec<u32> = Vec::new();
    let mut chains: Vec<u32> = Vec::new();
    while let Some(m) = queue.pop_front() {
        t.children(m, scratch);
        if keep(t, m) {
            t.nn.add(&t.states[m as usize], m);
        } else if !scratch.is_empty() {
            if scratch.iter().any(|&c| keep(t, c)) {
                t.nn.add(&t.states[m as usize], m);
            } else {
                chains.push(m);
            }
        } else {
            leaves.push(m);
            continue;
        }
        queue.extend(scratch.iter().copied());
    }
    while !leaves.is_empty() {
        for &l in &leaves {
            goal_motions.retain(|&g| g != l);
            t.unlink(l);
            t.alive[l as usize] = false;
        }
        leaves.clear();
        chains.retain(|&m| {
            if !t.children.has_children(m) {
                leaves.push(m);
                false
            } else {
                true
            }
        });
    }
    for &m in &chains {
        t.nn.add(&t.states[m as usize], m);
    }
}
