//! The 2D disc world of case study D: a box, discs `(x, y, r)`, a start and a goal; fast
//! validity checks for the planners, and the exact shortest path as their oracle.
//!
//! - **Validity**: a state is valid when it lies in the closed box and strictly outside every
//!   disc (`|p - c| > r`). Checks are the planners' hot path (about 10^5 per plan), so they go
//!   through a uniform grid of about 128 x 128 cells over the box: each cell is *free* (no disc
//!   reaches it), *full* (inside one disc entirely) or holds the short list of discs that
//!   reach it. A check is a cell lookup and, on a disc boundary, a few squared distances; it
//!   answers exactly what the brute-force test over all discs answers ([`DiscWorld::is_valid`]
//!   against [`DiscWorld::is_valid_brute`] in the tests).
//! - **Clearance**: the signed distance to the nearest disc boundary, `min_k |p - c_k| - r_k`
//!   (negative inside a disc, infinite without discs). The box is not an obstacle for
//!   clearance: RRT* Obstacle biases samples towards the discs, not the walls.
//! - **The exact shortest path** ([`DiscWorld::shortest_path`]) among the discs inside the box
//!   is found on the tangent visibility graph: its nodes are the start, the goal and the
//!   tangent points of every common tangent of two discs and every tangent from the start or
//!   goal to a disc; its edges are those tangent segments that stay clear of every other disc
//!   and inside the box, and the arcs of each circle between consecutive tangent points that
//!   no other disc covers and that stay inside the box. A shortest path among convex obstacles
//!   is a sequence of such segments and arcs (it bends only around obstacles, and the box is
//!   convex, so it never bends at a wall or at a point where discs overlap), so Dijkstra on
//!   this graph is exact up to floating point. Tangency is allowed (a path may touch a disc),
//!   so the length is the infimum over valid paths; any valid path is at least as long.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::{PI, TAU};

use crate::planning::sbp::space::{Problem, RealVectorSpace, StateValidityChecker};

/// Why a disc world cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscsError {
    #[error("the box [{x0}, {x1}] x [{y0}, {y1}] must be finite with x0 < x1 and y0 < y1")]
    Bounds { x0: f64, x1: f64, y0: f64, y1: f64 },
    #[error("disc {index} must have a finite centre and a finite radius > 0, got {disc:?}")]
    Disc { index: usize, disc: [f64; 3] },
    #[error("the {which} state must be finite, got {state:?}")]
    State {
        which: &'static str,
        state: [f64; 2],
    },
}

/// Case study D's box side.
pub const CASE_D_SIDE: f64 = 2000.0;
/// Case study D's start.
pub const CASE_D_START: [f64; 2] = [0.0, 1000.0];
/// Case study D's goal.
pub const CASE_D_GOAL: [f64; 2] = [2000.0, 1000.0];

/// Target number of grid cells along the longer side of the box.
const GRID_CELLS: f64 = 128.0;
/// Marks a cell inside one disc entirely.
const FULL: u32 = u32::MAX;

/// A box with disc obstacles, a start and a goal.
#[derive(Debug, Clone)]
pub struct DiscWorld {
    bounds: [f64; 4],
    space: RealVectorSpace<2>,
    start: [f64; 2],
    goal: [f64; 2],
    discs: Vec<[f64; 3]>,
    // The grid: cell (ix, iy) is `cells[iy * nx + ix]` = [start, end) into `cell_discs`
    // (`[FULL, 0]` for a cell inside a disc), discs stored as [x, y, r^2].
    nx: usize,
    ny: usize,
    inv_cell: f64,
    cells: Vec<[u32; 2]>,
    cell_discs: Vec<[f64; 3]>,
    /// The discs grown by the fast path's safety margin: `[x, y, r', r'^2]`.
    margin_discs: Vec<[f64; 4]>,
}

