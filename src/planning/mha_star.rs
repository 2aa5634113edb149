//! Multi-Heuristic A* with shared g-values (SMHA*, Aine et al., IJRR 2016),
//! and weighted A* as its special case without inadmissible heuristics.
//!
//! Why it is shaped this way: case study C runs about 10^5 searches (every
//! environment times every heuristic), each on the same small lattice, so the
//! search is a reusable workspace ([`MhaStar`]) whose per-state arrays are reset
//! lazily by a generation counter, and whose open lists are binary heaps of
//! `(key, g, state)` entries with stale-entry skipping instead of decrease-key.
//! No allocation happens per node. The graph is anything implementing [`Graph`]
//! (flat adjacency behind a callback), and heuristics are one closure
//! `h(queue, state)`, so the planner knows nothing of arms or lattices.
//!
//! The loop follows SBPL's `MHAPlanner::replan` (the implementation the paper's
//! authors used), with queue 0 the anchor and queues `1..=n` inadmissible:
//!
//! - `key_q(s) = g(s) + w1 * h_q(s)` for every queue (SBPL inflates the
//!   inadmissible keys by `w1` as well).
//! - Round robin over `i = 1..=n`: if `min key_i <= w2 * min key_0`, then stop
//!   when `g(goal) <= min key_i`, else expand the top of queue `i` (it becomes
//!   closed for the inadmissible searches); otherwise stop when
//!   `g(goal) <= min key_0`, else expand the top of the anchor (closed for the
//!   anchor).
//! - Expanding `s` removes it from every open list. A successor `t` whose g
//!   improves is (re)inserted in the anchor unless closed there, and, unless
//!   also closed for the inadmissible searches, in each queue `i` whose key
//!   satisfies `key_i(t) <= w2 * key_0(t)` (SBPL's insertion test).
//! - The start goes into every queue. Expansions are counted as SBPL does: one
//!   per expansion, over all queues; the search stops ("saturates") when the
//!   count reaches `max_expansions`.
//!
//! With `n = 0` the loop is weighted A* with key `g + w1 * h_0`. Guarantees
//! (for a consistent `h_0` and non-negative edge costs): weighted A* returns a
//! path of cost at most `w1 * c*`, SMHA* at most `w1 * w2 * c*`; each state is
//! expanded at most twice by SMHA* (once per kind of queue), once by weighted A*.
//!
//! Ties among equal keys go to the larger g (the deeper state), then to the
//! lower state index, so every search is a deterministic function of its input.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A directed graph with non-negative edge costs over states `0..n_states()`.
pub trait Graph {
    fn n_states(&self) -> usize;
    /// Calls `f(successor, cost)` for every edge leaving `s`.
    fn for_each_successor<F: FnMut(usize, f64)>(&self, s: usize, f: F);
}

/// Search parameters: `w1` inflates every key, `w2` bounds how far the
/// inadmissible queues may run ahead of the anchor; both must be >= 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MhaParams {
    pub w1: f64,
    pub w2: f64,
    /// The search stops after this many expansions (counted over all queues).
    pub max_expansions: u64,
}

/// The outcome of one search.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchResult {
    /// A path to the goal was found.
    pub found: bool,
    /// The search stopped because it reached `max_expansions`.
    pub saturated: bool,
    /// Expansions over all queues (SBPL's count).
    pub expansions: u64,
    pub anchor_expansions: u64,
    pub inadmissible_expansions: u64,
    /// States from start to goal along the back-pointers (empty when not found).
    pub path: Vec<usize>,
    /// g(goal) when the search stopped (infinite when not found): the value the
    /// bounds are about, and an upper bound on the cost of `path`. (SMHA* can
    /// lower the g of a state after expanding it; the back-pointers of its
    /// successors then lead through a cheaper path than g(goal) records.)
    pub cost: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SearchError {
    #[error("state {state} is out of range for a graph of {n_states} states")]
    StateOutOfRange { state: usize, n_states: usize },
    #[error("the graph has {0} states, more than the u32 indices the search stores")]
    TooManyStates(usize),
    #[error("w1 must be a finite value >= 1, got {0}")]
    BadW1(f64),
    #[error("w2 must be a finite value >= 1, got {0}")]
    BadW2(f64),
}

const CLOSED_ANCHOR: u8 = 1;
const CLOSED_INADMISSIBLE: u8 = 2;
const NO_PARENT: u32 = u32::MAX;

