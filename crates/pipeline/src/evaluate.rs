//! Evaluation of a labelled folder: every image cut into crops, each measured along its own
//! transects, mapped by a predictor and scored against the robot's ground truth.

use energymap_data::RobotProfile;
use energymap_data::SampleConfig;
use energymap_eval::{MapMetrics, MetricsAccumulator};
use energymap_formats::LabelledFolder;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::measured::measure_each;
use crate::predictor::MapPredictor;

/// A folder's scores: per image and over all its crops.
#[derive(Debug, Clone, Serialize)]
pub struct FolderScores {
    /// Images with at least one scored crop, in folder order.
    pub per_image: Vec<ImageScore>,
    /// Pooled over every scored pixel of every crop, not averaged over images.
    pub total: MapMetrics,
    /// Crops whose transects all fell on untraversable ground (nothing to predict from).
    pub skipped: usize,
}

/// One image's score over its crops.
#[derive(Debug, Clone, Serialize)]
pub struct ImageScore {
    /// The image's file stem in the folder.
    pub image: String,
    /// Crops mapped (skipped crops not counted).
    pub crops: usize,
    /// Pooled over the image's crops.
    pub metrics: MapMetrics,
}

impl FolderScores {
    /// Crops scored over all images (skipped crops and images with none not counted).
    pub fn crops(&self) -> usize {
        self.per_image.iter().map(|s| s.crops).sum()
    }
}

/// Scores `predictor` on every image of `folder` (crops of `sample.size`) measured by `robot`.
/// A crop's transects depend on `seed`, the image and the crop only, so two methods are judged
/// on the same ones. `progress` sees the images done.
pub fn evaluate_folder(
    folder: &LabelledFolder,
    robot: &RobotProfile,
    sample: &SampleConfig,
    predictor: &dyn MapPredictor,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> Result<FolderScores> {
    let cost = robot.untraversable_cost;
    let gsd = f64::from(sample.logging.gsd_m);
    let mut total = MetricsAccumulator::default();
    let mut per_image = Vec::new();
    let mut skipped = 0;
    for i in 0..folder.len() {
        let scenes = folder.scenes(Some(i..i + 1), sample.size)?;
        let crops = measure_each(scenes, robot, sample, |k| {
            energymap_data::image_seed(seed, i as u64, k as u64)
        })?;
        skipped += crops.skipped;
        let maps = predictor.predict(&crops, gsd)?;
        let mut image = MetricsAccumulator::default();
        for (ex, map) in crops.examples.iter().zip(&maps) {
            // Scored as the reference scores: untraversable ground at the robot's fixed cost.
            let energymap_eval::Truth {
                map: truth,
                evaluated: mask,
            } = ex.truth(cost)?;
            image.add_map(map, &truth, cost, Some(&mask))?;
            total.add_map(map, &truth, cost, Some(&mask))?;
        }
        if let Ok(metrics) = image.finish() {
            per_image.push(ImageScore {
                image: folder.entries()[i].stem.clone(),
                crops: crops.len(),
                metrics,
            });
        }
        progress(i + 1);
    }
    let total = total.finish().map_err(|_| {
        PipelineError::Invalid(format!(
            "{}: no crop had both measurements and evaluated pixels",
            folder.root().display()
        ))
    })?;
    Ok(FolderScores {
        per_image,
        total,
        skipped,
    })
}
