//! Case study C (paper section 7): predicting a list of heuristics for MHA* on
//! a 4-link planar arm.
//!
//! Why it is shaped this way: the domain is thin glue over library code that
//! knows nothing of the pipeline: `planning::arm2d` (kinematics, collision, the
//! lattice graph), `planning::mha_star` (the search), `features::raster` and
//! `features::hog` (phi). The submodules hold the case-study specifics:
//! [`env`](mod@env) (environments and elements as structs, from their tables), [`cost`]
//! (h_0, equation 26, the cost formula, [`plan`] for figures) and
//! [`features`] (render and HoG).
//!
//! Stages and tables:
//! - sample: `env_id u32, split str, x_upper f64, x_lower f64` (block centres,
//!   each uniform in `sample.x_range`), then `y_upper, y_lower, block_width,
//!   block_height f64` so that the costs and features stages can rebuild the
//!   scene from the table alone. Randomness: `Rng::derive(seed, "sample", [env_id])`.
//! - library: `element_id u32, name str, attractor f64[3], has_heuristic bool`.
//!   Element 0 is `no_heuristic` (MHA* reduces to weighted A*; attractor NaN)
//!   when `library.include_no_heuristic`, then `attractor_{a}` for
//!   `a = 0..n_attractors` with joints 1..3 uniform in (-pi, pi) from
//!   `Rng::derive(seed, "library", [a])`, so attractor `a` is the same with or
//!   without the extra element.
//! - costs: `env_id u32, element_id u32, cost f64, expansions u32, solved bool,
//!   saturated bool, path_steps u32, anchor_expansions u32,
//!   inadmissible_expansions u32`, env-major. Deterministic (no randomness),
//!   parallel over environments, identical with any thread count.
//! - features: `env_id u32, phi f64[1620]` (with the default params).
//!
//! Search parameters (`costs.w1`, `costs.w2`): the paper does not give them.
//! The defaults are w1 = 2 and w2 = 2, values of the range the MHA* papers
//! use; see [`CostParams`] for why the cost matrix they give is not degenerate.
//! The lattice's moves (`costs.connectivity`): one joint one step at a time by
//! default, every joint at once as an option; see [`CostParams`] for why.
//! The costs stage is at version 2 since that default changed its output.

pub mod cost;
pub mod env;
pub mod features;
pub mod figure;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::domains::{Domain, DomainError, ParamError, Params, Progress, Sizes};
use crate::planning::mha_star::MhaStar;
use crate::rng::Rng;
use crate::table::{Column, Table};

pub use crate::planning::arm2d::{link_points, Connectivity, Rect};
pub use cost::{attractor_heuristic, plan, CostModel, CostRecord, Plan};
pub use env::{elements_from_table, envs_from_table, ArmEnv, Element, BOUNDS};

/// The domain (config name `heuristics`).
pub struct Heuristics;

fn finite(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(key, format!("must be finite, got {v}")))
    }
}

fn positive(key: &str, v: f64) -> Result<(), ParamError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be a finite value > 0, got {v}"),
        ))
    }
}

#[derive(Serialize, Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
    /// Block width (x extent).
    pub block_width: f64,
    /// Block height (y extent).
    pub block_height: f64,
    /// Centre y of the upper block.
    pub y_upper: f64,
    /// Centre y of the lower block.
    pub y_lower: f64,
    /// Range of each block's centre x.
    pub x_range: [f64; 2],
}

impl Default for SampleParams {
    fn default() -> Self {
        Self {
            n_train: 675,
            n_validation: 193,
            n_test: 96,
            block_width: 0.075,
            block_height: 0.2,
            y_upper: 0.15,
            y_lower: -0.15,
            x_range: [-0.225, 0.225],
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
}

impl Params for SampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.sizes().validate()?;
        positive("block_width", self.block_width)?;
        positive("block_height", self.block_height)?;
        finite("y_upper", self.y_upper)?;
        finite("y_lower", self.y_lower)?;
        let [lo, hi] = self.x_range;
        if !lo.is_finite() || !hi.is_finite() || lo > hi {
            return Err(ParamError::new(
                "x_range",
                format!("must be two finite values [lo, hi] with lo <= hi, got [{lo}, {hi}]"),
            ));
        }
        Ok(())
    }
}

