//! A planar 4-link arm on a joint lattice: forward kinematics, link-versus-
//! rectangle collision, and the per-environment lattice graph of case study C.
//!
//! Why it is shaped this way: every environment is searched once per heuristic
//! (100 times), so its valid states and edges are computed once, up front, into
//! flat arrays ([`LatticeGraph`]: one flag per state, a 16-bit edge mask per
//! state) and the search does no geometry at all. The precompute is cheap
//! because the pose of link `j` depends only on joints `0..=j`: link clearance
//! is decided once per joint prefix (12 + 144 + 1728 + 20736 prefixes), a
//! link's sweep along an edge once per (prefix, steps of joints `0..=j`), a
//! link that an edge leaves in place not at all, and an undirected edge once for
//! both of its directions. The moves are those of a [`Connectivity`]: every
//! joint one step at once (16 moves; only the start's parity class is
//! connected, so edges are computed for that class alone and states outside it
//! keep an empty mask), or one joint one step (8 moves; every state connected).
//!
//! Conventions: the base is at the origin, link length [`LINK_LENGTH`]; theta_0
//! is the absolute angle of link 0 and theta_j (j >= 1) the angle of link j
//! relative to link j-1, so link j points along `phi_j = theta_0 + ... + theta_j`.
//! Obstacles and bounds are closed axis-aligned rectangles; touching an
//! obstacle is a collision, touching the bounds is allowed (to within
//! [`BOUNDS_TOL`]).
//!
//! Continuous edge check (conservative advancement). An edge interpolates the
//! joint angles linearly, `theta(s) = theta_a + s * delta`, `s in [0, 1]`, so
//! link i turns at the rate `D_i = delta_0 + ... + delta_i` and a point of link j
//! moves, per unit of s, at most
//!     `V_j = L * sum_{i <= j} |D_i|`
//! (differentiate `p = sum_{k < j} L u(phi_k) + t L u(phi_j)`, `u(phi) =
//! (cos phi, sin phi)`, `t in [0, 1]`; with the lattice's steps of 2 pi / 12
//! that is at most 0.039 for link 0 and 0.393 for link 3 when every joint
//! moves, 0.157 for link 3 when one does). The bound holds for any `delta`, so
//! the check is the same for every connectivity. If the link's
//! Euclidean clearance to every obstacle (and to the bounds, when they can
//! bind: never in the paper's box, whose half-height equals the arm's reach)
//! at `s` is `d`,
//! it cannot touch one before `s + d / V_j`; stepping `s` by `d / V_j`
//! therefore certifies the whole sweep collision-free when it reaches 1, and
//! the sweep is rejected when the clearance drops below [`SWEEP_EPS`] (1e-9
//! units). The interpolation resolution is thus adaptive and exact up to that
//! margin: an accepted edge provably never touches a block, and a rejected one
//! collides or comes within 1e-9 units of a block (a fixed resolution could
//! not promise the first). Obstacles out of reach for the whole sweep (farther
//! than `V_j` at s = 0) are dropped after the first step, and a sweep not
//! certified by its first step gets one exact intersection test at its
//! midpoint, which rejects most colliding sweeps without the advancement
//! crawling up to the contact.

use std::f64::consts::PI;

/// Number of joints (and links) of the arm.
pub const N_JOINTS: usize = 4;
/// Length of every link.
pub const LINK_LENGTH: f64 = 0.075;
/// The arm's reach: `N_JOINTS * LINK_LENGTH`.
pub const REACH: f64 = N_JOINTS as f64 * LINK_LENGTH;
/// How far a joint may lie outside the bounds (round-off in a pose that
/// exactly touches them, such as the arm straight up in a box of half-height 0.3).
pub const BOUNDS_TOL: f64 = 1e-9;
/// Sweeps that come closer than this to an obstacle are rejected.
pub const SWEEP_EPS: f64 = 1e-9;
/// Fractions of a sweep tested exactly when its first step does not certify it.
const COARSE_SAMPLES: [f64; 1] = [0.5];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    #[error("lattice resolution must be an even number in 4..=32, got {0}")]
    Resolution(usize),
    #[error("rectangle is empty or not finite: {0:?}")]
    BadRect(Rect),
}

/// A closed axis-aligned rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

impl Rect {
    /// The rectangle of the given size centred at `(cx, cy)`.
    pub fn centered(cx: f64, cy: f64, width: f64, height: f64) -> Rect {
        Rect {
            x_min: cx - 0.5 * width,
            x_max: cx + 0.5 * width,
            y_min: cy - 0.5 * height,
            y_max: cy + 0.5 * height,
        }
    }

    fn is_proper(&self) -> bool {
        [self.x_min, self.x_max, self.y_min, self.y_max]
            .iter()
            .all(|v| v.is_finite())
            && self.x_min <= self.x_max
            && self.y_min <= self.y_max
    }

    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.x_min && p[0] <= self.x_max && p[1] >= self.y_min && p[1] <= self.y_max
    }

    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        self.distance2(p).sqrt()
    }

    #[inline]
    fn distance2(&self, p: [f64; 2]) -> f64 {
        let dx = (self.x_min - p[0]).max(p[0] - self.x_max).max(0.0);
        let dy = (self.y_min - p[1]).max(p[1] - self.y_max).max(0.0);
        dx * dx + dy * dy
    }

    /// Signed clearance of `p` to the boundary of the rectangle, positive inside.
    fn inner_clearance(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.x_min)
            .min(self.x_max - p[0])
            .min(p[1] - self.y_min)
            .min(self.y_max - p[1])
    }

    fn corners(&self) -> [[f64; 2]; 4] {
        [
            [self.x_min, self.y_min],
            [self.x_max, self.y_min],
            [self.x_max, self.y_max],
            [self.x_min, self.y_max],
        ]
    }
}

