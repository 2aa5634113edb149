//! BIT*, batch informed trees (Gammell, Barfoot & Srinivasa 2020), as OMPL's
//! `geometric::BITstar` with its defaults (k-nearest, graph pruning, no just-in-time sampling,
//! samples kept on prune, no approximate solutions; inflation and truncation factors 1, which
//! make OMPL's ABIT*-generalised loop plain BIT*).
//!
//! The implicit graph is the start, the goal and batches of `samples_per_batch` valid samples
//! (uniform until a solution exists, then uniform in the informed set; one check each), with
//! edges between each vertex and its `k = ceil(rewire_factor * (e + e/d) * ln(q))` nearest
//! samples, `q` the number of states when the batch began. One edge queue, ordered
//! lexicographically by `(g(v) + c^(v,x) + h^(x), g(v) + c^(v,x), g(v))`, drives the search:
//! each iteration pops the best edge; an edge already in the tree expands its child (its
//! outgoing edges enter the queue); an edge that can still improve the solution and the
//! child's cost is collision-checked (once: edges are remembered as valid or invalid) and, if
//! it helps, added, rewiring the child when it already had a parent. A vertex's outgoing edges
//! are queued when it joins the tree, and again whenever its cost drops (its queued edges'
//! keys follow its cost). When the queue cannot improve the solution, the batch ends; once a
//! solution exists, each batch is followed by one more pass over the vertices whose cost
//! dropped after they were expanded (OMPL's inconsistent set). Before a batch, if at least 5%
//! of the states cannot improve the solution, they are pruned: samples whose heuristic
//! `g^ + h^` is not below the solution cost are dropped, and vertices whose `g + h^` exceeds it
//! leave the tree (kept as samples when their heuristic still allows). The search stops when
//! the budget is spent or the solution is the straight line (`c_best = |start - goal|`).
//!
//! Check counts follow OMPL: the goal and the start are checked once each (goal first), every
//! sample once, every new edge once (`checkMotion`). Sampling a batch does not test the
//! termination condition, so a batch is generated in full even when it exhausts the budget.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use super::nn::NearestNeighbors;
use super::sampling::{sample_informed, unit_ball_measure, Phs};
use super::space::{
    distance2, Problem, Progress, SolveResult, SpaceInformation, StateValidityChecker, Status,
};
use super::tree::{goal_is_valid, start_is_valid, Children, NONE};
use crate::rng::Rng;

/// OMPL's `BITstar` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BitStarParams {
    /// Valid samples added per batch (OMPL default 100).
    pub samples_per_batch: u64,
    /// Scales the k-nearest count or the r-disc radius (OMPL default 1.1).
    pub rewire_factor: f64,
    /// k-nearest (OMPL default) rather than r-disc connections.
    pub use_k_nearest: bool,
    /// Prune before a batch when at least this fraction of the states could be pruned
    /// (OMPL's `prune_threshold_as_fractional_cost_change`, default 0.05).
    pub prune_fraction: f64,
    /// OMPL's `use_graph_pruning` (default on).
    pub use_graph_pruning: bool,
}

/// Attempts of the informed sampler per sample (OMPL allows `u32::MAX`; the informed set of a
/// path inside the space always has positive measure there, so this is only a guard).
const INFORMED_ATTEMPTS: u64 = 1_000_000;

/// A queued edge's heap entry: the lexicographic key, the slot, and the slot's version when
/// pushed. The key's three costs are non-negative, so their
/// bit patterns order as their values do and compare as integers (the heap's
/// comparisons were a fifth of BIT*'s time with `total_cmp`).
#[derive(Debug, Clone, Copy)]
struct QEntry {
    key: [u64; 3],
    slot: u32,
    version: u32,
}

fn key_bits(key: [f64; 3]) -> [u64; 3] {
    debug_assert!(key.iter().all(|k| *k >= 0.0));
    key.map(f64::to_bits)
}

impl PartialEq for QEntry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for QEntry {}
impl PartialOrd for QEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for QEntry {
    /// Greater = popped first: the lexicographically smaller key, then the lower slot.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .cmp(&self.key)
            .then_with(|| other.slot.cmp(&self.slot))
    }
}

