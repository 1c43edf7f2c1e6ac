//! The data layer's error type: every variant names the file, class, robot or value at
//! fault. Reading and writing files has its own, `energymap_formats::Error`.

use std::path::PathBuf;

/// Everything that can go wrong reading, generating or writing energymap data.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file at fault.
        path: PathBuf,
        /// What the operating system reported.
        #[source]
        source: std::io::Error,
    },
    /// A `classes.toml` does not parse, or lists a name or mask colour twice.
    #[error("{path}: invalid class table: {message}")]
    Classes {
        /// The `classes.toml` at fault.
        path: PathBuf,
        /// What is wrong, on one line (with line and column for a TOML syntax error).
        message: String,
    },
    /// A mask pixel has a colour that no class of the table has.
    #[error("{path}: pixel ({x}, {y}) has colour {rgb:?}, which classes.toml does not list")]
    UnknownMaskColour {
        /// The mask file.
        path: PathBuf,
        /// Column of the first such pixel (px from the left).
        x: usize,
        /// Row of the first such pixel (px from the top).
        y: usize,
        /// Its colour.
        rgb: [u8; 3],
    },
    /// Two rasters that must cover the same pixels (a mask and its image, measurements and
    /// their label map) differ in size.
    #[error("{what}: expected {expected:?} (width, height), found {found:?}")]
    SizeMismatch {
        /// The two things compared, e.g. "measurements vs label map".
        what: String,
        /// Size of the reference one, (width, height) in pixels.
        expected: (usize, usize),
        /// Size of the other, (width, height) in pixels.
        found: (usize, usize),
    },
    /// A robot name (a `--robot` argument) is no cost key of the class table, no built-in robot
    /// and no readable profile file.
    #[error(
        "unknown robot '{name}': not a built-in ({builtins}), a readable TOML file, or a cost key of the class table"
    )]
    UnknownRobot {
        /// The name as given.
        name: String,
        /// The built-in robots' names, comma-separated, for the message.
        builtins: String,
    },
    /// A robot profile TOML does not parse, or holds a negative or non-finite number.
    #[error("{path}: invalid robot profile: {message}")]
    RobotToml {
        /// The profile file.
        path: PathBuf,
        /// What is wrong, on one line.
        message: String,
    },
    /// A robot profile has no J/m for a traversable class that it is asked to cost, so its
    /// true energy map cannot be built.
    #[error("robot '{robot}' has no energy cost for traversable class '{class}'")]
    MissingCost {
        /// The robot's name.
        robot: String,
        /// The class without a cost.
        class: String,
    },
    /// A number that must be finite and non-negative (a cost, a noise level, a measured
    /// energy) is not; also a ground sample distance or measured length that is not positive.
    #[error("{what} must be a finite, non-negative number, got {value}")]
    InvalidValue {
        /// What the number is, e.g. "robot 'husky' noise_std".
        what: String,
        /// The offending value.
        value: f64,
    },
    /// Ground truth under [`Unmeasured::Error`](crate::truth::Unmeasured::Error) met a
    /// traversable class in the image that no measurement covers, so it has no E/L.
    #[error(
        "class '{class}' occurs on traversable pixels but has no measurement, so its energy is unknown"
    )]
    UnmeasuredClass {
        /// The class's name.
        class: String,
    },
    /// Any other invalid input or setting (a pixel outside the image, a class table with no
    /// class, a transect leaving the map); the message says which.
    #[error("{message}")]
    Invalid {
        /// The whole message, on one line.
        message: String,
    },
}

/// The data layer's result, with [`Error`] unless another is named.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Io`] naming `path`, for `map_err`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// An [`Error::Invalid`] whose whole text is `message`.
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