/// An open-list entry; valid while `open_key[state, queue] == key`.
#[derive(Debug, Clone, Copy)]
struct Entry {
    key: f64,
    g: f64,
    state: u32,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    /// "Greater" means "popped first" by the max-heap: lower key, then larger g,
    /// then lower state index.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| self.g.total_cmp(&other.g))
            .then_with(|| other.state.cmp(&self.state))
    }
}

/// A reusable search workspace (one per thread).
#[derive(Debug, Default)]
pub struct MhaStar {
    generation: u32,
    stamp: Vec<u32>,
    g: Vec<f64>,
    parent: Vec<u32>,
    closed: Vec<u8>,
    /// `h[s * q + i]` for the `q = 1 + n` queues of the current search.
    h: Vec<f64>,
    /// Key of `s` in open list `i`, NaN when `s` is not in it.
    open_key: Vec<f64>,
    heaps: Vec<BinaryHeap<Entry>>,
    n_queues: usize,
    expansions: [u64; 2],
}

impl MhaStar {
    pub fn new() -> Self {
        Self::default()
    }

    /// Searches from `start` to `goal` with the anchor heuristic `h(0, s)`
    /// (consistent, for the bounds to hold) and `n_inadmissible` further
    /// heuristics `h(i, s)`, `i = 1..=n_inadmissible`. With `n_inadmissible = 0`
    /// this is weighted A*.
    pub fn search<G, H>(
        &mut self,
        graph: &G,
        start: usize,
        goal: usize,
        n_inadmissible: usize,
        h: H,
        p: &MhaParams,
    ) -> Result<SearchResult, SearchError>
    where
        G: Graph,
        H: Fn(usize, usize) -> f64,
    {
        let n_states = graph.n_states();
        if n_states >= u32::MAX as usize {
            return Err(SearchError::TooManyStates(n_states));
        }
        for state in [start, goal] {
            if state >= n_states {
                return Err(SearchError::StateOutOfRange { state, n_states });
            }
        }
        if !(1.0..f64::INFINITY).contains(&p.w1) {
            return Err(SearchError::BadW1(p.w1));
        }
        if !(1.0..f64::INFINITY).contains(&p.w2) {
            return Err(SearchError::BadW2(p.w2));
        }
        self.reset(n_states, 1 + n_inadmissible);
        self.touch(start, &h);
        self.g[start] = 0.0;
        for q in 0..self.n_queues {
            let key = p.w1 * self.h[start * self.n_queues + q];
            self.insert(q, start, key);
        }
        self.touch(goal, &h);

        let mut saturated = false;
        let found = 'outer: loop {
            if n_inadmissible == 0 {
                match self.step(graph, goal, 0, &h, p) {
                    Step::Continue => continue,
                    Step::Found => break 'outer true,
                    Step::Exhausted => break 'outer false,
                    Step::Saturated => {
                        saturated = true;
                        break 'outer false;
                    }
                }
            }
            for i in 1..=n_inadmissible {
                let Some(m0) = self.min_key(0) else {
                    break 'outer false;
                };
                let q = match self.min_key(i) {
                    Some(mi) if mi <= p.w2 * m0 => i,
                    _ => 0,
                };
                match self.step(graph, goal, q, &h, p) {
                    Step::Continue => {}
                    Step::Found => break 'outer true,
                    Step::Exhausted => break 'outer false,
                    Step::Saturated => {
                        saturated = true;
                        break 'outer false;
                    }
                }
            }
        };