/// The edge queue: a slab of queued edges `(parent, child)` linked into per-vertex outgoing
/// and incoming lists, and a binary heap of versioned entries (an update pushes a new entry
/// and retires the old one).
#[derive(Debug, Default)]
struct EdgeQueue {
    parent: Vec<u32>,
    child: Vec<u32>,
    version: Vec<u32>,
    alive: Vec<bool>,
    next_out: Vec<u32>,
    prev_out: Vec<u32>,
    next_in: Vec<u32>,
    prev_in: Vec<u32>,
    free: Vec<u32>,
    out_head: Vec<u32>,
    in_head: Vec<u32>,
    heap: BinaryHeap<QEntry>,
    /// The queued children of `marked_parent`: `mark[c] == generation` and their slots, so
    /// that enqueueing a vertex's edges finds duplicates in O(1) instead of scanning lists.
    mark: Vec<u32>,
    mark_slot: Vec<u32>,
    generation: u32,
    marked_parent: u32,
}

impl EdgeQueue {
    fn grow(&mut self, n: usize) {
        self.out_head.resize(n, NONE);
        self.in_head.resize(n, NONE);
        self.mark.resize(n, 0);
        self.mark_slot.resize(n, NONE);
    }

    /// Marks the children of `p`'s queued edges, before enqueueing `p`'s edges.
    fn begin_parent(&mut self, p: u32) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.generation = 1;
        }
        self.marked_parent = p;
        let mut s = self.out_head[p as usize];
        while s != NONE {
            let c = self.child[s as usize] as usize;
            self.mark[c] = self.generation;
            self.mark_slot[c] = s;
            s = self.next_out[s as usize];
        }
    }

    fn clear(&mut self) {
        self.parent.clear();
        self.child.clear();
        self.version.clear();
        self.alive.clear();
        self.next_out.clear();
        self.prev_out.clear();
        self.next_in.clear();
        self.prev_in.clear();
        self.free.clear();
        self.out_head.iter_mut().for_each(|h| *h = NONE);
        self.in_head.iter_mut().for_each(|h| *h = NONE);
        self.heap.clear();
        self.marked_parent = NONE;
    }

    fn find(&self, p: u32, c: u32) -> u32 {
        let mut s = self.in_head[c as usize];
        while s != NONE {
            if self.parent[s as usize] == p {
                return s;
            }
            s = self.next_in[s as usize];
        }
        NONE
    }

    /// Inserts the edge, or re-keys it when it is already queued.
    fn enqueue(&mut self, p: u32, c: u32, key: [f64; 3]) {
        let marked = self.marked_parent == p && p != NONE;
        let s = if marked {
            if self.mark[c as usize] == self.generation {
                self.mark_slot[c as usize]
            } else {
                NONE
            }
        } else {
            self.find(p, c)
        };
        if s != NONE {
            let si = s as usize;
            self.version[si] = self.version[si].wrapping_add(1);
            self.heap.push(QEntry {
                key: key_bits(key),
                slot: s,
                version: self.version[si],
            });
            return;
        }
        let s = match self.free.pop() {
            Some(s) => s,
            None => {
                let s = self.parent.len() as u32;
                self.parent.push(NONE);
                self.child.push(NONE);
                self.version.push(0);
                self.alive.push(false);
                self.next_out.push(NONE);
                self.prev_out.push(NONE);
                self.next_in.push(NONE);
                self.prev_in.push(NONE);
                s
            }
        };
        let si = s as usize;
        self.parent[si] = p;
        self.child[si] = c;
        self.alive[si] = true;
        self.version[si] = self.version[si].wrapping_add(1);
        let oh = self.out_head[p as usize];
        self.next_out[si] = oh;
        self.prev_out[si] = NONE;
        if oh != NONE {
            self.prev_out[oh as usize] = s;
        }
        self.out_head[p as usize] = s;
        let ih = self.in_head[c as usize];
        self.next_in[si] = ih;
        self.prev_in[si] = NONE;
        if ih != NONE {
            self.prev_in[ih as usize] = s;
        }
        self.in_head[c as usize] = s;
        self.heap.push(QEntry {
            key: key_bits(key),
            slot: s,
            version: self.version[si],
        });
        if marked {
            self.mark[c as usize] = self.generation;
            self.mark_slot[c as usize] = s;
        }
    }

    /// A new key for a queued edge (its parent's cost changed).
    fn rekey(&mut self, s: u32, key: [f64; 3]) {
        let si = s as usize;
        self.version[si] = self.version[si].wrapping_add(1);
        self.heap.push(QEntry {
            key: key_bits(key),
            slot: s,
            version: self.version[si],
        });
    }

    fn remove_slot(&mut self, s: u32) {
        let si = s as usize;
        if !self.alive[si] {
            return;
        }
        self.alive[si] = false;
        if self.parent[si] == self.marked_parent {
            self.mark[self.child[si] as usize] = 0;
        }
        let (p, c) = (self.parent[si] as usize, self.child[si] as usize);
        let (po, no) = (self.prev_out[si], self.next_out[si]);
        if po != NONE {
            self.next_out[po as usize] = no;
        } else {
            self.out_head[p] = no;
        }
        if no != NONE {
            self.prev_out[no as usize] = po;
        }
        let (pi, ni) = (self.prev_in[si], self.next_in[si]);
        if pi != NONE {
            self.next_in[pi as usize] = ni;
        } else {
            self.in_head[c] = ni;
        }
        if ni != NONE {
            self.prev_in[ni as usize] = pi;
        }
        self.free.push(s);
    }

    fn is_current(&self, e: &QEntry) -> bool {
        let si = e.slot as usize;
        self.alive[si] && self.version[si] == e.version
    }

    /// Drops retired entries from the top; true when no queued edge remains.
    fn is_empty(&mut self) -> bool {
        while let Some(top) = self.heap.peek() {
            if self.is_current(top) {
                return false;
            }
            self.heap.pop();
        }
        true
    }

    fn pop(&mut self) -> Option<(u32, u32)> {
        while let Some(top) = self.heap.pop() {
            if self.is_current(&top) {
                let si = top.slot as usize;
                let edge = (self.parent[si], self.child[si]);
                self.remove_slot(top.slot);
                return Some(edge);
            }
        }
        None
    }

    fn out_slots(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        let mut s = self.out_head[v as usize];
        while s != NONE {
            out.push(s);
            s = self.next_out[s as usize];
        }
    }

    fn in_slots(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        let mut s = self.in_head[v as usize];
        while s != NONE {
            out.push(s);
            s = self.next_in[s as usize];
        }
    }
}

