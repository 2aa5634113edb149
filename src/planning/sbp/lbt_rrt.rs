//! LBT-RRT, lower-bound-tree RRT (Salzman & Halperin 2016), as OMPL's `geometric::LBTRRT`.
//!
//! Two structures over the same nodes: the *approximation tree* `T_apx` (every edge
//! collision-checked; its costs `c_apx` are real path lengths) and the *lower-bound graph*
//! `G_lb` (edges added without a collision check whenever that keeps the invariant; its
//! shortest-path costs `c_lb` from the start, maintained by OMPL's `DynamicSSSP`, bound the
//! optimum from below). The invariant is `c_apx(v) <= (1 + epsilon) * c_lb(v)` for every node.
//! Each iteration extends the nearest node towards a sample (goal with probability
//! `goal_bias`) by at most `range`; a valid extension becomes a node, and every one of its
//! `k = ceil((e + e/d) ln(n + 1))` nearest neighbours is considered as its parent and as its
//! child (OMPL's `considerEdge`): an edge is collision-checked only if adding it unchecked would
//! break the invariant at its end, and invariant violations that follow from `G_lb` updates are
//! repaired in `c_lb` order by moving the violating node's `T_apx` parent to its `G_lb` parent
//! (a checked motion) or, when that motion is invalid, by deleting the `G_lb` edge. The solution
//! is the goal node's `T_apx` branch, within `1 + epsilon` of the best path in `G_lb`. Like
//! OMPL's, it runs until the budget is spent, improving the solution.
//!
//! Where lp departs from OMPL 1.5.2's code on purpose:
//! - The start's lower bound is 0, as the algorithm means (the start is `G_lb`'s source).
//!   OMPL never sets it: `Motion::costLb_` has no initialiser (LBTRRT.h:181), `solve` does
//!   not assign the start's (LBTRRT.cpp:126-134), and it is read for every node joined to the
//!   start (LBTRRT.cpp:207, 313), so OMPL's runs depend on leftover heap memory (traced here:
//!   of 1,500 runs, 533 found about 0, 954 a value of hundreds to thousands, 13 NaN, which
//!   turns every invariant test false). The OMPL harness (`scripts/ompl/harness.cpp`) sets it
//!   to 0 too; with that, OMPL's success rate and checks to a first solution match lp's.
//! - A repair that would make a node its own `T_apx` ancestor is skipped (it cannot occur
//!   while the invariant holds; the guard keeps a floating-point corner case from creating a
//!   cycle).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::nn::{order_key, NearestNeighbors};
use super::space::{
    Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{resolve_range, start_is_valid, Children, NONE};
use crate::rng::Rng;

/// OMPL's `LBTRRT` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LbtRrtParams {
    /// The longest motion (0: 20% of the space's maximum extent).
    pub range: f64,
    pub goal_bias: f64,
    /// Approximation factor: solutions within `1 + epsilon` of `G_lb`'s (OMPL default 0.4).
    pub epsilon: f64,
}

/// A min-heap entry `(key, vertex)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry(f64, u32);

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// An edge of [`DynamicSssp`]: its ends, weight, whether it is still alive, and the next
/// edges of its tail's out-list and its head's in-list.
#[derive(Debug, Clone, Copy)]
struct Edge {
    from: u32,
    to: u32,
    w: f64,
    alive: bool,
    next_out: u32,
    next_in: u32,
}

/// OMPL's `DynamicSSSP` (Ramalingam & Reps): single-source shortest paths from vertex 0 under
/// edge insertions and deletions. Edges live in a slab with per-vertex out- and in-lists
/// (singly linked, newest first; a deleted edge is marked dead, leaves its out-list at once
/// and its in-list when a walk meets it).
#[derive(Debug, Default)]
struct DynamicSssp {
    dist: Vec<f64>,
    parent: Vec<u32>,
    out_head: Vec<u32>,
    in_head: Vec<u32>,
    /// The edge slab, one record per edge (a list walk reads one record per edge).
    edges: Vec<Edge>,
    heap: BinaryHeap<Entry>,
    mark: Vec<u32>,
    generation: u32,
    work: Vec<u32>,
}

