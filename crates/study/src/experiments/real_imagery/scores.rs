//! How one method's maps of the real test crops score: all evaluated pixels, traversable
//! ones, where the error lies, by true class; and the tables that report it.

use crate::figures::*;
use anyhow::Result;
use energymap_eval::{BreakdownAccumulator, ErrorBreakdown, MapMetrics, MetricsAccumulator};
use energymap_formats::io::write_png;
use energymap_grid::Grid;
use energymap_model::EnergyNet;
use energymap_plot::viz::stacked;
use polars::prelude::*;
use std::path::Path;

use crate::context::*;

/// `tables/real_imagery.csv` (a row per method and crop set) and its error breakdown.
pub(crate) fn write_real_tables(
    out: &Path,
    rows: &[ScoredMaps],
    scores: &[RealScores],
) -> Result<()> {
    let col = |f: fn(&RealScores) -> f64| scores.iter().map(f).collect::<Vec<_>>();
    let mut df = df!(
        "method" => rows.iter().map(|m| m.method).collect::<Vec<_>>(),
        "crops" => rows.iter().map(|m| m.crop_set).collect::<Vec<_>>(),
        "test_crops" => rows.iter().map(|m| m.crops.len() as u32).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|m| m.steps).collect::<Vec<_>>(),
        "seconds" => rows.iter().map(|m| m.seconds).collect::<Vec<_>>(),
        "mae_j_per_m" => col(|s| s.all.mae_j_per_m),
        "rmse_j_per_m" => col(|s| s.all.rmse_j_per_m),
        "mare" => col(|s| s.all.mare),
        "mare_traversable" => col(|s| s.traversable.mare),
        "measured_pixels_called_untraversable" => col(|s| s.measured_blocked),
    )?;
    energymap_formats::table::write_csv(&out.join("tables/real_imagery.csv"), &mut df)?;
    // Both encoders' networks, applied directly and fine-tuned, and the GP.
    let broken_down = [0, 1, 7, 8, 4];
    let methods = broken_down.map(|i| format!("{} ({} crops)", rows[i].method, rows[i].crop_set));
    write_breakdown(
        &out.join("tables/real_imagery_breakdown.csv"),
        &methods,
        &broken_down.map(|i| scores[i].parts),
    )?;
    write_class_table(
        &out.join("tables/real_imagery_classes.csv"),
        &methods,
        &broken_down.map(|i| &scores[i]),
    )?;
    Ok(())
}

/// A few of the GP's crops with the three maps side by side (`maps`: applied directly and
/// fine-tuned, by test crop; the GP's, by GP crop).
pub(crate) fn write_real_figure(
    out: &Path,
    site: &crate::context::Site,
    gp_crops: &[usize],
    [direct, finetuned, lite_direct, lite_tuned, gp]: [&Vec<Grid<f32>>; 5],
    cost: f32,
) -> Result<()> {
    let mut figure = Vec::new();
    for j in (0..3).map(|i| i * gp_crops.len() / 3) {
        let k = gp_crops[j];
        let energymap_eval::Truth {
            map: truth,
            evaluated: mask,
        } = site.test[k].truth(cost)?;
        let maps: Vec<(&str, Grid<f32>)> = [
            ("applied directly", &direct[k]),
            ("fine-tuned", &finetuned[k]),
            ("Lite0, applied directly", &lite_direct[k]),
            ("Lite0, fine-tuned", &lite_tuned[k]),
            ("GP, same transects", &gp[j]),
        ]
        .into_iter()
        .map(|(name, m)| (name, priced(m, cost)))
        .collect();
        figure.push(comparison_row(&site.samples[k], &maps, &truth, &mask)?);
    }
    write_png(&out.join("figures/real_imagery.png"), &stacked(&figure, 8))?;
    Ok(())
}

