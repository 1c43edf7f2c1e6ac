//! Checkpoints, the one place they are written, found and read: burnpack weights
//! (`model.bpk`) with a JSON description beside them (`model.bpk.json`: architecture, step,
//! checksums), and the optimiser state of a training run (`optimizer.bpk`). A save replaces
//! the previous checkpoint only once the new one is whole.

use std::path::{Path, PathBuf};

use burn::store::{BurnpackStore, ModuleSnapshot};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use energymap_eval::Calibration;

use crate::config::{Backbone, UNetConfig};
use crate::error::{ModelError, Result};
use crate::net::EnergyNet;
use crate::unet::UNet;

/// The network's weights file in a run folder.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// A training run's optimiser state, beside the weights.
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";

/// The weights of the checkpoint `path` names: [`WEIGHTS_FILE`] inside a folder, or the
/// path itself.
pub fn weights_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join(WEIGHTS_FILE)
    } else {
        path.to_path_buf()
    }
}

/// Whether the folder `dir` holds a checkpoint, whole or from a save cut short: what a new
/// training run must not overwrite and `--resume` continues.
pub fn has_checkpoint(dir: &Path) -> bool {
    let weights = dir.join(WEIGHTS_FILE);
    weights.is_file() || checkpoint_exists(&weights)
}

/// What a checkpoint's JSON file holds beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Always "energymap-unet".
    pub format: String,
    /// The architecture the weights are loaded into.
    pub config: UNetConfig,
    /// Optimiser steps taken when it was written.
    pub step: u64,
    /// Free-form training details (data, robot, metrics).
    #[serde(default)]
    pub notes: serde_json::Value,
    /// CRC-32 of the weights file this description belongs to, and of the optimiser state
    /// saved with it: the files of one checkpoint are found by these after an interrupted save.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_crc32: Option<u32>,
    /// CRC-32 of `optimizer.bpk` saved with these weights; `None` when none was saved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer_crc32: Option<u32>,
    /// How far these weights' uncertainty can be trusted, fitted on labelled images after
    /// training (`energymap calibrate`); any new save of the weights drops it, since new
    /// weights need a new calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

const FORMAT: &str = "energymap-unet";

impl CheckpointMeta {
    /// The ground sample distance (m/px) the weights were trained at, where the notes record
    /// it (`train` writes it, `finetune` carries it over under `run`).
    pub fn gsd_m(&self) -> Option<f64> {
        let notes = &self.notes;
        [&notes["gsd_m"], &notes["run"]["gsd_m"]]
            .into_iter()
            .find_map(|v| v.as_f64())
            .filter(|g| g.is_finite() && *g > 0.0)
    }
}

impl EnergyNet {
    /// Writes `path` (burnpack weights) and `path.json` (architecture and step) as one
    /// checkpoint: see [`write_checkpoint`].
    pub fn save(&self, path: &Path, step: u64, notes: serde_json::Value) -> Result<()> {
        write_checkpoint(path, &self.to_bytes(path)?, step, &self.config, notes, None)
    }

    /// The burnpack bytes of the weights (`path` only names them in errors).
    pub(crate) fn to_bytes(&self, path: &Path) -> Result<Vec<u8>> {
        let mut store = BurnpackStore::from_bytes(None).metadata(
            "energymap_config",
            serde_json::to_string(&self.config).unwrap_or_default(),
        );
        self.net
            .save_into(&mut store)
            .map_err(|e| checkpoint_error(path, e.to_string()))?;
        Ok(store
            .get_bytes()
            .map_err(|e| checkpoint_error(path, e.to_string()))?
            .to_vec())
    }

    /// Loads a checkpoint written by [`save`](Self::save). With `expected`, a checkpoint of
    /// another architecture or fusion is an error rather than a silently different network.
    pub fn load(
        path: &Path,
        expected: Option<&UNetConfig>,
        device: &Device,
    ) -> Result<(Self, CheckpointMeta)> {
        Self::load_set(path, resolve_checkpoint(path, None)?, expected, device)
    }

