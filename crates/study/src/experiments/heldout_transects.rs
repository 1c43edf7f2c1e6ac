//! The `heldout_transects` experiment.

use anyhow::Result;
use energymap_data::image_seed;
use energymap_data::measure::simulate_transects;
use energymap_data::transect::TransectSet;
use energymap_eval::heldout_consistency;
use energymap_formats::io::write_png;
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::context::*;
use crate::results::{HeldoutTransects, Outcome};

/// Fig. 6: predicted e along transects that were not inputs, against their simulated
/// measurements.
pub fn heldout_transects(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let robot = cx.rover()?;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let preds = cx.predict(&t.net, &examples, f32::NAN)?;
    let mut rng = ChaCha8Rng::seed_from_u64(image_seed(cx.seed, 0x6865, 0));
    let (mut names, mut pixels, mut rel, mut abs) = (vec![], vec![], vec![], vec![]);
    let mut all = (0.0, 0usize);
    let mut profile_series = Vec::new();
    for (i, (s, pred)) in samples.iter().zip(&preds).enumerate() {
        let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
        let held = TransectSet::sample(&measurable, &cx.dataset.sample.transects, &mut rng);
        let m = simulate_transects(
            &s.true_energy,
            &held.drives,
            robot.noise_std,
            &cx.dataset.sample.logging,
            &mut rng,
        )?;
        let Ok(h) = heldout_consistency(pred, &m) else {
            continue;
        };
        names.push(format!("cornfield-val_{i:03}"));
        pixels.push(h.pixels as u32);
        rel.push(h.mean_relative_error);
        abs.push(h.mean_abs_error_j_per_m);
        all.0 += h.mean_relative_error * h.pixels as f64;
        all.1 += h.pixels;
        if i == 0 {
            let raster = m.raster();
            let mask = m.mask();
            for (k, d) in held.drives.iter().take(3).enumerate() {
                let gsd = cx.dataset.sample.logging.gsd_m as f64;
                let (mut meas, mut pr) = (vec![], vec![]);
                for (j, (x, y)) in d.pixels().enumerate() {
                    if *mask.get(x, y) {
                        meas.push((j as f64 * gsd, *raster.get(x, y) as f64));
                    }
                    pr.push((j as f64 * gsd, *pred.get(x, y) as f64));
                }
                profile_series.push(Series {
                    name: format!("transect {k}: measured"),
                    points: meas,
                    markers: true,
                });
                profile_series.push(Series {
                    name: format!("transect {k}: predicted"),
                    points: pr,
                    markers: false,
                });
            }
        }
    }
    anyhow::ensure!(
        all.1 > 0,
        "no held-out transect pixel has a traversable prediction: the network calls every pixel \
         untraversable"
    );
    let mean = all.0 / all.1 as f64;
    names.push("all".into());
    pixels.push(all.1 as u32);
    rel.push(mean);
    abs.push(f64::NAN);
    let mut df = df!(
        "image" => names, "heldout_pixels" => pixels,
        "mean_relative_error" => rel, "mean_abs_error_j_per_m" => abs,
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/heldout_transects.csv"), &mut df)?;
    if !profile_series.is_empty() {
        let chart = LineChart {
            title: "held-out transects, cornfield-val_000".into(),
            x_label: "distance along the transect (m)".into(),
            y_label: "e (J/m)".into(),
            series: profile_series,
            reference_lines: vec![],
            log_y: false,
        };
        write_png(
            &cx.out.join("figures/heldout_transects.png"),
            &line_chart(&chart, 900, 420)?,
        )?;
    }
    println!(
        "[heldout_transects] mean |pred - measured| / measured {:.2} %",
        100.0 * mean
    );
    Ok(Outcome::HeldoutTransects(HeldoutTransects { mare: mean }))
}
