//! The cost c(x, xi) of case study C: MHA* expansions on the arm lattice with
//! the element's attractor heuristic, saturated and scaled.
//!
//! Why it is shaped this way: [`CostModel`] holds everything that does not
//! depend on the environment (the lattice, the anchor heuristic per state, one
//! table of attractor values per element over joints 1..3), so the costs stage
//! builds it once; per environment it builds one [`LatticeGraph`] and runs every
//! element's search on it with a reused [`MhaStar`] workspace.
//!
//! - Anchor heuristic h_0: the obstacle-free lattice distance to the goal
//!   ([`Lattice::steps_between`]), with unit edge costs. With the wrapped
//!   per-joint distances `d_j = min(|k_j - k^g_j|, n - |k_j - k^g_j|)` it is
//!   `max_j d_j` when every edge moves every joint one step (`all_joints`) and
//!   `sum_j d_j` when an edge moves one joint one step (`one_joint`). Either
//!   changes by at most 1 per edge, so it is consistent (tested over all edges
//!   in `planning::arm2d`), and it is exact in free space.
//! - Inadmissible heuristic (equation 26):
//!   `h(theta) = 0.5 * exp(sum_{j=1..3} wrap(theta_j - theta^d_j)^2)`, `wrap` to
//!   `[-pi, pi)`; invariant to the base joint theta_0.
//! - Cost `c = scale_max * min(expansions, max_expansions) / max_expansions`
//!   when a path is found; `c = scale_max` when none is (no path exists, or the
//!   search saturated), so failing is never cheaper than succeeding.

use std::f64::consts::PI;

use crate::domains::{DomainError, ParamError};
use crate::planning::arm2d::{Lattice, LatticeGraph};
use crate::planning::mha_star::{MhaParams, MhaStar, SearchResult};

use super::env::{ArmEnv, Element};
use super::CostParams;

/// `x` wrapped to `[-pi, pi)`.
pub fn wrap_angle(x: f64) -> f64 {
    x - 2.0 * PI * ((x + PI) / (2.0 * PI)).floor()
}

/// Equation 26: `0.5 * exp(sum_{j=1..3} wrap(theta_j - attractor_j)^2)`.
pub fn attractor_heuristic(theta: [f64; 4], attractor: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for j in 0..3 {
        let d = wrap_angle(theta[j + 1] - attractor[j]);
        s += d * d;
    }
    0.5 * s.exp()
}

/// Environment-independent parts of the cost.
#[derive(Debug)]
pub struct CostModel {
    lattice: Lattice,
    start: usize,
    goal: usize,
    h0: Vec<f64>,
    search: MhaParams,
    scale_max: f64,
}

/// One (environment, element) evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct CostRecord {
    pub cost: f64,
    pub search: SearchResult,
}

impl CostModel {
    pub fn new(p: &CostParams) -> Result<CostModel, DomainError> {
        let lattice = Lattice::new(p.lattice_resolution, p.connectivity).map_err(|e| {
            DomainError::Param(ParamError::new("lattice_resolution", e.to_string()))
        })?;
        let start = lattice.state_of([0.0; 4]);
        let goal = lattice.state_of([PI, 0.0, 0.0, 0.0]);
        let h0 = (0..lattice.n_states())
            .map(|s| lattice.steps_between(s, goal) as f64)
            .collect();
        Ok(CostModel {
            lattice,
            start,
            goal,
            h0,
            search: MhaParams {
                w1: p.w1,
                w2: p.w2,
                max_expansions: p.max_expansions,
            },
            scale_max: p.scale_max,
        })
    }

    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    pub fn start(&self) -> usize {
        self.start
    }

    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The attractor heuristic on every combination of joints 1..3, indexed
    /// by `s % n^3` (the state index without its joint-0 digit).
    pub fn attractor_table(&self, attractor: [f64; 3]) -> Vec<f64> {
        let n = self.lattice.resolution();
        (0..n * n * n)
            .map(|rest| attractor_heuristic(self.lattice.theta(rest), attractor))
            .collect()
    }

    /// The tables of a library (`None` for the element without heuristic).
    pub fn tables(&self, elements: &[Element]) -> Vec<Option<Vec<f64>>> {
        elements
            .iter()
            .map(|e| e.attractor.map(|a| self.attractor_table(a)))
            .collect()
    }

    /// The environment's lattice graph (valid states and edges).
    pub fn graph(&self, env: &ArmEnv) -> Result<LatticeGraph<'_>, DomainError> {
        Ok(LatticeGraph::build(
            &self.lattice,
            &env.scene()?,
            self.start,
        ))
    }

    /// Runs MHA* (or weighted A* when `table` is `None`) and prices the result.
    pub fn evaluate(
        &self,
        ws: &mut MhaStar,
        graph: &LatticeGraph<'_>,
        table: Option<&[f64]>,
    ) -> Result<CostRecord, DomainError> {
        let n3 = self.lattice.n_states() / self.lattice.resolution();
        let h0 = &self.h0;
        let search = match table {
            None => ws.search(graph, self.start, self.goal, 0, |_, s| h0[s], &self.search),
            Some(t) => ws.search(
                graph,
                self.start,
                self.goal,
                1,
                |q, s| if q == 0 { h0[s] } else { t[s % n3] },
                &self.search,
            ),
        }
        .map_err(|e| DomainError::Param(ParamError::whole(e.to_string())))?;
        Ok(CostRecord {
            cost: self.price(&search),
            search,
        })
    }

    /// `scale_max * min(expansions, max) / max` if found, else `scale_max`.
    pub fn price(&self, r: &SearchResult) -> f64 {
        if !r.found {
            return self.scale_max;
        }
        let max = self.search.max_expansions;
        self.scale_max * r.expansions.min(max) as f64 / max as f64
    }
}

/// A planned arm motion, for figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub cost: f64,
    pub search: SearchResult,
    /// The path's lattice poses, start to goal (angles in `[-pi, pi)`).
    pub path: Vec<[f64; 4]>,
}

/// Plans one environment with one element, as the costs stage does.
pub fn plan(env: &ArmEnv, element: &Element, p: &CostParams) -> Result<Plan, DomainError> {
    let model = CostModel::new(p)?;
    let graph = model.graph(env)?;
    let table = element.attractor.map(|a| model.attractor_table(a));
    let rec = model.evaluate(&mut MhaStar::new(), &graph, table.as_deref())?;
    let path = rec
        .search
        .path
        .iter()
        .map(|&s| model.lattice.theta(s))
        .collect();
    Ok(Plan {
        cost: rec.cost,
        search: rec.search,
        path,
    })
}