/// Joint positions `p_0 = 0, p_{j+1} = p_j + L (cos phi_j, sin phi_j)`.
pub fn link_points(theta: [f64; 4]) -> [[f64; 2]; 5] {
    let mut pts = [[0.0; 2]; 5];
    let mut phi = 0.0;
    for j in 0..N_JOINTS {
        phi += theta[j];
        let (s, c) = phi.sin_cos();
        pts[j + 1] = [pts[j][0] + LINK_LENGTH * c, pts[j][1] + LINK_LENGTH * s];
    }
    pts
}

/// Whether segment `ab` meets the closed rectangle (Liang-Barsky clipping).
pub fn segment_intersects_rect(a: [f64; 2], b: [f64; 2], r: &Rect) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d[0], a[0] - r.x_min),
        (d[0], r.x_max - a[0]),
        (-d[1], a[1] - r.y_min),
        (d[1], r.y_max - a[1]),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Euclidean distance from `p` to segment `ab`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    point_segment_distance2(p, a, b).sqrt()
}

#[inline]
fn point_segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (p[0] - a[0] - t * d[0], p[1] - a[1] - t * d[1]);
    ex * ex + ey * ey
}

/// Euclidean distance between segment `ab` and the rectangle (0 when they
/// meet). For disjoint convex sets the closest pair involves an endpoint of the
/// segment or a corner of the rectangle, hence the six candidates.
pub fn segment_rect_distance(a: [f64; 2], b: [f64; 2], r: &Rect) -> f64 {
    segment_rect_distance2(a, b, r).sqrt()
}

#[inline]
fn segment_rect_distance2(a: [f64; 2], b: [f64; 2], r: &Rect) -> f64 {
    if segment_intersects_rect(a, b, r) {
        return 0.0;
    }
    let mut d = r.distance2(a).min(r.distance2(b));
    for c in r.corners() {
        d = d.min(point_segment_distance2(c, a, b));
    }
    d
}

/// The arm's workspace: bounds the joints must stay in, and obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub bounds: Rect,
    pub obstacles: Vec<Rect>,
}

impl Scene {
    pub fn new(bounds: Rect, obstacles: Vec<Rect>) -> Result<Scene, ArmError> {
        for r in std::iter::once(&bounds).chain(&obstacles) {
            if !r.is_proper() {
                return Err(ArmError::BadRect(*r));
            }
        }
        Ok(Scene { bounds, obstacles })
    }

    /// True when no pose can leave the bounds: they contain the disc of radius
    /// [`REACH`] about the base (the case in the paper's box). The bounds are
    /// convex, so a link is inside exactly when its joints are.
    fn bounds_vacuous(&self) -> bool {
        let b = &self.bounds;
        -b.x_min >= REACH && b.x_max >= REACH && -b.y_min >= REACH && b.y_max >= REACH
    }

    fn link_clear(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        self.bounds.inner_clearance(b) >= -BOUNDS_TOL
            && self.bounds.inner_clearance(a) >= -BOUNDS_TOL
            && !self
                .obstacles
                .iter()
                .any(|r| segment_intersects_rect(a, b, r))
    }

    /// Whether the pose is collision-free and inside the bounds.
    pub fn pose_valid(&self, theta: [f64; 4]) -> bool {
        let p = link_points(theta);
        (0..N_JOINTS).all(|j| self.link_clear(p[j], p[j + 1]))
    }

    /// Whether the straight joint-space motion from `from` to `to` is
    /// collision-free, certified by conservative advancement (module doc).
    pub fn motion_valid(&self, from: [f64; 4], to: [f64; 4]) -> bool {
        self.sweep_valid(from, std::array::from_fn(|j| to[j] - from[j]))
    }

    /// [`Scene::motion_valid`] for the motion `theta(s) = from + s * delta`.
    pub fn sweep_valid(&self, from: [f64; 4], delta: [f64; 4]) -> bool {
        (0..N_JOINTS).all(|j| self.link_sweep_clear(j, &from, &delta))
    }

