//! A rosbag2 recording: a folder (metadata.yaml beside one or more split files) or one storage
//! file, MCAP or sqlite3, read message by message in recorded order.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use crate::error::{Result, RosError};

/// The storage plugin a recording was written with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// MCAP (`.mcap`), rosbag2's default since Iron; zstd and lz4 chunks are read as they are.
    Mcap,
    /// sqlite3 (`.db3`), the default before Iron.
    Sqlite3,
}

impl Storage {
    /// The storage identifier as `metadata.yaml` and `ros2 bag record -s` spell it.
    pub fn name(self) -> &'static str {
        match self {
            Storage::Mcap => "mcap",
            Storage::Sqlite3 => "sqlite3",
        }
    }
}

/// A recording opened for reading: its storage files, in order.
#[derive(Debug, Clone)]
pub struct Recording {
    path: PathBuf,
    storage: Storage,
    files: Vec<PathBuf>,
}

/// A topic as the recording declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// The topic's name as recorded, e.g. `/battery_state`.
    pub name: String,
    /// The ROS 2 type name, e.g. `sensor_msgs/msg/BatteryState`.
    pub type_name: String,
    /// The serialisation, `cdr` for every ROS 2 recording.
    pub encoding: String,
    /// Messages recorded on it.
    pub count: u64,
    /// Receive times (the bag's own clock) of the first and last message (ns).
    pub first_ns: Option<i64>,
    /// Receive time of the last message (ns, the bag's clock); `None` when there is none.
    pub last_ns: Option<i64>,
}

impl TopicInfo {
    /// A topic before any of its messages is counted.
    fn unseen(name: String, type_name: String, encoding: String) -> Self {
        Self {
            name,
            type_name,
            encoding,
            count: 0,
            first_ns: None,
            last_ns: None,
        }
    }
}

/// What `ros2 bag info` tells: storage, files, size, span and topics.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    /// The folder or file the recording was opened from.
    pub path: PathBuf,
    /// The storage its files are in.
    pub storage: Storage,
    /// Its storage files, in split order.
    pub files: Vec<PathBuf>,
    /// Those files' total size in bytes.
    pub bytes: u64,
    /// Messages on all topics.
    pub messages: u64,
    /// The earliest receive time (ns, the bag's clock); `None` for an empty recording.
    pub start_ns: Option<i64>,
    /// The latest receive time (ns, the bag's clock); `None` for an empty recording.
    pub end_ns: Option<i64>,
    /// In the order the recording declares them.
    pub topics: Vec<TopicInfo>,
}

/// One recorded message: its topic, its receive time (ns) and its serialised bytes.
pub struct Message<'a> {
    /// The topic's name.
    pub topic: &'a str,
    /// The ROS 2 type name; empty for an MCAP channel without a schema.
    pub type_name: &'a str,
    /// The serialisation, `cdr` for every ROS 2 recording.
    pub encoding: &'a str,
    /// When the bag received it (ns, the bag's clock), not the header stamp inside `data`.
    pub log_time_ns: i64,
    /// The serialised message: for CDR, the 4-byte encapsulation header then the fields.
    pub data: &'a [u8],
}