        let mut path = Vec::new();
        if found {
            // g strictly decreases along back-pointers for positive edge
            // costs; the length cap only guards against zero-cost cycles.
            let mut s = goal as u32;
            while s != NO_PARENT && path.len() <= n_states {
                path.push(s as usize);
                s = self.parent[s as usize];
            }
            path.reverse();
        }
        Ok(SearchResult {
            found,
            saturated,
            expansions: self.expansions[0] + self.expansions[1],
            anchor_expansions: self.expansions[0],
            inadmissible_expansions: self.expansions[1],
            path,
            cost: if found { self.g[goal] } else { f64::INFINITY },
        })
    }

    /// One round of the main loop on queue `q` (whose eligibility the caller
    /// decided): the termination test, the expansion cap, then one expansion.
    fn step<G: Graph, H: Fn(usize, usize) -> f64>(
        &mut self,
        graph: &G,
        goal: usize,
        q: usize,
        h: &H,
        p: &MhaParams,
    ) -> Step {
        let Some(mq) = self.min_key(q) else {
            return Step::Exhausted;
        };
        if self.g[goal] <= mq {
            return Step::Found;
        }
        if self.expansions[0] + self.expansions[1] >= p.max_expansions {
            return Step::Saturated;
        }
        let top = self.heaps[q].pop().expect("min_key saw a valid top entry");
        self.expand(graph, top.state as usize, q, h, p);
        Step::Continue
    }

    fn reset(&mut self, n_states: usize, n_queues: usize) {
        if self.stamp.len() < n_states {
            self.stamp.resize(n_states, 0);
            self.g.resize(n_states, f64::INFINITY);
            self.parent.resize(n_states, NO_PARENT);
            self.closed.resize(n_states, 0);
        }
        if self.h.len() < n_states * n_queues {
            self.h.resize(n_states * n_queues, 0.0);
            self.open_key.resize(n_states * n_queues, f64::NAN);
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.generation = 1;
        }
        self.n_queues = n_queues;
        if self.heaps.len() < n_queues {
            self.heaps.resize_with(n_queues, BinaryHeap::new);
        }
        for heap in &mut self.heaps {
            heap.clear();
        }
        self.expansions = [0, 0];
    }

    /// Initialises `s` for this search on first contact.
    #[inline]
    fn touch<H: Fn(usize, usize) -> f64>(&mut self, s: usize, h: &H) {
        if self.stamp[s] != self.generation {
            self.stamp[s] = self.generation;
            self.g[s] = f64::INFINITY;
            self.parent[s] = NO_PARENT;
            self.closed[s] = 0;
            let base = s * self.n_queues;
            for q in 0..self.n_queues {
                self.h[base + q] = h(q, s);
                self.open_key[base + q] = f64::NAN;
            }
        }
    }

    #[inline]
    fn insert(&mut self, q: usize, s: usize, key: f64) {
        self.open_key[s * self.n_queues + q] = key;
        self.heaps[q].push(Entry {
            key,
            g: self.g[s],
            state: s as u32,
        });
    }

    /// The lowest valid key of queue `q`, discarding stale entries on top.
    fn min_key(&mut self, q: usize) -> Option<f64> {
        let n_queues = self.n_queues;
        let heap = &mut self.heaps[q];
        while let Some(top) = heap.peek() {
            // NaN (not open) never compares equal, so removed states are stale.
            if self.open_key[top.state as usize * n_queues + q] == top.key {
                return Some(top.key);
            }
            heap.pop();
        }
        None
    }

    fn expand<G: Graph, H: Fn(usize, usize) -> f64>(
        &mut self,
        graph: &G,
        s: usize,
        q: usize,
        h: &H,
        p: &MhaParams,
    ) {
        let kind = usize::from(q != 0);
        self.closed[s] |= if q == 0 {
            CLOSED_ANCHOR
        } else {
            CLOSED_INADMISSIBLE
        };
        self.expansions[kind] += 1;
        let n_queues = self.n_queues;
        for i in 0..n_queues {
            self.open_key[s * n_queues + i] = f64::NAN;
        }
        let gs = self.g[s];
        graph.for_each_successor(s, |t, cost| {
            self.touch(t, h);
            let new_g = gs + cost;
            if new_g < self.g[t] {
                self.g[t] = new_g;
                self.parent[t] = s as u32;
                if self.closed[t] & CLOSED_ANCHOR == 0 {
                    let base = t * n_queues;
                    let f0 = new_g + p.w1 * self.h[base];
                    self.insert(0, t, f0);
                    if self.closed[t] & CLOSED_INADMISSIBLE == 0 {
                        for i in 1..n_queues {
                            let fi = new_g + p.w1 * self.h[base + i];
                            if fi <= p.w2 * f0 {
                                self.insert(i, t, fi);
                            }
                        }
                    }
                }
            }
        });
    }
}

enum Step {
    Continue,
    Found,
    Exhausted,
    Saturated,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A random directed graph in adjacency-list form.
    struct ListGraph {
        adj: Vec<Vec<(usize, f64)>>,
    }

    impl Graph for ListGraph {
        fn n_states(&self) -> usize {
            self.adj.len()
        }
        fn for_each_successor<F: FnMut(usize, f64)>(&self, s: usize, mut f: F) {
            for &(t, c) in &self.adj[s] {
                f(t, c);
            }
        }
    }

