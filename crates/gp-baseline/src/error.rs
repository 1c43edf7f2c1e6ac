//! Typed errors of the GP baseline: bad observations and parameters are the caller's to fix; a
//! matrix that stays indefinite after jitter is reported with the jitter tried.

/// Why a GP could not be built, fitted or evaluated.
#[derive(Debug, thiserror::Error)]
pub enum GpError {
    #[error("a GP needs at least 2 measurements, got {0}")]
    TooFewMeasurements(usize),
    #[error("measurement {index} is not finite: ({x}, {y}) -> {value}")]
    NonFinite {
        index: usize,
        x: f64,
        y: f64,
        value: f64,
    },
    #[error("{points} measurement positions but {values} values")]
    LengthMismatch { points: usize, values: usize },
    #[error("invalid GP parameter: {0}")]
    InvalidParameter(String),
    #[error(
        "the covariance matrix ({n}x{n}) is not positive definite even with a jitter of {jitter:e} \
         on its diagonal; raise the noise variance"
    )]
    NotPositiveDefinite { n: usize, jitter: f64 },
    #[error("hyperparameter optimisation failed: {0}")]
    Optimisation(String),
    #[error(
        "grid is {width}x{height} with a ground sample distance of {gsd_m} m; all must be positive"
    )]
    InvalidGrid {
        width: usize,
        height: usize,
        gsd_m: f64,
    },
    #[error("{what} of {size} is more than this crate handles ({limit}); {hint}")]
    TooLarge {
        what: &'static str,
        size: usize,
        limit: usize,
        hint: &'static str,
    },
    #[error("map {index}: {source}")]
    Case {
        index: usize,
        #[source]
        source: Box<GpError>,
    },
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    #[error(transparent)]
    Metrics(#[from] energymap_eval::MetricsError),
}

pub type Result<T, E = GpError> = std::result::Result<T, E>;
