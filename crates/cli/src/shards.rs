//! The manifest of a map piece: what `predict --shard` writes beside each piece and
//! `mosaic` checks before joining them.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// What a piece is: written beside it by `predict --shard`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub shard: usize,
    pub of: usize,
    /// Rows [start, end) of the whole map.
    pub rows: (usize, usize),
    /// The whole map's size.
    pub width: usize,
    pub height: usize,
    /// The orthophoto the map is of.
    pub image: String,
}

/// The manifest beside a piece: `<stem>.shard.json`.
pub fn manifest_of(piece: &Path) -> PathBuf {
    piece.with_extension("shard.json")
}
