//! How far the maps' stated uncertainty can be trusted, on images no network trained on: the
//! network's spread over its 8 views and the GP's posterior standard deviation, turned into
//! 50 % and 90 % intervals and checked on other images; the error left as the most uncertain
//! pixels are dropped (sparsification, against the oracle); and how often ground called
//! untraversable with probability p truly is.
//!
//! Synthetic: calibrated on cornfield-val, checked on similar-area. Real: calibrated on the 4
//! labelled images of the held-out site (those fine-tuning would use), checked on its test
//! crops, which come from other images.

use anyhow::Result;
use energymap_data::{RobotProfile, Sample, SampleConfig, Scene};
use energymap_eval::SpreadSource::Views;
use energymap_eval::{
    Calibration, IntervalCalibration, ReliabilityBin, Scored, Sparsified, gaussian_coverage,
    reliability, sparsification,
};
use energymap_formats::io::write_png;
use energymap_gp_baseline::ReconstructOptions;
use energymap_model::{Backbone, EnergyNet, Example, measured_samples};
use energymap_pipeline::{
    Measured, SPREAD_FLOOR, fit_calibration, fit_head_calibration, gp_uncertain_pixels,
    uncertain_pixels,
};
use energymap_plot::viz::side_by_side;
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;

use crate::context::Context;
use crate::results::Outcome;

/// Crops the GP is fitted on per set, spread over it (an exact GP per crop costs about a
/// second here).
const GP_CROPS: usize = 8;
/// Points of the sparsification curve.
const STEPS: usize = 10;

/// The `uncertainty` experiment: `tables/uncertainty.csv` (coverage of the intervals),
/// `tables/uncertainty_sparsification.csv`, `tables/uncertainty_reliability.csv` and
/// `figures/uncertainty.png`.
pub fn uncertainty(cx: &mut Context) -> Result<Outcome> {
    let mut rows = Vec::new();
    for sets in sites(cx)? {
        score_site(cx, &sets, &mut rows)?;
    }
    write_tables(cx, &rows)?;
    write_figure(cx, &rows)?;
    for r in &rows {
        println!(
            "[uncertainty] {}, {}: 50 % interval holds {:.1} %, 90 % holds {:.1} % of {} test pixels; sparsification {}",
            r.site,
            r.method,
            100.0 * r.coverage.0,
            100.0 * r.coverage.1,
            r.test_pixels,
            if below_random(&r.curve) {
                "below random everywhere"
            } else {
                "NOT below random everywhere"
            },
        );
    }
    Ok(Outcome::Uncertainty(crate::results::Uncertainty {
        rows: rows
            .iter()
            .map(|r| crate::results::UncertaintyRow {
                site: r.short.to_string(),
                method: r.method.clone(),
                intervals: r.intervals.to_string(),
                inside_50: r.coverage.0,
                inside_90: r.coverage.1,
                sparsification_below_random: below_random(&r.curve),
                platt: r.platt.map(|p| (f64::from(p.a), f64::from(p.b))),
            })
            .collect(),
    }))
}

/// The images one site is calibrated and checked on.
pub(crate) struct Sets {
    pub site: &'static str,
    /// The site in a figure's title.
    pub short: &'static str,
    pub calibrate: (Vec<Sample>, Vec<Example>),
    pub test: (Vec<Sample>, Vec<Example>),
    pub robot: RobotProfile,
    pub sample: SampleConfig,
    pub gsd: f64,
}

/// The sites whose uncertainty is checked, on images no network trained on. Synthetic:
/// calibrated on cornfield-val, checked on similar-area. Real (when found): calibrated on
/// crops of the 4 labelled images of the held-out tiles, checked on the test crops of the
/// others.
pub(crate) fn sites(cx: &Context) -> Result<Vec<Sets>> {
    let mut out = vec![Sets {
        site: "synthetic (cornfield-val -> similar-area)",
        short: "synthetic",
        calibrate: cx.samples_and_examples("cornfield-val")?,
        test: cx.samples_and_examples("similar-area")?,
        robot: cx.rover()?,
        sample: cx.dataset.sample.clone(),
        gsd: f64::from(cx.dataset.sample.logging.gsd_m),
    }];
    if let Some(site) = crate::context::dubai(cx)? {
        let crops: Vec<Scene> = site
            .images
            .iter()
            .flatten()
            .flat_map(|s| grid_crops(s, site.sample.size))
            .collect();
        let calibrate = measured_samples(&crops, &site.robot, &site.sample, cx.seed ^ 0x7563)?
            .into_iter()
            .unzip();
        out.push(Sets {
            site: "real (4 images of tiles 5-6 -> their test crops)",
            short: "real",
            calibrate,
            test: (site.samples, site.test),
            gsd: f64::from(site.sample.logging.gsd_m),
            robot: site.robot,
            sample: site.sample,
        });
    }
    Ok(out)
}

