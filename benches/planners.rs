//! Runs the 100 planners of Table 11 (case study D) on sampled or given environments and
//! reports, per family, the success rate, mean path length, state checks per second, time to
//! the first solution, and plans per second overall; optionally writes one JSON line per run
//! for a comparison with OMPL.
//!
//! Run: `cargo bench --bench planners` (plain `fn main`, `harness = false`, one thread). Rates
//! ("checks/s", "cpu ms") are per core, from the thread's CPU time (`clock_gettime`), so they
//! hold on a shared machine; "wall ms" and the JSON's `time_s` are wall clock, like OMPL's
//! time limit. "first ms" and "first chk" are the wall time and checks to the first solution,
//! averaged over the solved runs. Environment variables:
//!
//! - `LP_PLANNERS_N` (default 20): environments drawn from p(x) (`sample_env`, seed
//!   `LP_PLANNERS_SEED`, default 0), ignored with `LP_PLANNERS_ENVS`.
//! - `LP_PLANNERS_BUDGET` (default 10000): the budget, or a comma-separated list of budgets
//!   run one after the other, e.g. `2000,10000,50000`.
//! - `LP_PLANNERS_BUDGET_KIND`: `checks` (default, state checks), `time` (seconds of wall
//!   clock, e.g. `LP_PLANNERS_BUDGET=0.05`) or `calibrated` (each planner the checks OMPL's
//!   does in 0.05 s, `src/domains/planners/calibration.rs`, times `LP_PLANNERS_BUDGET`,
//!   default 1: the budget of `configs/planners.yaml`).
//! - `LP_PLANNERS_RESOLUTION` (default 0.001): the motion-validation resolution as a fraction
//!   of the space's maximum extent (OMPL's convention); an envs file's `resolution` wins.
//! - `LP_PLANNERS_ENVS=envs.json`: read environments instead of sampling them, in the format
//!   `{"bounds":[x0,x1,y0,y1],"start":[x,y],"goal":[x,y],"resolution":0.001,
//!   "envs":[{"env_id":0,"discs":[[x,y,r],...]},...]}`.
//! - `LP_PLANNERS_WRITE_ENVS=envs.json`: write the environments used in that format (to hand
//!   the same environments to the OMPL side).
//! - `LP_PLANNERS_OUT=results.jsonl`: one line per run, `{"impl":"lp","env_id":0,
//!   "planner":"RRTstar","config":1,"budget_kind":"checks","budget":10000,"solved":true,
//!   "length":2134.5,"checks":10000,"time_s":0.0012,"first_solution_checks":1234,
//!   "first_solution_time_s":0.0002,"progress":[[checks,best_length],...]}`.
//! - `LP_PLANNERS_FAMILIES=RRTstar,BITstar`: only these families (OMPL names).
//! - `LP_PLANNERS_CONFIGS=3,4`: only these configurations (1-10) of each family.
//! - `LP_PLANNERS_NN`: the nearest-neighbour structure, `kdtree` (default, kiddo) or `linear`
//!   (both give identical plans; only the speed differs). (A uniform grid of buckets was
//!   measured too: faster than kiddo only for LBT-RRT, 73 against 82 ms a plan at 134k
//!   checks, and far slower for RRT* Tunnel's clustered samples, so it went.)
//!
//! On a shared machine whose speed drifts (the same binary measured 5.3-7.1 ms a plan within
//! an hour on December 24), compare builds by alternating them several times and reading the
//! least time of each, and count instructions for a steadier second figure:
//! `LP_PLANNERS_BUDGET_KIND=calibrated LP_PLANNERS_N=2 valgrind --tool=cachegrind
//! --cache-sim=no target/release/deps/planners-<hash>` (about a minute; `cg_annotate` then
//! splits the count by function). Instruction counts miss branch and cache effects: a change
//! that cut them by 1.6% (the k-nearest selection on distance bits) gave no wall-clock gain,
//! so they rank candidates and the alternated times decide. Compare plans, not only times:
//! `LP_PLANNERS_OUT` of two builds must agree line for line outside the `time` fields.

