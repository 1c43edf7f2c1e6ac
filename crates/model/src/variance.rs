//! A variance head: the log variance of each pixel's e as a linear function of the features
//! the network's own head reads, fitted after training with the network frozen. It gives a
//! spread in one forward pass, where the 8 views take eight.
//!
//! The fit minimises the Gaussian negative log-likelihood of the residuals,
//! `sum 0.5 (eta + r^2 exp(-eta))` with `eta = w . x + b`. That is convex in `(w, b)` (a
//! gamma regression of `r^2` with a log link), so Newton's method finds its one minimum in a
//! few steps, deterministically, with no step size to tune.

use burn::tensor::Device;
use energymap_eval::VarianceHead;
use faer::linalg::solvers::{Llt, Solve};
use faer::{Col, MatRef, Side};

use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::net::{EnergyNet, batches, check_batch, to_vec};

/// Every third pixel of an image: neighbours say nearly the same, and three is prime to
/// any power-of-two width, so the kept pixels do not line up in columns.
const PIXEL_STRIDE: usize = 3;
/// Added to every squared residual (normalised e squared): a pixel predicted exactly, a
/// measured one most often, would pull the log variance to minus infinity.
const RESIDUAL_FLOOR: f64 = 1e-6;
/// Ridge on the feature weights (not the bias), against collinear features.
const RIDGE: f64 = 1e-4;
/// Newton's method takes a handful of steps from the constant fit; this only bounds it.
const MAX_NEWTON_STEPS: usize = 50;

/// Fits a variance head for `net` on labelled `examples`, `batch` at a time: on the pixels
/// that are truly traversable and that the network calls traversable (those an e-interval is
/// scored on), every third one. Errors when there are too few of them for the head's weights.
pub fn fit_variance_head(
    net: &EnergyNet,
    examples: &[Example],
    batch: usize,
    device: &Device,
) -> Result<VarianceHead> {
    let mut rows: Vec<f64> = Vec::new();
    let mut r2: Vec<f64> = Vec::new();
    let mut channels = 0;
    for refs in batches(examples, batch) {
        let (w, h) = check_batch(&refs)?;
        let n = w * h;
        let (out, features) = net.forward_with_features(&refs, device)?;
        let [b, c, _, _] = features.dims();
        channels = c;
        let e = to_vec(out.clone().slice([0..b, 0..1, 0..h, 0..w]))?;
        let logit = to_vec(out.slice([0..b, 1..2, 0..h, 0..w]))?;
        let f = to_vec(features)?;
        for (k, ex) in refs.iter().enumerate() {
            let target = ex.target.as_ref().ok_or(ModelError::BadBatch)?;
            let measured = &ex.input[3 * n..4 * n];
            for i in (0..n).step_by(PIXEL_STRIDE) {
                let called_blocked = logit[k * n + i] > 0.0 && measured[i] == 0.0;
                if target.e_weight[i] != 1.0 || called_blocked {
                    continue;
                }
                let r = f64::from(target.e[i] - e[k * n + i]);
                let x = (0..c).map(|ch| f64::from(f[(k * c + ch) * n + i]));
                if !r.is_finite() || !x.clone().all(f64::is_finite) {
                    continue;
                }
                rows.extend(x);
                rows.push(1.0);
                r2.push(r * r + RESIDUAL_FLOOR);
            }
        }
    }
    let d = channels + 1;
    if r2.len() < 10 * d {
        return Err(ModelError::VarianceHeadFit(format!(
            "it needs at least {} labelled traversable pixels that the network calls \
             traversable; these images have {}",
            10 * d * PIXEL_STRIDE,
            r2.len() * PIXEL_STRIDE
        )));
    }
    let theta = newton(&rows, &r2, d)?;
    Ok(VarianceHead {
        weights: theta[..channels].iter().map(|&v| v as f32).collect(),
        bias: theta[channels] as f32,
        pixels: r2.len() as u64,
    })
}

/// The minimiser of the mean of `0.5 (eta + r2 exp(-eta)) + 0.5 RIDGE |w|^2` over
/// `theta = (w, b)`, `eta = rows . theta`, by Newton's method with a halving line search.
/// `rows` holds `d` values per pixel, the last one 1 (the bias).
fn newton(rows: &[f64], r2: &[f64], d: usize) -> Result<Vec<f64>> {
    let n = r2.len() as f64;
    let mut theta = vec![0.0; d];
    // Start at the constant variance that fits best: the mean squared residual.
    theta[d - 1] = (r2.iter().sum::<f64>() / n).ln();
    let loss = |theta: &[f64]| -> f64 {
        let data: f64 = rows
            .chunks_exact(d)
            .zip(r2)
            .map(|(x, &r)| {
                let eta = dot(x, theta);
                0.5 * (eta + r * (-eta).exp())
            })
            .sum::<f64>()
            / n;
        data + 0.5 * RIDGE * theta[..d - 1].iter().map(|v| v * v).sum::<f64>()
    };
    let mut current = loss(&theta);
    for _ in 0..MAX_NEWTON_STEPS {
        let mut gradient = vec![0.0; d];
        let mut hessian = vec![0.0; d * d];
        for (x, &r) in rows.chunks_exact(d).zip(r2) {
            let s = r * (-dot(x, &theta)).exp();
            for (g, &xi) in gradient.iter_mut().zip(x) {
                *g += 0.5 * (1.0 - s) * xi;
            }
            for (i, &xi) in x.iter().enumerate() {
                for (j, &xj) in x.iter().enumerate().take(i + 1) {
                    hessian[j * d + i] += 0.5 * s * xi * xj;
                }
            }
        }
        for i in 0..d {
            gradient[i] /= n;
            for j in 0..=i {
                hessian[j * d + i] /= n;
            }
            if i + 1 < d {
                gradient[i] += RIDGE * theta[i];
                hessian[i * d + i] += RIDGE;
            }
        }
        // The ridge keeps the Hessian positive definite; only overflow can break it.
        let llt = Llt::new(MatRef::from_column_major_slice(&hessian, d, d), Side::Lower)
            .map_err(|_| ModelError::VarianceHeadFit("Newton's step overflowed".into()))?;
        let g = Col::from_fn(d, |i| gradient[i]);
        let step = llt.solve(&g);
        let decrement: f64 = (0..d).map(|i| step[i] * gradient[i]).sum();
        if decrement < 1e-12 {
            break;
        }
        let mut t = 1.0;
        let mut improved = false;
        for _ in 0..30 {
            let next: Vec<f64> = (0..d).map(|i| theta[i] - t * step[i]).collect();
            let l = loss(&next);
            if l < current {
                (theta, current, improved) = (next, l, true);
                break;
            }
            t *= 0.5;
        }
        if !improved {
            break;
        }
    }
    Ok(theta)
}

/// The dot product of two rows.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Residuals whose variance is exp(1 + 2 x): the fit recovers the line.
    #[test]
    fn newton_recovers_a_known_log_variance() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut rows, mut r2) = (Vec::new(), Vec::new());
        for _ in 0..20_000 {
            let x: f64 = rng.random_range(-1.0..1.0);
            let sd = (0.5 * (1.0 + 2.0 * x)).exp();
            // A normal draw from the sum of 12 uniforms.
            let z: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            rows.extend([x, 1.0]);
            r2.push((sd * z).powi(2));
        }
        let theta = newton(&rows, &r2, 2).unwrap();
        assert!((theta[0] - 2.0).abs() < 0.1, "slope {}", theta[0]);
        assert!((theta[1] - 1.0).abs() < 0.1, "intercept {}", theta[1]);
    }
}
