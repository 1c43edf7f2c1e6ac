//! `cargo xtask vendor`: the patched copy of burn-flex under `vendor/burn-flex` is the
//! crates.io release plus the patch series `vendor/patches/NNNN-*.patch`, and nothing else.
//!
//! `vendor` rebuilds the copy from the release (downloaded once, checked against its pinned
//! SHA-256) and the patches; `vendor --check` rebuilds it in a scratch folder and fails if the
//! committed copy differs, so an edit made in `vendor/burn-flex` without a patch cannot land.
//! Uses the machine's `curl`, `sha256sum`, `tar` and `git apply`.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail, ensure};

use crate::process::target_dir;

/// The release the patches apply to.
pub const CRATE: &str = "burn-flex";
pub const VERSION: &str = "0.22.1";
/// SHA-256 of `burn-flex-0.22.1.crate` as crates.io serves it.
const SHA256: &str = "7e05d08ef48d738fadf13f8689b634f8b396d5a8cbb27d0a87f61e163d241846";
/// Files of the release left out of the copy: packaging metadata cargo ignores for a path
/// dependency.
const LEFT_OUT: [&str; 3] = [".cargo_vcs_info.json", "Cargo.lock", "Cargo.toml.orig"];

/// Rebuilds `vendor/burn-flex` from the release and the patches.
pub fn apply(root: &Path) -> Result<Vec<PathBuf>> {
    let scratch = scratch_dir(root)?;
    let (built, patches) = build(root, &scratch)?;
    let target = root.join("vendor").join(CRATE);
    // Build beside, then swap, so a failing patch leaves the committed copy as it was.
    let staged = root.join("vendor").join(format!(".{CRATE}.new"));
    remove_if_present(&staged)?;
    copy_tree(&built, &staged)?;
    remove_if_present(&target)?;
    fs::rename(&staged, &target).with_context(|| format!("renaming into {}", target.display()))?;
    fs::remove_dir_all(&scratch).ok();
    Ok(patches)
}

/// Fails, naming the first differing file, unless `vendor/burn-flex` equals release + patches.
pub fn check(root: &Path) -> Result<Vec<PathBuf>> {
    let scratch = scratch_dir(root)?;
    let (built, patches) = build(root, &scratch)?;
    let committed = root.join("vendor").join(CRATE);
    let result = compare_trees(&built, &committed);
    fs::remove_dir_all(&scratch).ok();
    result.with_context(|| {
        format!(
            "vendor/{CRATE} is not the {VERSION} release plus vendor/patches: write the change \
             as a patch and run `cargo xtask vendor`"
        )
    })?;
    Ok(patches)
}

/// Writes the difference between `vendor/burn-flex` and release + patches as the next patch,
/// `vendor/patches/NNNN-name.patch`, headed by `subject` (then edit its explanation).
pub fn new_patch(root: &Path, name: &str, subject: &str) -> Result<PathBuf> {
    ensure!(
        !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'),
        "a patch name is letters, digits and '-', got {name:?}"
    );
    let scratch = scratch_dir(root)?;
    let (built, patches) = build(root, &scratch)?;
    fs::rename(&built, scratch.join("a"))?;
    copy_tree(&root.join("vendor").join(CRATE), &scratch.join("b"))?;
    let out = Command::new("diff")
        .args(["-ruN", "a", "b"])
        .current_dir(&scratch)
        .output()
        .context("running diff")?;
    fs::remove_dir_all(&scratch).ok();
    // diff: 0 same, 1 different, 2 trouble.
    match out.status.code() {
        Some(1) => {}
        Some(0) => bail!("vendor/{CRATE} has no change beyond the existing patches"),
        _ => bail!(
            "diff failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ),
    }
    let body = String::from_utf8_lossy(&out.stdout);
    // Timestamps in the file headers would make every regeneration a change.
    let body: String = body
        .lines()
        .map(|l| match l.starts_with("--- ") || l.starts_with("+++ ") {
            true => l.split('\t').next().unwrap_or(l),
            false => l,
        })
        .flat_map(|l| [l, "\n"])
        .collect();
    let number = patches.len() + 1;
    let file = root
        .join("vendor")
        .join("patches")
        .join(format!("{number:04}-{name}.patch"));
    let text = format!("Subject: [PATCH {number:04}] {subject}\n\n\n{body}");
    fs::write(&file, text).with_context(|| format!("writing {}", file.display()))?;
    Ok(file)
}

/// The patch files in order of their number.
pub fn patches(root: &Path) -> Result<Vec<PathBuf>> {
    let dir = root.join("vendor").join("patches");
    let mut out: Vec<PathBuf> = fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "patch"))
        .collect();
    out.sort();
    Ok(out)
}

