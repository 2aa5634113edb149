//! Tests of the disc world: the grid against brute force, the exact shortest path against
//! closed forms and against an independent conservative grid search.

use super::*;
use crate::rng::Rng;

fn random_world(seed: u64, n: usize, r_lo: f64, r_hi: f64) -> DiscWorld {
    let mut rng = Rng::derive(seed, "discs-test", &[]);
    let r = rng.range(r_lo, r_hi);
    let mut discs = Vec::new();
    while discs.len() < n {
        let c = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0), r];
        let free = |p: [f64; 2]| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() > r;
        if free(CASE_D_START) && free(CASE_D_GOAL) {
            discs.push(c);
        }
    }
    discs.push([1000.0, 1000.0, 7.0]);
    DiscWorld::case_d(discs).unwrap()
}

#[test]
fn grid_checks_agree_with_brute_force() {
    for seed in 0..6 {
        let w = random_world(seed, 40, 10.0, 150.0);
        let mut rng = Rng::derive(seed, "grid-test", &[]);
        for _ in 0..20_000 {
            let p = [rng.range(-10.0, 2010.0), rng.range(-10.0, 2010.0)];
            assert_eq!(w.is_valid(&p), w.is_valid_brute(&p), "{p:?}");
        }
        // Points right at disc boundaries and cell edges.
        for d in w.discs() {
            for k in 0..64 {
                let a = k as f64 * TAU / 64.0;
                for dr in [-1e-9, 0.0, 1e-9, 1e-6] {
                    let p = [d[0] + (d[2] + dr) * a.cos(), d[1] + (d[2] + dr) * a.sin()];
                    assert_eq!(w.is_valid(&p), w.is_valid_brute(&p), "{p:?}");
                }
            }
        }
        for k in 0..=128 {
            let x = k as f64 * 2000.0 / 128.0;
            for y in [0.0, 1000.0, 2000.0, x] {
                assert_eq!(w.is_valid(&[x, y]), w.is_valid_brute(&[x, y]));
            }
        }
    }
}

#[test]
fn validity_and_clearance_by_hand() {
    let w = DiscWorld::case_d(vec![[500.0, 500.0, 100.0]]).unwrap();
    assert!(w.is_valid(&[0.0, 1000.0]));
    assert!(w.is_valid(&[2000.0, 2000.0]));
    assert!(!w.is_valid(&[2000.0001, 1000.0]));
    assert!(!w.is_valid(&[500.0, 500.0]));
    assert!(!w.is_valid(&[600.0, 500.0])); // on the circle: not strictly outside
    assert!(w.is_valid(&[600.000001, 500.0]));
    assert!(!w.is_valid(&[f64::NAN, 500.0]));
    assert!((w.clearance(&[800.0, 500.0]) - 200.0).abs() < 1e-12);
    assert!((w.clearance(&[500.0, 450.0]) + 50.0).abs() < 1e-12);
    let empty = DiscWorld::case_d(vec![]).unwrap();
    assert_eq!(empty.clearance(&[1.0, 1.0]), f64::INFINITY);
    assert!(DiscWorld::case_d(vec![[1.0, 1.0, 0.0]]).is_err());
    assert!(DiscWorld::case_d(vec![[1.0, f64::NAN, 1.0]]).is_err());
    assert!(DiscWorld::new([0.0, 0.0, 0.0, 1.0], [0.0; 2], [0.0; 2], vec![]).is_err());
}

#[test]
fn shortest_path_closed_forms() {
    // No discs: the straight line.
    let empty = DiscWorld::case_d(vec![]).unwrap();
    let sp = empty.shortest_path().unwrap();
    assert!((sp.length - 2000.0).abs() < 1e-9);
    // One disc centred on the line: two tangents and the arc between them.
    for r in [7.0, 150.0, 600.0] {
        let w = DiscWorld::case_d(vec![[1000.0, 1000.0, r]]).unwrap();
        let d: f64 = 1000.0;
        let t = (d * d - r * r).sqrt();
        let alpha = (r / d).acos();
        let expected = 2.0 * t + r * (PI - 2.0 * alpha);
        let sp = w.shortest_path().unwrap();
        assert!(
            (sp.length - expected).abs() < 1e-6,
            "r {r}: {} vs {expected}",
            sp.length
        );
    }
    // Two overlapping discs side by side on the line: the path wraps their union (the arcs'
    // parts inside the other disc are not used).
    let w = DiscWorld::case_d(vec![[920.0, 1000.0, 100.0], [1080.0, 1000.0, 100.0]]).unwrap();
    let sp = w.shortest_path().unwrap();
    // Tangent from S to the first circle, an arc to its top, the outer common tangent
    // (length 160), and the mirror image to G.
    let (d, r): (f64, f64) = (920.0, 100.0);
    let t = (d * d - r * r).sqrt();
    let arc = r * (PI / 2.0 - (r / d).acos());
    let expected = 2.0 * t + 2.0 * arc + 160.0;
    assert!(
        (sp.length - expected).abs() < 1e-6,
        "{} vs {expected}",
        sp.length
    );
    // A wall of overlapping discs from the bottom wall to the top wall: no path.
    let wall: Vec<[f64; 3]> = (0..=14)
        .map(|k| [1000.0, 150.0 * k as f64, 100.0])
        .collect();
    assert!(DiscWorld::case_d(wall).unwrap().shortest_path().is_none());
    // A ring of discs around the start (walled in): no path.
    let ring = ring_around_start();
    assert!(ring.shortest_path().is_none());
}

