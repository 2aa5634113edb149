//! Sampling-based planners (case study D) as plain library code: RRT, RRT-Connect, EST,
//! T-RRT, LBT-RRT, RRT*, Informed RRT*, RRT* Tunnel, RRT* Obstacle and BIT*, over OMPL's
//! division of the problem ([`space`]: a state space, a counted validity checker and motion
//! validator, a problem, a termination condition), and the 100 planners of the paper's
//! Table 11 ([`table11`]).
//!
//! Why it is shaped this way:
//!
//! - **OMPL is the reference.** Each planner follows its OMPL class's `solve` loop, with OMPL's
//!   parameter names, meanings and defaults, so a result can be held against OMPL's (the bench
//!   writes both sides in one JSON-lines format). Where OMPL's behaviour rests on a choice the
//!   paper does not state, the planner's module says which choice lp makes.
//! - **Work is counted, not timed.** A solve's budget is a number of state checks (every call
//!   of the validity checker, including each state a motion validator tests), which makes every
//!   cost a deterministic function of `(environment, planner, seed)`; a wall-clock budget is the
//!   option. Non-optimising planners (RRT, RRT-Connect, EST, T-RRT) stop at their first
//!   solution, as OMPL's do; the optimising ones (LBT-RRT, the RRT* family, BIT*) improve it
//!   until the budget is spent. A check budget is not a time budget: the work a planner does
//!   between checks differs by family (neighbourhoods of RRT* with a large `rewire_factor`,
//!   LBT-RRT's lower-bound graph, BIT*'s re-expansion of its whole tree at every batch), so one
//!   budget calibrated on, say, RRT's checks per 0.05 s gives BIT* far more than 0.05 s of
//!   compute, and its plans get slow (see the bench). A budget per family (the checks OMPL's
//!   planner of that family spends in 0.05 s) keeps both the fidelity and the run time.
//! - **Planners are generic** over the dimension `D`, the validity checker and the
//!   nearest-neighbour structure ([`nn::NearestNeighbors`]; [`nn::KdTree`] by default), and
//!   touch the world only through [`space::SpaceInformation`]. Trees are flat arrays indexed
//!   by `u32`; children are intrusive linked lists; no allocation happens per node beyond the
//!   arrays' amortised growth.
//!
//! Using it (a domain's cost function):
//!
//! ```no_run
//! use lp::planning::discs2d::DiscWorld;
//! use lp::planning::sbp::{table11, SolveOptions};
//! use lp::rng::Rng;
//!
//! let world = DiscWorld::case_d(vec![[1000.0, 1000.0, 7.0]]).unwrap();
//! let library = table11();
//! let spec = &library[50]; // RRT*, config 1
//! let mut rng = Rng::derive(7, "costs", &[0, 50]);
//! let result = spec
//!     .solve(&world.space(), &world, &world.problem(), &SolveOptions::checks(10_000), &mut rng)
//!     .unwrap();
//! println!("{} {} {}", result.solved, result.length, result.checks);
//! ```

pub mod bit_star;
pub mod est;
pub mod lbt_rrt;
pub mod nn;
pub mod rrt;
pub mod rrt_connect;
pub mod rrt_star;
pub mod sampling;
pub mod space;
mod tree;
pub mod trrt;

#[cfg(test)]
mod tests;

pub use space::{
    path_length, Budget, Problem, RealVectorSpace, SolveOptions, SolveResult, SpaceError,
    SpaceInformation, StateValidityChecker, Status, DEFAULT_RESOLUTION,
};

use crate::rng::Rng;
use nn::NearestNeighbors;

/// The ten planner families of Table 11.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    Rrt,
    RrtConnect,
    Est,
    Trrt,
    LbtRrt,
    RrtStar,
    InformedRrtStar,
    RrtStarTunnel,
    RrtStarObstacle,
    BitStar,
}