impl DynamicSssp {
    fn add_vertex(&mut self) {
        let id = self.dist.len();
        self.dist.push(if id == 0 { 0.0 } else { f64::INFINITY });
        self.parent.push(NONE);
        self.out_head.push(NONE);
        self.in_head.push(NONE);
        self.mark.push(0);
    }

    fn next_generation(&mut self) -> u32 {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.generation = 1;
        }
        self.generation
    }

    /// Inserts `v -> w` and propagates improved distances; with `collect`, appends the
    /// vertices whose distance changed to `affected`.
    fn add_edge(&mut self, v: u32, w: u32, weight: f64, collect: bool, affected: &mut Vec<u32>) {
        let e = self.edges.len() as u32;
        self.edges.push(Edge {
            from: v,
            to: w,
            w: weight,
            alive: true,
            next_out: self.out_head[v as usize],
            next_in: self.in_head[w as usize],
        });
        self.out_head[v as usize] = e;
        self.in_head[w as usize] = e;
        let (vi, wi) = (v as usize, w as usize);
        if self.dist[vi] + weight < self.dist[wi] {
            self.dist[wi] = self.dist[vi] + weight;
            self.parent[wi] = v;
            self.heap.clear();
            self.heap.push(Entry(self.dist[wi], w));
            self.propagate(collect, affected);
        }
    }

    /// Dijkstra from the vertices in the heap, skipping stale entries.
    fn propagate(&mut self, collect: bool, affected: &mut Vec<u32>) {
        while let Some(Entry(d, u)) = self.heap.pop() {
            let ui = u as usize;
            if d > self.dist[ui] {
                continue;
            }
            if collect {
                affected.push(u);
            }
            // Out-lists hold live edges only (see `remove_edge`).
            let mut e = self.out_head[ui];
            while e != NONE {
                let edge = self.edges[e as usize];
                debug_assert!(edge.alive);
                let x = edge.to as usize;
                let nd = self.dist[ui] + edge.w;
                if nd < self.dist[x] {
                    self.dist[x] = nd;
                    self.parent[x] = u;
                    self.heap.push(Entry(nd, x as u32));
                }
                e = edge.next_out;
            }
        }
    }

    /// Deletes every `v -> w` edge and repairs the distances of `w`'s shortest-path subtree.
    fn remove_edge(&mut self, v: u32, w: u32, collect: bool, affected: &mut Vec<u32>) {
        // Dead edges leave v's out-list now (the others keep their order) and w's in-list
        // when a walk next meets them.
        let (mut prev, mut e) = (NONE, self.out_head[v as usize]);
        while e != NONE {
            let ei = e as usize;
            let next = self.edges[ei].next_out;
            if self.edges[ei].to == w {
                self.edges[ei].alive = false;
                if prev == NONE {
                    self.out_head[v as usize] = next;
                } else {
                    self.edges[prev as usize].next_out = next;
                }
            } else {
                prev = e;
            }
            e = next;
        }
        if self.parent[w as usize] != v {
            return;
        }
        // Phase 1: the shortest-path subtree of w.
        let g = self.next_generation();
        let mut work = std::mem::take(&mut self.work);
        work.clear();
        work.push(w);
        self.mark[w as usize] = g;
        let mut head = 0;
        while head < work.len() {
            let u = work[head];
            head += 1;
            let mut e = self.out_head[u as usize];
            while e != NONE {
                let edge = self.edges[e as usize];
                debug_assert!(edge.alive);
                let x = edge.to;
                if self.parent[x as usize] == u && self.mark[x as usize] != g {
                    self.mark[x as usize] = g;
                    work.push(x);
                }
                e = edge.next_out;
            }
        }
        // Phase 2: best entry from outside the subtree, then Dijkstra inside it.
        self.heap.clear();
        for &a in &work {
            self.dist[a as usize] = f64::INFINITY;
        }
        for &a in &work {
            let ai = a as usize;
            let (mut prev, mut e) = (NONE, self.in_head[ai]);
            while e != NONE {
                let ei = e as usize;
                let next = self.edges[ei].next_in;
                if self.edges[ei].alive {
                    let b = self.edges[ei].from as usize;
                    if self.mark[b] != g {
                        let nd = self.dist[b] + self.edges[ei].w;
                        if nd < self.dist[ai] {
                            self.dist[ai] = nd;
                            self.parent[ai] = b as u32;
                        }
                    }
                    prev = e;
                } else if prev == NONE {
                    self.in_head[ai] = next;
                } else {
                    self.edges[prev as usize].next_in = next;
                }
                e = next;
            }
            if self.dist[ai].is_finite() {
                self.heap.push(Entry(self.dist[ai], a));
            }
        }
        self.work = work;
        self.propagate(collect, affected);
    }
}

