//! What each experiment found, as types: an experiment returns its [`Outcome`], a stage record
//! keeps it, `summary.json` holds every experiment's in [`Results`], and the report reads the
//! fields (a renamed figure is a compile error, not an "n/a" in the report). Errors and shares
//! are fractions; savings and regrets are percentages, as their names say.

use serde::{Deserialize, Serialize};

use crate::orthophoto::Figures;

/// One experiment's findings, tagged with the experiment's name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "experiment", rename_all = "snake_case")]
pub enum Outcome {
    /// The experiments that write files and no numbers (the dataset, the scene pictures).
    Files,
    /// The `transect_coverage` experiment.
    TransectCoverage(TransectCoverage),
    /// The `gp_sampling` experiment.
    GpSampling(GpSampling),
    /// The `map_building` experiment.
    MapBuilding(MapBuilding),
    /// The `heldout_transects` experiment.
    HeldoutTransects(HeldoutTransects),
    /// The `similar_area` experiment.
    SimilarArea(SimilarArea),
    /// The `finetune_new_robot` experiment.
    FinetuneNewRobot(FinetuneNewRobot),
    /// The `finetune_options` experiment.
    FinetuneOptions(FinetuneOptions),
    /// The `measurement_ablation` experiment.
    MeasurementAblation(MeasurementAblation),
    /// The `fusion_ablation` experiment.
    FusionAblation(FusionAblation),
    /// The `head_ablation` experiment.
    HeadAblation(HeadAblation),
    /// The `baselines` experiment.
    Baselines(Baselines),
    /// The `path_planning` experiment.
    PathPlanning(PathPlanning),
    /// The `real_imagery` experiment.
    RealImagery(RealImagery),
    /// The real-imagery experiment without its folder.
    RealImagerySkipped {
        /// Why it was skipped, for the report.
        reason: String,
    },
    /// The `scaling` experiment.
    Scaling(Scaling),
    /// The `uncertainty` experiment.
    Uncertainty(Uncertainty),
    /// The `active_sampling` experiment.
    ActiveSampling(ActiveSampling),
}

/// Every experiment's latest findings; an experiment not run (yet) is `None`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Results {
    /// See [`TransectCoverage`].
    pub transect_coverage: Option<TransectCoverage>,
    /// See [`GpSampling`].
    pub gp_sampling: Option<GpSampling>,
    /// See [`MapBuilding`].
    pub map_building: Option<MapBuilding>,
    /// See [`HeldoutTransects`].
    pub heldout_transects: Option<HeldoutTransects>,
    /// See [`SimilarArea`].
    pub similar_area: Option<SimilarArea>,
    /// See [`FinetuneNewRobot`].
    pub finetune_new_robot: Option<FinetuneNewRobot>,
    /// See [`FinetuneOptions`].
    pub finetune_options: Option<FinetuneOptions>,
    /// See [`MeasurementAblation`].
    pub measurement_ablation: Option<MeasurementAblation>,
    /// See [`FusionAblation`].
    pub fusion_ablation: Option<FusionAblation>,
    /// See [`HeadAblation`].
    pub head_ablation: Option<HeadAblation>,
    /// See [`Baselines`].
    pub baselines: Option<Baselines>,
    /// See [`PathPlanning`].
    pub path_planning: Option<PathPlanning>,
    /// See [`RealImagery`].
    pub real_imagery: Option<RealImagery>,
    /// Why the real-imagery experiment did not run, when it did not.
    pub real_imagery_skipped: Option<String>,
    /// See [`Scaling`].
    pub scaling: Option<Scaling>,
    /// See [`Uncertainty`].
    pub uncertainty: Option<Uncertainty>,
    /// See [`ActiveSampling`].
    pub active_sampling: Option<ActiveSampling>,
}