    /// Loads the files of one resolved checkpoint (`path` names it in errors).
    pub(crate) fn load_set(
        path: &Path,
        set: CheckpointSet,
        expected: Option<&UNetConfig>,
        device: &Device,
    ) -> Result<(Self, CheckpointMeta)> {
        let meta = set.meta;
        if let Some(want) = expected
            && want != &meta.config
        {
            return Err(ModelError::ArchitectureMismatch {
                path: path.to_path_buf(),
                found: describe(&meta.config),
                expected: describe(want),
            });
        }
        let mut net = UNet::new(&meta.config, device);
        let mut store = BurnpackStore::from_file(&set.weights)
            .auto_extension(false)
            .allow_partial(false)
            .validate(true);
        let applied = net
            .load_from(&mut store)
            .map_err(|e| checkpoint_error(path, format!("cannot read the weights ({e})")))?;
        if !applied.missing.is_empty() || !applied.errors.is_empty() || !applied.unused.is_empty() {
            return Err(ModelError::ArchitectureMismatch {
                path: path.to_path_buf(),
                found: format!(
                    "weights that do not fit the architecture its JSON names ({} missing, {} unused, {} mismatched tensors)",
                    applied.missing.len(),
                    applied.unused.len(),
                    applied.errors.len()
                ),
                expected: describe(&meta.config),
            });
        }
        Ok((
            Self {
                config: meta.config.clone(),
                net,
            },
            meta,
        ))
    }
}

/// Reads the JSON beside a checkpoint.
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    Ok(resolve_checkpoint(path, None)?.meta)
}

/// Stores `calibration` in the checkpoint at `path` (its JSON rewritten atomically, the
/// weights untouched). The JSON written is the one the weights were found by, so a checkpoint
/// whose save was cut short is completed rather than mixed.
pub fn set_calibration(path: &Path, calibration: Calibration) -> Result<()> {
    let set = resolve_checkpoint(path, None)?;
    let meta = CheckpointMeta {
        calibration: Some(calibration),
        ..set.meta
    };
    let json =
        serde_json::to_string_pretty(&meta).map_err(|e| checkpoint_error(path, e.to_string()))?;
    energymap_formats::io::write_text(&set.json, &json)?;
    Ok(())
}

/// The files of one complete checkpoint, found by [`resolve_checkpoint`].
#[derive(Debug, Clone)]
pub(crate) struct CheckpointSet {
    pub meta: CheckpointMeta,
    pub json: PathBuf,
    pub weights: PathBuf,
    pub optimizer: Option<PathBuf>,
}

/// Writes one checkpoint: the optimiser state (when given), the weights at `path`, and last
/// the JSON at `path.json`, which names both by checksum. The previous complete checkpoint
/// moves to `.prev` names first and stays there until this one is whole, so a save cut short
/// at any point leaves one complete checkpoint that [`resolve_checkpoint`] finds.
pub(crate) fn write_checkpoint(
    path: &Path,
    weights: &[u8],
    step: u64,
    config: &UNetConfig,
    notes: serde_json::Value,
    optimizer: Option<(&Path, &[u8])>,
) -> Result<()> {
    let meta = CheckpointMeta {
        format: FORMAT.into(),
        config: config.clone(),
        step,
        notes,
        weights_crc32: Some(crc32fast::hash(weights)),
        optimizer_crc32: optimizer.map(|(_, b)| crc32fast::hash(b)),
        calibration: None,
    };
    let json =
        serde_json::to_string_pretty(&meta).map_err(|e| checkpoint_error(path, e.to_string()))?;
    if let Ok(old) = resolve_checkpoint(path, optimizer.map(|(p, _)| p)) {
        let current = [
            Some(meta_path(path)),
            Some(path.to_path_buf()),
            optimizer.map(|(p, _)| p.to_path_buf()),
        ];
        for file in [Some(old.json), Some(old.weights), old.optimizer]
            .into_iter()
            .flatten()
            .filter(|f| current.iter().flatten().any(|c| c == f))
        {
            std::fs::rename(&file, prev_path(&file)).map_err(|e| {
                checkpoint_error(path, format!("keeping the previous checkpoint: {e}"))
            })?;
        }
    }
    if let Some((p, bytes)) = optimizer {
        energymap_formats::io::write_bytes(p, bytes)?;
    }
    energymap_formats::io::write_bytes(path, weights)?;
    energymap_formats::io::write_text(&meta_path(path), &json)?;
    Ok(())
}

