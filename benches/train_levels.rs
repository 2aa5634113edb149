//! Times greedy list training at case study C's size (N = 675 train, 193 validation,
//! 96 test, d = 1620, L = 100, B = 3, both surrogates, 7 lambdas 1e-3..1e3) with the fast
//! solvers, on a generated problem with planted structure: environments fall into groups,
//! each solved (cost 0) by a few elements of its own, features reveal the group through a
//! noisy non-negative pattern (like HoG), and the other costs are noisy expansion counts
//! saturated at 10 (many ties at 10, exact ties at 0).
//!
//! Run: `cargo bench --bench train_levels` (plain `fn main`, `harness = false`). Prints wall
//! time per level and in total, and the peak resident set size (VmHWM). For a quick look at
//! a few lambdas only, set `LP_BENCH_LAMBDAS`, e.g. `LP_BENCH_LAMBDAS=100,1000`.
//!
//! Other settings (environment variables):
//! - `LP_BENCH_DATA=COSTS,FEATURES,SPLIT`: train on a real problem instead, given the three
//!   artifact folders (`lp status CONFIG --json` names them) whose `data.parquet` the
//!   train stage reads; `LP_BENCH_ELEMENT_WEIGHTS=1` adds the per-element weights of
//!   `train.element_weights` (phi(x, xi) only, as case B's config does).
//! - `LP_BENCH_SURROGATES=hinge` (or `square`), `LP_BENCH_LEVELS=2`: fewer fits.
//! - `LP_BENCH_MAX_ITER`: the product cap (default: the pipeline's 2000).
//! - `LP_BENCH_PER_LAMBDA=1`: also refit every lambda of every level alone, one after the
//!   other, and print its products, seconds, objective and certificate (on phi(x) with a
//!   singular Gram matrix a level fits its lambdas as a path, largest first, so these
//!   cold fits do not take its route).
//! - `LP_BENCH_FOLDS=5`: train as the pipeline's default does: both marginals as
//!   candidates, and that many fold fits per level but the last for the out-of-fold
//!   predictions (without it: in-sample marginals, no folds).

use std::time::Instant;

use lp::learn::{
    best_so_far, fit, list_losses, marginal_losses, mean, static_list, static_list_losses,
    train_level, train_level_cv, CrossFit, Marginals, Phi, SolverOpts, Split, SplitMix64,
    Surrogate,
};
use lp::progress::NoProgress;

const N_TRAIN: usize = 675;
const N_VAL: usize = 193;
const N_TEST: usize = 96;
const D: usize = 1620;
const L: usize = 100;
const B: usize = 3;
const GROUPS: usize = 12;

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A problem to train on: features (row-major), costs `n x l`, the three splits.
struct Bench {
    pair: bool,
    d: usize,
    l: usize,
    x: Vec<f64>,
    costs: Vec<f64>,
    train: Vec<usize>,
    val: Vec<usize>,
    test: Vec<usize>,
}

impl Bench {
    fn phi(&self) -> Phi<'_> {
        let n = self.costs.len() / self.l;
        if self.pair {
            Phi::Pair {
                n,
                l: self.l,
                d: self.d,
                x: &self.x,
            }
        } else {
            Phi::Env {
                n,
                d: self.d,
                x: &self.x,
            }
        }
    }
}

fn read_table(dir: &str) -> lp::table::Table {
    let path = format!("{dir}/data.parquet");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    lp::io::read_parquet(bytes)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .0
}

/// Loads a real problem with the train stage's own loaders (`lp::stages::data`).
fn load(spec: &str) -> Bench {
    use lp::stages::data::{Features, Problem};
    let dirs: Vec<&str> = spec.split(',').map(str::trim).collect();
    assert_eq!(dirs.len(), 3, "LP_BENCH_DATA=COSTS,FEATURES,SPLIT");
    let (ct, ft, st) = (
        read_table(dirs[0]),
        read_table(dirs[1]),
        read_table(dirs[2]),
    );
    let p = Problem::from_tables(&ct, &st).unwrap_or_else(|e| panic!("costs/split: {e}"));
    let mut f = Features::from_table(&ft, &p).unwrap_or_else(|e| panic!("features: {e}"));
    if std::env::var("LP_BENCH_ELEMENT_WEIGHTS").is_ok_and(|v| v == "1") {
        f = f.with_element_weights(p.l);
    }
    Bench {
        pair: f.pair,
        d: f.d,
        l: p.l,
        train: p.rows(Split::Train),
        val: p.rows(Split::Validation),
        test: p.rows(Split::Test),
        x: f.x,
        costs: p.costs,
    }
}