impl Results {
    /// Keeps an experiment's findings, replacing that experiment's earlier ones.
    pub fn record(&mut self, outcome: Outcome) {
        match outcome {
            Outcome::Files => {}
            Outcome::TransectCoverage(o) => self.transect_coverage = Some(o),
            Outcome::GpSampling(o) => self.gp_sampling = Some(o),
            Outcome::MapBuilding(o) => self.map_building = Some(o),
            Outcome::HeldoutTransects(o) => self.heldout_transects = Some(o),
            Outcome::SimilarArea(o) => self.similar_area = Some(o),
            Outcome::FinetuneNewRobot(o) => self.finetune_new_robot = Some(o),
            Outcome::FinetuneOptions(o) => self.finetune_options = Some(o),
            Outcome::MeasurementAblation(o) => self.measurement_ablation = Some(o),
            Outcome::FusionAblation(o) => self.fusion_ablation = Some(o),
            Outcome::HeadAblation(o) => self.head_ablation = Some(o),
            Outcome::Baselines(o) => self.baselines = Some(o),
            Outcome::PathPlanning(o) => self.path_planning = Some(o),
            Outcome::RealImagery(o) => {
                self.real_imagery = Some(o);
                self.real_imagery_skipped = None;
            }
            Outcome::RealImagerySkipped { reason } => {
                self.real_imagery = None;
                self.real_imagery_skipped = Some(reason);
            }
            Outcome::Scaling(o) => self.scaling = Some(o),
            Outcome::Uncertainty(o) => self.uncertainty = Some(o),
            Outcome::ActiveSampling(o) => self.active_sampling = Some(o),
        }
    }
}

/// The share of pixels the transects measure, over the dataset's images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransectCoverage {
    /// Mean share of a fully traversable 256x256 image the transects cover, over the Monte
    /// Carlo's draws (the reference's is about 0.015).
    pub mean: f64,
}

/// Fig. 2: the GP from 1 % uniform samples against the GP from transects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpSampling {
    /// MARE of the GP from 1 % uniform samples, on traversable pixels.
    pub uniform_mare: f64,
    /// MARE of the GP from the transects, on the same maps and pixels.
    pub transect_mare: f64,
}

/// Fig. 5: the pretrained network on the validation images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapBuilding {
    /// MARE on the validation images (untraversable pixels at the fixed cost).
    pub val_mare: f64,
    /// Mean absolute error on the validation images (J/m).
    pub val_mae_j_per_m: f64,
    /// Wall time of the pretraining (s).
    pub train_seconds: f64,
    /// Pretraining steps.
    pub train_steps: u64,
    /// The same training on the ImageNet-pretrained encoder (EfficientNet-Lite0).
    #[serde(default)]
    pub lite_val_mare: Option<f64>,
    /// Wall time of its pretraining, both phases (s).
    #[serde(default)]
    pub lite_train_seconds: Option<f64>,
    /// The pretrained-encoder network after its first phase alone (encoder frozen), before
    /// the phase that trains every weight.
    #[serde(default)]
    pub lite_frozen_val_mare: Option<f64>,
    /// Wall time of that first phase (s).
    #[serde(default)]
    pub lite_frozen_train_seconds: Option<f64>,
}

/// Fig. 6: predicted e along transects the network never saw, against their measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldoutTransects {
    /// Pixel-weighted mean of |predicted - measured| / measured on the held-out transects.
    pub mare: f64,
}

/// Sec. IV-E: the network applied unchanged to a neighbouring cornfield.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimilarArea {
    /// MARE on the neighbouring cornfield's images.
    pub mare: f64,
}

/// Sec. IV-F: the garden and the Husky, before and after fine-tuning, and from scratch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinetuneNewRobot {
    /// MARE on the garden test images, the pretrained network applied directly.
    pub mare_before: f64,
    /// MARE after fine-tuning on the 4 garden images.
    pub mare_after: f64,
    /// The held-out check's and the fine-tuning's wall time together.
    pub seconds: f64,
    /// Fine-tuning steps the held-out check chose (0: the pretrained network kept).
    pub steps: u64,
    /// MARE of a network trained from scratch on the same images with the same budget.
    pub scratch_mare: f64,
    /// The network on the ImageNet-pretrained encoder, applied directly and fine-tuned.
    #[serde(default)]
    pub lite_mare_before: Option<f64>,
    /// Its MARE after fine-tuning on the garden images.
    #[serde(default)]
    pub lite_mare_after: Option<f64>,
    /// The held-out check's and the fine-tuning's wall time together on that encoder (s).
    #[serde(default)]
    pub lite_seconds: Option<f64>,
}

/// The fine-tuning options side by side, per site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinetuneOptions {
    /// The garden (Husky).
    pub garden: SiteOptions,
    /// The real site, when its imagery is there.
    pub dubai: Option<SiteOptions>,
}

