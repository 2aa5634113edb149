use super::*;
use crate::domains::{AnyDomain, DomainStage, NoProgress};
use crate::params::parse_params;

fn small_sample(n: usize) -> SampleParams {
    SampleParams {
        n_train: n,
        n_validation: 1,
        n_test: 1,
        ..SampleParams::default()
    }
}

fn small_library() -> LibraryParams {
    LibraryParams {
        planners: Some(vec![
            PlannerEntry {
                family: "RRTConnect".into(),
                params: [("range".to_string(), 400.0)].into(),
                calibrated_checks: Some(5_000),
            },
            PlannerEntry {
                family: "RRT*".into(),
                params: [
                    ("range".to_string(), 1000.0),
                    ("rewire_factor".to_string(), 3.0),
                ]
                .into(),
                calibrated_checks: None,
            },
            PlannerEntry {
                family: "BITstar".into(),
                params: BTreeMap::new(),
                calibrated_checks: Some(3_000),
            },
        ]),
    }
}

#[test]
fn defaults_are_the_papers() {
    // Paper Table 12 and section 8.5.
    let s = SampleParams::default();
    assert_eq!((s.n_train, s.n_validation, s.n_test), (579, 166, 82));
    assert_eq!(
        Domain::library_size(&Planners, &LibraryParams::default()),
        Some(100)
    );
    assert_eq!(render::dim(&FeatureParams::default()).unwrap(), 1764);
    let lib = Planners
        .library(&LibraryParams::default(), 1, &Table::new(), &NoProgress)
        .unwrap();
    assert_eq!(lib.n_rows(), 100);
    assert_eq!(lib.str("name").unwrap()[0], "RRT-1");
    assert_eq!(lib.str("family").unwrap()[99], "BITstar");
    // Table 11: BIT* config 8 has 8000 samples per batch, radius factor 1.
    let r = lib
        .str("name")
        .unwrap()
        .iter()
        .position(|n| n == "BIT*-8")
        .unwrap();
    assert_eq!(lib.f64("samples_per_batch").unwrap()[r], 8000.0);
    assert_eq!(lib.f64("rewire_factor").unwrap()[r], 1.0);
    assert!(lib.f64("range").unwrap()[r].is_nan(), "BIT* has no range");
    // The table round-trips to the same planners.
    let back = planners_from_table(&lib).unwrap();
    let direct = LibraryParams::default().planners().unwrap();
    assert_eq!(back, direct);
}

#[test]
fn bad_params_name_their_key() {
    let key = |section: serde_json::Value, which: &str| -> String {
        let e = match which {
            "library" => parse_params::<LibraryParams>(section).unwrap_err(),
            "costs" => parse_params::<CostParams>(section).unwrap_err(),
            _ => parse_params::<SampleParams>(section).unwrap_err(),
        };
        format!("{e}")
    };
    let e = key(
        serde_json::json!({"planners": [{"family": "RRTsharp"}]}),
        "library",
    );
    assert!(
        e.starts_with("planners: item 1: unknown planner family `RRTsharp`"),
        "{e}"
    );
    let e = key(
        serde_json::json!({"planners": [{"family": "RRT"}, {"family": "RRT", "params": {"rang": 3}}]}),
        "library",
    );
    assert!(
        e.contains("item 2: planner RRT has no parameter `rang`"),
        "{e}"
    );
    let e = key(
        serde_json::json!({"planners": [{"family": "RRTstar", "params": {"rewire_factor": -1}}]}),
        "library",
    );
    assert!(e.contains("`rewire_factor` = -1 is invalid"), "{e}");
    assert!(
        key(serde_json::json!({"checks": 0}), "costs").starts_with("checks: must be at least 1")
    );
    assert!(key(serde_json::json!({"budget_scale": -2.0}), "costs").starts_with("budget_scale:"));
    assert!(key(serde_json::json!({"wall_time_s": 0.0}), "costs").starts_with("wall_time_s:"));
    assert!(key(serde_json::json!({"budget": "forever"}), "costs")
        .contains("unknown budget `forever` (expected one of: calibrated, checks, wall_time)"));
    assert!(key(serde_json::json!({"radius": [-10.0, 150.0]}), "sample").starts_with("radius:"));
    assert!(key(serde_json::json!({"radius": [150.0, 10.0]}), "sample").starts_with("radius:"));
}

#[test]
fn the_sample_table_rebuilds_each_world() {
    let s = small_sample(6);
    let t = Planners.sample(&s, 4).unwrap();
    let worlds = worlds_from_table(&t).unwrap();
    assert_eq!(worlds.len(), 8);
    for (id, w) in &worlds {
        let direct = sample_env(4, *id as u64, &s.env()).unwrap();
        assert_eq!(w.discs(), direct.discs());
        // The radius-7 disc at the centre is last; the others share one radius.
        assert_eq!(*w.discs().last().unwrap(), env::CENTRE_DISC);
        let r = t.f64("radius").unwrap()[*id as usize];
        assert!(w.discs()[..w.discs().len() - 1].iter().all(|d| d[2] == r));
    }
}

