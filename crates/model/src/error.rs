//! Typed errors of the model crate.

use std::path::PathBuf;

use crate::config::ConfigError;

/// Everything that can go wrong building, training, loading or running the network.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// An invalid architecture, or an input size it cannot take.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Measurements, ground truth, labels or a window read from the image source are not the
    /// image's size.
    #[error("{what} is {got:?} but the image is {want:?} (width, height)")]
    SizeMismatch {
        /// What is the wrong size.
        what: &'static str,
        /// Its (width, height) (px).
        got: (usize, usize),
        /// The image's (width, height) (px).
        want: (usize, usize),
    },
    /// An image has no measurement to set its scale (every transect fell on untraversable
    /// ground, say).
    #[error("the image has no measurements; the network needs at least one to set the scale")]
    NoMeasurements,
    /// The mean measured e (J/m) is zero, negative or not finite.
    #[error("the mean measured e is {0} J/m; it must be positive")]
    InvalidScale(f32),
    /// A batch is empty or mixes sizes, an example that needs targets has none, or a source
    /// has nothing to draw from.
    #[error("a batch needs at least one example, all of one size")]
    BadBatch,
    /// A checkpoint could not be written, found or read (missing, torn or corrupt files).
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file at fault: the weights or the optimiser state.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint's architecture is not the one asked for, or its weights do not fit the
    /// architecture its JSON names.
    #[error("checkpoint {path} holds {found}, but {expected} was asked for")]
    ArchitectureMismatch {
        /// The checkpoint's weights file.
        path: PathBuf,
        /// What the checkpoint holds.
        found: String,
        /// What was asked for.
        expected: String,
    },
    /// Generating or measuring a scene failed.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Reading or writing a file (an image, a table, a map) failed.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    /// The pretrained encoder's weights could not be fetched or verified.
    #[error(transparent)]
    Weights(#[from] energymap_weights::WeightsError),
    /// The pretrained EfficientNet-Lite0 checkpoint could not be read or converted, or does
    /// not hold the network.
    #[error("{0}")]
    Pretrained(String),
    /// A step's loss was NaN or infinite; that step is not taken.
    #[error("training diverged at step {step}: the loss is {loss}; lower the learning rate")]
    Diverged {
        /// Optimiser steps taken before the failing one.
        step: u64,
        /// The total loss.
        loss: f32,
    },
    /// The weights became NaN or infinite, found when saving: no checkpoint is written.
    #[error(
        "training diverged by step {step}: the weights are no longer finite (nothing saved); lower the learning rate"
    )]
    NonFiniteWeights {
        /// Optimiser steps taken by then.
        step: u64,
    },
    /// A stop request ended the work; the text says during what.
    #[error("interrupted {0}")]
    Interrupted(&'static str),
    /// A training setting is out of range (a step size that is not positive, a zero batch).
    #[error("invalid training settings: {0}")]
    InvalidTraining(String),
    /// A variance head could not be fitted on the images given.
    #[error("cannot fit a variance head: {0}")]
    VarianceHeadFit(String),
    /// A calibration's variance head does not fit this network's features.
    #[error(
        "the variance head has {head} weights but the network's features have {features} \
         channels: calibrate this network again"
    )]
    VarianceHeadMismatch {
        /// The head's weights.
        head: usize,
        /// The features' channels.
        features: usize,
    },
    /// An unknown or unavailable device, or a data-parallel worker that panicked.
    #[error("{0}")]
    Device(String),
    /// An internal step failed: a tensor read back, tile rows asked for out of order, a shard
    /// out of range, a panicked drawing thread; the message says which.
    #[error("{0}")]
    Io(String),
    /// The image source of a streaming prediction failed (a window could not be read).
    #[error("{0}")]
    Source(Box<dyn std::error::Error + Send + Sync>),
}

/// A `Result` whose error defaults to [`ModelError`].
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