/// One method's uncertainty on one site's test images.
struct Row {
    site: &'static str,
    short: &'static str,
    method: String,
    /// How its intervals are made: calibrated on the calibration images, or Gaussian.
    intervals: &'static str,
    calibration: Option<IntervalCalibration>,
    /// The untraversable probability's Platt scaling, fitted on the calibration images.
    platt: Option<energymap_eval::Platt>,
    /// Shares inside the 50 % and 90 % intervals.
    coverage: (f64, f64),
    test_pixels: usize,
    curve: Vec<Sparsified>,
    reliability: Vec<ReliabilityBin>,
    /// The same after the Platt scaling.
    reliability_calibrated: Vec<ReliabilityBin>,
}

/// Both encoders' networks and the GP on one site, into `rows`: first the networks' 8-view
/// spread, then the GP read as a Gaussian and calibrated, then the networks' variance head
/// (1 pass).
fn score_site(cx: &mut Context, sets: &Sets, rows: &mut Vec<Row>) -> Result<()> {
    let cost = sets.robot.untraversable_cost;
    let encoders = [Backbone::Scratch, Backbone::EfficientNetLite0];
    for encoder in encoders {
        let net = cx.pretrained_on(encoder)?.net;
        let (batch, device) = (cx.profile.batch, &cx.device);
        let cal = uncertain_pixels(&net, &sets.calibrate.1, cost, batch, &Views, device)?;
        let calibration = fit_calibration(&cal, sets.site, Views).ok();
        let method = format!("network ({} encoder), spread over 8 views", encoder.name());
        rows.push(network_row(cx, sets, &net, calibration, method)?);
    }
    let cal = gp_pixels(&sets.calibrate, sets.gsd, cost, cx.seed)?;
    let test: Vec<Scored> = gp_pixels(&sets.test, sets.gsd, cost, cx.seed)?
        .into_iter()
        .flatten()
        .collect();
    let by_crop: Vec<&[Scored]> = cal.iter().map(Vec::as_slice).collect();
    let calibration = IntervalCalibration::fit_by_image(&by_crop, SPREAD_FLOOR);
    let curve = sparsification(&test, STEPS);
    for (intervals, calibration, coverage) in [
        ("gaussian", None, gaussian_coverage(&test)),
        (
            "calibrated",
            calibration,
            calibration.map_or((f64::NAN, f64::NAN), |c| c.coverage(&test)),
        ),
    ] {
        rows.push(Row {
            site: sets.site,
            short: sets.short,
            method: format!("GP, posterior sd (on {GP_CROPS} crops of its own)"),
            intervals,
            calibration,
            coverage,
            test_pixels: test.len(),
            curve: curve.clone(),
            platt: None,
            reliability: Vec::new(),
            reliability_calibrated: Vec::new(),
        });
    }
    for encoder in encoders {
        let net = cx.pretrained_on(encoder)?.net;
        let (batch, device) = (cx.profile.batch, &cx.device);
        let examples = &sets.calibrate.1;
        let method = format!(
            "network ({} encoder), variance head (1 pass)",
            encoder.name()
        );
        // A head that cannot be fitted keeps its row, with nothing measured (the results
        // page reads the rows by position).
        rows.push(
            match fit_head_calibration(&net, examples, cost, batch, sets.site, device) {
                Ok((calibration, _)) => network_row(cx, sets, &net, Some(calibration), method)?,
                Err(e) => {
                    println!("[uncertainty] {}, {method}: {e}", sets.site);
                    Row {
                        site: sets.site,
                        short: sets.short,
                        method,
                        intervals: "calibrated",
                        calibration: None,
                        platt: None,
                        coverage: (f64::NAN, f64::NAN),
                        test_pixels: 0,
                        curve: Vec::new(),
                        reliability: Vec::new(),
                        reliability_calibrated: Vec::new(),
                    }
                }
            },
        );
    }
    Ok(())
}

