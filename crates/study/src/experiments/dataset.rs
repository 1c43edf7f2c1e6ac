//! The synthetic dataset, written once per configuration.

use std::path::Path;

use anyhow::Result;
use energymap_synthetic::{DatasetConfig, SplitSummary, write_dataset};

/// Writes the synthetic dataset unless one with the same configuration is already there.
pub(crate) fn dataset_stage(
    dir: &Path,
    config: &DatasetConfig,
    force: bool,
) -> Result<Vec<SplitSummary>> {
    let manifest = dir.join("dataset.json");
    if !force && let Ok(text) = std::fs::read_to_string(&manifest) {
        let old: serde_json::Value = serde_json::from_str(&text)?;
        // Compared as written: f32 fields read back from text differ from a direct conversion.
        let now: serde_json::Value = serde_json::from_str(&serde_json::to_string(config)?)?;
        if old["config"] == now {
            println!("[dataset] unchanged, kept {}", dir.display());
            return Ok(serde_json::from_value(old["splits"].clone())?);
        }
    }
    let total = config.total();
    let summaries = write_dataset(dir, config, |done, _| {
        if done % 10 == 0 || done == total {
            println!("[dataset] {done}/{total} images");
        }
    })?;
    Ok(summaries)
}
