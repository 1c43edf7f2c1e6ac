//! The energy-map network: a U-Net (burn) over normalised RGB plus the sparse measurement
//! channel, with early or late fusion, and its training, fine-tuning and checkpoints.

mod adapt;
pub mod checkpoint;
mod config;
mod device;
pub mod efficientnet;
mod error;
mod example;
mod net;
pub mod pretrained;
mod run;
mod source;
mod speed;
mod tiled;
mod train;
mod unet;
mod variance;

/// The burn device type every function here takes (from [`device`]).
pub use adapt::{
    Adapted, DEFAULT_MIN_GAIN, FinetunePlan, NewSite, StepChoice, choose_steps, finetune_checked,
    finetune_chosen,
};
pub use burn::tensor::Device;
pub use checkpoint::{
    CheckpointMeta, OPTIMIZER_FILE, WEIGHTS_FILE, checkpoint_exists, has_checkpoint, meta_path,
    read_meta, set_calibration, weights_path,
};
pub use config::{Backbone, ConfigError, Fusion, Head, LITE0_DEPTH, Trainable, UNetConfig};
pub use device::{available_devices, device, devices, keep_freed_memory};
pub use error::{ModelError, Result};
pub use example::{Example, RGB_MEAN, RGB_STD, Target};
pub use net::{EnergyNet, UncertainMap, encoder_change};
pub use run::{
    EpochRecord, FinetuneReport, LrDecay, Progress, RunEnv, Schedule, StopFlag, finetune,
    finetune_from, read_records, run,
};
pub use source::{
    Augment, CostRandomisation, ExampleSource, Mixture, Photometric, SceneSource, SyntheticSource,
    example_of, measured_example, measured_examples, measured_samples,
};
pub use speed::{Throughput, measure_throughput};
pub use tiled::{
    BoxError, ReadWindow, TileOptions, TilePredictor, TiledPrediction, UncertainRows, predict_tiled,
};
pub use train::{StepLoss, TrainConfig, Trainer, evaluate};
pub use unet::{OUTPUT_CHANNELS, SEGMENTS, UNet};
pub use variance::fit_variance_head;