/// Discs overlapping in a ring around the start (the left wall closes it).
pub(crate) fn ring_around_start() -> DiscWorld {
    let mut discs = Vec::new();
    for k in 0..12 {
        let a = -PI / 2.0 + PI * k as f64 / 11.0;
        discs.push([200.0 * a.cos(), 1000.0 + 200.0 * a.sin(), 60.0]);
    }
    DiscWorld::case_d(discs).unwrap()
}

#[test]
fn the_exact_path_is_collision_free_and_connects_start_to_goal() {
    let mut checked = 0;
    for seed in 0..8 {
        let w = random_world(100 + seed, 40, 10.0, 150.0);
        let Some(sp) = w.shortest_path() else {
            continue;
        };
        checked += 1;
        let poly = sp.polyline(&w, 0.01);
        assert_eq!(poly[0], w.start());
        let last = *poly.last().unwrap();
        assert!((last[0] - 2000.0).abs() < 1e-9 && (last[1] - 1000.0).abs() < 1e-9);
        // Each piece starts where the one before ended (the first at the start), segments
        // touch discs at most, and arcs, on their own circle, enter no other disc.
        let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-6;
        let mut at = w.start();
        let mut arcs = 0;
        for piece in &sp.pieces {
            let points: Vec<[f64; 2]> = match *piece {
                PathPiece::Segment { from, to } => {
                    assert!(near(from, at), "seed {seed}: a gap before {from:?}");
                    at = to;
                    (0..=200)
                        .map(|k| {
                            let t = k as f64 / 200.0;
                            [
                                from[0] + t * (to[0] - from[0]),
                                from[1] + t * (to[1] - from[1]),
                            ]
                        })
                        .collect()
                }
                PathPiece::Arc { disc, from, sweep } => {
                    arcs += 1;
                    let [cx, cy, r] = w.discs()[disc];
                    let on = |a: f64| [cx + r * a.cos(), cy + r * a.sin()];
                    assert!(
                        near(on(from), at),
                        "seed {seed}: a gap before arc on {disc}"
                    );
                    at = on(from + sweep);
                    (0..=200)
                        .map(|k| on(from + sweep * k as f64 / 200.0))
                        .collect()
                }
            };
            for p in points {
                assert!(w.clearance(&p) > -1e-6, "seed {seed}: {p:?}");
            }
        }
        assert!(near(at, w.goal()), "seed {seed}: ends at {at:?}");
        assert!(arcs > 0, "seed {seed}: no arc to check");
        let poly_len: f64 = poly
            .windows(2)
            .map(|s| ((s[1][0] - s[0][0]).powi(2) + (s[1][1] - s[0][1]).powi(2)).sqrt())
            .sum();
        assert!(poly_len <= sp.length + 1e-6 && poly_len > sp.length * (1.0 - 1e-4));
    }
    assert!(checked >= 6, "only {checked} of 8 worlds have a path");
}

/// Shortest path on a 16-connected grid of spacing `h` whose nodes have clearance at least
/// `h * sqrt(5) / 2`: every grid edge is then clear of the discs (clearance is 1-Lipschitz and
/// each point of an edge lies within half its length of an end), so the grid path is a valid
/// path and its length is an upper bound on the exact one.
fn grid_shortest(w: &DiscWorld, h: f64) -> Option<f64> {
    let n = (2000.0 / h).round() as i64 + 1;
    let margin = h * 5f64.sqrt() / 2.0;
    let idx = |i: i64, j: i64| (j * n + i) as usize;
    let mut free = vec![false; (n * n) as usize];
    for j in 0..n {
        for i in 0..n {
            let p = [i as f64 * h, j as f64 * h];
            free[idx(i, j)] = w.clearance(&p) >= margin;
        }
    }
    let (si, sj) = (0, (1000.0 / h).round() as i64);
    let (gi, gj) = (n - 1, sj);
    if !free[idx(si, sj)] || !free[idx(gi, gj)] {
        return None;
    }
    let moves: Vec<(i64, i64, f64)> = [
        (1, 0),
        (0, 1),
        (1, 1),
        (1, 2),
        (2, 1),
        (-1, 0),
        (0, -1),
        (-1, -1),
        (-1, -2),
        (-2, -1),
        (1, -1),
        (-1, 1),
        (1, -2),
        (-1, 2),
        (2, -1),
        (-2, 1),
    ]
    .iter()
    .map(|&(a, b)| (a, b, h * ((a * a + b * b) as f64).sqrt()))
    .collect();
    let mut dist = vec![f64::INFINITY; (n * n) as usize];
    let mut heap = BinaryHeap::new();
    dist[idx(si, sj)] = 0.0;
    heap.push(HeapItem(0.0, idx(si, sj) as u32));
    while let Some(HeapItem(d, u)) = heap.pop() {
        let u = u as usize;
        if d > dist[u] {
            continue;
        }
        if u == idx(gi, gj) {
            return Some(d);
        }
        let (i, j) = ((u as i64) % n, (u as i64) / n);
        for &(a, b, c) in &moves {
            let (x, y) = (i + a, j + b);
            if x < 0 || y < 0 || x >= n || y >= n || !free[idx(x, y)] {
                continue;
            }
            let v = idx(x, y);
            if d + c < dist[v] {
                dist[v] = d + c;
                heap.push(HeapItem(d + c, v as u32));
            }
        }
    }
    None
}