/// A multiplicative hasher for the `(parent, child)` pair keys of the edge lists (SipHash is
/// several times slower and its DoS resistance is not needed here).
#[derive(Debug, Default, Clone, Copy)]
struct PairHasher(u64);

impl std::hash::Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

type PairSet = HashSet<u64, std::hash::BuildHasherDefault<PairHasher>>;

fn pair(p: u32, c: u32) -> u64 {
    ((p as u64) << 32) | c as u64
}

struct Bit<'p, const D: usize, N> {
    problem: &'p Problem<D>,
    p: BitStarParams,
    // Per state (samples and vertices).
    states: Vec<[f64; D]>,
    g_hat: Vec<f64>,
    h_hat: Vec<f64>,
    parent: Vec<u32>,
    edge_cost: Vec<f64>,
    cost: Vec<f64>,
    cost_at_expansion: Vec<f64>,
    expansion_search: Vec<u32>,
    rewire_expanded: Vec<bool>,
    pruned: Vec<bool>,
    in_samples: Vec<bool>,
    children: Children,
    // The implicit graph.
    nn: N,
    start: u32,
    goal: u32,
    recycled: Vec<u32>,
    num_generated: u64,
    batch: u64,
    sampled_cost: f64,
    k: usize,
    r: f64,
    k_rgg: f64,
    approximation_measure: f64,
    phs: Phs<D>,
    // The search.
    queue: EdgeQueue,
    search_id: u32,
    inconsistent: Vec<u32>,
    blacklist: PairSet,
    whitelist: PairSet,
    best_cost: f64,
    has_solution: bool,
    min_cost: f64,
    search_done: bool,
    final_search_on_batch: bool,
    // Scratch.
    nbh: Vec<(f64, u32)>,
    kids: Vec<u32>,
    slots: Vec<u32>,
    stack: Vec<u32>,
}

