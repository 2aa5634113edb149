//! Case study D (paper section 8): predicting a list of sampling-based planners for a
//! 2D point robot among discs.
//!
//! Why it is shaped this way: the domain is thin glue over library code that knows
//! nothing of the pipeline: `planning::discs2d` (the world, its collision checks and
//! its exact shortest path), `planning::sbp` (the ten planner families after OMPL, and
//! Table 11), `features::raster` and `features::hog` (phi). The submodules hold the
//! case-study specifics: [`env`](mod@env) (p(x)), [`calibration`] (the default work budget),
//! the rendering of phi, and the report's figure.
//!
//! Stages and tables:
//! - sample: `env_id u32, split str, radius f64, n_discs u32, discs list<f64>` (the
//!   discs as `x, y, r` triples, the radius-7 disc at the centre last), enough for the
//!   costs and features stages to rebuild each world. Randomness:
//!   `Rng::derive(seed, "sample", [env_id])` (see [`env`](mod@env)).
//! - library: `element_id u32, name str, family str, config u32, calibrated_checks i64`,
//!   then one `f64` column per planner parameter under OMPL's name (NaN where the family
//!   has no such parameter). `library.planners` absent: the 100 planners of Table 11
//!   (`config` 1..10); given: the user's list (`config` 0).
//! - costs: `env_id u32, element_id u32, cost f64, solved bool, length f64, checks i64,
//!   first_solution_checks i64, iterations i64` (plus `time_s f64` with a wall-clock
//!   budget), env-major. Planner randomness: `Rng::derive(seed, "costs", [env_id,
//!   element_id])`; parallel over (environment, planner) pairs, identical with any
//!   thread count.
//! - features: `env_id u32, phi f64[1764]` (with the default params).
//!
//! The cost (*decision*, documented in [`CostParams`]): the best path's length `len`,
//! mapped affinely to `[0, 20]` by `20 (len - 2000) / (4000 - 2000)` and clamped, 20
//! when no path was found. 2000 is the straight line from start to goal, a lower bound
//! on every path; 4000, twice it, is where a path becomes as bad as none.

pub mod calibration;
pub mod env;
mod figure;
mod render;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::domains::{Domain, DomainError, ParamError, Params, Progress, Sizes};
use crate::planning::discs2d::DiscWorld;
use crate::planning::sbp::{table11, Budget, Family, PlannerSpec, SolveOptions, SolveResult};
use crate::rng::Rng;
use crate::table::{Column, Table};

pub use env::{sample_env, EnvParams};

/// The domain (config name `planners`).
pub struct Planners;

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
    /// The range `[lo, hi]` of the per-environment disc radius (paper: [10, 150]).
    pub radius: [f64; 2],
    /// Discs per unit area, the Poisson intensity (paper: 1e-5, mean 40 discs).
    pub intensity: f64,
}

impl Default for SampleParams {
    fn default() -> Self {
        let e = EnvParams::default();
        Self {
            n_train: 579,
            n_validation: 166,
            n_test: 82,
            radius: e.radius,
            intensity: e.intensity,
        }
    }
}

impl SampleParams {
    pub fn sizes(&self) -> Sizes {
        Sizes {
            n_train: self.n_train,
            n_validation: self.n_validation,
            n_test: self.n_test,
        }
    }

    pub fn env(&self) -> EnvParams {
        EnvParams {
            radius: self.radius,
            intensity: self.intensity,
        }
    }
}

impl Params for SampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.sizes().validate()?;
        self.env().validate().map_err(|e| match e {
            env::EnvError::Radius(_) => ParamError::new("radius", e.to_string()),
            _ => ParamError::new("intensity", e.to_string()),
        })
    }
}

/// One planner of a user's library: a family (OMPL's class name or the paper's) and
/// parameters under OMPL's names; unnamed ones take OMPL's defaults.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlannerEntry {
    pub family: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// The checks this planner gets under `costs.budget: calibrated` (default: its
    /// family's median in OMPL's 0.05 s, see [`calibration`]).
    #[serde(default)]
    pub calibrated_checks: Option<u64>,
}

