//! The error against a change of scale of the test imagery. The Dubai tiles state no ground
//! sample distance (one satellite's imagery, each tile one scene cut into 3 x 3 parts, so the
//! study assumes one GSD for all of them), and other flights come at other scales: the
//! held-out test images are resampled by factors around 1 and scored as at 1.

use anyhow::{Context as _, Result};
use energymap_model::{EnergyNet, measured_samples};
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;

use super::scores::{real_scores_of, wrong_traversability};
use crate::context::Context;
use crate::context::Site;
use crate::results::ScaleChange;

/// Resampling factors of the test images' pixel size (2: twice the pixels per ground metre,
/// as a lower flight would give). Each octave either side of the imagery as it is.
pub const FACTORS: [f64; 5] = [0.5, 0.71, 1.0, 1.41, 2.0];

/// Scores each of `nets` on the held-out test images of `site` (`images`, indices of the
/// real folder) at every factor of [`FACTORS`]: the same crop size and transect rules, at
/// most the profile's GP crop count per factor spread over the images. Writes
/// `tables/real_scale_change.csv` and `figures/real_scale_change.png`.
pub fn scale_change(
    cx: &Context,
    site: &Site,
    images: &[usize],
    nets: &[(&str, &EnergyNet)],
) -> Result<Vec<ScaleChange>> {
    let Some(real) = &cx.real else {
        return Ok(Vec::new());
    };
    let size = site.sample.size;
    let per_image = cx
        .profile
        .gp_test_crops
        .div_ceil(images.len().max(1))
        .max(1);
    let cost = site.robot.untraversable_cost;
    let mut rows = Vec::new();
    for (k, &factor) in FACTORS.iter().enumerate() {
        let mut scenes = Vec::new();
        for &i in images {
            let path = &real.folder.entries()[i].image;
            let scene = real
                .folder
                .scene(i)?
                .rescaled(factor)
                .with_context(|| format!("{} at {factor}x leaves no pixel", path.display()))?;
            let (w, h) = (scene.labels.width(), scene.labels.height());
            if w < size || h < size {
                continue;
            }
            let windows = energymap_formats::folder::tiles(w, h, size, 0, path)?;
            let windows = energymap_formats::folder::spread(&windows, per_image);
            scenes.extend(
                windows
                    .iter()
                    .filter_map(|w| scene.crop(w.x, w.y, w.width, w.height)),
            );
        }
        let seed = site.seed ^ 0x7363 ^ k as u64;
        let (samples, test): (Vec<_>, Vec<_>) =
            measured_samples(&scenes, &site.robot, &site.sample, seed)?
                .into_iter()
                .unzip();
        let at = Site {
            name: site.name,
            key: site.key,
            seed: site.seed,
            images: Vec::new(),
            robot: site.robot.clone(),
            sample: site.sample.clone(),
            test,
            samples,
        };
        for (name, net) in nets {
            let scores = real_scores_of(cx, &at, net, cost)?;
            rows.push(ScaleChange {
                network: name.to_string(),
                factor,
                crops: at.test.len(),
                mare: scores.all.mare,
                wrong_traversability_pixels: wrong_traversability(&scores),
            });
        }
    }
    write_table(cx, &rows)?;
    write_figure(cx, nets, &rows)?;
    Ok(rows)
}

/// The networks of `rows`, each once, in the order they were scored.
pub fn networks(rows: &[ScaleChange]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.network.as_str()) {
            names.push(&r.network);
        }
    }
    names
}

fn write_table(cx: &Context, rows: &[ScaleChange]) -> Result<()> {
    let mut df = df!(
        "network" => rows.iter().map(|r| r.network.clone()).collect::<Vec<_>>(),
        "scale_factor" => rows.iter().map(|r| r.factor).collect::<Vec<_>>(),
        "test_crops" => rows.iter().map(|r| r.crops as u64).collect::<Vec<_>>(),
        "mare" => rows.iter().map(|r| r.mare).collect::<Vec<_>>(),
        "wrong_traversability_pixels" => rows
            .iter()
            .map(|r| r.wrong_traversability_pixels)
            .collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/real_scale_change.csv"), &mut df)?;
    Ok(())
}

fn write_figure(cx: &Context, nets: &[(&str, &EnergyNet)], rows: &[ScaleChange]) -> Result<()> {
    let series = nets
        .iter()
        .map(|(name, _)| Series {
            name: name.to_string(),
            points: rows
                .iter()
                .filter(|r| r.network == *name)
                .map(|r| (r.factor, 100.0 * r.mare))
                .collect(),
            markers: false,
        })
        .collect();
    let chart = LineChart {
        title: "real held-out tiles at another scale".into(),
        x_label: "test imagery resampled by (1: as it is)".into(),
        y_label: "mean absolute relative error (%)".into(),
        series,
        reference_lines: vec![],
        log_y: false,
    };
    energymap_formats::io::write_png(
        &cx.out.join("figures/real_scale_change.png"),
        &line_chart(&chart, 720, 440)?,
    )?;
    Ok(())
}