/// Unpacks the release into `scratch/burn-flex-VERSION` and applies the patches there.
fn build(root: &Path, scratch: &Path) -> Result<(PathBuf, Vec<PathBuf>)> {
    let archive = release_archive(root)?;
    run(Command::new("tar")
        .arg("-xzf")
        .arg(&archive)
        .arg("-C")
        .arg(scratch))?;
    let tree = scratch.join(format!("{CRATE}-{VERSION}"));
    for name in LEFT_OUT {
        let p = tree.join(name);
        if p.exists() {
            fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    let patches = patches(root)?;
    for patch in &patches {
        // The scratch folder may lie inside this repository (target/): without a ceiling, git
        // would apply the patch relative to the repository's root.
        run(Command::new("git")
            .args(["apply", "--whitespace=nowarn", "-p1"])
            .arg(patch)
            .env("GIT_CEILING_DIRECTORIES", scratch)
            .current_dir(&tree))
        .with_context(|| format!("applying {}", patch.display()))?;
    }
    Ok((tree, patches))
}

/// The release `.crate`, downloaded into the target folder once and verified every time.
fn release_archive(root: &Path) -> Result<PathBuf> {
    let cache = target_dir(root).join("vendor-cache");
    fs::create_dir_all(&cache)?;
    let file = cache.join(format!("{CRATE}-{VERSION}.crate"));
    if !file.exists() || sha256(&file)? != SHA256 {
        let url = format!("https://static.crates.io/crates/{CRATE}/{CRATE}-{VERSION}.crate");
        let partial = file.with_extension("crate.part");
        run(Command::new("curl")
            .args(["-sSfL", "--retry", "3", "-o"])
            .arg(&partial)
            .arg(&url))
        .with_context(|| format!("downloading {url}"))?;
        fs::rename(&partial, &file)?;
    }
    let got = sha256(&file)?;
    ensure!(
        got == SHA256,
        "{} has SHA-256 {got}, not the release's {SHA256}",
        file.display()
    );
    Ok(file)
}

fn sha256(file: &Path) -> Result<String> {
    let out = Command::new("sha256sum")
        .arg(file)
        .output()
        .context("running sha256sum")?;
    ensure!(out.status.success(), "sha256sum {} failed", file.display());
    let text = String::from_utf8_lossy(&out.stdout);
    Ok(text
        .split_whitespace()
        .next()
        .unwrap_or_default()
        .to_owned())
}

/// Same files, same bytes; the first difference is the error.
fn compare_trees(a: &Path, b: &Path) -> Result<()> {
    let (fa, fb) = (files(a)?, files(b)?);
    if let Some(rel) = fa.iter().find(|p| !fb.contains(p)) {
        bail!("{} is missing", rel.display());
    }
    if let Some(rel) = fb.iter().find(|p| !fa.contains(p)) {
        bail!("{} is not in the release or a patch", rel.display());
    }
    for rel in &fa {
        let (x, y) = (fs::read(a.join(rel))?, fs::read(b.join(rel))?);
        ensure!(x == y, "{} differs", rel.display());
    }
    Ok(())
}

/// Relative paths of the files under `dir`, sorted.
fn files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let path = entry?.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path.strip_prefix(dir)?.to_path_buf());
            }
        }
    }
    out.sort();
    Ok(out)
}

fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    for rel in files(from)? {
        let dest = to.join(&rel);
        if let Some(parent) = dest.parent() {
            fs::create_dir_all(parent)?;
        }
        fs::copy(from.join(&rel), &dest).with_context(|| format!("copying {}", rel.display()))?;
    }
    Ok(())
}

fn scratch_dir(root: &Path) -> Result<PathBuf> {
    let dir = target_dir(root).join(format!("vendor-scratch-{}", std::process::id()));
    remove_if_present(&dir)?;
    fs::create_dir_all(&dir)?;
    Ok(dir)
}

fn remove_if_present(dir: &Path) -> Result<()> {
    if dir.exists() {
        fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    Ok(())
}

fn run(cmd: &mut Command) -> Result<()> {
    let out = cmd
        .output()
        .with_context(|| format!("running {:?}", cmd.get_program()))?;
    if !out.status.success() {
        bail!(
            "{:?} failed: {}",
            cmd.get_program(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CI's check: the committed copy is the release plus the patch series.
    #[test]
    fn vendored_burn_flex_is_the_release_plus_the_patches() {
        let root = crate::workspace_root();
        // The release comes from static.crates.io once (then from the target folder): offline
        // and without it, the check says so and skips, except under CI.
        let patches = match check(&root) {
            Err(e)
                if std::env::var_os("CI").is_none()
                    && e.chain().any(|c| c.to_string().starts_with("downloading")) =>
            {
                eprintln!("burn-flex release not downloadable here: vendor check skipped ({e:#})");
                return;
            }
            other => other.unwrap(),
        };
        assert!(!patches.is_empty(), "the patch series is empty");
    }
}
