//! Exact GP regression: Cholesky of the full covariance, the log marginal likelihood and its
//! analytic gradient in log-hyperparameter space.

use faer::linalg::solvers::{DenseSolveCore, Llt, Solve};
use faer::{Col, Mat, MatMut, MatRef, Par, Side};
use rayon::prelude::*;

use crate::error::{GpError, Result};
use crate::kernel::{GpParams, Observations};
use crate::posterior::Posterior;

/// Largest jitter tried, relative to the mean diagonal, before giving up.
const MAX_RELATIVE_JITTER: f64 = 1e-4;

/// Jitter always present when the noise variance is 0 (scikit-learn's default `alpha`).
const ZERO_NOISE_JITTER: f64 = 1e-10;

/// Most observations solved exactly: the covariance alone is 8 n^2 bytes (3.2 GB here).
pub const MAX_EXACT: usize = 20_000;

/// A GP conditioned exactly on all observations (O(n^3) fit, O(n^2) memory).
#[derive(Debug, Clone)]
pub struct ExactGp {
    params: GpParams,
    points: Vec<[f64; 2]>,
    mean: f64,
    l: Mat<f64>,
    alpha: Vec<f64>,
    jitter: f64,
    lml: f64,
}

/// The log marginal likelihood and its gradient with respect to
/// `[ln signal_variance, ln length_scale_x, ln length_scale_y, ln noise_variance]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmlGradient {
    /// The log marginal likelihood `ln p(y | X, theta)`.
    pub lml: f64,
    /// Its derivatives, in the order of the log parameters above.
    pub gradient: [f64; 4],
    /// Jitter added to the diagonal to make the matrix positive definite (0 when none).
    pub jitter: f64,
}

impl ExactGp {
    /// Conditions the prior on the observations, with the observations' mean as constant mean.
    pub fn fit(observations: &Observations, params: &GpParams) -> Result<Self> {
        params.validate()?;
        let points = observations.points().to_vec();
        let mean = observations.mean();
        let (llt, jitter) = factor(&points, params)?;
        let y = centred(observations, mean);
        let alpha = llt.solve(&y);
        let lml = log_likelihood(&y, &alpha, llt.L());
        Ok(Self {
            params: *params,
            mean,
            l: llt.L().to_owned(),
            alpha: alpha.iter().copied().collect(),
            points,
            jitter,
            lml,
        })
    }

    /// `ln p(y | X, theta)`, as scikit-learn's `log_marginal_likelihood_value_`.
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.lml
    }

    /// Jitter that had to be added to the diagonal (0 when the matrix was positive definite).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// Number of observations the GP is conditioned on.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false for a fitted GP, which needs at least two observations.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

impl Posterior for ExactGp {
    fn params(&self) -> &GpParams {
        &self.params
    }

    fn basis(&self) -> &[[f64; 2]] {
        &self.points
    }

    fn prior_mean(&self) -> f64 {
        self.mean
    }

    fn mean_weights(&self) -> &[f64] {
        &self.alpha
    }

    /// `var = s2 - |L^-1 k|^2`, one triangular solve per block.
    fn block_variance(&self, block: &mut [f64], columns: usize, out: &mut [f64]) {
        let n = self.points.len();
        let mat = MatMut::from_column_major_slice_mut(block, n, columns);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.l.as_ref(),
            mat,
            Par::rayon(0),
        );
        for (o, col) in out.iter_mut().zip(block.chunks(n)) {
            let explained: f64 = col.iter().map(|v| v * v).sum();
            *o = (self.params.signal_variance - explained).max(0.0);
        }
    }
}