/// How a parameter's value is validated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A finite length >= 0 (0 asks for OMPL's default).
    Length,
    /// A probability in [0, 1].
    Probability,
    /// Finite and > 0.
    Positive,
    /// Finite and >= 0.
    NonNegative,
    /// > 0, possibly infinite.
    PositiveOrInfinite,
    /// An integer >= 1.
    Count,
    /// 0 or 1.
    Flag,
}

impl ParamKind {
    fn accepts(self, v: f64) -> bool {
        match self {
            ParamKind::Length | ParamKind::NonNegative => v.is_finite() && v >= 0.0,
            ParamKind::Probability => (0.0..=1.0).contains(&v),
            ParamKind::Positive => v.is_finite() && v > 0.0,
            ParamKind::PositiveOrInfinite => v > 0.0 && !v.is_nan(),
            ParamKind::Count => v.is_finite() && v >= 1.0 && v.fract() == 0.0 && v <= 1e12,
            ParamKind::Flag => v == 0.0 || v == 1.0,
        }
    }

    fn expected(self) -> &'static str {
        match self {
            ParamKind::Length => "a finite length >= 0 (0: OMPL's default)",
            ParamKind::Probability => "a probability in [0, 1]",
            ParamKind::Positive => "a finite value > 0",
            ParamKind::NonNegative => "a finite value >= 0",
            ParamKind::PositiveOrInfinite => "a value > 0 (may be infinite)",
            ParamKind::Count => "an integer >= 1",
            ParamKind::Flag => "0 or 1",
        }
    }
}

/// A declared parameter: OMPL's name, its default, and its kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    pub name: &'static str,
    pub default: f64,
    pub kind: ParamKind,
}

const fn def(name: &'static str, default: f64, kind: ParamKind) -> ParamDef {
    ParamDef {
        name,
        default,
        kind,
    }
}

use ParamKind as K;

const RANGE: ParamDef = def("range", 0.0, K::Length);
const GOAL_BIAS: ParamDef = def("goal_bias", 0.05, K::Probability);
const REWIRE: ParamDef = def("rewire_factor", 1.1, K::Positive);
const KNN: ParamDef = def("use_k_nearest", 1.0, K::Flag);

const RRT_PARAMS: &[ParamDef] = &[RANGE, GOAL_BIAS];
const RRT_CONNECT_PARAMS: &[ParamDef] = &[RANGE];
const EST_PARAMS: &[ParamDef] = &[RANGE, def("goal_bias", est::OMPL_GOAL_BIAS, K::Probability)];
const TRRT_PARAMS: &[ParamDef] = &[
    RANGE,
    GOAL_BIAS,
    def("init_temperature", 100.0, K::Positive),
    def("frontier_node_ratio", 0.1, K::NonNegative),
    def("frontier_threshold", 0.0, K::Length),
    def("temp_change_factor", 0.1, K::NonNegative),
    def("cost_threshold", f64::INFINITY, K::PositiveOrInfinite),
    def("path_length_weight", 1e-5, K::NonNegative),
];
const LBT_RRT_PARAMS: &[ParamDef] = &[RANGE, GOAL_BIAS, def("epsilon", 0.4, K::NonNegative)];
const RRT_STAR_PARAMS: &[ParamDef] = &[RANGE, GOAL_BIAS, REWIRE, KNN];
const INFORMED_PARAMS: &[ParamDef] = &[
    RANGE,
    GOAL_BIAS,
    REWIRE,
    KNN,
    def("prune_threshold", 0.05, K::NonNegative),
];
const TUNNEL_PARAMS: &[ParamDef] = &[
    RANGE,
    GOAL_BIAS,
    REWIRE,
    KNN,
    def("tunnel_half_width", 200.0, K::Positive),
];
const OBSTACLE_PARAMS: &[ParamDef] = &[
    RANGE,
    GOAL_BIAS,
    REWIRE,
    KNN,
    def("obstacle_threshold", 55.0, K::Positive),
];
const BIT_STAR_PARAMS: &[ParamDef] = &[
    def("samples_per_batch", 100.0, K::Count),
    REWIRE,
    KNN,
    def("use_graph_pruning", 1.0, K::Flag),
    def(
        "prune_threshold_as_fractional_cost_change",
        0.05,
        K::NonNegative,
    ),
];

