//! What every fitted GP offers: predictive mean and variance at points and over whole pixel
//! grids, in blocks of bounded size.

use energymap_grid::Grid;
use faer::{Accum, Mat, MatRef, Par};

use crate::cross::{self, GridBlocks};
use crate::kernel::{GpParams, GridSpec, Kernel};

/// Predictions at a list of points.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Posterior mean (J/m).
    pub mean: Vec<f64>,
    /// Posterior variance of the latent map (J^2/m^2); add the noise variance for that of a new
    /// measurement. Present when asked for.
    pub variance: Option<Vec<f64>>,
}

/// A predicted map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPrediction {
    /// Posterior mean per pixel (J/m).
    pub mean: Grid<f32>,
    /// Posterior variance of the latent map per pixel (J^2/m^2), when asked for; add the noise
    /// variance for that of a new measurement.
    pub variance: Option<Grid<f32>>,
}

/// A GP conditioned on observations.
pub trait Posterior {
    /// Hyperparameters of the prior.
    fn params(&self) -> &GpParams;

    /// Points the predictive equations are written over: the observations for the exact GP,
    /// the inducing points for the sparse one.
    fn basis(&self) -> &[[f64; 2]];

    /// Prior mean (J/m).
    fn prior_mean(&self) -> f64;

    /// Weights `w` with `mean(q) = prior_mean + k(basis, q) . w`.
    fn mean_weights(&self) -> &[f64];

    /// Turns a column-major `basis x columns` cross-covariance block (overwritten) into
    /// predictive variances, one per column; `out` has `columns` entries. An implementation
    /// detail of `predict` and `predict_grid`.
    #[doc(hidden)]
    fn block_variance(&self, block: &mut [f64], columns: usize, out: &mut [f64]);

    /// Mean (and variance) at arbitrary points, in blocks of about [`cross::BLOCK_BYTES`].
    fn predict(&self, queries: &[[f64; 2]], variance: bool) -> Prediction {
        let n = self.basis().len();
        let per_block = (cross::BLOCK_BYTES / (8 * n.max(1))).max(1);
        let mut mean = Vec::with_capacity(queries.len());
        let mut var = variance.then(|| vec![0.0; queries.len()]);
        for (k, chunk) in queries.chunks(per_block).enumerate() {
            let block = cross::points_block(self.params(), self.basis(), chunk);
            let at = k * per_block;
            finish_block(
                self,
                block,
                chunk.len(),
                &mut mean,
                var.as_mut().map(|v| &mut v[at..at + chunk.len()]),
            );
        }
        Prediction {
            mean,
            variance: var,
        }
    }

    /// Mean (and variance) at every pixel of a grid, in blocks of about [`cross::BLOCK_BYTES`]
    /// (whole rows where a row fits, else runs of pixels). A mean-only squared-exponential map
    /// is one separable matrix product per strip of rows.
    fn predict_grid(&self, grid: GridSpec, variance: bool) -> MapPrediction {
        let (w, h) = (grid.width(), grid.height());
        let n = self.basis().len().max(1);
        let row_fits = 8 * n * w <= cross::BLOCK_BYTES;
        if !variance && row_fits && self.params().kernel == Kernel::SquaredExponential {
            return MapPrediction {
                mean: separable_mean(
                    self.params(),
                    self.basis(),
                    self.mean_weights(),
                    self.prior_mean(),
                    grid,
                ),
                variance: None,
            };
        }
        let mut mean = Vec::with_capacity(w * h);
        let mut var = variance.then(|| vec![0.0f64; w * h]);
        if row_fits {
            let blocks = GridBlocks::new(self.params(), self.basis(), grid);
            let rows = blocks.rows_per_block();
            for y0 in (0..h).step_by(rows) {
                let y1 = (y0 + rows).min(h);
                let block = blocks.block(y0..y1);
                let out = var.as_mut().map(|v| &mut v[y0 * w..y1 * w]);
                finish_block(self, block, (y1 - y0) * w, &mut mean, out);
            }
        } else {
            let per_block = (cross::BLOCK_BYTES / (8 * n)).max(1);
            for start in (0..w * h).step_by(per_block) {
                let end = (start + per_block).min(w * h);
                let queries: Vec<[f64; 2]> = (start..end)
                    .map(|i| [grid.coordinate(i % w), grid.coordinate(i / w)])
                    .collect();
                let block = cross::points_block(self.params(), self.basis(), &queries);
                let out = var.as_mut().map(|v| &mut v[start..end]);
                finish_block(self, block, end - start, &mut mean, out);
            }
        }
        let to_grid = |v: Vec<f64>| {
            Grid::from_vec(w, h, v.into_iter().map(|x| x as f32).collect())
                .expect("one value per pixel")
        };
        MapPrediction {
            mean: to_grid(mean),
            variance: var.map(to_grid),
        }
    }
}

/// Means of a cross-covariance block appended to `mean`; variances written to `var`.
fn finish_block<P: Posterior + ?Sized>(
    gp: &P,
    mut block: Vec<f64>,
    columns: usize,
    mean: &mut Vec<f64>,
    var: Option<&mut [f64]>,
) {
    push_means(
        &block,
        gp.basis().len(),
        gp.mean_weights(),
        gp.prior_mean(),
        mean,
    );
    if let Some(v) = var {
        gp.block_variance(&mut block, columns, v);
    }
}

fn push_means(block: &[f64], n: usize, weights: &[f64], prior: f64, out: &mut Vec<f64>) {
    out.extend(
        block
            .chunks(n.max(1))
            .map(|col| prior + col.iter().zip(weights).map(|(a, b)| a * b).sum::<f64>()),
    );
}

/// `mean = prior + Ey diag(s2 w) Ex^T`, where `Ex[x, i] = exp(-0.5 ((cx - x_i) / lx)^2)` and
/// likewise `Ey`, strip by strip.
fn separable_mean(
    params: &GpParams,
    basis: &[[f64; 2]],
    weights: &[f64],
    prior: f64,
    grid: GridSpec,
) -> Grid<f32> {
    let (w, h, n) = (grid.width(), grid.height(), basis.len());
    let factor = |len: usize, axis: usize, scale: f64| {
        Mat::from_fn(len, n, |p, i| {
            let d = (grid.coordinate(p) - basis[i][axis]) / params.length_scale[axis];
            scale * (-0.5 * d * d).exp()
        })
    };
    let ex = factor(w, 0, 1.0);
    let mut out = vec![0.0f32; w * h];
    let strip = (cross::BLOCK_BYTES / (8 * (w + n))).clamp(1, h);
    for y0 in (0..h).step_by(strip) {
        let y1 = (y0 + strip).min(h);
        let ey = Mat::from_fn(y1 - y0, n, |r, i| {
            let d = (grid.coordinate(y0 + r) - basis[i][1]) / params.length_scale[1];
            params.signal_variance * weights[i] * (-0.5 * d * d).exp()
        });
        let mut m = Mat::<f64>::zeros(y1 - y0, w);
        faer::linalg::matmul::matmul(
            m.as_mut(),
            Accum::Replace,
            ey.as_ref(),
            ex.as_ref().transpose(),
            1.0,
            Par::rayon(0),
        );
        let strip_ref: MatRef<'_, f64> = m.as_ref();
        for r in 0..(y1 - y0) {
            let row = &mut out[(y0 + r) * w..(y0 + r + 1) * w];
            for (x, o) in row.iter_mut().enumerate() {
                *o = (prior + strip_ref[(r, x)]) as f32;
            }
        }
    }
    Grid::from_vec(w, h, out).expect("one value per pixel")
}