fn env_usize(name: &str) -> Option<usize> {
    std::env::var(name).ok().map(|v| {
        v.trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}: {v:?} is not a number"))
    })
}

fn main() {
    let bench = match std::env::var("LP_BENCH_DATA") {
        Ok(spec) => load(&spec),
        Err(_) => generated(),
    };
    run(&bench);
}

/// Case C's sizes with planted structure (see the module doc).
fn generated() -> Bench {
    let n = N_TRAIN + N_VAL + N_TEST;
    let mut rng = SplitMix64::new(2024);
    // Group patterns over the features and each group's solving elements.
    let patterns: Vec<Vec<f64>> = (0..GROUPS)
        .map(|_| (0..D).map(|_| 0.2 * rng.next_f64()).collect())
        .collect();
    let solvers: Vec<Vec<usize>> = (0..GROUPS)
        .map(|_| {
            (0..3)
                .map(|_| (rng.next_u64() % L as u64) as usize)
                .collect()
        })
        .collect();
    let mut x = vec![0.0; n * D];
    let mut costs = vec![0.0; n * L];
    for i in 0..n {
        // Skewed group frequencies: the first groups are common, the last rare.
        let g = ((rng.next_f64().powf(1.7)) * GROUPS as f64) as usize % GROUPS;
        for c in 0..D {
            x[i * D + c] = (patterns[g][c] + 0.08 * rng.next_f64()).max(0.0);
        }
        for j in 0..L {
            let base = 4.0 + 8.0 * rng.next_f64();
            costs[i * L + j] = base.min(10.0);
        }
        // The group's elements solve it (at least one, often several: ties at 0).
        let first = (rng.next_u64() % 3) as usize;
        for (k, &j) in solvers[g].iter().enumerate() {
            if k == first || rng.next_f64() < 0.5 {
                costs[i * L + j] = 0.0;
            } else {
                costs[i * L + j] = 1.0 + 2.0 * rng.next_f64();
            }
        }
        // A generally decent element (a static list can use it).
        costs[i * L + 7] = costs[i * L + 7].min(2.0 + 2.0 * rng.next_f64());
    }
    Bench {
        pair: false,
        d: D,
        l: L,
        x,
        costs,
        train: (0..N_TRAIN).collect(),
        val: (N_TRAIN..N_TRAIN + N_VAL).collect(),
        test: (N_TRAIN + N_VAL..n).collect(),
    }
}

