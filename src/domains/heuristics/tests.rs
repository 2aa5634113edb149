use std::collections::VecDeque;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};

use super::cost::wrap_angle;
use super::*;
use crate::domains::NoProgress;
use crate::planning::arm2d::Lattice;
use crate::planning::mha_star::Graph;

fn small_sample(n: usize) -> SampleParams {
    SampleParams {
        n_train: n,
        n_validation: 0,
        n_test: 0,
        ..Default::default()
    }
}

fn small_library(n: usize) -> LibraryParams {
    LibraryParams {
        n_attractors: n,
        include_no_heuristic: true,
    }
}

#[derive(Default)]
struct Counter {
    total: AtomicU64,
    done: AtomicU64,
}

impl Progress for Counter {
    fn set_total(&self, total: u64) {
        self.total.store(total, Ordering::SeqCst);
    }
    fn inc(&self, n: u64) {
        self.done.fetch_add(n, Ordering::SeqCst);
    }
}

#[test]
fn defaults_are_the_papers_and_bad_params_name_their_key() {
    let s = SampleParams::default();
    assert_eq!(s.sizes().total(), 675 + 193 + 96);
    assert_eq!(LibraryParams::default().n_attractors, 99);
    assert_eq!(CostParams::default().max_expansions, 10_000);
    assert_eq!(CostParams::default().connectivity, Connectivity::OneJoint);
    assert_eq!(Heuristics.version("costs"), 2);
    assert_eq!(FeatureParams::default().dim().unwrap(), 1620);
    for p in [s.validate(), CostParams::default().validate()] {
        assert!(p.is_ok());
    }
    // Paths are relative to the section; the resolver adds the section.
    let bad = |r: Result<(), crate::params::ParamError>, key: &str| {
        let e = r.unwrap_err();
        assert_eq!(e.key(), key, "{e} should name {key}");
    };
    bad(
        SampleParams {
            n_train: 0,
            ..s.clone()
        }
        .validate(),
        "n_train",
    );
    bad(
        SampleParams {
            block_width: -1.0,
            ..s.clone()
        }
        .validate(),
        "block_width",
    );
    bad(
        SampleParams {
            x_range: [0.2, 0.1],
            ..s.clone()
        }
        .validate(),
        "x_range",
    );
    bad(
        SampleParams {
            y_upper: f64::NAN,
            ..s
        }
        .validate(),
        "y_upper",
    );
    bad(
        LibraryParams {
            n_attractors: 0,
            include_no_heuristic: false,
        }
        .validate(),
        "n_attractors",
    );
    let c = CostParams::default();
    bad(
        CostParams {
            w1: 0.5,
            ..c.clone()
        }
        .validate(),
        "w1",
    );
    bad(
        CostParams {
            w2: f64::INFINITY,
            ..c.clone()
        }
        .validate(),
        "w2",
    );
    bad(
        CostParams {
            max_expansions: 0,
            ..c.clone()
        }
        .validate(),
        "max_expansions",
    );
    bad(
        CostParams {
            scale_max: 0.0,
            ..c.clone()
        }
        .validate(),
        "scale_max",
    );
    bad(
        CostParams {
            lattice_resolution: 11,
            ..c
        }
        .validate(),
        "lattice_resolution",
    );
    let f = FeatureParams::default();
    bad(
        FeatureParams {
            bins: 0,
            ..f.clone()
        }
        .validate(),
        "bins",
    );
    bad(
        FeatureParams {
            px_per_unit: -3.0,
            ..f.clone()
        }
        .validate(),
        "px_per_unit",
    );
    bad(
        FeatureParams {
            cell_rows: 400,
            ..f.clone()
        }
        .validate(),
        "",
    );
    // Sizes far beyond any use fail here, before a stage allocates for them.
    let e = FeatureParams { bins: 100_000, ..f }.validate().unwrap_err();
    assert!(e.message.contains("the HoG has 18000000 dimensions"), "{e}");
    let lib = |n_attractors| LibraryParams {
        n_attractors,
        include_no_heuristic: true,
    };
    assert!(lib(100_000).validate().is_ok());
    bad(lib(100_001).validate(), "n_attractors");
    // An unknown connectivity names its key and the accepted values.
    let e =
        crate::params::parse_params::<CostParams>(serde_json::json!({"connectivity": "diagonal"}))
            .unwrap_err();
    assert_eq!(e.clone().within("costs").key(), "costs.connectivity");
    assert!(
        e.message
            .contains("unknown connectivity `diagonal` (expected one of: all_joints, one_joint)"),
        "{e}"
    );
    for c in ["all_joints", "one_joint"] {
        let p = crate::params::parse_params::<CostParams>(serde_json::json!({ "connectivity": c }))
            .unwrap();
        assert_eq!(p.connectivity.to_string(), c);
    }
    // Unknown keys are refused, missing keys defaulted.
    assert!(serde_json::from_str::<CostParams>(r#"{"w3": 1}"#).is_err());
    let p: CostParams = serde_json::from_str(r#"{"w1": 3}"#).unwrap();
    assert_eq!((p.w1, p.w2), (3.0, 2.0));
}

#[test]
fn sample_and_library_tables() {
    let d = Heuristics;
    let p = SampleParams {
        n_train: 5,
        n_validation: 2,
        n_test: 1,
        ..Default::default()
    };
    let t = d.sample(&p, 7).unwrap();
    let names: Vec<&str> = t.columns().iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "env_id",
            "split",
            "x_upper",
            "x_lower",
            "y_upper",
            "y_lower",
            "block_width",
            "block_height"
        ]
    );
    assert_eq!(t.u32("env_id").unwrap(), &[0, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(t.str("split").unwrap()[5], "validation");
    for x in t
        .f64("x_upper")
        .unwrap()
        .iter()
        .chain(t.f64("x_lower").unwrap())
    {
        assert!((-0.225..0.225).contains(x));
    }
    assert_eq!(t, d.sample(&p, 7).unwrap());
    assert_ne!(t, d.sample(&p, 8).unwrap());
    let envs = envs_from_table(&t).unwrap();
    assert_eq!(envs[3].blocks()[0].y_min, 0.15 - 0.1);

    let lib = d
        .library(&LibraryParams::default(), 7, &t, &NoProgress)
        .unwrap();
    assert_eq!(lib.n_rows(), 100);
    let els = elements_from_table(&lib).unwrap();
    assert_eq!(els[0].name, "no_heuristic");
    assert!(els[0].attractor.is_none() && !lib.bool("has_heuristic").unwrap()[0]);
    assert!(lib
        .f64_row("attractor", 0)
        .unwrap()
        .iter()
        .all(|v| v.is_nan()));
    for e in &els[1..] {
        assert!(e.attractor.unwrap().iter().all(|a| (-PI..PI).contains(a)));
    }
    // Attractor a is the same with or without the extra element.
    let lib2 = d
        .library(
            &LibraryParams {
                n_attractors: 99,
                include_no_heuristic: false,
            },
            7,
            &t,
            &NoProgress,
        )
        .unwrap();
    let els2 = elements_from_table(&lib2).unwrap();
    assert_eq!(els2.len(), 99);
    assert_eq!(els2[0].attractor, els[1].attractor);
    assert_eq!(els2[0].element_id, 0);
}

#[test]
fn attractor_heuristic_is_equation_26() {
    let a = [0.3, -1.0, 2.5];
    // At the attractor (any base angle): 0.5.
    assert!((attractor_heuristic([1.7, 0.3, -1.0, 2.5], a) - 0.5).abs() < 1e-15);
    // One joint off by 1 rad: 0.5 e.
    let h = attractor_heuristic([0.0, 1.3, -1.0, 2.5], a);
    assert!((h - 0.5 * 1f64.exp()).abs() < 1e-12);
    // Differences wrap: 2.5 vs -3.0 is 2 pi - 5.5 = 0.783 apart, not 5.5.
    let h = attractor_heuristic([0.0, 0.3, -1.0, -3.0], a);
    let d = 2.0 * PI - 5.5;
    assert!((h - 0.5 * (d * d).exp()).abs() < 1e-12);
    assert!((wrap_angle(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
    // The lattice table agrees with the closed form.
    let model = CostModel::new(&CostParams::default()).unwrap();
    let t = model.attractor_table(a);
    let lat = model.lattice();
    for s in (0..lat.n_states()).step_by(97) {
        let want = attractor_heuristic(lat.theta(s), a);
        assert_eq!(t[s % 1728], want);
    }
}

/// Breadth-first distances from `start` over the graph's edges (unit costs).
fn bfs(g: &impl Graph, start: usize) -> Vec<u32> {
    let mut dist = vec![u32::MAX; g.n_states()];
    dist[start] = 0;
    let mut q = VecDeque::from([start]);
    while let Some(s) = q.pop_front() {
        g.for_each_successor(s, |t, _| {
            if dist[t] == u32::MAX {
                dist[t] = dist[s] + 1;
                q.push_back(t);
            }
        });
    }
    dist
}

const BOTH: [Connectivity; 2] = [Connectivity::AllJoints, Connectivity::OneJoint];

#[test]
fn searches_agree_with_a_bfs_oracle_on_random_environments() {
    let d = Heuristics;
    let envs_t = d.sample(&small_sample(14), 3).unwrap();
    let envs = envs_from_table(&envs_t).unwrap();
    let lib = d
        .library(&small_library(8), 3, &envs_t, &NoProgress)
        .unwrap();
    let els = elements_from_table(&lib).unwrap();
    for connectivity in BOTH {
        // A cap above twice the states (SMHA* expands a state at most twice), so
        // that no search saturates and `found` is exactly "a path exists".
        let p = CostParams {
            w1: 3.0,
            w2: 2.0,
            max_expansions: 50_000,
            connectivity,
            ..Default::default()
        };
        let model = CostModel::new(&p).unwrap();
        let tables = model.tables(&els);
        let lat: &Lattice = model.lattice();
        let mut ws = crate::planning::mha_star::MhaStar::new();
        let (mut reachable, mut unreachable, mut suboptimal) = (0, 0, 0);
        for env in &envs {
            let g = model.graph(env).unwrap();
            let dist = bfs(&g, model.start());
            let opt = dist[model.goal()];
            for (el, t) in els.iter().zip(&tables) {
                let r = model.evaluate(&mut ws, &g, t.as_deref()).unwrap();
                assert!(!r.search.saturated);
                assert_eq!(
                    r.search.found,
                    opt != u32::MAX,
                    "{connectivity}: env {} {}",
                    env.env_id,
                    el.name
                );
                if !r.search.found {
                    assert_eq!(r.cost, p.scale_max);
                    continue;
                }
                let path = &r.search.path;
                assert_eq!(
                    (path[0], *path.last().unwrap()),
                    (model.start(), model.goal())
                );
                for w in path.windows(2) {
                    let m = (0..lat.n_moves())
                        .find(|&m| lat.neighbour(w[0], m) == w[1])
                        .unwrap();
                    assert!(g.edge_mask(w[0]) >> m & 1 == 1, "path uses an invalid edge");
                }
                let steps = (path.len() - 1) as f64;
                let bound = if el.attractor.is_none() {
                    p.w1
                } else {
                    p.w1 * p.w2
                };
                assert!(
                    steps >= opt as f64 && steps <= bound * opt as f64,
                    "{connectivity}: {steps} vs {opt}"
                );
                suboptimal += usize::from(steps > opt as f64);
                // The cost is the expansions on [0, scale_max] (checked at its ends in
                // `unsolved_and_saturated_searches_cost_scale_max`), and monotone.
                assert!(r.cost > 0.0 && r.cost < p.scale_max);
            }
            if opt == u32::MAX {
                unreachable += 1;
            } else {
                reachable += 1;
            }
        }
        assert!(
            reachable >= 5 && unreachable >= 1,
            "{connectivity}: {reachable} / {unreachable}"
        );
        assert!(suboptimal > 0, "{connectivity}");
    }
}

/// h_0 is the exact obstacle-free distance, and consistent over every edge of
/// a real environment's graph, for each connectivity.
#[test]
fn anchor_heuristic_is_consistent_on_environment_graphs() {
    let d = Heuristics;
    let envs_t = d.sample(&small_sample(4), 9).unwrap();
    let envs = envs_from_table(&envs_t).unwrap();
    for connectivity in BOTH {
        let p = CostParams {
            connectivity,
            ..Default::default()
        };
        let model = CostModel::new(&p).unwrap();
        let lat = model.lattice();
        let h0 = |s: usize| lat.steps_between(s, model.goal()) as f64;
        let mut edges = 0;
        for env in &envs {
            let g = model.graph(env).unwrap();
            for s in 0..lat.n_states() {
                g.for_each_successor(s, |t, c| {
                    assert!(h0(s) <= c + h0(t), "{connectivity}: {s} -> {t}");
                    edges += 1;
                });
            }
        }
        assert!(edges > 1000, "{connectivity}: {edges} edges");
        // The goal's free-space distances: BFS on the graph of an empty box.
        let empty = crate::planning::arm2d::Scene::new(BOUNDS, vec![]).unwrap();
        let free = crate::planning::arm2d::LatticeGraph::build(lat, &empty, model.goal());
        let dist = bfs(&free, model.goal());
        for (s, &dd) in dist.iter().enumerate() {
            if dd != u32::MAX {
                assert_eq!(dd as f64, h0(s));
            }
        }
    }
}

#[test]
fn costs_are_deterministic_across_thread_counts_and_elements_differ() {
    let d = Heuristics;
    let envs = d.sample(&small_sample(24), 1).unwrap();
    let lib = d
        .library(&small_library(24), 1, &envs, &NoProgress)
        .unwrap();
    for connectivity in BOTH {
        let p = CostParams {
            connectivity,
            ..Default::default()
        };
        costs_deterministic_and_varied(&d, &p, &envs, &lib);
    }
}

fn costs_deterministic_and_varied(d: &Heuristics, p: &CostParams, envs: &Table, lib: &Table) {
    let c = p.connectivity;
    let run = |threads: usize| {
        let progress = Counter::default();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let t = pool
            .install(|| d.costs(p, 1, envs, lib, &progress))
            .unwrap();
        assert_eq!(progress.total.load(Ordering::SeqCst), 24 * 25);
        assert_eq!(progress.done.load(Ordering::SeqCst), 24 * 25);
        t
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.content_hash(), two.content_hash());
    let names: Vec<&str> = one.columns().iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(&names[..3], ["env_id", "element_id", "cost"]);
    let l = 25;
    let cost = one.f64("cost").unwrap();
    let solved = one.bool("solved").unwrap();
    let env_id = one.u32("env_id").unwrap();
    let element_id = one.u32("element_id").unwrap();
    assert_eq!((env_id[l], element_id[l + 3]), (1, 3), "env-major order");
    // Not degenerate: the best element varies across the solvable
    // environments, attractors beat weighted A* somewhere and lose elsewhere.
    let mut best = std::collections::BTreeSet::new();
    let (mut wins, mut losses) = (0, 0);
    for i in (0..24).filter(|&i| solved[i * l]) {
        let row = &cost[i * l..(i + 1) * l];
        let b = (0..l).min_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        best.insert(b);
        wins += row[1..].iter().filter(|&&x| x < row[0]).count();
        losses += row[1..].iter().filter(|&&x| x > row[0]).count();
    }
    assert!(best.len() >= 4, "{c}: best elements {best:?}");
    assert!(
        wins > 10 && losses > 20,
        "{c}: {wins} wins, {losses} losses"
    );
}

#[test]
fn plan_matches_the_costs_table_and_moves_one_step_per_joint() {
    let d = Heuristics;
    let envs_t = d.sample(&small_sample(4), 5).unwrap();
    let lib = d
        .library(&small_library(3), 5, &envs_t, &NoProgress)
        .unwrap();
    for connectivity in BOTH {
        let p = CostParams {
            connectivity,
            ..Default::default()
        };
        plan_matches_costs(&d, &p, &envs_t, &lib);
    }
}

fn plan_matches_costs(d: &Heuristics, p: &CostParams, envs_t: &Table, lib: &Table) {
    let costs = d.costs(p, 5, envs_t, lib, &NoProgress).unwrap();
    let envs = envs_from_table(envs_t).unwrap();
    let els = elements_from_table(lib).unwrap();
    let step = 2.0 * PI / 12.0;
    let mut solved = 0;
    for (i, env) in envs.iter().enumerate() {
        for (j, el) in els.iter().enumerate() {
            let plan = plan(env, el, p).unwrap();
            let row = i * els.len() + j;
            assert_eq!(plan.cost, costs.f64("cost").unwrap()[row]);
            assert_eq!(
                plan.search.expansions,
                costs.u32("expansions").unwrap()[row] as u64
            );
            if !plan.search.found {
                continue;
            }
            assert_eq!(plan.path[0], [0.0; 4]);
            assert_eq!(*plan.path.last().unwrap(), [-PI, 0.0, 0.0, 0.0]);
            let scene = env.scene().unwrap();
            solved += 1;
            for w in plan.path.windows(2) {
                let moved: Vec<f64> = w[0]
                    .iter()
                    .zip(&w[1])
                    .map(|(a, b)| wrap_angle(b - a).abs())
                    .collect();
                // Every joint moves one step, or exactly one joint does.
                let one = moved.iter().filter(|&&x| (x - step).abs() < 1e-9).count();
                let still = moved.iter().filter(|&&x| x < 1e-9).count();
                match p.connectivity {
                    Connectivity::AllJoints => assert_eq!(one, 4, "{moved:?}"),
                    Connectivity::OneJoint => assert_eq!((one, still), (1, 3), "{moved:?}"),
                }
                assert!(scene.pose_valid(w[1]));
                // The edge's motion (wrapped at -pi / pi) is collision-free.
                let d: [f64; 4] =
                    std::array::from_fn(|j| (wrap_angle(w[1][j] - w[0][j]) / step).round() * step);
                assert!(scene.sweep_valid(w[0], d));
            }
            // The figure's geometry: the arm's tip at the start is (0.3, 0).
            let tip = link_points(plan.path[0])[4];
            assert!((tip[0] - 0.3).abs() < 1e-12 && tip[1].abs() < 1e-12);
        }
    }
    assert!(solved > 0, "{}: no environment solved", p.connectivity);
}

#[test]
fn features_are_the_hog_of_the_rendered_box() {
    let d = Heuristics;
    let envs_t = d.sample(&small_sample(3), 2).unwrap();
    let lib = d
        .library(&small_library(1), 2, &envs_t, &NoProgress)
        .unwrap();
    let p = FeatureParams::default();
    let progress = Counter::default();
    let f = d.features(&p, &envs_t, &lib, &progress).unwrap();
    assert_eq!(progress.done.load(Ordering::SeqCst), 3);
    let (width, values) = f.f64_fixed("phi").unwrap();
    assert_eq!((width, values.len()), (1620, 3 * 1620));
    assert!(values.iter().all(|v| v.is_finite() && *v >= 0.0));
    assert_ne!(&values[..1620], &values[1620..3240]);
    let envs = envs_from_table(&envs_t).unwrap();
    // The image: blocks 1.0 inside, 0.0 outside, row 0 at y = +0.3.
    let img = features::render(&envs[0], 1000.0).unwrap();
    assert_eq!((img.rows(), img.cols()), (600, 800));
    let at = |x: f64, y: f64| img.get(((0.3 - y) * 1000.0) as usize, ((x + 0.4) * 1000.0) as usize);
    assert_eq!(at(envs[0].x_upper, 0.15), 1.0);
    assert_eq!(at(envs[0].x_lower, -0.15), 1.0);
    assert_eq!(at(envs[0].x_upper, -0.0), 0.0);
    assert_eq!(at(envs[0].x_upper, 0.27), 0.0);
    // Exact area coverage: the ink is the two blocks' area in pixels (the blocks
    // never overlap: one is above y = 0.05, the other below -0.05).
    let ink: f64 = img.data.iter().sum();
    let area = 2.0 * 0.075 * 0.2 * 1e6;
    assert!((ink - area).abs() < 1e-6 * area, "{ink} vs {area}");
    // The HoG itself is checked against scikit-image in `features::hog`; here,
    // that the stage puts each environment's HoG in its own row (an indexing check).
    for (i, env) in envs.iter().enumerate() {
        let phi = features::phi(env, &p).unwrap();
        assert_eq!(&values[i * 1620..(i + 1) * 1620], phi.as_slice());
    }
    // Axis-aligned block edges: in every block (36 values, 4 cells x 9 bins) the
    // mass is in the horizontal-gradient bin 0 and the vertical bin 4, up to the
    // anti-aliased corners.
    for block in values[..1620].chunks(36) {
        let total: f64 = block.iter().sum();
        let axis: f64 = block.chunks(9).map(|cell| cell[0] + cell[4]).sum();
        assert!(axis >= 0.9 * total - 1e-12, "{axis} of {total}");
    }
}

#[test]
fn unsolved_and_saturated_searches_cost_scale_max() {
    let env = |xu: f64, xl: f64| ArmEnv {
        env_id: 0,
        x_upper: xu,
        x_lower: xl,
        y_upper: 0.15,
        y_lower: -0.15,
        block_width: 0.075,
        block_height: 0.2,
    };
    let weighted_a_star = Element {
        element_id: 0,
        name: "no_heuristic".into(),
        attractor: None,
    };
    let p = CostParams {
        scale_max: 7.0,
        ..CostParams::default()
    };
    // Both blocks over the base: link 0 (0.075 long) cannot turn past either.
    let walled = plan(&env(0.0, 0.0), &weighted_a_star, &p).unwrap();
    assert!(!walled.search.found);
    assert_eq!(walled.cost, 7.0);
    // A wide gap is solvable; with a cap of 3 expansions the search saturates.
    let open = env(-0.2, 0.2);
    let full = plan(&open, &weighted_a_star, &p).unwrap();
    assert!(full.search.found && full.search.expansions > 3);
    assert!(full.cost > 0.0 && full.cost < 7.0);
    let capped = CostParams {
        max_expansions: 3,
        ..p.clone()
    };
    let sat = plan(&open, &weighted_a_star, &capped).unwrap();
    assert!(sat.search.saturated && !sat.search.found);
    assert_eq!(sat.cost, 7.0);
    // Costs order the elements as their expansions do.
    let attractor = Element {
        element_id: 1,
        name: "attractor_0".into(),
        attractor: Some([2.0, -1.0, 0.5]),
    };
    let other = plan(&open, &attractor, &p).unwrap();
    assert!(other.search.found);
    assert_eq!(
        other.cost.total_cmp(&full.cost),
        other.search.expansions.cmp(&full.search.expansions)
    );
}
