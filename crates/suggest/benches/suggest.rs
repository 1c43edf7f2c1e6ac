//! Suggestion benchmarks on synthetic maps: smooth e in [100, 200] J/m with a few
//! untraversable discs, a smooth expected-error field and a few measured transects; K = 8,
//! default options, `Gain { per: Metre, lookahead: 8 }`, at 512 and 1024 px square. The
//! planner's single-source cost field on the same map is benched beside it: a suggestion runs
//! one per leg, most of its time.
//!
//! Run: `cargo bench --profile dev -p energymap-suggest` (the profile tests use, the planner at
//! opt-level 3 in it), or `cargo bench -p energymap-suggest` for the release profile.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use energymap_grid::Grid;
use energymap_planner::{CostMap, Untraversable};
use energymap_suggest::{Belief, Budget, Per, Rule, SuggestOptions, suggest};

const SIZES: [usize; 2] = [512, 1024];
const GSD_M: f64 = 0.1;

/// The synthetic scene at `n` px square.
struct Scene {
    energy: Grid<f32>,
    ok: Grid<bool>,
    error: Grid<f32>,
    measured: Grid<bool>,
    start: (usize, usize),
}

fn scene(n: usize) -> Scene {
    let f = n as f32;
    let discs = [
        (0.2, 0.3, 0.06),
        (0.7, 0.2, 0.05),
        (0.4, 0.75, 0.08),
        (0.85, 0.8, 0.04),
        (0.15, 0.85, 0.05),
        (0.6, 0.5, 0.03),
    ];
    let wall = |x: usize, y: usize| {
        discs.iter().any(|&(cx, cy, r)| {
            let (dx, dy) = (x as f32 / f - cx, y as f32 / f - cy);
            dx * dx + dy * dy <= r * r
        })
    };
    let energy = Grid::from_fn(n, n, |x, y| {
        if wall(x, y) {
            f32::NAN
        } else {
            let (u, v) = (x as f32 / 37.0, y as f32 / 53.0);
            150.0 + 35.0 * u.sin() * v.cos() + 15.0 * (0.3 * u + 0.7 * v).sin()
        }
    });
    let ok = energy.map(|e| e.is_finite());
    let error = Grid::from_fn(n, n, |x, y| {
        let (u, v) = (x as f32 / 61.0, y as f32 / 89.0);
        6.0 + 4.0 * (u + 0.5 * v).sin() * (0.8 * v).cos()
    });
    // Earlier transects: ten horizontal runs of 100 px.
    let mut measured = Grid::filled(n, n, false);
    for k in 0..10 {
        let (x0, y) = ((k * 97) % (n - 100), (k * 131 + 17) % n);
        for x in x0..x0 + 100 {
            measured.set(x, y, true);
        }
    }
    Scene {
        energy,
        ok,
        error,
        measured,
        start: (n / 2, n / 2 + n / 8),
    }
}

fn bench(c: &mut Criterion) {
    let options = SuggestOptions {
        count: 8,
        rule: Rule::Gain {
            per: Per::Metre,
            lookahead: 8,
        },
        ..SuggestOptions::default()
    };
    for n in SIZES {
        let s = scene(n);
        let belief = Belief {
            energy: &s.energy,
            transect_ok: &s.ok,
            expected_error: &s.error,
            gsd_m: GSD_M,
            groups: None,
        };
        let budget = Budget::Metres(0.5 * n as f64);
        let run = || suggest(&belief, &s.measured, s.start, budget, &options).unwrap();
        let once = run();
        eprintln!(
            "{n}x{n}: {} legs, {:.1} m, {:.0} J, expected error {:.0} -> {:.0}",
            once.legs.len(),
            once.metres,
            once.joules,
            once.expected_error_before,
            once.expected_error_after
        );
        let map = CostMap::new(&s.energy, GSD_M, Untraversable::default()).unwrap();
        let mut group = c.benchmark_group(format!("{n}x{n}"));
        group.sample_size(10);
        group.measurement_time(Duration::from_secs(if n >= 1024 { 40 } else { 10 }));
        group.bench_function("gain_metre_lookahead8_k8", |b| b.iter(|| black_box(run())));
        group.bench_function("planner_cost_field", |b| {
            b.iter(|| black_box(map.cost_field(s.start).unwrap()))
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
