use thiserror::Error;

/// What can go wrong in a pipeline step: the failing library's own error, named.
#[derive(Debug, Error)]
pub enum PipelineError {
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    #[error(transparent)]
    Map(#[from] energymap_grid::Error),
    #[error(transparent)]
    Model(#[from] energymap_model::ModelError),
    #[error("the GP baseline: {0}")]
    Gp(#[from] energymap_gp_baseline::GpError),
    #[error(transparent)]
    Metrics(#[from] energymap_eval::MetricsError),
    #[error(transparent)]
    Plan(#[from] energymap_planner::PlanError),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T, E = PipelineError> = std::result::Result<T, E>;