impl PlannerEntry {
    fn spec(&self) -> Result<PlannerSpec, String> {
        let params: Vec<(&str, f64)> = self.params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        PlannerSpec::new(&self.family, &params).map_err(|e| e.to_string())
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct LibraryParams {
    /// The planners; absent: the 100 of Table 11.
    pub planners: Option<Vec<PlannerEntry>>,
}

impl Params for LibraryParams {
    fn validate(&self) -> Result<(), ParamError> {
        let Some(list) = &self.planners else {
            return Ok(());
        };
        if list.is_empty() {
            return Err(ParamError::new(
                "planners",
                "must name at least one planner",
            ));
        }
        for (i, entry) in list.iter().enumerate() {
            entry
                .spec()
                .map_err(|e| ParamError::new("planners", format!("item {}: {e}", i + 1)))?;
            if entry.calibrated_checks == Some(0) {
                return Err(ParamError::new(
                    "planners",
                    format!("item {}: calibrated_checks must be at least 1", i + 1),
                ));
            }
        }
        Ok(())
    }
}

impl LibraryParams {
    /// The planners with the checks each gets under a calibrated budget.
    pub fn planners(&self) -> Result<Vec<(PlannerSpec, u64)>, DomainError> {
        match &self.planners {
            None => Ok(table11()
                .into_iter()
                .map(|s| {
                    let c = calibration::checks_in_50ms(s.family(), s.config().unwrap_or(1));
                    (s, c)
                })
                .collect()),
            Some(list) => list
                .iter()
                .map(|e| {
                    let spec = e
                        .spec()
                        .map_err(|m| DomainError::Param(ParamError::new("planners", m)))?;
                    let c = e
                        .calibrated_checks
                        .unwrap_or_else(|| calibration::family_median(spec.family()));
                    Ok((spec, c))
                })
                .collect(),
        }
    }
}

crate::named_enum! {
    /// What bounds each planner's run.
    pub enum BudgetKind: "budget" {
        /// Each planner gets the state checks OMPL's C++ version does in 0.05 s
        /// (the library's `calibrated_checks`), times `costs.budget_scale`.
        Calibrated = "calibrated",
        /// Every planner gets `costs.checks` state checks.
        Checks = "checks",
        /// Every planner runs for `costs.wall_time_s` seconds: the paper's setting, but
        /// the costs then depend on the machine and its load (not reproducible).
        WallTime = "wall_time",
    }
}

/// Costs: the length of the best path each planner finds within its budget.
///
/// The budget (*decision*): the paper gives each planner 0.05 s of wall time. lp's
/// default is a deterministic work budget, counted as OMPL counts it (every call of the
/// validity checker, including each state a motion validator tests at `resolution`),
/// calibrated per planner to the checks OMPL's C++ planners do in 0.05 s on this
/// machine ([`calibration`]). `resolution` is OMPL's state validity checking resolution
/// as a fraction of the space's diagonal: OMPL's default 0.01 (28 units) steps over the
/// radius-7 disc at the centre; 0.001 (2.8 units) does not.
///
/// The cost: `cost_max * clamp((len - length_best) / (length_worst - length_best), 0, 1)`
/// for a path of length `len`, `cost_max` when none was found.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CostParams {
    pub budget: BudgetKind,
    /// The checks of every planner with `budget: checks`.
    pub checks: u64,
    /// Multiplies the calibrated budgets (a reduced config may spend less).
    pub budget_scale: f64,
    /// Seconds per planner with `budget: wall_time` (the paper's 0.05).
    pub wall_time_s: f64,
    /// Motion-validation resolution, a fraction of the space's diagonal.
    pub resolution: f64,
    /// The path length that costs 0 (the straight line from start to goal).
    pub length_best: f64,
    /// The path length that costs `cost_max`, as much as finding no path.
    pub length_worst: f64,
    /// The cost of no path (the paper: 20).
    pub cost_max: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            budget: BudgetKind::Calibrated,
            checks: 200_000,
            budget_scale: 1.0,
            wall_time_s: 0.05,
            resolution: crate::planning::sbp::DEFAULT_RESOLUTION,
            length_best: 2000.0,
            length_worst: 4000.0,
            cost_max: 20.0,
        }
    }
}

