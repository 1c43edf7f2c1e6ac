//! Typed errors of the model crate.

use std::path::PathBuf;

use crate::config::ConfigError;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{what} is {got:?} but the image is {want:?} (width, height)")]
    SizeMismatch {
        what: &'static str,
        got: (usize, usize),
        want: (usize, usize),
    },
    #[error("the image has no measurements; the network needs at least one to set the scale")]
    NoMeasurements,
    #[error("the mean measured e is {0} J/m; it must be positive")]
    InvalidScale(f32),
    #[error("a batch needs at least one example, all of one size")]
    BadBatch,
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    #[error("checkpoint {path} holds {found}, but {expected} was asked for")]
    ArchitectureMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Reading or writing a file (an image, a table, a map) failed.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    #[error(transparent)]
    Weights(#[from] energymap_weights::WeightsError),
    #[error("{0}")]
    Pretrained(String),
    #[error("training diverged at step {step}: the loss is {loss}; lower the learning rate")]
    Diverged { step: u64, loss: f32 },
    #[error(
        "training diverged by step {step}: the weights are no longer finite (nothing saved); lower the learning rate"
    )]
    NonFiniteWeights { step: u64 },
    #[error("interrupted {0}")]
    Interrupted(&'static str),
    #[error("invalid training settings: {0}")]
    InvalidTraining(String),
    #[error("{0}")]
    Device(String),
    #[error("{0}")]
    Io(String),
    /// The image source of a streaming prediction failed (a window could not be read).
    #[error("{0}")]
    Source(Box<dyn std::error::Error + Send + Sync>),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;