/// The log marginal likelihood and its analytic gradient,
/// `d lml / d theta_j = 0.5 tr((alpha alpha^T - K^-1) dK/d theta_j)`.
pub fn lml_gradient(observations: &Observations, params: &GpParams) -> Result<LmlGradient> {
    params.validate()?;
    let points = observations.points();
    let n = points.len();
    let (llt, jitter) = factor(points, params)?;
    let y = centred(observations, observations.mean());
    let alpha_col = llt.solve(&y);
    let lml = log_likelihood(&y, &alpha_col, llt.L());
    let alpha: Vec<f64> = alpha_col.iter().copied().collect();
    let kinv = llt.inverse();
    let p = *params;
    let [lx, ly] = p.length_scale;
    // Each column's terms in parallel, summed in column order: a parallel reduce would add
    // them in an order that changes with the threads' timing, and the fit with it.
    let columns: Vec<[f64; 4]> = (0..n)
        .into_par_iter()
        .map(|j| {
            let col = kinv.col_as_slice(j);
            let (aj, pj) = (alpha[j], points[j]);
            // Diagonal: dK/d ln s2 = s2, dK/d ln noise = noise, no length-scale term.
            let wjj = aj * aj - col[j];
            let mut acc = [wjj * p.signal_variance, 0.0, 0.0, wjj * p.noise_variance];
            for i in (j + 1)..n {
                let w = 2.0 * (alpha[i] * aj - col[i]);
                let dx = (points[i][0] - pj[0]) / lx;
                let dy = (points[i][1] - pj[1]) / ly;
                let d2 = dx * dx + dy * dy;
                let s = w * p.signal_variance;
                acc[0] += s * p.kernel.correlation(d2);
                let f = s * p.kernel.scale_derivative_factor(d2);
                acc[1] += f * dx * dx;
                acc[2] += f * dy * dy;
            }
            acc
        })
        .collect();
    let g = columns.iter().fold([0.0; 4], |a, b| {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]
    });
    Ok(LmlGradient {
        lml,
        gradient: g.map(|v| 0.5 * v),
        jitter,
    })
}

/// Cholesky of `K + (noise + jitter) I`, retrying with growing jitter when it fails. A zero
/// noise variance always gets a jitter of 1e-10 of the diagonal, so exact duplicates stay
/// solvable.
pub(crate) fn factor(points: &[[f64; 2]], params: &GpParams) -> Result<(Llt<f64>, f64)> {
    let n = points.len();
    if n > MAX_EXACT {
        return Err(GpError::TooLarge {
            what: "an exact GP",
            size: n,
            limit: MAX_EXACT,
            hint: "use the sparse GP (Method::Sparse or Method::Auto)",
        });
    }
    let mut k = covariance_lower(points, params);
    let diag = params.signal_variance + params.noise_variance;
    let mut jitter = 0.0;
    if params.noise_variance == 0.0 {
        jitter = ZERO_NOISE_JITTER * diag;
        for i in 0..n {
            k[i * n + i] += jitter;
        }
    }
    loop {
        let view = MatRef::from_column_major_slice(&k, n, n);
        if let Ok(llt) = Llt::new(view, Side::Lower) {
            return Ok((llt, jitter));
        }
        let next = if jitter == 0.0 {
            1e-10 * diag
        } else {
            jitter * 10.0
        };
        if next > MAX_RELATIVE_JITTER * diag {
            return Err(GpError::NotPositiveDefinite { n, jitter });
        }
        for i in 0..n {
            k[i * n + i] += next - jitter;
        }
        jitter = next;
    }
}

/// Lower triangle (column-major) of `K + noise I`; the upper triangle is left at 0.
fn covariance_lower(points: &[[f64; 2]], params: &GpParams) -> Vec<f64> {
    let n = points.len();
    let mut k = vec![0.0; n * n];
    k.par_chunks_mut(n).enumerate().for_each(|(j, col)| {
        col[j] = params.signal_variance + params.noise_variance;
        for i in (j + 1)..n {
            col[i] = params.covariance(points[i], points[j]);
        }
    });
    k
}

fn centred(observations: &Observations, mean: f64) -> Col<f64> {
    let v = observations.values();
    Col::from_fn(v.len(), |i| v[i] - mean)
}

fn log_likelihood(y: &Col<f64>, alpha: &Col<f64>, l: MatRef<'_, f64>) -> f64 {
    let n = y.nrows();
    let fit: f64 = y.iter().zip(alpha.iter()).map(|(a, b)| a * b).sum();
    let log_det: f64 = (0..n).map(|i| l[(i, i)].ln()).sum();
    -0.5 * fit - log_det - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
}