fn positive(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be a finite value > 0, got {v}"),
        ))
    }
}

impl Params for CostParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.checks == 0 {
            return Err(ParamError::new("checks", "must be at least 1 state check"));
        }
        positive("budget_scale", self.budget_scale)?;
        positive("wall_time_s", self.wall_time_s)?;
        if !(self.resolution > 0.0 && self.resolution <= 0.1) {
            return Err(ParamError::new(
                "resolution",
                format!(
                    "must be in (0, 0.1] (a fraction of the diagonal), got {}",
                    self.resolution
                ),
            ));
        }
        if !(self.length_best.is_finite() && self.length_best >= 0.0) {
            return Err(ParamError::new(
                "length_best",
                format!("must be a finite length >= 0, got {}", self.length_best),
            ));
        }
        if !(self.length_worst.is_finite() && self.length_worst > self.length_best) {
            return Err(ParamError::new(
                "length_worst",
                format!(
                    "must be finite and above costs.length_best ({}), got {}",
                    self.length_best, self.length_worst
                ),
            ));
        }
        positive("cost_max", self.cost_max)
    }
}

impl CostParams {
    /// The solve options of one planner whose calibrated budget is `calibrated`.
    pub fn options(&self, calibrated: u64, record_edges: bool) -> SolveOptions {
        let budget = match self.budget {
            BudgetKind::Calibrated => {
                Budget::Checks(((calibrated as f64 * self.budget_scale).round() as u64).max(1))
            }
            BudgetKind::Checks => Budget::Checks(self.checks),
            BudgetKind::WallTime => Budget::WallClock(self.wall_time_s),
        };
        SolveOptions {
            budget,
            resolution: self.resolution,
            record_edges,
        }
    }

    /// The cost of a solve (see [`CostParams`]).
    pub fn price(&self, r: &SolveResult<2>) -> f64 {
        if !r.solved || !r.length.is_finite() {
            return self.cost_max;
        }
        let t = (r.length - self.length_best) / (self.length_worst - self.length_best);
        self.cost_max * t.clamp(0.0, 1.0)
    }
}

/// Features: the HoG of the rendered environment.
///
/// *Decision* on the image: the paper says "1 pixel maps to 5 units" and "440 x 440
/// pixels"; at 5 units a pixel, 440 pixels cover 2200 units, so the image is the square
/// `[0, 2000]^2` with a margin of 100 units on every side (discs near the border show
/// whole), at `px_per_unit = 0.2`. Cells of 50 x 50 pixels, blocks of 2 x 2 cells with a
/// stride of one cell, 9 unsigned orientation bins, L2-Hys: 7 x 7 blocks x 36 = 1764
/// values.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    pub px_per_unit: f64,
    /// World units around the square in the image.
    pub margin: f64,
    /// Cell side in pixels.
    pub cell: usize,
    /// Cells per block side.
    pub block: usize,
    pub bins: usize,
}

impl Default for FeatureParams {
    fn default() -> Self {
        Self {
            px_per_unit: 0.2,
            margin: 100.0,
            cell: 50,
            block: 2,
            bins: 9,
        }
    }
}