/// One row of `real_imagery`: a method and its maps of the test crops it was scored on.
pub(crate) struct ScoredMaps<'a> {
    /// The method, as the table names it.
    pub(crate) method: &'static str,
    /// Which crops: "all", or "the GP's" (those the GP could be fitted on).
    pub(crate) crop_set: &'static str,
    /// `maps[j]` is the method's map of test crop `crops[j]`.
    pub(crate) maps: Vec<&'a Grid<f32>>,
    pub(crate) crops: &'a [usize],
    /// Fine-tuning steps taken (0 when applied directly).
    pub(crate) steps: u64,
    /// Its wall time: fine-tuning and prediction.
    pub(crate) seconds: f64,
}

impl<'a> ScoredMaps<'a> {
    pub(crate) fn new(
        method: &'static str,
        crop_set: &'static str,
        maps: Vec<&'a Grid<f32>>,
        crops: &'a [usize],
        steps: u64,
        seconds: f64,
    ) -> Self {
        Self {
            method,
            crop_set,
            maps,
            crops,
            steps,
            seconds,
        }
    }
}

/// One method's errors on the real test crops: every evaluated pixel (untraversable at the
/// fixed cost), traversable pixels only, and where the error lies.
pub(crate) struct RealScores {
    pub(crate) all: MapMetrics,
    pub(crate) traversable: MapMetrics,
    pub(crate) parts: ErrorBreakdown,
    /// Share of the measured pixels the map calls untraversable, though the robot drove them.
    pub(crate) measured_blocked: f64,
    /// The error by true class, in the site's class order (classes with no evaluated pixel
    /// left out).
    pub(crate) classes: Vec<ClassScore>,
}

/// One true class's pixels in a method's maps: which of them the map calls untraversable,
/// and their error (untraversable ones at the fixed cost, as in the study's MARE).
pub(crate) struct ClassScore {
    pub(crate) name: String,
    pub(crate) pixels: usize,
    pub(crate) called_untraversable: usize,
    pub(crate) relative_error: f64,
}

/// `net` applied directly to every test crop of `site`, scored as [`real_scores`] does.
pub(crate) fn real_scores_of(
    cx: &Context,
    site: &crate::context::Site,
    net: &EnergyNet,
    cost: f32,
) -> Result<RealScores> {
    let maps = cx.predict(net, &site.test, f32::NAN)?;
    let crops: Vec<usize> = (0..maps.len()).collect();
    real_scores(site, &maps.iter().collect::<Vec<_>>(), &crops, cost)
}

/// The share of evaluated pixels whose traversability a map gets wrong, either way.
pub(crate) fn wrong_traversability(s: &RealScores) -> f64 {
    s.parts.missed_untraversable.pixel_share + s.parts.false_untraversable.pixel_share
}

