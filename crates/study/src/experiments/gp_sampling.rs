//! The GP baseline from uniform samples and from transects (the reference's Fig. 2).

use std::path::Path;

use anyhow::{Context, Result};
use energymap_data::{Environment, RobotProfile, Sample};
use energymap_formats::io::write_png;
use energymap_gp_baseline::{CompareOptions, SamplingCase, compare_sampling};
use energymap_plot::viz::{colour_map, overlay_measurements, side_by_side, stacked};
use energymap_plot::{titled, with_colour_bar};
use polars::prelude::*;

/// The reference's Fig. 2: GP reconstruction of cornfield maps (Rover costs) from 1 % uniform
/// samples and from transects, on the same maps. Errors over traversable pixels, where samples
/// can fall. Returns the two mean absolute relative errors.
pub(crate) fn gp_sampling(out: &Path, seed: u64, maps: usize) -> Result<(f64, f64)> {
    let robot = RobotProfile::builtin("rover").context("built-in robot")?;
    let samples: Vec<Sample> = (0..maps as u64)
        .map(|i| {
            let image_seed = energymap_data::image_seed(seed, 0x6770, i);
            energymap_synthetic::generate_sample(
                Environment::Cornfield,
                &robot,
                &Default::default(),
                image_seed,
            )
        })
        .collect::<energymap_data::Result<_>>()?;
    let cases: Vec<SamplingCase> = samples
        .iter()
        .map(|s| {
            let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
            SamplingCase {
                truth: s.truth.map.clone(),
                evaluate: Some(measurable.clone()),
                measurable,
            }
        })
        .collect();
    let options = CompareOptions {
        noise_std: robot.noise_std,
        keep_maps: true,
        ..CompareOptions::default()
    };
    let r = compare_sampling(&cases, &options, seed)?;
    let rows = [&r.uniform, &r.transects];
    let mut df = df!(
        "sampling" => ["1 % uniform", "transects"],
        "maps" => [maps as u32, maps as u32],
        "measured_pixels_per_map" => rows.map(|x| x.measured_pixels),
        "measured_pct" => rows.map(|x| 100.0 * x.measured_fraction),
        "rmse_j_per_m" => rows.map(|x| x.metrics.rmse_j_per_m),
        "mae_j_per_m" => rows.map(|x| x.metrics.mae_j_per_m),
        "mare" => rows.map(|x| x.metrics.mare),
    )?;
    energymap_formats::table::write_csv(&out.join("tables/gp_sampling.csv"), &mut df)?;

    // Figure: per map, truth | uniform samples | GP | transects | GP.
    let (lo, hi) = (100.0, 250.0);
    let figure_rows: Vec<_> = samples
        .iter()
        .zip(r.uniform.maps.iter().zip(&r.transects.maps))
        .take(3)
        .map(|(s, ((um, up), (tm, tp)))| -> Result<_> {
            Ok(side_by_side(
                &[
                    titled(&colour_map(&s.truth.map, lo, hi), "ground truth")?,
                    titled(
                        &overlay_measurements(&s.scene.rgb, um, lo, hi, 1),
                        "1 % uniform samples",
                    )?,
                    titled(&colour_map(up, lo, hi), "GP from the samples")?,
                    titled(
                        &overlay_measurements(&s.scene.rgb, tm, lo, hi, 1),
                        "transects",
                    )?,
                    titled(
                        &with_colour_bar(&colour_map(tp, lo, hi), lo, hi, "e (J/m)")?,
                        "GP from the transects",
                    )?,
                ],
                6,
            ))
        })
        .collect::<Result<_>>()?;
    write_png(
        &out.join("figures/gp_sampling.png"),
        &stacked(&figure_rows, 6),
    )?;
    println!(
        "[gp_sampling] {maps} maps: uniform 1 % MARE {:.1} % (RMSE {:.1} J/m), transects {:.1} % \
         (RMSE {:.1} J/m)",
        100.0 * r.uniform.metrics.mare,
        r.uniform.metrics.rmse_j_per_m,
        100.0 * r.transects.metrics.mare,
        r.transects.metrics.rmse_j_per_m
    );
    Ok((r.uniform.metrics.mare, r.transects.metrics.mare))
}
