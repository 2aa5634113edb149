//! Library generation by iterative addition (paper section 5.5), and its global routine.
//!
//! The paper: "Assume that at the current iteration, the library already contains l-1
//! elements. An environment is randomly sampled from p(x). If the current library does not
//! contain a seed which, when optimized, leads to an acceptable solution, an expensive global
//! optimization routine is invoked. The resulting trajectory is then appended to the library
//! as element l." Its conclusion adds that the library "consisted of optimal trajectories in
//! environments drawn from p(x)". The paper does not say what "acceptable" is nor which
//! global routine; the decisions here:
//!
//! - **Environments** come from their own stream, `Rng::derive(seed, "library", &[t])` for
//!   iteration t = 0, 1, ..., never from the train/validation/test environments.
//! - **Global routine**: Dijkstra on an 8-connected grid (spacing `grid_resolution`, over
//!   [-0.05, 1.05]^2) with edge cost `length * (1 + kappa * mean w_obs of its end nodes)`, the
//!   first-order expansion of G around the straight line: a path of length l evenly split
//!   into n+1 segments has G_smooth = l^2 / (2 (n+1)), so one unit of length costs about
//!   l0 / (n+1) and one unit of the integral of w_obs costs lambda_obs, giving
//!   `kappa = lambda_obs (n+1) / l0` with l0 = |goal - start|. The grid path picks the
//!   homotopy class; it is resampled to n waypoints evenly spaced by arc length and refined by
//!   CHOMP (the same objective and step rule as the costs) for `global_iterations` (5000)
//!   iterations: measured on 100 environments against 20000-iteration runs, the paper's 100
//!   iterations stop a median 7% above the local optimum, 5000 a median 0.02% (at most 0.5%).
//!   The result is the candidate element.
//! - **Acceptable**: some current seed optimises to a collision-free trajectory with
//!   `G <= (1 + acceptance_rel) * G_global`. The global routine is cheap here (a few ms), so
//!   it runs on every sampled environment to provide this reference; its result is appended
//!   only when the library is not acceptable and the result is itself collision-free (an
//!   environment where the global routine fails too is skipped).
//! - The first environment always adds its global result (the empty library is never
//!   acceptable), so element 0 is the optimal trajectory of a typical environment.
//! - Stops at `size` elements; reaching `max_iterations` environments first is an error.
//!
//! Each iteration optimises the current seeds in parallel (rayon, results collected by index),
//! so the library is the same for any thread count.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use crate::domains::{DomainError, ParamError, Progress};
use crate::planning::chomp::{self, w_obs_at, ChompParams, ChompResult};
use crate::planning::squares2d::Squares;
use crate::rng::Rng;

use super::params::LibraryParams;
use super::{collision_free, sample_centres, GOAL, START};

/// Margin of the global routine's grid around the unit square.
const GRID_PAD: f64 = 0.05;

/// One element found by iterative addition.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// Free waypoints of the seed (the optimised global trajectory).
    pub waypoints: Vec<[f64; 2]>,
    /// The library iteration (environment index in the "library" stream) it came from.
    pub source_env: u32,
    /// Its G on that environment.
    pub source_cost: f64,
    /// The best G the earlier elements reached there (+inf for the first element).
    pub library_best: f64,
}

/// The library and how many environments it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    pub elements: Vec<Element>,
    pub iterations: u32,
}