/// One site's fine-tuning: applied directly, as before the diagnosis, the study's setting
/// over all the steps, and with the held-out check over that setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteOptions {
    /// MARE of the pretrained network applied directly, on the curves' test crops.
    pub before: f64,
    /// MARE after all the steps of the option as before (batch statistics, all weights).
    pub as_before: f64,
    /// MARE after all the steps of the study's own option.
    pub planned: f64,
    /// MARE of the study's option at the step the held-out check chose.
    pub checked: f64,
    /// The steps the held-out check chose (0: the pretrained network kept).
    pub checked_steps: u64,
}

/// Sec. IV-G: constant and doubled measurements through the same weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasurementAblation {
    /// Mean output with every measurement replaced by 400 J/m (J/m): about 400 when the
    /// network reads its costs from the measurements.
    pub const400_output_mean: f64,
    /// The standard deviation of that output over the same pixels (J/m).
    pub const400_output_sd: f64,
    /// Mean output with the measurements doubled over the original mean output: about 2 when
    /// the output scales with the measurements.
    pub x2_ratio: f64,
}

/// Early against late fusion, the same data and steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FusionAblation {
    /// Validation MARE of early fusion (the image and the measurements in one encoder).
    pub early_mare: f64,
    /// Validation MARE of late fusion (an encoder each).
    pub late_mare: f64,
    /// The same pair on the ImageNet-pretrained encoder.
    #[serde(default)]
    pub lite_early_mare: Option<f64>,
    /// The same, late fusion.
    #[serde(default)]
    pub lite_late_mare: Option<f64>,
}

/// The pooled head against the reference's direct head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadAblation {
    /// The pooled head: soft segments, each taking the mean measurement on it.
    pub pooled: HeadScores,
    /// The pooled head on each pixel's most likely segment (absent in earlier summaries).
    #[serde(default)]
    pub pooled_hard: Option<HeadScores>,
    /// The reference's direct head.
    pub direct: HeadScores,
    /// Each head's error on the similar area against the transects per image (absent in
    /// earlier summaries).
    #[serde(default)]
    pub density: Vec<HeadDensity>,
}

/// The map error with one number of transects per image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DensityPoint {
    /// Transects drawn per image.
    pub transects: usize,
    /// Share of the pixels measured.
    pub measured: f64,
    /// Pixel-weighted mean absolute relative error against the robot's true map.
    pub mare: f64,
}

/// One head's map error against the number of transects per image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadDensity {
    /// The head's name (`train --head`).
    pub head: String,
    /// From the fewest transects to the most.
    pub points: Vec<DensityPoint>,
}

/// A head's validation error, over all pixels, class boundaries and interiors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadScores {
    /// Over every evaluated pixel.
    pub mare: f64,
    /// On class-boundary pixels (within 1 px of another class).
    pub mare_boundary: f64,
    /// Away from class boundaries.
    pub mare_interior: f64,
}

/// The U-Net against the baselines on the validation images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Baselines {
    /// Validation MARE of the U-Net (early fusion) from the transects.
    pub unet_mare: f64,
    /// Validation MARE of the GP from the same transects.
    pub gp_transect_mare: f64,
    /// Validation MARE of the nearest-measurement fill.
    pub nearest_mare: f64,
}

/// Sec. V: paths planned on predicted maps, driven on the true ones (medians, in %).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathPlanning {
    /// Start/goal pairs planned on the scratch encoder's maps, every scene.
    pub pairs: usize,
    /// Median energy the optimal path on the predicted map saves over the shortest path (%).
    pub savings_pct_median: f64,
    /// Median extra energy of that path over the true map's optimal path (%).
    pub regret_pct_median: f64,
    /// Median saving of the true map's optimal path: the most any map can save (%).
    pub true_map_savings_pct_median: f64,
    /// The real held-out site's pairs, when its imagery is there.
    pub real: Option<RealPaths>,
    /// The same pairs planned on the maps of the network on the ImageNet-pretrained encoder.
    #[serde(default)]
    pub lite: Option<PathsOnEncoder>,
}

/// Path planning on one encoder's maps, all scenes and the real site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathsOnEncoder {
    /// Start/goal pairs planned on its maps.
    pub pairs: usize,
    /// Median saving over the shortest path (%).
    pub savings_pct_median: f64,
    /// Median regret against planning on the true map (%).
    pub regret_pct_median: f64,
    /// The real held-out site's pairs, when its imagery is there.
    pub real: Option<RealPaths>,
}

