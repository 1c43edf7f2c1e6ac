//! The workflow over energymap's libraries, written once for the `energymap` CLI and for
//! `cargo xtask reproduce`: measured crops, the map predictors (the U-Net and the GP baseline
//! behind one trait), evaluation of a labelled folder, training runs with their progress, and
//! paths planned on a predicted map and judged by driving them on the true one.
//!
//! ```no_run
//! use energymap_pipeline::{MapPredictor, UNetPredictor, evaluate_folder};
//! # fn main() -> Result<(), energymap_pipeline::PipelineError> {
//! let device = energymap_model::device("cpu")?;
//! let unet = UNetPredictor::load("model.bpk".as_ref(), &device, 250.0)?;
//! let folder = energymap_formats::LabelledFolder::open("garden".as_ref())?;
//! let robot = energymap_data::RobotProfile::resolve("husky", Some(folder.classes()))?;
//! let sample = energymap_data::SampleConfig::default();
//! let scores = evaluate_folder(&folder, &robot, &sample, &unet, 0, &mut |_| {})?;
//! println!("{}: {:.2} % error", unet.name(), 100.0 * scores.total.mare);
//! # Ok(()) }
//! ```

mod error;
mod evaluate;
mod judge;
mod measured;
mod predictor;
mod progress;
mod rescale;
mod stage;
mod training;
mod uncertainty;

pub use error::{PipelineError, Result};
pub use evaluate::{FolderScores, ImageScore, evaluate_folder};
pub use judge::{DrawnPath, Drive, draw_paths, drive};
pub use measured::{Measured, measure_each, measured};
pub use predictor::{GpPredictor, MapPredictor, MapRows, Streamed, UNetPredictor};
pub use progress::Bar;
pub use rescale::{Rescale, SAME_GSD, stream_image, stream_rescaled};
pub use stage::{Stage, StageRecord, StageState};
pub use training::{TrainingRun, finished_records, open_trainer};
pub use uncertainty::{
    SPREAD_FLOOR, UncertainPixels, fit_calibration, fit_head_calibration, gp_uncertain_pixels,
    uncertain_pixels,
};