/// Shortest path on the grid from start to goal (node positions; first and last replaced by
/// the exact start and goal). Edge cost: `len * (1 + kappa * (w_u + w_v) / 2)`.
pub fn grid_path(
    squares: &Squares,
    start: [f64; 2],
    goal: [f64; 2],
    epsilon: f64,
    kappa: f64,
    resolution: f64,
) -> Vec<[f64; 2]> {
    let lo = [
        start[0].min(goal[0]) - GRID_PAD,
        start[1].min(goal[1]) - GRID_PAD,
    ];
    let hi = [
        start[0].max(goal[0]) + GRID_PAD,
        start[1].max(goal[1]) + GRID_PAD,
    ];
    // Nodes up to (at least) hi; the 1e-9 keeps an exact multiple from adding a row by rounding.
    let mx = ((hi[0] - lo[0]) / resolution - 1e-9).ceil() as usize + 1;
    let my = ((hi[1] - lo[1]) / resolution - 1e-9).ceil() as usize + 1;
    let pos = |v: usize| {
        [
            lo[0] + (v % mx) as f64 * resolution,
            lo[1] + (v / mx) as f64 * resolution,
        ]
    };
    let node = |p: [f64; 2]| {
        let ix = (((p[0] - lo[0]) / resolution).round() as usize).min(mx - 1);
        let iy = (((p[1] - lo[1]) / resolution).round() as usize).min(my - 1);
        iy * mx + ix
    };
    let w: Vec<f64> = (0..mx * my)
        .map(|v| w_obs_at(squares, pos(v), epsilon))
        .collect();
    let (s, t) = (node(start), node(goal));
    let mut dist = vec![f64::INFINITY; mx * my];
    let mut prev = vec![u32::MAX; mx * my];
    let mut heap = BinaryHeap::new();
    dist[s] = 0.0;
    // Non-negative finite f64 order like their bit patterns: a total, deterministic order.
    heap.push(Reverse((0u64, s as u32)));
    const STEPS: [(i64, i64); 8] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ];
    while let Some(Reverse((bits, u))) = heap.pop() {
        let u = u as usize;
        let du = f64::from_bits(bits);
        if du > dist[u] {
            continue;
        }
        if u == t {
            break;
        }
        let (ux, uy) = ((u % mx) as i64, (u / mx) as i64);
        for (dx, dy) in STEPS {
            let (vx, vy) = (ux + dx, uy + dy);
            if vx < 0 || vy < 0 || vx >= mx as i64 || vy >= my as i64 {
                continue;
            }
            let v = vy as usize * mx + vx as usize;
            let len = if dx != 0 && dy != 0 {
                resolution * std::f64::consts::SQRT_2
            } else {
                resolution
            };
            let dv = du + len * (1.0 + kappa * 0.5 * (w[u] + w[v]));
            if dv < dist[v] {
                dist[v] = dv;
                prev[v] = u as u32;
                heap.push(Reverse((dv.to_bits(), v as u32)));
            }
        }
    }
    let mut path = vec![t];
    while *path.last().unwrap() != s {
        path.push(prev[*path.last().unwrap()] as usize);
    }
    path.reverse();
    let mut pts: Vec<[f64; 2]> = path.into_iter().map(pos).collect();
    pts[0] = start;
    let last = pts.len() - 1;
    if last == 0 {
        pts.push(goal);
    } else {
        pts[last] = goal;
    }
    pts
}