/// A min-queue of motions by `c_lb` with membership (OMPL's `std::set<Motion*, IsLessThanLB>`).
#[derive(Debug, Default)]
struct LbQueue {
    heap: BinaryHeap<(Entry, u32)>,
    stamp: Vec<u32>,
    member: Vec<bool>,
}

impl LbQueue {
    fn grow(&mut self, n: usize) {
        self.stamp.resize(n, 0);
        self.member.resize(n, false);
    }
    fn insert(&mut self, v: u32, lb: f64) {
        let vi = v as usize;
        self.stamp[vi] = self.stamp[vi].wrapping_add(1);
        self.member[vi] = true;
        self.heap.push((Entry(lb, v), self.stamp[vi]));
    }
    fn remove(&mut self, v: u32) -> bool {
        std::mem::replace(&mut self.member[v as usize], false)
    }
    fn pop(&mut self) -> Option<u32> {
        while let Some((Entry(_, v), s)) = self.heap.pop() {
            let vi = v as usize;
            if self.member[vi] && self.stamp[vi] == s {
                self.member[vi] = false;
                return Some(v);
            }
        }
        None
    }
}

struct Lbt<const D: usize, N> {
    states: Vec<[f64; D]>,
    lb: Vec<f64>,
    apx: Vec<f64>,
    parent_apx: Vec<u32>,
    children: Children,
    graph: DynamicSssp,
    queue: LbQueue,
    nn: N,
    epsilon: f64,
    affected: Vec<u32>,
    affected2: Vec<u32>,
    stack: Vec<u32>,
}

impl<const D: usize, N: NearestNeighbors<D> + Default> Lbt<D, N> {
    fn add_node(&mut self, s: [f64; D], lb: f64, apx: f64, parent: u32) -> u32 {
        let i = self.states.len() as u32;
        self.states.push(s);
        self.lb.push(lb);
        self.apx.push(apx);
        self.parent_apx.push(NONE);
        self.children.push();
        self.graph.add_vertex();
        self.queue.grow(self.states.len());
        if parent != NONE {
            self.link(i, parent);
        }
        i
    }

    fn link(&mut self, c: u32, p: u32) {
        self.parent_apx[c as usize] = p;
        self.children.link(c, p);
    }

    fn unlink(&mut self, c: u32) {
        let p = self.parent_apx[c as usize];
        if p != NONE {
            self.children.unlink(c, p);
            self.parent_apx[c as usize] = NONE;
        }
    }

    fn dist(&self, a: u32, b: u32) -> f64 {
        super::space::distance2(&self.states[a as usize], &self.states[b as usize]).sqrt()
    }

    fn violates(&self, v: u32) -> bool {
        self.apx[v as usize] > (1.0 + self.epsilon) * self.lb[v as usize]
    }

    /// Whether `v` is `a` or one of its `T_apx` ancestors.
    fn is_ancestor(&self, v: u32, a: u32) -> bool {
        let mut at = a;
        let mut steps = 0;
        while at != NONE && steps <= self.states.len() {
            if at == v {
                return true;
            }
            at = self.parent_apx[at as usize];
            steps += 1;
        }
        false
    }

    /// Moves `child`'s `T_apx` parent to `parent` and shifts its subtree's costs.
    fn reparent(&mut self, child: u32, parent: u32) {
        let d = self.dist(parent, child);
        self.unlink(child);
        let delta = self.apx[parent as usize] + d - self.apx[child as usize];
        self.link(child, parent);
        self.apx[child as usize] = self.apx[parent as usize] + d;
        let mut stack = std::mem::take(&mut self.stack);
        stack.clear();
        self.children.append(child, &mut stack);
        while let Some(v) = stack.pop() {
            self.apx[v as usize] += delta;
            self.children.append(v, &mut stack);
        }
        self.stack = stack;
    }