fn run(bench: &Bench) {
    let (l, costs, train, val, test) =
        (bench.l, &bench.costs, &bench.train, &bench.val, &bench.test);
    let phi = bench.phi();
    let levels = env_usize("LP_BENCH_LEVELS").unwrap_or(B);
    let surrogates: Vec<Surrogate> = match std::env::var("LP_BENCH_SURROGATES") {
        Ok(v) => v
            .split(',')
            .map(|s| match s.trim() {
                "hinge" => Surrogate::Hinge,
                "square" => Surrogate::Square,
                other => panic!("LP_BENCH_SURROGATES: unknown {other:?}"),
            })
            .collect(),
        Err(_) => vec![Surrogate::Hinge, Surrogate::Square],
    };
    let per_lambda = std::env::var("LP_BENCH_PER_LAMBDA").is_ok_and(|v| v == "1");
    let folds = env_usize("LP_BENCH_FOLDS");
    let lambdas: Vec<f64> = match std::env::var("LP_BENCH_LAMBDAS") {
        Ok(list) => list
            .split(',')
            .map(|v| {
                v.trim()
                    .parse()
                    .unwrap_or_else(|_| panic!("LP_BENCH_LAMBDAS: {v:?} is not a number"))
            })
            .collect(),
        Err(_) => (-3..=3).map(|e| 10f64.powi(e)).collect(),
    };
    let opts = SolverOpts {
        max_iter: env_usize("LP_BENCH_MAX_ITER").unwrap_or(2000),
        ..SolverOpts::default()
    };
    println!(
        "train_levels: N = {}/{}/{}, {} d = {}, L = {l}, levels = {levels}, \
         lambdas = {lambdas:?}, cap {} products, cores = {}",
        train.len(),
        val.len(),
        test.len(),
        if bench.pair { "phi(x, xi)" } else { "phi(x)" },
        bench.d,
        opts.max_iter,
        std::thread::available_parallelism().map_or(1, |p| p.get())
    );
    let stat = static_list(costs, l, train, levels).unwrap();
    for b in 1..=levels {
        let v = static_list_losses(costs, l, &stat[..b], test).unwrap();
        println!("static list of {b}: test loss {:.4}", mean(&v));
    }
    let t_all = Instant::now();
    for &sur in &surrogates {
        let mut previous: Vec<Vec<u32>> = Vec::new();
        let mut previous_oof: Vec<Vec<u32>> = Vec::new();
        for k in 1..=levels {
            if per_lambda {
                let m = best_so_far(costs, l, &previous).unwrap();
                let losses = marginal_losses(costs, l, &m).unwrap();
                for &lambda in &lambdas {
                    let t = Instant::now();
                    let f = fit(&phi, &losses, train, l, sur, lambda, &opts).unwrap();
                    let secs = t.elapsed().as_secs_f64();
                    // Pairs with a positive loss whose score sits at the hinge's kink.
                    let s = f.scorer.scores(&phi, train).unwrap();
                    let kink = train
                        .iter()
                        .flat_map(|&i| (0..l).map(move |j| (i, j)))
                        .zip(&s)
                        .filter(|&((i, j), &v)| losses[i * l + j] > 0.0 && (1.0 + v).abs() < 1e-6)
                        .count();
                    println!(
                        "  {sur:6} level {k} lambda {lambda:.0e}: {secs:6.2} s, {:5} products, \
                         objective {:.6}, {}, {kink} pairs at the kink",
                        f.iterations,
                        f.objective,
                        if f.converged {
                            "certified"
                        } else {
                            "NOT certified"
                        }
                    );
                }
            }
            let t = Instant::now();
            let fit = match folds {
                Some(folds) => {
                    let cv = CrossFit {
                        marginals: &[Marginals::InSample, Marginals::OutOfFold],
                        bias: &[1.0],
                        // The last level's out-of-fold predictions are read by no level.
                        folds: if k < levels { folds } else { 0 },
                        previous_oof: &previous_oof,
                        progress: &NoProgress,
                    };
                    train_level_cv(
                        &phi, costs, l, train, val, &previous, &cv, sur, &lambdas, &opts,
                    )
                }
                None => train_level(&phi, costs, l, train, val, &previous, sur, &lambdas, &opts),
            }
            .unwrap();
            let secs = t.elapsed().as_secs_f64();
            previous.push(fit.predictions.clone());
            previous_oof.push(fit.oof_predictions.clone());
            let test_loss = mean(&list_losses(costs, l, &previous, test).unwrap());
            let per: Vec<String> = fit
                .per_lambda
                .iter()
                .map(|r| {
                    format!(
                        "{:.0e}:{:.3}/{}{}",
                        r.lambda,
                        r.validation_loss,
                        r.iterations,
                        if r.converged { "" } else { "!" }
                    )
                })
                .collect();
            println!(
                "{:6} level {k}: {secs:6.2} s, lambda {:.0e}, test list loss {test_loss:.4}; \
                 lambda:val/iters(! = not converged) {}",
                sur,
                fit.lambda,
                per.join(" ")
            );
        }
    }
    let total = t_all.elapsed().as_secs_f64();
    println!("total wall time {total:.2} s");
    match peak_rss_kib() {
        Some(k) => println!("peak RSS (VmHWM) {:.1} MiB", k as f64 / 1024.0),
        None => println!("peak RSS unavailable"),
    }
}
