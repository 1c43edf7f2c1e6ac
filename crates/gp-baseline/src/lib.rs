//! Gaussian-process reconstruction of an energy map from sparse measurements alone: the
//! reference's baseline, and the method of choice where a site has no usable imagery.
//!
//! - [`ExactGp`]: Cholesky-based regression with a constant mean (the measurements' mean), a
//!   squared-exponential or Matern 5/2 kernel and white noise; the log marginal likelihood and
//!   its gradient agree with scikit-learn's `GaussianProcessRegressor`.
//! - [`fit_hyperparameters`]: L-BFGS on the log marginal likelihood, in log space, within bounds.
//! - [`SparseGp`]: inducing-point approximations (VFE, FITC) for 10^4 to 10^6 measurements.
//! - [`reconstruct`]: measurements in, map out, choosing exact or sparse by size.
//! - [`compare_sampling`]: the reference's comparison, 1 % uniform samples against transects.

mod bench_case;
mod compare;
mod cross;
mod error;
mod exact;
mod fit;
mod kernel;
mod posterior;
mod reconstruct;
mod sparse;

pub use bench_case::{bench_case, bench_truth};
pub use compare::{
    CompareOptions, Sampling, SamplingCase, SamplingComparison, SamplingResult, compare_sampling,
};
pub use error::{GpError, Result};
pub use exact::{ExactGp, LmlGradient, MAX_EXACT, lml_gradient};
pub use fit::{Bounds, FitOptions, FitReport, fit_hyperparameters};
pub use kernel::{GpParams, GridSpec, Kernel, Observations};
pub use posterior::{MapPrediction, Posterior, Prediction};
pub use reconstruct::{Hyperparameters, Method, ReconstructOptions, Reconstruction, reconstruct};
pub use sparse::{Approximation, Inducing, MAX_INDUCING, SparseError, SparseGp, sparse_error};
