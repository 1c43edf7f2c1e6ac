//! Properties of the GP: interpolation, variance, the likelihood gradient, the sparse
//! approximations against the exact GP, bad input, and the reference's sampling finding.

use energymap_data::SampleConfig;
use energymap_data::{Environment, RobotProfile};
use energymap_gp_baseline::{
    Approximation, CompareOptions, ExactGp, GpError, GpParams, GridSpec, Inducing, Kernel,
    Observations, Posterior, SamplingCase, SparseGp, compare_sampling, lml_gradient, sparse_error,
};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// Distinct points on an integer lattice (m) with values in J/m.
fn observations() -> impl Strategy<Value = Observations> {
    proptest::collection::btree_set((0i32..12, 0i32..12), 2..30).prop_flat_map(|cells| {
        let n = cells.len();
        (Just(cells), proptest::collection::vec(80.0f64..300.0, n)).prop_map(|(cells, values)| {
            let points = cells.iter().map(|&(x, y)| [x as f64, y as f64]).collect();
            Observations::new(points, values).unwrap()
        })
    })
}

fn kernel() -> impl Strategy<Value = Kernel> {
    prop_oneof![Just(Kernel::SquaredExponential), Just(Kernel::Matern52)]
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: RngSeed::Fixed(0x6b9), ..ProptestConfig::with_cases(48) })]

    #[test]
    fn noise_free_posterior_mean_interpolates(obs in observations(), kernel in kernel(), l in 0.4f64..1.5) {
        let params = GpParams::isotropic(kernel, 2500.0, l, 1e-9);
        let gp = ExactGp::fit(&obs, &params).unwrap();
        let p = gp.predict(obs.points(), false);
        for (m, y) in p.mean.iter().zip(obs.values()) {
            prop_assert!((m - y).abs() < 1e-3, "mean {m} at a measurement of {y}");
        }
    }

    #[test]
    fn variance_is_non_negative_and_smallest_at_measurements(
        obs in observations(), kernel in kernel(), l in 0.4f64..1.5,
    ) {
        let params = GpParams::isotropic(kernel, 2500.0, l, 1e-6);
        let gp = ExactGp::fit(&obs, &params).unwrap();
        let at_data = gp.predict(obs.points(), true).variance.unwrap();
        // Half a cell from every lattice point: never a measurement.
        let queries: Vec<[f64; 2]> = (0..13)
            .flat_map(|y| (0..13).map(move |x| [x as f64 - 0.5, y as f64 - 0.5]))
            .collect();
        let elsewhere = gp.predict(&queries, true).variance.unwrap();
        prop_assert!(at_data.iter().chain(&elsewhere).all(|v| *v >= 0.0));
        let worst_at_data = at_data.iter().cloned().fold(0.0, f64::max);
        let best_elsewhere = elsewhere.iter().cloned().fold(f64::INFINITY, f64::min);
        prop_assert!(worst_at_data <= best_elsewhere, "{worst_at_data} > {best_elsewhere}");
        prop_assert!(elsewhere.iter().all(|v| *v <= params.signal_variance * (1.0 + 1e-9)));
    }

    #[test]
    fn likelihood_gradient_matches_finite_differences(
        obs in observations(), kernel in kernel(),
        s2 in 100.0f64..5000.0, lx in 0.5f64..4.0, ly in 0.5f64..4.0, noise in 1.0f64..100.0,
    ) {
        let params = GpParams { kernel, signal_variance: s2, length_scale: [lx, ly], noise_variance: noise };
        let g = lml_gradient(&obs, &params).unwrap();
        let h = 1e-5;
        for k in 0..4 {
            let at = |t: f64| {
                let mut p = params;
                match k {
                    0 => p.signal_variance *= t.exp(),
                    1 => p.length_scale[0] *= t.exp(),
                    2 => p.length_scale[1] *= t.exp(),
                    _ => p.noise_variance *= t.exp(),
                }
                ExactGp::fit(&obs, &p).unwrap().log_marginal_likelihood()
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            let tol = 1e-5 * fd.abs().max(1.0);
            prop_assert!((fd - g.gradient[k]).abs() < tol, "theta_{k}: analytic {} vs fd {fd}", g.gradient[k]);
        }
    }

    #[test]
    fn sparse_gp_with_the_data_as_inducing_points_is_exact(
        obs in observations(), kernel in kernel(), l in 0.5f64..2.0,
        approximation in prop_oneof![Just(Approximation::Vfe), Just(Approximation::Fitc)],
    ) {
        let params = GpParams::isotropic(kernel, 2500.0, l, 25.0);
        let exact = ExactGp::fit(&obs, &params).unwrap();
        let inducing = Inducing::Points(obs.points().to_vec());
        let sparse = SparseGp::fit(&obs, &params, &inducing, approximation).unwrap();
        let grid = GridSpec::new(12, 12, 1.0).unwrap();
        let a = exact.predict_grid(grid, true);
        let b = sparse.predict_grid(grid, true);
        for (x, y) in a.mean.as_slice().iter().zip(b.mean.as_slice()) {
            prop_assert!((x - y).abs() < 1e-2, "mean {x} vs {y}");
        }
        let (va, vb) = (a.variance.unwrap(), b.variance.unwrap());
        for (x, y) in va.as_slice().iter().zip(vb.as_slice()) {
            prop_assert!((x - y).abs() < 1e-2 * 2500.0_f32.sqrt(), "variance {x} vs {y}");
        }
    }
}

