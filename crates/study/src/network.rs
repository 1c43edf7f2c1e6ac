//! The experiments of the trained network: map building (and the learning curve), held-out
//! transects, the similar area, fine-tuning for a new robot, the measurement and fusion
//! ablations, the baselines table and real imagery.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result};
use energymap_data::measure::simulate_transects;
use energymap_data::transect::{TransectSet, uniform_samples};
use energymap_data::{Grid, Measurement, Measurements, RobotProfile};
use energymap_eval::{
    BreakdownAccumulator, ErrorBreakdown, MapMetrics, MetricsAccumulator, heldout_consistency,
    map_metrics,
};
use energymap_formats::io::write_png;
use energymap_formats::viz::{colour_map, overlay_measurements, side_by_side, stacked};
use energymap_grid::EnergyMap;
use energymap_model::{
    Augment, Backbone, CostRandomisation, Device, EnergyNet, EpochRecord, Example, ExampleSource,
    Fusion, Head, LrDecay, Mixture, RunEnv, SceneSource, Schedule, TrainConfig, Trainable, Trainer,
    UNetConfig, evaluate, truth_of,
};
use energymap_pipeline::{
    Bar, GpPredictor, Stage, StageState, TrainingRun, finished_records, measured, open_trainer,
    predict_batched,
};
use energymap_plot::{LineChart, Series, line_chart, titled, with_colour_bar};
use energymap_synthetic::{DatasetConfig, image_seed};
use energymap_synthetic::{Sample, SampleConfig};
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::json;

use crate::results::{
    Baselines, FinetuneNewRobot, FusionAblation, HeadAblation, HeadScores, HeldoutTransects,
    MapBuilding, MeasurementAblation, Outcome, RealEncoder, RealImagery, SimilarArea,
};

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
        }
    }
}

