//! Measurements in, energy map out: fits hyperparameters (or takes them), picks the exact GP or
//! a sparse one by the number of measurements, and predicts every pixel.

use energymap_data::Measurements;
use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::exact::ExactGp;
use crate::fit::{FitOptions, FitReport, fit_hyperparameters};
use crate::kernel::{GpParams, GridSpec, Observations};
use crate::posterior::{MapPrediction, Posterior};
use crate::sparse::{Approximation, Inducing, SparseGp};

/// Fitted or given hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hyperparameters {
    /// Used as given, with no fitting.
    Fixed(GpParams),
    /// Fitted by maximum likelihood with these options, on at most
    /// [`ReconstructOptions::fit_subsample`] measurements drawn at random.
    Fit(FitOptions),
}

/// Exact or sparse regression.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Exact up to [`ReconstructOptions::exact_limit`] measurements, else VFE on k-means
    /// inducing points.
    Auto,
    /// The exact GP on every measurement; more than [`MAX_EXACT`](crate::MAX_EXACT) is an error.
    Exact,
    /// An inducing-point approximation, whatever the number of measurements.
    Sparse {
        /// Where the inducing points go.
        inducing: Inducing,
        /// Which low-rank approximation of the prior (VFE or FITC).
        approximation: Approximation,
    },
}

/// How [`reconstruct`] makes a map. The default fits an isotropic squared-exponential kernel
/// on at most 1,500 measurements and solves exactly up to 3,000.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReconstructOptions {
    /// Given, or fitted on the measurements.
    pub hyperparameters: Hyperparameters,
    /// Exact, sparse, or chosen by the number of measurements.
    pub method: Method,
    /// Most measurements `Method::Auto` solves exactly (3,000: about a second per Cholesky).
    pub exact_limit: usize,
    /// Hyperparameters are fitted on at most this many measurements, drawn at random.
    pub fit_subsample: usize,
    /// Inducing points `Method::Auto` uses past the exact limit.
    pub auto_inducing: usize,
    /// Also predict the variance (O(m^2) or O(n^2) per pixel; off for big maps).
    pub variance: bool,
    /// Seeds the fit subsample and the k-means inducing points of `Method::Auto`.
    pub seed: u64,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        Self {
            hyperparameters: Hyperparameters::Fit(FitOptions::default()),
            method: Method::Auto,
            exact_limit: 3000,
            fit_subsample: 1500,
            auto_inducing: 1024,
            variance: false,
            seed: 0,
        }
    }
}

/// The regression a reconstruction used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MethodUsed {
    /// The exact GP.
    Exact,
    /// Sparse, variational free energy (Titsias 2009).
    Vfe,
    /// Sparse, fully independent training conditional (Snelson and Ghahramani 2006).
    Fitc,
}

impl MethodUsed {
    /// The lower-case name, `exact`, `vfe` or `fitc`, as serde writes it too.
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Vfe => "vfe",
            Self::Fitc => "fitc",
        }
    }
}

/// A reconstructed map and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconstruction {
    /// Mean, and variance when [`ReconstructOptions::variance`] is set, at every pixel.
    pub map: MapPrediction,
    /// The hyperparameters the map was predicted with, fitted or given.
    pub params: GpParams,
    /// `None` with fixed hyperparameters.
    pub fit: Option<FitReport>,
    /// Which regression ran.
    pub method: MethodUsed,
    /// Inducing points (0 for the exact GP).
    pub inducing: usize,
    /// Measurements the GP was conditioned on (one per measured pixel).
    pub measurements: usize,
    /// Jitter added to the diagonal (0 when the matrix was positive definite).
    pub jitter: f64,
}

/// Reconstructs a `width x height` map (the measurements' image size) at `gsd_m` m/px.
///
/// ```
/// use energymap_data::{Measurement, Measurements};
/// use energymap_gp_baseline::{ReconstructOptions, reconstruct};
/// // Two transects across a 40 x 40 px image: dirt (120 J/m) on the left, grass (180 J/m) on
/// // the right.
/// let points = (0..40)
///     .flat_map(|i| [(i, 10), (20, i)])
///     .map(|(x, y)| Measurement { x, y, e: if x < 20 { 120.0 } else { 180.0 }, length_px: 1.0 })
///     .collect();
/// let m = Measurements::new(40, 40, points).unwrap();
/// let r = reconstruct(&m, 0.1, &ReconstructOptions::default()).unwrap();
/// let (left, right) = (*r.map.mean.get(5, 11), *r.map.mean.get(35, 11));
/// assert!(left < right, "{left} {right}");
/// assert_eq!(r.method.name(), "exact");
/// ```
pub fn reconstruct(
    measurements: &Measurements,
    gsd_m: f64,
    options: &ReconstructOptions,
) -> Result<Reconstruction> {
    if options.fit_subsample < 2 || options.auto_inducing == 0 {
        return Err(GpError::InvalidParameter(format!(
            "fit_subsample must be at least 2 and auto_inducing at least 1, got {} and {}",
            options.fit_subsample, options.auto_inducing
        )));
    }
    let grid = GridSpec::new(measurements.width(), measurements.height(), gsd_m)?;
    let observations = Observations::from_measurements(measurements, gsd_m)?;
    let n = observations.len();
    let (params, fit) = match &options.hyperparameters {
        Hyperparameters::Fixed(p) => (*p, None),
        Hyperparameters::Fit(fit_options) => {
            let report = if n > options.fit_subsample {
                let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
                let picked = index::sample(&mut rng, n, options.fit_subsample).into_vec();
                fit_hyperparameters(&observations.subset(&picked)?, fit_options)?
            } else {
                fit_hyperparameters(&observations, fit_options)?
            };
            (report.params, Some(report))
        }
    };
    let sparse = match &options.method {
        Method::Exact => None,
        Method::Auto if n <= options.exact_limit => None,
        Method::Auto => Some((
            Inducing::KMeans {
                count: options.auto_inducing,
                iterations: 10,
                seed: options.seed,
            },
            Approximation::Vfe,
        )),
        Method::Sparse {
            inducing,
            approximation,
        } => Some((inducing.clone(), *approximation)),
    };
    Ok(match sparse {
        None => {
            let gp = ExactGp::fit(&observations, &params)?;
            Reconstruction {
                map: gp.predict_grid(grid, options.variance),
                params,
                fit,
                method: MethodUsed::Exact,
                inducing: 0,
                measurements: n,
                jitter: gp.jitter(),
            }
        }
        Some((inducing, approximation)) => {
            let gp = SparseGp::fit(&observations, &params, &inducing, approximation)?;
            Reconstruction {
                map: gp.predict_grid(grid, options.variance),
                params,
                fit,
                method: match approximation {
                    Approximation::Vfe => MethodUsed::Vfe,
                    Approximation::Fitc => MethodUsed::Fitc,
                },
                inducing: gp.inducing_points().len(),
                measurements: n,
                jitter: gp.jitter(),
            }
        }
    })
}