impl Family {
    pub const ALL: [Family; 10] = [
        Family::Rrt,
        Family::RrtConnect,
        Family::Est,
        Family::Trrt,
        Family::LbtRrt,
        Family::RrtStar,
        Family::InformedRrtStar,
        Family::RrtStarTunnel,
        Family::RrtStarObstacle,
        Family::BitStar,
    ];

    /// OMPL's class name (the tunnel and obstacle variants named like OMPL's).
    pub fn name(self) -> &'static str {
        match self {
            Family::Rrt => "RRT",
            Family::RrtConnect => "RRTConnect",
            Family::Est => "EST",
            Family::Trrt => "TRRT",
            Family::LbtRrt => "LBTRRT",
            Family::RrtStar => "RRTstar",
            Family::InformedRrtStar => "InformedRRTstar",
            Family::RrtStarTunnel => "RRTstarTunnel",
            Family::RrtStarObstacle => "RRTstarObstacle",
            Family::BitStar => "BITstar",
        }
    }

    /// The name in the paper's Table 11.
    pub fn paper_name(self) -> &'static str {
        match self {
            Family::Rrt => "RRT",
            Family::RrtConnect => "RRT-Connect",
            Family::Est => "EST",
            Family::Trrt => "T-RRT",
            Family::LbtRrt => "LBT-RRT",
            Family::RrtStar => "RRT*",
            Family::InformedRrtStar => "Informed RRT*",
            Family::RrtStarTunnel => "RRT* Tunnel",
            Family::RrtStarObstacle => "RRT* Obstacle",
            Family::BitStar => "BIT*",
        }
    }

    /// Accepts OMPL's class name or the paper's name.
    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == name || f.paper_name() == name)
    }

    /// Whether the planner keeps improving its solution until the budget is spent.
    pub fn is_optimizing(self) -> bool {
        !matches!(
            self,
            Family::Rrt | Family::RrtConnect | Family::Est | Family::Trrt
        )
    }

    /// The declared parameters with their defaults, in a fixed order.
    pub fn params(self) -> &'static [ParamDef] {
        match self {
            Family::Rrt => RRT_PARAMS,
            Family::RrtConnect => RRT_CONNECT_PARAMS,
            Family::Est => EST_PARAMS,
            Family::Trrt => TRRT_PARAMS,
            Family::LbtRrt => LBT_RRT_PARAMS,
            Family::RrtStar => RRT_STAR_PARAMS,
            Family::InformedRrtStar => INFORMED_PARAMS,
            Family::RrtStarTunnel => TUNNEL_PARAMS,
            Family::RrtStarObstacle => OBSTACLE_PARAMS,
            Family::BitStar => BIT_STAR_PARAMS,
        }
    }
}

/// Why a planner specification is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    #[error("unknown planner family `{0}` (expected one of RRT, RRTConnect, EST, TRRT, LBTRRT, RRTstar, InformedRRTstar, RRTstarTunnel, RRTstarObstacle, BITstar)")]
    UnknownFamily(String),
    #[error("planner {family} has no parameter `{param}` (its parameters: {known})")]
    UnknownParam {
        family: &'static str,
        param: String,
        known: String,
    },
    #[error("planner {family}: parameter `{param}` is given twice")]
    DuplicateParam { family: &'static str, param: String },
    #[error("planner {family}: parameter `{param}` = {value} is invalid: expected {expected}")]
    BadValue {
        family: &'static str,
        param: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// Why a solve could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Space(#[from] SpaceError),
}

/// A planner: a family and a value for each of its declared parameters (defaults filled in),
/// optionally tagged with its configuration index in Table 11.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSpec {
    family: Family,
    config: Option<u32>,
    values: Vec<f64>,
}