impl Recording {
    /// Opens a recording folder or a single `.mcap` or `.db3` file.
    pub fn open(path: &Path) -> Result<Self> {
        let not_a_bag = |message: String| RosError::NotABag {
            path: path.to_path_buf(),
            message,
        };
        let meta = std::fs::metadata(path).map_err(|source| RosError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let files = if meta.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|source| RosError::Io {
                    path: path.to_path_buf(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| (p.is_file() && storage_of(p).is_some()) || compressed(p))
                .collect();
            files.sort_by_key(|p| split_index(p));
            files
        } else {
            vec![path.to_path_buf()]
        };
        if let Some(f) = files.iter().find(|p| compressed(p)) {
            return Err(not_a_bag(format!(
                "{} is compressed as a whole file; run `ros2 bag decompress` (or record with \
                 MCAP chunk compression, which is read as it is)",
                f.display()
            )));
        }
        let kinds: Vec<Storage> = files.iter().filter_map(|p| storage_of(p)).collect();
        let Some(&storage) = kinds.first() else {
            return Err(not_a_bag(if meta.is_dir() {
                "the folder holds no .mcap or .db3 file".into()
            } else {
                "a recording is a .mcap or .db3 file, or the folder holding them".into()
            }));
        };
        if kinds.len() != files.len() || kinds.iter().any(|&k| k != storage) {
            return Err(not_a_bag(
                "the folder mixes .mcap and .db3 files; give one of them".into(),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            storage,
            files,
        })
    }

    /// The folder or file it was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The storage its files are in (one for all of them).
    pub fn storage(&self) -> Storage {
        self.storage
    }

    /// Its storage files in split order (`<bag>_<n>` by n), or the one file given.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Reads the whole recording once: every topic with its count and receive-time span.
    pub fn info(&self) -> Result<BagInfo> {
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        for (name, type_name, encoding) in self.declared_topics()? {
            index.insert(name.clone(), topics.len());
            topics.push(TopicInfo::unseen(name, type_name, encoding));
        }
        self.for_each(|m| -> Result<()> {
            let k = match index.get(m.topic) {
                Some(&k) => k,
                None => {
                    index.insert(m.topic.to_string(), topics.len());
                    let t =
                        TopicInfo::unseen(m.topic.into(), m.type_name.into(), m.encoding.into());
                    topics.push(t);
                    topics.len() - 1
                }
            };
            let t = &mut topics[k];
            t.count += 1;
            t.first_ns = Some(t.first_ns.map_or(m.log_time_ns, |f| f.min(m.log_time_ns)));
            t.last_ns = Some(t.last_ns.map_or(m.log_time_ns, |l| l.max(m.log_time_ns)));
            Ok(())
        })?;
        let bytes = self
            .files
            .iter()
            .filter_map(|f| std::fs::metadata(f).ok())
            .map(|m| m.len())
            .sum();
        Ok(BagInfo {
            path: self.path.clone(),
            storage: self.storage,
            files: self.files.clone(),
            bytes,
            messages: topics.iter().map(|t| t.count).sum(),
            start_ns: topics.iter().filter_map(|t| t.first_ns).min(),
            end_ns: topics.iter().filter_map(|t| t.last_ns).max(),
            topics,
        })
    }

    /// Calls `f` on every message, file by file in recorded order, stopping at its first error.
    pub fn for_each<E: From<RosError>>(
        &self,
        mut f: impl FnMut(Message<'_>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        for file in &self.files {
            match self.storage {
                Storage::Mcap => for_each_mcap(file, &mut f)?,
                Storage::Sqlite3 => for_each_sqlite(file, &mut f)?,
            }
        }
        Ok(())
    }

    /// The topics the files declare up front (sqlite3's topic table; MCAP declares its channels
    /// as it goes, so they are found while reading).
    fn declared_topics(&self) -> Result<Vec<(String, String, String)>> {
        let mut out: Vec<(String, String, String)> = Vec::new();
        if self.storage == Storage::Sqlite3 {
            for file in &self.files {
                for t in sqlite_topics(&open_sqlite(file)?, file)?.into_values() {
                    if !out.iter().any(|o| o.0 == t.0) {
                        out.push(t);
                    }
                }
            }
            out.sort();
        }
        Ok(out)
    }
}

fn storage_of(p: &Path) -> Option<Storage> {
    match p.extension()?.to_str()? {
        "mcap" => Some(Storage::Mcap),
        "db3" => Some(Storage::Sqlite3),
        _ => None,
    }
}

fn compressed(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    [".mcap.zstd", ".db3.zstd", ".mcap.lz4", ".db3.lz4"]
        .iter()
        .any(|s| name.ends_with(s))
}

/// rosbag2 names split files `<bag>_<n>.<ext>`: order by that n, then by name.
fn split_index(p: &Path) -> (u64, String) {
    let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let n = stem
        .rsplit('_')
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (n, stem.to_string())
}

/// The longest MCAP record read (bytes): far above any chunk a recorder writes (rosbag2's
/// default is 768 KiB) and any message of the types read here.
const MAX_RECORD: usize = 256 << 20;

fn for_each_mcap<E: From<RosError>>(
    path: &Path,
    f: &mut impl FnMut(Message<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let file = File::open(path).map_err(|source| RosError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mcap_error = |e: mcap::McapError| RosError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    // A damaged length field must not become an allocation of gigabytes: no record (nor any
    // chunk, compressed or not) beyond MAX_RECORD, and chunks checked against their CRC before
    // any message of theirs is read.
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD)
        .with_prevalidate_chunk_crcs(true);
    let source = BufReader::with_capacity(1 << 16, file);
    for message in mcap::io::MessageReader::new_with_options(source, options) {
        let m = message.map_err(mcap_error)?;
        let type_name = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let log_time_ns = i64::try_from(m.log_time).unwrap_or(i64::MAX);
        f(Message {
            topic: &m.channel.topic,
            type_name,
            encoding: &m.channel.message_encoding,
            log_time_ns,
            data: &m.data,
        })?;
    }
    Ok(())
}

fn open_sqlite(path: &Path) -> Result<Connection> {
    Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sqlite_error(path, e))
}

fn sqlite_error(path: &Path, e: rusqlite::Error) -> RosError {
    RosError::Sqlite {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The `topics` table: id -> (name, type, serialisation format).
fn sqlite_topics(db: &Connection, path: &Path) -> Result<HashMap<i64, (String, String, String)>> {
    let mut stmt = db
        .prepare("SELECT id, name, type, serialization_format FROM topics")
        .map_err(|e| sqlite_error(path, e))?;
    let rows = stmt
        .query_map([], |r| Ok((r.get(0)?, (r.get(1)?, r.get(2)?, r.get(3)?))))
        .map_err(|e| sqlite_error(path, e))?;
    rows.collect::<rusqlite::Result<_>>()
        .map_err(|e| sqlite_error(path, e))
}

fn for_each_sqlite<E: From<RosError>>(
    path: &Path,
    f: &mut impl FnMut(Message<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let db = open_sqlite(path)?;
    let topics = sqlite_topics(&db, path)?;
    // rosbag2 indexes the timestamp, so rows stream in order (ties by row id) without a sort.
    let mut stmt = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp")
        .map_err(|e| sqlite_error(path, e))?;
    let mut rows = stmt.query([]).map_err(|e| sqlite_error(path, e))?;
    while let Some(row) = rows.next().map_err(|e| sqlite_error(path, e))? {
        let topic_id: i64 = row.get(0).map_err(|e| sqlite_error(path, e))?;
        let log_time_ns: i64 = row.get(1).map_err(|e| sqlite_error(path, e))?;
        let data = row
            .get_ref(2)
            .and_then(|v| v.as_blob().map_err(rusqlite::Error::from))
            .map_err(|e| sqlite_error(path, e))?;
        let Some((topic, type_name, encoding)) = topics.get(&topic_id) else {
            return Err(RosError::Sqlite {
                path: path.to_path_buf(),
                message: format!(
                    "a message names topic id {topic_id}, which the topics table lacks"
                ),
            }
            .into());
        };
        f(Message {
            topic,
            type_name,
            encoding,
            log_time_ns,
            data,
        })?;
    }
    Ok(())
}