#[derive(Serialize, Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct LibraryParams {
    pub n_attractors: usize,
    /// Adds element 0, "no heuristic" (weighted A*).
    pub include_no_heuristic: bool,
}

impl Default for LibraryParams {
    fn default() -> Self {
        Self {
            n_attractors: 99,
            include_no_heuristic: true,
        }
    }
}

impl Params for LibraryParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.n_attractors == 0 && !self.include_no_heuristic {
            return Err(ParamError::new(
                "n_attractors",
                "must be at least 1 when library.include_no_heuristic is false",
            ));
        }
        if self.n_attractors > MAX_ATTRACTORS {
            return Err(ParamError::new(
                "n_attractors",
                format!(
                    "must be at most {MAX_ATTRACTORS}, got {}",
                    self.n_attractors
                ),
            ));
        }
        Ok(())
    }
}

/// Costs: MHA* (anchor key `g + w1 h_0`, inadmissible key `g + w1 h_i`,
/// inadmissible queue used while its min key <= `w2` times the anchor's) on
/// the joint lattice, with the moves of `connectivity`.
///
/// Why `connectivity: one_joint` (*decision*, issue 11): the paper says each
/// state "has a connectivity of 2^4". Read literally, that is 16 moves, every
/// joint one step up or down at once (`all_joints`); but every such move flips
/// every joint's parity, so only the start's parity class, 2592 of the 12^4
/// states, is reachable. The other reading is one joint one step up or down
/// (`one_joint`: 2 x 4 = 8 moves, "2^4" for "2 x 4"), which reaches every
/// state and is how SBPL's planar arm (`EnvironmentROBARM::GetSuccs`, the
/// library the authors' MHA* comes from) generates successors. The sets of 16
/// moves that do reach every state are not natural readings of "2^4" (one
/// joint by 1 or 2 steps either way; every subset of the joints stepping up,
/// which is directed and counts the null move), and every joint moving by -1,
/// 0 or +1 reaches every state with 3^4 - 1 = 80 moves, not 16; so lp offers
/// the two readings above.
/// Measured at the paper's size (configs/heuristics.yaml, seed 1, 964
/// environments x 100 elements): with `all_joints` no search reaches the
/// 10,000-expansion cap (solved costs at most 1.71 of 10, median 0.16; 266
/// environments have no path for any element) and the learned single
/// element's test loss is 0.030 / 0.019 (hinge / square), a third to a fifth
/// of the paper's 0.0976 / 0.0933 (Table 10), outside its bootstrap
/// intervals; with `one_joint` 1.2% of the searches stop at the cap, solved
/// costs span 0.04 to 9.99 (median 1.96), 163 environments have no path for
/// any element, and the single element's test loss is 0.135 / 0.178, whose
/// bootstrap intervals contain the paper's values (list of 3: 0.091 / 0.098
/// against the paper's 0.0325 / 0.0360, intervals containing them too). So
/// `one_joint` reproduces the paper's cost scale and is the default;
/// `all_joints` keeps the earlier behaviour (its costs are unchanged).
///
/// Why w1 = w2 = 2: the paper gives no values; these are in the range the
/// MHA* papers use, and with them the elements really differ. The attractor
/// heuristic is `0.5 e^S` with S up to 3 pi^2, while anchor keys are a few tens
/// (h_0 <= 24 lattice steps with one_joint, 6 with all_joints), so an
/// inadmissible queue only runs while its best states are close to the
/// attractor in joints 1..3, and w2 sets how close. Attractors near a good
/// tuck are then used early and cut the expansions, attractors far from every
/// reachable tuck rarely pass the test (they cost what weighted A* costs), and
/// misleading ones cost more. At the paper's size with `one_joint`: an
/// attractor strictly beats weighted A* in 401 of the 801 solvable
/// environments, the best element is unique in 400, the lowest-id best
/// element takes 17 distinct values; weighted A*'s mean loss is 0.64.
#[derive(Serialize, Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct CostParams {
    /// Expansions at which a search stops (the cost saturates there).
    pub max_expansions: u64,
    /// Cost of `max_expansions` expansions (and of failing).
    pub scale_max: f64,
    /// Heuristic inflation of every queue's key (>= 1).
    pub w1: f64,
    /// How far the inadmissible queue may run ahead of the anchor (>= 1).
    pub w2: f64,
    /// Lattice values per joint (even, 4..=32); the paper uses 12.
    pub lattice_resolution: usize,
    /// The lattice's moves: `all_joints` (every joint one step at once, 16
    /// moves) or `one_joint` (one joint one step, 8 moves).
    pub connectivity: Connectivity,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            max_expansions: 10_000,
            scale_max: 10.0,
            w1: 2.0,
            w2: 2.0,
            lattice_resolution: 12,
            connectivity: Connectivity::OneJoint,
        }
    }
}