use std::collections::BTreeMap;
use std::io::Write;
use std::time::Instant;

use lp::domains::planners::calibration;
use lp::planning::discs2d::DiscWorld;
use lp::planning::sbp::{nn, table11, Budget, Family, SolveOptions};
use lp::rng::Rng;
use serde_json::{json, Value};

// The domain's environment sampler is library code of the crate (`crate::planning`,
// `crate::rng`); these aliases let the bench compile the same file.
mod planning {
    pub use lp::planning::*;
}
mod rng {
    pub use lp::rng::*;
}
#[allow(dead_code, unused_imports)]
#[path = "../src/domains/planners/env.rs"]
mod env;

fn var(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.trim().is_empty())
}

fn die(msg: String) -> ! {
    eprintln!("planners bench: {msg}");
    std::process::exit(2)
}

struct Envs {
    resolution: f64,
    worlds: Vec<(u64, DiscWorld)>,
}

/// A JSON value with numbers parsed by `str::parse::<f64>` (correctly rounded), so that
/// coordinates written by any tool that prints shortest round-trip decimals (Python's `json`,
/// serde_json) come back bit for bit; serde_json's own float parser, without its
/// `float_roundtrip` feature, can be one ulp off.
#[derive(Debug, Clone)]
enum Json {
    Null,
    Bool,
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(Vec<(String, Json)>),
}

impl Json {
    fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(fields) => fields.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
    fn num(&self) -> Option<f64> {
        match self {
            Json::Num(x) => Some(*x),
            _ => None,
        }
    }
    fn arr(&self) -> Option<&[Json]> {
        match self {
            Json::Arr(v) => Some(v),
            _ => None,
        }
    }
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn err(&self, what: &str) -> String {
        format!("{what} at byte {}", self.i)
    }
    fn eat(&mut self, c: u8) -> Result<(), String> {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            Ok(())
        } else {
            Err(self.err(&format!("expected `{}`", c as char)))
        }
    }
    fn value(&mut self) -> Result<Json, String> {
        self.ws();
        match self.s.get(self.i) {
            Some(b'{') => {
                self.i += 1;
                let mut fields = Vec::new();
                self.ws();
                if self.s.get(self.i) == Some(&b'}') {
                    self.i += 1;
                    return Ok(Json::Obj(fields));
                }
                loop {
                    self.ws();
                    let Json::Str(k) = self.value()? else {
                        return Err(self.err("expected a key"));
                    };
                    self.eat(b':')?;
                    fields.push((k, self.value()?));
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {
                            self.i += 1;
                            return Ok(Json::Obj(fields));
                        }
                        _ => return Err(self.err("expected `,` or `}`")),
                    }
                }
            }
            Some(b'[') => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.s.get(self.i) == Some(&b']') {
                    self.i += 1;
                    return Ok(Json::Arr(items));
                }
                loop {
                    items.push(self.value()?);
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b']') => {
                            self.i += 1;
                            return Ok(Json::Arr(items));
                        }
                        _ => return Err(self.err("expected `,` or `]`")),
                    }
                }
            }
            Some(b'"') => {
                self.i += 1;
                let start = self.i;
                while self.i < self.s.len() && self.s[self.i] != b'"' {
                    if self.s[self.i] == b'\\' {
                        self.i += 1;
                    }
                    self.i += 1;
                }
                let text = String::from_utf8_lossy(&self.s[start..self.i.min(self.s.len())]);
                self.i += 1;
                Ok(Json::Str(text.into_owned()))
            }
            Some(b't') if self.s[self.i..].starts_with(b"true") => {
                self.i += 4;
                Ok(Json::Bool)
            }
            Some(b'f') if self.s[self.i..].starts_with(b"false") => {
                self.i += 5;
                Ok(Json::Bool)
            }
            Some(b'n') if self.s[self.i..].starts_with(b"null") => {
                self.i += 4;
                Ok(Json::Null)
            }
            Some(_) => {
                let start = self.i;
                while self.i < self.s.len()
                    && matches!(
                        self.s[self.i],
                        b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9'
                    )
                {
                    self.i += 1;
                }
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
                text.parse::<f64>()
                    .map(Json::Num)
                    .map_err(|_| self.err(&format!("bad number `{text}`")))
            }
            None => Err(self.err("unexpected end")),
        }
    }
}

