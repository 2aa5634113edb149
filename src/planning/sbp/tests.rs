//! Planner tests on disc worlds: paths are valid and connect start to goal, no path beats the
//! exact shortest path, the optimising planners approach it, walled-in starts fail, seeds
//! reproduce, and the work counter counts exactly.

use super::*;
use crate::planning::discs2d::DiscWorld;

/// A disc world like case study D's, drawn here (planning knows nothing of the domain).
fn world(seed: u64, n: usize, r_lo: f64, r_hi: f64) -> DiscWorld {
    let mut rng = Rng::derive(seed, "sbp-test-world", &[]);
    let r = rng.range(r_lo, r_hi);
    let mut discs = Vec::new();
    while discs.len() < n {
        let c = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0), r];
        let covers = |p: [f64; 2]| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) <= r * r;
        if !covers([0.0, 1000.0]) && !covers([2000.0, 1000.0]) {
            discs.push(c);
        }
    }
    discs.push([1000.0, 1000.0, 7.0]);
    DiscWorld::case_d(discs).unwrap()
}

/// Discs overlapping in a ring around the start, closed by the left wall.
fn walled_in() -> DiscWorld {
    let discs = (0..12)
        .map(|k| {
            let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 11.0;
            [200.0 * a.cos(), 1000.0 + 200.0 * a.sin(), 60.0]
        })
        .collect();
    DiscWorld::case_d(discs).unwrap()
}

/// How deep a path validated at segment length `s` may cut into a disc of radius `r`: a chord
/// of length `s` between two valid states reaches `r - sqrt(r^2 - (s/2)^2)` inside.
fn sagitta(r: f64, s: f64) -> f64 {
    r - (r * r - (s / 2.0).powi(2)).max(0.0).sqrt()
}

/// Checks that the motion `a -> b` is clear of the discs under a check 100 times finer than
/// the validation resolution, up to the sagitta that resolution allows.
fn check_edge(w: &DiscWorld, a: &[f64; 2], b: &[f64; 2], what: &str) {
    let lvs = DEFAULT_RESOLUTION * w.space().maximum_extent();
    let r_min = w.discs().iter().map(|d| d[2]).fold(f64::INFINITY, f64::min);
    let tol = sagitta(r_min, lvs) + 1e-9;
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let n = ((len / (lvs / 100.0)).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        assert!(
            w.clearance(&p) >= -tol,
            "{what}: edge point {p:?} is {} inside a disc",
            -w.clearance(&p)
        );
    }
}

/// Checks a solved result: starts at the start, ends at the goal, every state valid, every
/// edge clear of the discs under a check 100 times finer than the validation resolution (up to
/// the sagitta the resolution allows), the length consistent, and not shorter than the exact
/// shortest path (up to what clipping disc boundaries can save).
fn check_path(w: &DiscWorld, r: &SolveResult<2>, exact: f64, what: &str) {
    let lvs = DEFAULT_RESOLUTION * w.space().maximum_extent();
    assert!(r.solved, "{what}: not solved");
    assert_eq!(r.status, Status::ExactSolution, "{what}");
    assert_eq!(
        r.path[0],
        w.start(),
        "{what}: path does not start at the start"
    );
    assert_eq!(
        *r.path.last().unwrap(),
        w.goal(),
        "{what}: path does not end at the goal"
    );
    for s in &r.path {
        assert!(w.is_valid_brute(s), "{what}: invalid state {s:?}");
    }
    for e in r.path.windows(2) {
        check_edge(w, &e[0], &e[1], what);
    }
    assert!((path_length(&r.path) - r.length).abs() < 1e-6 * r.length.max(1.0));
    let r_min = w.discs().iter().map(|d| d[2]).fold(f64::INFINITY, f64::min);
    // Cutting a boundary arc by a chord of length s saves at most s^3 / (24 r^2) per chord.
    let slack = r.path.len() as f64 * lvs.powi(3) / (24.0 * r_min * r_min) + 1e-6;
    assert!(
        r.length >= exact - slack,
        "{what}: length {} below the exact {exact}",
        r.length
    );
    if let Some(f) = r.first_solution_checks {
        assert!(f <= r.checks);
    }
    assert!(r
        .progress
        .windows(2)
        .all(|p| p[0].0 <= p[1].0 && p[1].1 < p[0].1));
    // The trace records improvements; the final path is the last of them (LBT-RRT's goal
    // cost can also rise when a repair moves an ancestor, so there it is only bounded).
    let best = r.progress.last().unwrap().1;
    assert!(
        best <= r.length * (1.0 + 1e-9),
        "{what}: best {best} > final {}",
        r.length
    );
    if !what.contains("LBTRRT") {
        assert!((best - r.length).abs() < 1e-6 * r.length, "{what}");
    }
}

