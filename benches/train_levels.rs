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

use std::time::Instant;

use lp::learn::{
    list_losses, mean, static_list, static_list_losses, train_level, Phi, SolverOpts, SplitMix64,
    Surrogate,
};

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

fn main() {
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
    let train: Vec<usize> = (0..N_TRAIN).collect();
    let val: Vec<usize> = (N_TRAIN..N_TRAIN + N_VAL).collect();
    let test: Vec<usize> = (N_TRAIN + N_VAL..n).collect();
    let phi = Phi::Env { n, d: D, x: &x };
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
    let opts = SolverOpts::default();
    println!(
        "train_levels: N = {N_TRAIN}/{N_VAL}/{N_TEST}, d = {D} (+1 bias), L = {L}, B = {B}, \
         lambdas = {lambdas:?}, cores = {}",
        std::thread::available_parallelism().map_or(1, |p| p.get())
    );
    let stat = static_list(&costs, L, &train, B).unwrap();
    for b in 1..=B {
        let v = static_list_losses(&costs, L, &stat[..b], &test).unwrap();
        println!("static list of {b}: test loss {:.4}", mean(&v));
    }
    let t_all = Instant::now();
    for sur in [Surrogate::Hinge, Surrogate::Square] {
        let mut previous: Vec<Vec<u32>> = Vec::new();
        for k in 1..=B {
            let t = Instant::now();
            let fit = train_level(
                &phi, &costs, L, &train, &val, &previous, sur, &lambdas, &opts,
            )
            .unwrap();
            let secs = t.elapsed().as_secs_f64();
            previous.push(fit.predictions.clone());
            let test_loss = mean(&list_losses(&costs, L, &previous, &test).unwrap());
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
