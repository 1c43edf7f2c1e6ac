//! Cross-covariance blocks between training (or inducing) points and prediction points, built
//! in parallel and in bounded memory. On pixel grids the squared-exponential kernel separates
//! into an x and a y factor, so a block of rows costs multiplications, not exponentials.

use std::ops::Range;

use rayon::prelude::*;

use crate::kernel::{GpParams, GridSpec, Kernel};

/// Bytes one cross-covariance block may take: with 1,000 training points a block holds ~8,000
/// pixels, so a 256x256 map is never an n x 65,536 matrix at once.
pub(crate) const BLOCK_BYTES: usize = 64 << 20;

/// Column-major `n x m` block: column `j` holds `k(train_i, query_j)` for every `i`.
pub(crate) fn points_block(
    params: &GpParams,
    train: &[[f64; 2]],
    queries: &[[f64; 2]],
) -> Vec<f64> {
    let n = train.len();
    let mut out = vec![0.0; n * queries.len()];
    out.par_chunks_mut(n.max(1))
        .zip(queries.par_iter())
        .for_each(|(col, q)| {
            for (c, t) in col.iter_mut().zip(train) {
                *c = params.covariance(*t, *q);
            }
        });
    out
}

/// Whole-row blocks of a pixel grid against a fixed set of points.
pub(crate) struct GridBlocks<'a> {
    params: &'a GpParams,
    train: &'a [[f64; 2]],
    grid: GridSpec,
    /// Squared-exponential only: `exp(-0.5 ((cx - x_i) / lx)^2)` per column `cx`, `n` per column.
    x_factor: Option<Vec<f64>>,
}

impl<'a> GridBlocks<'a> {
    pub(crate) fn new(params: &'a GpParams, train: &'a [[f64; 2]], grid: GridSpec) -> Self {
        let x_factor = (params.kernel == Kernel::SquaredExponential).then(|| {
            let n = train.len();
            let mut f = vec![0.0; n * grid.width()];
            f.par_chunks_mut(n.max(1)).enumerate().for_each(|(x, col)| {
                let cx = grid.coordinate(x);
                for (c, t) in col.iter_mut().zip(train) {
                    let d = (cx - t[0]) / params.length_scale[0];
                    *c = (-0.5 * d * d).exp();
                }
            });
            f
        });
        Self {
            params,
            train,
            grid,
            x_factor,
        }
    }

    /// Rows per block within [`BLOCK_BYTES`] (at least one).
    pub(crate) fn rows_per_block(&self) -> usize {
        (BLOCK_BYTES / (8 * self.train.len().max(1) * self.grid.width())).max(1)
    }

    /// Column-major `n x (rows.len() * width)` block, pixels in row-major order.
    pub(crate) fn block(&self, rows: Range<usize>) -> Vec<f64> {
        let (n, w) = (self.train.len(), self.grid.width());
        let mut out = vec![0.0; n * w * rows.len()];
        let params = self.params;
        out.par_chunks_mut((n * w).max(1))
            .zip(rows.into_par_iter())
            .for_each(|(row, y)| {
                let cy = self.grid.coordinate(y);
                match &self.x_factor {
                    Some(fx) => {
                        let fy: Vec<f64> = self
                            .train
                            .iter()
                            .map(|t| {
                                let d = (cy - t[1]) / params.length_scale[1];
                                params.signal_variance * (-0.5 * d * d).exp()
                            })
                            .collect();
                        for (col, fxc) in row.chunks_mut(n.max(1)).zip(fx.chunks(n.max(1))) {
                            for ((c, a), b) in col.iter_mut().zip(fxc).zip(&fy) {
                                *c = a * b;
                            }
                        }
                    }
                    None => {
                        for (x, col) in row.chunks_mut(n.max(1)).enumerate() {
                            let q = [self.grid.coordinate(x), cy];
                            for (c, t) in col.iter_mut().zip(self.train) {
                                *c = params.covariance(*t, q);
                            }
                        }
                    }
                }
            });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_blocks_equal_pointwise_covariances() {
        let train = [[0.3, 0.9], [1.7, 0.2], [2.2, 2.8]];
        let grid = GridSpec::new(5, 4, 0.5).unwrap();
        for kernel in [Kernel::SquaredExponential, Kernel::Matern52] {
            let params = GpParams {
                kernel,
                signal_variance: 2.0,
                length_scale: [0.8, 1.4],
                noise_variance: 0.1,
            };
            let blocks = GridBlocks::new(&params, &train, grid);
            let b = blocks.block(1..3);
            let queries: Vec<[f64; 2]> = (1..3)
                .flat_map(|y| (0..5).map(move |x| [grid.coordinate(x), grid.coordinate(y)]))
                .collect();
            let p = points_block(&params, &train, &queries);
            assert_eq!(b.len(), p.len());
            for (a, c) in b.iter().zip(&p) {
                assert!((a - c).abs() < 1e-12);
            }
        }
    }
}