/// One representative configuration per family (Table 11 index), and one more for the
/// families whose configs differ in kind.
const REPRESENTATIVES: [usize; 14] = [4, 14, 24, 30, 34, 44, 50, 56, 61, 67, 75, 81, 90, 97];

fn spec(i: usize) -> PlannerSpec {
    table11()[i].clone()
}

#[test]
fn table11_has_the_papers_100_planners() {
    let t = table11();
    assert_eq!(t.len(), 100);
    for (i, s) in t.iter().enumerate() {
        assert_eq!(s.family(), Family::ALL[i / 10]);
        assert_eq!(s.config(), Some((i % 10 + 1) as u32));
    }
    assert_eq!(t[9].get("range"), Some(2000.0));
    assert_eq!(t[0].get("goal_bias"), Some(0.05));
    assert_eq!(t[33].get("frontier_node_ratio"), Some(1.0));
    assert_eq!(t[32].get("init_temperature"), Some(0.1));
    assert_eq!(t[41].get("epsilon"), Some(0.005));
    assert_eq!(t[53].get("rewire_factor"), Some(10.0));
    assert_eq!(t[54].get("range"), Some(1000.0));
    assert_eq!(t[69].get("rewire_factor"), Some(10.0));
    assert_eq!(t[60].get("range"), Some(0.0)); // Informed RRT*: OMPL's default range
    assert_eq!(t[72].get("tunnel_half_width"), Some(50.0));
    assert_eq!(t[83].get("obstacle_threshold"), Some(90.0));
    assert_eq!(t[90].get("samples_per_batch"), Some(4000.0));
    assert_eq!(t[99].get("samples_per_batch"), Some(8000.0));
    assert_eq!(t[99].get("rewire_factor"), Some(10.0));
    assert_eq!(t[99].name(), "BITstar");
    assert!(t[70].label().starts_with("RRTstarTunnel{range=2000"));
}

#[test]
fn specs_are_validated_with_clear_errors() {
    assert!(matches!(
        PlannerSpec::new("PRM", &[]),
        Err(SpecError::UnknownFamily(_))
    ));
    let e = PlannerSpec::new("RRT", &[("rewire_factor", 1.0)]).unwrap_err();
    assert!(e.to_string().contains("rewire_factor") && e.to_string().contains("range"));
    let e = PlannerSpec::new("RRTstar", &[("range", -1.0)]).unwrap_err();
    assert!(matches!(e, SpecError::BadValue { param: "range", .. }));
    assert!(PlannerSpec::new("BITstar", &[("samples_per_batch", 10.5)]).is_err());
    assert!(PlannerSpec::new("RRT", &[("goal_bias", 1.5)]).is_err());
    assert!(PlannerSpec::new("RRT", &[("goal_bias", f64::NAN)]).is_err());
    assert!(PlannerSpec::new("RRT", &[("range", 1.0), ("range", 2.0)]).is_err());
    assert!(PlannerSpec::new("TRRT", &[("init_temperature", 0.0)]).is_err());
    let s = PlannerSpec::new("RRT*", &[("rewire_factor", 3.0)]).unwrap();
    assert_eq!(s.family(), Family::RrtStar);
    assert_eq!(s.get("rewire_factor"), Some(3.0));
    assert_eq!(s.get("goal_bias"), Some(0.05));
    // Bad options are errors, not panics.
    let w = world(1, 5, 10.0, 50.0);
    let bad = SolveOptions {
        resolution: 0.0,
        ..SolveOptions::checks(10)
    };
    let mut rng = Rng::derive(1, "t", &[]);
    assert!(s
        .solve(&w.space(), &w, &w.problem(), &bad, &mut rng)
        .is_err());
    let nan = Problem {
        start: [f64::NAN, 0.0],
        goal: [1.0, 1.0],
    };
    assert!(s
        .solve(&w.space(), &w, &nan, &SolveOptions::checks(10), &mut rng)
        .is_err());
}