    /// Whether link `j` stays clear while joints `0..=j` move from `theta` by
    /// `delta` (only the first `j + 1` entries are read).
    fn link_sweep_clear(&self, j: usize, theta: &[f64], delta: &[f64]) -> bool {
        let pose = |s: f64| -> ([f64; 2], [f64; 2]) {
            let mut p = [0.0, 0.0];
            let mut phi = 0.0;
            for i in 0..j {
                phi += theta[i] + s * delta[i];
                let (sn, cs) = phi.sin_cos();
                p = [p[0] + LINK_LENGTH * cs, p[1] + LINK_LENGTH * sn];
            }
            phi += theta[j] + s * delta[j];
            let (sn, cs) = phi.sin_cos();
            (p, [p[0] + LINK_LENGTH * cs, p[1] + LINK_LENGTH * sn])
        };
        // V_j: the bound on the speed of any point of link j per unit of s.
        let mut v = 0.0;
        let mut rate = 0.0;
        for d in &delta[..=j] {
            rate += d;
            v += rate.abs() * LINK_LENGTH;
        }
        let (a, b) = pose(0.0);
        // A link that does not move sweeps its pose: the exact pose test.
        if v == 0.0 {
            return self.link_clear(a, b);
        }
        let walls = !self.bounds_vacuous();
        // Obstacles farther than V_j at s = 0 cannot be reached in this sweep
        // (the link moves at most V_j in all): only the others are tracked.
        let mut near = [0usize; 8];
        let mut n_near = 0;
        let mut d2 = f64::INFINITY;
        let all = self.obstacles.len() > near.len();
        for (k, r) in self.obstacles.iter().enumerate() {
            let dk = segment_rect_distance2(a, b, r);
            d2 = d2.min(dk);
            if !all && dk <= v * v {
                near[n_near] = k;
                n_near += 1;
            }
        }
        let wall_clearance = |a: [f64; 2], b: [f64; 2]| {
            self.bounds
                .inner_clearance(a)
                .min(self.bounds.inner_clearance(b))
        };
        let mut d = d2.sqrt();
        if walls {
            d = d.min(wall_clearance(a, b));
        }
        if d.is_nan() || d < SWEEP_EPS {
            return false;
        }
        if d >= v {
            return true;
        }
        // Not certified in one step: exact tests at a few fractions reject
        // most colliding sweeps before the advancement crawls up to the contact.
        for s in COARSE_SAMPLES {
            let (a, b) = pose(s);
            if !self.link_clear(a, b) {
                return false;
            }
        }
        let mut s = 0.0;
        loop {
            s += d / v;
            if s >= 1.0 {
                return true;
            }
            let (a, b) = pose(s);
            let mut d2 = f64::INFINITY;
            if all {
                for r in &self.obstacles {
                    d2 = d2.min(segment_rect_distance2(a, b, r));
                }
            } else {
                for &k in &near[..n_near] {
                    d2 = d2.min(segment_rect_distance2(a, b, &self.obstacles[k]));
                }
            }
            d = d2.sqrt();
            if walls {
                d = d.min(wall_clearance(a, b));
            }
            if d.is_nan() || d < SWEEP_EPS {
                return false;
            }
        }
    }
}

crate::named_enum! {
    /// Which moves a lattice state has: the paper's "each state has a
    /// connectivity of 2^4" read one of two ways (see [`Lattice`]).
    pub enum Connectivity: "connectivity" {
        /// Every joint moves one step, up or down, at once: 2^4 = 16 moves (the
        /// paper's count taken literally). Every move changes every joint's
        /// parity, so the 8 parity classes of an even lattice are disconnected
        /// and a search reaches at most n^4 / 8 states (2592 of 12^4).
        AllJoints = "all_joints",
        /// One joint moves one step, up or down: 2 * 4 = 8 moves, as in SBPL's
        /// planar arm (`EnvironmentROBARM::GetSuccs`). Every state is reachable
        /// in free space.
        OneJoint = "one_joint",
    }
}

/// The most moves a state has under any [`Connectivity`] (the width of a
/// [`LatticeGraph::edge_mask`]).
pub const MAX_MOVES: usize = 1 << N_JOINTS;

/// The joint lattice: `n` values per joint, `theta = -pi + 2 pi k / n`, wrapping,
/// with the moves of a [`Connectivity`]. State index
/// `((k0 * n + k1) * n + k2) * n + k3`, so the states sharing the joint prefix
/// `k0..kj` are contiguous.
///
/// Moves are numbered as follows. [`Connectivity::AllJoints`]: bit `j` of move
/// `m` set means joint j steps up (+2 pi / n), clear means down, and the reverse
/// of `m` is its complement. [`Connectivity::OneJoint`]: move `2 j + 1` steps
/// joint j up, `2 j` steps it down, and the reverse of `m` is `m ^ 1`. Every
/// edge costs 1.
#[derive(Debug, Clone)]
pub struct Lattice {
    n: usize,
    n_states: usize,
    connectivity: Connectivity,
    /// Per move, each joint's step: -1, 0 or +1.
    moves: Vec<[i8; N_JOINTS]>,
    /// Per move, its reverse.
    reverse: Vec<usize>,
    neighbours: Vec<u32>,
}