/// `maps` are NaN where the method calls the ground untraversable (the GP never does).
/// `maps[j]` is the map of test crop `crops[j]`.
pub(crate) fn real_scores(
    site: &crate::context::Site,
    maps: &[&Grid<f32>],
    crops: &[usize],
    cost: f32,
) -> Result<RealScores> {
    let mut all = MetricsAccumulator::default();
    let mut traversable = MetricsAccumulator::default();
    let mut parts = BreakdownAccumulator::default();
    let mut measured = (0usize, 0usize);
    let table = site.samples.first().map(|s| &s.scene.classes);
    let mut classes: Vec<ClassScore> = table
        .into_iter()
        .flat_map(|t| t.iter())
        .map(|c| ClassScore {
            name: c.name.clone(),
            pixels: 0,
            called_untraversable: 0,
            relative_error: 0.0,
        })
        .collect();
    for (&k, pred) in crops.iter().zip(maps) {
        let (ex, s) = (&site.test[k], &site.samples[k]);
        let energymap_eval::Truth {
            map: truth,
            evaluated,
        } = ex.truth(cost)?;
        let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
        let pred_priced = priced(pred, cost);
        all.add(&pred_priced, &truth, Some(&evaluated))?;
        traversable.add(&pred_priced, &truth, Some(&measurable))?;
        let blocked_truth = Grid::from_fn(truth.width(), truth.height(), |x, y| {
            if *measurable.get(x, y) {
                *truth.get(x, y)
            } else {
                f32::NAN
            }
        });
        // A traversable class the transects never crossed has no truth: not evaluated.
        let known = Grid::from_fn(truth.width(), truth.height(), |x, y| {
            *evaluated.get(x, y) && truth.get(x, y).is_finite()
        });
        let edge = energymap_eval::boundary_mask(&s.scene.labels, 1);
        parts.add(pred, &blocked_truth, &known, &edge, cost)?;
        let pixels = pred.as_slice().iter().zip(blocked_truth.as_slice());
        for ((&p, &t), (&label, &counted)) in
            pixels.zip(s.scene.labels.as_slice().iter().zip(known.as_slice()))
        {
            let Some(c) = classes.get_mut(label as usize).filter(|_| counted) else {
                continue;
            };
            let value = |v: f32| if v.is_nan() { cost } else { v } as f64;
            c.pixels += 1;
            c.called_untraversable += usize::from(p.is_nan());
            c.relative_error += (value(p) - value(t)).abs() / value(t);
        }
        for m in s.measurements.points() {
            measured.0 += usize::from(pred.get(m.x, m.y).is_nan());
            measured.1 += 1;
        }
    }
    Ok(RealScores {
        all: all.finish()?,
        traversable: traversable.finish()?,
        parts: parts.finish()?,
        measured_blocked: measured.0 as f64 / measured.1.max(1) as f64,
        classes: classes.into_iter().filter(|c| c.pixels > 0).collect(),
    })
}

/// `tables/<name>_classes.csv`: per method and true class, the share of the evaluated pixels,
/// how many of them the map calls untraversable, their MARE and their share of the error.
pub(crate) fn write_class_table(
    path: &Path,
    methods: &[String],
    scores: &[&RealScores],
) -> Result<()> {
    let (mut method, mut class, mut pixels, mut blocked, mut mare, mut error) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (m, s) in methods.iter().zip(scores) {
        let total_px: usize = s.classes.iter().map(|c| c.pixels).sum();
        let total_err: f64 = s.classes.iter().map(|c| c.relative_error).sum();
        for c in &s.classes {
            method.push(m.clone());
            class.push(c.name.clone());
            pixels.push(c.pixels as f64 / total_px.max(1) as f64);
            blocked.push(c.called_untraversable as f64 / c.pixels as f64);
            mare.push(c.relative_error / c.pixels as f64);
            error.push(if total_err > 0.0 {
                c.relative_error / total_err
            } else {
                0.0
            });
        }
    }
    let mut df = df!(
        "method" => method,
        "class" => class,
        "pixel_share" => pixels,
        "called_untraversable" => blocked,
        "mare" => mare,
        "error_share" => error,
    )?;
    energymap_formats::table::write_csv(path, &mut df)?;
    Ok(())
}

/// `tables/<name>_breakdown.csv`: per method, the four kinds of pixel of its error.
pub(crate) fn write_breakdown(
    path: &Path,
    methods: &[String],
    parts: &[ErrorBreakdown],
) -> Result<()> {
    let (mut method, mut part, mut pixels, mut error, mut mare) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (m, b) in methods.iter().zip(parts) {
        for (name, p) in [
            ("untraversable called traversable", b.missed_untraversable),
            ("traversable called untraversable", b.false_untraversable),
            ("class boundary (traversability right)", b.boundary),
            ("interior (traversability right)", b.interior),
        ] {
            method.push(m.to_string());
            part.push(name);
            pixels.push(p.pixel_share);
            error.push(p.error_share);
            mare.push(p.mare);
        }
    }
    let mut df = df!(
        "method" => method, "pixels" => part, "pixel_share" => pixels,
        "error_share" => error, "mare" => mare,
    )?;
    energymap_formats::table::write_csv(path, &mut df)?;
    Ok(())
}
