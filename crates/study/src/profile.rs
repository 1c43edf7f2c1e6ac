//! The study's scale knobs, quick and full: steps, crop sizes, counts, step sizes.

use energymap_model::{Backbone, Fusion, Head, LrDecay, TrainConfig, Trainable, UNetConfig};
use serde::Serialize;

/// The scale knobs of a profile.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Profile {
    pub net: UNetConfig,
    /// The same network on the ImageNet-pretrained encoder (EfficientNet-Lite0), trained on the
    /// same examples and steps, reported beside it.
    #[serde(default = "lite_net")]
    pub lite_net: UNetConfig,
    /// What of [`Self::lite_net`] learns in pretraining: the decoder alone keeps the ImageNet
    /// encoder and its batch norm as they are.
    #[serde(default)]
    pub lite_trainable: Trainable,
    /// Steps of a second pretraining phase of [`Self::lite_net`] after the first: every
    /// weight learns (batch norm keeps its ImageNet statistics, batches of 4 being too few to
    /// estimate them), at [`Self::lite_unfrozen_learning_rate`], so the encoder adapts to
    /// overhead imagery without losing what ImageNet taught it. 0: no second phase.
    #[serde(default)]
    pub lite_unfrozen_steps: u64,
    /// The second phase's step size (cosine decay as the first).
    #[serde(default = "lite_unfrozen_learning_rate")]
    pub lite_unfrozen_learning_rate: f64,
    /// The second phase's weight of the untraversable cross-entropy (the first keeps
    /// [`TrainConfig`]'s default, as the scratch network): where the encoder learns, a larger
    /// weight turns its features toward telling walls and water from ground.
    #[serde(default = "default_untraversable_weight")]
    pub lite_unfrozen_untraversable_weight: f32,
    /// Side of the random training crops of the labelled cornfield-train images (px).
    pub train_size: usize,
    /// Optimiser steps (a step budget, not a time budget, so a run is deterministic given
    /// its seed).
    pub train_steps: u64,
    pub learning_rate: f64,
    pub batch: usize,
    pub steps_per_epoch: u64,
    pub finetune_steps: u64,
    /// The study's fine-tuning step size (reached after a warm-up over a quarter of the steps).
    pub finetune_learning_rate: f64,
    /// Random start/goal pairs per scene set.
    pub path_pairs: usize,
    pub scaling_sizes: Vec<usize>,
    /// Side of the orthophoto streamed from a tiled GeoTIFF in `scaling` (px).
    pub orthophoto_side: usize,
    /// Share of the pretraining examples drawn from the real tiles (the rest synthetic).
    pub real_share: f64,
    /// Test crops per held-out real image at most (of those tiling it).
    pub real_crops_per_image: usize,
    /// Test crops of each site in `finetune_options`' curves at most.
    pub options_test_crops: usize,
    /// Real test crops the GP reconstructs at most (an even spread).
    pub gp_test_crops: usize,
    /// Test images per site in `active_sampling`, and its rounds of 2 transects each.
    #[serde(default = "active_images")]
    pub active_images: usize,
    #[serde(default = "active_rounds")]
    pub active_rounds: usize,
}

fn active_images() -> usize {
    4
}

fn active_rounds() -> usize {
    5
}

impl Profile {
    pub fn quick() -> Self {
        Self {
            net: UNetConfig {
                base_width: 16,
                depth: 4,
                fusion: Fusion::Early,
                head: Head::Pooled,
                ..UNetConfig::default()
            },
            lite_net: lite_net(),
            lite_trainable: Trainable::Decoder,
            lite_unfrozen_steps: 25,
            lite_unfrozen_learning_rate: lite_unfrozen_learning_rate(),
            lite_unfrozen_untraversable_weight: LITE_UNTRAVERSABLE_WEIGHT,
            train_size: 128,
            train_steps: 100,
            learning_rate: 1e-3,
            batch: 4,
            steps_per_epoch: 25,
            finetune_steps: 8,
            finetune_learning_rate: 1e-4,
            path_pairs: 12,
            scaling_sizes: vec![256, 512, 1024],
            orthophoto_side: 2048,
            real_share: 0.5,
            real_crops_per_image: 16,
            options_test_crops: 32,
            gp_test_crops: 48,
            active_images: active_images(),
            active_rounds: active_rounds(),
        }
    }