#[test]
fn costs_are_deterministic_and_priced_by_length() {
    let s = small_sample(4);
    let envs = Planners.sample(&s, 9).unwrap();
    let lib = Planners
        .library(&small_library(), 9, &envs, &NoProgress)
        .unwrap();
    let p = CostParams::default();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| Planners.costs(&p, 9, &envs, &lib, &NoProgress).unwrap())
    };
    let (one, four) = (run(1), run(4));
    // Bit for bit (NaN lengths compare unequal as values).
    assert_eq!(one.content_hash(), four.content_hash());
    assert!(!one.has("time_s"), "check budgets record no timings");
    let (cost, solved, len) = (
        one.f64("cost").unwrap(),
        one.bool("solved").unwrap(),
        one.f64("length").unwrap(),
    );
    let checks = one.i64("checks").unwrap();
    for r in 0..one.n_rows() {
        if solved[r] {
            // Every path is at least the straight line (2000): the cost is its excess,
            // 20 per 2000 units, clamped.
            assert!(len[r] >= 2000.0);
            let want = (20.0 * (len[r] - 2000.0) / 2000.0).min(20.0);
            assert!((cost[r] - want).abs() < 1e-12);
        } else {
            assert_eq!(cost[r], 20.0);
            assert!(len[r].is_nan());
        }
    }
    // Budgets: RRT-Connect 5000 checks (it stops at its first solution), BIT* 3000,
    // RRT* its family's median (it spends it all, give or take one iteration).
    let el = one.u32("element_id").unwrap();
    for r in 0..one.n_rows() {
        match el[r] {
            0 => assert!(checks[r] <= 5_000 + 2_000),
            1 => assert!(checks[r] >= calibration::family_median(Family::RrtStar) as i64),
            _ => assert!(checks[r] >= 3_000 && checks[r] < 3_000 + 20_000),
        }
    }
    // A wall-clock budget is recorded as not reproducible.
    let wall = serde_json::json!({"budget": "wall_time"});
    let why = Planners
        .not_reproducible(DomainStage::Costs, &wall)
        .unwrap();
    assert!(why.contains("wall_time"), "{why}");
    assert!(Planners
        .not_reproducible(DomainStage::Costs, &serde_json::json!({}))
        .is_none());
}

#[test]
fn features_are_the_hog_of_the_rendered_discs() {
    let s = small_sample(2);
    let envs = Planners.sample(&s, 3).unwrap();
    let f = Planners
        .features(&FeatureParams::default(), &envs, &Table::new(), &NoProgress)
        .unwrap();
    let (width, values) = f.f64_fixed("phi").unwrap();
    assert_eq!((width, values.len()), (1764, 4 * 1764));
    let worlds = worlds_from_table(&envs).unwrap();
    for (i, (_, w)) in worlds.iter().enumerate() {
        let img = render::render(w, &FeatureParams::default()).unwrap();
        assert_eq!((img.rows(), img.cols()), (440, 440));
        // Exact area coverage: the ink is the discs' area in pixels (0.04 px per unit^2),
        // where they do not overlap each other or leave the image; an upper bound always.
        let ink: f64 = img.data.iter().sum();
        let area: f64 = w
            .discs()
            .iter()
            .map(|d| std::f64::consts::PI * d[2] * d[2] * 0.04)
            .sum();
        assert!(ink <= area * (1.0 + 1e-3) + 1.0, "{ink} vs {area}");
        assert!(ink >= 0.5 * area, "{ink} vs {area}");
        // The stage puts each environment's HoG in its own row (an indexing check; the
        // HoG itself is checked against scikit-image in `features::hog`).
        let phi = render::phi(w, &FeatureParams::default()).unwrap();
        assert_eq!(&values[i * 1764..(i + 1) * 1764], phi.as_slice());
    }
}

#[test]
fn the_figure_draws_one_panel_per_level() {
    let s = small_sample(1);
    let envs = Planners.sample(&s, 2).unwrap();
    let lib = Planners
        .library(&small_library(), 2, &envs, &NoProgress)
        .unwrap();
    let c = Domain::figure(
        &Planners,
        &CostParams::default(),
        &envs,
        &lib,
        0,
        &[0, 1, 1, 2],
        2,
    )
    .unwrap()
    .unwrap();
    // What the panels show: RRT-Connect and RRT* find a path here, BIT* does not.
    let (env_id, world) = &worlds_from_table(&envs).unwrap()[0];
    let specs = planners_from_table(&lib).unwrap();
    let solved: Vec<bool> = (0..3)
        .map(|e| {
            let (spec, checks) = &specs[e];
            let p = CostParams::default();
            plan(world, spec, *checks, &p, 2, *env_id, e as u32, false)
                .unwrap()
                .solved
        })
        .collect();
    assert_eq!(solved, [true, true, false]);
    // Four 300 x 330 panels in a row, 4 pixels apart and around.
    assert_eq!((c.width(), c.height()), (4 * 300 + 5 * 4, 330 + 2 * 4));
    // Panel k holds level k's path (its colour, exactly, at the bold line's core) and
    // none of the other levels' colours. The third level draws RRT* again; the fourth
    // BIT*, which at its 3,000 checks finds no path here: an unsolved panel has no bold
    // line.
    for k in 0..4 {
        let x0 = 4 + k * 304;
        let count = |colour: crate::plot::Rgb| {
            (x0..x0 + 300)
                .flat_map(|x| (4..4 + 330).map(move |y| (x, y)))
                .filter(|&(x, y)| c.get(x, y) == Some(colour))
                .count()
        };
        let own = count(crate::plot::level_colour(k));
        if k < 3 {
            assert!(own >= 20, "panel {k}: {own} pixels of its colour");
        } else {
            assert_eq!(own, 0, "the unsolved panel has a bold line");
        }
        for j in (0..4).filter(|&j| j != k) {
            let other = count(crate::plot::level_colour(j));
            assert_eq!(other, 0, "panel {k} has level {j}'s colour");
        }
    }
    assert!(
        Domain::figure(&Planners, &CostParams::default(), &envs, &lib, 0, &[7], 2)
            .unwrap()
            .is_err()
    );
}
