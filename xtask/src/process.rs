//! Running the project's binary and other programs for the benches.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The built `energymap` beside this xtask (same profile, same target folder), built first.
pub(crate) fn energymap_binary(root: &Path) -> Result<PathBuf> {
    let status = Command::new(env!("CARGO"))
        .args(["build", "-q", "-p", "energymap-cli"])
        .current_dir(root)
        .status()?;
    if !status.success() {
        bail!("cargo build -p energymap-cli failed");
    }
    let exe = std::env::current_exe()?;
    Ok(exe.with_file_name("energymap"))
}

/// Wall seconds and peak resident memory (MiB) of one run, by GNU time.
pub(crate) fn timed(bin: &Path, args: &[&str]) -> Result<(f64, f64)> {
    let out = Command::new("/usr/bin/time")
        .args(["-f", "TIME %e %M"])
        .arg(bin)
        .args(args)
        .output()
        .context("/usr/bin/time (Debian's time package)")?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        bail!("energymap {}: {stderr}", args.join(" "));
    }
    let line = stderr
        .lines()
        .rfind(|l| l.starts_with("TIME "))
        .context("no figures from /usr/bin/time")?;
    let v: Vec<f64> = line[5..]
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect();
    Ok((v[0], v[1] / 1024.0))
}

/// Runs `cmd`, failing with its name unless it succeeds.
pub(crate) fn status(cmd: &mut Command) -> Result<()> {
    let s = cmd
        .status()
        .with_context(|| format!("running {:?}", cmd.get_program()))?;
    if !s.success() {
        bail!("{:?} failed ({s})", cmd.get_program());
    }
    Ok(())
}

/// The cargo target folder the build uses: `CARGO_TARGET_DIR`, else `target` in the checkout.
pub(crate) fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
}
