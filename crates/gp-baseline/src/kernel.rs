//! Stationary kernels, their hyperparameters, and the observations a GP is conditioned on.

use std::str::FromStr;

use energymap_data::Measurements;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};

/// The family of a stationary covariance function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kernel {
    /// Squared exponential (RBF): `exp(-d^2 / 2)`, infinitely smooth.
    #[default]
    SquaredExponential,
    /// Matern 5/2: `(1 + sqrt5 d + 5 d^2 / 3) exp(-sqrt5 d)`, twice differentiable; copes better
    /// with the sharp class boundaries of energy maps.
    Matern52,
}

impl Kernel {
    /// Correlation at scaled squared distance `d2 = (dx/lx)^2 + (dy/ly)^2`.
    #[inline]
    pub fn correlation(self, d2: f64) -> f64 {
        match self {
            Self::SquaredExponential => (-0.5 * d2).exp(),
            Self::Matern52 => {
                let a = (5.0 * d2).sqrt();
                (1.0 + a + 5.0 / 3.0 * d2) * (-a).exp()
            }
        }
    }

    /// `g(d2)` such that `d corr / d log(l_x) = g(d2) * (dx / l_x)^2`: one kernel evaluation
    /// gives every length-scale derivative, with no division by the distance.
    #[inline]
    pub(crate) fn scale_derivative_factor(self, d2: f64) -> f64 {
        match self {
            Self::SquaredExponential => (-0.5 * d2).exp(),
            Self::Matern52 => {
                let a = (5.0 * d2).sqrt();
                5.0 / 3.0 * (1.0 + a) * (-a).exp()
            }
        }
    }

    /// The short name, `rbf` or `matern52`, that `str::parse` reads back.
    pub fn name(self) -> &'static str {
        match self {
            Self::SquaredExponential => "rbf",
            Self::Matern52 => "matern52",
        }
    }
}

impl FromStr for Kernel {
    type Err = GpError;

    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "rbf" | "se" | "squared-exponential" => Ok(Self::SquaredExponential),
            "matern52" | "matern-5/2" | "matern" => Ok(Self::Matern52),
            other => Err(GpError::InvalidParameter(format!(
                "unknown kernel {other:?}; expected rbf or matern52"
            ))),
        }
    }
}

/// Everything that defines the GP prior: `k(x_i, x_j) = s2 * corr(d2) + noise * [i == j]`, with
/// a length scale per axis (equal for an isotropic kernel). The noise sits on the diagonal by
/// index, not by position, so two measurements of one pixel that disagree are explained as
/// noise. Units: J^2/m^2 and metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpParams {
    /// The correlation family.
    pub kernel: Kernel,
    /// Prior variance of the latent map (J^2/m^2): the covariance at zero distance.
    pub signal_variance: f64,
    /// Length scales along x and y (m).
    pub length_scale: [f64; 2],
    /// White-noise variance of a measurement (J^2/m^2).
    pub noise_variance: f64,
}

impl GpParams {
    /// Parameters with one length scale (m) for both axes.
    pub fn isotropic(
        kernel: Kernel,
        signal_variance: f64,
        length_scale: f64,
        noise_variance: f64,
    ) -> Self {
        Self {
            kernel,
            signal_variance,
            length_scale: [length_scale; 2],
            noise_variance,
        }
    }

    /// Checks that the signal variance and both length scales are positive and finite and the
    /// noise variance non-negative and finite; [`GpError::InvalidParameter`] names the first that
    /// is not.
    pub fn validate(&self) -> Result<()> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(GpError::InvalidParameter(format!(
                    "{name} must be positive and finite, got {v}"
                )))
            }
        };
        positive("signal variance", self.signal_variance)?;
        positive("length scale x", self.length_scale[0])?;
        positive("length scale y", self.length_scale[1])?;
        if !(self.noise_variance.is_finite() && self.noise_variance >= 0.0) {
            return Err(GpError::InvalidParameter(format!(
                "noise variance must be non-negative and finite, got {}",
                self.noise_variance
            )));
        }
        Ok(())
    }

    /// Scaled squared distance between two points.
    #[inline]
    pub fn scaled_d2(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        let dx = (a[0] - b[0]) / self.length_scale[0];
        let dy = (a[1] - b[1]) / self.length_scale[1];
        dx * dx + dy * dy
    }

    /// Noise-free covariance of the latent map between two points.
    #[inline]
    pub fn covariance(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        self.signal_variance * self.kernel.correlation(self.scaled_d2(a, b))
    }
}

/// Measurement positions (m) and values (J/m) a GP is conditioned on.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    points: Vec<[f64; 2]>,
    values: Vec<f64>,
}