impl PlannerSpec {
    /// Builds and validates a planner from a family name (OMPL's or the paper's) and
    /// `(parameter, value)` pairs under OMPL's names; unnamed parameters take their defaults.
    pub fn new(family: &str, params: &[(&str, f64)]) -> Result<PlannerSpec, SpecError> {
        let f = Family::from_name(family).ok_or_else(|| SpecError::UnknownFamily(family.into()))?;
        PlannerSpec::from_family(f, params)
    }

    pub fn from_family(family: Family, params: &[(&str, f64)]) -> Result<PlannerSpec, SpecError> {
        let defs = family.params();
        let mut values: Vec<f64> = defs.iter().map(|d| d.default).collect();
        let mut seen = vec![false; defs.len()];
        for &(name, value) in params {
            let Some(i) = defs.iter().position(|d| d.name == name) else {
                return Err(SpecError::UnknownParam {
                    family: family.name(),
                    param: name.into(),
                    known: defs.iter().map(|d| d.name).collect::<Vec<_>>().join(", "),
                });
            };
            if seen[i] {
                return Err(SpecError::DuplicateParam {
                    family: family.name(),
                    param: name.into(),
                });
            }
            seen[i] = true;
            if !defs[i].kind.accepts(value) {
                return Err(SpecError::BadValue {
                    family: family.name(),
                    param: defs[i].name,
                    value,
                    expected: defs[i].kind.expected(),
                });
            }
            values[i] = value;
        }
        Ok(PlannerSpec {
            family,
            config: None,
            values,
        })
    }

    /// Tags the spec with its configuration index (1..10 in Table 11).
    pub fn with_config(mut self, config: u32) -> PlannerSpec {
        self.config = Some(config);
        self
    }

    pub fn family(&self) -> Family {
        self.family
    }

