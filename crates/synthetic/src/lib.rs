//! Synthetic data: procedural aerial scenes (cornfield, similar cornfield, garden) and the
//! datasets of the study, each image measured along transects with its reference ground truth,
//! written in the layout [`energymap_formats::LabelledFolder`] reads.
//!
//! The same seed always gives the same scene and dataset.

pub mod dataset;
pub mod error;
pub mod scene;

pub use dataset::{
    DatasetConfig, SplitSpec, SplitSummary, generate_sample, write_dataset, write_drive_logs,
    write_sample, write_transects_csv,
};
pub use error::{Error, Result};
pub use scene::generate;