    /// A 2-D grid with random walls; 8-connected moves of cost 1 (so the
    /// Chebyshev distance is a consistent heuristic).
    fn grid(seed: u64, w: usize, hgt: usize, wall: f64) -> (ListGraph, Vec<bool>) {
        let mut rng = Rng::derive(seed, "test-grid", &[]);
        let free: Vec<bool> = (0..w * hgt).map(|_| rng.uniform() >= wall).collect();
        let mut adj = vec![Vec::new(); w * hgt];
        for y in 0..hgt {
            for x in 0..w {
                let s = y * w + x;
                if !free[s] {
                    continue;
                }
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if (dx, dy) == (0, 0)
                            || nx < 0
                            || ny < 0
                            || nx >= w as i64
                            || ny >= hgt as i64
                        {
                            continue;
                        }
                        let t = ny as usize * w + nx as usize;
                        // Odd seeds: edge costs in [1, 3], so a search that counted
                        // edges instead of summing costs would fail the oracle; the
                        // Chebyshev heuristic stays consistent (every edge costs >= 1).
                        let cost = if seed % 2 == 1 {
                            1.0 + 2.0 * rng.uniform()
                        } else {
                            1.0
                        };
                        if free[t] {
                            adj[s].push((t, cost));
                        }
                    }
                }
            }
        }
        (ListGraph { adj }, free)
    }

    /// Independent oracle: textbook Dijkstra with a sorted vector as the queue.
    fn dijkstra(g: &ListGraph, start: usize) -> Vec<f64> {
        let n = g.adj.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[start] = 0.0;
        loop {
            let mut best = None;
            for s in 0..n {
                if !done[s] && dist[s].is_finite() && best.is_none_or(|b: usize| dist[s] < dist[b])
                {
                    best = Some(s);
                }
            }
            let Some(s) = best else { break };
            done[s] = true;
            for &(t, c) in &g.adj[s] {
                if dist[s] + c < dist[t] {
                    dist[t] = dist[s] + c;
                }
            }
        }
        dist
    }

    fn path_cost(g: &ListGraph, path: &[usize]) -> f64 {
        path.windows(2)
            .map(|w| {
                g.adj[w[0]]
                    .iter()
                    .find(|(t, _)| *t == w[1])
                    .map(|(_, c)| *c)
                    .expect("path uses an edge of the graph")
            })
            .sum()
    }

    #[test]
    fn weighted_a_star_and_mha_respect_their_bounds_against_dijkstra() {
        let (w, hgt) = (24, 18);
        let mut found_some = 0;
        let mut unreachable_some = 0;
        let mut suboptimal_some = 0;
        for seed in 0..40 {
            let (g, free) = grid(seed, w, hgt, 0.3);
            let start = (0..w * hgt).find(|&s| free[s]).unwrap();
            let goal = (0..w * hgt).rev().find(|&s| free[s]).unwrap();
            let dist = dijkstra(&g, start);
            let (gx, gy) = ((goal % w) as f64, (goal / w) as f64);
            let cheb = move |s: usize| {
                let (x, y) = ((s % w) as f64, (s / w) as f64);
                (x - gx).abs().max((y - gy).abs())
            };
            // An inadmissible, misleading heuristic: pulls towards the top-right corner.
            let lure = move |s: usize| {
                let (x, y) = ((s % w) as f64, (s / w) as f64);
                0.5 * (0.3 * ((x - (w as f64 - 1.0)).powi(2) + y * y)).exp()
            };
            let mut ws = MhaStar::new();
            for (w1, w2) in [(1.0, 1.0), (2.0, 1.0), (3.0, 2.0), (1.5, 4.0)] {
                let p = MhaParams {
                    w1,
                    w2,
                    max_expansions: u64::MAX,
                };
                let wa = ws.search(&g, start, goal, 0, |_, s| cheb(s), &p).unwrap();
                let mha = ws
                    .search(
                        &g,
                        start,
                        goal,
                        2,
                        |q, s| match q {
                            0 => cheb(s),
                            1 => lure(s),
                            _ => 2.0 * cheb(s),
                        },
                        &p,
                    )
                    .unwrap();
                let opt = dist[goal];
                assert_eq!(wa.found, opt.is_finite(), "seed {seed}");
                assert_eq!(mha.found, opt.is_finite(), "seed {seed}");
                if opt.is_finite() {
                    found_some += 1;
                    for (r, bound) in [(&wa, w1), (&mha, w1 * w2)] {
                        assert_eq!(r.path[0], start);
                        assert_eq!(*r.path.last().unwrap(), goal);
                        let c = path_cost(&g, &r.path);
                        assert!(c <= r.cost + 1e-12, "path {c} vs g(goal) {}", r.cost);
                        assert!(c >= opt - 1e-12);
                        assert!(
                            r.cost <= bound * opt + 1e-9,
                            "seed {seed}: {} > {bound} * {opt}",
                            r.cost
                        );
                        if c > opt {
                            suboptimal_some += 1;
                        }
                    }
                    if w1 == 1.0 {
                        assert_eq!(wa.cost, opt, "A* (w1 = 1) is optimal");
                    }
                } else {
                    unreachable_some += 1;
                    assert!(wa.path.is_empty() && wa.cost.is_infinite());
                }
                // Expansion bookkeeping: WA* expands a state at most once,
                // SMHA* at most twice.
                let reachable = dist.iter().filter(|d| d.is_finite()).count() as u64;
                assert!(wa.expansions <= reachable);
                assert_eq!(wa.inadmissible_expansions, 0);
                assert!(mha.expansions <= 2 * reachable);
                assert_eq!(
                    mha.expansions,
                    mha.anchor_expansions + mha.inadmissible_expansions
                );
            }
        }
        // The random cases cover both outcomes and non-trivial suboptimality.
        assert!(found_some > 20 && unreachable_some > 0 && suboptimal_some > 0);
    }

    #[test]
    fn saturates_at_max_expansions_and_is_deterministic() {
        let (g, free) = grid(3, 30, 30, 0.2);
        let start = (0..900).find(|&s| free[s]).unwrap();
        let goal = (0..900).rev().find(|&s| free[s]).unwrap();
        let p = MhaParams {
            w1: 1.0,
            w2: 1.0,
            max_expansions: 7,
        };
        let mut ws = MhaStar::new();
        let r = ws.search(&g, start, goal, 1, |_, _| 0.0, &p).unwrap();
        assert!(!r.found && r.saturated);
        assert_eq!(r.expansions, 7);
        // A reused workspace gives the same answer as a fresh one.
        let p = MhaParams {
            max_expansions: u64::MAX,
            ..p
        };
        let a = ws
            .search(&g, start, goal, 1, |q, s| (q * s) as f64 * 0.01, &p)
            .unwrap();
        let b = MhaStar::new()
            .search(&g, start, goal, 1, |q, s| (q * s) as f64 * 0.01, &p)
            .unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn a_good_inadmissible_heuristic_saves_expansions() {
        // A corridor graph where the anchor heuristic is uninformative (zero)
        // and the inadmissible one is the exact distance to the goal.
        let n = 200;
        let mut adj = vec![Vec::new(); n];
        for s in 0..n - 1 {
            adj[s].push((s + 1, 1.0));
            adj[s + 1].push((s, 1.0));
            // Dead-end side branches that Dijkstra explores.
            if s + 50 < n {
                adj[s].push(((s * 7 + 13) % n, 5.0));
            }
        }
        let g = ListGraph { adj };
        let p = MhaParams {
            w1: 1.0,
            w2: 100.0,
            max_expansions: u64::MAX,
        };
        let mut ws = MhaStar::new();
        let wa = ws.search(&g, 0, n - 1, 0, |_, _| 0.0, &p).unwrap();
        let mha = ws
            .search(
                &g,
                0,
                n - 1,
                1,
                |q, s| if q == 0 { 0.0 } else { (n - 1 - s) as f64 },
                &p,
            )
            .unwrap();
        assert!(wa.found && mha.found);
        assert!(
            mha.expansions < wa.expansions / 2,
            "{} vs {}",
            mha.expansions,
            wa.expansions
        );
        assert!(mha.inadmissible_expansions > 0);
    }

    #[test]
    fn bad_input_is_an_error() {
        let g = ListGraph {
            adj: vec![Vec::new(); 3],
        };
        let p = MhaParams {
            w1: 1.0,
            w2: 1.0,
            max_expansions: 10,
        };
        let mut ws = MhaStar::new();
        assert!(matches!(
            ws.search(&g, 0, 3, 0, |_, _| 0.0, &p),
            Err(SearchError::StateOutOfRange { state: 3, .. })
        ));
        let bad = MhaParams { w1: 0.5, ..p };
        assert!(matches!(
            ws.search(&g, 0, 1, 0, |_, _| 0.0, &bad),
            Err(SearchError::BadW1(_))
        ));
        let bad = MhaParams { w2: f64::NAN, ..p };
        assert!(matches!(
            ws.search(&g, 0, 1, 0, |_, _| 0.0, &bad),
            Err(SearchError::BadW2(_))
        ));
        // start == goal: found at once, no expansion.
        let r = ws.search(&g, 1, 1, 0, |_, _| 0.0, &p).unwrap();
        assert!(r.found && r.expansions == 0 && r.path == vec![1] && r.cost == 0.0);
    }
}
