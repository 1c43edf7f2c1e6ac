//! Inducing-point approximations for 10^4 to 10^6 measurements: the posterior is written over
//! `m` inducing points, so fitting costs O(n m^2) time and O(m^2) memory (the n observations
//! stream through in blocks) and a prediction costs O(m) for the mean, O(m^2) for the variance.
//!
//! With `A = Lm^-1 K_mn` (`Lm` the Cholesky factor of `K_mm`) and a diagonal noise `Lambda`,
//! `B = I + A Lambda^-1 A^T`; VFE (Titsias 2009) takes `Lambda = noise I`, FITC (Snelson and
//! Ghahramani 2006) adds the diagonal the low-rank prior misses, `k_ii - |A_i|^2`.
//!
//! Hyperparameters are not fitted on the sparse objective: they come from an exact GP on a
//! subsample (see `reconstruct`), so the VFE predictive equations here are those of the
//! projected process (DTC), which VFE shares; its trace term only matters for fitting.

use faer::linalg::solvers::Llt;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rand::seq::index;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cross;
use crate::error::{GpError, Result};
use crate::exact;
use crate::kernel::{GpParams, Observations};
use crate::posterior::Posterior;

/// Most inducing points: the m x m matrices are 8 m^2 bytes each.
pub const MAX_INDUCING: usize = 10_000;

/// Which low-rank approximation of the prior.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Approximation {
    /// Variational free energy / projected process: homoscedastic noise.
    #[default]
    Vfe,
    /// Fully independent training conditional: heteroscedastic correction on the diagonal.
    Fitc,
}

/// Where the inducing points go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Inducing {
    /// A regular `nx x ny` lattice over the observations' bounding box: right for uniform samples.
    Grid {
        /// Lattice columns, along x (one where the data do not span x).
        nx: usize,
        /// Lattice rows, along y (one where the data do not span y).
        ny: usize,
    },
    /// k-means centres of the observation positions (k-means++ start, Lloyd iterations, seeded):
    /// right for transects, where the data lie on a few lines.
    KMeans {
        /// Number of centres (fewer where there are fewer distinct positions).
        count: usize,
        /// Lloyd iterations after the k-means++ start.
        iterations: usize,
        /// Seeds the k-means++ start, and the 20,000 positions it runs on when there are more.
        seed: u64,
    },
    /// Given positions (m).
    Points(Vec<[f64; 2]>),
}

/// A sparse GP conditioned on observations through inducing points.
#[derive(Debug, Clone)]
pub struct SparseGp {
    params: GpParams,
    approximation: Approximation,
    inducing: Vec<[f64; 2]>,
    mean: f64,
    lm: Mat<f64>,
    lb: Mat<f64>,
    weights: Vec<f64>,
    jitter: f64,
}