impl<const D: usize, N: NearestNeighbors<D> + Default> Bit<'_, D, N> {
    fn add_state(&mut self, s: [f64; D], root: bool) -> u32 {
        let i = self.states.len() as u32;
        self.states.push(s);
        self.g_hat.push(distance2(&self.problem.start, &s).sqrt());
        self.h_hat.push(distance2(&s, &self.problem.goal).sqrt());
        self.parent.push(NONE);
        self.edge_cost.push(f64::INFINITY);
        self.cost.push(if root { 0.0 } else { f64::INFINITY });
        self.cost_at_expansion.push(f64::INFINITY);
        self.expansion_search.push(0);
        self.rewire_expanded.push(false);
        self.pruned.push(false);
        self.in_samples.push(true);
        self.children.push();
        self.queue.grow(self.states.len());
        self.nn.add(&s, i);
        i
    }

    fn is_root(&self, v: u32) -> bool {
        v == self.start
    }

    fn in_tree(&self, v: u32) -> bool {
        self.is_root(v) || self.parent[v as usize] != NONE
    }

    fn c_hat(&self, a: u32, b: u32) -> f64 {
        distance2(&self.states[a as usize], &self.states[b as usize]).sqrt()
    }

    fn key(&self, p: u32, c: u32) -> [f64; 3] {
        self.key_with(p, c, self.c_hat(p, c))
    }

    /// [`Bit::key`] given `c_hat(p, c)`.
    fn key_with(&self, p: u32, c: u32, c_hat: f64) -> [f64; 3] {
        let g = self.cost[p as usize];
        let to = g + c_hat;
        [to + self.h_hat[c as usize], to, g]
    }

    fn expanded_on_current(&self, v: u32) -> bool {
        self.expansion_search[v as usize] == self.search_id
    }

    fn register_expansion(&mut self, v: u32) {
        self.cost_at_expansion[v as usize] = self.cost[v as usize];
        self.expansion_search[v as usize] = self.search_id;
    }

    fn consistent(&self, v: u32) -> bool {
        self.cost[v as usize] == self.cost_at_expansion[v as usize]
    }

    fn unlink_child(&mut self, c: u32) {
        let p = self.parent[c as usize];
        if p != NONE {
            self.children.unlink(c, p);
        }
    }

    /// OMPL's `Vertex::updateCostAndDepth(true)`: recompute `v`'s cost from its parent, re-key
    /// its queued outgoing edges, and cascade to its descendants.
    fn update_cost_cascade(&mut self, v: u32) {
        let mut stack = std::mem::take(&mut self.stack);
        let mut slots = std::mem::take(&mut self.slots);
        stack.clear();
        stack.push(v);
        while let Some(u) = stack.pop() {
            let ui = u as usize;
            if self.is_root(u) {
                self.cost[ui] = 0.0;
            } else if self.parent[ui] == NONE {
                self.cost[ui] = f64::INFINITY;
            } else {
                self.cost[ui] = self.cost[self.parent[ui] as usize] + self.edge_cost[ui];
                self.queue.out_slots(u, &mut slots);
                for &s in &slots {
                    let c = self.queue.child[s as usize];
                    let key = self.key(u, c);
                    self.queue.rekey(s, key);
                }
            }
            self.children.append(u, &mut stack);
        }
        self.stack = stack;
        self.slots = slots;
    }

    /// `removeParent(false)`: no parent, infinite cost, descendants untouched.
    fn remove_parent(&mut self, v: u32) {
        self.unlink_child(v);
        self.parent[v as usize] = NONE;
        self.cost[v as usize] = f64::INFINITY;
    }

    fn can_improve_vertex(&self, v: u32) -> bool {
        self.g_hat[v as usize] + self.h_hat[v as usize] <= self.best_cost
    }

    fn can_sample_be_pruned(&self, v: u32) -> bool {
        self.g_hat[v as usize] + self.h_hat[v as usize] >= self.best_cost
    }

    fn can_vertex_be_disconnected(&self, v: u32) -> bool {
        self.cost[v as usize] + self.h_hat[v as usize] > self.best_cost
    }

    fn enqueue_conditionally(&mut self, p: u32, c: u32) {
        // The cost tests before the blacklist's lookup (most neighbours fail them), and
        // the edge's length computed once for both.
        let c_hat = self.c_hat(p, c);
        let to = self.g_hat[p as usize] + c_hat;
        let mut ok = to + self.h_hat[c as usize] <= self.best_cost;
        if ok && self.parent[c as usize] != NONE {
            ok = to <= self.cost[c as usize];
        }
        if ok && !self.blacklist.contains(&pair(p, c)) {
            let key = self.key_with(p, c, c_hat);
            self.queue.enqueue(p, c, key);
        }
    }

    /// OMPL's `ImplicitGraph::updateSamples`: generate the current batch the first time a
    /// neighbourhood is asked for after `add_new_samples`.
    fn update_samples<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        rng: &mut Rng,
    ) {
        let required = self.best_cost;
        if self.sampled_cost < required {
            let num_required = self.num_generated + self.batch;
            let max_tries = num_required.saturating_mul(2);
            let mut tries = 0u64;
            while tries < max_tries && self.num_generated < num_required {
                tries += 1;
                let Some(s) =
                    sample_informed(&si.space, &self.phs, required, INFORMED_ATTEMPTS, rng)
                else {
                    continue;
                };
                if si.is_valid(&s) {
                    self.add_state(s, false);
                    self.num_generated += 1;
                }
            }
            self.sampled_cost = required;
        }
    }

    fn insert_outgoing_edges<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        rng: &mut Rng,
        v: u32,
    ) {
        if !self.can_improve_vertex(v) {
            return;
        }
        self.update_samples(si, rng);
        let mut nbh = std::mem::take(&mut self.nbh);
        let q = self.states[v as usize];
        if self.p.use_k_nearest {
            // In no order: the queue pops edges by key and then by slot, so the order
            // edges are enqueued in matters only between exactly equal keys (OMPL enqueues
            // its sorted neighbourhood; this skips the sort).
            self.nn.nearest_k_set(&q, self.k, &mut nbh);
        } else {
            self.nn.nearest_r(&q, self.r, &mut nbh);
        }
        // enqueueEdges: the current children first, then the neighbours.
        let mut kids = std::mem::take(&mut self.kids);
        kids.clear();
        self.children.append(v, &mut kids);
        self.queue.begin_parent(v);
        for &c in &kids {
            self.enqueue_conditionally(v, c);
        }
        let mut rewiring = false;
        for &(_, c) in &nbh {
            if !self.in_tree(c) {
                self.enqueue_conditionally(v, c);
            } else if !self.rewire_expanded[v as usize] {
                rewiring = true;
                if !self.is_root(c)
                    && c != v
                    && self.parent[c as usize] != v
                    && (self.is_root(v) || c != self.parent[v as usize])
                {
                    self.enqueue_conditionally(v, c);
                }
            }
        }
        if rewiring {
            self.rewire_expanded[v as usize] = true;
        }
        self.nbh = nbh;
        self.kids = kids;
    }

    fn add_edge<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        rng: &mut Rng,
        p: u32,
        c: u32,
        cost: f64,
    ) {
        if self.parent[c as usize] != NONE {
            self.unlink_child(c);
        }
        self.parent[c as usize] = p;
        self.edge_cost[c as usize] = cost;
        self.children.link(c, p);
        self.update_cost_cascade(c);
        if !self.expanded_on_current(c) {
            self.insert_outgoing_edges(si, rng, c);
        } else {
            self.inconsistent.push(c);
        }
    }

    fn update_goal_vertex<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &SpaceInformation<'_, D, V>,
        progress: &mut Progress,
    ) {
        let g = self.goal;
        if g != NONE && self.in_tree(g) {
            let c = self.cost[g as usize];
            if !self.has_solution || c != self.best_cost {
                self.has_solution = true;
                self.best_cost = c;
                progress.record(si, c);
            }
        }
    }

    fn prune<V: StateValidityChecker<D> + ?Sized>(&mut self, si: &SpaceInformation<'_, D, V>) {
        if !self.has_solution {
            return;
        }
        let n = self.states.len();
        let (mut prunable, mut samples, mut vertices) = (0usize, 0usize, 0usize);
        for v in 0..n as u32 {
            if self.in_samples[v as usize] {
                samples += 1;
                if self.in_tree(v) {
                    vertices += 1;
                }
                if self.can_sample_be_pruned(v) {
                    prunable += 1;
                }
            }
        }
        if (prunable as f64) / ((samples + vertices) as f64) < self.p.prune_fraction {
            return;
        }
        self.approximation_measure = si.space.measure().min(self.phs.measure(self.best_cost));
        let mut slots = std::mem::take(&mut self.slots);
        let list: Vec<u32> = (0..n as u32)
            .filter(|&v| self.in_samples[v as usize])
            .collect();
        for v in list {
            let vi = v as usize;
            if self.in_tree(v) {
                if !self.can_vertex_be_disconnected(v) {
                    continue;
                }
                // pruneVertex.
                if !self.consistent(v) {
                    self.inconsistent.retain(|&u| u != v);
                }
                if self.parent[vi] != NONE {
                    self.remove_parent(v);
                }
                let mut c = self.children.first(v);
                while c != NONE {
                    let next = self.children.next(c);
                    if !self.consistent(c) {
                        self.inconsistent.retain(|&u| u != c);
                    }
                    self.remove_parent(c);
                    self.queue.out_slots(c, &mut slots);
                    for &s in &slots {
                        self.queue.remove_slot(s);
                    }
                    c = next;
                }
                self.queue.out_slots(v, &mut slots);
                for &s in &slots {
                    self.queue.remove_slot(s);
                }
                self.queue.in_slots(v, &mut slots);
                for &s in &slots {
                    self.queue.remove_slot(s);
                }
                self.in_samples[vi] = false;
                if self.can_sample_be_pruned(v) {
                    self.pruned[vi] = true;
                } else {
                    self.recycled.push(v);
                }
            } else if self.can_sample_be_pruned(v) {
                self.queue.in_slots(v, &mut slots);
                for &s in &slots {
                    self.queue.remove_slot(s);
                }
                self.in_samples[vi] = false;
                self.pruned[vi] = true;
            }
        }
        self.slots = slots;
        self.rebuild_nn();
    }

    fn rebuild_nn(&mut self) {
        self.nn.clear();
        for v in 0..self.states.len() {
            if self.in_samples[v] {
                self.nn.add(&self.states[v], v as u32);
            }
        }
    }

    fn new_batch(&mut self) {
        // addNewSamples.
        self.sampled_cost = 0.0;
        // updateNearestTerms (pruning enabled: the states in the graph now).
        let mut q = self.nn.len() as u64;
        if q == 2 {
            q += self.batch;
        }
        let q = q.max(2) as f64;
        if self.p.use_k_nearest {
            self.k = (self.p.rewire_factor * self.k_rgg * q.ln()).ceil().max(0.0) as usize;
        } else {
            let dim = D as f64;
            let r_min =
                (2.0 * (1.0 + 1.0 / dim) * (self.approximation_measure / unit_ball_measure(D)))
                    .powf(1.0 / dim);
            self.r = self.p.rewire_factor * r_min * (q.ln() / q).powf(1.0 / dim);
        }
        let recycled = std::mem::take(&mut self.recycled);
        for &v in &recycled {
            self.in_samples[v as usize] = true;
            self.nn.add(&self.states[v as usize], v);
        }
        self.recycled = recycled;
        self.recycled.clear();
    }

    fn insert_outgoing_edges_of_start<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        rng: &mut Rng,
    ) {
        let s = self.start;
        self.insert_outgoing_edges(si, rng, s);
    }

    fn iterate<V: StateValidityChecker<D> + ?Sized>(
        &mut self,
        si: &mut SpaceInformation<'_, D, V>,
        rng: &mut Rng,
        progress: &mut Progress,
    ) {
        if self.search_done || self.queue.is_empty() {
            if self.final_search_on_batch || !self.has_solution {
                if self.p.use_graph_pruning {
                    self.prune(si);
                }
                self.new_batch();
                self.queue.clear();
                self.search_id = self.search_id.wrapping_add(1);
                self.insert_outgoing_edges_of_start(si, rng);
                self.final_search_on_batch = false;
            } else {
                let inconsistent = std::mem::take(&mut self.inconsistent);
                for &v in &inconsistent {
                    if !self.pruned[v as usize] && self.in_tree(v) {
                        self.insert_outgoing_edges(si, rng, v);
                    }
                }
                self.inconsistent = inconsistent;
                self.inconsistent.clear();
                self.final_search_on_batch = true;
            }
            self.search_done = false;
            return;
        }
        let Some((p, c)) = self.queue.pop() else {
            return;
        };
        if self.parent[c as usize] == p {
            if !self.expanded_on_current(p) {
                self.register_expansion(p);
            }
            self.insert_outgoing_edges(si, rng, c);
            return;
        }
        let c_hat = self.c_hat(p, c);
        let g_p = self.cost[p as usize];
        if g_p + c_hat + self.h_hat[c as usize] < self.best_cost {
            if g_p + c_hat < self.cost[c as usize] {
                let true_cost = c_hat;
                if self.g_hat[p as usize] + true_cost + self.h_hat[c as usize] < self.best_cost {
                    let key = pair(p, c);
                    let valid = self.whitelist.contains(&key) || {
                        let (ps, cs) = (self.states[p as usize], self.states[c as usize]);
                        si.check_motion(&ps, &cs)
                    };
                    if valid {
                        self.whitelist.insert(key);
                        if g_p + true_cost < self.cost[c as usize] {
                            self.add_edge(si, rng, p, c, true_cost);
                            self.update_goal_vertex(si, progress);
                            if !self.expanded_on_current(p) {
                                self.register_expansion(p);
                            }
                        }
                    } else {
                        self.blacklist.insert(key);
                    }
                }
            }
        } else {
            self.search_done = true;
        }
    }

    fn best_path(&self) -> Vec<[f64; D]> {
        let mut path = Vec::new();
        let mut at = self.goal;
        while at != NONE && path.len() <= self.states.len() {
            path.push(self.states[at as usize]);
            if self.is_root(at) {
                path.reverse();
                return path;
            }
            at = self.parent[at as usize];
        }
        Vec::new()
    }
}

