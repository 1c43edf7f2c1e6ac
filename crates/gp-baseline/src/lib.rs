//! Gaussian-process reconstruction of an energy map from sparse measurements alone: the
//! reference's baseline. This crate will hold exact (Cholesky) regression with marginal-
//! likelihood fitting and a scalable approximation; for now it holds the stationary kernels.

/// A stationary covariance function of the distance `r` (m) between two pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kernel {
    /// `s2 * exp(-r^2 / (2 l^2))`.
    SquaredExponential { variance: f64, length_scale: f64 },
    /// `s2 * (1 + sqrt5 r/l + 5 r^2 / (3 l^2)) * exp(-sqrt5 r / l)`.
    Matern52 { variance: f64, length_scale: f64 },
}

impl Kernel {
    /// Covariance at distance `r`.
    pub fn at(&self, r: f64) -> f64 {
        match *self {
            Self::SquaredExponential {
                variance,
                length_scale,
            } => variance * (-0.5 * (r / length_scale).powi(2)).exp(),
            Self::Matern52 {
                variance,
                length_scale,
            } => {
                let a = 5f64.sqrt() * r / length_scale;
                variance * (1.0 + a + a * a / 3.0) * (-a).exp()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_their_formulas() {
        let se = Kernel::SquaredExponential {
            variance: 2.0,
            length_scale: 3.0,
        };
        assert_eq!(se.at(0.0), 2.0);
        assert!((se.at(3.0) - 2.0 * (-0.5f64).exp()).abs() < 1e-12);
        let m = Kernel::Matern52 {
            variance: 1.0,
            length_scale: 1.0,
        };
        assert_eq!(m.at(0.0), 1.0);
        let a = 5f64.sqrt();
        assert!((m.at(1.0) - (1.0 + a + 5.0 / 3.0) * (-a).exp()).abs() < 1e-12);
        assert!(m.at(2.0) < m.at(1.0));
    }
}