impl Params for CostParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.max_expansions == 0 || self.max_expansions > u32::MAX as u64 {
            return Err(ParamError::new(
                "max_expansions",
                format!("must be in 1..=4294967295, got {}", self.max_expansions),
            ));
        }
        positive("scale_max", self.scale_max)?;
        for (key, w) in [("w1", self.w1), ("w2", self.w2)] {
            if !(1.0..f64::INFINITY).contains(&w) {
                return Err(ParamError::new(
                    key,
                    format!("must be a finite value >= 1, got {w}"),
                ));
            }
        }
        let n = self.lattice_resolution;
        if !(4..=32).contains(&n) || !n.is_multiple_of(2) {
            return Err(ParamError::new(
                "lattice_resolution",
                format!("must be an even number in 4..=32, got {n}"),
            ));
        }
        Ok(())
    }
}

/// Features: HoG of the rendered box.
#[derive(Serialize, Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    /// Pixels per world unit (1000: 1 px = 1e-3 units, a 600 x 800 image).
    pub px_per_unit: f64,
    /// Cell height in pixels.
    pub cell_rows: usize,
    /// Cell width in pixels.
    pub cell_cols: usize,
    /// Cells per block side (blocks are `block x block` cells, stride one cell).
    pub block: usize,
    /// Unsigned orientation bins over [0, 180).
    pub bins: usize,
}

impl Default for FeatureParams {
    fn default() -> Self {
        Self {
            px_per_unit: 1000.0,
            cell_rows: 100,
            cell_cols: 75,
            block: 2,
            bins: 9,
        }
    }
}

impl Params for FeatureParams {
    fn validate(&self) -> Result<(), ParamError> {
        positive("px_per_unit", self.px_per_unit)?;
        for (key, v) in [
            ("cell_rows", self.cell_rows),
            ("cell_cols", self.cell_cols),
            ("block", self.block),
            ("bins", self.bins),
        ] {
            if v == 0 {
                return Err(ParamError::new(key, "must be at least 1"));
            }
        }
        let dim = self.dim().map_err(|e| match e {
            DomainError::Param(m) => m,
            other => ParamError::whole(other.to_string()),
        })?;
        if dim > MAX_FEATURE_DIM {
            return Err(ParamError::whole(format!(
                "the HoG has {dim} dimensions (from px_per_unit, cell_rows, cell_cols, block \
                 and bins); at most {MAX_FEATURE_DIM} are allowed (the paper's is 1620)"
            )));
        }
        Ok(())
    }
}

