//! GP benchmarks: the reference's setting (n = 1,000 measurements, hyperparameters fitted, mean
//! and variance predicted at every pixel of a 256x256 map) and the sparse approximation at
//! n = 10^5 on 4096x4096 (mean map). Before timing, the sparse GP's error against the exact GP is
//! measured where both run (n = 3,000 on 512x512) and written to
//! `target/criterion/gp_sparse_vs_exact.json`.
//!
//! Run: `cargo bench --profile dev -p energymap-gp-baseline`; `python3 experiments/gp_sklearn.py bench`
//! times scikit-learn on the same case, then runs the n = 1,000 benchmark, in one go.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use energymap_gp_baseline::{
    Approximation, ExactGp, FitOptions, GpParams, GridSpec, Inducing, Observations, Posterior,
    SparseGp, fit_hyperparameters, sparse_error,
};
use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;

const GSD: f64 = 0.1;

/// The case of `experiments/gp_sklearn.py` (`bench_case`), from the library.
fn bench_case(n: usize, size: usize) -> Observations {
    energymap_gp_baseline::bench_case(n, size, GSD).expect("finite case")
}

fn fit(obs: &Observations) -> GpParams {
    fit_hyperparameters(obs, &FitOptions::default())
        .expect("fit")
        .params
}

fn subsample(obs: &Observations, k: usize) -> Observations {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let picked = index::sample(&mut rng, obs.len(), k.min(obs.len())).into_vec();
    obs.subset(&picked).expect("subset")
}

fn exact_fit_predict(obs: &Observations, grid: GridSpec) -> f32 {
    let params = fit(obs);
    let gp = ExactGp::fit(obs, &params).expect("exact fit");
    let map = gp.predict_grid(grid, true);
    map.mean.as_slice()[0] + map.variance.expect("variance").as_slice()[0]
}

fn sparse_fit_predict(obs: &Observations, grid: GridSpec, inducing: &Inducing) -> f32 {
    let params = fit(&subsample(obs, 1500));
    let gp = SparseGp::fit(obs, &params, inducing, Approximation::Vfe).expect("sparse fit");
    gp.predict_grid(grid, false).mean.as_slice()[0]
}

/// Error of sparse against exact mean maps where both run (`energymap_gp_baseline::sparse_error`).
fn sparse_vs_exact() {
    let (n, size) = (3000, 512);
    let obs = bench_case(n, size);
    let grid = GridSpec::new(size, size, GSD).expect("grid");
    let params = fit(&subsample(&obs, 1500));
    let mut rows = Vec::new();
    for (name, inducing) in [
        (
            "kmeans-256",
            Inducing::KMeans {
                count: 256,
                iterations: 10,
                seed: 0,
            },
        ),
        (
            "kmeans-1024",
            Inducing::KMeans {
                count: 1024,
                iterations: 10,
                seed: 0,
            },
        ),
        ("grid-32x32", Inducing::Grid { nx: 32, ny: 32 }),
    ] {
        for approximation in [Approximation::Vfe, Approximation::Fitc] {
            let e = sparse_error(&obs, &params, &inducing, approximation, grid).expect("sparse");
            println!(
                "sparse vs exact, n={n} on {size}^2: {name} {approximation:?}: RMSE {:.3} J/m \
                 ({:.2} % of the map's spread), max {:.1} J/m",
                e.rmse_j_per_m,
                100.0 * e.relative_to_spread,
                e.max_abs_j_per_m
            );
            rows.push(format!(
                "{{\"inducing\": \"{name}\", \"approximation\": \"{approximation:?}\", \
                 \"rmse_j_per_m\": {}, \"max_abs_j_per_m\": {}, \"relative_to_spread\": {}}}",
                e.rmse_j_per_m, e.max_abs_j_per_m, e.relative_to_spread
            ));
        }
    }
    let json = format!(
        "{{\"n\": {n}, \"size\": {size}, \"params\": \"{params:?}\", \"rows\": [{}]}}\n",
        rows.join(", ")
    );
    write_report("gp_sparse_vs_exact.json", &json);
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("gp");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));
    let obs = bench_case(1000, 256);
    let grid = GridSpec::new(256, 256, GSD).expect("grid");
    group.bench_function("exact_n1000_fit_predict_256", |b| {
        b.iter(|| black_box(exact_fit_predict(&obs, grid)))
    });
    let obs = bench_case(100_000, 4096);
    let grid = GridSpec::new(4096, 4096, GSD).expect("grid");
    let inducing = Inducing::KMeans {
        count: 1024,
        iterations: 10,
        seed: 0,
    };
    group.bench_function("sparse_n100000_fit_predict_4096", |b| {
        b.iter(|| black_box(sparse_fit_predict(&obs, grid, &inducing)))
    });
    group.finish();
}

/// One timed run of the n = 1,000 case, split into fit and prediction, with the likelihood
/// reached (to compare with scikit-learn's), written to `target/criterion/gp_fit_n1000.json`.
fn report_n1000() {
    let obs = bench_case(1000, 256);
    let grid = GridSpec::new(256, 256, GSD).expect("grid");
    let t = Instant::now();
    let report = fit_hyperparameters(&obs, &FitOptions::default()).expect("fit");
    let gp = ExactGp::fit(&obs, &report.params).expect("exact fit");
    let fit_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    black_box(gp.predict_grid(grid, true));
    let predict_s = t.elapsed().as_secs_f64();
    println!(
        "n=1000: fit {fit_s:.3} s ({} iterations, {} likelihood evaluations, lml {:.3}), \
         predict mean+variance on 256^2 {predict_s:.3} s",
        report.iterations, report.evaluations, report.log_marginal_likelihood
    );
    let json = format!(
        "{{\"fit_s\": {fit_s}, \"predict_s\": {predict_s}, \"lml\": {}, \"iterations\": {}, \
         \"evaluations\": {}, \"params\": \"{:?}\"}}\n",
        report.log_marginal_likelihood, report.iterations, report.evaluations, report.params
    );
    write_report("gp_fit_n1000.json", &json);
}

fn write_report(name: &str, json: &str) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/criterion");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), json);
}

fn all(c: &mut Criterion) {
    let only_exact = std::env::args().any(|a| a.contains("exact_n1000"));
    report_n1000();
    if !only_exact {
        sparse_vs_exact();
    }
    benches(c);
}

criterion_group!(gp, all);
criterion_main!(gp);
