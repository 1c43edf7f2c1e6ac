//! One picture per synthetic environment: image, labels, transects and ground truth.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use energymap_data::{Environment, RobotProfile};
use energymap_formats::io::write_png;
use energymap_plot::viz::{colour_map, overlay_measurements, side_by_side, stacked};
use energymap_plot::{titled, with_colour_bar};

/// One picture per environment: image | mask | transect measurements | ground truth, and all
/// three stacked in `scenes.png`.
pub fn write_scene_samples(dir: &Path, seed: u64, per_environment: bool) -> Result<Vec<PathBuf>> {
    let mut rows = Vec::new();
    let mut paths = Vec::new();
    for (env, robot) in [
        (Environment::Cornfield, "rover"),
        (Environment::SimilarCornfield, "rover"),
        (Environment::Garden, "husky"),
    ] {
        let robot = RobotProfile::builtin(robot).context("built-in robot")?;
        let s = energymap_synthetic::generate_sample(env, &robot, &Default::default(), seed)?;
        let (lo, hi) = (100.0, 250.0);
        let row = side_by_side(
            &[
                titled(&s.scene.rgb, &format!("{} image", env.name()))?,
                titled(&s.scene.classes.colourise(&s.scene.labels), "labels")?,
                titled(
                    &overlay_measurements(&s.scene.rgb, &s.measurements, lo, hi, 2),
                    "transect measurements",
                )?,
                titled(
                    &with_colour_bar(&colour_map(&s.truth.map, lo, hi), lo, hi, "e (J/m)")?,
                    "ground truth (class E/L)",
                )?,
            ],
            6,
        );
        if per_environment {
            let path = dir.join(format!("{}.png", env.name()));
            write_png(&path, &row)?;
            paths.push(path);
        }
        rows.push(row);
    }
    let path = dir.join("scenes.png");
    write_png(&path, &stacked(&rows, 6))?;
    paths.push(path);
    Ok(paths)
}
