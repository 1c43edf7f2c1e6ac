//! Agreement with scikit-learn's GaussianProcessRegressor on a fixed case written by
//! `experiments/gp_sklearn.py reference`: ConstantKernel times RBF or Matern(nu=2.5), plus
//! WhiteKernel, normalize_y=False, fitted to the values minus their mean.

use energymap_gp_baseline::{
    Bounds, ExactGp, FitOptions, GpParams, Kernel, Observations, Posterior, fit_hyperparameters,
    lml_gradient,
};
use serde_json::Value;

fn reference() -> Value {
    let text = include_str!("data/sklearn_gp.json");
    serde_json::from_str(text).expect("valid reference JSON")
}

fn pairs(v: &Value) -> Vec<[f64; 2]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

fn cases() -> Vec<(Observations, Vec<[f64; 2]>, GpParams, Value)> {
    let r = reference();
    let obs = Observations::new(pairs(&r["points"]), floats(&r["values"])).unwrap();
    let queries = pairs(&r["queries"]);
    r["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let kernel: Kernel = c["kernel"].as_str().unwrap().parse().unwrap();
            let params = GpParams::isotropic(
                kernel,
                c["signal_variance"].as_f64().unwrap(),
                c["length_scale"].as_f64().unwrap(),
                c["noise_variance"].as_f64().unwrap(),
            );
            (obs.clone(), queries.clone(), params, c.clone())
        })
        .collect()
}

#[test]
fn mean_variance_and_likelihood_equal_scikit_learn() {
    for (obs, queries, params, c) in cases() {
        let gp = ExactGp::fit(&obs, &params).unwrap();
        assert_eq!(gp.jitter(), 0.0);
        let lml = gp.log_marginal_likelihood();
        let want = c["lml"].as_f64().unwrap();
        assert!(
            rel(lml, want) < 1e-6,
            "{:?}: lml {lml} vs {want}",
            params.kernel
        );

        let p = gp.predict(&queries, true);
        let var = p.variance.unwrap();
        for (i, (m, want)) in p.mean.iter().zip(floats(&c["mean"])).enumerate() {
            assert!(
                rel(*m, want) < 1e-6,
                "{:?} mean {i}: {m} vs {want}",
                params.kernel
            );
        }
        // scikit-learn's std includes the white noise of a new measurement.
        for (i, (v, want)) in var.iter().zip(floats(&c["std"])).enumerate() {
            let std = (v + params.noise_variance).sqrt();
            assert!(
                rel(std, want) < 1e-6,
                "{:?} std {i}: {std} vs {want}",
                params.kernel
            );
        }
    }
}

#[test]
fn likelihood_gradient_equals_scikit_learn() {
    for (obs, _, params, c) in cases() {
        let g = lml_gradient(&obs, &params).unwrap();
        // scikit-learn's theta: [ln s2, ln l (isotropic), ln noise].
        let ours = [g.gradient[0], g.gradient[1] + g.gradient[2], g.gradient[3]];
        for (k, (a, b)) in ours.iter().zip(floats(&c["lml_gradient"])).enumerate() {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                "{:?} d lml / d theta_{k}: {a} vs {b}",
                params.kernel
            );
        }
    }
}

#[test]
fn optimiser_reaches_scikit_learns_optimum() {
    for (obs, _, params, c) in cases() {
        let options = FitOptions {
            kernel: params.kernel,
            isotropic: true,
            initial: Some(params),
            // scikit-learn's bounds in the reference script.
            bounds: Some(Bounds {
                signal_variance: (1e-5, 1e5),
                length_scale: (1e-5, 1e5),
                noise_variance: (1e-10, 1e5),
            }),
            restarts: 0,
            max_iters: 200,
        };
        let fit = fit_hyperparameters(&obs, &options).unwrap();
        let want = c["optimised_lml"].as_f64().unwrap();
        assert!(
            fit.log_marginal_likelihood >= want - 1e-6 * want.abs(),
            "{:?}: reached {} but scikit-learn {want}",
            params.kernel,
            fit.log_marginal_likelihood
        );
        // The reported optimum is the likelihood of the reported parameters.
        let again = ExactGp::fit(&obs, &fit.params).unwrap();
        assert!(rel(again.log_marginal_likelihood(), fit.log_marginal_likelihood) < 1e-9);
    }
}
