use thiserror::Error;

/// What can go wrong in a pipeline step: the failing library's own error, named.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// A class table, robot, scene or measurement was invalid, or their data could not be
    /// read.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    /// An energy map or its georeferencing broke its rules (size, GSD, CRS).
    #[error(transparent)]
    Map(#[from] energymap_grid::Error),
    /// The network failed: a checkpoint, its inputs, a training run or the device.
    #[error(transparent)]
    Model(#[from] energymap_model::ModelError),
    /// The GP baseline could not fit or reconstruct a map.
    #[error("the GP baseline: {0}")]
    Gp(#[from] energymap_gp_baseline::GpError),
    /// A map could not be scored (sizes differ, a non-finite prediction, nothing to score).
    #[error(transparent)]
    Metrics(#[from] energymap_eval::MetricsError),
    /// A path could not be planned on a map, or a query was refused.
    #[error(transparent)]
    Plan(#[from] energymap_planner::PlanError),
    /// A step the pipeline itself refuses or cannot do (a GP asked for part of a map, a
    /// folder with nothing to score); the message says what.
    #[error("{0}")]
    Invalid(String),
}

/// A `Result` whose error defaults to [`PipelineError`].
pub type Result<T, E = PipelineError> = std::result::Result<T, E>;
