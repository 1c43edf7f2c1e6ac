//! The data layer's error type (also the formats' and the synthesis'): every variant names
//! the file, row, column or value at fault.

use std::path::PathBuf;

/// Everything that can go wrong reading, generating or writing energymap data.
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
    Tiff { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Npy { path: PathBuf, message: String },
    #[error("{path}: invalid class table: {message}")]
    Classes { path: PathBuf, message: String },
    #[error("{path}: pixel ({x}, {y}) has colour {rgb:?}, which classes.toml does not list")]
    UnknownMaskColour {
        path: PathBuf,
        x: usize,
        y: usize,
        rgb: [u8; 3],
    },
    #[error("{what}: expected {expected:?} (width, height), found {found:?}")]
    SizeMismatch {
        what: String,
        expected: (usize, usize),
        found: (usize, usize),
    },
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
    #[error(
        "unknown robot '{name}': not a built-in ({builtins}), a readable TOML file, or a cost key of the class table"
    )]
    UnknownRobot { name: String, builtins: String },
    #[error("{path}: invalid robot profile: {message}")]
    RobotToml { path: PathBuf, message: String },
    #[error("robot '{robot}' has no energy cost for traversable class '{class}'")]
    MissingCost { robot: String, class: String },
    #[error("{what} must be a finite, non-negative number, got {value}")]
    InvalidValue { what: String, value: f64 },
    #[error(
        "class '{class}' occurs on traversable pixels but has no measurement, so its energy is unknown"
    )]
    UnmeasuredClass { class: String },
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
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid {
            message: message.into(),
        }
    }
}

/// A library's multi-line message as one line: its lines joined, blank ones and hints dropped.
pub fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("Hint:") && !l.starts_with("hint:"))
        .collect::<Vec<_>>()
        .join("; ")
}