impl Lattice {
    pub fn new(n: usize, connectivity: Connectivity) -> Result<Lattice, ArmError> {
        if !(4..=32).contains(&n) || !n.is_multiple_of(2) {
            return Err(ArmError::Resolution(n));
        }
        let moves: Vec<[i8; N_JOINTS]> = match connectivity {
            Connectivity::AllJoints => (0..1usize << N_JOINTS)
                .map(|m| std::array::from_fn(|j| if m >> j & 1 == 1 { 1 } else { -1 }))
                .collect(),
            Connectivity::OneJoint => (0..2 * N_JOINTS)
                .map(|m| {
                    std::array::from_fn(|j| match (j == m / 2, m % 2) {
                        (false, _) => 0,
                        (true, 1) => 1,
                        (true, _) => -1,
                    })
                })
                .collect(),
        };
        let reverse = (0..moves.len())
            .map(|m| match connectivity {
                Connectivity::AllJoints => !m & (MAX_MOVES - 1),
                Connectivity::OneJoint => m ^ 1,
            })
            .collect();
        let n_states = n.pow(N_JOINTS as u32);
        let mut lat = Lattice {
            n,
            n_states,
            connectivity,
            moves,
            reverse,
            neighbours: Vec::new(),
        };
        let n_moves = lat.moves.len();
        let mut neighbours = vec![0u32; n_states * n_moves];
        for s in 0..n_states {
            let k = lat.digits(s);
            for (m, d) in lat.moves.iter().enumerate() {
                let kk: [usize; N_JOINTS] = std::array::from_fn(|j| {
                    (k[j] as i64 + d[j] as i64).rem_euclid(n as i64) as usize
                });
                neighbours[s * n_moves + m] = lat.index(kk) as u32;
            }
        }
        lat.neighbours = neighbours;
        Ok(lat)
    }

    /// Values per joint.
    pub fn resolution(&self) -> usize {
        self.n
    }

    pub fn n_states(&self) -> usize {
        self.n_states
    }

    pub fn connectivity(&self) -> Connectivity {
        self.connectivity
    }

    /// Moves per state: 16 for [`Connectivity::AllJoints`], 8 for
    /// [`Connectivity::OneJoint`].
    pub fn n_moves(&self) -> usize {
        self.moves.len()
    }

    /// One lattice step in radians, `2 pi / n`.
    pub fn step(&self) -> f64 {
        2.0 * PI / self.n as f64
    }

    /// `theta = -pi + 2 pi k / n`.
    pub fn angle(&self, k: usize) -> f64 {
        -PI + 2.0 * PI * k as f64 / self.n as f64
    }

    /// The index of the lattice value nearest to `theta` (wrapping).
    pub fn nearest(&self, theta: f64) -> usize {
        let k = ((theta + PI) / self.step()).round() as i64;
        k.rem_euclid(self.n as i64) as usize
    }

    pub fn index(&self, k: [usize; 4]) -> usize {
        ((k[0] * self.n + k[1]) * self.n + k[2]) * self.n + k[3]
    }

    pub fn digits(&self, s: usize) -> [usize; 4] {
        let n = self.n;
        [s / (n * n * n), s / (n * n) % n, s / n % n, s % n]
    }

    pub fn theta(&self, s: usize) -> [f64; 4] {
        self.digits(s).map(|k| self.angle(k))
    }

    /// The state nearest to a pose.
    pub fn state_of(&self, theta: [f64; 4]) -> usize {
        self.index(theta.map(|t| self.nearest(t)))
    }

    /// The successor of `s` under move `m` (numbered as in [`Lattice`]).
    #[inline]
    pub fn neighbour(&self, s: usize, m: usize) -> usize {
        self.neighbours[s * self.moves.len() + m] as usize
    }

    /// The move that undoes move `m`.
    pub fn reverse(&self, m: usize) -> usize {
        self.reverse[m]
    }

    /// Each joint's step under move `m`: -1, 0 or +1.
    pub fn move_steps(&self, m: usize) -> [i8; N_JOINTS] {
        self.moves[m]
    }

    /// Joint-space deltas of move `m`.
    pub fn move_delta(&self, m: usize) -> [f64; 4] {
        self.moves[m].map(|d| d as f64 * self.step())
    }

    /// The obstacle-free distance in edges (each costing 1) between two
    /// connected states (see [`Lattice::same_class`]). With the wrapped
    /// per-joint distances `d_j = min(|k_j - k'_j|, n - |k_j - k'_j|)`:
    /// `max_j d_j` (Chebyshev) for [`Connectivity::AllJoints`], `sum_j d_j`
    /// (Manhattan) for [`Connectivity::OneJoint`]. An edge changes each `d_j` by
    /// at most 1 (all of them for all_joints, one for one_joint), so either
    /// changes by at most 1 along an edge: a consistent heuristic.
    pub fn steps_between(&self, s: usize, t: usize) -> u32 {
        let (a, b) = (self.digits(s), self.digits(t));
        let d = (0..N_JOINTS).map(|j| {
            let d = a[j].abs_diff(b[j]);
            d.min(self.n - d) as u32
        });
        match self.connectivity {
            Connectivity::AllJoints => d.max().unwrap_or(0),
            Connectivity::OneJoint => d.sum(),
        }
    }

    /// Whether `t` is reachable from `s` on the obstacle-free lattice: in the
    /// parity class of `s` for [`Connectivity::AllJoints`] (every move changes
    /// every joint by one step), always for [`Connectivity::OneJoint`].
    pub fn same_class(&self, s: usize, t: usize) -> bool {
        match self.connectivity {
            Connectivity::AllJoints => {
                let (a, b) = (self.digits(s), self.digits(t));
                let p0 = (a[0] + b[0]) % 2;
                (1..N_JOINTS).all(|j| (a[j] + b[j]) % 2 == p0)
            }
            Connectivity::OneJoint => true,
        }
    }
}