impl SparseGp {
    /// Conditions the prior on the observations through the inducing points, with the
    /// observations' mean as constant mean: O(n m^2) time and O(m^2) memory. More than
    /// [`MAX_INDUCING`] inducing points is [`GpError::TooLarge`].
    pub fn fit(
        observations: &Observations,
        params: &GpParams,
        inducing: &Inducing,
        approximation: Approximation,
    ) -> Result<Self> {
        params.validate()?;
        let z = inducing_points(observations.points(), inducing)?;
        let m = z.len();
        if m > MAX_INDUCING {
            return Err(GpError::TooLarge {
                what: "a set of inducing points",
                size: m,
                limit: MAX_INDUCING,
                hint: "a few thousand inducing points suffice for a map",
            });
        }
        // K_mm is noise-free; a relative jitter of 1e-8 keeps its Cholesky stable, as in GPflow.
        let km_params = GpParams {
            noise_variance: 1e-8 * params.signal_variance,
            ..*params
        };
        let (lm, jitter) = exact::factor(&z, &km_params)?;
        let lm = lm.L().to_owned();
        let noise = params.noise_variance.max(1e-10 * params.signal_variance);
        let mean = observations.mean();

        let mut s = Mat::<f64>::zeros(m, m);
        // Accumulates A Lambda^-1 (y - mean), then becomes the mean weights in place.
        let mut w = Mat::<f64>::zeros(m, 1);
        let chunk = (cross::BLOCK_BYTES / (8 * m)).max(1);
        for (pts, vals) in observations
            .points()
            .chunks(chunk)
            .zip(observations.values().chunks(chunk))
        {
            let c = pts.len();
            let mut a = cross::points_block(params, &z, pts);
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                lm.as_ref(),
                MatMut::from_column_major_slice_mut(&mut a, m, c),
                Par::rayon(0),
            );
            let yr: Vec<f64> = a
                .par_chunks_mut(m)
                .zip(vals.par_iter())
                .map(|(col, &v)| {
                    let lambda = match approximation {
                        Approximation::Vfe => noise,
                        Approximation::Fitc => {
                            let q: f64 = col.iter().map(|x| x * x).sum();
                            (params.signal_variance - q).max(0.0) + noise
                        }
                    };
                    let r = 1.0 / lambda.sqrt();
                    col.iter_mut().for_each(|x| *x *= r);
                    (v - mean) * r
                })
                .collect();
            let a_ref = MatRef::from_column_major_slice(&a, m, c);
            faer::linalg::matmul::matmul(
                s.as_mut(),
                Accum::Add,
                a_ref,
                a_ref.transpose(),
                1.0,
                Par::rayon(0),
            );
            faer::linalg::matmul::matmul(
                w.as_mut(),
                Accum::Add,
                a_ref,
                MatRef::from_column_major_slice(&yr, c, 1),
                1.0,
                Par::Seq,
            );
        }
        for i in 0..m {
            s[(i, i)] += 1.0;
        }
        let lb = Llt::new(s.as_ref(), Side::Lower)
            .map_err(|_| GpError::NotPositiveDefinite { n: m, jitter: 0.0 })?
            .L()
            .to_owned();
        // w = Lm^-T LB^-T LB^-1 b.
        let solve_lower = |l: &Mat<f64>, w: &mut Mat<f64>| {
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                l.as_ref(),
                w.as_mut(),
                Par::Seq,
            )
        };
        let solve_upper = |l: &Mat<f64>, w: &mut Mat<f64>| {
            faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                l.as_ref().transpose(),
                w.as_mut(),
                Par::Seq,
            )
        };
        solve_lower(&lb, &mut w);
        solve_upper(&lb, &mut w);
        solve_upper(&lm, &mut w);
        Ok(Self {
            params: *params,
            approximation,
            weights: (0..m).map(|i| w[(i, 0)]).collect(),
            inducing: z,
            mean,
            lm,
            lb,
            jitter,
        })
    }

    /// The inducing positions (m) in use.
    pub fn inducing_points(&self) -> &[[f64; 2]] {
        &self.inducing
    }

    /// The approximation it was fitted with.
    pub fn approximation(&self) -> Approximation {
        self.approximation
    }

    /// Jitter added to `K_mm` beyond its fixed relative 1e-8.
    pub fn jitter(&self) -> f64 {
        self.jitter
    }
}

impl Posterior for SparseGp {
    fn params(&self) -> &GpParams {
        &self.params
    }

    fn basis(&self) -> &[[f64; 2]] {
        &self.inducing
    }

    fn prior_mean(&self) -> f64 {
        self.mean
    }

    fn mean_weights(&self) -> &[f64] {
        &self.weights
    }

    /// `var = s2 - |q|^2 + |LB^-1 q|^2` with `q = Lm^-1 k_m*`.
    fn block_variance(&self, block: &mut [f64], columns: usize, out: &mut [f64]) {
        let m = self.inducing.len();
        let solve = |l: &Mat<f64>, block: &mut [f64]| {
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                l.as_ref(),
                MatMut::from_column_major_slice_mut(block, m, columns),
                Par::rayon(0),
            )
        };
        let sq = |col: &[f64]| col.iter().map(|v| v * v).sum::<f64>();
        solve(&self.lm, block);
        for (o, col) in out.iter_mut().zip(block.chunks(m)) {
            *o = self.params.signal_variance - sq(col);
        }
        solve(&self.lb, block);
        for (o, col) in out.iter_mut().zip(block.chunks(m)) {
            *o = (*o + sq(col)).max(0.0);
        }
    }
}

/// How far a sparse GP's mean map is from the exact GP's, on a grid where both run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SparseError {
    /// RMSE between the two mean maps (J/m).
    pub rmse_j_per_m: f64,
    /// Largest absolute difference (J/m).
    pub max_abs_j_per_m: f64,
    /// RMSE over the standard deviation of the exact map: the share of the map's contrast lost.
    pub relative_to_spread: f64,
    /// Inducing points the sparse GP used (k-means may place fewer than asked for).
    pub inducing: usize,
}

