//! The `measurement_ablation` experiment.

use anyhow::Result;
use energymap_data::{Measurement, Measurements};
use energymap_formats::io::write_png;
use energymap_model::Example;
use energymap_plot::viz::{colour_map, side_by_side};
use energymap_plot::{titled, with_colour_bar};
use polars::prelude::*;

use crate::context::*;
use crate::results::{MeasurementAblation, Outcome};

/// Sec. IV-G, Fig. 10: the same weights and images with the measurements replaced by a
/// constant 400 J/m, and multiplied by 2.
pub fn measurement_ablation(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let (samples, _) = cx.samples_and_examples("cornfield-val")?;
    let nan = f32::NAN;
    let build = |f: &dyn Fn(f32) -> f32| -> Result<Vec<Example>> {
        samples
            .iter()
            .map(|s| {
                let pts: Vec<Measurement> = s
                    .measurements
                    .points()
                    .iter()
                    .map(|p| Measurement { e: f(p.e), ..*p })
                    .collect();
                let m = Measurements::new(s.measurements.width(), s.measurements.height(), pts)?;
                Ok(Example::new(&s.scene.rgb, &m)?)
            })
            .collect()
    };
    let original = cx.predict(&t.net, &build(&|e| e)?, nan)?;
    let constant = cx.predict(&t.net, &build(&|_| 400.0)?, nan)?;
    let doubled = cx.predict(&t.net, &build(&|e| 2.0 * e)?, nan)?;
    let input_mean = |f: &dyn Fn(f32) -> f32| {
        let (s, n) = samples
            .iter()
            .flat_map(|s| s.measurements.points())
            .fold((0.0f64, 0usize), |(s, n), p| (s + f(p.e) as f64, n + 1));
        s / n.max(1) as f64
    };
    // Output means over the pixels every condition predicts traversable (NaN elsewhere).
    let (mut sums, mut n, mut sq_const) = ([0.0f64; 3], 0usize, 0.0f64);
    for ((a, b), c) in original.iter().zip(&constant).zip(&doubled) {
        for ((x, y), z) in a.as_slice().iter().zip(b.as_slice()).zip(c.as_slice()) {
            if x.is_finite() && y.is_finite() && z.is_finite() {
                sums[0] += *x as f64;
                sums[1] += *y as f64;
                sums[2] += *z as f64;
                sq_const += (*y as f64).powi(2);
                n += 1;
            }
        }
    }
    let nf = n.max(1) as f64;
    let means = sums.map(|s| s / nf);
    let const_sd = (sq_const / nf - means[1].powi(2)).max(0.0).sqrt();
    let ratio = means[2] / means[0];
    let const_pass = (means[1] - 400.0).abs() / 400.0 < 0.1 && const_sd / means[1] < 0.1;
    let x2_pass = (ratio - 2.0).abs() < 0.1;
    let mut df = df!(
        "condition" => ["measurements as measured", "all measurements set to 400 J/m", "measurements x 2"],
        "input_mean_j_per_m" => [input_mean(&|e| e), 400.0, input_mean(&|e| 2.0 * e)],
        "output_mean_j_per_m" => means.to_vec(),
        "output_sd_j_per_m" => [f64::NAN, const_sd, f64::NAN],
        "ratio_to_original" => [1.0, means[1] / means[0], ratio],
        "reference_claim" => ["-", "about 400 everywhere", "outputs about double"],
        "pass" => [true, const_pass, x2_pass],
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/measurement_ablation.csv"), &mut df)?;
    // Figure: original | constant 400 | x2 for one image, one colour scale.
    let hi = constant[0]
        .as_slice()
        .iter()
        .chain(doubled[0].as_slice())
        .copied()
        .filter(|v| v.is_finite())
        .fold(250.0f32, f32::max);
    let lo = 80.0;
    let fig = side_by_side(
        &[
            titled(&colour_map(&original[0], lo, hi), "measured inputs")?,
            titled(&colour_map(&constant[0], lo, hi), "inputs = 400 J/m")?,
            titled(
                &with_colour_bar(&colour_map(&doubled[0], lo, hi), lo, hi, "e (J/m)")?,
                "inputs x 2",
            )?,
        ],
        8,
    );
    write_png(&cx.out.join("figures/measurement_ablation.png"), &fig)?;
    println!(
        "[measurement_ablation] constant 400 -> {:.1} J/m (sd {:.1}), x2 -> ratio {:.3}",
        means[1], const_sd, ratio
    );
    Ok(Outcome::MeasurementAblation(MeasurementAblation {
        const400_output_mean: means[1],
        const400_output_sd: const_sd,
        x2_ratio: ratio,
    }))
}