impl Params for FeatureParams {
    fn validate(&self) -> Result<(), ParamError> {
        positive("px_per_unit", self.px_per_unit)?;
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(ParamError::new(
                "margin",
                format!("must be a finite value >= 0, got {}", self.margin),
            ));
        }
        for (key, v) in [
            ("cell", self.cell),
            ("block", self.block),
            ("bins", self.bins),
        ] {
            if v == 0 {
                return Err(ParamError::new(key, "must be at least 1"));
            }
        }
        render::dim(self).map(|_| ()).map_err(|e| match e {
            DomainError::Param(p) => p,
            other => ParamError::whole(other.to_string()),
        })
    }
}

fn check<P: Params>(p: &P) -> Result<(), DomainError> {
    p.validate().map_err(DomainError::Param)
}

/// The worlds of a sample table, in row order.
pub fn worlds_from_table(envs: &Table) -> Result<Vec<(u32, DiscWorld)>, DomainError> {
    let ids = envs.u32("env_id")?;
    (0..envs.n_rows())
        .map(|r| {
            let flat = envs.f64_row("discs", r)?;
            if flat.len() % 3 != 0 {
                return Err(DomainError::Data(format!(
                    "env {}: `discs` has {} values, not x, y, r triples",
                    ids[r],
                    flat.len()
                )));
            }
            let discs = flat.chunks_exact(3).map(|d| [d[0], d[1], d[2]]).collect();
            let w = DiscWorld::case_d(discs)
                .map_err(|e| DomainError::Data(format!("env {}: {e}", ids[r])))?;
            Ok((ids[r], w))
        })
        .collect()
}

/// The union of the parameter names of every family, in a fixed order: the library
/// table's parameter columns.
fn param_columns() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = Vec::new();
    for f in Family::ALL {
        for d in f.params() {
            if !names.contains(&d.name) {
                names.push(d.name);
            }
        }
    }
    names
}

/// The planners of a library table, with their calibrated checks.
pub fn planners_from_table(library: &Table) -> Result<Vec<(PlannerSpec, u64)>, DomainError> {
    let families = library.str("family")?;
    let configs = library.u32("config")?;
    let checks = library.i64("calibrated_checks")?;
    let columns = param_columns();
    let mut values: Vec<&[f64]> = Vec::new();
    for name in &columns {
        values.push(library.f64(name)?);
    }
    (0..library.n_rows())
        .map(|r| {
            let family = Family::from_name(&families[r]).ok_or_else(|| {
                DomainError::Data(format!("library row {r}: unknown family {:?}", families[r]))
            })?;
            let params: Vec<(&str, f64)> = family
                .params()
                .iter()
                .map(|d| {
                    let i = columns.iter().position(|c| *c == d.name).unwrap_or(0);
                    (d.name, values[i][r])
                })
                .collect();
            let mut spec = PlannerSpec::from_family(family, &params)
                .map_err(|e| DomainError::Data(format!("library row {r}: {e}")))?;
            if configs[r] > 0 {
                spec = spec.with_config(configs[r]);
            }
            Ok((spec, checks[r].max(1) as u64))
        })
        .collect()
}

/// A planner's display name: the paper's family name and its Table 11 configuration.
pub fn planner_name(spec: &PlannerSpec) -> String {
    match spec.config() {
        Some(c) => format!("{}-{c}", spec.family().paper_name()),
        None => spec.label(),
    }
}

/// Runs one planner on one world as the costs stage does.
#[allow(clippy::too_many_arguments)]
pub fn plan(
    world: &DiscWorld,
    spec: &PlannerSpec,
    calibrated: u64,
    p: &CostParams,
    seed: u64,
    env_id: u32,
    element_id: u32,
    record_edges: bool,
) -> Result<SolveResult<2>, DomainError> {
    let mut rng = Rng::derive(seed, "costs", &[env_id as u64, element_id as u64]);
    spec.solve(
        &world.space(),
        world,
        &world.problem(),
        &p.options(calibrated, record_edges),
        &mut rng,
    )
    .map_err(|e| DomainError::Data(format!("env {env_id}, planner {element_id}: {e}")))
}