    /// The reference's scale: width 16, 256 px, about an hour of training here (700 steps of
    /// 4 images at about 0.8 images/s; Adam 1e-3 with cosine decay as in the quick profile,
    /// not the reference's 1e-4, since this budget is a small fraction of the reference's GPU
    /// hour), fine-tuning at most 60 steps at 6e-4 after a 15-step warm-up (garden 2.46 %,
    /// 2.23 %, 1.82 % and real held-out tiles 4.55 %, 4.41 %, 4.25 % at 1e-4, 3e-4, 6e-4; the
    /// quick profile's 8 steps keep 1e-4, where 3e-4 spiked in the first steps).
    pub fn full() -> Self {
        Self {
            net: UNetConfig {
                base_width: 16,
                depth: 4,
                fusion: Fusion::Early,
                head: Head::Pooled,
                ..UNetConfig::default()
            },
            lite_net: lite_net(),
            lite_trainable: Trainable::Decoder,
            lite_unfrozen_steps: 300,
            lite_unfrozen_learning_rate: lite_unfrozen_learning_rate(),
            lite_unfrozen_untraversable_weight: LITE_UNTRAVERSABLE_WEIGHT,
            train_size: 256,
            train_steps: 700,
            learning_rate: 1e-3,
            batch: 4,
            steps_per_epoch: 50,
            finetune_steps: 60,
            finetune_learning_rate: 6e-4,
            path_pairs: 100,
            scaling_sizes: vec![256, 512, 1024, 2048, 4096],
            // About 1,369 tiles, 5 minutes here; the 32,768 px square (21,609 tiles, 80
            // minutes) is `cargo xtask orthophoto`'s, which would take most of the full
            // study's 2-hour budget by itself.
            orthophoto_side: 8192,
            real_share: 0.5,
            real_crops_per_image: usize::MAX,
            options_test_crops: 96,
            gp_test_crops: 96,
            // 2 to 16 transects: the reference draws 6 to 16.
            active_images: 12,
            active_rounds: 7,
        }
    }
}

/// How the networks on the ImageNet-pretrained encoder pretrain. Both run the profile's two
/// phases with the same steps and step sizes; they differ in what learns in the first.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum EncoderSchedule {
    /// The encoder and its batch norm frozen while the decoder learns, then every weight at
    /// a tenth of the step size (the study's schedule).
    #[default]
    FrozenFirst,
    /// Every weight learning from the first step (batch norm keeping its ImageNet
    /// statistics), as a PyTorch user fine-tuning a segmentation model would start.
    Unfrozen,
}

impl std::str::FromStr for EncoderSchedule {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s {
            "frozen-first" => Ok(Self::FrozenFirst),
            "unfrozen" => Ok(Self::Unfrozen),
            other => Err(format!(
                "unknown encoder schedule {other:?}: frozen-first or unfrozen"
            )),
        }
    }
}

impl Profile {
    /// What learns in the first pretraining phase of the pretrained-encoder networks, for
    /// tables and logs.
    pub(crate) fn lite_first_phase(&self) -> &'static str {
        match self.lite_trainable {
            Trainable::All => "every weight learning",
            Trainable::Decoder => "encoder frozen",
            Trainable::Head => "the head alone",
        }
    }

    /// Both phases of that pretraining, for tables and logs.
    pub(crate) fn lite_schedule(&self) -> &'static str {
        match self.lite_trainable {
            Trainable::All => "all learning, then at a tenth of the step size",
            Trainable::Decoder => "frozen, then all learning",
            Trainable::Head => "head alone, then all learning",
        }
    }
}

/// The study's network on the pretrained encoder: early fusion (the measurement channel a
/// zero-initialised fourth input of the pretrained stem), the pooled head, decoder width 16.
pub(crate) fn lite_net() -> UNetConfig {
    UNetConfig {
        base_width: 16,
        depth: energymap_model::LITE0_DEPTH,
        fusion: Fusion::Early,
        head: Head::Pooled,
        encoder: Backbone::EfficientNetLite0,
    }
}

/// [`Profile::lite_unfrozen_learning_rate`]'s default: a tenth of the first phase's, the
/// usual drop when a pretrained encoder starts learning.
pub(crate) fn lite_unfrozen_learning_rate() -> f64 {
    1e-4
}

/// [`Profile::lite_unfrozen_untraversable_weight`] of both profiles.
pub(crate) const LITE_UNTRAVERSABLE_WEIGHT: f32 = 0.1;

pub(crate) fn default_untraversable_weight() -> f32 {
    TrainConfig::default().untraversable_weight
}

/// The step-size schedule of the trainings (part of their stage inputs).
pub(crate) const TRAIN_DECAY: LrDecay = LrDecay::Cosine { floor: 0.05 };

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_schedules_parse_and_an_unknown_one_names_the_choices() {
        assert_eq!("unfrozen".parse(), Ok(EncoderSchedule::Unfrozen));
        assert_eq!("frozen-first".parse(), Ok(EncoderSchedule::FrozenFirst));
        let e = "thawed".parse::<EncoderSchedule>().unwrap_err();
        assert!(e.contains("frozen-first or unfrozen"), "{e}");
    }
}
