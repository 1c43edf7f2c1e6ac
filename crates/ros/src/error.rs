//! One error type for everything a recording or a Nav2 export can get wrong.

use std::path::PathBuf;

/// What went wrong, naming the file, topic or message.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// When a recording's file or folder cannot be opened or listed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// When [`Recording::open`](crate::Recording::open) is given no `.mcap` or `.db3` file, a
    /// folder mixing the two, or a split compressed as a whole file.
    #[error("{path}: not a rosbag2 recording: {message}")]
    NotABag {
        /// The path given to open.
        path: PathBuf,
        /// What is wrong, and what to do about it.
        message: String,
    },
    /// When an MCAP file does not parse: cut short, a chunk failing its CRC, or a record
    /// beyond the 256 MiB limit (a damaged length field).
    #[error("{path}: corrupt or truncated MCAP: {message}")]
    Mcap {
        /// The `.mcap` file.
        path: PathBuf,
        /// The MCAP reader's error.
        message: String,
    },
    /// When a `.db3` file cannot be opened or queried as rosbag2's schema, or a message names a
    /// topic id its `topics` table lacks.
    #[error("{path}: unreadable sqlite3 recording: {message}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// sqlite's error, or the missing topic id.
        message: String,
    },
    /// When a message on a chosen topic does not decode as the CDR of its type.
    #[error("{path}: topic {topic}: message {index}: {message}")]
    BadMessage {
        /// The recording.
        path: PathBuf,
        /// The topic's name.
        topic: String,
        /// 1-based number of the message on its topic.
        index: usize,
        /// The type and the [`CdrError`](crate::cdr::CdrError).
        message: String,
    },
    /// When a topic cannot be read for a drive: its type does not fit the role it was named
    /// for, its messages are not CDR, or none was recorded.
    #[error("{path}: topic {topic}: {message}")]
    Topic {
        /// The recording.
        path: PathBuf,
        /// The topic's name.
        topic: String,
        /// What is wrong with it.
        message: String,
    },
    /// When no topic is chosen: the one named does not exist, none has a fitting type, or
    /// several do and none was named.
    #[error("{path}: {message}")]
    NoTopic {
        /// The recording.
        path: PathBuf,
        /// Which case, with the topics the recording has (or the candidates).
        message: String,
    },
    /// When a topic's header stamps do not strictly increase (the clock jumped back or reset,
    /// or a stamp repeated): the stamp join needs each topic in stamp order.
    #[error(
        "{path}: topic {topic}: message {index}: header stamp {from_s:.9} s -> {to_s:.9} s, not \
         forward (the clock jumped backwards or repeated a stamp); a clock reset splits the \
         drive: record or cut it as two bags"
    )]
    ClockBackwards {
        /// The recording.
        path: PathBuf,
        /// The topic's name.
        topic: String,
        /// 1-based number of the offending message on its topic.
        index: usize,
        /// The previous message's header stamp (s, the sender's clock).
        from_s: f64,
        /// This message's header stamp (s), not after `from_s`.
        to_s: f64,
    },
    /// When a Nav2 map or path cannot be made: as many values as cells, each a finite
    /// non-negative J/m (or NaN, or blocked by the threshold), a positive resolution and top
    /// cost are required; or the MCAP writer failed.
    #[error("{what}: {message}")]
    Export {
        /// What was being made (`Nav2 map`, `path MCAP`).
        what: String,
        /// Why it failed.
        message: String,
    },
}

/// Result of this crate's functions, with [`RosError`].
pub type Result<T> = std::result::Result<T, RosError>;
