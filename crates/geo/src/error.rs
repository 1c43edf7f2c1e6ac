//! The geo crate's error type: every variant names the file or value at fault.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Tiff { path: PathBuf, message: String },
    #[error("{path}: cannot decode image: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: invalid world file: {message}")]
    WorldFile { path: PathBuf, message: String },
    #[error(
        "{path}: {what} needs {needed_mib} MiB at once, over the memory cap of {cap_mib} MiB; \
         {hint}"
    )]
    OverMemoryCap {
        path: PathBuf,
        what: String,
        needed_mib: u64,
        cap_mib: u64,
        hint: String,
    },
    #[error("coordinate reference system: {0}")]
    Crs(String),
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    #[error(transparent)]
    Georef(#[from] energymap_grid::Error),
    #[error("{0}")]
    Invalid(String),
}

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