impl Domain for Planners {
    type SampleParams = SampleParams;
    type LibraryParams = LibraryParams;
    type CostParams = CostParams;
    type FeatureParams = FeatureParams;

    fn name(&self) -> &'static str {
        "planners"
    }

    fn version(&self, stage: &str) -> u32 {
        match stage {
            // 2: EST's goal bias is OMPL 1.5.2's default, 0.5.
            "costs" => 2,
            _ => 1,
        }
    }

    fn library_size(&self, p: &LibraryParams) -> Option<usize> {
        Some(p.planners.as_ref().map_or(100, Vec::len))
    }

    fn reproducible(&self, p: &CostParams) -> Result<(), String> {
        match p.budget {
            BudgetKind::WallTime => Err(format!(
                "costs.budget is wall_time ({} s a planner): the costs depend on the machine \
                 and its load, and differ from run to run",
                p.wall_time_s
            )),
            _ => Ok(()),
        }
    }

    fn sample(&self, p: &SampleParams, seed: u64) -> Result<Table, DomainError> {
        check(p)?;
        let sizes = p.sizes();
        let n = sizes.total();
        let env = p.env();
        let worlds: Vec<DiscWorld> = (0..n as u64)
            .into_par_iter()
            .map(|id| {
                sample_env(seed, id, &env).map_err(|e| DomainError::Data(format!("env {id}: {e}")))
            })
            .collect::<Result<_, _>>()?;
        let radius: Vec<f64> = worlds
            .iter()
            .map(|w| w.discs().first().map_or(0.0, |d| d[2]))
            .collect();
        let counts: Vec<u32> = worlds.iter().map(|w| w.discs().len() as u32).collect();
        let discs = Column::f64_list(
            worlds
                .iter()
                .map(|w| w.discs().iter().flatten().copied().collect::<Vec<f64>>()),
        );
        Ok(Table::new()
            .with("env_id", Column::U32((0..n as u32).collect()))?
            .with("split", Column::Str(sizes.labels()))?
            .with("radius", Column::F64(radius))?
            .with("n_discs", Column::U32(counts))?
            .with("discs", discs)?)
    }

    /// `discs`: every disc of the environment as `[x, y, r]` (or the sample table's flat
    /// `[x0, y0, r0, ...]`; the fixed disc at the centre is one of them, as in the sample
    /// table), in the 2000 x 2000 square of case D. `radius` and `n_discs` (the sample
    /// table's summary columns) are accepted and recomputed from `discs`.
    fn env_table(
        &self,
        _p: &SampleParams,
        _library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let (mut ids, mut radius, mut counts, mut lists) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in envs {
            r.check_fields(&["discs", "radius", "n_discs"])?;
            r.opt_f64("radius")?;
            r.opt_u32("n_discs")?;
            let discs = r.tuples::<3>("discs", "x, y, r")?;
            if let Some(d) = discs.iter().find(|d| d[2] <= 0.0) {
                return Err(r.error("discs", format!("disc {d:?} has a radius <= 0")));
            }
            DiscWorld::case_d(discs.clone()).map_err(|e| r.error("discs", e))?;
            ids.push(r.id());
            radius.push(discs.first().map_or(0.0, |d| d[2]));
            counts.push(discs.len() as u32);
            lists.push(discs.into_iter().flatten().collect::<Vec<f64>>());
        }
        Ok(Table::new()
            .with("env_id", Column::U32(ids))?
            .with("radius", Column::F64(radius))?
            .with("n_discs", Column::U32(counts))?
            .with("discs", Column::f64_list(lists))?)
    }

    fn library(
        &self,
        p: &LibraryParams,
        _seed: u64,
        _envs: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let planners = p.planners()?;
        let l = planners.len();
        let columns = param_columns();
        let mut t = Table::new()
            .with("element_id", Column::U32((0..l as u32).collect()))?
            .with(
                "name",
                Column::Str(planners.iter().map(|(s, _)| planner_name(s)).collect()),
            )?
            .with(
                "family",
                Column::Str(planners.iter().map(|(s, _)| s.name().to_string()).collect()),
            )?
            .with(
                "config",
                Column::U32(
                    planners
                        .iter()
                        .map(|(s, _)| s.config().unwrap_or(0))
                        .collect(),
                ),
            )?
            .with(
                "calibrated_checks",
                Column::I64(planners.iter().map(|(_, c)| *c as i64).collect()),
            )?;
        for name in columns {
            t.push(
                name,
                Column::F64(
                    planners
                        .iter()
                        .map(|(s, _)| s.get(name).unwrap_or(f64::NAN))
                        .collect(),
                ),
            )?;
        }
        Ok(t)
    }

    fn costs(
        &self,
        p: &CostParams,
        seed: u64,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let worlds = worlds_from_table(envs)?;
        let planners = planners_from_table(library)?;
        let l = planners.len();
        let n = worlds.len() * l;
        progress.set_total(n as u64);
        // One task per (environment, planner): plans differ in cost by orders of
        // magnitude, so pairs balance the threads better than environments.
        let results: Vec<Result<SolveResult<2>, DomainError>> = (0..n)
            .into_par_iter()
            .map(|k| {
                let (world_id, world) = &worlds[k / l];
                let (spec, calibrated) = &planners[k % l];
                let r = plan(
                    world,
                    spec,
                    *calibrated,
                    p,
                    seed,
                    *world_id,
                    (k % l) as u32,
                    false,
                );
                progress.inc(1);
                r
            })
            .collect();
        let mut cols = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for (k, r) in results.into_iter().enumerate() {
            let r = r?;
            cols.0.push(worlds[k / l].0);
            cols.1.push((k % l) as u32);
            cols.2.push(p.price(&r));
            cols.3.push(r.solved);
            cols.4.push(if r.solved { r.length } else { f64::NAN });
            cols.5.push(r.checks as i64);
            cols.6
                .push(r.first_solution_checks.map_or(-1, |c| c as i64));
            cols.7.push(r.iterations as i64);
            cols.8.push(r.time_s);
        }
        let mut t = Table::new()
            .with("env_id", Column::U32(cols.0))?
            .with("element_id", Column::U32(cols.1))?
            .with("cost", Column::F64(cols.2))?
            .with("solved", Column::Bool(cols.3))?
            .with("length", Column::F64(cols.4))?
            .with("checks", Column::I64(cols.5))?
            .with("first_solution_checks", Column::I64(cols.6))?
            .with("iterations", Column::I64(cols.7))?;
        // Timings would make the bytes differ from run to run: only a wall-clock
        // budget, whose costs depend on time anyway, records them.
        if p.budget == BudgetKind::WallTime {
            t.push("time_s", Column::F64(cols.8))?;
        }
        Ok(t)
    }

    fn features(
        &self,
        p: &FeatureParams,
        envs: &Table,
        _library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let worlds = worlds_from_table(envs)?;
        let d = render::dim(p)?;
        progress.set_total(worlds.len() as u64);
        let rows: Vec<Result<Vec<f64>, DomainError>> = worlds
            .par_iter()
            .map(|(_, w)| {
                let phi = render::phi(w, p)?;
                progress.inc(1);
                Ok(phi)
            })
            .collect();
        let mut values = Vec::with_capacity(worlds.len() * d);
        for r in rows {
            values.extend(r?);
        }
        Ok(Table::new()
            .with(
                "env_id",
                Column::U32(worlds.iter().map(|(id, _)| *id).collect()),
            )?
            .with("phi", Column::F64Fixed { width: d, values })?)
    }

    fn figure(
        &self,
        p: &CostParams,
        envs: &Table,
        library: &Table,
        env_row: usize,
        elements: &[u32],
        seed: u64,
    ) -> Option<Result<crate::plot::Canvas, DomainError>> {
        Some(figure::draw(p, envs, library, env_row, elements, seed))
    }
}
