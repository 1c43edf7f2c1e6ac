//! Flags shared by several subcommands: the robot, the network, sampling, schedules and
//! the common `--seed`, `--device`, `--json`.

use clap::{Args, ValueEnum};
use energymap_model::{Backbone, Fusion, Head, TrainConfig, Trainable};

#[derive(Args)]
pub(crate) struct RobotArg {
    /// A built-in profile (rover, husky), a profile TOML file, or a cost key of the labelled
    /// folder's classes.toml.
    #[arg(long)]
    pub(crate) robot: String,
}

#[derive(Args)]
pub(crate) struct NetArgs {
    /// U-Net base width (channels of the first level, 1 to 512).
    #[arg(long, default_value_t = 16, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=512))]
    pub(crate) width: usize,
    /// U-Net depth (poolings, 1 to 10; default 4, and 5 with the pretrained encoder, which
    /// takes no other); image sides must be multiples of 2^depth.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=10))]
    pub(crate) depth: Option<usize>,
    /// scratch: the U-Net's own encoder, trained from nothing; efficientnet-lite0: the
    /// ImageNet-pretrained EfficientNet-Lite0 (fetched once by `energymap weights fetch`, or on
    /// first use). Checkpoints record it: finetune, predict and eval need no flag.
    #[arg(long, default_value = "scratch")]
    pub(crate) encoder: Backbone,
    /// early: RGB and measurements enter the first convolution together; late: separate
    /// encoders, concatenated at every level and fused in the decoder.
    #[arg(long, default_value = "early")]
    pub(crate) fusion: Fusion,
    /// pooled: soft segments, each taking the mean of the measurements on it, the direct
    /// value where nothing on a segment was measured (lower error than direct after the same
    /// training: `cargo xtask reproduce` measures both); direct: e per pixel from a 1x1
    /// convolution (the reference); pooled-hard: pooled, each pixel taking its most likely
    /// segment's measurements alone (no mixing in of other segments' measurements, so more
    /// transects do not make the map worse).
    #[arg(long, default_value = "pooled")]
    pub(crate) head: Head,
}

#[derive(Args)]
pub(crate) struct SamplingArgs {
    /// Crop side (px) the labelled images are cut into (16 to 8192).
    #[arg(long, default_value_t = 256, allow_negative_numbers = true, value_parser = crate::flags::int_in(16..=8192))]
    pub(crate) size: usize,
    /// Ground sample distance (m/px) the network works at: plain images are taken to be at
    /// it, and georeferenced ones (GeoTIFF, world file) at another GSD are resampled to it
    /// before cropping.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    pub(crate) gsd: f32,
}

#[derive(Args)]
pub(crate) struct ScheduleArgs {
    /// Optimiser steps in all (a resumed run counts the steps already taken).
    #[arg(long, default_value_t = 2000, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    pub(crate) steps: u64,
    /// Stop after this many minutes of wall time (after the current step, with a checkpoint).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    pub(crate) minutes: Option<f64>,
    /// Steps per epoch: a validation pass and a metrics.csv row after each.
    #[arg(long, default_value_t = 50, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    pub(crate) steps_per_epoch: u64,
    /// Checkpoint every this many steps (0: only at the end, on Ctrl-C and on --minutes).
    #[arg(long, default_value_t = 200, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    pub(crate) checkpoint_every: u64,
    /// Images per step (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    pub(crate) batch: usize,
    /// Adam step size (a positive number).
    #[arg(long, default_value_t = 1e-4, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    pub(crate) lr: f64,
    /// Step-size schedule over --steps: `cosine` decays it to a twentieth by the last step
    /// (a run stopped early by --minutes stops partway down), `constant` keeps it.
    #[arg(long, value_enum, default_value_t = Decay::Cosine)]
    pub(crate) lr_decay: Decay,
}

impl ScheduleArgs {
    /// The training configuration these flags set (the rest as [`TrainConfig::default`]).
    pub(crate) fn train_config(&self) -> TrainConfig {
        TrainConfig {
            learning_rate: self.lr,
            batch_size: self.batch.max(1),
            ..TrainConfig::default()
        }
    }
}

