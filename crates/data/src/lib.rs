//! energymap's core data types: terrain classes, scenes, robot profiles, transects, simulated
//! measurements and the reference's ground truth. File formats are `energymap-formats`',
//! scene and dataset synthesis `energymap-synthetic`'s, so that a crate that only needs these
//! types (the GP, the metrics) pulls no table or image codec.
//!
//! Everything random takes a seed or an `Rng`, so every result is reproducible.

pub mod classes;
pub mod drive;
pub mod error;
pub mod measure;
pub mod robot;
pub mod sample;
pub mod scene;
pub mod transect;
pub mod truth;

pub use classes::{ClassInfo, ClassTable, LabelMap};
pub use drive::{LogSample, simulate_drive, simulate_path};
pub use error::{Error, Result, one_line};
pub use measure::{LoggingConfig, Measurement, Measurements};
pub use robot::RobotProfile;
pub use sample::{Sample, SampleConfig, SceneGenerator, image_seed};
pub use scene::{Environment, Scene};
pub use transect::{Coverage, Orientation, Transect, TransectConfig, TransectSet};
pub use truth::{GroundTruth, Unmeasured, interpolate_ground_truth};