#[test]
fn every_family_finds_valid_paths_no_shorter_than_the_exact_one() {
    let worlds = [world(1, 40, 10.0, 150.0), world(2, 40, 10.0, 60.0)];
    for (wi, w) in worlds.iter().enumerate() {
        let exact = w.shortest_path().expect("a path exists").length;
        for &i in &REPRESENTATIVES {
            let s = spec(i);
            let mut rng = Rng::derive(9, "costs", &[wi as u64, i as u64]);
            let r = s
                .solve(
                    &w.space(),
                    w,
                    &w.problem(),
                    &SolveOptions::checks(100_000),
                    &mut rng,
                )
                .unwrap();
            let what = format!("world {wi}, {} config {:?}", s.name(), s.config());
            check_path(w, &r, exact, &what);
        }
    }
}

#[test]
fn every_family_fails_when_the_start_is_walled_in() {
    let w = walled_in();
    assert!(w.shortest_path().is_none());
    for &i in &REPRESENTATIVES {
        let s = spec(i);
        let mut rng = Rng::derive(3, "costs", &[0, i as u64]);
        let r = s
            .solve(
                &w.space(),
                &w,
                &w.problem(),
                &SolveOptions::checks(20_000),
                &mut rng,
            )
            .unwrap();
        assert!(!r.solved, "{} solved a walled-in start", s.label());
        assert_eq!(r.status, Status::Timeout);
        assert!(r.path.is_empty() && r.length.is_infinite());
        assert!(r.checks >= 20_000);
    }
}

#[test]
fn optimising_planners_approach_the_exact_shortest_path() {
    // Few, small discs: the optimum wraps a handful of them and the planners converge fast.
    let w = DiscWorld::case_d(vec![
        [1000.0, 1000.0, 7.0],
        [600.0, 1050.0, 120.0],
        [1400.0, 950.0, 120.0],
        [1000.0, 700.0, 150.0],
    ])
    .unwrap();
    let exact = w.shortest_path().unwrap().length;
    // (Table 11 index, check budget, allowed excess over the optimum.)
    for (i, budget, within) in [
        (50usize, 200_000u64, 0.03), // RRT*, range 2000, rewire 1
        (64, 100_000, 0.02),         // Informed RRT*, rewire 5
        (90, 50_000, 0.02),          // BIT*, 4000 per batch, rewire 1
    ] {
        let s = spec(i);
        let mut rng = Rng::derive(4, "costs", &[0, i as u64]);
        let r = s
            .solve(
                &w.space(),
                &w,
                &w.problem(),
                &SolveOptions::checks(budget),
                &mut rng,
            )
            .unwrap();
        check_path(&w, &r, exact, s.name());
        assert!(
            r.length <= exact * (1.0 + within),
            "{}: {} vs exact {exact}",
            s.label(),
            r.length
        );
        assert!(r.progress.len() >= 2, "{} never improved", s.name());
    }
}

#[test]
fn the_same_seed_gives_the_same_path() {
    let w = world(5, 40, 10.0, 150.0);
    for &i in &REPRESENTATIVES {
        let s = spec(i);
        let run = |seed: u64| {
            let mut rng = Rng::derive(seed, "costs", &[5, i as u64]);
            s.solve(
                &w.space(),
                &w,
                &w.problem(),
                &SolveOptions::checks(30_000),
                &mut rng,
            )
            .unwrap()
        };
        let (a, b) = (run(1), run(1));
        assert_eq!(a.path, b.path, "{}", s.label());
        assert_eq!(a.checks, b.checks);
        assert_eq!(a.progress, b.progress);
        assert_eq!(a.iterations, b.iterations);
    }
}

#[test]
fn the_kd_tree_and_the_linear_scan_give_the_same_plans() {
    let w = world(6, 40, 10.0, 150.0);
    for &i in &REPRESENTATIVES {
        let s = spec(i);
        let opts = SolveOptions::checks(15_000);
        let mut r1 = Rng::derive(2, "costs", &[6, i as u64]);
        let mut r2 = r1.clone();
        let a = s
            .solve_with::<2, _, nn::KdTree<2>>(&w.space(), &w, &w.problem(), &opts, &mut r1)
            .unwrap();
        let b = s
            .solve_with::<2, _, nn::Linear<2>>(&w.space(), &w, &w.problem(), &opts, &mut r2)
            .unwrap();
        assert_eq!(a.path, b.path, "{}", s.label());
        assert_eq!(a.checks, b.checks, "{}", s.label());
    }
}

