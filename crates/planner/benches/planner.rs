//! Planner benchmarks on random maps with e uniform in [100, 250] J/m: the single-source cost
//! field and one corner-to-corner path at 256, 1024 and 4096 px square, with the
//! `pathfinding` crate's Dijkstra on the same 8-connected graph as a peer (256 and 1024; at
//! 4096 its hash maps need minutes and gigabytes per run). Memory per pixel of the cost field
//! is written to `target/criterion/planner_memory.json`.
//!
//! Run: `cargo bench --profile dev -p energymap-planner` (the profile tests use; the planner is
//! built at opt-level 3 in it).

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use energymap_grid::Grid;
use energymap_planner::{Algorithm, CostMap, DIRECTIONS, STEP_PX, Untraversable};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIZES: [usize; 3] = [256, 1024, 4096];
const PEER_SIZES: [usize; 2] = [256, 1024];

fn random_map(n: usize) -> Grid<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    Grid::from_fn(n, n, |_, _| rng.random_range(100.0..250.0))
}

/// The same graph for the peer: integer micro-joules, as `pathfinding` needs `Ord` costs.
fn peer_successors(g: &Grid<f32>, (x, y): (usize, usize)) -> Vec<((usize, usize), u64)> {
    let (w, h) = (g.width() as i64, g.height() as i64);
    let e0 = *g.get(x, y) as f64;
    DIRECTIONS
        .iter()
        .zip(STEP_PX)
        .filter_map(|(&(dx, dy), len)| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            (nx >= 0 && ny >= 0 && nx < w && ny < h).then(|| {
                let e1 = *g.get(nx as usize, ny as usize) as f64;
                (
                    (nx as usize, ny as usize),
                    (len * 0.5 * (e0 + e1) * 1e6) as u64,
                )
            })
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut memory = Vec::new();
    for n in SIZES {
        let grid = random_map(n);
        let map = CostMap::new(&grid, 1.0, Untraversable::default()).unwrap();
        let (start, goal) = ((0, 0), (n - 1, n - 1));
        let mut group = c.benchmark_group(format!("{n}x{n}"));
        group.sample_size(10);
        if n >= 4096 {
            group.measurement_time(Duration::from_secs(60));
        }
        group.bench_function("cost_field", |b| {
            b.iter(|| black_box(map.cost_field(start).unwrap()))
        });
        for (name, algo) in [
            ("path_astar", Algorithm::AStar),
            ("path_dijkstra", Algorithm::Dijkstra),
            ("path_bidirectional", Algorithm::Bidirectional),
        ] {
            group.bench_function(name, |b| {
                b.iter(|| black_box(map.energy_path(start, goal, algo).unwrap()))
            });
        }
        if PEER_SIZES.contains(&n) {
            group.bench_with_input(
                BenchmarkId::new("pathfinding_dijkstra_all", n),
                &grid,
                |b, g| {
                    b.iter(|| {
                        black_box(pathfinding::prelude::dijkstra_all(&start, |&p| {
                            peer_successors(g, p)
                        }))
                    })
                },
            );
            group.bench_with_input(
                BenchmarkId::new("pathfinding_dijkstra_path", n),
                &grid,
                |b, g| {
                    b.iter(|| {
                        black_box(pathfinding::prelude::dijkstra(
                            &start,
                            |&p| peer_successors(g, p),
                            |&p| p == goal,
                        ))
                    })
                },
            );
        }
        group.finish();
        let field = map.cost_field(start).unwrap();
        memory.push(serde_json::json!({
            "size": n,
            "bytes_per_pixel": field.memory_bytes() as f64 / (n * n) as f64,
        }));
    }
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/criterion");
    std::fs::create_dir_all(&out).unwrap();
    let text = serde_json::to_string_pretty(&memory).unwrap();
    std::fs::write(out.join("planner_memory.json"), &text).unwrap();
    println!("cost-field memory: {text}");
}

criterion_group!(benches, bench);
criterion_main!(benches);
