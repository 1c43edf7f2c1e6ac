//! One error type for everything a recording or a Nav2 export can get wrong.

use std::path::PathBuf;

/// What went wrong, naming the file, topic or message.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a rosbag2 recording: {message}")]
    NotABag { path: PathBuf, message: String },
    #[error("{path}: corrupt or truncated MCAP: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("{path}: unreadable sqlite3 recording: {message}")]
    Sqlite { path: PathBuf, message: String },
    #[error("{path}: topic {topic}: message {index}: {message}")]
    BadMessage {
        path: PathBuf,
        topic: String,
        index: usize,
        message: String,
    },
    #[error("{path}: topic {topic}: {message}")]
    Topic {
        path: PathBuf,
        topic: String,
        message: String,
    },
    #[error("{path}: {message}")]
    NoTopic { path: PathBuf, message: String },
    #[error(
        "{path}: topic {topic}: message {index}: header stamp {from_s:.9} s -> {to_s:.9} s, not \
         forward (the clock jumped backwards or repeated a stamp); a clock reset splits the \
         drive: record or cut it as two bags"
    )]
    ClockBackwards {
        path: PathBuf,
        topic: String,
        index: usize,
        from_s: f64,
        to_s: f64,
    },
    #[error("{what}: {message}")]
    Export { what: String, message: String },
}

pub type Result<T> = std::result::Result<T, RosError>;