/// `n` points strictly inside a polyline, evenly spaced by arc length
/// (at s_k = k L / (n + 1), k = 1..n).
pub fn resample(polyline: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    let seg_len: Vec<f64> = polyline
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .collect();
    let total: f64 = seg_len.iter().sum();
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    let mut acc = 0.0;
    for k in 1..=n {
        let s = total * k as f64 / (n + 1) as f64;
        while seg + 1 < seg_len.len() && acc + seg_len[seg] < s {
            acc += seg_len[seg];
            seg += 1;
        }
        let a = polyline[seg];
        let b = polyline[(seg + 1).min(polyline.len() - 1)];
        let t = if seg_len.get(seg).copied().unwrap_or(0.0) > 0.0 {
            ((s - acc) / seg_len[seg]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    out
}

/// The global routine: grid shortest path, resampled to `n` waypoints, refined by CHOMP
/// (`chomp_params` with `iterations` iterations and no relative-improvement stop).
pub fn global_optimise(
    squares: &Squares,
    n: usize,
    chomp_params: &ChompParams,
    resolution: f64,
    iterations: usize,
) -> Result<ChompResult, DomainError> {
    let l0 = ((GOAL[0] - START[0]).powi(2) + (GOAL[1] - START[1]).powi(2)).sqrt();
    let kappa = chomp_params.lambda_obs * (n as f64 + 1.0) / l0;
    let path = grid_path(
        squares,
        START,
        GOAL,
        chomp_params.epsilon,
        kappa,
        resolution,
    );
    let seed = resample(&path, n);
    let refine = ChompParams {
        max_iterations: iterations,
        rel_improvement: 0.0,
        ..chomp_params.clone()
    };
    chomp::optimise(squares, &seed, START, GOAL, &refine)
        .map_err(|e| DomainError::Data(format!("global routine: {e}")))
}

/// Iterative library addition (section 5.5); see the module doc.
pub fn generate(
    p: &LibraryParams,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Generated, DomainError> {
    let cp = p.chomp.chomp();
    let n = p.chomp.n_waypoints as usize;
    let size = p.size as usize;
    progress.set_total(size as u64);
    let mut elements: Vec<Element> = Vec::with_capacity(size);
    for t in 0..p.max_iterations {
        let mut rng = Rng::derive(seed, "library", &[t as u64]);
        let centres = sample_centres(&p.env, &mut rng);
        let squares = Squares::new(&centres, p.env.side, cp.epsilon)
            .map_err(|e| DomainError::Param(ParamError::new("env", e.to_string())))?;
        let (global, seeds) = rayon::join(
            || {
                global_optimise(
                    &squares,
                    n,
                    &cp,
                    p.grid_resolution,
                    p.global_iterations as usize,
                )
            },
            || {
                elements
                    .par_iter()
                    .map(|e| {
                        chomp::optimise(&squares, &e.waypoints, START, GOAL, &cp)
                            .map(|r| (r.cost, collision_free(&squares, &r.trajectory)))
                    })
                    .collect::<Result<Vec<_>, _>>()
            },
        );
        let global = global?;
        let seeds = seeds.map_err(|e| DomainError::Data(format!("library seed: {e}")))?;
        let threshold = (1.0 + p.acceptance_rel) * global.cost;
        let acceptable = seeds.iter().any(|&(c, free)| free && c <= threshold);
        if acceptable || !collision_free(&squares, &global.trajectory) {
            continue;
        }
        let library_best = seeds.iter().map(|&(c, _)| c).fold(f64::INFINITY, f64::min);
        elements.push(Element {
            waypoints: global.trajectory,
            source_env: t,
            source_cost: global.cost,
            library_best,
        });
        progress.inc(1);
        if elements.len() == size {
            return Ok(Generated {
                elements,
                iterations: t + 1,
            });
        }
    }
    Err(DomainError::Param(ParamError::new(
        "max_iterations",
        format!(
            "{} environments gave only {} of library.size ({}) elements; \
         raise library.max_iterations or lower library.acceptance_rel",
            p.max_iterations,
            elements.len(),
            size
        ),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domains::seeds2d::params::{CostParams, EnvParams};
    use crate::domains::NoProgress;

    /// Independent oracle: Bellman-Ford relaxation to a fixed point over the same graph.
    fn bellman_ford_cost(squares: &Squares, eps: f64, kappa: f64, h: f64) -> f64 {
        let lo = -GRID_PAD;
        let m = ((1.0 + 2.0 * GRID_PAD) / h - 1e-9).ceil() as usize + 1;
        let pos = |i: usize, j: usize| [lo + i as f64 * h, lo + j as f64 * h];
        let w: Vec<Vec<f64>> = (0..m)
            .map(|i| (0..m).map(|j| w_obs_at(squares, pos(i, j), eps)).collect())
            .collect();
        let s = ((0.0 - lo) / h).round() as usize;
        let t = ((1.0 - lo) / h).round() as usize;
        let mut d = vec![vec![f64::INFINITY; m]; m];
        d[s][s] = 0.0;
        loop {
            let mut changed = false;
            for i in 0..m {
                for j in 0..m {
                    for (di, dj) in [
                        (1i64, 0i64),
                        (-1, 0),
                        (0, 1),
                        (0, -1),
                        (1, 1),
                        (1, -1),
                        (-1, 1),
                        (-1, -1),
                    ] {
                        let (a, b) = (i as i64 + di, j as i64 + dj);
                        if a < 0 || b < 0 || a >= m as i64 || b >= m as i64 {
                            continue;
                        }
                        let (a, b) = (a as usize, b as usize);
                        let len = h * ((di * di + dj * dj) as f64).sqrt();
                        let c = d[a][b] + len * (1.0 + kappa * 0.5 * (w[a][b] + w[i][j]));
                        if c < d[i][j] - 1e-15 {
                            d[i][j] = c;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                return d[t][t];
            }
        }
    }

    fn path_cost(squares: &Squares, path: &[[f64; 2]], eps: f64, kappa: f64) -> f64 {
        path.windows(2)
            .map(|w| {
                let len = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                len * (1.0
                    + kappa * 0.5 * (w_obs_at(squares, w[0], eps) + w_obs_at(squares, w[1], eps)))
            })
            .sum()
    }

    #[test]
    fn dijkstra_matches_bellman_ford_and_the_empty_diagonal() {
        let empty = Squares::new(&[[9.0, 9.0]], 0.1, 0.05).unwrap();
        let path = grid_path(&empty, START, GOAL, 0.05, 1000.0, 0.05);
        let len = path_cost(&empty, &path, 0.05, 1000.0);
        assert!((len - std::f64::consts::SQRT_2).abs() < 1e-12, "{len}");
        let mut rng = Rng::derive(3, "library-test", &[]);
        for _ in 0..3 {
            let c = sample_centres(&EnvParams::default(), &mut rng);
            let sq = Squares::new(&c, 0.1, 0.05).unwrap();
            let path = grid_path(&sq, START, GOAL, 0.05, 3000.0, 0.05);
            let got = path_cost(&sq, &path, 0.05, 3000.0);
            let want = bellman_ford_cost(&sq, 0.05, 3000.0, 0.05);
            assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
        }
    }

    #[test]
    fn resample_is_even_by_arc_length() {
        let poly = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]];
        let r = resample(&poly, 5);
        let want = [[0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 1.0], [1.0, 1.5]];
        for (a, b) in r.iter().zip(want) {
            assert!(
                (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                "{r:?}"
            );
        }
    }

    #[test]
    fn small_library_is_deterministic_and_each_addition_was_needed() {
        let p = LibraryParams {
            size: 4,
            max_iterations: 200,
            chomp: CostParams {
                max_iterations: 50,
                ..CostParams::default()
            },
            ..LibraryParams::default()
        };
        let a = generate(&p, 11, &NoProgress).unwrap();
        let b = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| generate(&p, 11, &NoProgress).unwrap());
        assert_eq!(a, b);
        assert_eq!(a.elements.len(), 4);
        assert_eq!(a.elements[0].source_env, 0);
        assert_eq!(a.elements[0].library_best, f64::INFINITY);
        let cp = p.chomp.chomp();
        for (k, e) in a.elements.iter().enumerate() {
            // Replay the source environment: the element is collision-free there, and no
            // earlier element was acceptable.
            let mut rng = Rng::derive(11, "library", &[e.source_env as u64]);
            let sq = Squares::new(&sample_centres(&p.env, &mut rng), 0.1, 0.05).unwrap();
            assert!(collision_free(&sq, &e.waypoints));
            for prev in &a.elements[..k] {
                let r = chomp::optimise(&sq, &prev.waypoints, START, GOAL, &cp).unwrap();
                let ok = collision_free(&sq, &r.trajectory)
                    && r.cost <= (1.0 + p.acceptance_rel) * e.source_cost;
                assert!(!ok, "element {k} was not needed");
            }
        }
        let capped = LibraryParams {
            max_iterations: 4,
            acceptance_rel: 1e9,
            ..p
        };
        let err = generate(&capped, 11, &NoProgress).unwrap_err().to_string();
        assert!(err.contains("library.max_iterations"), "{err}");
    }
}