fn read_envs(path: &str) -> Envs {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| die(format!("{path}: {e}")));
    let mut parser = Parser {
        s: text.as_bytes(),
        i: 0,
    };
    let v = parser
        .value()
        .unwrap_or_else(|e| die(format!("{path}: {e}")));
    let nums = |v: Option<&Json>, what: &str| -> Vec<f64> {
        v.and_then(Json::arr)
            .unwrap_or_else(|| die(format!("{path}: `{what}` must be an array of numbers")))
            .iter()
            .map(|x| {
                x.num()
                    .unwrap_or_else(|| die(format!("{path}: `{what}` holds a non-number")))
            })
            .collect()
    };
    let bounds = nums(v.get("bounds"), "bounds");
    let start = nums(v.get("start"), "start");
    let goal = nums(v.get("goal"), "goal");
    if bounds.len() != 4 || start.len() != 2 || goal.len() != 2 {
        die(format!("{path}: bounds needs 4 numbers, start and goal 2"));
    }
    let resolution = v.get("resolution").and_then(Json::num).unwrap_or(0.001);
    let list = v
        .get("envs")
        .and_then(Json::arr)
        .unwrap_or_else(|| die(format!("{path}: `envs` must be an array")));
    let mut worlds = Vec::new();
    for (i, e) in list.iter().enumerate() {
        let env_id = match e.get("env_id").and_then(Json::num) {
            Some(x) if x >= 0.0 && x.fract() == 0.0 => x as u64,
            Some(x) => die(format!("{path}: env {i}: bad env_id {x}")),
            None => i as u64,
        };
        let discs: Vec<[f64; 3]> = e
            .get("discs")
            .and_then(Json::arr)
            .unwrap_or_else(|| die(format!("{path}: env {env_id}: `discs` must be an array")))
            .iter()
            .map(|d| {
                let d = nums(Some(d), "discs");
                if d.len() != 3 {
                    die(format!("{path}: env {env_id}: a disc needs [x, y, r]"));
                }
                [d[0], d[1], d[2]]
            })
            .collect();
        let w = DiscWorld::new(
            [bounds[0], bounds[1], bounds[2], bounds[3]],
            [start[0], start[1]],
            [goal[0], goal[1]],
            discs,
        )
        .unwrap_or_else(|e| die(format!("{path}: env {env_id}: {e}")));
        worlds.push((env_id, w));
    }
    Envs { resolution, worlds }
}

fn write_envs(path: &str, envs: &Envs) {
    let first = envs.worlds.first().map(|(_, w)| w);
    let (bounds, start, goal) = match first {
        Some(w) => (w.bounds().to_vec(), w.start().to_vec(), w.goal().to_vec()),
        None => (
            vec![0.0, 2000.0, 0.0, 2000.0],
            vec![0.0, 1000.0],
            vec![2000.0, 1000.0],
        ),
    };
    let list: Vec<Value> = envs
        .worlds
        .iter()
        .map(|(id, w)| json!({"env_id": id, "discs": w.discs()}))
        .collect();
    let doc = json!({
        "bounds": bounds, "start": start, "goal": goal,
        "resolution": envs.resolution, "envs": list,
    });
    std::fs::write(path, serde_json::to_string(&doc).unwrap_or_default() + "\n")
        .unwrap_or_else(|e| die(format!("{path}: {e}")));
}

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