/// Path planning on the real held-out site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealPaths {
    /// Median regret against planning on the true map (%).
    pub regret_pct_median: f64,
    /// Median saving over the shortest path (%).
    pub savings_pct_median: f64,
}

/// The held-out real tiles: applied directly, fine-tuned and the GP, and where the error lies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealImagery {
    /// Test crops of the site's held-out test images.
    pub test_crops: usize,
    /// The crops the GP reconstructs (it fits its hyperparameters per crop).
    pub gp_crops: usize,
    /// MARE of the pretrained network applied directly, on every test crop.
    pub mare_before: f64,
    /// MARE after fine-tuning on the site's 4 images, on every test crop.
    pub mare_after: f64,
    /// MARE applied directly, on the GP's crops.
    pub mare_before_gp_crops: f64,
    /// MARE fine-tuned, on the GP's crops.
    pub mare_after_gp_crops: f64,
    /// MARE of the GP from the same transects, on its crops.
    pub mare_gp: f64,
    /// The networks on the GP's crops with test-time averaging over 8 turns and mirrorings.
    #[serde(default)]
    pub mare_before_averaged_gp_crops: f64,
    /// The same, fine-tuned.
    #[serde(default)]
    pub mare_after_averaged_gp_crops: f64,
    /// MARE on traversable pixels only, applied directly, every test crop.
    pub mare_traversable_before: f64,
    /// The same, fine-tuned.
    pub mare_traversable_after: f64,
    /// MARE on traversable pixels only, fine-tuned, on the GP's crops.
    pub mare_traversable_after_gp_crops: f64,
    /// The GP's MARE on traversable pixels only.
    pub mare_traversable_gp: f64,
    /// Fine-tuning steps the held-out check chose (0: the pretrained network kept).
    pub finetune_steps: u64,
    /// The held-out check's and the fine-tuning's wall time together (s).
    pub finetune_seconds: f64,
    /// Shares of the error: wrong traversability, class boundaries, interiors.
    pub error_share_traversability_before: f64,
    /// Wrong traversability's share of the fine-tuned map's error.
    pub error_share_traversability_after: f64,
    /// Class boundaries' share of the fine-tuned map's error.
    pub error_share_boundary_after: f64,
    /// Class interiors' share of the fine-tuned map's error.
    pub error_share_interior_after: f64,
    /// Measured pixels the map calls untraversable.
    pub measured_blocked_before: f64,
    /// The same share after fine-tuning.
    pub measured_blocked_after: f64,
    /// Pixels whose traversability the map gets wrong (either way), a share of the scored ones.
    #[serde(default)]
    pub wrong_traversability_pixels_before: Option<f64>,
    /// The same, fine-tuned.
    #[serde(default)]
    pub wrong_traversability_pixels_after: Option<f64>,
    /// The same site on the network with the ImageNet-pretrained encoder.
    #[serde(default)]
    pub lite: Option<RealEncoder>,
    /// The networks on the held-out test images resampled by [`crate::experiments::real_imagery::scale_change::FACTORS`].
    #[serde(default)]
    pub scale_change: Vec<ScaleChange>,
}

/// The real held-out site on one encoder's network: applied directly and fine-tuned (its own
/// held-out check), on every test crop and on the GP's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealEncoder {
    /// MARE applied directly, on every test crop.
    pub mare_before: f64,
    /// MARE fine-tuned, on every test crop.
    pub mare_after: f64,
    /// MARE applied directly, on the GP's crops.
    pub mare_before_gp_crops: f64,
    /// MARE fine-tuned, on the GP's crops.
    pub mare_after_gp_crops: f64,
    /// Fine-tuning steps its held-out check chose (0: the pretrained network kept).
    pub finetune_steps: u64,
    /// Its held-out check's and fine-tuning's wall time together (s).
    pub finetune_seconds: f64,
    /// Wrong traversability's share of the error, applied directly.
    pub error_share_traversability_before: f64,
    /// Wrong traversability's share of the error, fine-tuned.
    pub error_share_traversability_after: f64,
    /// Pixels whose traversability the map gets wrong, a share of the scored ones: applied
    /// directly.
    pub wrong_traversability_pixels_before: f64,
    /// The same, fine-tuned.
    pub wrong_traversability_pixels_after: f64,
    /// After the first pretraining phase alone (encoder frozen), applied directly.
    #[serde(default)]
    pub frozen_mare_before: Option<f64>,
    /// The share of pixels whose traversability that network gets wrong.
    #[serde(default)]
    pub frozen_wrong_traversability_pixels_before: Option<f64>,
}