impl DiscWorld {
    /// `bounds = [x0, x1, y0, y1]`; discs as `[x, y, r]`.
    pub fn new(
        bounds: [f64; 4],
        start: [f64; 2],
        goal: [f64; 2],
        discs: Vec<[f64; 3]>,
    ) -> Result<DiscWorld, DiscsError> {
        let [x0, x1, y0, y1] = bounds;
        if !(bounds.iter().all(|v| v.is_finite()) && x0 < x1 && y0 < y1) {
            return Err(DiscsError::Bounds { x0, x1, y0, y1 });
        }
        let space = RealVectorSpace::new([x0, y0], [x1, y1]).map_err(|_| DiscsError::Bounds {
            x0,
            x1,
            y0,
            y1,
        })?;
        for (which, s) in [("start", start), ("goal", goal)] {
            if !(s[0].is_finite() && s[1].is_finite()) {
                return Err(DiscsError::State { which, state: s });
            }
        }
        for (index, d) in discs.iter().enumerate() {
            if !(d.iter().all(|v| v.is_finite()) && d[2] > 0.0) {
                return Err(DiscsError::Disc { index, disc: *d });
            }
        }
        let mut w = DiscWorld {
            bounds,
            space,
            start,
            goal,
            discs,
            nx: 1,
            ny: 1,
            inv_cell: 1.0,
            cells: Vec::new(),
            cell_discs: Vec::new(),
            margin_discs: Vec::new(),
        };
        w.margin_discs = w
            .discs
            .iter()
            .map(|d| {
                let r = d[2] * (1.0 + 1e-9) + 1e-9;
                [d[0], d[1], r, r * r]
            })
            .collect();
        w.build_grid();
        Ok(w)
    }

    /// Case study D's box `[0, 2000]^2`, start `(0, 1000)` and goal `(2000, 1000)`.
    pub fn case_d(discs: Vec<[f64; 3]>) -> Result<DiscWorld, DiscsError> {
        DiscWorld::new(
            [0.0, CASE_D_SIDE, 0.0, CASE_D_SIDE],
            CASE_D_START,
            CASE_D_GOAL,
            discs,
        )
    }

    pub fn bounds(&self) -> [f64; 4] {
        self.bounds
    }

    pub fn discs(&self) -> &[[f64; 3]] {
        &self.discs
    }

    pub fn start(&self) -> [f64; 2] {
        self.start
    }

    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// The planning space: the box.
    pub fn space(&self) -> RealVectorSpace<2> {
        self.space
    }

    /// The planning problem: start and goal.
    pub fn problem(&self) -> Problem<2> {
        Problem {
            start: self.start,
            goal: self.goal,
        }
    }

    fn build_grid(&mut self) {
        let [x0, x1, y0, y1] = self.bounds;
        let cell = (x1 - x0).max(y1 - y0) / GRID_CELLS;
        let nx = (((x1 - x0) / cell).ceil() as usize).clamp(1, 4096);
        let ny = (((y1 - y0) / cell).ceil() as usize).clamp(1, 4096);
        self.nx = nx;
        self.ny = ny;
        self.inv_cell = 1.0 / cell;
        let n = nx * ny;
        let mut full = vec![false; n];
        let mut lists: Vec<(u32, u32)> = Vec::new(); // (cell, disc)
        for (k, d) in self.discs.iter().enumerate() {
            let [cx, cy, r] = *d;
            let r2 = r * r;
            let ix0 = (((cx - r - x0) * self.inv_cell).floor().max(0.0) as usize).min(nx - 1);
            let ix1 = (((cx + r - x0) * self.inv_cell).floor().max(0.0) as usize).min(nx - 1);
            let iy0 = (((cy - r - y0) * self.inv_cell).floor().max(0.0) as usize).min(ny - 1);
            let iy1 = (((cy + r - y0) * self.inv_cell).floor().max(0.0) as usize).min(ny - 1);
            for iy in iy0..=iy1 {
                let (ylo, yhi) = (y0 + iy as f64 * cell, y0 + (iy + 1) as f64 * cell);
                for ix in ix0..=ix1 {
                    let (xlo, xhi) = (x0 + ix as f64 * cell, x0 + (ix + 1) as f64 * cell);
                    let dx = (xlo - cx).max(0.0).max(cx - xhi);
                    let dy = (ylo - cy).max(0.0).max(cy - yhi);
                    if dx * dx + dy * dy > r2 {
                        continue; // the disc does not reach the cell
                    }
                    let fx = (cx - xlo).abs().max((xhi - cx).abs());
                    let fy = (cy - ylo).abs().max((yhi - cy).abs());
                    let c = iy * nx + ix;
                    // A small margin keeps rounding at the cell's far corner on the safe side.
                    if fx * fx + fy * fy < r2 * (1.0 - 1e-9) {
                        full[c] = true;
                    } else {
                        lists.push((c as u32, k as u32));
                    }
                }
            }
        }
        lists.sort_unstable();
        let mut cells = vec![[0u32; 2]; n];
        let mut cell_discs = Vec::with_capacity(lists.len());
        let mut i = 0;
        for (c, cellv) in cells.iter_mut().enumerate() {
            let start = cell_discs.len() as u32;
            while i < lists.len() && lists[i].0 as usize == c {
                if !full[c] {
                    let [x, y, r] = self.discs[lists[i].1 as usize];
                    cell_discs.push([x, y, r * r]);
                }
                i += 1;
            }
            *cellv = if full[c] {
                [FULL, 0]
            } else {
                [start, cell_discs.len() as u32]
            };
        }
        self.cells = cells;
        self.cell_discs = cell_discs;
    }