/// Counters from [`LatticeGraph::build`], for benchmarks and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BuildStats {
    pub valid_states: usize,
    pub valid_edges: usize,
    /// Sweeps of the last link actually checked (one per undirected edge
    /// between valid states).
    pub last_link_sweeps: usize,
}

/// One environment's lattice: valid states and valid edges as flat arrays.
#[derive(Debug, Clone)]
pub struct LatticeGraph<'a> {
    lattice: &'a Lattice,
    valid: Vec<bool>,
    edges: Vec<u16>,
    stats: BuildStats,
}

const UNKNOWN: u8 = 0;
const CLEAR: u8 = 1;
const BLOCKED: u8 = 2;

impl<'a> LatticeGraph<'a> {
    /// Precomputes the valid states and, within the class of `class_of` (the
    /// start state; see [`Lattice::same_class`]), the valid edges.
    pub fn build(lattice: &'a Lattice, scene: &Scene, class_of: usize) -> LatticeGraph<'a> {
        let n = lattice.n;
        let angles: Vec<f64> = (0..n).map(|k| lattice.angle(k)).collect();
        // State validity by prefix: ok[j][prefix of length j + 1].
        let mut ok: Vec<Vec<bool>> = Vec::with_capacity(N_JOINTS);
        // Joint positions p_{j+1} and angles phi_j per prefix, to extend prefixes.
        let mut tip: Vec<[f64; 2]> = vec![[0.0, 0.0]];
        let mut phi: Vec<f64> = vec![0.0];
        for _ in 0..N_JOINTS {
            let parents = tip.len();
            let prev_ok = ok.last().cloned();
            let mut level_ok = Vec::with_capacity(parents * n);
            let mut level_tip = Vec::with_capacity(parents * n);
            let mut level_phi = Vec::with_capacity(parents * n);
            for p in 0..parents {
                let parent_ok = prev_ok.as_ref().is_none_or(|v| v[p]);
                for &a in &angles {
                    let ph = phi[p] + a;
                    let (sn, cs) = ph.sin_cos();
                    let b = [tip[p][0] + LINK_LENGTH * cs, tip[p][1] + LINK_LENGTH * sn];
                    level_ok.push(parent_ok && scene.link_clear(tip[p], b));
                    level_tip.push(b);
                    level_phi.push(ph);
                }
            }
            ok.push(level_ok);
            tip = level_tip;
            phi = level_phi;
        }
        let valid = ok.pop().expect("N_JOINTS levels");
        let mut stats = BuildStats {
            valid_states: valid.iter().filter(|v| **v).count(),
            ..Default::default()
        };

        // Sweep memo for links 0..N-2: link j's sweep depends on the joint
        // prefix k_0..k_j and the steps of joints 0..=j only, so it is keyed by
        // `prefix * 3^(j+1) + code`, `code = sum_{i <= j} (step_i + 1) 3^i`.
        let mut memo: Vec<Vec<u8>> = (0..N_JOINTS - 1)
            .map(|j| vec![UNKNOWN; (3 * n).pow(j as u32 + 1)])
            .collect();
        let n_moves = lattice.n_moves();
        // Each undirected edge once: from the end where the first joint that
        // moves steps up (joint 0 for all_joints, the moving joint for one_joint).
        let forward: Vec<usize> = (0..n_moves)
            .filter(|&m| {
                let d = lattice.move_steps(m);
                d.iter().find(|&&x| x != 0) == Some(&1)
            })
            .collect();
        let mut edges = vec![0u16; lattice.n_states];
        let mut theta = [0.0; 4];
        for s in 0..lattice.n_states {
            if !valid[s] || !lattice.same_class(class_of, s) {
                continue;
            }
            let k = lattice.digits(s);
            for j in 0..N_JOINTS {
                theta[j] = angles[k[j]];
            }
            for &m in &forward {
                let t = lattice.neighbour(s, m);
                if !valid[t] {
                    continue;
                }
                let steps = lattice.move_steps(m);
                let delta = lattice.move_delta(m);
                let mut clear = true;
                let mut prefix = 0;
                let mut code = 0;
                let mut radix = 1;
                let mut moving = false;
                for (j, level) in memo.iter_mut().enumerate() {
                    prefix = prefix * n + k[j];
                    code += (steps[j] + 1) as usize * radix;
                    radix *= 3;
                    moving |= steps[j] != 0;
                    // A link that does not move stays where the valid pose `s`
                    // has it: clear, nothing to check.
                    if !moving {
                        continue;
                    }
                    let idx = prefix * radix + code;
                    if level[idx] == UNKNOWN {
                        level[idx] = if scene.link_sweep_clear(j, &theta, &delta) {
                            CLEAR
                        } else {
                            BLOCKED
                        };
                    }
                    if level[idx] == BLOCKED {
                        clear = false;
                        break;
                    }
                }
                if clear {
                    stats.last_link_sweeps += 1;
                    clear = scene.link_sweep_clear(N_JOINTS - 1, &theta, &delta);
                }
                if clear {
                    edges[s] |= 1 << m;
                    edges[t] |= 1 << lattice.reverse(m);
                    stats.valid_edges += 1;
                }
            }
        }
        LatticeGraph {
            lattice,
            valid,
            edges,
            stats,
        }
    }

    pub fn lattice(&self) -> &Lattice {
        self.lattice
    }

    pub fn state_valid(&self, s: usize) -> bool {
        self.valid[s]
    }

    /// Bit `m` set when move `m` from `s` is a valid edge.
    pub fn edge_mask(&self, s: usize) -> u16 {
        self.edges[s]
    }

    pub fn stats(&self) -> BuildStats {
        self.stats
    }
}

impl crate::planning::mha_star::Graph for LatticeGraph<'_> {
    fn n_states(&self) -> usize {
        self.lattice.n_states
    }