/// Inference and planning as the map grows, and the streamed orthophoto.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scaling {
    /// Side of the largest mosaic (px, square); `None` without a size in the profile.
    pub largest_side_px: Option<usize>,
    /// Wall time of tiled inference on it (s).
    pub largest_inference_seconds: Option<f64>,
    /// Peak heap of that inference above what was held before it (MiB).
    pub largest_inference_peak_mib: Option<f64>,
    /// The orthophoto streamed from a tiled GeoTIFF.
    pub orthophoto: Figures,
}

/// How far the maps' stated uncertainty holds on images no network trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// One row per site and method, as `tables/uncertainty.csv`.
    pub rows: Vec<UncertaintyRow>,
}

/// One method's intervals on one site's test images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UncertaintyRow {
    /// `synthetic` or `real`.
    pub site: String,
    /// The network on an encoder, or the GP.
    pub method: String,
    /// `calibrated` (on other images) or `gaussian` (the sd read as stated).
    pub intervals: String,
    /// Share of the test pixels inside the 50 % interval.
    pub inside_50: f64,
    /// Share inside the 90 % interval (the target: 0.85 to 0.95).
    pub inside_90: f64,
    /// Whether the error falls below a random order's at every share of pixels dropped.
    pub sparsification_below_random: bool,
    /// The untraversable probability's fitted Platt scaling (a, b) (the network only).
    pub platt: Option<(f64, f64)>,
}

/// Where to drive next: four rules adding transects round by round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveSampling {
    /// One row per site and rule, as `tables/active_sampling_summary.csv`.
    pub rules: Vec<ActiveRule>,
    /// Per site: the share of planned paths whose true energy fell inside their 90 %
    /// interval (half-widths summed along the path).
    pub path_inside_90: Vec<(String, f64)>,
}

/// One rule's standing on one site after its last round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveRule {
    /// `synthetic` or `real`.
    pub site: String,
    /// `random`, `gp_variance`, `network_uncertainty` or `suggest`.
    pub rule: String,
    /// Metres driven (transects and travel), mean over the images.
    pub final_metres: f64,
    /// Map error after the last round.
    pub final_mare: f64,
    /// The metres at which its error first reached random transects' final error; `None`
    /// when it never did.
    pub metres_to_random_final: Option<f64>,
    /// The same over random's own final metres (the target for `suggest`: at most 0.5).
    pub share_of_random_metres: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outcome_survives_its_stage_record_and_replaces_the_earlier_one() {
        let old = Outcome::FusionAblation(FusionAblation {
            early_mare: 0.04,
            late_mare: 0.05,
            lite_early_mare: None,
            lite_late_mare: None,
        });
        let new = FusionAblation {
            early_mare: 0.03,
            late_mare: 0.06,
            lite_early_mare: Some(0.02),
            lite_late_mare: Some(0.025),
        };
        let text = serde_json::to_string(&Outcome::FusionAblation(new.clone())).unwrap();
        assert!(text.contains(r#""experiment":"fusion_ablation""#), "{text}");
        let mut results = Results::default();
        results.record(old);
        results.record(serde_json::from_str(&text).unwrap());
        assert_eq!(results.fusion_ablation, Some(new));
        assert_eq!(results.map_building, None);
    }

    #[test]
    fn a_skipped_real_imagery_run_clears_the_earlier_numbers() {
        let mut results = Results::default();
        results.record(Outcome::RealImagerySkipped {
            reason: "no folder".into(),
        });
        assert_eq!(results.real_imagery_skipped.as_deref(), Some("no folder"));
        assert!(results.real_imagery.is_none());
        let back: Results =
            serde_json::from_value(serde_json::to_value(&results).unwrap()).unwrap();
        assert_eq!(back, results);
    }
}

/// One network's error on the real test images resampled by one factor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleChange {
    /// The network, as the table names it.
    pub network: String,
    /// Pixel-size factor of the resampling (2: twice the pixels per ground metre).
    pub factor: f64,
    /// Test crops at this factor.
    pub crops: usize,
    /// MARE on them (untraversable pixels at the fixed cost).
    pub mare: f64,
    /// Pixels whose traversability the map gets wrong, a share of the scored ones.
    pub wrong_traversability_pixels: f64,
}
