//! Property tests of the planner against its own guarantees and a brute-force reference.

use energymap_grid::Grid;
use energymap_planner::{Algorithm, BlockedPolicy, CostMap, PlanError, Untraversable};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random map: e in [100, 250] J/m with about `blocked` of the pixels NaN (untraversable).
fn random_map(w: usize, h: usize, blocked: f64, seed: u64) -> Grid<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Grid::from_fn(w, h, |_, _| {
        if rng.random_bool(blocked) {
            f32::NAN
        } else {
            rng.random_range(100.0..250.0)
        }
    })
}

fn open_cells(g: &Grid<f32>) -> Vec<(usize, usize)> {
    g.iter_xy()
        .filter(|(_, _, v)| v.is_finite())
        .map(|(x, y, _)| (x, y))
        .collect()
}

/// The graph's edges as (from, to, straight?, energy J), row-major cells, written
/// independently of the planner.
fn edges(g: &Grid<f32>, gsd: f64) -> Vec<(usize, usize, bool, f64)> {
    let (w, h) = (g.width() as i64, g.height() as i64);
    let ok = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w && y < h && g.get(x as usize, y as usize).is_finite()
    };
    let mut edges = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if !ok(x, y) {
                continue;
            }
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx, dy) == (0, 0) || !ok(nx, ny) {
                        continue;
                    }
                    if dx != 0 && dy != 0 && (!ok(x + dx, y) || !ok(x, y + dy)) {
                        continue;
                    }
                    let len = ((dx * dx + dy * dy) as f64).sqrt() * gsd;
                    let e = 0.5
                        * (*g.get(x as usize, y as usize) as f64
                            + *g.get(nx as usize, ny as usize) as f64);
                    let (from, to) = ((y * w + x) as usize, (ny * w + nx) as usize);
                    edges.push((from, to, dx == 0 || dy == 0, len * e));
                }
            }
        }
    }
    edges
}