    /// Inside the closed box and strictly outside every disc (through the grid).
    #[inline]
    pub fn is_valid(&self, p: &[f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.bounds;
        let (x, y) = (p[0], p[1]);
        if !(x >= x0 && x <= x1 && y >= y0 && y <= y1) {
            return false;
        }
        let ix = (((x - x0) * self.inv_cell) as usize).min(self.nx - 1);
        let iy = (((y - y0) * self.inv_cell) as usize).min(self.ny - 1);
        let [s, e] = self.cells[iy * self.nx + ix];
        if s == FULL {
            return false;
        }
        for d in &self.cell_discs[s as usize..e as usize] {
            let dx = x - d[0];
            let dy = y - d[1];
            if dx * dx + dy * dy <= d[2] {
                return false;
            }
        }
        true
    }

    /// The same test over every disc (the grid's oracle).
    pub fn is_valid_brute(&self, p: &[f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.bounds;
        if !(p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1) {
            return false;
        }
        self.discs.iter().all(|d| {
            let dx = p[0] - d[0];
            let dy = p[1] - d[1];
            dx * dx + dy * dy > d[2] * d[2]
        })
    }

    /// Whether every point of the closed segment `[a, b]` is surely valid: both ends in the box
    /// (which is convex) and the segment farther than `r (1 + 1e-9) + 1e-9` from every disc
    /// centre. The margin keeps the answer conservative under rounding, so every state a motion
    /// validator would interpolate on the segment passes [`DiscWorld::is_valid`]; within the
    /// margin the answer is `false` and the validator tests states one by one. This is the
    /// motion validator's fast path: one pass over the discs (a bounding-box test each, the
    /// exact distance for the few that pass) instead of one grid lookup per state.
    pub fn segment_surely_valid(&self, a: &[f64; 2], b: &[f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.bounds;
        let inside = |p: &[f64; 2]| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1;
        if !(inside(a) && inside(b)) {
            return false;
        }
        let (lx, hx) = (a[0].min(b[0]), a[0].max(b[0]));
        let (ly, hy) = (a[1].min(b[1]), a[1].max(b[1]));
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let inv = if l2 > 0.0 { 1.0 / l2 } else { 0.0 };
        for d in &self.margin_discs {
            // d = [x, y, r + margin, (r + margin)^2]
            if d[0] + d[2] < lx || d[0] - d[2] > hx || d[1] + d[2] < ly || d[1] - d[2] > hy {
                continue;
            }
            let t = (((d[0] - a[0]) * dx + (d[1] - a[1]) * dy) * inv).clamp(0.0, 1.0);
            let (qx, qy) = (a[0] + t * dx - d[0], a[1] + t * dy - d[1]);
            if qx * qx + qy * qy <= d[3] {
                return false;
            }
        }
        true
    }

    /// Signed distance to the nearest disc boundary (negative inside a disc).
    pub fn clearance(&self, p: &[f64; 2]) -> f64 {
        let mut best = f64::INFINITY;
        for d in &self.discs {
            let dx = p[0] - d[0];
            let dy = p[1] - d[1];
            let c = (dx * dx + dy * dy).sqrt() - d[2];
            if c < best {
                best = c;
            }
        }
        best
    }

    /// Whether the closed segment `[a, b]` stays inside the box and clear of every disc
    /// (touching allowed), exactly.
    pub fn segment_is_free(&self, a: &[f64; 2], b: &[f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.bounds;
        let inside = |p: &[f64; 2]| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1;
        inside(a) && inside(b) && (0..self.discs.len()).all(|k| self.segment_clear_of(a, b, k))
    }

    fn segment_clear_of(&self, a: &[f64; 2], b: &[f64; 2], k: usize) -> bool {
        let [cx, cy, r] = self.discs[k];
        let d = segment_point_distance(a, b, &[cx, cy]);
        d >= r * (1.0 - 1e-12) - 1e-9
    }

    /// The exact shortest path from the start to the goal (`None` when there is none).
    pub fn shortest_path(&self) -> Option<ShortestPath> {
        ShortestPathSolver::new(self).solve()
    }
}

impl StateValidityChecker<2> for DiscWorld {
    #[inline]
    fn is_valid(&self, s: &[f64; 2]) -> bool {
        DiscWorld::is_valid(self, s)
    }

    fn clearance(&self, s: &[f64; 2]) -> f64 {
        DiscWorld::clearance(self, s)
    }

    #[inline]
    fn segment_is_valid(&self, a: &[f64; 2], b: &[f64; 2]) -> bool {
        self.segment_surely_valid(a, b)
    }
}

/// Distance from `p` to the closed segment `[a, b]`.
pub fn segment_point_distance(a: &[f64; 2], b: &[f64; 2], p: &[f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    (qx * qx + qy * qy).sqrt()
}

/// One piece of the exact shortest path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathPiece {
    Segment {
        from: [f64; 2],
        to: [f64; 2],
    },
    /// Along disc `disc` from angle `from` by `sweep` radians (positive: counter-clockwise).
    Arc {
        disc: usize,
        from: f64,
        sweep: f64,
    },
}

/// The exact shortest path: its length and its pieces, start to goal.
#[derive(Debug, Clone, PartialEq)]
pub struct ShortestPath {
    pub length: f64,
    pub pieces: Vec<PathPiece>,
}

impl ShortestPath {
    /// The path as a polyline, arcs subdivided into chords of at most `max_angle` radians
    /// (for figures; chords cut slightly into the discs they follow).
    pub fn polyline(&self, world: &DiscWorld, max_angle: f64) -> Vec<[f64; 2]> {
        let mut out: Vec<[f64; 2]> = vec![world.start];
        let step = if max_angle > 1e-6 { max_angle } else { 1e-6 };
        for piece in &self.pieces {
            match *piece {
                PathPiece::Segment { to, .. } => out.push(to),
                PathPiece::Arc { disc, from, sweep } => {
                    let [cx, cy, r] = world.discs[disc];
                    let n = ((sweep.abs() / step).ceil() as usize).clamp(1, 100_000);
                    for k in 1..=n {
                        let a = from + sweep * k as f64 / n as f64;
                        out.push([cx + r * a.cos(), cy + r * a.sin()]);
                    }
                }
            }
        }
        out
    }
}

/// A node of the tangent visibility graph: a point, on disc `disc` at `angle` (or the start or
/// goal, `disc = usize::MAX`).
#[derive(Debug, Clone, Copy)]
struct Node {
    p: [f64; 2],
    disc: usize,
    angle: f64,
}

#[derive(Debug, Clone, Copy)]
enum EdgeKind {
    Segment,
    Arc { disc: usize, from: f64, sweep: f64 },
}

struct ShortestPathSolver<'w> {
    w: &'w DiscWorld,
    nodes: Vec<Node>,
    adj: Vec<Vec<(u32, f64, EdgeKind)>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct HeapItem(f64, u32);
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

fn norm_angle(a: f64) -> f64 {
    let x = a.rem_euclid(TAU);
    if x >= TAU {
        0.0
    } else {
        x
    }
}

impl<'w> ShortestPathSolver<'w> {
    fn new(w: &'w DiscWorld) -> Self {
        ShortestPathSolver {
            w,
            nodes: Vec::new(),
            adj: Vec::new(),
        }
    }

    fn add_node(&mut self, p: [f64; 2], disc: usize, angle: f64) -> u32 {
        self.nodes.push(Node { p, disc, angle });
        self.adj.push(Vec::new());
        (self.nodes.len() - 1) as u32
    }

    fn add_edge(&mut self, a: u32, b: u32, cost: f64, kind: EdgeKind) {
        self.adj[a as usize].push((b, cost, kind));
        let back = match kind {
            EdgeKind::Segment => EdgeKind::Segment,
            EdgeKind::Arc { disc, from, sweep } => EdgeKind::Arc {
                disc,
                from: from + sweep,
                sweep: -sweep,
            },
        };
        self.adj[b as usize].push((a, cost, back));
    }

    fn inside_box(&self, p: &[f64; 2]) -> bool {
        let [x0, x1, y0, y1] = self.w.bounds;
        let e = 1e-9 * (x1 - x0).abs().max(y1 - y0).max(1.0);
        p[0] >= x0 - e && p[0] <= x1 + e && p[1] >= y0 - e && p[1] <= y1 + e
    }

    /// A tangent segment between `a` (on disc `da`, or a free point) and `b` (on `db`).
    fn segment_ok(&self, a: &[f64; 2], b: &[f64; 2], da: usize, db: usize) -> bool {
        if !(self.inside_box(a) && self.inside_box(b)) {
            return false;
        }
        (0..self.w.discs.len())
            .filter(|&k| k != da && k != db)
            .all(|k| self.w.segment_clear_of(a, b, k))
    }

    fn point_on(&self, k: usize, angle: f64) -> [f64; 2] {
        let [cx, cy, r] = self.w.discs[k];
        [cx + r * angle.cos(), cy + r * angle.sin()]
    }

    /// Blocked angular intervals `(centre, half_width)` of circle `k`: covered by another disc
    /// or outside the box. `None` when the whole circle is blocked.
    fn blocked(&self, k: usize) -> Option<Vec<(f64, f64)>> {
        let [cx, cy, r] = self.w.discs[k];
        let mut out = Vec::new();
        for (j, d) in self.w.discs.iter().enumerate() {
            if j == k {
                continue;
            }
            let dist = ((d[0] - cx).powi(2) + (d[1] - cy).powi(2)).sqrt();
            if dist >= r + d[2] {
                continue;
            }
            if dist + r <= d[2] {
                return None; // circle k inside disc j
            }
            if dist + d[2] <= r {
                continue; // disc j inside disc k: it does not reach the circle
            }
            let cosg = ((r * r + dist * dist - d[2] * d[2]) / (2.0 * r * dist)).clamp(-1.0, 1.0);
            out.push(((d[1] - cy).atan2(d[0] - cx), cosg.acos()));
        }
        let [x0, x1, y0, y1] = self.w.bounds;
        // (signed distance from the centre to the wall inwards, direction of the outside)
        for (inward, dir) in [
            (cx - x0, PI),
            (x1 - cx, 0.0),
            (cy - y0, -PI / 2.0),
            (y1 - cy, PI / 2.0),
        ] {
            if inward >= r {
                continue;
            }
            if inward <= -r {
                return None;
            }
            out.push((dir, (inward / r).clamp(-1.0, 1.0).acos()));
        }
        Some(out)
    }

    fn solve(mut self) -> Option<ShortestPath> {
        let w = self.w;
        let (s, g) = (w.start, w.goal);
        if !(w.is_valid_brute(&s) && w.is_valid_brute(&g)) {
            return None;
        }
        let si = self.add_node(s, usize::MAX, 0.0);
        let gi = self.add_node(g, usize::MAX, 0.0);
        if self.segment_ok(&s, &g, usize::MAX, usize::MAX) {
            let d = ((g[0] - s[0]).powi(2) + (g[1] - s[1]).powi(2)).sqrt();
            self.add_edge(si, gi, d, EdgeKind::Segment);
        }
        let n = w.discs.len();
        // Tangents from the start and the goal.
        for (pi, p) in [(si, s), (gi, g)] {
            for k in 0..n {
                let [cx, cy, r] = w.discs[k];
                let d = ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt();
                if d <= r {
                    continue;
                }
                let phi = (p[1] - cy).atan2(p[0] - cx);
                let alpha = (r / d).clamp(-1.0, 1.0).acos();
                for a in [phi + alpha, phi - alpha] {
                    let t = self.point_on(k, a);
                    if self.segment_ok(&p, &t, usize::MAX, k) {
                        let ti = self.add_node(t, k, norm_angle(a));
                        let len = ((t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2)).sqrt();
                        self.add_edge(pi, ti, len, EdgeKind::Segment);
                    }
                }
            }
        }
        // Common tangents of every pair of discs.
        for i in 0..n {
            for j in i + 1..n {
                let [xi, yi, ri] = w.discs[i];
                let [xj, yj, rj] = w.discs[j];
                let d = ((xj - xi).powi(2) + (yj - yi).powi(2)).sqrt();
                if d < 1e-12 {
                    continue;
                }
                let phi = (yj - yi).atan2(xj - xi);
                let mut pairs: Vec<(f64, f64)> = Vec::with_capacity(4);
                if d > (ri - rj).abs() {
                    let beta = ((ri - rj) / d).clamp(-1.0, 1.0).acos();
                    pairs.push((phi + beta, phi + beta));
                    pairs.push((phi - beta, phi - beta));
                }
                if d > ri + rj {
                    let beta = ((ri + rj) / d).clamp(-1.0, 1.0).acos();
                    pairs.push((phi + beta, phi + beta + PI));
                    pairs.push((phi - beta, phi - beta + PI));
                }
                for (ai, aj) in pairs {
                    let (ti, tj) = (self.point_on(i, ai), self.point_on(j, aj));
                    if self.segment_ok(&ti, &tj, i, j) {
                        let a = self.add_node(ti, i, norm_angle(ai));
                        let b = self.add_node(tj, j, norm_angle(aj));
                        let len = ((tj[0] - ti[0]).powi(2) + (tj[1] - ti[1]).powi(2)).sqrt();
                        self.add_edge(a, b, len, EdgeKind::Segment);
                    }
                }
            }
        }
        // Arcs between consecutive tangent points on each circle.
        let mut on_circle: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (idx, node) in self.nodes.iter().enumerate() {
            if node.disc != usize::MAX {
                on_circle[node.disc].push(idx as u32);
            }
        }
        for (k, list) in on_circle.iter_mut().enumerate() {
            if list.len() < 2 {
                continue;
            }
            let Some(blocked) = self.blocked(k) else {
                continue;
            };
            list.sort_by(|&a, &b| {
                self.nodes[a as usize]
                    .angle
                    .total_cmp(&self.nodes[b as usize].angle)
            });
            let r = w.discs[k][2];
            let m = list.len();
            for idx in 0..m {
                let (a, b) = (list[idx], list[(idx + 1) % m]);
                let (ta, tb) = (self.nodes[a as usize].angle, self.nodes[b as usize].angle);
                let sweep = if idx + 1 == m { tb + TAU - ta } else { tb - ta };
                let free = blocked.iter().all(|&(c, hw)| {
                    if hw >= PI {
                        return false;
                    }
                    // The blocked interval in coordinates where the arc is [0, sweep].
                    let lo = norm_angle(c - hw - ta);
                    let eps = 1e-12;
                    !(lo < sweep - eps || lo + 2.0 * hw > TAU + eps)
                });
                if free {
                    self.add_edge(
                        a,
                        b,
                        r * sweep,
                        EdgeKind::Arc {
                            disc: k,
                            from: ta,
                            sweep,
                        },
                    );
                }
            }
        }
        // Dijkstra.
        let nn = self.nodes.len();
        let mut dist = vec![f64::INFINITY; nn];
        let mut prev: Vec<Option<(u32, EdgeKind)>> = vec![None; nn];
        let mut heap = BinaryHeap::new();
        dist[si as usize] = 0.0;
        heap.push(HeapItem(0.0, si));
        while let Some(HeapItem(d, u)) = heap.pop() {
            if d > dist[u as usize] {
                continue;
            }
            if u == gi {
                break;
            }
            for &(v, c, kind) in &self.adj[u as usize] {
                let nd = d + c;
                if nd < dist[v as usize] {
                    dist[v as usize] = nd;
                    prev[v as usize] = Some((u, kind));
                    heap.push(HeapItem(nd, v));
                }
            }
        }
        if !dist[gi as usize].is_finite() {
            return None;
        }
        let mut pieces = Vec::new();
        let mut at = gi;
        while let Some((u, kind)) = prev[at as usize] {
            pieces.push(match kind {
                EdgeKind::Segment => PathPiece::Segment {
                    from: self.nodes[u as usize].p,
                    to: self.nodes[at as usize].p,
                },
                EdgeKind::Arc { disc, from, sweep } => PathPiece::Arc { disc, from, sweep },
            });
            at = u;
            if pieces.len() > nn {
                return None;
            }
        }
        pieces.reverse();
        Some(ShortestPath {
            length: dist[gi as usize],
            pieces,
        })
    }
}

#[cfg(test)]
mod tests;
