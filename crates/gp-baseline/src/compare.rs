//! The reference's Fig. 2 comparison: on the same maps, GP reconstruction from 1 % uniformly
//! spread samples against reconstruction from the reference's transects.

use energymap_data::measure::{simulate_points, simulate_transects};
use energymap_data::transect::uniform_samples;
use energymap_data::{LoggingConfig, Measurements, TransectConfig, TransectSet};
use energymap_eval::{MapMetrics, MetricsAccumulator};
use energymap_grid::Grid;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::reconstruct::{ReconstructOptions, reconstruct};

/// One map to sample and reconstruct.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingCase {
    /// True unit-distance energy (J/m).
    pub truth: Grid<f32>,
    /// Pixels a robot can drive on (samples and transects only fall there).
    pub measurable: Grid<bool>,
    /// Pixels the errors are taken over; `None`: every pixel with a positive truth.
    pub evaluate: Option<Grid<bool>>,
}

/// How a case's measurements are drawn: the two arms of the comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// Single pixels drawn uniformly from the measurable ground, a
    /// [`CompareOptions::uniform_fraction`] of the map.
    Uniform,
    /// The reference's straight transects, split where they cross untraversable ground and
    /// logged as the robot drives them.
    Transects,
}

/// How [`compare_sampling`] samples, simulates and reconstructs each case.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Fraction of the pixels sampled uniformly (the reference: 1 %).
    pub uniform_fraction: f64,
    /// How transects are drawn (the reference's 6 to 16 of 60 to 120 px by default).
    pub transects: TransectConfig,
    /// How the robot logs along a transect; its `gsd_m` is also the ground sample distance the
    /// maps are reconstructed at.
    pub logging: LoggingConfig,
    /// Standard deviation of the measurement noise (J/m).
    pub noise_std: f32,
    /// Reconstruction settings; their `seed` is replaced per case by `seed + case index`.
    pub reconstruct: ReconstructOptions,
    /// Keep every case's measurements and reconstruction (for figures).
    pub keep_maps: bool,
}

impl Default for CompareOptions {
    fn default() -> Self {
        Self {
            uniform_fraction: 0.01,
            transects: TransectConfig::default(),
            logging: LoggingConfig::default(),
            noise_std: 2.0,
            reconstruct: ReconstructOptions::default(),
            keep_maps: false,
        }
    }
}

/// Errors of one sampling over all cases (pooled over pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingResult {
    /// Which arm these figures are for.
    pub sampling: Sampling,
    /// Errors of the reconstructed mean maps against the truth, pooled over the evaluated pixels
    /// of every case.
    pub metrics: MapMetrics,
    /// Mean measured pixels per map, and as a fraction of the pixels.
    pub measured_pixels: f64,
    /// Measured pixels over all pixels, pooled over the cases.
    pub measured_fraction: f64,
    /// Per case, when kept: the measurements and the reconstructed map.
    pub maps: Vec<(Measurements, Grid<f32>)>,
}

/// Both arms of the comparison on the same cases, as [`compare_sampling`] returns them.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingComparison {
    /// Reconstruction from uniform samples.
    pub uniform: SamplingResult,
    /// Reconstruction from transects.
    pub transects: SamplingResult,
}

/// Samples every case both ways (seeded per case), reconstructs, and pools the errors.
pub fn compare_sampling(
    cases: &[SamplingCase],
    options: &CompareOptions,
    seed: u64,
) -> Result<SamplingComparison> {
    Ok(SamplingComparison {
        uniform: run(cases, options, seed, Sampling::Uniform)?,
        transects: run(cases, options, seed, Sampling::Transects)?,
    })
}

fn run(
    cases: &[SamplingCase],
    options: &CompareOptions,
    seed: u64,
    sampling: Sampling,
) -> Result<SamplingResult> {
    let mut acc = MetricsAccumulator::default();
    let (mut measured, mut pixels) = (0usize, 0usize);
    let mut maps = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let stream = match sampling {
            Sampling::Uniform => 1,
            Sampling::Transects => 2,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64 * 0x9E37_79B9));
        rng.set_stream(stream);
        let case_error = |e: GpError| GpError::Case {
            index: i,
            source: Box::new(e),
        };
        let measurements = match sampling {
            Sampling::Uniform => {
                let picked = uniform_samples(&case.measurable, options.uniform_fraction, &mut rng);
                simulate_points(&case.truth, &picked, options.noise_std, &mut rng)
                    .map_err(|e| case_error(e.into()))?
            }
            Sampling::Transects => {
                let set = TransectSet::sample(&case.measurable, &options.transects, &mut rng);
                simulate_transects(
                    &case.truth,
                    &set.drives,
                    options.noise_std,
                    &options.logging,
                    &mut rng,
                )
                .map_err(|e| case_error(e.into()))?
            }
        };
        let mut reconstruct_options = options.reconstruct.clone();
        reconstruct_options.seed = seed.wrapping_add(i as u64);
        let r = reconstruct(
            &measurements,
            options.logging.gsd_m as f64,
            &reconstruct_options,
        )
        .map_err(case_error)?;
        acc.add(&r.map.mean, &case.truth, case.evaluate.as_ref())
            .map_err(|e| case_error(e.into()))?;
        measured += measurements.len();
        pixels += case.truth.len();
        if options.keep_maps {
            maps.push((measurements, r.map.mean));
        }
    }
    let k = cases.len().max(1) as f64;
    Ok(SamplingResult {
        sampling,
        metrics: acc.finish()?,
        measured_pixels: measured as f64 / k,
        measured_fraction: measured as f64 / pixels.max(1) as f64,
        maps,
    })
}