extern "C" {
    fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
}

/// This thread's CPU time in seconds (POSIX `CLOCK_THREAD_CPUTIME_ID`, 3 on Linux; 0 when
/// unavailable), so that rates are per core even on a loaded machine, where wall time also
/// counts waiting for a core.
fn cpu_s() -> f64 {
    let mut t = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer; std links libc.
    let rc = unsafe { clock_gettime(3, &mut t) };
    if rc == 0 {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

#[derive(Default)]
struct Stats {
    runs: u64,
    solved: u64,
    length_sum: f64,
    checks: u64,
    time: f64,
    cpu: f64,
    first_time_sum: f64,
    first_checks_sum: f64,
}

fn main() {
    let seed: u64 = var("LP_PLANNERS_SEED")
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| die(format!("bad LP_PLANNERS_SEED {v}")))
        })
        .unwrap_or(0);
    let kind = var("LP_PLANNERS_BUDGET_KIND").unwrap_or_else(|| "checks".into());
    if !["checks", "time", "calibrated"].contains(&kind.as_str()) {
        die(format!(
            "LP_PLANNERS_BUDGET_KIND must be checks, time or calibrated, got {kind}"
        ));
    }
    let budgets: Vec<f64> = var("LP_PLANNERS_BUDGET")
        .unwrap_or_else(|| match kind.as_str() {
            "time" => "0.05".into(),
            "calibrated" => "1".into(),
            _ => "10000".into(),
        })
        .split(',')
        .map(|b| {
            b.trim()
                .parse()
                .unwrap_or_else(|_| die(format!("bad LP_PLANNERS_BUDGET entry {b}")))
        })
        .collect();
    let families: Option<Vec<Family>> = var("LP_PLANNERS_FAMILIES").map(|list| {
        list.split(',')
            .map(|f| {
                Family::from_name(f.trim())
                    .unwrap_or_else(|| die(format!("unknown family {f} in LP_PLANNERS_FAMILIES")))
            })
            .collect()
    });
    let nn_kind = var("LP_PLANNERS_NN").unwrap_or_else(|| "kdtree".into());
    if !["kdtree", "kiddo", "linear"].contains(&nn_kind.as_str()) {
        die(format!(
            "LP_PLANNERS_NN must be kdtree, kiddo or linear, got {nn_kind}"
        ));
    }
    let mut envs = match var("LP_PLANNERS_ENVS") {
        Some(path) => read_envs(&path),
        None => {
            let n: u64 = var("LP_PLANNERS_N")
                .map(|v| {
                    v.parse()
                        .unwrap_or_else(|_| die(format!("bad LP_PLANNERS_N {v}")))
                })
                .unwrap_or(20);
            let params = env::EnvParams::default();
            let worlds = (0..n)
                .map(|id| {
                    let w = env::sample_env(seed, id, &params)
                        .unwrap_or_else(|e| die(format!("env {id}: {e}")));
                    (id, w)
                })
                .collect();
            Envs {
                resolution: 0.001,
                worlds,
            }
        }
    };
    if var("LP_PLANNERS_ENVS").is_none() {
        if let Some(r) = var("LP_PLANNERS_RESOLUTION") {
            envs.resolution = r
                .parse()
                .unwrap_or_else(|_| die(format!("bad LP_PLANNERS_RESOLUTION {r}")));
        }
    }
    if let Some(path) = var("LP_PLANNERS_WRITE_ENVS") {
        write_envs(&path, &envs);
    }
    let mut out = var("LP_PLANNERS_OUT").map(|path| {
        let f = std::fs::File::create(&path).unwrap_or_else(|e| die(format!("{path}: {e}")));
        (path, std::io::BufWriter::new(f))
    });

    // Configurations 1..10 within each family (Table 11's numbering).
    let configs: Option<Vec<usize>> = var("LP_PLANNERS_CONFIGS").map(|list| {
        list.split(',')
            .map(|c| match c.trim().parse() {
                Ok(c @ 1..=10) => c,
                _ => die(format!(
                    "bad configuration {c} in LP_PLANNERS_CONFIGS (1-10)"
                )),
            })
            .collect()
    });
    let library: Vec<(usize, lp::planning::sbp::PlannerSpec)> = table11()
        .into_iter()
        .enumerate()
        .filter(|(_, s)| families.as_ref().is_none_or(|f| f.contains(&s.family())))
        .filter(|(i, _)| configs.as_ref().is_none_or(|c| c.contains(&(i % 10 + 1))))
        .collect();
    // The exact shortest paths, for the reader's reference.
    let optimum: Vec<f64> = envs
        .worlds
        .iter()
        .map(|(_, w)| w.shortest_path().map_or(f64::NAN, |p| p.length))
        .collect();
    let reachable = optimum.iter().filter(|l| l.is_finite()).count();
    println!(
        "case D planners: {} environments ({} with a path, mean exact length {:.1}), {} planners, resolution {}, nn {nn_kind}",
        envs.worlds.len(),
        reachable,
        optimum.iter().filter(|l| l.is_finite()).sum::<f64>() / reachable.max(1) as f64,
        library.len(),
        envs.resolution
    );

    // Raw state-check throughput on these environments: random states, and motions of 200
    // units through the motion validator (the work a planner's check budget counts).
    {
        let mut rng = Rng::derive(seed, "bench-checks", &[]);
        let (mut n, mut valid) = (0u64, 0u64);
        let started = Instant::now();
        for (_, w) in &envs.worlds {
            for _ in 0..200_000 {
                let p = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
                valid += w.is_valid(&p) as u64;
                n += 1;
            }
        }
        let states = started.elapsed().as_secs_f64();
        let opts = SolveOptions::checks(u64::MAX);
        let (mut motions, mut checks) = (0u64, 0u64);
        let started = Instant::now();
        for (_, w) in &envs.worlds {
            let mut si = lp::planning::sbp::SpaceInformation::new(
                w.space(),
                w,
                &SolveOptions {
                    resolution: envs.resolution,
                    ..opts
                },
            )
            .unwrap_or_else(|e| die(format!("{e}")));
            for _ in 0..5_000 {
                let a = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
                let t = rng.range(0.0, std::f64::consts::TAU);
                let b = [a[0] + 200.0 * t.cos(), a[1] + 200.0 * t.sin()];
                si.check_motion(&a, &b);
                motions += 1;
            }
            checks += si.checks();
        }
        let motion_time = started.elapsed().as_secs_f64();
        println!(
            "state checks: {:.3e}/s on random states ({:.0}% valid); {:.3e}/s inside motions of 200 ({:.1} checks per motion)",
            n as f64 / states,
            100.0 * valid as f64 / n as f64,
            checks as f64 / motion_time,
            checks as f64 / motions as f64
        );
    }

    for &budget in &budgets {
        let opts = SolveOptions {
            budget: if kind == "time" {
                Budget::WallClock(budget)
            } else {
                Budget::Checks(budget as u64)
            },
            resolution: envs.resolution,
            record_edges: false,
        };
        let mut per_family: BTreeMap<Family, Stats> = BTreeMap::new();
        let started = Instant::now();
        let mut plans = 0u64;
        for (wi, (env_id, w)) in envs.worlds.iter().enumerate() {
            let (space, problem) = (w.space(), w.problem());
            for (element_id, spec) in &library {
                let mut rng = Rng::derive(seed, "costs", &[*env_id, *element_id as u64]);
                let mut opts = opts;
                if kind == "calibrated" {
                    let c = calibration::checks_in_50ms(spec.family(), spec.config().unwrap_or(1));
                    opts.budget = Budget::Checks(((c as f64 * budget).round() as u64).max(1));
                }
                let cpu0 = cpu_s();
                let r = match nn_kind.as_str() {
                    "linear" => {
                        spec.solve_with::<2, _, nn::Linear<2>>(&space, w, &problem, &opts, &mut rng)
                    }

                    _ => spec.solve(&space, w, &problem, &opts, &mut rng),
                }
                .unwrap_or_else(|e| die(format!("{}: {e}", spec.label())));
                let cpu = cpu_s() - cpu0;
                plans += 1;
                let st = per_family.entry(spec.family()).or_default();
                st.cpu += cpu;
                st.runs += 1;
                st.checks += r.checks;
                st.time += r.time_s;
                if r.solved {
                    st.solved += 1;
                    st.length_sum += r.length;
                    st.first_time_sum += r.first_solution_time_s.unwrap_or(0.0);
                    st.first_checks_sum += r.first_solution_checks.unwrap_or(0) as f64;
                }
                if let Some((path, f)) = out.as_mut() {
                    let line = json!({
                        "impl": "lp",
                        "seed": seed,
                        "env_id": env_id,
                        "planner": spec.name(),
                        "config": spec.config(),
                        "budget_kind": kind,
                        "budget": if kind == "time" { json!(budget) } else { json!(budget as u64) },
                        "solved": r.solved,
                        "length": if r.solved { json!(r.length) } else { Value::Null },
                        "checks": r.checks,
                        "time_s": r.time_s,
                        "first_solution_checks": r.first_solution_checks,
                        "first_solution_time_s": r.first_solution_time_s,
                        "progress": r.progress.iter().map(|&(c, l)| json!([c, l])).collect::<Vec<_>>(),
                        "exact_length": if optimum[wi].is_finite() { json!(optimum[wi]) } else { Value::Null },
                    });
                    writeln!(f, "{line}").unwrap_or_else(|e| die(format!("{path}: {e}")));
                }
            }
        }
        let wall = started.elapsed().as_secs_f64();
        let cpu: f64 = per_family.values().map(|st| st.cpu).sum();
        println!();
        println!(
            "budget {budget} {kind}: {plans} plans in {wall:.2} s wall = {:.0} plans/s; {cpu:.2} s CPU = {:.0} plans/s per core ({:.3} ms/plan)",
            plans as f64 / wall,
            plans as f64 / cpu.max(1e-12),
            1e3 * cpu / plans.max(1) as f64
        );
        println!(
            "{:<16} {:>8} {:>10} {:>12} {:>10} {:>10} {:>10} {:>10}",
            "family",
            "success",
            "mean len",
            "checks/s",
            "cpu ms",
            "wall ms",
            "first ms",
            "first chk"
        );
        let (mut all_checks, mut all_cpu) = (0u64, 0.0);
        for (f, st) in &per_family {
            all_checks += st.checks;
            all_cpu += st.cpu;
            let solved = st.solved.max(1) as f64;
            println!(
                "{:<16} {:>7.1}% {:>10.1} {:>12.3e} {:>10.3} {:>10.3} {:>10.3} {:>10.0}",
                f.name(),
                100.0 * st.solved as f64 / st.runs as f64,
                if st.solved > 0 {
                    st.length_sum / solved
                } else {
                    f64::NAN
                },
                st.checks as f64 / st.cpu.max(1e-12),
                1e3 * st.cpu / st.runs as f64,
                1e3 * st.time / st.runs as f64,
                1e3 * st.first_time_sum / solved,
                st.first_checks_sum / solved,
            );
        }
        println!(
            "{:<16} {:>8} {:>10} {:>12.3e} {:>10.3}",
            "all",
            "",
            "",
            all_checks as f64 / all_cpu.max(1e-12),
            1e3 * all_cpu / plans.max(1) as f64
        );
    }
    if let Some((path, mut f)) = out {
        f.flush().unwrap_or_else(|e| die(format!("{path}: {e}")));
        println!("wrote {path}");
    }
}