impl Observations {
    /// Checks there are at least two finite observations. Repeated positions are allowed: the
    /// noise term absorbs disagreeing values.
    pub fn new(points: Vec<[f64; 2]>, values: Vec<f64>) -> Result<Self> {
        if points.len() != values.len() {
            return Err(GpError::LengthMismatch {
                points: points.len(),
                values: values.len(),
            });
        }
        if points.len() < 2 {
            return Err(GpError::TooFewMeasurements(points.len()));
        }
        for (index, (p, &v)) in points.iter().zip(&values).enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && v.is_finite()) {
                return Err(GpError::NonFinite {
                    index,
                    x: p[0],
                    y: p[1],
                    value: v,
                });
            }
        }
        Ok(Self { points, values })
    }

    /// One observation per measured pixel, at the pixel centre in metres.
    pub fn from_measurements(measurements: &Measurements, gsd_m: f64) -> Result<Self> {
        if !(gsd_m.is_finite() && gsd_m > 0.0) {
            return Err(GpError::InvalidParameter(format!(
                "ground sample distance must be positive, got {gsd_m}"
            )));
        }
        let (points, values) = measurements
            .points()
            .iter()
            .map(|m| {
                (
                    [(m.x as f64 + 0.5) * gsd_m, (m.y as f64 + 0.5) * gsd_m],
                    m.e as f64,
                )
            })
            .unzip();
        Self::new(points, values)
    }

    /// Positions (m), one per value.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Values (J/m), in the order of the positions.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Number of observations (at least 2).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: construction needs at least two observations.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The constant prior mean: the measurements' mean.
    pub fn mean(&self) -> f64 {
        self.values.iter().sum::<f64>() / self.len() as f64
    }

    /// Population variance of the values (0 when all agree).
    pub fn variance(&self) -> f64 {
        let m = self.mean();
        self.values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / self.len() as f64
    }

    /// Largest extent of the points along either axis (m).
    pub fn extent(&self) -> f64 {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in &self.points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (hi[0] - lo[0]).max(hi[1] - lo[1])
    }

    /// The observations at the given indices (for subsampling large sets).
    pub fn subset(&self, indices: &[usize]) -> Result<Self> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.len()) {
            return Err(GpError::InvalidParameter(format!(
                "subset index {bad} is out of range for {} observations",
                self.len()
            )));
        }
        Self::new(
            indices.iter().map(|&i| self.points[i]).collect(),
            indices.iter().map(|&i| self.values[i]).collect(),
        )
    }
}

/// Pixel grid the map is predicted on: pixel `(x, y)` sits at `((x + 0.5) gsd, (y + 0.5) gsd)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    width: usize,
    height: usize,
    gsd_m: f64,
}

/// Largest map side: 2^20 px (a 100 km orthophoto at 0.1 m/px).
const MAX_SIDE: usize = 1 << 20;

impl GridSpec {
    /// A `width` x `height` pixel grid at `gsd_m` m/px; [`GpError::InvalidGrid`] for a zero side,
    /// a side over 2^20 px or a ground sample distance that is not positive and finite.
    pub fn new(width: usize, height: usize, gsd_m: f64) -> Result<Self> {
        if width == 0
            || height == 0
            || width > MAX_SIDE
            || height > MAX_SIDE
            || !(gsd_m.is_finite() && gsd_m > 0.0)
        {
            return Err(GpError::InvalidGrid {
                width,
                height,
                gsd_m,
            });
        }
        Ok(Self {
            width,
            height,
            gsd_m,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Ground sample distance (m/px).
    pub fn gsd_m(&self) -> f64 {
        self.gsd_m
    }

    /// Centre of pixel column (or row) `i`, in metres.
    #[inline]
    pub fn coordinate(&self, i: usize) -> f64 {
        (i as f64 + 0.5) * self.gsd_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_their_formulas() {
        let k = Kernel::SquaredExponential;
        assert_eq!(k.correlation(0.0), 1.0);
        assert!((k.correlation(1.0) - (-0.5f64).exp()).abs() < 1e-15);
        let m = Kernel::Matern52;
        let a = 5f64.sqrt();
        assert_eq!(m.correlation(0.0), 1.0);
        assert!((m.correlation(1.0) - (1.0 + a + 5.0 / 3.0) * (-a).exp()).abs() < 1e-15);
        assert!(m.correlation(4.0) < m.correlation(1.0));
    }

    #[test]
    fn scale_derivative_matches_finite_difference() {
        for kernel in [Kernel::SquaredExponential, Kernel::Matern52] {
            let (dx, dy, lx, ly): (f64, f64, f64, f64) = (0.7, -0.4, 0.9, 1.3);
            let corr = |lx: f64| kernel.correlation((dx / lx).powi(2) + (dy / ly).powi(2));
            let h: f64 = 1e-6;
            let fd = (corr(lx * h.exp()) - corr(lx * (-h).exp())) / (2.0 * h);
            let d2 = (dx / lx).powi(2) + (dy / ly).powi(2);
            let analytic = kernel.scale_derivative_factor(d2) * (dx / lx).powi(2);
            assert!(
                (fd - analytic).abs() < 1e-8,
                "{kernel:?}: {fd} vs {analytic}"
            );
        }
    }

    #[test]
    fn observations_reject_bad_input() {
        assert!(matches!(
            Observations::new(vec![[0.0, 0.0]], vec![1.0]),
            Err(GpError::TooFewMeasurements(1))
        ));
        assert!(matches!(
            Observations::new(vec![[0.0, 0.0], [1.0, 0.0]], vec![1.0, f64::NAN]),
            Err(GpError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            Observations::new(vec![[0.0, 0.0], [1.0, 0.0]], vec![1.0]),
            Err(GpError::LengthMismatch { .. })
        ));
        assert!("matern52".parse::<Kernel>().is_ok());
        assert!("cubic".parse::<Kernel>().is_err());
    }
}
