//! Case study A (paper section 5): CHOMP seed prediction for a 2D point robot.
//!
//! An environment is the unit square with start (0, 0), goal (1, 1) and 21 axis-aligned
//! squares of side 0.1: 20 with centres uniform in [0.1, 0.9]^2 and one fixed at (0.5, 0.5)
//! so that the straight line is never free. An element is a seed trajectory of 100 free
//! waypoints; its cost is G of the CHOMP-optimised seed (eq. 24, `planning::chomp`); the
//! library of 39 seeds is grown by iterative addition on its own environments ([`library`]);
//! the features are the 73 numbers phi(x, xi) of [`features`].
//!
//! Tables (see `domains::contract`):
//! - sample: `env_id u32`, `split str`, `side f64`, `centers f64[2 (k+1)]` (k random centres
//!   as x, y pairs, then the fixed one at (0.5, 0.5); 42 values at the paper's k = 20). The
//!   side is stored so that a row alone describes its environment.
//! - library: `element_id u32`, `name str`, `waypoints f64[2 n]` (n = 100 waypoints as x, y),
//!   `source_env u32` (the library-stream environment it was found on), `method str`,
//!   `source_cost f64` (its G there), `library_best f64` (the best G the earlier elements
//!   reached there, +inf for element 0).
//! - costs: `env_id u32`, `element_id u32`, `cost f64` (G of the optimised trajectory: G never
//!   increases under the step rule, so this is also the lowest G seen, as the authors' code
//!   took), `iterations u32`, `initial_cost f64` (G of the seed), `collision_free bool` (the
//!   optimised polyline, start and goal included, misses every square's interior).
//! - features: `env_id u32`, `element_id u32`, `phi f64[73]`.
//!
//! For the report, [`Domain::figure`] draws an environment with the optimised trajectories
//! of listed elements ([`figure`]); [`env_squares`], [`element_waypoints`] and [`optimise`]
//! give the same pieces to other code.
//!
//! Costs and features are deterministic functions of their inputs (CHOMP has no randomness),
//! computed with rayon over environments and elements and collected in env-major order, so
//! the tables are identical for any thread count. The only random draws are the environments,
//! `Rng::derive(seed, "sample", &[env_id])` and `Rng::derive(seed, "library", &[t])`.

pub mod features;
pub mod figure;
pub mod library;
pub mod params;

use rayon::prelude::*;

use crate::domains::{Domain, DomainError, ParamError, Progress};
use crate::planning::chomp::{self, ChompResult};
use crate::planning::squares2d::Squares;
use crate::rng::Rng;
use crate::table::{Column, Table};

pub use params::{CostParams, EnvParams, FeatureParams, LibraryParams, SampleParams};

/// The start state v (section 5.2).
pub const START: [f64; 2] = [0.0, 0.0];
/// The goal state w (section 5.2).
pub const GOAL: [f64; 2] = [1.0, 1.0];
/// The square placed in every environment (section 5.2).
pub const FIXED_CENTRE: [f64; 2] = [0.5, 0.5];
/// The `method` recorded for library elements.
pub const LIBRARY_METHOD: &str = "grid_dijkstra+chomp";

/// Case study A as a [`Domain`] (`domain: seeds2d`).
pub struct Seeds2d;

/// The centres of one environment: `n_random_squares` uniform draws (x then y), then
/// [`FIXED_CENTRE`].
pub fn sample_centres(p: &EnvParams, rng: &mut Rng) -> Vec<[f64; 2]> {
    let [lo, hi] = p.centre_range;
    let mut c: Vec<[f64; 2]> = (0..p.n_random_squares)
        .map(|_| {
            let x = rng.range(lo, hi);
            let y = rng.range(lo, hi);
            [x, y]
        })
        .collect();
    c.push(FIXED_CENTRE);
    c
}

/// Whether the polyline start, `trajectory`, goal misses every square's interior.
pub fn collision_free(squares: &Squares, trajectory: &[[f64; 2]]) -> bool {
    let mut prev = START;
    for &p in trajectory.iter().chain(std::iter::once(&GOAL)) {
        if squares.segment_collides(prev, p) {
            return false;
        }
        prev = p;
    }
    true
}

