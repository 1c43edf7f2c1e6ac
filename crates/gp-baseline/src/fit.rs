//! Hyperparameters by maximising the log marginal likelihood: L-BFGS (argmin) over log
//! parameters squashed into their bounds by a logistic map, so the search is unconstrained
//! while every iterate stays inside the box.

use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::exact::lml_gradient;
use crate::kernel::{GpParams, Kernel, Observations};

/// Bounds of the search (natural units, not logs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// (low, high) of the signal variance (J^2/m^2).
    pub signal_variance: (f64, f64),
    /// (low, high) of each length scale (m); both axes share them.
    pub length_scale: (f64, f64),
    /// (low, high) of the noise variance (J^2/m^2); the low end must be positive.
    pub noise_variance: (f64, f64),
}

impl Bounds {
    /// Wide bounds scaled to the data: signal variance within 1e-3 to 1e2 of the values'
    /// variance, length scales from 1/1000 to 10 of the extent, noise from 1e-8 to 1 of the
    /// variance.
    pub fn for_data(observations: &Observations) -> Self {
        let var = observations.variance().max(1e-6);
        let extent = observations.extent().max(1e-6);
        Self {
            signal_variance: (1e-3 * var, 1e2 * var),
            length_scale: (1e-3 * extent, 10.0 * extent),
            noise_variance: (1e-8 * var, var),
        }
    }
}

/// How to fit hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Kernel family to fit; it replaces the kernel of `initial`.
    pub kernel: Kernel,
    /// One length scale for both axes.
    pub isotropic: bool,
    /// First starting point; `None` starts from the data's variance, a tenth of its extent and
    /// a noise of 1 % of the variance. Its kernel is replaced by `kernel`, an anisotropic start
    /// takes its x length scale when `isotropic`, and a start outside the bounds is moved just
    /// inside them.
    pub initial: Option<GpParams>,
    /// `None`: [`Bounds::for_data`].
    pub bounds: Option<Bounds>,
    /// Further starts at 1/4, 4, 1/16 and 16 times the first length scale (at most 4); the best
    /// likelihood wins.
    pub restarts: usize,
    /// Most L-BFGS iterations per start.
    pub max_iters: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            kernel: Kernel::SquaredExponential,
            isotropic: true,
            initial: None,
            bounds: None,
            restarts: 1,
            max_iters: 100,
        }
    }
}

/// The fitted hyperparameters and how the search went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The hyperparameters with the highest likelihood over all starts.
    pub params: GpParams,
    /// Their log marginal likelihood on the observations fitted.
    pub log_marginal_likelihood: f64,
    /// L-BFGS iterations over the starts that finished (a start whose likelihood could not be
    /// evaluated is dropped whole).
    pub iterations: u64,
    /// Likelihood evaluations (each one Cholesky) over all starts.
    pub evaluations: usize,
    /// Starts tried: `restarts + 1`, at most 5.
    pub starts: usize,
}

/// Maximises the log marginal likelihood from one or more starts.
pub fn fit_hyperparameters(observations: &Observations, options: &FitOptions) -> Result<FitReport> {
    let bounds = options
        .bounds
        .unwrap_or_else(|| Bounds::for_data(observations));
    check_bounds(&bounds)?;
    let var = observations.variance().max(1e-6);
    let extent = observations.extent().max(1e-6);
    let first = options.initial.unwrap_or(GpParams::isotropic(
        options.kernel,
        var,
        extent / 10.0,
        0.01 * var,
    ));
    first.validate()?;
    // Further starts move the length scale, the parameter with the most local optima.
    let factors = [1.0, 0.25, 4.0, 0.0625, 16.0];
    let mut best: Option<(GpParams, f64)> = None;
    let (mut iterations, mut evaluations, mut last_error) = (0, 0, None);
    let starts = (options.restarts + 1).min(factors.len());
    for &f in &factors[..starts] {
        let mut start = first;
        start.kernel = options.kernel;
        start.length_scale = first.length_scale.map(|l| l * f);
        let problem = Problem::new(observations, options, bounds);
        let u0 = problem.free_at(&start);
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7)
            .with_tolerance_grad(1e-6)
            .and_then(|s| s.with_tolerance_cost(1e-10))
            .map_err(|e| GpError::Optimisation(e.to_string()))?;
        let run = Executor::new(&problem, solver)
            .configure(|state| state.param(u0).max_iters(options.max_iters))
            .run();
        evaluations += problem.evaluations();
        match run {
            Ok(result) => {
                let state = result.state();
                iterations += state.get_iter();
                if let Some(u) = state.get_best_param() {
                    let params = problem.params_at(u);
                    let lml = -state.get_best_cost();
                    if lml.is_finite() && best.is_none_or(|(_, b)| lml > b) {
                        best = Some((params, lml));
                    }
                }
            }
            Err(e) => last_error = Some(e.to_string()),
        }
    }
    let (params, log_marginal_likelihood) = best.ok_or_else(|| {
        GpError::Optimisation(last_error.unwrap_or_else(|| "no start converged".into()))
    })?;
    Ok(FitReport {
        params,
        log_marginal_likelihood,
        iterations,
        evaluations,
        starts,
    })
}