#[test]
fn grid_prediction_equals_pointwise_prediction() {
    let obs = Observations::new(
        vec![[0.3, 0.4], [2.1, 1.7], [3.3, 0.2], [1.0, 3.1]],
        vec![120.0, 180.0, 240.0, 150.0],
    )
    .unwrap();
    for kernel in [Kernel::SquaredExponential, Kernel::Matern52] {
        let params = GpParams::isotropic(kernel, 900.0, 1.2, 4.0);
        let gp = ExactGp::fit(&obs, &params).unwrap();
        let grid = GridSpec::new(9, 7, 0.5).unwrap();
        let queries: Vec<[f64; 2]> = (0..7)
            .flat_map(|y| (0..9).map(move |x| [grid.coordinate(x), grid.coordinate(y)]))
            .collect();
        let p = gp.predict(&queries, true);
        for variance in [false, true] {
            let m = gp.predict_grid(grid, variance);
            for (a, b) in m.mean.as_slice().iter().zip(&p.mean) {
                assert!((*a as f64 - b).abs() < 1e-3);
            }
        }
        let v = gp.predict_grid(grid, true).variance.unwrap();
        for (a, b) in v.as_slice().iter().zip(p.variance.as_ref().unwrap()) {
            assert!((*a as f64 - b).abs() < 1e-3);
        }
    }
}

#[test]
fn conflicting_duplicates_are_absorbed_by_the_noise() {
    let obs = Observations::new(
        vec![[1.0, 1.0], [1.0, 1.0], [2.0, 1.0]],
        vec![100.0, 140.0, 200.0],
    )
    .unwrap();
    let params = GpParams::isotropic(Kernel::SquaredExponential, 900.0, 1.0, 16.0);
    let gp = ExactGp::fit(&obs, &params).unwrap();
    assert_eq!(gp.jitter(), 0.0);
    let m = gp.predict(&[[1.0, 1.0]], false).mean[0];
    assert!(m > 100.0 && m < 140.0, "{m}");

    // Without noise the matrix is singular: jitter makes it positive definite, and says so.
    let noiseless = GpParams::isotropic(Kernel::SquaredExponential, 900.0, 1.0, 0.0);
    let gp = ExactGp::fit(&obs, &noiseless).unwrap();
    assert!(gp.jitter() > 0.0);
    assert!(gp.predict(&[[1.5, 1.0]], true).mean[0].is_finite());
}