/// Fits both GPs with the same hyperparameters and compares their mean maps.
pub fn sparse_error(
    observations: &Observations,
    params: &GpParams,
    inducing: &Inducing,
    approximation: Approximation,
    grid: crate::kernel::GridSpec,
) -> Result<SparseError> {
    let exact = exact::ExactGp::fit(observations, params)?
        .predict_grid(grid, false)
        .mean;
    let sparse = SparseGp::fit(observations, params, inducing, approximation)?;
    let approx = sparse.predict_grid(grid, false).mean;
    let (e, a) = (exact.as_slice(), approx.as_slice());
    let n = e.len() as f64;
    let mean = e.iter().map(|&v| v as f64).sum::<f64>() / n;
    let spread = (e.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
    let (mut sq, mut max) = (0.0f64, 0.0f64);
    for (x, y) in e.iter().zip(a) {
        let d = (*x as f64 - *y as f64).abs();
        sq += d * d;
        max = max.max(d);
    }
    let rmse = (sq / n).sqrt();
    Ok(SparseError {
        rmse_j_per_m: rmse,
        max_abs_j_per_m: max,
        relative_to_spread: if spread > 0.0 { rmse / spread } else { 0.0 },
        inducing: sparse.inducing_points().len(),
    })
}

/// Inducing positions for `points`.
pub(crate) fn inducing_points(points: &[[f64; 2]], inducing: &Inducing) -> Result<Vec<[f64; 2]>> {
    let z = match inducing {
        Inducing::Points(z) => z.clone(),
        Inducing::Grid { nx, ny } => {
            if *nx == 0 || *ny == 0 || nx.saturating_mul(*ny) > MAX_INDUCING {
                return Err(GpError::InvalidParameter(format!(
                    "an inducing grid needs 1 to {MAX_INDUCING} points, got {nx}x{ny}"
                )));
            }
            let (lo, hi) = bounding_box(points);
            // Along an axis the data do not span (one straight transect), one row suffices.
            let nx = if hi[0] > lo[0] { nx } else { &1 };
            let ny = if hi[1] > lo[1] { ny } else { &1 };
            let at = |k: usize, n: usize, axis: usize| {
                lo[axis] + (hi[axis] - lo[axis]) * (k as f64 + 0.5) / n as f64
            };
            (0..*ny)
                .flat_map(|j| (0..*nx).map(move |i| [at(i, *nx, 0), at(j, *ny, 1)]))
                .collect()
        }
        Inducing::KMeans {
            count,
            iterations,
            seed,
        } => kmeans(points, *count, *iterations, *seed)?,
    };
    if z.is_empty() || z.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(GpError::InvalidParameter(
            "inducing points must be finite and at least one".into(),
        ));
    }
    Ok(z)
}

fn bounding_box(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

/// Lloyd's k-means with a k-means++ start, on at most 20,000 of the points (plenty to place a
/// few thousand centres).
fn kmeans(
    points: &[[f64; 2]],
    count: usize,
    iterations: usize,
    seed: u64,
) -> Result<Vec<[f64; 2]>> {
    if count == 0 {
        return Err(GpError::InvalidParameter(
            "k-means needs at least one inducing point".into(),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sample: Vec<[f64; 2]> = if points.len() > 20_000 {
        index::sample(&mut rng, points.len(), 20_000)
            .into_iter()
            .map(|i| points[i])
            .collect()
    } else {
        points.to_vec()
    };
    let k = count.min(sample.len());
    let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let mut centres = vec![sample[rng.random_range(0..sample.len())]];
    let mut nearest: Vec<f64> = sample.iter().map(|&p| d2(p, centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        let next = if total > 0.0 {
            let mut t = rng.random::<f64>() * total;
            nearest
                .iter()
                .position(|&d| {
                    t -= d;
                    t <= 0.0
                })
                .unwrap_or(sample.len() - 1)
        } else {
            break; // Every point coincides with a centre already.
        };
        let c = sample[next];
        centres.push(c);
        nearest
            .iter_mut()
            .zip(&sample)
            .for_each(|(d, &p)| *d = d.min(d2(p, c)));
    }
    for _ in 0..iterations {
        let assign: Vec<usize> = sample
            .par_iter()
            .map(|&p| {
                (0..centres.len())
                    .min_by(|&a, &b| d2(p, centres[a]).total_cmp(&d2(p, centres[b])))
                    .unwrap_or(0)
            })
            .collect();
        let mut sums = vec![[0.0f64; 3]; centres.len()];
        for (p, &a) in sample.iter().zip(&assign) {
            sums[a][0] += p[0];
            sums[a][1] += p[1];
            sums[a][2] += 1.0;
        }
        // An empty cluster keeps its centre.
        for (c, s) in centres.iter_mut().zip(&sums) {
            if s[2] > 0.0 {
                *c = [s[0] / s[2], s[1] / s[2]];
            }
        }
    }
    Ok(centres)
}