#[test]
fn the_exact_length_is_bounded_by_a_conservative_grid_search() {
    let h = 4.0;
    let margin = h * 5f64.sqrt() / 2.0;
    // 16-connected metrication error (worst direction): 1.0275; the grid also keeps `margin`
    // away from each disc it passes, and snaps start and goal to the grid.
    let mut compared = 0;
    for seed in 0..40 {
        if compared == 4 {
            break;
        }
        let w = random_world(200 + seed, 15, 30.0, 120.0);
        // Only environments where the inflation closes no gap the exact path could use: every
        // pair of discs either overlaps or leaves a gap wider than the inflation, and so does
        // every disc and wall.
        let discs = w.discs();
        let mut narrow = false;
        for (i, a) in discs.iter().enumerate() {
            for b in &discs[i + 1..] {
                let gap = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() - a[2] - b[2];
                narrow |= gap > -1.0 && gap < 2.0 * margin + 2.0 * h;
            }
            for wall in [a[0], 2000.0 - a[0], a[1], 2000.0 - a[1]] {
                let gap = wall - a[2];
                narrow |= gap > -1.0 && gap < 2.0 * margin + 2.0 * h;
            }
        }
        if narrow || w.clearance(&w.start()) < margin + h || w.clearance(&w.goal()) < margin + h {
            continue;
        }
        let exact = w.shortest_path().map(|s| s.length);
        let grid = grid_shortest(&w, h);
        match (exact, grid) {
            (Some(e), Some(g)) => {
                assert!(e <= g + 1e-9, "seed {seed}: exact {e} > grid {g}");
                println!(
                    "seed {seed}: exact {e:.3}, grid {g:.3} (+{:.2}%)",
                    100.0 * (g / e - 1.0)
                );
                assert!(
                    g <= 1.0275 * (e + 10.0 * margin),
                    "seed {seed}: grid {g} vs exact {e}"
                );
                compared += 1;
            }
            (None, None) => compared += 1,
            (e, g) => panic!("seed {seed}: exact {e:?} vs grid {g:?}"),
        }
    }
    assert_eq!(compared, 4);
}

#[test]
fn surely_valid_segments_are_valid_everywhere() {
    let w = random_world(7, 40, 10.0, 150.0);
    let mut rng = Rng::derive(7, "segment-test", &[]);
    let (mut sure, mut total) = (0, 0);
    for _ in 0..3000 {
        let a = [rng.range(0.0, 2000.0), rng.range(0.0, 2000.0)];
        let len = rng.range(0.0, 400.0);
        let t = rng.range(0.0, TAU);
        let b = [a[0] + len * t.cos(), a[1] + len * t.sin()];
        total += 1;
        if w.segment_surely_valid(&a, &b) {
            sure += 1;
            for k in 0..=400 {
                let s = k as f64 / 400.0;
                let p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
                assert!(w.is_valid_brute(&p), "{a:?} -> {b:?} at {p:?}");
            }
            assert!(w.segment_is_free(&a, &b));
        }
    }
    // Most short random segments in a 40-disc world are free.
    assert!(sure > total / 4, "{sure} of {total}");
    // Touching a disc is not surely valid (its tangent point is invalid).
    let one = DiscWorld::case_d(vec![[1000.0, 1000.0, 100.0]]).unwrap();
    assert!(!one.segment_surely_valid(&[800.0, 1100.0], &[1200.0, 1100.0]));
    assert!(one.segment_surely_valid(&[800.0, 1100.001], &[1200.0, 1100.001]));
    assert!(!one.segment_surely_valid(&[-1.0, 0.0], &[10.0, 0.0]));
}