/// O(xi) in one environment with the costs stage's params (for figures and library use).
pub fn optimise(
    squares: &Squares,
    seed: &[[f64; 2]],
    p: &CostParams,
) -> Result<ChompResult, DomainError> {
    chomp::optimise(squares, seed, START, GOAL, &p.chomp())
        .map_err(|e| DomainError::Data(format!("CHOMP: {e}")))
}

fn pairs(flat: &[f64]) -> Vec<[f64; 2]> {
    flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect()
}

/// The environments of a sample table, checked.
struct EnvRows<'a> {
    ids: &'a [u32],
    side: &'a [f64],
    width: usize,
    centers: &'a [f64],
}

impl<'a> EnvRows<'a> {
    fn new(envs: &'a Table) -> Result<Self, DomainError> {
        let ids = envs.u32("env_id")?;
        let side = envs.f64("side")?;
        let (width, centers) = envs.f64_fixed("centers")?;
        if width == 0 || width % 2 != 0 {
            return Err(DomainError::Data(format!(
                "sample column `centers` must hold x, y pairs, has width {width}"
            )));
        }
        Ok(EnvRows {
            ids,
            side,
            width,
            centers,
        })
    }

    fn squares(&self, r: usize, cap: f64) -> Result<Squares, DomainError> {
        let c = pairs(&self.centers[r * self.width..(r + 1) * self.width]);
        Squares::new(&c, self.side[r], cap)
            .map_err(|e| DomainError::Data(format!("env {}: {e}", self.ids[r])))
    }
}

/// The squares of row `row` of a sample table; `cap` is the distance up to which the
/// accelerated query is exact (use the epsilon of the cost).
pub fn env_squares(envs: &Table, row: usize, cap: f64) -> Result<Squares, DomainError> {
    let rows = EnvRows::new(envs)?;
    if row >= rows.ids.len() {
        return Err(DomainError::Data(format!(
            "sample table has {} rows, asked for row {row}",
            rows.ids.len()
        )));
    }
    rows.squares(row, cap)
}

/// Element ids and the waypoints of each element.
type LibraryRows<'a> = (&'a [u32], Vec<Vec<[f64; 2]>>);

/// The elements of a library table, checked.
fn library_rows(library: &Table) -> Result<LibraryRows<'_>, DomainError> {
    let ids = library.u32("element_id")?;
    let (width, values) = library.f64_fixed("waypoints")?;
    if width == 0 || width % 2 != 0 {
        return Err(DomainError::Data(format!(
            "library column `waypoints` must hold x, y pairs, has width {width}"
        )));
    }
    Ok((ids, values.chunks_exact(width).map(pairs).collect()))
}

/// The waypoints of row `row` of a library table.
pub fn element_waypoints(library: &Table, row: usize) -> Result<Vec<[f64; 2]>, DomainError> {
    let (_, mut w) = library_rows(library)?;
    if row >= w.len() {
        return Err(DomainError::Data(format!(
            "library table has {} rows, asked for row {row}",
            w.len()
        )));
    }
    Ok(w.swap_remove(row))
}

impl Domain for Seeds2d {
    type SampleParams = SampleParams;
    type LibraryParams = LibraryParams;
    type CostParams = CostParams;
    type FeatureParams = FeatureParams;