/// Bellman-Ford on energy over the same graph.
fn bellman_ford(g: &Grid<f32>, gsd: f64, start: (usize, usize)) -> Vec<f64> {
    let edges = edges(g, gsd);
    let mut dist = vec![f64::INFINITY; g.width() * g.height()];
    dist[start.1 * g.width() + start.0] = 0.0;
    for _ in 0..dist.len() {
        let mut changed = false;
        for &(a, b, _, c) in &edges {
            if dist[a] + c < dist[b] - 1e-12 {
                dist[b] = dist[a] + c;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    dist
}

/// Bellman-Ford on (length, energy) in that order: per cell the straight and diagonal steps of
/// its shortest paths and the least energy among them.
fn shortest_then_cheapest(
    g: &Grid<f32>,
    gsd: f64,
    start: (usize, usize),
) -> Vec<Option<(u64, u64, f64)>> {
    let edges = edges(g, gsd);
    let length = |(s, d, _): (u64, u64, f64)| s as f64 + d as f64 * std::f64::consts::SQRT_2;
    let mut best: Vec<Option<(u64, u64, f64)>> = vec![None; g.width() * g.height()];
    best[start.1 * g.width() + start.0] = Some((0, 0, 0.0));
    for _ in 0..best.len() {
        let mut changed = false;
        for &(a, b, straight, c) in &edges {
            let Some((s, d, e)) = best[a] else { continue };
            let cand = if straight {
                (s + 1, d, e + c)
            } else {
                (s, d + 1, e + c)
            };
            let better = match best[b] {
                None => true,
                Some(old) => {
                    length(cand) < length(old) - 1e-9
                        || ((cand.0, cand.1) == (old.0, old.1) && cand.2 < old.2 - 1e-9)
                }
            };
            if better {
                best[b] = Some(cand);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    best
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

proptest! {
    // A fixed seed keeps CI reproducible; raise PROPTEST_CASES locally to explore more.
    #![proptest_config(ProptestConfig { rng_seed: RngSeed::Fixed(0x9a70), ..ProptestConfig::with_cases(48) })]

    #[test]
    fn optimal_energy_is_consistent_and_bounded(w in 2usize..24, h in 2usize..24, blocked in 0.0f64..0.35, seed in any::<u64>(), gsd in 0.05f64..2.0) {
        let g = random_map(w, h, blocked, seed);
        let cells = open_cells(&g);
        prop_assume!(cells.len() >= 2);
        let map = CostMap::new(&g, gsd, Untraversable::default()).unwrap();
        let (a, b) = (cells[seed as usize % cells.len()], cells[(seed as usize / 7) % cells.len()]);
        let field = map.cost_field(a).unwrap();
        let reference = bellman_ford(&g, gsd, a);
        for &(x, y) in &cells {
            let bf = reference[y * w + x];
            match field.energy_to(x, y) {
                Some(e) => prop_assert!(close(e, bf), "({x},{y}) {e} vs brute force {bf}"),
                None => prop_assert!(bf.is_infinite()),
            }
        }
        let both = map.energy_path(a, b, Algorithm::Bidirectional);
        match (map.energy_path(a, b, Algorithm::Dijkstra), map.energy_path(a, b, Algorithm::AStar)) {
            (Ok(d), Ok(s)) => {
                prop_assert!(close(d.cost, s.cost), "dijkstra {} vs A* {}", d.cost, s.cost);
                let both = both.unwrap();
                prop_assert!(close(d.cost, both.cost), "dijkstra {} vs bidirectional {}", d.cost, both.cost);
                for p in [&d, &s, &both] {
                    let re = map.evaluate(&p.path).unwrap();
                    prop_assert!(close(p.cost, re.energy_j));
                    prop_assert_eq!(p.path.cells.first(), Some(&a));
                    prop_assert_eq!(p.path.cells.last(), Some(&b));
                }
                prop_assert!(close(d.cost, field.energy_to(b.0, b.1).unwrap()));
                let short = map.shortest_path(a, b).unwrap();
                prop_assert!(d.cost <= short.stats.energy_j * (1.0 + 1e-12));
                prop_assert!(short.stats.length_m <= d.stats.length_m * (1.0 + 1e-12));
                let straight = ((a.0 as f64 - b.0 as f64).hypot(a.1 as f64 - b.1 as f64)) * gsd;
                prop_assert!(d.cost >= straight * map.min_e() * (1.0 - 1e-12));
            }
            (Err(PlanError::NoPath { .. }), Err(PlanError::NoPath { .. })) => {
                prop_assert!(reference[b.1 * w + b.0].is_infinite());
                prop_assert!(matches!(both, Err(PlanError::NoPath { .. })), "{both:?}");
            }
            (x, y) => prop_assert!(false, "dijkstra {x:?} vs A* {y:?}"),
        }
    }

    #[test]
    fn budget_paths_respect_the_budget(w in 3usize..12, h in 3usize..12, blocked in 0.0f64..0.25, seed in any::<u64>(), slack in 0.0f64..0.5) {
        let g = random_map(w, h, blocked, seed);
        let cells = open_cells(&g);
        prop_assume!(cells.len() >= 2);
        let map = CostMap::new(&g, 1.0, Untraversable::default()).unwrap();
        let (a, b) = (cells[0], cells[cells.len() - 1]);
        let Ok(best) = map.energy_path(a, b, Algorithm::AStar) else { return Ok(()) };
        let short = map.shortest_path(a, b).unwrap();
        let budget = best.cost + slack * (short.stats.energy_j - best.cost).max(1.0);
        let exact = map.shortest_within_budget_exact(a, b, budget, 2_000_000).unwrap();
        let larac = map.shortest_within_budget_larac(a, b, budget).unwrap();
        for p in [&exact, &larac] {
            prop_assert!(p.planned.stats.energy_j <= budget * (1.0 + 1e-9), "{} > {budget}", p.planned.stats.energy_j);
            prop_assert!(p.planned.stats.length_m >= short.stats.length_m * (1.0 - 1e-12));
            prop_assert!(p.gap >= 0.0);
        }
        prop_assert!(exact.planned.stats.length_m <= larac.planned.stats.length_m * (1.0 + 1e-9));
        prop_assert!(exact.planned.stats.length_m >= larac.lower_bound_m * (1.0 - 1e-9));
        let too_little = map.shortest_within_budget_exact(a, b, best.cost * 0.99, 1000);
        let is_below = matches!(too_little, Err(PlanError::BudgetBelowMinimum { .. }));
        prop_assert!(best.cost == 0.0 || is_below);
    }

    #[test]
    fn turn_costs_only_add_energy(w in 2usize..16, h in 2usize..16, seed in any::<u64>(), turn in 0.0f64..200.0) {
        let g = random_map(w, h, 0.15, seed);
        let cells = open_cells(&g);
        prop_assume!(cells.len() >= 2);
        let map = CostMap::new(&g, 0.5, Untraversable::default()).unwrap();
        let (a, b) = (cells[0], cells[cells.len() - 1]);
        let Ok(plain) = map.energy_path(a, b, Algorithm::Dijkstra) else { return Ok(()) };
        let free = map.energy_path_with_turns(a, b, 0.0).unwrap();
        prop_assert!(close(free.cost, plain.cost));
        let turned = map.energy_path_with_turns(a, b, turn).unwrap();
        let re = map.evaluate_with_turns(&turned.path, turn).unwrap();
        prop_assert!(close(turned.cost, re.energy_j), "{} vs {}", turned.cost, re.energy_j);
        prop_assert!(turned.cost >= plain.cost * (1.0 - 1e-12));
        let plain_turned = map.evaluate_with_turns(&plain.path, turn).unwrap();
        prop_assert!(turned.cost <= plain_turned.energy_j * (1.0 + 1e-12));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: RngSeed::Fixed(0x5407), ..ProptestConfig::with_cases(48) })]

    #[test]
    fn shortest_path_is_the_cheapest_of_the_shortest(w in 2usize..16, h in 2usize..16, blocked in 0.0f64..0.3, seed in any::<u64>(), gsd in 0.05f64..2.0, classes in any::<bool>()) {
        // With `classes`, e takes three values only, so many shortest paths tie on energy too.
        let mut g = random_map(w, h, blocked, seed);
        if classes {
            g = Grid::from_fn(w, h, |x, y| {
                let v = *g.get(x, y);
                if v.is_finite() { [100.0, 150.0, 200.0][(x / 3 + y / 2) % 3] } else { v }
            });
        }
        let cells = open_cells(&g);
        prop_assume!(cells.len() >= 2);
        let map = CostMap::new(&g, gsd, Untraversable::default()).unwrap();
        let (a, b) = (cells[seed as usize % cells.len()], cells[(seed as usize / 7) % cells.len()]);
        let reference = shortest_then_cheapest(&g, gsd, a)[b.1 * w + b.0];
        match (map.shortest_path(a, b), reference) {
            (Ok(p), Some((s, d, e))) => {
                let length = (s as f64 + d as f64 * std::f64::consts::SQRT_2) * gsd;
                prop_assert!(close(p.stats.length_m, length), "length {} vs {length}", p.stats.length_m);
                prop_assert!(close(p.stats.energy_j, e), "energy {} vs {e}", p.stats.energy_j);
            }
            (Err(PlanError::NoPath { .. }), None) => {}
            (x, y) => prop_assert!(false, "planner {x:?} vs brute force {y:?}"),
        }
    }
}

/// Over many rounds of the two searches, on a map of three costs where many paths tie: the
/// same optimal energy as Dijkstra, and the same path every time.
#[test]
fn bidirectional_search_is_optimal_and_deterministic() {
    let g = random_map(220, 180, 0.1, 7);
    let g = Grid::from_fn(220, 180, |x, y| {
        let v = *g.get(x, y);
        if v.is_finite() {
            [100.0, 150.0, 200.0][(x / 9 + y / 7) % 3]
        } else {
            v
        }
    });
    let cells = open_cells(&g);
    let map = CostMap::new(&g, 0.1, Untraversable::default()).unwrap();
    let (a, b) = (cells[0], cells[cells.len() - 1]);
    let d = map.energy_path(a, b, Algorithm::Dijkstra).unwrap();
    let first = map.energy_path(a, b, Algorithm::Bidirectional).unwrap();
    assert!(
        first.expanded > 2 * 8192,
        "several rounds: {}",
        first.expanded
    );
    assert!(close(d.cost, first.cost), "{} vs {}", d.cost, first.cost);
    assert!(close(first.cost, first.stats.energy_j));
    for _ in 0..3 {
        let again = map.energy_path(a, b, Algorithm::Bidirectional).unwrap();
        assert_eq!(again.path, first.path);
    }
}

#[test]
fn diagonals_do_not_cut_blocked_corners() {
    // . #
    // # .   the two open pixels touch only at a corner: no path.
    let g = Grid::from_vec(2, 2, vec![100.0, f32::NAN, f32::NAN, 100.0]).unwrap();
    let map = CostMap::new(&g, 1.0, Untraversable::default()).unwrap();
    assert!(matches!(
        map.energy_path((0, 0), (1, 1), Algorithm::AStar),
        Err(PlanError::NoPath { .. })
    ));
    let high = Untraversable {
        policy: BlockedPolicy::HighCost(250.0),
        ..Default::default()
    };
    let map = CostMap::new(&g, 1.0, high).unwrap();
    let p = map.energy_path((0, 0), (1, 1), Algorithm::AStar).unwrap();
    assert!(
        (p.cost - 100.0 * 2f64.sqrt()).abs() < 1e-9,
        "diagonal allowed once nothing is blocked"
    );
}

#[test]
fn energy_path_detours_over_cheap_terrain() {
    // A costly band across the middle with a cheap gap at the far left.
    let g = Grid::from_fn(6, 11, |x, y| {
        if (4..=6).contains(&y) && x > 0 {
            1000.0
        } else {
            100.0
        }
    });
    let map = CostMap::new(&g, 1.0, Untraversable::default()).unwrap();
    let e = map.energy_path((5, 0), (5, 10), Algorithm::AStar).unwrap();
    let s = map.shortest_path((5, 0), (5, 10)).unwrap();
    assert!(e.stats.energy_j < s.stats.energy_j);
    assert!(e.stats.length_m > s.stats.length_m);
    assert!(energymap_planner::savings_pct(s.stats.energy_j, e.stats.energy_j) > 0.0);
    let profile = map.profile(&e.path).unwrap();
    assert_eq!(profile.len(), e.path.cells.len());
    assert!((profile.last().unwrap().cumulative_j - e.stats.energy_j).abs() < 1e-9);
}

#[test]
fn bad_queries_are_typed_errors() {
    let mut g = Grid::filled(4, 4, 120.0f32);
    g.set(1, 1, f32::NAN);
    let map = CostMap::new(&g, 1.0, Untraversable::default()).unwrap();
    let e = map
        .energy_path((9, 0), (0, 0), Algorithm::AStar)
        .unwrap_err();
    assert!(e.to_string().contains("start (9, 0) is outside"), "{e}");
    let e = map
        .energy_path((0, 0), (1, 1), Algorithm::AStar)
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("goal (1, 1) is on an untraversable pixel"),
        "{e}"
    );
    g.set(2, 2, -5.0);
    let e = CostMap::new(&g, 1.0, Untraversable::default()).unwrap_err();
    assert_eq!(
        e,
        PlanError::InvalidCost {
            x: 2,
            y: 2,
            value: -5.0
        }
    );
    g.set(2, 2, 120.0);
    let strict = Untraversable {
        nan: false,
        ..Default::default()
    };
    assert!(matches!(
        CostMap::new(&g, 1.0, strict),
        Err(PlanError::InvalidCost { x: 1, y: 1, .. })
    ));
    assert!(matches!(
        CostMap::new(&g, 0.0, Untraversable::default()),
        Err(PlanError::InvalidGsd(_))
    ));
    let t = Untraversable {
        threshold: Some(119.0),
        ..Default::default()
    };
    let e = CostMap::new(&g, 1.0, t)
        .unwrap()
        .energy_path((0, 0), (3, 3), Algorithm::AStar)
        .unwrap_err();
    assert!(matches!(e, PlanError::Untraversable { .. }));
    let e = map
        .shortest_within_budget_larac((0, 0), (3, 3), 10.0)
        .unwrap_err();
    assert!(matches!(e, PlanError::BudgetBelowMinimum { .. }), "{e}");
}

/// The cost field equals scikit-image's `MCP_Geometric.find_costs` (same edge model) on a
/// committed 32x32 map. (With blocked pixels the two differ by design: scikit-image lets a
/// diagonal cut a blocked corner, this planner does not.)
#[test]
fn cost_field_matches_scikit_image() {
    let dir = manifest_dir().join("tests/data");
    let grid = energymap_formats::io::read_npy(&dir.join("mcp_32.npy")).unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("mcp_32.json")).unwrap()).unwrap();
    let map = CostMap::new(&grid, 1.0, Untraversable::default()).unwrap();
    let field = map.cost_field((0, 0)).unwrap();
    let mut same = 0;
    for p in reference["points"].as_array().unwrap() {
        let (x, y) = (
            p["x"].as_u64().unwrap() as usize,
            p["y"].as_u64().unwrap() as usize,
        );
        let theirs = p["cost"].as_f64().unwrap();
        let ours = field.energy_to(x, y).unwrap();
        assert!(
            (ours - theirs).abs() <= 1e-9 * theirs,
            "({x},{y}) {ours} vs {theirs}"
        );
        same += 1;
    }
    assert_eq!(same, 121);
}

#[test]
fn shortest_path_breaks_length_ties_by_energy() {
    // (0,0) -> (2,1): E then SE via (1,0), or SE then E via (1,1); same length either way.
    for (via_top, via_bottom) in [(200.0f32, 100.0f32), (100.0, 200.0)] {
        let g =
            Grid::from_vec(3, 2, vec![100.0, via_top, 100.0, 100.0, via_bottom, 100.0]).unwrap();
        let map = CostMap::new(&g, 1.0, Untraversable::default()).unwrap();
        let s = map.shortest_path((0, 0), (2, 1)).unwrap();
        let cheap = if via_top < via_bottom { (1, 0) } else { (1, 1) };
        assert_eq!(s.path.cells[1], cheap, "{:?}", s.path.cells);
    }
}

#[test]
fn high_cost_never_makes_terrain_cheaper() {
    let g = Grid::from_vec(3, 1, vec![100.0, 1000.0, f32::NAN]).unwrap();
    let high = Untraversable {
        threshold: Some(500.0),
        policy: BlockedPolicy::HighCost(250.0),
        ..Default::default()
    };
    let map = CostMap::new(&g, 1.0, high).unwrap();
    assert_eq!(
        (map.e_at(1, 0), map.e_at(2, 0)),
        (Some(1000.0), Some(250.0))
    );
    let bad = Untraversable {
        threshold: Some(f32::NAN),
        ..Default::default()
    };
    assert!(matches!(
        CostMap::new(&g, 1.0, bad),
        Err(PlanError::InvalidThreshold(_))
    ));
}

// The package's directory as cargo gives it at run time (a test binary built in one checkout
// and reused by a target folder shared with another must read this checkout's files), else
// where it was built.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
