//! The data layer's error type: every variant names the file, class, robot or value at
//! fault. Reading and writing files has its own, `energymap_formats::Error`.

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