/// The complete checkpoint at `path`: its JSON (`path.json`, else `path.json.prev`) with the
/// weights (and, when `optimizer` names a file, the optimiser state) whose checksums it names,
/// each under its own name or its `.prev` name. A checkpoint written before checksums existed
/// is taken as it stands.
pub(crate) fn resolve_checkpoint(path: &Path, optimizer: Option<&Path>) -> Result<CheckpointSet> {
    let mut first_error = None;
    for json in [meta_path(path), prev_path(&meta_path(path))] {
        if !json.is_file() {
            continue;
        }
        let meta = match read_meta_file(&json) {
            Ok(m) => m,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        let from_prev = json != meta_path(path);
        let find = |file: &Path, crc: Option<u32>| -> Option<PathBuf> {
            match crc {
                // Written before checksums: the file beside the JSON, under the same naming.
                None => {
                    let f = if from_prev {
                        prev_path(file)
                    } else {
                        file.to_path_buf()
                    };
                    f.is_file().then_some(f)
                }
                Some(crc) => [file.to_path_buf(), prev_path(file)]
                    .into_iter()
                    .find(|f| std::fs::read(f).is_ok_and(|bytes| crc32fast::hash(&bytes) == crc)),
            }
        };
        let Some(weights) = find(path, meta.weights_crc32) else {
            first_error.get_or_insert(checkpoint_error(
                path,
                format!(
                    "no weights file matches {} (a save was interrupted, or the file was replaced)",
                    json.display()
                ),
            ));
            continue;
        };
        let optimizer = match optimizer {
            Some(o) if meta.optimizer_crc32.is_some() || o.is_file() => {
                match find(o, meta.optimizer_crc32) {
                    Some(f) => Some(f),
                    None => {
                        first_error.get_or_insert(checkpoint_error(
                            o,
                            format!(
                                "does not match {} (a save was interrupted?)",
                                json.display()
                            ),
                        ));
                        continue;
                    }
                }
            }
            _ => None,
        };
        if json != meta_path(path) || weights != path {
            tracing::warn!(
                "{}: the last save did not finish; using the previous checkpoint (step {})",
                path.display(),
                meta.step
            );
        }
        return Ok(CheckpointSet {
            meta,
            json,
            weights,
            optimizer,
        });
    }
    Err(first_error.unwrap_or_else(|| {
        checkpoint_error(
            path,
            format!("cannot read {}: not found", meta_path(path).display()),
        )
    }))
}

/// Whether `path` (weights) has a complete checkpoint, under its own or its `.prev` names: a
/// save cut short after moving the old one aside leaves no `model.bpk` but a whole `.prev` set.
pub fn checkpoint_exists(path: &Path) -> bool {
    resolve_checkpoint(path, None).is_ok()
}

/// `x` -> `x.prev`.
fn prev_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".prev");
    PathBuf::from(s)
}

fn read_meta_file(mp: &Path) -> Result<CheckpointMeta> {
    let path = mp.with_extension("");
    let path = path.as_path();
    let text = std::fs::read_to_string(mp)
        .map_err(|e| checkpoint_error(path, format!("cannot read {}: {e}", mp.display())))?;
    let meta: CheckpointMeta = serde_json::from_str(&text).map_err(|e| {
        checkpoint_error(
            path,
            format!("{} is not a checkpoint description: {e}", mp.display()),
        )
    })?;
    meta.config.validate().map_err(|e| {
        checkpoint_error(
            path,
            format!("{} describes an invalid network: {e}", mp.display()),
        )
    })?;
    if meta.format != FORMAT {
        return Err(checkpoint_error(
            path,
            format!("format is {:?}, expected {FORMAT:?}", meta.format),
        ));
    }
    Ok(meta)
}

/// `model.bpk` -> `model.bpk.json`.
pub fn meta_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

fn describe(c: &UNetConfig) -> String {
    let fusion = match c.fusion {
        crate::config::Fusion::Early => "an early",
        crate::config::Fusion::Late => "a late",
    };
    let head = match c.head {
        crate::config::Head::Direct => "",
        crate::config::Head::Pooled => ", pooled head",
        crate::config::Head::PooledHard => ", pooled head (most likely segment)",
    };
    let encoder = match c.encoder {
        Backbone::Scratch => "",
        Backbone::EfficientNetLite0 => ", EfficientNet-Lite0 encoder",
    };
    format!(
        "{fusion}-fusion U-Net (base width {}, depth {}{head}{encoder})",
        c.base_width, c.depth
    )
}

fn checkpoint_error(path: &Path, reason: String) -> ModelError {
    ModelError::Checkpoint {
        path: path.to_path_buf(),
        reason,
    }
}