/// Upper bounds far above any useful problem (the paper has 99 attractors and 1620 HoG
/// dimensions), so that a mistyped value fails before the stages allocate for it: the
/// costs table holds `n x L` values and the features `n x d`.
const MAX_ATTRACTORS: usize = 100_000;
const MAX_FEATURE_DIM: usize = 100_000;

fn check<P: Params>(p: &P) -> Result<(), DomainError> {
    p.validate().map_err(DomainError::Param)
}

impl Domain for Heuristics {
    type SampleParams = SampleParams;
    type LibraryParams = LibraryParams;
    type CostParams = CostParams;
    type FeatureParams = FeatureParams;

    fn name(&self) -> &'static str {
        "heuristics"
    }

    /// Costs: 2 since the default `costs.connectivity` became `one_joint`.
    fn version(&self, stage: &str) -> u32 {
        match stage {
            "costs" => 2,
            _ => 1,
        }
    }

    fn library_size(&self, p: &LibraryParams) -> Option<usize> {
        Some(p.n_attractors + p.include_no_heuristic as usize)
    }

    fn sample(&self, p: &SampleParams, seed: u64) -> Result<Table, DomainError> {
        check(p)?;
        let sizes = p.sizes();
        let n = sizes.total();
        let [lo, hi] = p.x_range;
        let mut xu = Vec::with_capacity(n);
        let mut xl = Vec::with_capacity(n);
        for env_id in 0..n {
            let mut rng = Rng::derive(seed, "sample", &[env_id as u64]);
            xu.push(rng.range(lo, hi));
            xl.push(rng.range(lo, hi));
        }
        Ok(Table::new()
            .with("env_id", Column::U32((0..n as u32).collect()))?
            .with("split", Column::Str(sizes.labels()))?
            .with("x_upper", Column::F64(xu))?
            .with("x_lower", Column::F64(xl))?
            .with("y_upper", Column::F64(vec![p.y_upper; n]))?
            .with("y_lower", Column::F64(vec![p.y_lower; n]))?
            .with("block_width", Column::F64(vec![p.block_width; n]))?
            .with("block_height", Column::F64(vec![p.block_height; n]))?)
    }

    /// The two blocks: `x_upper`, `x_lower` (their centres' x), and optionally
    /// `y_upper`, `y_lower`, `block_width`, `block_height` (default the config's).
    fn env_table(
        &self,
        p: &SampleParams,
        _library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let names = [
            "x_upper",
            "x_lower",
            "y_upper",
            "y_lower",
            "block_width",
            "block_height",
        ];
        let defaults = [
            None,
            None,
            Some(p.y_upper),
            Some(p.y_lower),
            Some(p.block_width),
            Some(p.block_height),
        ];
        let mut cols: [Vec<f64>; 6] = Default::default();
        let mut ids = Vec::with_capacity(envs.len());
        for r in envs {
            r.check_fields(&names)?;
            for ((name, default), col) in names.iter().zip(defaults).zip(cols.iter_mut()) {
                let v = match (r.opt_f64(name)?, default) {
                    (Some(v), _) | (None, Some(v)) => v,
                    (None, None) => return Err(r.error(name, "is required")),
                };
                if name.starts_with("block_") && v <= 0.0 {
                    return Err(r.error(name, format!("must be > 0, got {v}")));
                }
                col.push(v);
            }
            ids.push(r.id());
        }
        let mut t = Table::new().with("env_id", Column::U32(ids))?;
        for (name, col) in names.iter().zip(cols) {
            t.push(*name, Column::F64(col))?;
        }
        Ok(t)
    }

    fn library(
        &self,
        p: &LibraryParams,
        seed: u64,
        _envs: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let mut names = Vec::new();
        let mut attractors = Vec::new();
        let mut has = Vec::new();
        if p.include_no_heuristic {
            names.push("no_heuristic".to_string());
            attractors.extend([f64::NAN; 3]);
            has.push(false);
        }
        let pi = std::f64::consts::PI;
        for a in 0..p.n_attractors {
            let mut rng = Rng::derive(seed, "library", &[a as u64]);
            names.push(format!("attractor_{a}"));
            for _ in 0..3 {
                attractors.push(rng.range(-pi, pi));
            }
            has.push(true);
        }
        let l = names.len();
        Ok(Table::new()
            .with("element_id", Column::U32((0..l as u32).collect()))?
            .with("name", Column::Str(names))?
            .with(
                "attractor",
                Column::F64Fixed {
                    width: 3,
                    values: attractors,
                },
            )?
            .with("has_heuristic", Column::Bool(has))?)
    }

    fn costs(
        &self,
        p: &CostParams,
        _seed: u64,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let envs = envs_from_table(envs)?;
        let elements = elements_from_table(library)?;
        let model = CostModel::new(p)?;
        let tables = model.tables(&elements);
        let l = elements.len();
        progress.set_total((envs.len() * l) as u64);
        let per_env: Vec<Result<Vec<CostRecord>, DomainError>> = envs
            .par_iter()
            .map_init(MhaStar::new, |ws, env| {
                let graph = model.graph(env)?;
                let recs = tables
                    .iter()
                    .map(|t| model.evaluate(ws, &graph, t.as_deref()))
                    .collect::<Result<Vec<_>, _>>()?;
                progress.inc(l as u64);
                Ok(recs)
            })
            .collect();

        let n = envs.len() * l;
        let mut env_id = Vec::with_capacity(n);
        let mut element_id = Vec::with_capacity(n);
        let mut cost = Vec::with_capacity(n);
        let mut expansions = Vec::with_capacity(n);
        let mut solved = Vec::with_capacity(n);
        let mut saturated = Vec::with_capacity(n);
        let mut path_steps = Vec::with_capacity(n);
        let mut anchor = Vec::with_capacity(n);
        let mut inadmissible = Vec::with_capacity(n);
        // Expansion counts fit u32: max_expansions <= u32::MAX (validated).
        for (env, recs) in envs.iter().zip(per_env) {
            for (el, r) in elements.iter().zip(recs?) {
                env_id.push(env.env_id);
                element_id.push(el.element_id);
                cost.push(r.cost);
                expansions.push(r.search.expansions as u32);
                solved.push(r.search.found);
                saturated.push(r.search.saturated);
                path_steps.push(r.search.path.len().saturating_sub(1) as u32);
                anchor.push(r.search.anchor_expansions as u32);
                inadmissible.push(r.search.inadmissible_expansions as u32);
            }
        }
        Ok(Table::new()
            .with("env_id", Column::U32(env_id))?
            .with("element_id", Column::U32(element_id))?
            .with("cost", Column::F64(cost))?
            .with("expansions", Column::U32(expansions))?
            .with("solved", Column::Bool(solved))?
            .with("saturated", Column::Bool(saturated))?
            .with("path_steps", Column::U32(path_steps))?
            .with("anchor_expansions", Column::U32(anchor))?
            .with("inadmissible_expansions", Column::U32(inadmissible))?)
    }

    fn features(
        &self,
        p: &FeatureParams,
        envs: &Table,
        _library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        check(p)?;
        let envs = envs_from_table(envs)?;
        let d = p.dim()?;
        progress.set_total(envs.len() as u64);
        let rows: Vec<Result<Vec<f64>, DomainError>> = envs
            .par_iter()
            .map(|env| {
                let phi = features::phi(env, p)?;
                progress.inc(1);
                Ok(phi)
            })
            .collect();
        let mut values = Vec::with_capacity(envs.len() * d);
        for r in rows {
            values.extend(r?);
        }
        Ok(Table::new()
            .with(
                "env_id",
                Column::U32(envs.iter().map(|e| e.env_id).collect()),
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
        _seed: u64,
    ) -> Option<Result<crate::plot::Canvas, DomainError>> {
        Some(figure::draw(p, envs, library, env_row, elements))
    }
}

#[cfg(test)]
mod tests;