#[test]
fn bad_parameters_are_clear_errors() {
    let obs = Observations::new(vec![[0.0, 0.0], [1.0, 0.0]], vec![1.0, 2.0]).unwrap();
    let bad = GpParams::isotropic(Kernel::Matern52, 1.0, -1.0, 0.1);
    let e = ExactGp::fit(&obs, &bad).unwrap_err();
    assert!(matches!(e, GpError::InvalidParameter(_)));
    assert!(e.to_string().contains("length scale"), "{e}");
    assert!(GridSpec::new(0, 4, 0.1).is_err());
    let e = SparseGp::fit(
        &obs,
        &GpParams::isotropic(Kernel::Matern52, 1.0, 1.0, 0.1),
        &Inducing::Grid { nx: 0, ny: 3 },
        Approximation::Vfe,
    )
    .unwrap_err();
    assert!(e.to_string().contains("inducing"), "{e}");
}

#[test]
fn sparse_approximations_track_the_exact_gp() {
    // 900 noisy samples of a smooth field; 15x15 inducing points spaced under a length scale.
    let points: Vec<[f64; 2]> = (0..900)
        .map(|i| {
            let g = 1.324_717_957_244_746_f64;
            [
                ((0.5 + i as f64 / g) % 1.0) * 20.0,
                ((0.5 + i as f64 / (g * g)) % 1.0) * 20.0,
            ]
        })
        .collect();
    let values = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            180.0 + 40.0 * (p[0] / 4.0).sin() * (p[1] / 5.0).cos() + ((i * 37) % 11) as f64 - 5.0
        })
        .collect();
    let obs = Observations::new(points, values).unwrap();
    let params = GpParams::isotropic(Kernel::SquaredExponential, 1600.0, 3.0, 9.0);
    let grid = GridSpec::new(40, 40, 0.5).unwrap();
    for inducing in [
        Inducing::Grid { nx: 15, ny: 15 },
        Inducing::KMeans {
            count: 225,
            iterations: 10,
            seed: 3,
        },
    ] {
        for approximation in [Approximation::Vfe, Approximation::Fitc] {
            let e = sparse_error(&obs, &params, &inducing, approximation, grid).unwrap();
            assert!(
                e.rmse_j_per_m < 1.0 && e.relative_to_spread < 0.05,
                "{inducing:?} {approximation:?}: {e:?}"
            );
        }
    }
    // Too few inducing points for the length scale lose contrast, and the error says so.
    let coarse = sparse_error(
        &obs,
        &params,
        &Inducing::Grid { nx: 3, ny: 3 },
        Approximation::Vfe,
        grid,
    )
    .unwrap();
    assert!(coarse.relative_to_spread > 0.2, "{coarse:?}");
}

#[test]
fn uniform_samples_beat_transects_on_piecewise_constant_maps() {
    // The reference's Fig. 2: GP reconstruction works from 1 % uniform samples and fails from
    // transects, whose samples bunch along a few lines.
    let robot = RobotProfile::builtin("rover").unwrap();
    let config = SampleConfig::default();
    let cases: Vec<SamplingCase> = (0..2)
        .map(|seed| {
            let s = energymap_synthetic::generate_sample(
                Environment::Cornfield,
                &robot,
                &config,
                40 + seed,
            )
            .unwrap();
            let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
            SamplingCase {
                truth: s.true_energy,
                evaluate: Some(measurable.clone()),
                measurable,
            }
        })
        .collect();
    let r = compare_sampling(&cases, &CompareOptions::default(), 7).unwrap();
    let (u, t) = (r.uniform.metrics, r.transects.metrics);
    assert!(
        u.mare * 1.25 < t.mare && u.rmse_j_per_m * 1.25 < t.rmse_j_per_m,
        "uniform {u:?} vs transects {t:?}"
    );
    assert!((r.uniform.measured_fraction - 0.01).abs() < 0.002);
}