    /// OMPL's `considerEdge(parent, child, c)`.
    fn consider_edge<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        parent: u32,
        child: u32,
        c: f64,
    ) {
        let potential = self.lb[parent as usize] + c;
        if self.apx[child as usize] > (1.0 + self.epsilon) * potential {
            let (ps, cs) = (self.states[parent as usize], self.states[child as usize]);
            if !si.check_motion(&ps, &cs) {
                return;
            }
        }
        let mut affected = std::mem::take(&mut self.affected);
        affected.clear();
        self.graph.add_edge(parent, child, c, true, &mut affected);
        for &m in &affected {
            self.lb[m as usize] = self.graph.dist[m as usize];
            if self.violates(m) {
                self.queue.insert(m, self.lb[m as usize]);
            }
        }
        let mut affected2 = std::mem::take(&mut self.affected2);
        while let Some(m) = self.queue.pop() {
            if !self.violates(m) {
                continue;
            }
            let pp = self.graph.parent[m as usize];
            if pp == NONE {
                continue;
            }
            let (ps, ms) = (self.states[pp as usize], self.states[m as usize]);
            if si.check_motion(&ps, &ms) {
                if !self.is_ancestor(m, pp) {
                    self.reparent(m, pp);
                }
            } else {
                affected2.clear();
                self.graph.remove_edge(pp, m, true, &mut affected2);
                for &a in &affected2 {
                    self.lb[a as usize] = self.graph.dist[a as usize];
                    if self.queue.remove(a) && self.violates(a) {
                        self.queue.insert(a, self.lb[a as usize]);
                    }
                }
                self.lb[m as usize] = self.graph.dist[m as usize];
                if self.violates(m) {
                    self.queue.insert(m, self.lb[m as usize]);
                }
                affected2.clear();
                self.graph.remove_edge(m, pp, false, &mut affected2);
            }
        }
        self.affected = affected;
        self.affected2 = affected2;
    }
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &LbtRrtParams,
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
    let k_rrg = std::f64::consts::E + std::f64::consts::E / D as f64;
    let mut t = Lbt::<D, N> {
        states: Vec::with_capacity(1024),
        lb: Vec::with_capacity(1024),
        apx: Vec::with_capacity(1024),
        parent_apx: Vec::with_capacity(1024),
        children: Children::with_capacity(1024),
        graph: DynamicSssp::default(),
        queue: LbQueue::default(),
        nn: N::default(),
        epsilon: p.epsilon,
        affected: Vec::new(),
        affected2: Vec::new(),
        stack: Vec::new(),
    };
    t.add_node(problem.start, 0.0, 0.0, NONE);
    t.nn.add(&problem.start, 0);

    let mut solution = NONE;
    let mut best_cost = f64::INFINITY;
    let mut nbh: Vec<(f64, u32)> = Vec::new();
    let mut sorted: Vec<(f64, u32)> = Vec::new();
    let mut iterations = 0u64;
    while !si.should_stop_at(iterations) {
        iterations += 1;
        let r = if rng.uniform() < p.goal_bias {
            problem.goal
        } else {
            si.space.sample_uniform(rng)
        };
        let Some((n, _)) = t.nn.nearest(&r) else {
            break;
        };
        let ns = t.states[n as usize];
        let d = si.space.distance(&ns, &r);
        if d == 0.0 {
            continue;
        }
        let x = if d > range {
            si.space.interpolate(&ns, &r, range / d)
        } else {
            r
        };
        if si.check_motion(&ns, &x) {
            let dist_n = si.space.distance(&ns, &x);
            let m = t.add_node(x, t.lb[n as usize] + dist_n, t.apx[n as usize] + dist_n, n);
            let mut dummy = Vec::new();
            t.graph.add_edge(n, m, dist_n, false, &mut dummy);
            let k = (k_rrg * ((t.nn.len() + 1) as f64).ln()).ceil() as usize;
            // The set, in no order: it is sorted by lower bound just below.
            t.nn.nearest_k_set(&x, k, &mut nbh);
            t.nn.add(&x, m);
            // Sort by c_lb(v) + |v - x| (OMPL's IsLessThan), ties by node index.
            sorted.clear();
            sorted.extend(nbh.iter().map(|&(d2, j)| (t.lb[j as usize] + d2.sqrt(), j)));
            sorted.sort_unstable_by_key(|&(c, j)| order_key(c, j));
            if let Some(&(_, front)) = sorted.first() {
                if t.parent_apx[m as usize] != front {
                    for &(_, j) in &sorted {
                        let c = t.dist(j, m);
                        t.consider_edge(si, j, m, c);
                    }
                }
            }
            for &(_, j) in &sorted {
                let c = t.dist(m, j);
                t.consider_edge(si, m, j, c);
            }
            if problem.is_goal(&x) {
                solution = m;
            }
            if solution != NONE && best_cost != t.apx[solution as usize] {
                best_cost = t.apx[solution as usize];
                progress.record(si, best_cost);
            }
        }
    }
    let edges = if record_edges {
        (0..t.states.len())
            .filter(|&c| t.parent_apx[c] != NONE)
            .map(|c| (t.states[t.parent_apx[c] as usize], t.states[c]))
            .collect()
    } else {
        Vec::new()
    };
    if solution == NONE {
        return progress.finish(si, Status::Timeout, Vec::new(), iterations, edges);
    }
    let mut path = Vec::new();
    let mut at = solution;
    while at != NONE && path.len() <= t.states.len() {
        path.push(t.states[at as usize]);
        at = t.parent_apx[at as usize];
    }
    path.reverse();
    progress.finish(si, Status::ExactSolution, path, iterations, edges)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bellman-Ford from vertex 0 over the test's own edge list `(from, to, weight)`,
    /// kept apart from the structure's slab so that a wrong deletion, weight or end in
    /// `DynamicSssp` cannot carry over into the oracle.
    fn reference(n: usize, edges: &[(u32, u32, f64)]) -> Vec<f64> {
        let mut d = vec![f64::INFINITY; n];
        d[0] = 0.0;
        for _ in 0..n {
            for &(a, b, w) in edges {
                if d[a as usize] + w < d[b as usize] {
                    d[b as usize] = d[a as usize] + w;
                }
            }
        }
        d
    }

    #[test]
    fn dynamic_sssp_matches_bellman_ford_under_insertions_and_deletions() {
        let mut rng = Rng::derive(5, "sssp-test", &[]);
        let mut g = DynamicSssp::default();
        let n = 40usize;
        for _ in 0..n {
            g.add_vertex();
        }
        // Every live edge, parallel ones included (`remove_edge` deletes all of v -> w).
        let mut edges: Vec<(u32, u32, f64)> = Vec::new();
        let mut aff = Vec::new();
        let (mut removed, mut reached) = (0, 0);
        for step in 0..600 {
            if step % 3 == 2 && !edges.is_empty() {
                let k = rng.below(edges.len() as u64) as usize;
                let (a, b, _) = edges[k];
                edges.retain(|&(x, y, _)| (x, y) != (a, b));
                g.remove_edge(a, b, true, &mut aff);
                removed += 1;
            } else {
                let a = rng.below(n as u64) as u32;
                let b = rng.below(n as u64) as u32;
                if a == b {
                    continue;
                }
                let w = rng.range(0.1, 10.0);
                g.add_edge(a, b, w, true, &mut aff);
                edges.push((a, b, w));
            }
            let want = reference(n, &edges);
            for (v, &y) in want.iter().enumerate() {
                let x = g.dist[v];
                assert!(
                    (x.is_infinite() && y.is_infinite()) || (x - y).abs() < 1e-9,
                    "step {step} vertex {v}: {x} vs {y}"
                );
                // The shortest-path tree: a reached vertex's parent reaches it by a live
                // edge whose weight makes up the distance.
                if v != 0 && x.is_finite() {
                    reached += 1;
                    let p = g.parent[v];
                    let tight = edges.iter().any(|&(a, b, w)| {
                        a == p && b as usize == v && (g.dist[p as usize] + w - x).abs() < 1e-9
                    });
                    assert!(
                        tight,
                        "step {step}: vertex {v}'s parent {p} is not on a live edge"
                    );
                }
            }
        }
        assert!(
            removed > 100 && reached > 1000,
            "{removed} deletions, {reached} reached"
        );
    }
}