#[test]
fn the_work_counter_counts_exactly() {
    let lvs = DEFAULT_RESOLUTION * 2000.0 * 2f64.sqrt();
    let n_straight = (2000.0 / lvs).ceil() as u64; // 708 segments
    assert_eq!(n_straight, 708);
    let empty = DiscWorld::case_d(vec![]).unwrap();
    let mut rng = Rng::derive(1, "t", &[]);
    // RRT that always samples the goal, range 2000: the start check, then one motion of 708
    // segments (707 interior states and the goal), and it is solved.
    let rrt = PlannerSpec::new("RRT", &[("range", 2000.0), ("goal_bias", 1.0)]).unwrap();
    let r = rrt
        .solve(
            &empty.space(),
            &empty,
            &empty.problem(),
            &SolveOptions::checks(1_000_000),
            &mut rng,
        )
        .unwrap();
    assert!(r.solved);
    assert_eq!(r.checks, 1 + 708);
    assert_eq!(r.path.len(), 2);
    assert_eq!(r.first_solution_checks, Some(709));
    // BIT*: the goal and the start (2), then its first edge, start to goal (708), which is the
    // straight line, so it stops.
    let bit = PlannerSpec::new("BITstar", &[]).unwrap();
    let r = bit
        .solve(
            &empty.space(),
            &empty,
            &empty.problem(),
            &SolveOptions::checks(1_000_000),
            &mut rng,
        )
        .unwrap();
    assert!(r.solved);
    assert_eq!(r.checks, 2 + 708);
    assert!((r.length - 2000.0).abs() < 1e-9);
    // The centre disc blocks the straight motion at its first bisection midpoint (state 354 of
    // 708 is at x = 1000 - 0.0113): each iteration spends the goal check and the midpoint.
    // With a budget of 101: the start, then 50 iterations of 2 checks.
    let centre = DiscWorld::case_d(vec![[1000.0, 1000.0, 7.0]]).unwrap();
    let r = rrt
        .solve(
            &centre.space(),
            &centre,
            &centre.problem(),
            &SolveOptions::checks(101),
            &mut rng,
        )
        .unwrap();
    assert!(!r.solved);
    assert_eq!(r.checks, 101);
    assert_eq!(r.iterations, 50);
    // An invalid start costs one check and stops every planner.
    let inside = DiscWorld::case_d(vec![[0.0, 1000.0, 50.0]]).unwrap();
    for &i in &REPRESENTATIVES {
        let s = spec(i);
        let r = s
            .solve(
                &inside.space(),
                &inside,
                &inside.problem(),
                &SolveOptions::checks(1000),
                &mut rng,
            )
            .unwrap();
        assert_eq!(r.status, Status::InvalidStart, "{}", s.name());
        let expected = if s.family() == Family::BitStar { 2 } else { 1 };
        assert_eq!(r.checks, expected, "{}", s.name());
    }
}

#[test]
fn wall_clock_budgets_stop() {
    let w = world(7, 40, 10.0, 150.0);
    for &i in &[0usize, 50, 97] {
        let s = spec(i);
        let mut rng = Rng::derive(1, "t", &[]);
        let r = s
            .solve(
                &w.space(),
                &w,
                &w.problem(),
                &SolveOptions::wall_clock(0.01),
                &mut rng,
            )
            .unwrap();
        // Generous: one iteration (or one BIT* batch) past the deadline.
        assert!(r.time_s < 1.0, "{}: {}", s.name(), r.time_s);
    }
}