/// The study's network on the pretrained encoder: early fusion (the measurement channel a
/// zero-initialised fourth input of the pretrained stem), the pooled head, decoder width 16.
fn lite_net() -> UNetConfig {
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
fn lite_unfrozen_learning_rate() -> f64 {
    1e-4
}

/// [`Profile::lite_unfrozen_untraversable_weight`] of both profiles.
const LITE_UNTRAVERSABLE_WEIGHT: f32 = 0.1;

fn default_untraversable_weight() -> f32 {
    TrainConfig::default().untraversable_weight
}

/// The step-size schedule of the trainings (part of their stage inputs).
const TRAIN_DECAY: LrDecay = LrDecay::Cosine { floor: 0.05 };

/// What the network experiments share: the device, the dataset, the trained networks.
pub struct Context {
    pub out: PathBuf,
    pub profile: Profile,
    pub dataset: DatasetConfig,
    pub seed: u64,
    pub force: bool,
    pub device: Device,
    /// The real labelled imagery, when its folder is there.
    pub real: Option<super::real::RealImagery>,
    pretrained: Option<Trained>,
    /// [`Profile::lite_net`], trained: after its first (frozen) phase, and after both.
    lite_frozen: Option<Trained>,
    lite: Option<Trained>,
    finetuned: Option<EnergyNet>,
    /// The held-out checks run so far: (site key, plan seed, encoder) and what each chose.
    checks: Vec<((&'static str, u64, Backbone), energymap_model::StepChoice)>,
}

/// A trained network and how its training went.
#[derive(Clone)]
pub struct Trained {
    pub net: EnergyNet,
    pub records: Vec<EpochRecord>,
    pub seconds: f64,
    pub steps: u64,
}

impl Trained {
    /// This training continued by `next` (a later phase from this one's network): `next`'s
    /// network, both phases' records on one step and time axis, their steps and time summed.
    fn followed_by(self, next: Trained) -> Trained {
        let (steps, seconds) = (self.steps, self.seconds);
        let epochs = self.records.last().map_or(0, |r| r.epoch);
        let mut records = self.records;
        records.extend(next.records.into_iter().map(|r| EpochRecord {
            epoch: r.epoch + epochs,
            step: r.step + steps,
            seconds: r.seconds + seconds,
            ..r
        }));
        Trained {
            net: next.net,
            records,
            seconds: seconds + next.seconds,
            steps: steps + next.steps,
        }
    }
}

/// One pretraining phase: what learns, at which step size, for how many steps, and the
/// phase (by its model name) whose network it continues.
struct Phase<'a> {
    trainable: Trainable,
    freeze_batch_norm: bool,
    untraversable_weight: f32,
    learning_rate: f64,
    steps: u64,
    after: Option<(&'a str, &'a Phase<'a>)>,
}

impl Phase<'_> {
    /// The profile's pretraining from the seed, with `trainable` learning.
    fn first(p: &Profile, trainable: Trainable) -> Phase<'static> {
        Phase {
            trainable,
            freeze_batch_norm: false,
            untraversable_weight: default_untraversable_weight(),
            learning_rate: p.learning_rate,
            steps: p.train_steps,
            after: None,
        }
    }

    fn train_config(&self, batch: usize) -> TrainConfig {
        TrainConfig {
            learning_rate: self.learning_rate,
            batch_size: batch,
            trainable: self.trainable,
            freeze_batch_norm: self.freeze_batch_norm,
            untraversable_weight: self.untraversable_weight,
            ..TrainConfig::default()
        }
    }
}

impl Context {
    pub fn new(
        out: &Path,
        profile: Profile,
        dataset: DatasetConfig,
        seed: u64,
        force: bool,
        device: Device,
        real: Option<super::real::RealImagery>,
    ) -> Self {
        Self {
            out: out.to_path_buf(),
            profile,
            dataset,
            seed,
            force,
            device,
            real,
            pretrained: None,
            lite_frozen: None,
            lite: None,
            finetuned: None,
            checks: Vec::new(),
        }
    }

    /// The early-fusion network pretrained on the cornfield-train split and the real
    /// pretraining tiles (trained once, then
    /// reused; a finished training with the same inputs is loaded instead of redone).
    pub fn pretrained(&mut self) -> Result<Trained> {
        if let Some(t) = &self.pretrained {
            return Ok(t.clone());
        }
        let config = self.profile.net.clone();
        let t = self.train_fresh("early", &config)?;
        self.pretrained = Some(t.clone());
        Ok(t)
    }

    /// The pretrained network on `encoder`: [`Self::pretrained`], or the same training on
    /// the ImageNet-pretrained encoder ([`Profile::lite_net`]), both its phases.
    pub fn pretrained_on(&mut self, encoder: Backbone) -> Result<Trained> {
        match encoder {
            Backbone::Scratch => self.pretrained(),
            Backbone::EfficientNetLite0 => {
                if let Some(t) = &self.lite {
                    return Ok(t.clone());
                }
                let config = self.profile.lite_net.clone();
                let (frozen, both) = self.train_lite("lite-early", &config)?;
                self.lite_frozen = Some(frozen);
                self.lite = Some(both.clone());
                Ok(both)
            }
        }
    }

    /// [`Profile::lite_net`] after its first pretraining phase alone (what learns:
    /// [`Profile::lite_trainable`]).
    pub fn lite_frozen(&mut self) -> Result<Trained> {
        self.pretrained_on(Backbone::EfficientNetLite0)?;
        Ok(self
            .lite_frozen
            .clone()
            .expect("set with the pretrained network"))
    }

    /// A network of `config` from the seed, every weight learning, as the profile pretrains.
    fn train_fresh(&self, name: &str, config: &UNetConfig) -> Result<Trained> {
        self.train(
            name,
            config,
            &Phase::first(&self.profile, Trainable::All),
            None,
        )
    }

    /// A network on the pretrained encoder in the profile's two phases, into `models/<name>/`
    /// and `models/<name>-unfrozen/`: the first phase's network and the final one (the same
    /// without a second phase).
    fn train_lite(&self, name: &str, config: &UNetConfig) -> Result<(Trained, Trained)> {
        let p = &self.profile;
        let first = Phase::first(p, p.lite_trainable);
        let frozen = self.train(name, config, &first, None)?;
        if p.lite_unfrozen_steps == 0 {
            return Ok((frozen.clone(), frozen));
        }
        let second = Phase {
            trainable: Trainable::All,
            freeze_batch_norm: true,
            untraversable_weight: p.lite_unfrozen_untraversable_weight,
            learning_rate: p.lite_unfrozen_learning_rate,
            steps: p.lite_unfrozen_steps,
            after: Some((name, &first)),
        };
        let next = self.train(&format!("{name}-unfrozen"), config, &second, Some(&frozen))?;
        Ok((frozen.clone(), frozen.followed_by(next)))
    }

    /// The held-out check of `plan` on `site`, from the pretrained network on `encoder`: run
    /// once per site, seed and encoder in one run of the study, so that `finetune_options`
    /// scores the very choice the study's own fine-tuning makes without paying for the check
    /// again. The second value says whether an earlier experiment ran it (its `seconds` are
    /// that run's).
    pub fn held_out_check(
        &mut self,
        site: &super::adaptation::Site,
        plan: &energymap_model::FinetunePlan,
        encoder: Backbone,
        progress: &mut dyn FnMut(energymap_model::Progress),
    ) -> Result<(energymap_model::StepChoice, bool)> {
        let key = (site.key, plan.seed, encoder);
        if let Some((_, choice)) = self.checks.iter().find(|(k, _)| *k == key) {
            return Ok((choice.clone(), true));
        }
        let net = self.pretrained_on(encoder)?.net;
        let choice =
            energymap_model::choose_steps(&net, site.new_site(), plan, &self.device, progress)?;
        self.checks.push((key, choice.clone()));
        Ok((choice, false))
    }

    /// The pretrained network on `encoder` fine-tuned on `site` as the study fine-tunes
    /// ([`super::adaptation::plan_for`]): the held-out check (once per site, seed and encoder),
    /// then the steps it chose, scored on `test`, with its checkpoint under `relative` (emptied
    /// first).
    pub fn adapted_on(
        &mut self,
        site: &super::adaptation::Site,
        encoder: Backbone,
        test: &[Example],
        relative: &str,
        progress: &mut dyn FnMut(energymap_model::Progress),
    ) -> Result<energymap_model::Adapted> {
        let net = self.pretrained_on(encoder)?.net;
        let dir = self.out.join(relative);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let plan = super::adaptation::plan_for(self, site.seed, encoder);
        let (choice, _) = self.held_out_check(site, &plan, encoder, progress)?;
        Ok(energymap_model::finetune_chosen(
            net,
            site.new_site(),
            &plan,
            choice,
            test,
            Some(&dir),
            &self.device,
            progress,
        )?)
    }

    /// The pretrained network fine-tuned on the 4 garden images (Husky), from
    /// `finetune_new_robot`, or the pretrained one when that experiment did not run.
    pub fn garden_net(&mut self) -> Result<EnergyNet> {
        if let Some(n) = &self.finetuned {
            return Ok(n.clone());
        }
        self.saved_or_pretrained("models/finetuned/model.bpk")
    }

    /// [`Self::garden_net`] on `encoder`: the pretrained-encoder network as
    /// `finetune_new_robot` fine-tuned it, or as pretrained.
    pub fn garden_net_on(&mut self, encoder: Backbone) -> Result<EnergyNet> {
        match encoder {
            Backbone::Scratch => self.garden_net(),
            Backbone::EfficientNetLite0 => {
                self.saved_or_pretrained_on("models/finetuned-lite/model.bpk", encoder)
            }
        }
    }

    /// The network on `encoder` an earlier experiment saved at `relative` (under the
    /// output), or the pretrained one when that experiment did not run.
    pub fn saved_or_pretrained_on(
        &mut self,
        relative: &str,
        encoder: Backbone,
    ) -> Result<EnergyNet> {
        let saved = self.out.join(relative);
        if energymap_model::checkpoint_exists(&saved) {
            let config = match encoder {
                Backbone::Scratch => &self.profile.net,
                Backbone::EfficientNetLite0 => &self.profile.lite_net,
            };
            return Ok(EnergyNet::load(&saved, Some(config), &self.device)?.0);
        }
        Ok(self.pretrained_on(encoder)?.net)
    }

    /// The network an earlier experiment saved at `relative` (under the output), or the
    /// pretrained one when that experiment did not run.
    pub fn saved_or_pretrained(&mut self, relative: &str) -> Result<EnergyNet> {
        let saved = self.out.join(relative);
        if energymap_model::checkpoint_exists(&saved) {
            return Ok(EnergyNet::load(&saved, Some(&self.profile.net), &self.device)?.0);
        }
        Ok(self.pretrained()?.net)
    }

    fn rover(&self) -> Result<RobotProfile> {
        Ok(self.dataset.robot_of("cornfield-train")?)
    }

    /// Trains a network of `config` on the cornfield-train split mixed with the real
    /// pretraining tiles (randomised Rover costs on both), validated on `cornfield-val`, into
    /// `models/<name>/`, as `phase` says: from the seed, or continuing `start` (the network of
    /// the phase before); resumes a run cut short.
    fn train(
        &self,
        name: &str,
        config: &UNetConfig,
        phase: &Phase<'_>,
        start: Option<&Trained>,
    ) -> Result<Trained> {
        let dir = self.out.join("models").join(name);
        let p = &self.profile;
        let train = phase.train_config(p.batch);
        let inputs = self.phase_inputs(config, phase);
        let stage = Stage::new(&dir.join("stage.json"), &inputs);
        let state = stage.state(self.force);
        if state == StageState::Fresh {
            let _ = std::fs::remove_dir_all(&dir);
        }
        std::fs::create_dir_all(&dir)?;
        let robot = self.rover()?;
        let validation = self.examples("cornfield-val")?;
        let resume = energymap_model::checkpoint_exists(&dir.join("model.bpk"));
        let mut trainer = match start {
            Some(from) if !resume => Trainer::new(from.net.clone(), train, &self.device),
            _ => open_trainer(&dir, resume, config, self.seed, train, &self.device)?,
        };
        let mut records = Vec::new();
        if !matches!(state, StageState::Done(_)) {
            let (mut source, real_part) = self.pretraining_source(&robot)?;
            println!(
                "[train:{name}] {} U-Net ({} encoder), width {}, depth {}, steps {} to {} on random {} px crops of the cornfield-train images{real_part}",
                match config.fusion {
                    Fusion::Early => "early-fusion",
                    Fusion::Late => "late-fusion",
                },
                config.encoder.name(),
                config.base_width,
                config.depth,
                trainer.steps(),
                phase.steps,
                p.train_size,
            );
            stage.started()?;
            let schedule = Schedule {
                steps: phase.steps,
                steps_per_epoch: p.steps_per_epoch,
                checkpoint_every: p.steps_per_epoch * 5,
                time_limit: None,
                seed: self.seed,
                notes: json!({ "experiment": "reproduce", "name": name }),
                decay: TRAIN_DECAY,
                stop: Default::default(),
            };
            let bar = Bar::labelled(&format!("train:{name}"), phase.steps, "steps");
            let run = TrainingRun {
                schedule: &schedule,
                env: RunEnv {
                    examples: &validation,
                    untraversable_cost: robot.untraversable_cost,
                    out_dir: Some(&dir),
                    device: &self.device,
                },
                bar: &bar,
            };
            records = run.run(&mut trainer, source.as_mut())?;
            stage.finished(Default::default())?;
        }
        if records.is_empty() {
            records = finished_records(&dir)?;
        }
        let seconds = records.last().map_or(0.0, |r| r.seconds);
        let steps = records.last().map_or(trainer.steps(), |r| r.step);
        Ok(Trained {
            net: trainer.snapshot(),
            records,
            seconds,
            steps,
        })
    }

    /// The stage inputs of `phase` of a `config` network: a first phase's are what they were
    /// before phases existed (so its finished trainings stay valid); a later phase adds the
    /// inputs of the one it continues.
    fn phase_inputs(&self, config: &UNetConfig, phase: &Phase<'_>) -> serde_json::Value {
        let p = &self.profile;
        let mut inputs = json!({
            "config": config, "train_size": p.train_size, "steps": phase.steps,
            "train": phase.train_config(p.batch), "seed": self.seed,
            "dataset": self.dataset, "train_on": "cornfield-train", "decay": TRAIN_DECAY,
            "real": self.real.as_ref().map(|r| r.pretraining_inputs(p.real_share)),
        });
        if let Some((name, before)) = phase.after {
            inputs["after"] = json!({ "name": name, "inputs": self.phase_inputs(config, before) });
        }
        inputs
    }

    /// The pretraining examples: the labelled cornfield-train split, as the reference trains
    /// (79 labelled images, half for validation, at full scale), re-measured along fresh
    /// transects with randomised class costs on every draw, so the values must be read from
    /// the measurements; mixed with the real pretraining tiles when they are there. Also what
    /// the real part is, for the log.
    fn pretraining_source(&self, robot: &RobotProfile) -> Result<(Box<dyn ExampleSource>, String)> {
        let p = &self.profile;
        let scenes: Vec<_> = self
            .dataset
            .samples("cornfield-train")?
            .into_iter()
            .map(|s| s.scene)
            .collect();
        let synthetic = SceneSource {
            scenes,
            robot: robot.clone(),
            costs: CostRandomisation::default(),
            sample: SampleConfig {
                size: p.train_size,
                ..SampleConfig::default()
            },
            augment: Augment::geometric(),
        };
        Ok(match &self.real {
            Some(real) if p.real_share > 0.0 => {
                let r = real.pretraining_source(p.train_size)?;
                let what = format!(
                    " and of {} real images ({}; {:.0} % of the examples)",
                    r.scenes.len(),
                    super::real::PRETRAIN_TILES.join(", "),
                    100.0 * p.real_share
                );
                let mix = Mixture {
                    parts: vec![
                        (1.0 - p.real_share, Box::new(synthetic)),
                        (p.real_share, Box::new(r)),
                    ],
                };
                (Box::new(mix), what)
            }
            _ => (Box::new(synthetic), String::new()),
        })
    }

    /// The examples of a dataset split: its images with the transects the dataset drew.
    pub fn examples(&self, split: &str) -> Result<Vec<Example>> {
        Ok(self.samples_and_examples(split)?.1)
    }

    pub fn samples_and_examples(&self, split: &str) -> Result<(Vec<Sample>, Vec<Example>)> {
        let m = measured(self.dataset.samples(split)?)?;
        Ok((m.samples, m.examples))
    }

    fn predict(&self, net: &EnergyNet, examples: &[Example], cost: f32) -> Result<Vec<Grid<f32>>> {
        let batch = self.profile.batch;
        Ok(predict_batched(
            net,
            examples,
            cost,
            batch,
            false,
            &self.device,
        )?)
    }
}

/// Fig. 5 and Sec. IV-D: predicted maps of validation images, the table per split, and the
/// learning curve with the 2 % line.
pub fn map_building(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let lite = cx.pretrained_on(Backbone::EfficientNetLite0)?;
    let frozen = cx.lite_frozen()?;
    let cost = cx.rover()?.untraversable_cost;
    let mut split_col = Vec::new();
    let mut method_col = Vec::new();
    let mut rows: Vec<MapMetrics> = Vec::new();
    let mut images = Vec::new();
    for (method, net) in [
        ("unet-early", &t.net),
        ("unet-early-efficientnet-lite0", &lite.net),
        (
            "unet-early-efficientnet-lite0, first phase (encoder frozen)",
            &frozen.net,
        ),
    ] {
        for split in ["cornfield-train", "cornfield-val"] {
            let ex = cx.examples(split)?;
            let m = evaluate(net, &ex, cost, cx.profile.batch, &cx.device)?;
            split_col.push(split.to_string());
            method_col.push(method);
            images.push(ex.len() as u32);
            rows.push(m);
        }
    }
    let mut df = df!(
        "split" => split_col,
        "method" => method_col,
        "images" => images,
        "mae_j_per_m" => rows.iter().map(|m| m.mae_j_per_m).collect::<Vec<_>>(),
        "rmse_j_per_m" => rows.iter().map(|m| m.rmse_j_per_m).collect::<Vec<_>>(),
        "mare" => rows.iter().map(|m| m.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/map_building.csv"), &mut df)?;
    write_learning_curve(
        &cx.out,
        &[
            ("early", &t.records),
            (
                "early, EfficientNet-Lite0 (frozen, then all learning)",
                &lite.records,
            ),
        ],
    )?;

    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    write_map_figure(
        cx,
        &t.net,
        &samples,
        &examples,
        3,
        cost,
        "figures/map_building.png",
    )?;
    let (val, lite_val, frozen_val) = (rows[1], rows[3], rows[5]);
    println!(
        "[map_building] validation error {:.2} % (MAE {:.2} J/m) after {:.0} s, {} steps; on the pretrained encoder {:.2} % after {:.0} s, {} steps ({:.2} % after its first, frozen phase, {:.0} s)",
        100.0 * val.mare,
        val.mae_j_per_m,
        t.seconds,
        t.steps,
        100.0 * lite_val.mare,
        lite.seconds,
        lite.steps,
        100.0 * frozen_val.mare,
        frozen.seconds,
    );
    Ok(Outcome::MapBuilding(MapBuilding {
        val_mare: val.mare,
        val_mae_j_per_m: val.mae_j_per_m,
        train_seconds: t.seconds,
        train_steps: t.steps,
        lite_val_mare: Some(lite_val.mare),
        lite_train_seconds: Some(lite.seconds),
        lite_frozen_val_mare: Some(frozen_val.mare),
        lite_frozen_train_seconds: Some(frozen.seconds),
    }))
}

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

/// Sec. IV-E, Fig. 7: the network applied unchanged to the similar-area cornfield.
pub fn similar_area(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let cost = cx.rover()?.untraversable_cost;
    let (samples, examples) = cx.samples_and_examples("similar-area")?;
    let m = evaluate(&t.net, &examples, cost, cx.profile.batch, &cx.device)?;
    let val_examples = cx.examples("cornfield-val")?;
    let val = evaluate(&t.net, &val_examples, cost, cx.profile.batch, &cx.device)?;
    let mut df = df!(
        "split" => ["cornfield-val", "similar-area"],
        "images" => [val_examples.len() as u32, examples.len() as u32],
        "mae_j_per_m" => [val.mae_j_per_m, m.mae_j_per_m],
        "rmse_j_per_m" => [val.rmse_j_per_m, m.rmse_j_per_m],
        "mare" => [val.mare, m.mare],
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/similar_area.csv"), &mut df)?;
    write_map_figure(
        cx,
        &t.net,
        &samples,
        &examples,
        2,
        cost,
        "figures/similar_area.png",
    )?;
    println!(
        "[similar_area] error {:.2} % (validation {:.2} %)",
        100.0 * m.mare,
        100.0 * val.mare
    );
    Ok(Outcome::SimilarArea(SimilarArea { mare: m.mare }))
}

/// Sec. IV-F, Fig. 9: the garden and the Husky. The pretrained network applied directly, then
/// fine-tuned on the 4 labelled garden images; and a network trained from scratch on the same
/// images with the same budget.
pub fn finetune_new_robot(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let site = super::adaptation::garden(cx)?;
    let (robot, cost, n_images) = (
        site.robot.clone(),
        site.robot.untraversable_cost,
        site.images.len(),
    );
    let (test_samples, test) = cx.samples_and_examples("garden-test")?;
    let test = &test;
    // The new robot's own costs, batch norm frozen, steps chosen on held-out garden images
    // (see `finetune_options` for the options measured side by side).
    let plan = super::adaptation::plan(cx, site.seed);
    let dir = cx.out.join("models/finetuned");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    println!(
        "[finetune_new_robot] fine-tuning on {n_images} garden images, up to {} steps \
         (chosen on held-out images, {} folds)",
        plan.max_steps, plan.folds
    );
    let mut progress = step_progress(plan.max_steps);
    let (choice, _) = cx.held_out_check(&site, &plan, Backbone::Scratch, &mut progress)?;
    let adapted = energymap_model::finetune_chosen(
        t.net.clone(),
        site.new_site(),
        &plan,
        choice,
        test,
        Some(&dir),
        &cx.device,
        &mut progress,
    )?;
    let (tuned, report) = (adapted.net, adapted.report);
    if adapted.choice.kept_pretrained() {
        println!(
            "[finetune_new_robot] no step beat the pretrained network on held-out images: kept it"
        );
    }
    // The same fine-tuning of the network on the ImageNet-pretrained encoder.
    let lite_adapted = cx.adapted_on(
        &site,
        Backbone::EfficientNetLite0,
        test,
        "models/finetuned-lite",
        &mut progress,
    )?;
    let lite_report = &lite_adapted.report;
    let lite_seconds = lite_report.seconds + lite_adapted.choice.seconds;
    let source = site.source();
    let schedule = Schedule {
        steps: cx.profile.finetune_steps,
        steps_per_epoch: 10,
        checkpoint_every: 0,
        time_limit: None,
        seed: cx.seed ^ 0x6761,
        notes: json!({ "experiment": "finetune_new_robot", "robot": robot.name }),
        decay: LrDecay::Constant,
        stop: Default::default(),
    };
    // The same images and budget from random weights (a fair learning rate for a fresh net).
    println!("[finetune_new_robot] training from scratch on the same images and budget");
    let fresh = EnergyNet::new(&cx.profile.net, &cx.device, cx.seed ^ 0x5c)?;
    let (_, scratch) = energymap_model::finetune(
        fresh,
        &mut source.clone(),
        TrainConfig {
            learning_rate: cx.profile.learning_rate,
            batch_size: cx.profile.batch,
            ..TrainConfig::default()
        },
        &schedule,
        energymap_model::RunEnv {
            examples: test,
            untraversable_cost: cost,
            out_dir: None,
            device: &cx.device,
        },
        &mut step_progress(cx.profile.finetune_steps),
    )?;
    let rows = [
        (
            "pretrained (cornfield, Rover), applied directly",
            0u32,
            0.0,
            0u64,
            report.before,
        ),
        (
            "fine-tuned on the garden images",
            n_images as u32,
            report.seconds,
            report.steps,
            report.after,
        ),
        (
            "trained from scratch on the garden images",
            n_images as u32,
            scratch.seconds,
            scratch.steps,
            scratch.after,
        ),
        (
            "pretrained encoder (EfficientNet-Lite0), applied directly",
            0u32,
            0.0,
            0u64,
            lite_report.before,
        ),
        (
            "pretrained encoder (EfficientNet-Lite0), fine-tuned on the garden images",
            n_images as u32,
            lite_seconds,
            lite_report.steps,
            lite_report.after,
        ),
    ];
    let mut df = df!(
        "condition" => rows.iter().map(|r| r.0).collect::<Vec<_>>(),
        "images" => rows.iter().map(|r| r.1).collect::<Vec<_>>(),
        "seconds" => rows.iter().map(|r| r.2).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.3).collect::<Vec<_>>(),
        "mae_j_per_m" => rows.iter().map(|r| r.4.mae_j_per_m).collect::<Vec<_>>(),
        "rmse_j_per_m" => rows.iter().map(|r| r.4.rmse_j_per_m).collect::<Vec<_>>(),
        "mare" => rows.iter().map(|r| r.4.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/finetune_new_robot.csv"), &mut df)?;
    // Figure: image | truth | pretrained | fine-tuned.
    let k = test.len().min(2);
    let before = cx.predict(&t.net, &test[..k], cost)?;
    let after = cx.predict(&tuned, &test[..k], cost)?;
    let mut figure = Vec::new();
    for i in 0..k {
        let (truth, _) = truth_of(&test[i], cost)?;
        let (lo, hi) = (100.0, 250.0);
        figure.push(side_by_side(
            &[
                titled(&test_samples[i].scene.rgb, "garden image")?,
                titled(&colour_map(&truth, lo, hi), "ground truth")?,
                titled(&colour_map(&before[i], lo, hi), "pretrained")?,
                titled(
                    &with_colour_bar(&colour_map(&after[i], lo, hi), lo, hi, "e (J/m)")?,
                    "fine-tuned",
                )?,
            ],
            8,
        ));
    }
    write_png(
        &cx.out.join("figures/finetune_new_robot.png"),
        &stacked(&figure, 8),
    )?;
    cx.finetuned = Some(tuned);
    println!(
        "[finetune_new_robot] error {:.2} % -> {:.2} % in {:.0} s ({} steps; {:.0} s with the held-out check); from scratch {:.2} %",
        100.0 * report.before.mare,
        100.0 * report.after.mare,
        report.seconds,
        report.steps,
        report.seconds + adapted.choice.seconds,
        100.0 * scratch.after.mare
    );
    println!(
        "[finetune_new_robot] on the pretrained encoder: {:.2} % -> {:.2} % ({} steps, {:.0} s with the check)",
        100.0 * lite_report.before.mare,
        100.0 * lite_report.after.mare,
        lite_report.steps,
        lite_seconds
    );
    Ok(Outcome::FinetuneNewRobot(FinetuneNewRobot {
        mare_before: report.before.mare,
        mare_after: report.after.mare,
        seconds: report.seconds + adapted.choice.seconds,
        steps: report.steps,
        scratch_mare: scratch.after.mare,
        lite_mare_before: Some(lite_report.before.mare),
        lite_mare_after: Some(lite_report.after.mare),
        lite_seconds: Some(lite_seconds),
    }))
}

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

/// Early against late fusion, same data and step budget, on either encoder.
pub fn fusion_ablation(cx: &mut Context) -> Result<Outcome> {
    let early = cx.pretrained()?;
    let late_config = UNetConfig {
        fusion: Fusion::Late,
        ..cx.profile.net.clone()
    };
    let late = cx.train_fresh("late", &late_config)?;
    let lite_early = cx.pretrained_on(Backbone::EfficientNetLite0)?;
    let lite_late_config = UNetConfig {
        fusion: Fusion::Late,
        ..cx.profile.lite_net.clone()
    };
    let (_, lite_late) = cx.train_lite("lite-late", &lite_late_config)?;
    let cost = cx.rover()?.untraversable_cost;
    let val = cx.examples("cornfield-val")?;
    let runs = [&early, &late, &lite_early, &lite_late];
    let mut scores = Vec::new();
    for t in runs {
        scores.push(evaluate(&t.net, &val, cost, cx.profile.batch, &cx.device)?);
    }
    let (me, ml) = (scores[0], scores[1]);
    let mut df = df!(
        "encoder" => runs.map(|t| t.net.config().encoder.name()),
        "fusion" => ["early", "late", "early", "late"],
        "parameters" => runs.map(|t| t.net.num_params() as u64),
        "train_seconds" => runs.map(|t| t.seconds),
        "steps" => runs.map(|t| t.steps),
        "val_mae_j_per_m" => scores.iter().map(|m| m.mae_j_per_m).collect::<Vec<_>>(),
        "val_rmse_j_per_m" => scores.iter().map(|m| m.rmse_j_per_m).collect::<Vec<_>>(),
        "val_mare" => scores.iter().map(|m| m.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/fusion_ablation.csv"), &mut df)?;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let shown = &examples[..examples.len().min(3)];
    let (pe, pl) = (
        cx.predict(&early.net, shown, cost)?,
        cx.predict(&late.net, shown, cost)?,
    );
    let mut figure = Vec::new();
    for (k, ex) in shown.iter().enumerate() {
        let (truth, mask) = truth_of(ex, cost)?;
        let maps = [
            ("early fusion", pe[k].clone()),
            ("late fusion", pl[k].clone()),
        ];
        figure.push(comparison_row(&samples[k], &maps, &truth, &mask)?);
    }
    write_png(
        &cx.out.join("figures/fusion_ablation.png"),
        &stacked(&figure, 8),
    )?;
    write_learning_curve(
        &cx.out,
        &[
            ("early", &early.records),
            ("late", &late.records),
            ("early, EfficientNet-Lite0", &lite_early.records),
            ("late, EfficientNet-Lite0", &lite_late.records),
        ],
    )?;
    println!(
        "[fusion_ablation] early {:.2} % ({} steps), late {:.2} % ({} steps); on the pretrained encoder early {:.2} %, late {:.2} % ({} steps)",
        100.0 * me.mare,
        early.steps,
        100.0 * ml.mare,
        late.steps,
        100.0 * scores[2].mare,
        100.0 * scores[3].mare,
        lite_late.steps,
    );
    Ok(Outcome::FusionAblation(FusionAblation {
        early_mare: me.mare,
        late_mare: ml.mare,
        lite_early_mare: Some(scores[2].mare),
        lite_late_mare: Some(scores[3].mare),
    }))
}

/// The pooled head against the reference's direct head, same data and step budget, with the
/// validation error split into class-boundary pixels (within 1 px of another class) and the
/// rest: the pooled head's gain is in the class values, what is left is mostly boundaries.
pub fn head_ablation(cx: &mut Context) -> Result<Outcome> {
    // The profile's network is one of the two (pooled unless `--head direct`).
    let mut of_head = |head: Head, name: &str| {
        if cx.profile.net.head == head {
            cx.pretrained()
        } else {
            let config = UNetConfig {
                head,
                ..cx.profile.net.clone()
            };
            cx.train_fresh(name, &config)
        }
    };
    let pooled = of_head(Head::Pooled, "pooled")?;
    let direct = of_head(Head::Direct, "direct")?;
    let cost = cx.rover()?.untraversable_cost;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let mut rows = Vec::new();
    for t in [&pooled, &direct] {
        let preds = cx.predict(&t.net, &examples, cost)?;
        let mut acc = [MetricsAccumulator::default(); 3];
        for ((pred, ex), s) in preds.iter().zip(&examples).zip(&samples) {
            let (truth, evaluated) = truth_of(ex, cost)?;
            let edge = energymap_eval::boundary_mask(&s.scene.labels, 1);
            let pick = |on_edge: Option<bool>| {
                Grid::from_fn(ex.width, ex.height, |x, y| {
                    let i = y * ex.width + x;
                    evaluated.as_slice()[i] && on_edge.is_none_or(|e| edge.as_slice()[i] == e)
                })
            };
            for (a, which) in acc.iter_mut().zip([None, Some(true), Some(false)]) {
                a.add(pred, &truth, Some(&pick(which)))?;
            }
        }
        let [all, edge, interior] = acc.map(|a| a.finish());
        rows.push((t, all?, edge?, interior?));
    }
    let mut df = df!(
        "head" => ["pooled", "direct"],
        "parameters" => rows.iter().map(|r| r.0.net.num_params() as u64).collect::<Vec<_>>(),
        "train_seconds" => rows.iter().map(|r| r.0.seconds).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.0.steps).collect::<Vec<_>>(),
        "val_mae_j_per_m" => rows.iter().map(|r| r.1.mae_j_per_m).collect::<Vec<_>>(),
        "val_mare" => rows.iter().map(|r| r.1.mare).collect::<Vec<_>>(),
        "val_mare_boundary" => rows.iter().map(|r| r.2.mare).collect::<Vec<_>>(),
        "val_mare_interior" => rows.iter().map(|r| r.3.mare).collect::<Vec<_>>(),
        "boundary_pixel_share" => rows
            .iter()
            .map(|r| r.2.pixels as f64 / r.1.pixels as f64)
            .collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/head_ablation.csv"), &mut df)?;
    println!(
        "[head_ablation] pooled {:.2} % (boundary {:.2} %, interior {:.2} %), direct {:.2} % (boundary {:.2} %, interior {:.2} %)",
        100.0 * rows[0].1.mare,
        100.0 * rows[0].2.mare,
        100.0 * rows[0].3.mare,
        100.0 * rows[1].1.mare,
        100.0 * rows[1].2.mare,
        100.0 * rows[1].3.mare,
    );
    let scores = |i: usize| HeadScores {
        mare: rows[i].1.mare,
        mare_boundary: rows[i].2.mare,
        mare_interior: rows[i].3.mare,
    };
    Ok(Outcome::HeadAblation(HeadAblation {
        pooled: scores(0),
        direct: scores(1),
    }))
}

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
        let (truth, evaluated) = truth_of(ex, cost)?;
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

/// The pipeline on the real site held out from pretraining (tiles 5 and 6): the pretrained
/// network applied directly, fine-tuned on 4 of the site's images (Husky costs of its
/// classes.toml) by the held-out check, and the GP from the same transects, on the crops of
/// the site's other 14 images; where each one's error lies; a figure of a few crops. `None`
/// without the real imagery.
pub fn real_imagery(cx: &mut Context) -> Result<Option<RealImagery>> {
    let Some(site) = super::adaptation::dubai(cx)? else {
        return Ok(None);
    };
    let t = cx.pretrained()?;
    let test = &site.test;
    let plan = super::adaptation::plan(cx, site.seed);
    let dir_out = cx.out.join("models/dubai");
    let _ = std::fs::remove_dir_all(&dir_out);
    std::fs::create_dir_all(&dir_out)?;
    println!(
        "[real_imagery] {}: fine-tuning on {} images, testing on {} crops of {} px",
        site.name,
        site.images.len(),
        test.len(),
        site.sample.size
    );
    let mut progress = step_progress(plan.max_steps);
    let (choice, _) = cx.held_out_check(&site, &plan, Backbone::Scratch, &mut progress)?;
    let adapted = energymap_model::finetune_chosen(
        t.net.clone(),
        site.new_site(),
        &plan,
        choice,
        test,
        Some(&dir_out),
        &cx.device,
        &mut progress,
    )?;
    if adapted.choice.kept_pretrained() {
        println!("[real_imagery] no step beat the pretrained network on held-out images: kept it");
    }
    let cost = site.robot.untraversable_cost;
    let started = Instant::now();
    let direct = cx.predict(&t.net, test, f32::NAN)?;
    let direct_seconds = started.elapsed().as_secs_f64();
    let finetuned = cx.predict(&adapted.net, test, f32::NAN)?;
    // The GP fits its hyperparameters per crop (about a second each here): it runs on an
    // even spread of the crops, and the networks are scored on those too, like for like.
    let every = test.len().div_ceil(cx.profile.gp_test_crops.max(1)).max(1);
    let gp_crops: Vec<usize> = (0..test.len()).step_by(every).collect();
    let all_crops: Vec<usize> = (0..test.len()).collect();
    let started = Instant::now();
    let gsd = site.sample.logging.gsd_m as f64;
    let gp = gp_crops
        .iter()
        .map(|&k| gp_map(&site.samples[k].measurements, gsd, cx.seed))
        .collect::<Result<Vec<_>>>()?;
    let gp_seconds = started.elapsed().as_secs_f64();
    // Test-time averaging over the 8 turns and mirrorings, on the GP's crops (8 passes each).
    let averaged = |net: &EnergyNet| -> Result<(Vec<Grid<f32>>, f64)> {
        let started = Instant::now();
        let crops = gp_crops.iter().map(|&k| &test[k]);
        let maps = predict_batched(net, crops, f32::NAN, cx.profile.batch, true, &cx.device)?;
        Ok((maps, started.elapsed().as_secs_f64()))
    };
    let (direct_averaged, direct_averaged_seconds) = averaged(&t.net)?;
    let (tuned_averaged, tuned_averaged_seconds) = averaged(&adapted.net)?;
    // The same on the ImageNet-pretrained encoder: its own held-out check and fine-tuning.
    let lite = cx.pretrained_on(Backbone::EfficientNetLite0)?;
    let lite_adapted = cx.adapted_on(
        &site,
        Backbone::EfficientNetLite0,
        test,
        "models/dubai-lite",
        &mut progress,
    )?;
    let started = Instant::now();
    let lite_direct = cx.predict(&lite.net, test, f32::NAN)?;
    let lite_direct_seconds = started.elapsed().as_secs_f64();
    let frozen = cx.lite_frozen()?;
    let frozen_direct = cx.predict(&frozen.net, test, f32::NAN)?;
    let lite_tuned = cx.predict(&lite_adapted.net, test, f32::NAN)?;
    let lr = &lite_adapted.report;
    let lite_tuned_seconds = lr.seconds + lite_adapted.choice.seconds;
    let r = &adapted.report;
    let tuned_seconds = r.seconds + adapted.choice.seconds;
    fn on<'a>(maps: &'a [Grid<f32>], crops: &[usize]) -> Vec<&'a Grid<f32>> {
        crops.iter().map(|&k| &maps[k]).collect()
    }
    let tuned = "fine-tuned on 4 images of the site";
    let (lite_name, lite_tuned_name) = (
        "pretrained encoder (EfficientNet-Lite0), applied directly",
        "pretrained encoder (EfficientNet-Lite0), fine-tuned on 4 images",
    );
    let rows: [ScoredMaps; 12] = [
        (
            "pretrained, applied directly",
            "all",
            direct.iter().collect(),
            &all_crops,
            0,
            direct_seconds,
        ),
        (
            tuned,
            "all",
            finetuned.iter().collect(),
            &all_crops,
            r.steps,
            tuned_seconds,
        ),
        (
            "pretrained, applied directly",
            "the GP's",
            on(&direct, &gp_crops),
            &gp_crops,
            0,
            direct_seconds,
        ),
        (
            tuned,
            "the GP's",
            on(&finetuned, &gp_crops),
            &gp_crops,
            r.steps,
            tuned_seconds,
        ),
        (
            "GP from the same transects",
            "the GP's",
            gp.iter().collect(),
            &gp_crops,
            0,
            gp_seconds,
        ),
        (
            "pretrained, averaged over 8 turns and mirrorings",
            "the GP's",
            direct_averaged.iter().collect(),
            &gp_crops,
            0,
            direct_averaged_seconds,
        ),
        (
            "fine-tuned, averaged over 8 turns and mirrorings",
            "the GP's",
            tuned_averaged.iter().collect(),
            &gp_crops,
            r.steps,
            tuned_seconds + tuned_averaged_seconds,
        ),
        (
            lite_name,
            "all",
            lite_direct.iter().collect(),
            &all_crops,
            0,
            lite_direct_seconds,
        ),
        (
            lite_tuned_name,
            "all",
            lite_tuned.iter().collect(),
            &all_crops,
            lr.steps,
            lite_tuned_seconds,
        ),
        (
            lite_name,
            "the GP's",
            on(&lite_direct, &gp_crops),
            &gp_crops,
            0,
            lite_direct_seconds,
        ),
        (
            lite_tuned_name,
            "the GP's",
            on(&lite_tuned, &gp_crops),
            &gp_crops,
            lr.steps,
            lite_tuned_seconds,
        ),
        (
            "pretrained encoder, first phase alone (encoder frozen), applied directly",
            "all",
            frozen_direct.iter().collect(),
            &all_crops,
            0,
            lite_direct_seconds,
        ),
    ];
    let mut scores = Vec::new();
    for (_, _, maps, crops, _, _) in &rows {
        scores.push(real_scores(&site, maps, crops, cost)?);
    }
    write_real_tables(&cx.out, &rows, &scores)?;
    let maps = [&direct, &finetuned, &lite_direct, &lite_tuned, &gp];
    write_real_figure(&cx.out, &site, &gp_crops, maps, cost)?;
    print_real(
        &scores,
        (test.len(), gp_crops.len()),
        r.steps,
        tuned_seconds,
        gp_seconds,
    );
    let scale_change = super::scale_change::scale_change(
        cx,
        &site,
        &cx.real.as_ref().map(|r| r.held_out().1).unwrap_or_default(),
        &[
            ("scratch encoder, applied directly", &t.net),
            ("scratch encoder, fine-tuned", &adapted.net),
            ("EfficientNet-Lite0, applied directly", &lite.net),
            ("EfficientNet-Lite0, fine-tuned", &lite_adapted.net),
        ],
    )?;
    print_scale_change(&scale_change);
    let [d, f, dg, fg, g, da, fa, ld, lf, ldg, lfg, fd] =
        [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11].map(|i| &scores[i]);
    let wrong = |s: &RealScores| {
        s.parts.missed_untraversable.error_share + s.parts.false_untraversable.error_share
    };
    let wrong_pixels = wrong_traversability;
    println!(
        "[real_imagery] on the pretrained encoder: applied directly {:.2} % (first phase alone {:.2} %, traversability wrong on {:.1} % of pixels), fine-tuned {:.2} % ({} steps, {:.0} s); on the GP's crops {:.2} %, {:.2} %; traversability wrong on {:.1} % / {:.1} % of pixels (scratch encoder {:.1} % / {:.1} %)",
        100.0 * ld.all.mare,
        100.0 * fd.all.mare,
        100.0 * wrong_pixels(fd),
        100.0 * lf.all.mare,
        lr.steps,
        lite_tuned_seconds,
        100.0 * ldg.all.mare,
        100.0 * lfg.all.mare,
        100.0 * wrong_pixels(ld),
        100.0 * wrong_pixels(lf),
        100.0 * wrong_pixels(d),
        100.0 * wrong_pixels(f),
    );
    Ok(Some(RealImagery {
        test_crops: test.len(),
        gp_crops: gp_crops.len(),
        mare_before: d.all.mare,
        mare_after: f.all.mare,
        mare_before_gp_crops: dg.all.mare,
        mare_after_gp_crops: fg.all.mare,
        mare_gp: g.all.mare,
        mare_before_averaged_gp_crops: da.all.mare,
        mare_after_averaged_gp_crops: fa.all.mare,
        mare_traversable_before: d.traversable.mare,
        mare_traversable_after: f.traversable.mare,
        mare_traversable_after_gp_crops: fg.traversable.mare,
        mare_traversable_gp: g.traversable.mare,
        finetune_steps: r.steps,
        finetune_seconds: tuned_seconds,
        error_share_traversability_before: wrong(d),
        error_share_traversability_after: wrong(f),
        error_share_boundary_after: f.parts.boundary.error_share,
        error_share_interior_after: f.parts.interior.error_share,
        measured_blocked_before: d.measured_blocked,
        measured_blocked_after: f.measured_blocked,
        wrong_traversability_pixels_before: Some(wrong_pixels(d)),
        wrong_traversability_pixels_after: Some(wrong_pixels(f)),
        lite: Some(RealEncoder {
            mare_before: ld.all.mare,
            mare_after: lf.all.mare,
            mare_before_gp_crops: ldg.all.mare,
            mare_after_gp_crops: lfg.all.mare,
            finetune_steps: lr.steps,
            finetune_seconds: lite_tuned_seconds,
            error_share_traversability_before: wrong(ld),
            error_share_traversability_after: wrong(lf),
            wrong_traversability_pixels_before: wrong_pixels(ld),
            wrong_traversability_pixels_after: wrong_pixels(lf),
            frozen_mare_before: Some(fd.all.mare),
            frozen_wrong_traversability_pixels_before: Some(wrong_pixels(fd)),
        }),
        scale_change,
    }))
}

/// The scale-change lines of the log: each network's error at each factor.
fn print_scale_change(rows: &[crate::results::ScaleChange]) {
    for name in super::scale_change::networks(rows) {
        let errors: Vec<String> = rows
            .iter()
            .filter(|r| r.network == name)
            .map(|r| format!("{:.2}x {:.2} %", r.factor, 100.0 * r.mare))
            .collect();
        println!(
            "[real_imagery] at another scale, {name}: {}",
            errors.join(", ")
        );
    }
}

/// The real-imagery line of the log: errors by method and crop set, and where they lie.
fn print_real(
    scores: &[RealScores],
    crops: (usize, usize),
    steps: u64,
    tuned_seconds: f64,
    gp_seconds: f64,
) {
    let [d, f, dg, fg, g] = [&scores[0], &scores[1], &scores[2], &scores[3], &scores[4]];
    println!(
        "[real_imagery] error on {} crops: applied directly {:.2} %, fine-tuned {:.2} % ({} steps, {:.0} s); on the GP's {}: {:.2} %, {:.2} %, GP {:.2} % ({:.0} s), averaged over 8 views {:.2} %, {:.2} %; traversability wrong on {:.1} % / {:.1} % of pixels, {:.1} % / {:.1} % of the measured ones called untraversable",
        crops.0,
        100.0 * d.all.mare,
        100.0 * f.all.mare,
        steps,
        tuned_seconds,
        crops.1,
        100.0 * dg.all.mare,
        100.0 * fg.all.mare,
        100.0 * g.all.mare,
        gp_seconds,
        100.0 * scores[5].all.mare,
        100.0 * scores[6].all.mare,
        100.0 * d.parts.missed_untraversable.pixel_share
            + 100.0 * d.parts.false_untraversable.pixel_share,
        100.0 * f.parts.missed_untraversable.pixel_share
            + 100.0 * f.parts.false_untraversable.pixel_share,
        100.0 * d.measured_blocked,
        100.0 * f.measured_blocked,
    );
}

/// `tables/real_imagery.csv` (a row per method and crop set) and its error breakdown.
fn write_real_tables(out: &Path, rows: &[ScoredMaps], scores: &[RealScores]) -> Result<()> {
    let col = |f: fn(&RealScores) -> f64| scores.iter().map(f).collect::<Vec<_>>();
    let mut df = df!(
        "method" => rows.iter().map(|m| m.0).collect::<Vec<_>>(),
        "crops" => rows.iter().map(|m| m.1).collect::<Vec<_>>(),
        "test_crops" => rows.iter().map(|m| m.3.len() as u32).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|m| m.4).collect::<Vec<_>>(),
        "seconds" => rows.iter().map(|m| m.5).collect::<Vec<_>>(),
        "mae_j_per_m" => col(|s| s.all.mae_j_per_m),
        "rmse_j_per_m" => col(|s| s.all.rmse_j_per_m),
        "mare" => col(|s| s.all.mare),
        "mare_traversable" => col(|s| s.traversable.mare),
        "measured_pixels_called_untraversable" => col(|s| s.measured_blocked),
    )?;
    energymap_formats::table::write_csv(&out.join("tables/real_imagery.csv"), &mut df)?;
    // Both encoders' networks, applied directly and fine-tuned, and the GP.
    let broken_down = [0, 1, 7, 8, 4];
    let methods = broken_down.map(|i| format!("{} ({} crops)", rows[i].0, rows[i].1));
    write_breakdown(
        &out.join("tables/real_imagery_breakdown.csv"),
        &methods,
        &broken_down.map(|i| scores[i].parts),
    )?;
    write_class_table(
        &out.join("tables/real_imagery_classes.csv"),
        &methods,
        &broken_down.map(|i| &scores[i]),
    )?;
    Ok(())
}

/// A few of the GP's crops with the three maps side by side (`maps`: applied directly and
/// fine-tuned, by test crop; the GP's, by GP crop).
fn write_real_figure(
    out: &Path,
    site: &super::adaptation::Site,
    gp_crops: &[usize],
    [direct, finetuned, lite_direct, lite_tuned, gp]: [&Vec<Grid<f32>>; 5],
    cost: f32,
) -> Result<()> {
    let mut figure = Vec::new();
    for j in (0..3).map(|i| i * gp_crops.len() / 3) {
        let k = gp_crops[j];
        let (truth, mask) = truth_of(&site.test[k], cost)?;
        let maps: Vec<(&str, Grid<f32>)> = [
            ("applied directly", &direct[k]),
            ("fine-tuned", &finetuned[k]),
            ("Lite0, applied directly", &lite_direct[k]),
            ("Lite0, fine-tuned", &lite_tuned[k]),
            ("GP, same transects", &gp[j]),
        ]
        .into_iter()
        .map(|(name, m)| (name, priced(m, cost)))
        .collect();
        figure.push(comparison_row(&site.samples[k], &maps, &truth, &mask)?);
    }
    write_png(&out.join("figures/real_imagery.png"), &stacked(&figure, 8))?;
    Ok(())
}

/// The GP baseline's map from `m`: the posterior mean with hyperparameters fitted to `m`. A
/// crop the transects cross on a single pixel gets a constant-mean GP's answer there, the
/// measurement itself.
fn gp_map(m: &Measurements, gsd: f64, seed: u64) -> Result<Grid<f32>> {
    Ok(GpPredictor::new(seed).map(m, gsd)?)
}

/// The map with its untraversable (NaN) pixels at the fixed cost, as the metrics price them.
fn priced(map: &Grid<f32>, cost: f32) -> Grid<f32> {
    map.map(|&v| if v.is_nan() { cost } else { v })
}

/// One row of `real_imagery`: a method, the crops it was scored on (by name and index),
/// its maps of them, its steps and seconds.
type ScoredMaps<'a> = (
    &'static str,
    &'static str,
    Vec<&'a Grid<f32>>,
    &'a [usize],
    u64,
    f64,
);

/// A site's test crops, their maps and the robot measuring them.
pub type SiteMaps = (Vec<Sample>, Vec<EnergyMap>, RobotProfile);

/// One method's errors on the real test crops: every evaluated pixel (untraversable at the
/// fixed cost), traversable pixels only, and where the error lies.
pub(crate) struct RealScores {
    pub(crate) all: MapMetrics,
    traversable: MapMetrics,
    parts: ErrorBreakdown,
    /// Share of the measured pixels the map calls untraversable, though the robot drove them.
    measured_blocked: f64,
    /// The error by true class, in the site's class order (classes with no evaluated pixel
    /// left out).
    classes: Vec<ClassScore>,
}

/// One true class's pixels in a method's maps: which of them the map calls untraversable,
/// and their error (untraversable ones at the fixed cost, as in the study's MARE).
struct ClassScore {
    name: String,
    pixels: usize,
    called_untraversable: usize,
    relative_error: f64,
}

/// `net` applied directly to every test crop of `site`, scored as [`real_scores`] does.
pub(crate) fn real_scores_of(
    cx: &Context,
    site: &super::adaptation::Site,
    net: &EnergyNet,
    cost: f32,
) -> Result<RealScores> {
    let maps = cx.predict(net, &site.test, f32::NAN)?;
    let crops: Vec<usize> = (0..maps.len()).collect();
    real_scores(site, &maps.iter().collect::<Vec<_>>(), &crops, cost)
}

/// The share of evaluated pixels whose traversability a map gets wrong, either way.
pub(crate) fn wrong_traversability(s: &RealScores) -> f64 {
    s.parts.missed_untraversable.pixel_share + s.parts.false_untraversable.pixel_share
}

/// `maps` are NaN where the method calls the ground untraversable (the GP never does).
/// `maps[j]` is the map of test crop `crops[j]`.
fn real_scores(
    site: &super::adaptation::Site,
    maps: &[&Grid<f32>],
    crops: &[usize],
    cost: f32,
) -> Result<RealScores> {
    let mut all = MetricsAccumulator::default();
    let mut traversable = MetricsAccumulator::default();
    let mut parts = BreakdownAccumulator::default();
    let mut measured = (0usize, 0usize);
    let table = site.samples.first().map(|s| &s.scene.classes);
    let mut classes: Vec<ClassScore> = table
        .into_iter()
        .flat_map(|t| t.iter())
        .map(|c| ClassScore {
            name: c.name.clone(),
            pixels: 0,
            called_untraversable: 0,
            relative_error: 0.0,
        })
        .collect();
    for (&k, pred) in crops.iter().zip(maps) {
        let (ex, s) = (&site.test[k], &site.samples[k]);
        let (truth, evaluated) = truth_of(ex, cost)?;
        let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
        let pred_priced = priced(pred, cost);
        all.add(&pred_priced, &truth, Some(&evaluated))?;
        traversable.add(&pred_priced, &truth, Some(&measurable))?;
        let blocked_truth = Grid::from_fn(truth.width(), truth.height(), |x, y| {
            if *measurable.get(x, y) {
                *truth.get(x, y)
            } else {
                f32::NAN
            }
        });
        // A traversable class the transects never crossed has no truth: not evaluated.
        let known = Grid::from_fn(truth.width(), truth.height(), |x, y| {
            *evaluated.get(x, y) && truth.get(x, y).is_finite()
        });
        let edge = energymap_eval::boundary_mask(&s.scene.labels, 1);
        parts.add(pred, &blocked_truth, &known, &edge, cost)?;
        let pixels = pred.as_slice().iter().zip(blocked_truth.as_slice());
        for ((&p, &t), (&label, &counted)) in
            pixels.zip(s.scene.labels.as_slice().iter().zip(known.as_slice()))
        {
            let Some(c) = classes.get_mut(label as usize).filter(|_| counted) else {
                continue;
            };
            let value = |v: f32| if v.is_nan() { cost } else { v } as f64;
            c.pixels += 1;
            c.called_untraversable += usize::from(p.is_nan());
            c.relative_error += (value(p) - value(t)).abs() / value(t);
        }
        for m in s.measurements.points() {
            measured.0 += usize::from(pred.get(m.x, m.y).is_nan());
            measured.1 += 1;
        }
    }
    Ok(RealScores {
        all: all.finish()?,
        traversable: traversable.finish()?,
        parts: parts.finish()?,
        measured_blocked: measured.0 as f64 / measured.1.max(1) as f64,
        classes: classes.into_iter().filter(|c| c.pixels > 0).collect(),
    })
}

/// `tables/<name>_classes.csv`: per method and true class, the share of the evaluated pixels,
/// how many of them the map calls untraversable, their MARE and their share of the error.
fn write_class_table(path: &Path, methods: &[String], scores: &[&RealScores]) -> Result<()> {
    let (mut method, mut class, mut pixels, mut blocked, mut mare, mut error) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (m, s) in methods.iter().zip(scores) {
        let total_px: usize = s.classes.iter().map(|c| c.pixels).sum();
        let total_err: f64 = s.classes.iter().map(|c| c.relative_error).sum();
        for c in &s.classes {
            method.push(m.clone());
            class.push(c.name.clone());
            pixels.push(c.pixels as f64 / total_px.max(1) as f64);
            blocked.push(c.called_untraversable as f64 / c.pixels as f64);
            mare.push(c.relative_error / c.pixels as f64);
            error.push(if total_err > 0.0 {
                c.relative_error / total_err
            } else {
                0.0
            });
        }
    }
    let mut df = df!(
        "method" => method,
        "class" => class,
        "pixel_share" => pixels,
        "called_untraversable" => blocked,
        "mare" => mare,
        "error_share" => error,
    )?;
    energymap_formats::table::write_csv(path, &mut df)?;
    Ok(())
}

/// `tables/<name>_breakdown.csv`: per method, the four kinds of pixel of its error.
fn write_breakdown(path: &Path, methods: &[String], parts: &[ErrorBreakdown]) -> Result<()> {
    let (mut method, mut part, mut pixels, mut error, mut mare) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (m, b) in methods.iter().zip(parts) {
        for (name, p) in [
            ("untraversable called traversable", b.missed_untraversable),
            ("traversable called untraversable", b.false_untraversable),
            ("class boundary (traversability right)", b.boundary),
            ("interior (traversability right)", b.interior),
        ] {
            method.push(m.to_string());
            part.push(name);
            pixels.push(p.pixel_share);
            error.push(p.error_share);
            mare.push(p.mare);
        }
    }
    let mut df = df!(
        "method" => method, "pixels" => part, "pixel_share" => pixels,
        "error_share" => error, "mare" => mare,
    )?;
    energymap_formats::table::write_csv(path, &mut df)?;
    Ok(())
}

/// The real held-out site's test crops with the maps the network fine-tuned on it by
/// `real_imagery` predicts (the pretrained network's when that did not run), and its robot;
/// `None` without the real imagery.
pub fn real_maps(cx: &mut Context, encoder: Backbone) -> Result<Option<SiteMaps>> {
    let Some(site) = super::adaptation::dubai(cx)? else {
        return Ok(None);
    };
    let saved = match encoder {
        Backbone::Scratch => "models/dubai/model.bpk",
        Backbone::EfficientNetLite0 => "models/dubai-lite/model.bpk",
    };
    let net = cx.saved_or_pretrained_on(saved, encoder)?;
    let gsd = f64::from(site.sample.logging.gsd_m);
    let maps = cx.predict(&net, &site.test, f32::NAN)?;
    let maps = energy_maps(maps, site.robot.untraversable_cost, gsd)?;
    Ok(Some((site.samples, maps, site.robot)))
}

/// The predicted map of every example of a split, for the planner.
pub fn predicted_maps(
    cx: &mut Context,
    split: &str,
    net: &EnergyNet,
) -> Result<(Vec<Sample>, Vec<EnergyMap>)> {
    let (samples, examples) = cx.samples_and_examples(split)?;
    let maps = cx.predict(net, &examples, f32::NAN)?;
    let cost = cx.dataset.robot_of(split)?.untraversable_cost;
    let gsd = f64::from(cx.dataset.sample.logging.gsd_m);
    Ok((samples, energy_maps(maps, cost, gsd)?))
}

/// Network maps (NaN where it calls the ground untraversable) as energy maps; a regressed e at
/// or above the robot's fixed untraversable cost counts as untraversable too.
fn energy_maps(maps: Vec<Grid<f32>>, cost: f32, gsd: f64) -> Result<Vec<EnergyMap>> {
    maps.into_iter()
        .map(|m| Ok(EnergyMap::from_priced(m, cost, gsd)?))
        .collect()
}

/// The first `rows` examples as rows of [`map_row`], stacked into `path` (under the output).
fn write_map_figure(
    cx: &Context,
    net: &EnergyNet,
    samples: &[Sample],
    examples: &[Example],
    rows: usize,
    cost: f32,
    path: &str,
) -> Result<()> {
    let k = examples.len().min(rows);
    let preds = cx.predict(net, &examples[..k], cost)?;
    let mut figure = Vec::new();
    for ((s, ex), pred) in samples.iter().zip(examples).zip(&preds) {
        let (truth, mask) = truth_of(ex, cost)?;
        figure.push(map_row(s, pred, &truth, &mask)?);
    }
    write_png(&cx.out.join(path), &stacked(&figure, 8))?;
    Ok(())
}

/// aerial | measurements | predicted | truth | |error| with titles and colour bars.
fn map_row(
    s: &Sample,
    pred: &Grid<f32>,
    truth: &Grid<f32>,
    mask: &Grid<bool>,
) -> Result<image::RgbImage> {
    let (lo, hi) = (100.0, 250.0);
    let err = Grid::from_vec(
        pred.width(),
        pred.height(),
        pred.as_slice()
            .iter()
            .zip(truth.as_slice())
            .zip(mask.as_slice())
            .map(|((p, t), &m)| {
                if m && t.is_finite() {
                    (p - t).abs()
                } else {
                    f32::NAN
                }
            })
            .collect(),
    )
    .context("one error per pixel")?;
    let m = map_metrics(pred, truth, Some(mask))?;
    Ok(side_by_side(
        &[
            titled(&s.scene.rgb, "aerial image")?,
            titled(
                &overlay_measurements(&s.scene.rgb, &s.measurements, lo, hi, 1),
                "measurements",
            )?,
            titled(&colour_map(pred, lo, hi), "predicted")?,
            titled(
                &with_colour_bar(&colour_map(truth, lo, hi), lo, hi, "e (J/m)")?,
                "ground truth",
            )?,
            titled(
                &with_colour_bar(&colour_map(&err, 0.0, 60.0), 0.0, 60.0, "|error| (J/m)")?,
                &format!("error ({:.1} %)", 100.0 * m.mare),
            )?,
        ],
        8,
    ))
}

/// aerial | measurements | each map, titled with its error | truth, on one colour scale: how
/// methods compare on one image. Untraversable pixels of the maps carry the fixed cost.
fn comparison_row(
    s: &Sample,
    maps: &[(&str, Grid<f32>)],
    truth: &Grid<f32>,
    mask: &Grid<bool>,
) -> Result<image::RgbImage> {
    let (lo, hi) = (100.0, 250.0);
    // Small crops are enlarged (nearest neighbour) to the colour bar's height.
    let k = (256 / s.scene.rgb.width().max(1)).max(1);
    let big = |img: &image::RgbImage| {
        image::imageops::resize(
            img,
            img.width() * k,
            img.height() * k,
            image::imageops::FilterType::Nearest,
        )
    };
    let mut panels = vec![
        titled(&big(&s.scene.rgb), "aerial image")?,
        titled(
            &big(&overlay_measurements(
                &s.scene.rgb,
                &s.measurements,
                lo,
                hi,
                1,
            )),
            "measurements",
        )?,
    ];
    for (name, map) in maps {
        let m = map_metrics(map, truth, Some(mask))?;
        panels.push(titled(
            &big(&colour_map(map, lo, hi)),
            &format!("{name} ({:.1} %)", 100.0 * m.mare),
        )?);
    }
    panels.push(titled(
        &with_colour_bar(&big(&colour_map(truth, lo, hi)), lo, hi, "e (J/m)")?,
        "ground truth",
    )?);
    Ok(side_by_side(&panels, 8))
}

/// `learning_curve.csv` and `.png`: training loss and validation error per epoch.
fn write_learning_curve(out: &Path, runs: &[(&str, &Vec<EpochRecord>)]) -> Result<()> {
    let (mut fusion, mut epoch, mut step, mut secs, mut loss, mut mare) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (name, records) in runs {
        for r in records.iter() {
            fusion.push(name.to_string());
            epoch.push(r.epoch);
            step.push(r.step);
            secs.push(r.seconds);
            loss.push(r.train_loss);
            mare.push(r.val.map(|v| v.mare));
        }
    }
    let mut df = df!(
        "fusion" => fusion, "epoch" => epoch, "step" => step, "seconds" => secs,
        "train_loss" => loss, "val_mare" => mare,
    )?;
    energymap_formats::table::write_csv(&out.join("tables/learning_curve.csv"), &mut df)?;
    let series = |f: &dyn Fn(&EpochRecord) -> Option<f64>, what: &str| -> Vec<Series> {
        runs.iter()
            .map(|(name, rs)| Series {
                name: format!("{name}: {what}"),
                points: rs
                    .iter()
                    .filter_map(|r| f(r).map(|v| (r.step as f64, v)))
                    .collect(),
                markers: false,
            })
            .collect()
    };
    let err = LineChart {
        title: "validation error".into(),
        x_label: "optimiser step".into(),
        y_label: "mean absolute relative error (%)".into(),
        series: series(&|r| r.val.map(|v| 100.0 * v.mare), "validation"),
        reference_lines: vec![(2.0, "the reference's 2 %".into())],
        log_y: true,
    };
    let loss = LineChart {
        title: "training loss".into(),
        x_label: "optimiser step".into(),
        y_label: "loss (normalised MSE + 0.1 BCE)".into(),
        series: series(&|r| Some(r.train_loss), "training"),
        reference_lines: vec![],
        log_y: true,
    };
    write_png(
        &out.join("figures/learning_curve.png"),
        &side_by_side(
            &[line_chart(&err, 640, 420)?, line_chart(&loss, 640, 420)?],
            8,
        ),
    )?;
    Ok(())
}

/// A progress callback for fine-tuning runs: a bar over the steps.
fn step_progress(steps: u64) -> impl FnMut(energymap_model::Progress) {
    let bar = Bar::labelled("fine-tune", steps, "steps");
    move |p| {
        bar.set(p.step, || format!("loss {:.4}", p.loss));
        if p.step >= steps {
            bar.finish();
        }
    }
}
