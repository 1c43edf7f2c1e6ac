//! The reference's transects cover about 1.5 % of an image: checked.

use std::path::Path;

use anyhow::Result;
use energymap_data::transect::{TransectConfig, TransectSet};
use energymap_grid::Grid;
use energymap_synthetic::SplitSummary;
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The reference's ~1.5 % coverage, checked two ways: a Monte Carlo of transects over fully
/// traversable 256x256 images, and the measured coverage of every dataset split.
pub(crate) fn transect_coverage(
    out: &Path,
    splits: &[SplitSummary],
    seed: u64,
    draws: usize,
) -> Result<f64> {
    let open = Grid::filled(256, 256, true);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fractions: Vec<f64> = (0..draws)
        .map(|_| TransectSet::sample(&open, &TransectConfig::default(), &mut rng).coverage(&open))
        .map(|c| c.fraction() * 100.0)
        .collect();
    let mean = fractions.iter().sum::<f64>() / draws as f64;
    let sd = (fractions.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / draws as f64).sqrt();
    let mut setting = vec!["all-traversable 256x256 (Monte Carlo)".to_string()];
    let mut images = vec![draws as u32];
    let mut planned = vec![mean];
    let mut measured = vec![mean];
    for s in splits {
        setting.push(format!("{} ({})", s.name, s.robot));
        images.push(s.images as u32);
        planned.push(s.mean_planned_coverage * 100.0);
        measured.push(s.mean_measured_coverage * 100.0);
    }
    let reference = vec![1.5f64; setting.len()];
    let mut df = df!(
        "setting" => setting,
        "images" => images,
        "planned_coverage_pct" => planned,
        "measured_coverage_pct" => measured,
        "reference_pct" => reference,
    )?;
    let path = out.join("tables/transect_coverage.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;

    println!(
        "[transect_coverage] mean {mean:.3} % (sd {sd:.3} %) over {draws} draws; reference ~1.5 %"
    );
    Ok(mean / 100.0)
}