/// The recorded edges of every one-tree family (RRT-Connect keeps two trees) form a tree
/// rooted at the start: one parent per node, none for the start, every node up its parents
/// to the start, every motion clear of the discs; a solution runs along them.
#[test]
fn recorded_edges_form_the_tree() {
    let w = world(8, 20, 10.0, 80.0);
    let key = |s: &[f64; 2]| (s[0].to_bits(), s[1].to_bits());
    let start = key(&w.start());
    let mut solved: Vec<String> = Vec::new();
    for i in (0..100).step_by(10).filter(|&i| i != 10) {
        let s = spec(i);
        let opts = SolveOptions {
            record_edges: true,
            ..SolveOptions::checks(20_000)
        };
        let mut rng = Rng::derive(1, "t", &[]);
        let r = s
            .solve(&w.space(), &w, &w.problem(), &opts, &mut rng)
            .unwrap();
        let what = s.name();
        let mut parent = std::collections::HashMap::new();
        for (a, b) in &r.edges {
            assert!(
                parent.insert(key(b), *a).is_none(),
                "{what}: node {b:?} has two parents"
            );
            check_edge(&w, a, b, what);
        }
        assert!(parent.len() >= 10, "{what}: {} edges", parent.len());
        assert!(
            !parent.contains_key(&start),
            "{what}: the start has a parent"
        );
        for &c in parent.keys() {
            let (mut at, mut steps) = (c, 0);
            while at != start {
                let up = parent.get(&at);
                at = key(up.unwrap_or_else(|| panic!("{what}: a second root above {c:?}")));
                steps += 1;
                assert!(steps <= parent.len(), "{what}: a cycle above {c:?}");
            }
        }
        if r.solved {
            solved.push(what.to_string());
            for e in r.path.windows(2) {
                assert_eq!(
                    parent.get(&key(&e[1])),
                    Some(&e[0]),
                    "{what}: path step {e:?}"
                );
            }
        }
    }
    // At 20,000 checks RRT, T-RRT and RRT* Obstacle find a path here; the two that stop at
    // their first solution must, so that the path check runs.
    for family in ["RRT", "TRRT"] {
        assert!(
            solved.iter().any(|s| s == family),
            "{family} did not solve: {solved:?}"
        );
    }
}

/// The disc world without the motion validator's fast path.
struct StateByState<'a>(&'a DiscWorld);

impl StateValidityChecker<2> for StateByState<'_> {
    fn is_valid(&self, s: &[f64; 2]) -> bool {
        self.0.is_valid(s)
    }
    fn clearance(&self, s: &[f64; 2]) -> f64 {
        self.0.clearance(s)
    }
}

#[test]
fn the_fast_path_changes_neither_plans_nor_counts() {
    let w = world(10, 40, 10.0, 150.0);
    let slow = StateByState(&w);
    for &i in &REPRESENTATIVES {
        let s = spec(i);
        let opts = SolveOptions::checks(20_000);
        let rng = Rng::derive(3, "costs", &[10, i as u64]);
        let a = s
            .solve(&w.space(), &w, &w.problem(), &opts, &mut rng.clone())
            .unwrap();
        let b = s
            .solve(&w.space(), &slow, &w.problem(), &opts, &mut rng.clone())
            .unwrap();
        assert_eq!(a.path, b.path, "{}", s.label());
        assert_eq!(a.checks, b.checks, "{}", s.label());
        assert_eq!(a.progress, b.progress, "{}", s.label());
    }
}

#[test]
fn trrt_under_the_constant_cost_map_is_rrt_with_expansion_control() {
    // With OMPL's default objective every transition passes: a T-RRT whose expansion control
    // never refuses makes exactly RRT's plan (same draws, same extensions, same checks).
    let w = world(11, 40, 10.0, 150.0);
    let opts = SolveOptions::checks(50_000);
    for range in [200.0, 1000.0] {
        let rrt = PlannerSpec::new("RRT", &[("range", range)]).unwrap();
        let trrt = PlannerSpec::new(
            "TRRT",
            &[
                ("range", range),
                ("init_temperature", 0.1),
                ("frontier_node_ratio", 1e9),
            ],
        )
        .unwrap();
        let rng = Rng::derive(5, "costs", &[11]);
        let a = rrt
            .solve(&w.space(), &w, &w.problem(), &opts, &mut rng.clone())
            .unwrap();
        let b = trrt
            .solve(&w.space(), &w, &w.problem(), &opts, &mut rng.clone())
            .unwrap();
        assert!(a.solved);
        assert_eq!(a.path, b.path);
        assert_eq!(a.checks, b.checks);
        // Under path-length costs (weight 1) a cold start refuses motions until T has risen.
        let hot = PlannerSpec::new(
            "TRRT",
            &[
                ("range", range),
                ("init_temperature", 0.1),
                ("frontier_node_ratio", 1e9),
                ("path_length_weight", 1.0),
            ],
        )
        .unwrap();
        let c = hot
            .solve(&w.space(), &w, &w.problem(), &opts, &mut rng.clone())
            .unwrap();
        assert!(
            c.iterations > b.iterations,
            "{} vs {}",
            c.iterations,
            b.iterations
        );
    }
}