    /// OMPL's class name.
    pub fn name(&self) -> &'static str {
        self.family.name()
    }

    pub fn config(&self) -> Option<u32> {
        self.config
    }

    /// Every parameter with its value, in the family's declared order.
    pub fn params(&self) -> Vec<(&'static str, f64)> {
        self.family
            .params()
            .iter()
            .zip(&self.values)
            .map(|(d, &v)| (d.name, v))
            .collect()
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.family
            .params()
            .iter()
            .position(|d| d.name == name)
            .map(|i| self.values[i])
    }

    fn v(&self, name: &str) -> f64 {
        self.get(name).unwrap_or(f64::NAN)
    }

    /// `RRTstar{range=2000, rewire_factor=1, ...}`: family and every parameter.
    pub fn label(&self) -> String {
        let inner: Vec<String> = self
            .params()
            .iter()
            .map(|(n, v)| format!("{n}={v}"))
            .collect();
        format!("{}{{{}}}", self.name(), inner.join(", "))
    }

    /// Runs the planner with the default nearest-neighbour structure (the kd-tree).
    pub fn solve<const D: usize, V>(
        &self,
        space: &RealVectorSpace<D>,
        checker: &V,
        problem: &Problem<D>,
        opts: &SolveOptions,
        rng: &mut Rng,
    ) -> Result<SolveResult<D>, PlanError>
    where
        V: StateValidityChecker<D> + ?Sized,
    {
        self.solve_with::<D, V, nn::KdTree<D>>(space, checker, problem, opts, rng)
    }

    /// Runs the planner with the nearest-neighbour structure `N`.
    pub fn solve_with<const D: usize, V, N>(
        &self,
        space: &RealVectorSpace<D>,
        checker: &V,
        problem: &Problem<D>,
        opts: &SolveOptions,
        rng: &mut Rng,
    ) -> Result<SolveResult<D>, PlanError>
    where
        V: StateValidityChecker<D> + ?Sized,
        N: NearestNeighbors<D> + Default,
    {
        let problem = Problem::new(problem.start, problem.goal)?;
        let mut si = SpaceInformation::new(*space, checker, opts)?;
        let e = opts.record_edges;
        let flag = |name: &str| self.v(name) == 1.0;
        let star = |sampler| rrt_star::RrtStarParams {
            range: self.v("range"),
            goal_bias: self.v("goal_bias"),
            rewire_factor: self.v("rewire_factor"),
            use_k_nearest: flag("use_k_nearest"),
            sampler,
        };
        let result = match self.family {
            Family::Rrt => {
                let p = rrt::RrtParams {
                    range: self.v("range"),
                    goal_bias: self.v("goal_bias"),
                };
                rrt::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::RrtConnect => {
                let p = rrt_connect::RrtConnectParams {
                    range: self.v("range"),
                };
                rrt_connect::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::Est => {
                let p = est::EstParams {
                    range: self.v("range"),
                    goal_bias: self.v("goal_bias"),
                };
                est::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::Trrt => {
                let p = trrt::TrrtParams {
                    range: self.v("range"),
                    goal_bias: self.v("goal_bias"),
                    init_temperature: self.v("init_temperature"),
                    frontier_node_ratio: self.v("frontier_node_ratio"),
                    frontier_threshold: self.v("frontier_threshold"),
                    temp_change_factor: self.v("temp_change_factor"),
                    cost_threshold: self.v("cost_threshold"),
                    path_length_weight: self.v("path_length_weight"),
                };
                trrt::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::LbtRrt => {
                let p = lbt_rrt::LbtRrtParams {
                    range: self.v("range"),
                    goal_bias: self.v("goal_bias"),
                    epsilon: self.v("epsilon"),
                };
                lbt_rrt::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::RrtStar => {
                let p = star(rrt_star::RrtStarSampler::Uniform);
                rrt_star::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::InformedRrtStar => {
                let p = star(rrt_star::RrtStarSampler::Informed {
                    prune_threshold: self.v("prune_threshold"),
                });
                rrt_star::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::RrtStarTunnel => {
                let p = star(rrt_star::RrtStarSampler::Tunnel {
                    half_width: self.v("tunnel_half_width"),
                });
                rrt_star::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::RrtStarObstacle => {
                let p = star(rrt_star::RrtStarSampler::Obstacle {
                    threshold: self.v("obstacle_threshold"),
                });
                rrt_star::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
            Family::BitStar => {
                let p = bit_star::BitStarParams {
                    samples_per_batch: self.v("samples_per_batch") as u64,
                    rewire_factor: self.v("rewire_factor"),
                    use_k_nearest: flag("use_k_nearest"),
                    prune_fraction: self.v("prune_threshold_as_fractional_cost_change"),
                    use_graph_pruning: flag("use_graph_pruning"),
                };
                bit_star::solve::<D, V, N>(&mut si, &problem, &p, rng, e)
            }
        };
        Ok(result)
    }
}

/// The ranges of the RRT* family (and LBT-RRT) in Table 11.
const STAR_RANGES: [f64; 10] = [
    2000.0, 200.0, 200.0, 200.0, 1000.0, 1000.0, 1000.0, 2000.0, 2000.0, 2000.0,
];
/// The rewire factors of RRT*, RRT* Tunnel, RRT* Obstacle and BIT* in Table 11.
const STAR_REWIRE: [f64; 10] = [1.0, 1.0, 3.0, 10.0, 1.0, 3.0, 10.0, 1.0, 3.0, 10.0];

/// The 100 planners of the paper's Table 11, family by family (in [`Family::ALL`] order),
/// configurations 1..10 within each: entry `10 * f + (c - 1)` is family `f`, config `c`.
/// Parameters the table does not set keep OMPL's defaults (see [`Family::params`]); in
/// particular Informed RRT*'s range is OMPL's default, 20% of the space's diagonal.
pub fn table11() -> Vec<PlannerSpec> {
    let mut out = Vec::with_capacity(100);
    let ranges: [f64; 10] = std::array::from_fn(|i| 200.0 * (i + 1) as f64);
    let mut push = |f: Family, c: usize, params: &[(&str, f64)]| {
        // The table's values are all valid; a failure here would be a typo caught by tests.
        if let Ok(s) = PlannerSpec::from_family(f, params) {
            out.push(s.with_config(c as u32 + 1));
        }
    };
    for (c, &range) in ranges.iter().enumerate() {
        push(Family::Rrt, c, &[("range", range)]);
    }
    for (c, &range) in ranges.iter().enumerate() {
        push(Family::RrtConnect, c, &[("range", range)]);
    }
    for (c, &range) in ranges.iter().enumerate() {
        push(Family::Est, c, &[("range", range)]);
    }
    let trrt_range = [
        200.0, 2000.0, 200.0, 200.0, 200.0, 200.0, 2000.0, 2000.0, 2000.0, 2000.0,
    ];
    let trrt_t = [2.0, 2.0, 0.1, 0.1, 10.0, 10.0, 0.1, 0.1, 10.0, 10.0];
    let trrt_rho = [0.1, 0.1, 0.01, 1.0, 0.01, 1.0, 0.01, 1.0, 0.01, 0.01];
    for c in 0..10 {
        push(
            Family::Trrt,
            c,
            // The path-length cost map (see `trrt`): Table 11 varies the temperature,
            // which only matters when motions have a cost; the paper's cost is length.
            &[
                ("range", trrt_range[c]),
                ("init_temperature", trrt_t[c]),
                ("frontier_node_ratio", trrt_rho[c]),
                ("path_length_weight", 1.0),
            ],
        );
    }
    let lbt_eps = [0.4, 0.005, 0.05, 0.5, 0.005, 0.05, 0.5, 0.005, 0.05, 0.5];
    for c in 0..10 {
        push(
            Family::LbtRrt,
            c,
            &[("range", STAR_RANGES[c]), ("epsilon", lbt_eps[c])],
        );
    }
    for c in 0..10 {
        push(
            Family::RrtStar,
            c,
            &[("range", STAR_RANGES[c]), ("rewire_factor", STAR_REWIRE[c])],
        );
    }
    for c in 0..10 {
        push(
            Family::InformedRrtStar,
            c,
            &[("rewire_factor", (c + 1) as f64)],
        );
    }
    let tunnel = [
        200.0, 200.0, 50.0, 500.0, 50.0, 500.0, 50.0, 500.0, 50.0, 500.0,
    ];
    for c in 0..10 {
        push(
            Family::RrtStarTunnel,
            c,
            &[
                ("range", STAR_RANGES[c]),
                ("rewire_factor", STAR_REWIRE[c]),
                ("tunnel_half_width", tunnel[c]),
            ],
        );
    }
    let threshold = [55.0, 55.0, 30.0, 90.0, 30.0, 90.0, 30.0, 90.0, 30.0, 90.0];
    for c in 0..10 {
        push(
            Family::RrtStarObstacle,
            c,
            &[
                ("range", STAR_RANGES[c]),
                ("rewire_factor", STAR_REWIRE[c]),
                ("obstacle_threshold", threshold[c]),
            ],
        );
    }
    let batch = [
        4000.0, 100.0, 100.0, 100.0, 1000.0, 1000.0, 1000.0, 8000.0, 8000.0, 8000.0,
    ];
    for c in 0..10 {
        push(
            Family::BitStar,
            c,
            &[
                ("samples_per_batch", batch[c]),
                ("rewire_factor", STAR_REWIRE[c]),
            ],
        );
    }
    out
}
