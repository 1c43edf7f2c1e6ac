//! Output names every writing subcommand checks the same way.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use energymap_formats::io::OutputSet;

/// The PNG written beside `--out`, checked with it before any work: they must be two files
/// (a `--out` ending in .png would be overwritten by its own picture), neither a folder.
pub fn picture_beside(out: &Path, what: &str) -> Result<PathBuf> {
    let png = out.with_extension("png");
    if png == out {
        bail!(
            "--out {}: the {what} would be overwritten by its PNG picture; give it another extension",
            out.display()
        );
    }
    OutputSet::check(&[out, &png])?;
    Ok(png)
}

pub fn path_json(p: &Path) -> serde_json::Value {
    p.display().to_string().into()
}
