//! The file formats' error type: every variant names the file, row or column at fault. What
//! the data layer refuses (an unknown robot, a bad class table) passes through as
//! [`Error::Data`].

use std::path::PathBuf;

/// Everything that can go wrong reading or writing an energymap file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading, writing, creating or renaming a file or folder failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder the operation was on.
        path: PathBuf,
        /// What the operating system reported.
        #[source]
        source: std::io::Error,
    },
    /// An image could not be decoded (or a PNG encoded): a corrupt file or an unknown format.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What the `image` crate reported.
        #[source]
        source: image::ImageError,
    },
    /// A `.npy` file is not a 2-D float32 or float64 array in C order, or its header declares
    /// more data than the file holds.
    #[error("{path}: {message}")]
    Npy {
        /// The `.npy` file.
        path: PathBuf,
        /// What is wrong with it, on one line.
        message: String,
    },
    #[error("{path}: image is {found:?} (width, height), smaller than the {tile}x{tile} tile")]
    /// An image (after any resampling) is smaller than the square crop or tile asked for.
    ImageTooSmall {
        /// The image file.
        path: PathBuf,
        /// Its size in pixels, (width, height).
        found: (usize, usize),
        /// The side of the crop or tile (px).
        tile: usize,
    },
    /// Resampling an image to the wanted ground sample distance would leave it no pixel.
    #[error(
        "{path}: resampling by {factor} (its ground sample distance over the wanted one) leaves no pixel"
    )]
    BadScale {
        /// The image file.
        path: PathBuf,
        /// The image's ground sample distance over the wanted one.
        factor: f64,
    },
    /// An image under a labelled folder's `images/` has no `masks/<stem>.png`.
    #[error("{image}: no mask of the same name in masks/")]
    MissingMask {
        /// The image without a mask.
        image: PathBuf,
    },
    /// A folder that cannot serve: an output folder that already holds files, an output path
    /// that is a folder, or an `images/` without images.
    #[error("{path}: {message}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A table or log lacks a column it needs (names are case-sensitive).
    #[error("{path}: column '{column}' is missing (columns present: {present})")]
    MissingColumn {
        /// The table file.
        path: PathBuf,
        /// The column wanted.
        column: String,
        /// The columns the file does have, quoted and comma-separated.
        present: String,
    },
    /// A row holds a value that cannot be used, such as an empty or non-numeric cell, more
    /// fields than the header, a pixel outside the image, a time that does not increase, or a
    /// log segment that did not move or gave energy back.
    #[error("{path}: row {row}: {message}")]
    BadRow {
        /// The table or log file.
        path: PathBuf,
        /// The row, 1-based, header excluded.
        row: usize,
        /// What is wrong with the row.
        message: String,
    },
    /// A table cannot be read, built or written as a whole (what polars reports), or a log is
    /// unusable as a whole: fewer than 2 samples, no movement, an implausible sample rate.
    #[error("{path}: {message}")]
    Table {
        /// The table or log file.
        path: PathBuf,
        /// What is wrong, on one line.
        message: String,
    },
    /// A refusal that no other variant describes: an argument out of range, an image index
    /// past the folder's end, two outputs of one command with the same name.
    #[error("{message}")]
    Invalid {
        /// The whole text of the error.
        message: String,
    },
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