    fn name(&self) -> &'static str {
        "seeds2d"
    }

    fn library_size(&self, p: &LibraryParams) -> Option<usize> {
        Some(p.size as usize)
    }

    /// The seeds have `library.chomp.n_waypoints` waypoints: the costs' CHOMP must
    /// optimise as many, and the features' stride must sample at least one.
    fn check_sections(
        &self,
        library: &LibraryParams,
        costs: &CostParams,
        features: &FeatureParams,
    ) -> Result<(), ParamError> {
        let n = library.chomp.n_waypoints;
        if costs.n_waypoints != n {
            return Err(ParamError::new(
                "costs.n_waypoints",
                format!(
                    "is {}, but the library's seeds have {n} waypoints \
                     (library.chomp.n_waypoints)",
                    costs.n_waypoints
                ),
            ));
        }
        if features::n_samples(n as usize, features.stride as usize) == 0 {
            return Err(ParamError::new(
                "features.stride",
                format!(
                    "is {}, more than the seeds' {n} waypoints (library.chomp.n_waypoints): \
                     no waypoint would be sampled",
                    features.stride
                ),
            ));
        }
        Ok(())
    }

    fn sample(&self, p: &SampleParams, seed: u64) -> Result<Table, DomainError> {
        crate::domains::Params::validate(p).map_err(DomainError::Param)?;
        let sizes = p.sizes();
        let env = p.env();
        let n = sizes.total();
        let width = 2 * (env.n_random_squares as usize + 1);
        let mut centers = Vec::with_capacity(n * width);
        for id in 0..n {
            let mut rng = Rng::derive(seed, "sample", &[id as u64]);
            for c in sample_centres(&env, &mut rng) {
                centers.extend_from_slice(&c);
            }
        }
        Ok(Table::new()
            .with("env_id", Column::U32((0..n as u32).collect()))?
            .with("split", Column::Str(sizes.labels()))?
            .with("side", Column::F64(vec![env.side; n]))?
            .with(
                "centers",
                Column::F64Fixed {
                    width,
                    values: centers,
                },
            )?)
    }

    /// Iterative library addition on the library's own environments; `envs` is not used.
    /// `centers`: the centres of every square of the environment (`[[x, y], ...]`, or the
    /// sample table's flat `[x0, y0, x1, y1, ...]`; the fixed square at the centre is one
    /// of them, as in the sample table), and optionally `side` (default the config's).
    fn env_table(
        &self,
        p: &SampleParams,
        _library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let default_side = p.env().side;
        let (mut ids, mut sides, mut centers) = (Vec::new(), Vec::new(), Vec::new());
        let mut width = None;
        for r in envs {
            r.check_fields(&["centers", "side"])?;
            let c = r.tuples::<2>("centers", "x, y")?;
            if c.is_empty() {
                return Err(r.error("centers", "needs at least one square"));
            }
            // A sampled environment has up to MAX_SQUARES random squares and the fixed one.
            if c.len() > params::MAX_SQUARES + 1 {
                return Err(r.error(
                    "centers",
                    format!(
                        "has {} squares, more than the {} an environment may have",
                        c.len(),
                        params::MAX_SQUARES + 1
                    ),
                ));
            }
            // One table holds one width: every environment has the same number of squares.
            match width {
                None => width = Some(c.len()),
                Some(w) if w != c.len() => {
                    return Err(r.error(
                        "centers",
                        format!(
                            "has {} squares, the first environment {w}: every environment \
                             of a file has the same number of squares",
                            c.len()
                        ),
                    ))
                }
                _ => {}
            }
            let side = r.opt_f64("side")?.unwrap_or(default_side);
            if side <= 0.0 {
                return Err(r.error("side", format!("must be > 0, got {side}")));
            }
            ids.push(r.id());
            sides.push(side);
            centers.extend(c.into_iter().flatten());
        }
        Ok(Table::new()
            .with("env_id", Column::U32(ids))?
            .with("side", Column::F64(sides))?
            .with(
                "centers",
                Column::F64Fixed {
                    width: 2 * width.unwrap_or(1),
                    values: centers,
                },
            )?)
    }

    fn library(
        &self,
        p: &LibraryParams,
        seed: u64,
        _envs: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        crate::domains::Params::validate(p).map_err(DomainError::Param)?;
        let g = library::generate(p, seed, progress)?;
        let n = g.elements.len();
        let width = 2 * p.chomp.n_waypoints as usize;
        let mut values = Vec::with_capacity(n * width);
        for e in &g.elements {
            for w in &e.waypoints {
                values.extend_from_slice(w);
            }
        }
        let e = &g.elements;
        Ok(Table::new()
            .with("element_id", Column::U32((0..n as u32).collect()))?
            .with(
                "name",
                Column::Str((0..n).map(|j| format!("seed_{j:02}")).collect()),
            )?
            .with("waypoints", Column::F64Fixed { width, values })?
            .with(
                "source_env",
                Column::U32(e.iter().map(|e| e.source_env).collect()),
            )?
            .with("method", Column::Str(vec![LIBRARY_METHOD.to_string(); n]))?
            .with(
                "source_cost",
                Column::F64(e.iter().map(|e| e.source_cost).collect()),
            )?
            .with(
                "library_best",
                Column::F64(e.iter().map(|e| e.library_best).collect()),
            )?)
    }

    /// c(x, xi) for every pair; CHOMP is deterministic, so `seed` is not used.
    fn costs(
        &self,
        p: &CostParams,
        _seed: u64,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        crate::domains::Params::validate(p).map_err(DomainError::Param)?;
        let rows = EnvRows::new(envs)?;
        let (element_ids, seeds) = library_rows(library)?;
        if let Some(s) = seeds.first() {
            if s.len() != p.n_waypoints as usize {
                return Err(DomainError::Data(format!(
                    "costs.n_waypoints is {} but the library's seeds have {} waypoints",
                    p.n_waypoints,
                    s.len()
                )));
            }
        }
        let cp = p.chomp();
        let (n_env, n_el) = (rows.ids.len(), seeds.len());
        progress.set_total((n_env * n_el) as u64);
        let per_env: Vec<Vec<(f64, u32, f64, bool)>> = (0..n_env)
            .into_par_iter()
            .map(|r| {
                let sq = rows.squares(r, cp.epsilon)?;
                seeds
                    .par_iter()
                    .map(|s| {
                        let res = chomp::optimise(&sq, s, START, GOAL, &cp)
                            .map_err(|e| DomainError::Data(format!("CHOMP: {e}")))?;
                        progress.inc(1);
                        Ok((
                            res.cost,
                            res.iterations as u32,
                            res.initial_cost,
                            collision_free(&sq, &res.trajectory),
                        ))
                    })
                    .collect()
            })
            .collect::<Result<_, DomainError>>()?;
        let m = n_env * n_el;
        let (mut env_id, mut element_id) = (Vec::with_capacity(m), Vec::with_capacity(m));
        let (mut cost, mut iterations) = (Vec::with_capacity(m), Vec::with_capacity(m));
        let (mut initial, mut free) = (Vec::with_capacity(m), Vec::with_capacity(m));
        for (r, v) in per_env.into_iter().enumerate() {
            for (j, (c, it, c0, f)) in v.into_iter().enumerate() {
                env_id.push(rows.ids[r]);
                element_id.push(element_ids[j]);
                cost.push(c);
                iterations.push(it);
                initial.push(c0);
                free.push(f);
            }
        }
        Ok(Table::new()
            .with("env_id", Column::U32(env_id))?
            .with("element_id", Column::U32(element_id))?
            .with("cost", Column::F64(cost))?
            .with("iterations", Column::U32(iterations))?
            .with("initial_cost", Column::F64(initial))?
            .with("collision_free", Column::Bool(free))?)
    }

    /// The environment with the listed elements' seeds and optimised trajectories
    /// (see [`figure`]).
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

    /// phi(x, xi) of the unoptimised seeds (see [`features`]).
    fn features(
        &self,
        p: &FeatureParams,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        crate::domains::Params::validate(p).map_err(DomainError::Param)?;
        let rows = EnvRows::new(envs)?;
        let (element_ids, seeds) = library_rows(library)?;
        let n_wp = seeds.first().map_or(0, |s| s.len());
        let stride = p.stride as usize;
        if !seeds.is_empty() && features::n_samples(n_wp, stride) == 0 {
            return Err(DomainError::Param(ParamError::new(
                "stride",
                format!(
                    "is {stride}, more than the seeds' {n_wp} waypoints: no waypoint would be \
                     sampled"
                ),
            )));
        }
        let d = features::dim(n_wp, stride);
        let cfg = features::FeatureConfig {
            chomp: chomp::ChompParams {
                lambda_obs: p.lambda_obs,
                epsilon: p.epsilon,
                ..chomp::ChompParams::default()
            },
            probe_offset: p.probe_offset,
            stride,
        };
        let (n_env, n_el) = (rows.ids.len(), seeds.len());
        progress.set_total((n_env * n_el) as u64);
        let per_env: Vec<Vec<f64>> = (0..n_env)
            .into_par_iter()
            .map(|r| {
                let sq = rows.squares(r, p.epsilon)?;
                let mut out = vec![0.0; n_el * d];
                for (s, o) in seeds.iter().zip(out.chunks_exact_mut(d.max(1))) {
                    features::phi(&sq, s, START, GOAL, &cfg, o);
                    progress.inc(1);
                }
                Ok(out)
            })
            .collect::<Result<_, DomainError>>()?;
        let mut env_id = Vec::with_capacity(n_env * n_el);
        let mut element_id = Vec::with_capacity(n_env * n_el);
        for &e in rows.ids {
            env_id.extend(std::iter::repeat_n(e, n_el));
            element_id.extend_from_slice(element_ids);
        }
        Ok(Table::new()
            .with("env_id", Column::U32(env_id))?
            .with("element_id", Column::U32(element_id))?
            .with(
                "phi",
                Column::F64Fixed {
                    width: d,
                    values: per_env.concat(),
                },
            )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domains::NoProgress;

    fn small() -> (SampleParams, LibraryParams, CostParams, FeatureParams) {
        let s = SampleParams {
            n_train: 6,
            n_validation: 2,
            n_test: 2,
            ..SampleParams::default()
        };
        let l = LibraryParams {
            size: 4,
            max_iterations: 300,
            ..LibraryParams::default()
        };
        (s, l, CostParams::default(), FeatureParams::default())
    }

    #[test]
    fn predicted_environments_have_at_most_the_squares_a_sampled_one_can() {
        let rec = |n: usize| crate::domains::EnvRecord {
            at: "e.yaml".into(),
            env_id: Some(0),
            index: 0,
            fields: serde_json::json!({ "centers": vec![[0.5, 0.5]; n] })
                .as_object()
                .unwrap()
                .clone(),
        };
        let lib = Table::new();
        let p = SampleParams::default();
        let t = Seeds2d.env_table(&p, &lib, &[rec(params::MAX_SQUARES + 1)]);
        assert_eq!(t.unwrap().n_rows(), 1);
        let e = Seeds2d
            .env_table(&p, &lib, &[rec(params::MAX_SQUARES + 2)])
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("has 10002 squares, more than the 10001"),
            "{e}"
        );
    }

    #[test]
    fn sections_that_disagree_on_the_waypoints_are_refused_up_front() {
        let (_, l, c, f) = small();
        assert!(Seeds2d.check_sections(&l, &c, &f).is_ok());
        let c50 = CostParams {
            n_waypoints: 50,
            ..c.clone()
        };
        let e = Seeds2d.check_sections(&l, &c50, &f).unwrap_err();
        assert_eq!(e.key(), "costs.n_waypoints", "{e}");
        let wide = FeatureParams {
            stride: 101,
            ..f.clone()
        };
        let e = Seeds2d.check_sections(&l, &c, &wide).unwrap_err();
        assert_eq!(e.key(), "features.stride", "{e}");
        // A stride of all the waypoints samples one: allowed.
        let all = FeatureParams { stride: 100, ..f };
        assert!(Seeds2d.check_sections(&l, &c, &all).is_ok());
    }

    #[test]
    fn sample_table_has_the_paper_layout() {
        let t = Seeds2d.sample(&SampleParams::default(), 7).unwrap();
        assert_eq!(t.n_rows(), 1000);
        let (w, c) = t.f64_fixed("centers").unwrap();
        assert_eq!(w, 42);
        let split = t.str("split").unwrap();
        assert_eq!(
            (
                split[699].as_str(),
                split[700].as_str(),
                split[999].as_str()
            ),
            ("train", "validation", "test")
        );
        for row in c.chunks_exact(42) {
            assert_eq!(&row[40..], &FIXED_CENTRE);
            assert!(row[..40].iter().all(|&v| (0.1..0.9).contains(&v)));
        }
        // Mean centre coordinate near 0.5 (uniform draws), and rows differ.
        let mean: f64 = c
            .chunks_exact(42)
            .map(|r| r[..40].iter().sum::<f64>() / 40.0)
            .sum::<f64>()
            / 1000.0;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        assert_ne!(&c[..42], &c[42..84]);
        assert_eq!(t, Seeds2d.sample(&SampleParams::default(), 7).unwrap());
        assert_ne!(t, Seeds2d.sample(&SampleParams::default(), 8).unwrap());
        let sq = env_squares(&t, 3, 0.05).unwrap();
        assert_eq!(sq.centres().len(), 21);
        assert!(env_squares(&t, 1000, 0.05).is_err());
    }

    #[test]
    fn pipeline_is_consistent_and_thread_count_independent() {
        let (s, l, c, f) = small();
        let envs = Seeds2d.sample(&s, 3).unwrap();
        let lib = Seeds2d.library(&l, 3, &envs, &NoProgress).unwrap();
        assert_eq!(lib.n_rows(), 4);
        assert_eq!(lib.f64_fixed("waypoints").unwrap().0, 200);
        // Four threads against one, whatever the machine's core count.
        let four = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let (costs, feats) = four.install(|| {
            (
                Seeds2d.costs(&c, 3, &envs, &lib, &NoProgress).unwrap(),
                Seeds2d.features(&f, &envs, &lib, &NoProgress).unwrap(),
            )
        });
        assert_eq!(costs.n_rows(), 40);
        assert_eq!(feats.f64_fixed("phi").unwrap().0, 73);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let (costs1, feats1) = one.install(|| {
            (
                Seeds2d.costs(&c, 3, &envs, &lib, &NoProgress).unwrap(),
                Seeds2d.features(&f, &envs, &lib, &NoProgress).unwrap(),
            )
        });
        assert_eq!(costs.content_hash(), costs1.content_hash());
        assert_eq!(feats.content_hash(), feats1.content_hash());
        // Env-major order, and each cost equals a replay of CHOMP on its own
        // (an indexing check: the same optimiser, called per pair).
        let (ids, els) = (
            costs.u32("env_id").unwrap(),
            costs.u32("element_id").unwrap(),
        );
        assert_eq!((ids[5], els[5]), (1, 1));
        let sq = env_squares(&envs, 1, 0.05).unwrap();
        let seed = element_waypoints(&lib, 1).unwrap();
        let r = optimise(&sq, &seed, &c).unwrap();
        assert_eq!(costs.f64("cost").unwrap()[5], r.cost);
        assert_eq!(
            costs.f64("initial_cost").unwrap()[5],
            chomp::objective(&sq, &seed, START, GOAL, &c.chomp()).total
        );
        assert_eq!(
            feats.f64_row("phi", 5).unwrap()[0],
            costs.f64("initial_cost").unwrap()[5]
        );
        assert!(costs
            .f64("cost")
            .unwrap()
            .iter()
            .zip(costs.f64("initial_cost").unwrap())
            .all(|(a, b)| a <= b));
    }

    #[test]
    fn mismatched_tables_are_data_errors() {
        let (s, _, c, _) = small();
        let envs = Seeds2d.sample(&s, 3).unwrap();
        let lib = Table::new()
            .with("element_id", Column::U32(vec![0]))
            .unwrap()
            .with(
                "waypoints",
                Column::F64Fixed {
                    width: 4,
                    values: vec![0.3, 0.3, 0.6, 0.6],
                },
            )
            .unwrap();
        let e = Seeds2d.costs(&c, 0, &envs, &lib, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("costs.n_waypoints"), "{e}");
        let bad = Table::new().with("env_id", Column::U32(vec![0])).unwrap();
        assert!(matches!(
            Seeds2d.costs(&c, 0, &bad, &lib, &NoProgress),
            Err(DomainError::Table(_))
        ));
        let p = SampleParams { n_train: 0, ..s };
        let e = Seeds2d.sample(&p, 0).unwrap_err().to_string();
        assert!(e.contains("invalid parameter n_train"), "{e}");
    }
}
