//! energymap's file formats: energy maps (.npy, float TIFF), pictures (PNG), tables (CSV and
//! Parquet through polars), the measurements CSV, robot telemetry logs, labelled folders
//! (`classes.toml`, `images/`, `masks/`). Every write is atomic
//! (a temporary file renamed into place), and every parse error names the file, row or value.

pub mod error;
pub mod folder;
pub mod io;
pub mod measurements;
pub mod table;
pub mod telemetry;

pub use error::{Error, Result};
pub use folder::{LabelledFolder, LabelledImage, Window};
pub use measurements::MeasurementsCsv;
pub use telemetry::{PositionUnit, Telemetry, TelemetryColumns, TelemetryConfig, TimeUnit};