fn check_bounds(b: &Bounds) -> Result<()> {
    for (name, (lo, hi)) in [
        ("signal variance", b.signal_variance),
        ("length scale", b.length_scale),
        ("noise variance", b.noise_variance),
    ] {
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(GpError::InvalidParameter(format!(
                "bounds of the {name} must satisfy 0 < low < high, got ({lo}, {hi})"
            )));
        }
    }
    Ok(())
}

/// Free variables, negative log likelihood and its gradient at the last point asked for.
type Evaluation = (Vec<f64>, f64, Vec<f64>);

/// The negative log likelihood over free variables `u`, `ln theta = lo + (hi - lo) sigmoid(u)`.
struct Problem<'a> {
    observations: &'a Observations,
    kernel: Kernel,
    isotropic: bool,
    /// Log bounds per free variable.
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// argmin asks for cost and gradient separately at the same point; one Cholesky serves both.
    cache: Mutex<Option<Evaluation>>,
    evaluations: Mutex<usize>,
}

impl<'a> Problem<'a> {
    fn new(observations: &'a Observations, options: &FitOptions, b: Bounds) -> Self {
        let ln = |(lo, hi): (f64, f64)| (lo.ln(), hi.ln());
        let mut ranges = vec![ln(b.signal_variance), ln(b.length_scale)];
        if !options.isotropic {
            ranges.push(ln(b.length_scale));
        }
        ranges.push(ln(b.noise_variance));
        Self {
            observations,
            kernel: options.kernel,
            isotropic: options.isotropic,
            lo: ranges.iter().map(|r| r.0).collect(),
            hi: ranges.iter().map(|r| r.1).collect(),
            cache: Mutex::new(None),
            evaluations: Mutex::new(0),
        }
    }

    fn evaluations(&self) -> usize {
        *self.evaluations.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Log parameters in the order of the free variables.
    fn log_params(&self, p: &GpParams) -> Vec<f64> {
        let mut v = vec![p.signal_variance.ln(), p.length_scale[0].ln()];
        if !self.isotropic {
            v.push(p.length_scale[1].ln());
        }
        v.push(p.noise_variance.max(1e-300).ln());
        v
    }

    fn free_at(&self, p: &GpParams) -> Vec<f64> {
        self.log_params(p)
            .iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(&t, (&lo, &hi))| {
                let s = ((t - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
                (s / (1.0 - s)).ln()
            })
            .collect()
    }

    fn params_at(&self, u: &[f64]) -> GpParams {
        let t: Vec<f64> = u
            .iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(&u, (&lo, &hi))| (lo + (hi - lo) * sigmoid(u)).exp())
            .collect();
        let (lx, ly, noise) = if self.isotropic {
            (t[1], t[1], t[2])
        } else {
            (t[1], t[2], t[3])
        };
        GpParams {
            kernel: self.kernel,
            signal_variance: t[0],
            length_scale: [lx, ly],
            noise_variance: noise,
        }
    }

    fn evaluate(&self, u: &[f64]) -> std::result::Result<(f64, Vec<f64>), argmin::core::Error> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((cu, c, g)) = cache.as_ref()
            && cu.as_slice() == u
        {
            return Ok((*c, g.clone()));
        }
        let params = self.params_at(u);
        let r = lml_gradient(self.observations, &params)?;
        *self.evaluations.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        let g = r.gradient;
        let d_log: Vec<f64> = if self.isotropic {
            vec![g[0], g[1] + g[2], g[3]]
        } else {
            g.to_vec()
        };
        // Chain rule through the logistic map; minimise the negative likelihood.
        let grad: Vec<f64> = d_log
            .iter()
            .zip(u)
            .zip(self.lo.iter().zip(&self.hi))
            .map(|((&d, &u), (&lo, &hi))| {
                let s = sigmoid(u);
                -d * (hi - lo) * s * (1.0 - s)
            })
            .collect();
        *cache = Some((u.to_vec(), -r.lml, grad.clone()));
        Ok((-r.lml, grad))
    }
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl CostFunction for &Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        Ok(self.evaluate(u)?.0)
    }
}

impl Gradient for &Problem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, u: &Vec<f64>) -> std::result::Result<Vec<f64>, argmin::core::Error> {
        Ok(self.evaluate(u)?.1)
    }
}