/// A network's row: `calibration` (its spread's source with it) checked on the site's test
/// images.
fn network_row(
    cx: &Context,
    sets: &Sets,
    net: &EnergyNet,
    calibration: Option<Calibration>,
    method: String,
) -> Result<Row> {
    let cost = sets.robot.untraversable_cost;
    let spread = calibration.as_ref().map_or(Views, |c| c.spread.clone());
    let (batch, device) = (cx.profile.batch, &cx.device);
    let test = uncertain_pixels(net, &sets.test.1, cost, batch, &spread, device)?;
    let calibrated: Vec<(f32, bool)> = test
        .traversability
        .iter()
        .map(|&(p, t)| (calibration.as_ref().map_or(p, |c| c.probability(p)), t))
        .collect();
    Ok(Row {
        site: sets.site,
        short: sets.short,
        method,
        intervals: "calibrated",
        calibration: calibration.as_ref().map(|c| c.interval),
        platt: calibration.as_ref().map(|c: &Calibration| c.probability),
        coverage: calibration
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |c| c.interval.coverage(&test.scored)),
        test_pixels: test.scored.len(),
        curve: sparsification(&test.scored, STEPS),
        reliability: reliability(&test.traversability, 10),
        reliability_calibrated: reliability(&calibrated, 10),
    })
}

/// The GP's posterior mean and standard deviation on the truly traversable pixels of
/// [`GP_CROPS`] crops spread evenly over the set (a crop too sparsely measured to fit is
/// skipped), crop by crop.
fn gp_pixels(
    (samples, examples): &(Vec<Sample>, Vec<Example>),
    gsd: f64,
    cost: f32,
    seed: u64,
) -> Result<Vec<Vec<Scored>>> {
    let every = samples.len().div_ceil(GP_CROPS).max(1);
    let (samples, examples) = samples
        .iter()
        .zip(examples)
        .step_by(every)
        .map(|(s, e)| (s.clone(), e.clone()))
        .unzip();
    let crops = Measured {
        samples,
        examples,
        skipped: 0,
    };
    let options = ReconstructOptions {
        seed,
        ..ReconstructOptions::default()
    };
    let pixels = gp_uncertain_pixels(&crops, gsd, cost, &options)?;
    Ok(pixels
        .by_image()
        .into_iter()
        .map(<[Scored]>::to_vec)
        .collect())
}

/// Non-overlapping `size` px crops of a scene (none when it is smaller).
fn grid_crops(scene: &Scene, size: usize) -> Vec<Scene> {
    let (w, h) = (scene.labels.width(), scene.labels.height());
    let mut out = Vec::new();
    for y in (0..h.saturating_sub(size) + 1).step_by(size.max(1)) {
        for x in (0..w.saturating_sub(size) + 1).step_by(size.max(1)) {
            out.extend(scene.crop(x, y, size, size));
        }
    }
    out
}

/// Whether every point of the curve past the first lies below the first (a random order's
/// error, which dropping pixels at random leaves where it is).
fn below_random(curve: &[Sparsified]) -> bool {
    let random = curve.first().map_or(f64::NAN, |p| p.mare);
    curve.iter().skip(1).all(|p| p.mare < random)
}

