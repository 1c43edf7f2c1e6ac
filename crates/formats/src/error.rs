//! The file formats' error type: every variant names the file, row or column at fault. What
//! the data layer refuses (an unknown robot, a bad class table) passes through as
//! [`Error::Data`].

use std::path::PathBuf;

/// Everything that can go wrong reading or writing an energymap file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot decode image: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: {message}")]
    Npy { path: PathBuf, message: String },
    #[error("{path}: image is {found:?} (width, height), smaller than the {tile}x{tile} tile")]
    ImageTooSmall {
        path: PathBuf,
        found: (usize, usize),
        tile: usize,
    },
    #[error(
        "{path}: resampling by {factor} (its ground sample distance over the wanted one) leaves no pixel"
    )]
    BadScale { path: PathBuf, factor: f64 },
    #[error("{image}: no mask of the same name in masks/")]
    MissingMask { image: PathBuf },
    #[error("{path}: {message}")]
    Folder { path: PathBuf, message: String },
    #[error("{path}: column '{column}' is missing (columns present: {present})")]
    MissingColumn {
        path: PathBuf,
        column: String,
        present: String,
    },
    #[error("{path}: row {row}: {message}")]
    BadRow {
        path: PathBuf,
        row: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Table { path: PathBuf, message: String },
    #[error("{message}")]
    Invalid { message: String },
    /// A value the data layer refuses, met while reading a file.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
}

/// The formats' result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O failure on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// A refusal that no other variant describes.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid {
            message: message.into(),
        }
    }
}
