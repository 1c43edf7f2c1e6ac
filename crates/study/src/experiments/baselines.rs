//! The `baselines` experiment.

use anyhow::{Context as _, Result};
use energymap_data::Measurements;
use energymap_data::image_seed;
use energymap_data::transect::uniform_samples;
use energymap_eval::{MapMetrics, MetricsAccumulator};
use energymap_formats::io::write_png;
use energymap_grid::Grid;
use energymap_plot::viz::stacked;
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::context::*;
use crate::figures::*;
use crate::results::{Baselines, Outcome};

/// One table: the U-Net against the GP (uniform 1 % and transects), per-class means from a
/// perfect segmentation (the prior work's upper bound) and a nearest-measurement fill.
pub fn baselines(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let robot = cx.rover()?;
    let cost = robot.untraversable_cost;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let unet = cx.predict(&t.net, &examples, cost)?;
    let gsd = cx.dataset.sample.logging.gsd_m as f64;
    let gp = |m: &Measurements| gp_map(m, gsd, cx.seed);
    let names = [
        "U-Net (early fusion), transects",
        "GP, 1 % uniform samples",
        "GP, transects",
        "per-class means, perfect segmentation",
        "nearest measurement, transects",
    ];
    // Against the reference's ground truth on every evaluated pixel (untraversable at 250),
    // on traversable pixels only, and against the robot's true e on traversable pixels.
    let mut acc = vec![[MetricsAccumulator::default(); 3]; names.len()];
    let short = [
        "U-Net",
        "GP, 1 % uniform",
        "GP, transects",
        "class means",
        "nearest",
    ];
    let mut figure = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(image_seed(cx.seed, 0x6261, 0));
    for (k, (s, ex)) in samples.iter().zip(&examples).enumerate() {
        let energymap_eval::Truth {
            map: truth,
            evaluated,
        } = ex.truth(cost)?;
        let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
        let pixels = uniform_samples(&measurable, 0.01, &mut rng);
        let uniform = energymap_data::measure::simulate_points(
            &s.true_energy,
            &pixels,
            robot.noise_std,
            &mut rng,
        )?;
        let nearest = s
            .measurements
            .nearest_fill()
            .context("a validation image without measurements")?;
        let preds = [
            unet[k].clone(),
            gp(&uniform)?,
            gp(&s.measurements)?,
            s.truth.map.clone(),
            nearest,
        ];
        for (a, p) in acc.iter_mut().zip(&preds) {
            a[0].add(p, &truth, Some(&evaluated))?;
            a[1].add(p, &truth, Some(&measurable))?;
            a[2].add(p, &s.true_energy, Some(&measurable))?;
        }
        if k < 3 {
            let maps: Vec<(&str, Grid<f32>)> = short.iter().copied().zip(preds).collect();
            figure.push(comparison_row(s, &maps, &truth, &evaluated)?);
        }
    }
    write_png(&cx.out.join("figures/baselines.png"), &stacked(&figure, 8))?;
    let m: Vec<[MapMetrics; 3]> = acc
        .iter()
        .map(|a| Ok([a[0].finish()?, a[1].finish()?, a[2].finish()?]))
        .collect::<Result<_, energymap_eval::MetricsError>>()?;
    let col = |i: usize, f: fn(&MapMetrics) -> f64| m.iter().map(|r| f(&r[i])).collect::<Vec<_>>();
    let mut df = df!(
        "method" => names.to_vec(),
        "mae_j_per_m" => col(0, |m| m.mae_j_per_m),
        "rmse_j_per_m" => col(0, |m| m.rmse_j_per_m),
        "mare" => col(0, |m| m.mare),
        "mare_traversable" => col(1, |m| m.mare),
        "mare_traversable_vs_true_e" => col(2, |m| m.mare),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/baselines.csv"), &mut df)?;
    println!(
        "[baselines] error: U-Net {:.2} %, GP uniform {:.2} %, GP transects {:.2} %, class means {:.2} %, nearest {:.2} %",
        100.0 * m[0][0].mare,
        100.0 * m[1][0].mare,
        100.0 * m[2][0].mare,
        100.0 * m[3][0].mare,
        100.0 * m[4][0].mare
    );
    Ok(Outcome::Baselines(Baselines {
        unet_mare: m[0][0].mare,
        gp_transect_mare: m[2][0].mare,
        nearest_mare: m[4][0].mare,
    }))
}