fn write_tables(cx: &Context, rows: &[Row]) -> Result<()> {
    let q = |f: fn(&IntervalCalibration) -> f32| {
        rows.iter()
            .map(|r| r.calibration.map(|c| f64::from(f(&c))))
            .collect::<Vec<_>>()
    };
    let mut df = df!(
        "site" => rows.iter().map(|r| r.site).collect::<Vec<_>>(),
        "method" => rows.iter().map(|r| r.method.clone()).collect::<Vec<_>>(),
        "intervals" => rows.iter().map(|r| r.intervals).collect::<Vec<_>>(),
        "test_pixels" => rows.iter().map(|r| r.test_pixels as u64).collect::<Vec<_>>(),
        "q50" => q(|c| c.q50),
        "q90" => q(|c| c.q90),
        "platt_a" => rows.iter().map(|r| r.platt.map(|p| f64::from(p.a))).collect::<Vec<_>>(),
        "platt_b" => rows.iter().map(|r| r.platt.map(|p| f64::from(p.b))).collect::<Vec<_>>(),
        "inside_50_pct" => rows.iter().map(|r| 100.0 * r.coverage.0).collect::<Vec<_>>(),
        "inside_90_pct" => rows.iter().map(|r| 100.0 * r.coverage.1).collect::<Vec<_>>(),
        "sparsification_below_random" => rows.iter().map(|r| below_random(&r.curve)).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/uncertainty.csv"), &mut df)?;
    let curves: Vec<(&Row, &Sparsified)> = rows
        .iter()
        .filter(|r| r.intervals == "calibrated")
        .flat_map(|r| r.curve.iter().map(move |p| (r, p)))
        .collect();
    let mut df = df!(
        "site" => curves.iter().map(|(r, _)| r.site).collect::<Vec<_>>(),
        "method" => curves.iter().map(|(r, _)| r.method.clone()).collect::<Vec<_>>(),
        "dropped" => curves.iter().map(|(_, p)| p.dropped).collect::<Vec<_>>(),
        "mare" => curves.iter().map(|(_, p)| p.mare).collect::<Vec<_>>(),
        "oracle_mare" => curves.iter().map(|(_, p)| p.oracle_mare).collect::<Vec<_>>(),
    )?;
    let path = cx.out.join("tables/uncertainty_sparsification.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;
    let bins: Vec<(&Row, &str, &ReliabilityBin)> = rows
        .iter()
        .flat_map(|r| {
            let raw = r.reliability.iter().map(move |b| (r, "raw", b));
            raw.chain(
                r.reliability_calibrated
                    .iter()
                    .map(move |b| (r, "platt", b)),
            )
        })
        .collect();
    let mut df = df!(
        "site" => bins.iter().map(|(r, _, _)| r.site).collect::<Vec<_>>(),
        "method" => bins.iter().map(|(r, _, _)| r.method.clone()).collect::<Vec<_>>(),
        "probability" => bins.iter().map(|(_, k, _)| *k).collect::<Vec<_>>(),
        "predicted_untraversable" => bins.iter().map(|(_, _, b)| b.predicted).collect::<Vec<_>>(),
        "observed_untraversable" => bins.iter().map(|(_, _, b)| b.observed).collect::<Vec<_>>(),
        "pixels" => bins.iter().map(|(_, _, b)| b.pixels as u64).collect::<Vec<_>>(),
    )?;
    let path = cx.out.join("tables/uncertainty_reliability.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;
    Ok(())
}

/// Per site: the sparsification curves (with the oracle and a random order), and the
/// reliability of the untraversable probability.
fn write_figure(cx: &Context, rows: &[Row]) -> Result<()> {
    let mut sites: Vec<&str> = rows.iter().map(|r| r.site).collect();
    sites.dedup();
    let mut panels = Vec::new();
    for site in sites {
        let of_site: Vec<&Row> = rows
            .iter()
            .filter(|r| r.site == site && r.intervals == "calibrated")
            .collect();
        let pct = |v: f64| 100.0 * v;
        let mut series: Vec<Series> = of_site
            .iter()
            .map(|r| Series {
                name: r.method.clone(),
                points: r
                    .curve
                    .iter()
                    .map(|p| (pct(p.dropped), pct(p.mare)))
                    .collect(),
                markers: false,
            })
            .collect();
        series.extend(of_site.first().map(|r| {
            Series {
                name: "oracle (largest errors first), first network".into(),
                points: r
                    .curve
                    .iter()
                    .map(|p| (pct(p.dropped), pct(p.oracle_mare)))
                    .collect(),
                markers: false,
            }
        }));
        let short = of_site.first().map_or(site, |r| r.short);
        let sparsified = line_chart(
            &LineChart {
                title: format!("error left as uncertain pixels go ({short})"),
                x_label: "pixels dropped, most uncertain first (%)".into(),
                y_label: "mean absolute relative error (%)".into(),
                series,
                reference_lines: Vec::new(),
                log_y: false,
            },
            520,
            320,
        )?;
        let reliable = line_chart(
            &LineChart {
                title: format!("untraversable, predicted and observed ({short})"),
                x_label: "predicted probability".into(),
                y_label: "observed share".into(),
                series: of_site
                    .iter()
                    .filter(|r| !r.reliability.is_empty())
                    .flat_map(|r| {
                        [
                            ("", &r.reliability),
                            (", Platt-scaled", &r.reliability_calibrated),
                        ]
                        .map(|(kind, bins)| Series {
                            name: format!("{}{kind}", r.method),
                            points: bins.iter().map(|b| (b.predicted, b.observed)).collect(),
                            markers: false,
                        })
                    })
                    .chain([Series {
                        name: "perfectly calibrated".into(),
                        points: vec![(0.0, 0.0), (1.0, 1.0)],
                        markers: false,
                    }])
                    .collect(),
                reference_lines: Vec::new(),
                log_y: false,
            },
            520,
            320,
        )?;
        panels.push(side_by_side(&[sparsified, reliable], 8));
    }
    let figure = energymap_plot::viz::stacked(&panels, 8);
    write_png(&cx.out.join("figures/uncertainty.png"), &figure)?;
    Ok(())
}
