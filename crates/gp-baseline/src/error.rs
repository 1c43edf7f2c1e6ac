//! Typed errors of the GP baseline: bad observations and parameters are the caller's to fix; a
//! matrix that stays indefinite after jitter is reported with the jitter tried.

/// Why a GP could not be built, fitted or evaluated.
#[derive(Debug, thiserror::Error)]
pub enum GpError {
    /// Fewer than two observations were given (the count).
    #[error("a GP needs at least 2 measurements, got {0}")]
    TooFewMeasurements(usize),
    /// An observation's position or value is NaN or infinite.
    #[error("measurement {index} is not finite: ({x}, {y}) -> {value}")]
    NonFinite {
        /// Index of the observation.
        index: usize,
        /// Its x position (m).
        x: f64,
        /// Its y position (m).
        y: f64,
        /// Its value (J/m).
        value: f64,
    },
    /// Positions and values differ in number.
    #[error("{points} measurement positions but {values} values")]
    LengthMismatch {
        /// Number of positions.
        points: usize,
        /// Number of values.
        values: usize,
    },
    /// A hyperparameter, bound, kernel name or option is out of range; the message names it.
    #[error("invalid GP parameter: {0}")]
    InvalidParameter(String),
    /// A covariance matrix stays indefinite with up to 1e-4 of its diagonal added as jitter; a
    /// larger noise variance usually cures it.
    #[error(
        "the covariance matrix ({n}x{n}) is not positive definite even with a jitter of {jitter:e} \
         on its diagonal; raise the noise variance"
    )]
    NotPositiveDefinite {
        /// Size of the matrix (observations, or inducing points for a sparse GP).
        n: usize,
        /// The last jitter tried on the diagonal (J^2/m^2); 0 for the sparse GP's inner matrix,
        /// which gets none.
        jitter: f64,
    },
    /// L-BFGS could not be set up, or no start ended with a finite likelihood; the message is
    /// the last start's error.
    #[error("hyperparameter optimisation failed: {0}")]
    Optimisation(String),
    /// A prediction grid with a zero side, a side over 2^20 px, or a ground sample distance that
    /// is not positive and finite.
    #[error(
        "grid is {width}x{height} with a ground sample distance of {gsd_m} m; all must be positive"
    )]
    InvalidGrid {
        /// Width asked for (px).
        width: usize,
        /// Height asked for (px).
        height: usize,
        /// Ground sample distance asked for (m/px).
        gsd_m: f64,
    },
    /// A problem past this crate's size limits: more than [`MAX_EXACT`](crate::MAX_EXACT)
    /// observations for the exact GP or [`MAX_INDUCING`](crate::MAX_INDUCING) inducing points.
    #[error("{what} of {size} is more than this crate handles ({limit}); {hint}")]
    TooLarge {
        /// What was too large, e.g. "an exact GP".
        what: &'static str,
        /// Its size.
        size: usize,
        /// The most this crate handles.
        limit: usize,
        /// What to do instead.
        hint: &'static str,
    },
    /// One case of [`compare_sampling`](crate::compare_sampling) failed.
    #[error("map {index}: {source}")]
    Case {
        /// Index of the case in the slice given.
        index: usize,
        /// Why it failed.
        #[source]
        source: Box<GpError>,
    },
    /// Simulating measurements failed in `energymap-data`.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Scoring a reconstruction against the truth failed: sizes differ, a prediction is not
    /// finite, or no pixel is left to evaluate.
    #[error(transparent)]
    Metrics(#[from] energymap_eval::MetricsError),
}

/// A `Result` whose error defaults to [`GpError`].
pub type Result<T, E = GpError> = std::result::Result<T, E>;