/// Fine-tuning's schedule: the defaults are the best setting measured by `cargo xtask
/// reproduce`'s `finetune_options` (docs/journal/2026-12-15-fine-tuning.md), sized to finish within 5 minutes on
/// 2 CPU cores at 256 px.
#[derive(Args)]
pub(crate) struct FinetuneScheduleArgs {
    /// The most optimiser steps on all images (the held-out check may choose fewer, or none).
    #[arg(long, default_value_t = 60, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    pub(crate) steps: u64,
    /// Held-out check: fold f fine-tunes on all images but every --folds-th (from f) and
    /// measures those along fresh transects every --check-every steps; the step count with the
    /// lowest mean error is then taken on all images, and none when no step beats the
    /// pretrained network by --min-gain. 0 skips the check and takes --steps.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=64))]
    pub(crate) folds: usize,
    /// Steps between two looks of the held-out check.
    #[arg(long, default_value_t = 15, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    pub(crate) check_every: u64,
    /// Transect draws over each held-out crop.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=64))]
    pub(crate) holdout_draws: usize,
    /// The share of the pretrained network's held-out error that fine-tuning must save for
    /// the check to take it (0 to below 1): a smaller gain is within the check's noise.
    #[arg(long, default_value_t = energymap_model::DEFAULT_MIN_GAIN, allow_negative_numbers = true, value_parser = crate::flags::share_below_one)]
    pub(crate) min_gain: f64,
    /// Batch norm: `frozen` normalises by the pretrained running statistics (its scale and
    /// shift still learn); `trained` normalises by each batch of the few images and moves the
    /// running statistics toward them, which made fine-tuned maps worse.
    #[arg(long, value_enum, default_value_t = BatchNormMode::Frozen)]
    pub(crate) batch_norm: BatchNormMode,
    /// What learns: all, decoder (and head), head.
    #[arg(long, value_enum, default_value_t = TrainableArg::All)]
    pub(crate) trainable: TrainableArg,
    /// Pull toward the pretrained weights after every step (a fraction, 0 to 1; L2-SP).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f64)]
    pub(crate) pull: f64,
    /// Stop after this many minutes of wall time (after the current step, with a checkpoint).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    pub(crate) minutes: Option<f64>,
    /// Steps per epoch: a metrics.csv row after each.
    #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    pub(crate) steps_per_epoch: u64,
    /// Checkpoint every this many steps (0: only at the end, on Ctrl-C and on --minutes).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    pub(crate) checkpoint_every: u64,
    /// Images per step (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    pub(crate) batch: usize,
    /// Adam step size (a positive number), reached after --warmup steps (6e-4 beat 3e-4 and
    /// 1e-4 on both of the study's full-profile sites; see docs/journal/2026-12-15-fine-tuning.md).
    #[arg(long, default_value_t = 6e-4, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    pub(crate) lr: f64,
    /// Steps of a linear warm-up to --lr (0: the full step size from the first step, which
    /// can knock the pretrained network off course: see the study's finetune_options).
    #[arg(long, default_value_t = 15, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    pub(crate) warmup: u64,
}

impl FinetuneScheduleArgs {
    pub(crate) fn schedule_args(&self) -> ScheduleArgs {
        ScheduleArgs {
            steps: self.steps,
            minutes: self.minutes,
            steps_per_epoch: self.steps_per_epoch,
            checkpoint_every: self.checkpoint_every,
            batch: self.batch,
            lr: self.lr,
            lr_decay: Decay::Constant,
        }
    }

    pub(crate) fn train_config(&self) -> TrainConfig {
        TrainConfig {
            freeze_batch_norm: self.batch_norm == BatchNormMode::Frozen,
            trainable: match self.trainable {
                TrainableArg::All => Trainable::All,
                TrainableArg::Decoder => Trainable::Decoder,
                TrainableArg::Head => Trainable::Head,
            },
            pull_to_start: self.pull,
            ..self.schedule_args().train_config()
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum BatchNormMode {
    Frozen,
    Trained,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum TrainableArg {
    All,
    Decoder,
    Head,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Decay {
    Cosine,
    Constant,
}

#[derive(Args)]
pub(crate) struct CommonArgs {
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// cpu (default), or a GPU backend compiled in with a cargo feature: wgpu, cuda[:N].
    /// `train` takes several, comma-separated (cuda:0,cuda:1), and splits each batch over them.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Costs {
    Randomised,
    Fixed,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Augmentation {
    Real,
    Turns,
    None,
}

impl From<Augmentation> for energymap_model::Augment {
    fn from(a: Augmentation) -> Self {
        match a {
            Augmentation::Real => Self::real_imagery(),
            Augmentation::Turns => Self::geometric(),
            Augmentation::None => Self::none(),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Method {
    Unet,
    Gp,
}