pub fn solve<const D: usize, V, N>(
    si: &mut SpaceInformation<'_, D, V>,
    problem: &Problem<D>,
    p: &BitStarParams,
    rng: &mut Rng,
    record_edges: bool,
) -> SolveResult<D>
where
    V: StateValidityChecker<D> + ?Sized,
    N: NearestNeighbors<D> + Default,
{
    let mut progress = Progress::new();
    // updateStartAndGoalStates: the goal first, then the start.
    let goal_ok = goal_is_valid(si, problem);
    let start_ok = start_is_valid(si, problem);
    if !start_ok {
        return progress.finish(si, Status::InvalidStart, Vec::new(), 0, Vec::new());
    }
    if !goal_ok {
        return progress.finish(si, Status::InvalidGoal, Vec::new(), 0, Vec::new());
    }
    let mut b = Bit::<D, N> {
        problem,
        p: *p,
        states: Vec::with_capacity(4096),
        g_hat: Vec::with_capacity(4096),
        h_hat: Vec::with_capacity(4096),
        parent: Vec::with_capacity(4096),
        edge_cost: Vec::with_capacity(4096),
        cost: Vec::with_capacity(4096),
        cost_at_expansion: Vec::with_capacity(4096),
        expansion_search: Vec::with_capacity(4096),
        rewire_expanded: Vec::with_capacity(4096),
        pruned: Vec::with_capacity(4096),
        in_samples: Vec::with_capacity(4096),
        children: Children::with_capacity(4096),
        nn: N::default(),
        start: NONE,
        goal: NONE,
        recycled: Vec::new(),
        num_generated: 0,
        batch: p.samples_per_batch,
        sampled_cost: f64::INFINITY,
        k: 2,
        r: f64::INFINITY,
        k_rgg: std::f64::consts::E + std::f64::consts::E / D as f64,
        approximation_measure: si.space.measure(),
        phs: Phs::new(problem.start, problem.goal),
        queue: EdgeQueue {
            marked_parent: NONE,
            ..EdgeQueue::default()
        },
        search_id: 1,
        inconsistent: Vec::new(),
        blacklist: PairSet::default(),
        whitelist: PairSet::default(),
        best_cost: f64::INFINITY,
        has_solution: false,
        min_cost: 0.0,
        search_done: false,
        final_search_on_batch: false,
        nbh: Vec::new(),
        kids: Vec::new(),
        slots: Vec::new(),
        stack: Vec::new(),
    };
    b.goal = b.add_state(problem.goal, false);
    b.start = b.add_state(problem.start, true);
    b.min_cost = b.h_hat[b.start as usize];
    b.insert_outgoing_edges_of_start(si, rng);
    let mut iterations = 0u64;
    while !si.should_stop() && b.min_cost < b.best_cost {
        iterations += 1;
        b.iterate(si, rng, &mut progress);
    }
    let edges = if record_edges {
        (0..b.states.len())
            .filter(|&c| !b.pruned[c] && b.parent[c] != NONE)
            .map(|c| (b.states[b.parent[c] as usize], b.states[c]))
            .collect()
    } else {
        Vec::new()
    };
    if !b.has_solution {
        return progress.finish(si, Status::Timeout, Vec::new(), iterations, edges);
    }
    let path = b.best_path();
    progress.finish(si, Status::ExactSolution, path, iterations, edges)
}
