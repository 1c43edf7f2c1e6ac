//! Figures several network experiments draw: map rows and the learning curve.

use std::path::Path;

use anyhow::{Context as _, Result};
use energymap_data::Sample;
use energymap_eval::map_metrics;
use energymap_formats::io::write_png;
use energymap_grid::Grid;
use energymap_model::{EnergyNet, EpochRecord, Example};
use energymap_plot::viz::{colour_map, overlay_measurements, side_by_side, stacked};
use energymap_plot::{LineChart, Series, line_chart, titled, with_colour_bar};
use polars::prelude::*;

use crate::context::*;

/// The first `rows` examples as rows of [`map_row`], stacked into `path` (under the output).
pub(crate) fn write_map_figure(
    cx: &Context,
    net: &EnergyNet,
    samples: &[Sample],
    examples: &[Example],
    rows: usize,
    cost: f32,
    path: &str,
) -> Result<()> {
    let k = examples.len().min(rows);
    let preds = cx.predict(net, &examples[..k], cost)?;
    let mut figure = Vec::new();
    for ((s, ex), pred) in samples.iter().zip(examples).zip(&preds) {
        let energymap_eval::Truth {
            map: truth,
            evaluated: mask,
        } = ex.truth(cost)?;
        figure.push(map_row(s, pred, &truth, &mask)?);
    }
    write_png(&cx.out.join(path), &stacked(&figure, 8))?;
    Ok(())
}

/// aerial | measurements | predicted | truth | |error| with titles and colour bars.
pub(crate) fn map_row(
    s: &Sample,
    pred: &Grid<f32>,
    truth: &Grid<f32>,
    mask: &Grid<bool>,
) -> Result<image::RgbImage> {
    let (lo, hi) = (100.0, 250.0);
    let err = Grid::from_vec(
        pred.width(),
        pred.height(),
        pred.as_slice()
            .iter()
            .zip(truth.as_slice())
            .zip(mask.as_slice())
            .map(|((p, t), &m)| {
                if m && t.is_finite() {
                    (p - t).abs()
                } else {
                    f32::NAN
                }
            })
            .collect(),
    )
    .context("one error per pixel")?;
    let m = map_metrics(pred, truth, Some(mask))?;
    Ok(side_by_side(
        &[
            titled(&s.scene.rgb, "aerial image")?,
            titled(
                &overlay_measurements(&s.scene.rgb, &s.measurements, lo, hi, 1),
                "measurements",
            )?,
            titled(&colour_map(pred, lo, hi), "predicted")?,
            titled(
                &with_colour_bar(&colour_map(truth, lo, hi), lo, hi, "e (J/m)")?,
                "ground truth",
            )?,
            titled(
                &with_colour_bar(&colour_map(&err, 0.0, 60.0), 0.0, 60.0, "|error| (J/m)")?,
                &format!("error ({:.1} %)", 100.0 * m.mare),
            )?,
        ],
        8,
    ))
}

/// aerial | measurements | each map, titled with its error | truth, on one colour scale: how
/// methods compare on one image. Untraversable pixels of the maps carry the fixed cost.
pub(crate) fn comparison_row(
    s: &Sample,
    maps: &[(&str, Grid<f32>)],
    truth: &Grid<f32>,
    mask: &Grid<bool>,
) -> Result<image::RgbImage> {
    let (lo, hi) = (100.0, 250.0);
    // Small crops are enlarged (nearest neighbour) to the colour bar's height.
    let k = (256 / s.scene.rgb.width().max(1)).max(1);
    let big = |img: &image::RgbImage| {
        image::imageops::resize(
            img,
            img.width() * k,
            img.height() * k,
            image::imageops::FilterType::Nearest,
        )
    };
    let mut panels = vec![
        titled(&big(&s.scene.rgb), "aerial image")?,
        titled(
            &big(&overlay_measurements(
                &s.scene.rgb,
                &s.measurements,
                lo,
                hi,
                1,
            )),
            "measurements",
        )?,
    ];
    for (name, map) in maps {
        let m = map_metrics(map, truth, Some(mask))?;
        panels.push(titled(
            &big(&colour_map(map, lo, hi)),
            &format!("{name} ({:.1} %)", 100.0 * m.mare),
        )?);
    }
    panels.push(titled(
        &with_colour_bar(&big(&colour_map(truth, lo, hi)), lo, hi, "e (J/m)")?,
        "ground truth",
    )?);
    Ok(side_by_side(&panels, 8))
}

/// `learning_curve.csv` and `.png`: training loss and validation error per epoch.
pub(crate) fn write_learning_curve(out: &Path, runs: &[(&str, &Vec<EpochRecord>)]) -> Result<()> {
    let (mut fusion, mut epoch, mut step, mut secs, mut loss, mut mare) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (name, records) in runs {
        for r in records.iter() {
            fusion.push(name.to_string());
            epoch.push(r.epoch);
            step.push(r.step);
            secs.push(r.seconds);
            loss.push(r.train_loss);
            mare.push(r.val.map(|v| v.mare));
        }
    }
    let mut df = df!(
        "fusion" => fusion, "epoch" => epoch, "step" => step, "seconds" => secs,
        "train_loss" => loss, "val_mare" => mare,
    )?;
    energymap_formats::table::write_csv(&out.join("tables/learning_curve.csv"), &mut df)?;
    let series = |f: &dyn Fn(&EpochRecord) -> Option<f64>, what: &str| -> Vec<Series> {
        runs.iter()
            .map(|(name, rs)| Series {
                name: format!("{name}: {what}"),
                points: rs
                    .iter()
                    .filter_map(|r| f(r).map(|v| (r.step as f64, v)))
                    .collect(),
                markers: false,
            })
            .collect()
    };
    let err = LineChart {
        title: "validation error".into(),
        x_label: "optimiser step".into(),
        y_label: "mean absolute relative error (%)".into(),
        series: series(&|r| r.val.map(|v| 100.0 * v.mare), "validation"),
        reference_lines: vec![(2.0, "the reference's 2 %".into())],
        log_y: true,
    };
    let loss = LineChart {
        title: "training loss".into(),
        x_label: "optimiser step".into(),
        y_label: "loss (normalised MSE + 0.1 BCE)".into(),
        series: series(&|r| Some(r.train_loss), "training"),
        reference_lines: vec![],
        log_y: true,
    };
    write_png(
        &out.join("figures/learning_curve.png"),
        &side_by_side(
            &[line_chart(&err, 640, 420)?, line_chart(&loss, 640, 420)?],
            8,
        ),
    )?;
    Ok(())
}
