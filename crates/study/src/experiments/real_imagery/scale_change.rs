//! The error against a change of scale of the test imagery. The Dubai tiles state no ground
//! sample distance (one satellite's imagery, each tile one scene cut into 3 x 3 parts, so the
//! study assumes one GSD for all of them), and other flights come at other scales: the
//! held-out test images are resampled by factors around 1 and scored as at 1.

use anyhow::{Context as _, Result};
use energymap_model::{EnergyNet, measured_samples};
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;

use energymap_grid::Grid;
use energymap_model::ReadWindow;
use energymap_pipeline::{SAME_GSD, UNetPredictor, stream_image};

use super::scores::{real_scores, real_scores_of, wrong_traversability};
use crate::context::Context;
use crate::context::Site;
use crate::results::ScaleChange;

/// Resampling factors of the test images' pixel size (2: twice the pixels per ground metre,
/// as a lower flight would give). Each octave either side of the imagery as it is.
pub const FACTORS: [f64; 5] = [0.5, 0.71, 1.0, 1.41, 2.0];

/// How the table names a network's rows predicted through
/// [`stream_rescaled`](energymap_pipeline::stream_rescaled), as `predict --at-network-gsd`
/// does when it knows the image's GSD.
pub const RESAMPLED: &str = "GSD known, resampled to the network's";

/// Scores each of `nets` on the held-out test images of `site` (`images`, indices of the
/// real folder) at every factor of [`FACTORS`]: the same crop size and transect rules, at
/// most the profile's GP crop count per factor spread over the images. Writes
/// `tables/real_scale_change.csv` and `figures/real_scale_change.png`. The fine-tuned
/// networks are also scored as `predict` runs them on imagery whose GSD is known: resampled
/// back to the network's GSD and the map to the test pixels ([`RESAMPLED`]).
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
        // Where the test imagery's GSD is known, `predict` puts it back at the network's.
        // At 1x there is nothing to resample: those rows are the plain ones.
        let plain = rows.len() - nets.len()..rows.len();
        for (k, (name, net)) in nets.iter().enumerate() {
            if !name.ends_with("fine-tuned") {
                continue;
            }
            let network = format!("{name}, {RESAMPLED}");
            if (factor - 1.0).abs() <= SAME_GSD {
                let same = rows[plain.start + k].clone();
                rows.push(ScaleChange { network, ..same });
                continue;
            }
            let maps = resampled_maps(cx, &at, net, factor)?;
            let crops: Vec<usize> = (0..maps.len()).collect();
            let scores = real_scores(&at, &maps.iter().collect::<Vec<_>>(), &crops, cost)?;
            rows.push(ScaleChange {
                network,
                factor,
                crops: at.test.len(),
                mare: scores.all.mare,
                wrong_traversability_pixels: wrong_traversability(&scores),
            });
        }
    }
    write_table(cx, &rows)?;
    write_figure(cx, &rows)?;
    Ok(rows)
}

/// The maps of `at`'s test crops, taken at `factor` times the network's pixels per metre,
/// predicted at the network's own GSD as `predict` does (NaN where it calls the ground
/// untraversable).
fn resampled_maps(cx: &Context, at: &Site, net: &EnergyNet, factor: f64) -> Result<Vec<Grid<f32>>> {
    let gsd = f64::from(at.sample.logging.gsd_m);
    let mut unet = UNetPredictor::new(net.clone(), &cx.device, f32::NAN);
    unet.tiles.batch_size = cx.profile.batch;
    unet.gsd_m = Some(gsd);
    let mut maps = Vec::with_capacity(at.samples.len());
    for s in &at.samples {
        let rgb = &s.scene.rgb;
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        let read: Box<ReadWindow<'_>> = Box::new(move |x0, y0, ww, hh| {
            Ok(
                image::imageops::crop_imm(rgb, x0 as u32, y0 as u32, ww as u32, hh as u32)
                    .to_image(),
            )
        });
        let (mut streamed, _) = stream_image(
            &unet,
            (w, h),
            &s.measurements,
            gsd / factor,
            true,
            0,
            false,
            read,
            Box::new(|_, _| {}),
        )?;
        let mut map = vec![0.0f32; w * h];
        (streamed.fill)(0, &mut map, None)?;
        maps.push(Grid::from_vec(w, h, map).context("one value per pixel")?);
    }
    Ok(maps)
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

fn write_figure(cx: &Context, rows: &[ScaleChange]) -> Result<()> {
    let series = networks(rows)
        .into_iter()
        .map(|name| Series {
            name: name.to_string(),
            points: rows
                .iter()
                .filter(|r| r.network == name)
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
