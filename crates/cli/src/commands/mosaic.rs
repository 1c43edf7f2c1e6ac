//! `energymap mosaic`: the pieces of `predict --shard I/N` joined into one map. Each piece is
//! whole map rows computed with every tile they need, so the joined map equals the single
//! run's to the last bit; the mosaic only checks that the pieces fit and copies rows.

use std::path::PathBuf;

use crate::shards::{Manifest, manifest_of};
use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_geo::{Georef, MemoryCap};

#[derive(Args)]
pub struct MosaicArgs {
    /// The N pieces (.tif or .npy), each with the <stem>.shard.json `predict --shard` wrote
    /// beside it, in any order.
    #[arg(required = true, num_args = 1..)]
    pieces: Vec<PathBuf>,
    /// The joined energy map (.tif or .npy); a colour PNG is written beside it.
    #[arg(long)]
    out: PathBuf,
    /// The most memory one piece may take (MiB): pieces are read one at a time.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
}

pub fn run(a: &MosaicArgs, quiet: bool) -> Result<()> {
    crate::maps::check_out(&a.out)?;
    let png = crate::outputs::picture_beside(&a.out, "energy map")?;
    let pieces = pieces(&a.pieces)?;
    let first = &pieces[0].1;
    let (w, h) = (first.width, first.height);
    let cap = MemoryCap::mib(a.max_memory_mib);
    // Piece 0 starts at row 0: its placement is the whole map's (its tags alone are read here;
    // its rows when the writer reaches them).
    let georef: Option<Georef> = energymap_geo::georef_of(&pieces[0].0)?;
    let mut current: Option<(usize, energymap_grid::Grid<f32>)> = None;
    let written = crate::maps::write(&a.out, &png, (w, h), georef, cap, &mut |y0, band| {
        for (dy, row) in band.chunks_mut(w).enumerate() {
            let y = y0 + dy;
            let k = pieces.partition_point(|(_, m)| m.rows.1 <= y);
            if current.as_ref().is_none_or(|(i, _)| *i != k) {
                let (path, m) = &pieces[k];
                let map = crate::maps::read(path, cap)?.map;
                if (map.width(), map.height()) != (w, m.rows.1 - m.rows.0) {
                    bail!(
                        "{}: {}x{} px, but its manifest says rows {}..{} of a {w} px wide map",
                        path.display(),
                        map.width(),
                        map.height(),
                        m.rows.0,
                        m.rows.1
                    );
                }
                current = Some((k, map));
            }
            if let Some((k, map)) = &current {
                let r = y - pieces[*k].1.rows.0;
                row.copy_from_slice(&map.as_slice()[r * w..(r + 1) * w]);
            }
        }
        Ok(())
    })?;
    if !quiet {
        let (lo, hi) = written.range.unwrap_or((0.0, 0.0));
        println!(
            "{w}x{h} px map from {} pieces, e {lo:.1} to {hi:.1} J/m",
            pieces.len()
        );
        println!("wrote {} and {}", a.out.display(), png.display());
    }
    Ok(())
}

/// The pieces with their manifests, in row order, refused unless they are all N of one map.
fn pieces(paths: &[PathBuf]) -> Result<Vec<(PathBuf, Manifest)>> {
    let mut pieces = Vec::with_capacity(paths.len());
    for p in paths {
        let mp = manifest_of(p);
        let text = std::fs::read_to_string(&mp).with_context(|| {
            format!(
                "{}: no shard manifest {} beside it (written by `predict --shard`)",
                p.display(),
                mp.display()
            )
        })?;
        let m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a shard manifest", mp.display()))?;
        pieces.push((p.clone(), m));
    }
    pieces.sort_by_key(|(_, m)| m.shard);
    let first = pieces[0].1.clone();
    for (p, m) in &pieces {
        if (m.of, m.width, m.height, &m.image)
            != (first.of, first.width, first.height, &first.image)
        {
            bail!(
                "{}: piece of {}/{} of a {}x{} map of {}, but {} is of {}/{} of a {}x{} map of {}",
                p.display(),
                m.shard,
                m.of,
                m.width,
                m.height,
                m.image,
                pieces[0].0.display(),
                first.shard,
                first.of,
                first.width,
                first.height,
                first.image
            );
        }
    }
    let have: Vec<usize> = pieces.iter().map(|(_, m)| m.shard).collect();
    let missing: Vec<String> = (0..first.of)
        .filter(|i| !have.contains(i))
        .map(|i| format!("{i}/{}", first.of))
        .collect();
    if !missing.is_empty() {
        bail!("pieces {} are missing", missing.join(", "));
    }
    if let Some(w) = have.windows(2).find(|w| w[0] == w[1]) {
        bail!("piece {}/{} is given twice", w[0], first.of);
    }
    let mut next = 0;
    for (p, m) in &pieces {
        if m.rows.0 != next || m.rows.1 <= m.rows.0 {
            bail!(
                "{}: rows {}..{} do not follow the previous piece's end at row {next}",
                p.display(),
                m.rows.0,
                m.rows.1
            );
        }
        next = m.rows.1;
    }
    if next != first.height {
        bail!("the pieces end at row {next} of {}", first.height);
    }
    Ok(pieces)
}