    /// Unit cost per edge (one lattice move, whatever the connectivity).
    #[inline]
    fn for_each_successor<F: FnMut(usize, f64)>(&self, s: usize, mut f: F) {
        let mut mask = self.edges[s];
        while mask != 0 {
            let m = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            f(self.lattice.neighbour(s, m), 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    const BOX: Rect = Rect {
        x_min: -0.4,
        x_max: 0.4,
        y_min: -0.3,
        y_max: 0.3,
    };

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12
    }

    /// The paper's scene with blocks centred at x = `xu` (upper) and `xl` (lower).
    fn scene(xu: f64, xl: f64) -> Scene {
        Scene::new(
            BOX,
            vec![
                Rect::centered(xu, 0.15, 0.075, 0.2),
                Rect::centered(xl, -0.15, 0.075, 0.2),
            ],
        )
        .unwrap()
    }

    #[test]
    fn forward_kinematics_matches_hand_computed_poses() {
        let l = LINK_LENGTH;
        let p = link_points([0.0; 4]);
        for (j, pt) in p.iter().enumerate() {
            assert!(close(*pt, [j as f64 * l, 0.0]));
        }
        // Base up, then each joint turns 90 degrees left: a square-ish spiral.
        let h = PI / 2.0;
        let p = link_points([h, h, h, h]);
        let want = [[0.0, 0.0], [0.0, l], [-l, l], [-l, 0.0], [0.0, 0.0]];
        for (a, b) in p.iter().zip(want) {
            assert!(close(*a, b), "{a:?} vs {b:?}");
        }
        // Relative angles add up: (pi/6, -pi/6, pi/3, 0).
        let p = link_points([PI / 6.0, -PI / 6.0, PI / 3.0, 0.0]);
        let (c30, s30) = (3f64.sqrt() / 2.0, 0.5);
        let p1 = [l * c30, l * s30];
        let p2 = [p1[0] + l, p1[1]];
        let p3 = [p2[0] + l * 0.5, p2[1] + l * c30];
        let p4 = [p3[0] + l * 0.5, p3[1] + l * c30];
        for (a, b) in p.iter().zip([[0.0, 0.0], p1, p2, p3, p4]) {
            assert!(close(*a, b), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn segment_rect_distance_against_sampling() {
        let mut rng = Rng::derive(5, "test-seg", &[]);
        let r = Rect::centered(0.1, -0.05, 0.3, 0.2);
        for _ in 0..2000 {
            let a = [rng.range(-0.6, 0.6), rng.range(-0.6, 0.6)];
            let b = [rng.range(-0.6, 0.6), rng.range(-0.6, 0.6)];
            // Brute force: distance of densely sampled segment points.
            let mut best = f64::INFINITY;
            let n = 4000;
            for i in 0..=n {
                let t = i as f64 / n as f64;
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                best = best.min(r.distance(p));
            }
            let d = segment_rect_distance(a, b, &r);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            // Sampling overestimates by at most half the sample spacing.
            assert!(
                d <= best + 1e-12 && d >= best - len / n as f64,
                "{d} vs {best}"
            );
            if segment_intersects_rect(a, b, &r) {
                assert!(best <= len / n as f64);
            } else {
                assert!(best > 0.0);
            }
        }
        // Touching a corner or an edge counts as meeting (closed rectangles).
        let unit = Rect {
            x_min: 0.0,
            x_max: 1.0,
            y_min: 0.0,
            y_max: 1.0,
        };
        assert!(segment_intersects_rect([0.5, 1.5], [1.5, 0.5], &unit));
        assert!(segment_intersects_rect([-1.0, 1.0], [0.25, 1.0], &unit));
        assert!(!segment_intersects_rect([0.5, 1.5], [1.5, 0.6], &unit));
        assert!(!segment_intersects_rect([1.5, -1.0], [1.5, 2.0], &unit));
        assert!(segment_rect_distance([0.5, 1.5], [1.5, 0.6], &unit) > 0.0);
    }

    #[test]
    fn collision_checks_on_hand_made_poses() {
        // Upper block right above the base: x in [-0.0375, 0.0375], y in [0.05, 0.25].
        let sc = scene(0.0, 0.2);
        let h = PI / 2.0;
        // Straight up passes through the upper block.
        assert!(!sc.pose_valid([h, 0.0, 0.0, 0.0]));
        // Straight down: the lower block is at x in [0.1625, 0.2375], clear of x = 0.
        assert!(sc.pose_valid([-h, 0.0, 0.0, 0.0]));
        // Start and goal poses lie along y = 0, below/above both blocks.
        assert!(sc.pose_valid([0.0; 4]));
        assert!(sc.pose_valid([PI, 0.0, 0.0, 0.0]));
        // Tucked pose, folded onto itself within 0.075 of the base, pointing
        // left along y = 0: clear.
        assert!(sc.pose_valid([PI, PI, PI, PI]));
        // Pointing up but folded (link 0 up, link 1 back down): link 0 reaches
        // y = 0.075 > 0.05 inside the block's x range, so it collides.
        assert!(!sc.pose_valid([h, PI, 0.0, PI]));
        // Up and to the right of the block: link 0 at 30 degrees then bend back.
        let sc2 = scene(-0.2, 0.2);
        assert!(sc2.pose_valid([h, 0.0, 0.0, 0.0]));
        // Box boundary: straight up touches y = 0.3 exactly (allowed); the reach
        // equals the half-height so no pose leaves this box.
        let p = link_points([h, 0.0, 0.0, 0.0]);
        assert!((p[4][1] - 0.3).abs() < 1e-12);
        let tight = Scene::new(Rect { y_max: 0.29, ..BOX }, vec![]).unwrap();
        assert!(!tight.pose_valid([h, 0.0, 0.0, 0.0]));
        assert!(tight.pose_valid([0.0; 4]));
        let empty = Scene::new(BOX, vec![]).unwrap();
        assert!(empty.bounds_vacuous() && !tight.bounds_vacuous());
        // A motion that passes the tip through the tight top wall is rejected
        // even though both end poses are inside.
        assert!(!tight.motion_valid([1.2, 0.0, 0.0, 0.0], [1.95, 0.0, 0.0, 0.0]));
        assert!(empty.motion_valid([1.2, 0.0, 0.0, 0.0], [1.95, 0.0, 0.0, 0.0]));
        // Sweeping the straight arm from 0 to pi/2 passes through a block at
        // (0.2, 0.15) although both end poses are clear of it.
        let sc3 = scene(0.1, 0.2);
        assert!(sc3.pose_valid([0.0; 4]) && sc3.pose_valid([h, PI, PI, PI]));
        assert!(!sc3.motion_valid([0.0; 4], [h, 0.0, 0.0, 0.0]));
        assert!(Scene::new(Rect::centered(0.0, 0.0, f64::NAN, 1.0), vec![]).is_err());
    }

    const BOTH: [Connectivity; 2] = [Connectivity::AllJoints, Connectivity::OneJoint];

    #[test]
    fn advancement_agrees_with_dense_sampling() {
        // Certified-free edges are free under dense sampling; disagreements in
        // the other direction (a collision the dense samples step over) are rare.
        for c in BOTH {
            let lat = Lattice::new(12, c).unwrap();
            let mut rng = Rng::derive(11, "test-sweep", &[c as u64]);
            let (mut free, mut blocked, mut missed) = (0, 0, 0);
            // One-joint moves are short and rarely blocked: sample more of them.
            let samples = match c {
                Connectivity::AllJoints => 4000,
                Connectivity::OneJoint => 30000,
            };
            for _ in 0..samples {
                let sc = scene(rng.range(-0.225, 0.225), rng.range(-0.225, 0.225));
                let s = rng.below(lat.n_states() as u64) as usize;
                let m = rng.below(lat.n_moves() as u64) as usize;
                let a = lat.theta(s);
                let d = lat.move_delta(m);
                let b = std::array::from_fn(|j| a[j] + d[j]);
                if !sc.pose_valid(a) || !sc.pose_valid(b) {
                    continue;
                }
                let dense = (0..=1000).all(|i| {
                    let t = i as f64 / 1000.0;
                    sc.pose_valid(std::array::from_fn(|j| a[j] + t * d[j]))
                });
                if sc.sweep_valid(a, d) {
                    free += 1;
                    assert!(dense, "{c}: certified edge collides under sampling");
                } else {
                    blocked += 1;
                    if dense {
                        missed += 1;
                    }
                }
            }
            assert!(
                free > 100 && blocked > 100,
                "{c}: {free} free, {blocked} blocked"
            );
            assert!(missed * 100 <= blocked, "{c}: {missed} of {blocked}");
        }
        // A motion that leaves a link in place checks that link's pose exactly.
        let sc = scene(0.0, 0.2);
        let pose = [0.0, 0.5, -0.5, 0.3];
        assert!(sc.pose_valid(pose));
        assert!(sc.sweep_valid(pose, [0.0; 4]));
        assert!(!sc.sweep_valid([PI / 2.0, 0.0, 0.0, 0.0], [0.0; 4]));
    }

    #[test]
    fn moves_are_the_connectivitys() {
        let all = Lattice::new(12, Connectivity::AllJoints).unwrap();
        let one = Lattice::new(12, Connectivity::OneJoint).unwrap();
        assert_eq!((all.n_moves(), one.n_moves()), (16, 8));
        for m in 0..16 {
            let d = all.move_steps(m);
            assert!(d.iter().all(|x| x.abs() == 1));
            assert_eq!(all.reverse(m), !m & 15);
            assert_eq!(all.move_steps(all.reverse(m)), d.map(|x| -x));
        }
        for m in 0..8 {
            let d = one.move_steps(m);
            let moving: Vec<usize> = (0..4).filter(|&j| d[j] != 0).collect();
            assert_eq!(moving, [m / 2]);
            assert_eq!(d[m / 2], if m % 2 == 1 { 1 } else { -1 });
            assert_eq!(one.reverse(m), m ^ 1);
            assert_eq!(one.move_steps(one.reverse(m)), d.map(|x| -x));
        }
        // Wrapping: joint 3 at k = 11 steps up to k = 0.
        let s = one.index([6, 6, 6, 11]);
        assert_eq!(one.digits(one.neighbour(s, 7)), [6, 6, 6, 0]);
        assert_eq!(one.digits(one.neighbour(s, 0)), [5, 6, 6, 11]);
        assert_eq!(all.digits(all.neighbour(s, 15)), [7, 7, 7, 0]);
        let start = one.state_of([0.0; 4]);
        let far = one.index([0, 0, 0, 0]);
        assert_eq!(one.steps_between(start, far), 24);
        assert_eq!(all.steps_between(start, far), 6);
        assert!(one.same_class(start, one.index([6, 6, 6, 7])));
        assert!(!all.same_class(start, all.index([6, 6, 6, 7])));
    }

    #[test]
    fn precomputed_graph_matches_direct_checks() {
        for c in BOTH {
            let lat = Lattice::new(12, c).unwrap();
            let start = lat.state_of([0.0; 4]);
            let mut rng = Rng::derive(2, "test-graph", &[]);
            for _ in 0..3 {
                let sc = scene(rng.range(-0.225, 0.225), rng.range(-0.225, 0.225));
                let g = LatticeGraph::build(&lat, &sc, start);
                let mut edges = 0;
                for s in 0..lat.n_states() {
                    assert_eq!(g.state_valid(s), sc.pose_valid(lat.theta(s)));
                    assert_eq!(u32::from(g.edge_mask(s)) >> lat.n_moves(), 0);
                    for m in 0..lat.n_moves() {
                        let t = lat.neighbour(s, m);
                        let a = lat.theta(s);
                        let d = lat.move_delta(m);
                        let want = lat.same_class(start, s)
                            && g.state_valid(s)
                            && g.state_valid(t)
                            && sc.sweep_valid(a, d);
                        assert_eq!(g.edge_mask(s) >> m & 1 == 1, want, "{c}: s {s} m {m}");
                        edges += usize::from(want);
                    }
                }
                assert_eq!(edges, 2 * g.stats().valid_edges);
            }
        }
    }

    /// Breadth-first distances from `from` over the graph's edges.
    fn bfs(g: &LatticeGraph<'_>, from: usize) -> Vec<u32> {
        use crate::planning::mha_star::Graph;
        let mut dist = vec![u32::MAX; g.n_states()];
        let mut queue = std::collections::VecDeque::from([from]);
        dist[from] = 0;
        while let Some(s) = queue.pop_front() {
            g.for_each_successor(s, |t, cost| {
                assert_eq!(cost, 1.0);
                if dist[t] == u32::MAX {
                    dist[t] = dist[s] + 1;
                    queue.push_back(t);
                }
            });
        }
        dist
    }

    #[test]
    fn lattice_indexing_and_heuristic_consistency() {
        assert!(Lattice::new(7, Connectivity::OneJoint).is_err());
        assert!(Lattice::new(2, Connectivity::AllJoints).is_err());
        for c in BOTH {
            let lat = Lattice::new(12, c).unwrap();
            assert_eq!(lat.n_states(), 20736);
            let start = lat.state_of([0.0; 4]);
            let goal = lat.state_of([PI, 0.0, 0.0, 0.0]);
            assert_eq!(lat.digits(start), [6, 6, 6, 6]);
            assert_eq!(lat.digits(goal), [0, 6, 6, 6]);
            assert_eq!(lat.steps_between(start, goal), 6);
            assert!(lat.same_class(start, goal));
            for s in 0..lat.n_states() {
                assert_eq!(lat.index(lat.digits(s)), s);
                let h = lat.steps_between(s, goal) as i64;
                for m in 0..lat.n_moves() {
                    let t = lat.neighbour(s, m);
                    assert_ne!(t, s);
                    assert_eq!(lat.neighbour(t, lat.reverse(m)), s);
                    // Consistency with unit edge costs: h(s) <= 1 + h(t).
                    assert!((h - lat.steps_between(t, goal) as i64).abs() <= 1);
                    assert!(lat.same_class(s, t));
                }
            }
            // Exactness in free space: BFS distances from the goal equal the
            // heuristic on the goal's class, and only that class is reached.
            let empty = Scene::new(BOX, vec![]).unwrap();
            let g = LatticeGraph::build(&lat, &empty, goal);
            let dist = bfs(&g, goal);
            let mut reached = 0;
            for (s, &d) in dist.iter().enumerate() {
                if lat.same_class(goal, s) {
                    assert_eq!(d, lat.steps_between(s, goal), "{c}: state {s}");
                    reached += 1;
                } else {
                    assert_eq!(d, u32::MAX);
                }
            }
            let want = match c {
                Connectivity::AllJoints => 20736 / 8,
                Connectivity::OneJoint => 20736,
            };
            assert_eq!(reached, want, "{c}");
        }
    }
}
