//! energymap's data layer: synthetic scenes, labelled folders, robot profiles, transects,
//! simulated measurements, ground truth, telemetry, and the shared file formats.
//!
//! Everything random takes a seed or an `Rng`, so every result is reproducible.

pub mod classes;
pub mod error;
pub mod folder;
pub mod io;
pub mod measure;
pub use energymap_grid::raster;
pub mod robot;
pub mod scene;
pub mod synthetic;
pub mod table;
pub mod telemetry;
pub mod transect;
pub mod truth;
pub mod viz;

pub use classes::{ClassInfo, ClassTable, LabelMap};
pub use error::{Error, Result};
pub use folder::{LabelledFolder, LabelledImage, Window};
pub use measure::{LoggingConfig, Measurement, Measurements};
pub use raster::Grid;
pub use robot::RobotProfile;
pub use scene::{Environment, Scene};
pub use synthetic::{DatasetConfig, Sample, SampleConfig};
pub use telemetry::{PositionUnit, Telemetry, TelemetryColumns, TelemetryConfig, TimeUnit};
pub use transect::{Coverage, Orientation, Transect, TransectConfig, TransectSet};
pub use truth::{GroundTruth, Unmeasured, interpolate_ground_truth};
