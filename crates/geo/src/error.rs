//! The geo crate's error type: every variant names the file or value at fault.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing georeferenced images and maps, or
/// projecting positions.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// When a file cannot be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// When a TIFF cannot be decoded or encoded, or is not one energymap reads: not a TIFF, a
    /// colour type or sample format it does not take, bands in separate planes, GeoTIFF tags
    /// that do not make a georeference, or a classic TIFF past 4 GiB.
    #[error("{path}: {message}")]
    Tiff {
        /// The TIFF file.
        path: PathBuf,
        /// What is wrong, on one line.
        message: String,
    },
    /// When an image that is not a TIFF (PNG, JPEG, ...) cannot be decoded.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The `image` crate's error.
        #[source]
        source: image::ImageError,
    },
    /// When the world file beside an image does not hold six finite numbers, or its pixel size
    /// is zero.
    #[error("{path}: invalid world file: {message}")]
    WorldFile {
        /// The world file (`.tfw`, `.jgw`, `.pgw`, `.wld`, ...).
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// When one decoding would need more memory than the [`MemoryCap`](crate::MemoryCap).
    #[error(
        "{path}: {what} needs {needed_mib} MiB at once, over the memory cap of {cap_mib} MiB; \
         {hint}"
    )]
    OverMemoryCap {
        /// The file being decoded.
        path: PathBuf,
        /// What needs the memory (`the map`, `one TIFF strip or tile`, ...).
        what: String,
        /// The memory it needs (MiB, rounded up).
        needed_mib: u64,
        /// The cap (MiB, rounded up).
        cap_mib: u64,
        /// How to make the file readable within the cap.
        hint: String,
    },
    /// When positions cannot be projected: the map's CRS names no EPSG code (or a `.prj` none
    /// energymap can write), proj4rs refuses the CRS, or a longitude/latitude is off the Earth.
    #[error("coordinate reference system: {0}")]
    Crs(String),
    /// A data-layer error, passed on unchanged.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Writing an output set or reading a `.npy` map failed, passed on unchanged.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    /// A georeferencing error, passed on unchanged: e.g. a `.prj`'s EPSG code missing from the
    /// EPSG table.
    #[error(transparent)]
    Georef(#[from] energymap_grid::Error),
    /// When an argument breaks a rule: an empty image or one too large for TIFF, a tile side
    /// that is not a positive multiple of 16, or a window outside the image.
    #[error("{0}")]
    Invalid(String),
}

/// A `Result` whose error defaults to this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn tiff(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        Self::Tiff {
            path: path.into(),
            message: energymap_data::one_line(&message.to_string()),
        }
    }
}
