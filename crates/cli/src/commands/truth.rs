//! `energymap truth`: the true energy map of each image of a labelled folder.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::outputs::picture_beside;

#[derive(Args)]
pub struct TruthArgs {
    /// Labelled folder (classes.toml, images/, masks/).
    #[arg(long)]
    data: PathBuf,
    /// Built-in robot (rover, husky), a profile TOML, or a cost key of classes.toml.
    #[arg(long)]
    robot: String,
    /// Folder for the maps: float32 GeoTIFF, J/m, NaN on untraversable and ignored pixels.
    #[arg(long)]
    out: PathBuf,
    /// Write this J/m on untraversable pixels instead of NaN (the reference's 250).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f32)]
    untraversable_cost: Option<f32>,
}

pub fn run(a: &TruthArgs, quiet: bool) -> Result<()> {
    let folder = energymap_formats::LabelledFolder::open(&a.data)?;
    let robot = energymap_data::RobotProfile::resolve(&a.robot, Some(folder.classes()))?;
    if a.out.is_file() {
        bail!(
            "--out {}: a folder for the maps, not a file",
            a.out.display()
        );
    }
    let jobs: Vec<(usize, PathBuf, PathBuf)> = (0..folder.len())
        .map(|i| {
            let out = a.out.join(format!("{}.tif", folder.entries()[i].stem));
            let png = picture_beside(&out, "truth map")?;
            Ok((i, out, png))
        })
        .collect::<Result<_>>()?;
    let cap = energymap_geo::MemoryCap::default();
    for (i, out, png) in &jobs {
        let entry = &folder.entries()[*i];
        let image = folder.load(*i)?;
        let mut map = robot.energy_map(&image.labels, folder.classes())?;
        let untraversable = a.untraversable_cost.unwrap_or(f32::NAN);
        for (e, &l) in map.as_mut_slice().iter_mut().zip(image.labels.as_slice()) {
            if folder.classes().get(l).is_some_and(|c| !c.traversable) {
                *e = untraversable;
            }
        }
        let georef = energymap_geo::georef_of(&entry.image)?;
        let (w, h) = (map.width(), map.height());
        crate::maps::write(out, png, (w, h), georef.clone(), cap, &mut |y0, rows| {
            rows.copy_from_slice(&map.as_slice()[y0 * w..y0 * w + rows.len()]);
            Ok(())
        })?;
        if !quiet {
            println!(
                "{}: {w}x{h} px{} -> {}",
                entry.image.display(),
                georef
                    .map(|g| format!(", placed in {}", g.crs.name()))
                    .unwrap_or_default(),
                out.display()
            );
        }
    }
    Ok(())
}
