//! What the experiments share: the profile, the dataset, the trained networks (trained once,
//! cached under `models/`, resumed when cut short), and the maps they predict.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use energymap_data::{Measurements, RobotProfile, Scene};
use energymap_data::{Sample, SampleConfig};
use energymap_grid::EnergyMap;
use energymap_grid::Grid;
use energymap_model::{
    Augment, Backbone, CostRandomisation, Device, EnergyNet, EpochRecord, Example, ExampleSource,
    Fusion, Mixture, RunEnv, SceneSource, Schedule, TrainConfig, Trainable, Trainer, UNetConfig,
};
use energymap_model::{FinetunePlan, NewSite, measured_samples};
use energymap_pipeline::{
    Bar, GpPredictor, Stage, StageState, TrainingRun, finished_records, measured, open_trainer,
};
use energymap_synthetic::DatasetConfig;
use serde_json::json;

use crate::models::Model;
use crate::profile::*;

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
    pub(crate) pretrained: Option<Trained>,
    /// [`Profile::lite_net`], trained: after its first (frozen) phase, and after both.
    pub(crate) lite_frozen: Option<Trained>,
    pub(crate) lite: Option<Trained>,
    pub(crate) finetuned: Option<EnergyNet>,
    /// The held-out checks run so far: (site key, plan seed, encoder) and what each chose.
    pub(crate) checks: Vec<((&'static str, u64, Backbone), energymap_model::StepChoice)>,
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
    pub(crate) fn followed_by(self, next: Trained) -> Trained {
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
pub(crate) struct Phase<'a> {
    pub(crate) trainable: Trainable,
    pub(crate) freeze_batch_norm: bool,
    pub(crate) untraversable_weight: f32,
    pub(crate) learning_rate: f64,
    pub(crate) steps: u64,
    pub(crate) after: Option<(&'a str, &'a Phase<'a>)>,
}

impl Phase<'_> {
    /// The profile's pretraining from the seed, with `trainable` learning.
    pub(crate) fn first(p: &Profile, trainable: Trainable) -> Phase<'static> {
        Phase {
            trainable,
            freeze_batch_norm: false,
            untraversable_weight: default_untraversable_weight(),
            learning_rate: p.learning_rate,
            steps: p.train_steps,
            after: None,
        }
    }

    pub(crate) fn train_config(&self, batch: usize) -> TrainConfig {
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
        let t = self.train_fresh(Model::Early, &config)?;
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
                let (frozen, both) = self.train_lite(Model::LiteEarly, &config)?;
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
    pub(crate) fn train_fresh(&self, model: Model, config: &UNetConfig) -> Result<Trained> {
        self.train(
            model,
            config,
            &Phase::first(&self.profile, Trainable::All),
            None,
        )
    }

    /// A network on the pretrained encoder in the profile's two phases, into `model`'s
    /// folder and its [`Model::unfrozen`] one's: the first phase's network and the final one
    /// (the same without a second phase).
    pub(crate) fn train_lite(
        &self,
        model: Model,
        config: &UNetConfig,
    ) -> Result<(Trained, Trained)> {
        let p = &self.profile;
        let mut first = Phase::first(p, p.lite_trainable);
        // Every weight learning from the start keeps the ImageNet batch-norm statistics, as
        // the second phase does: batches of 4 are too few to estimate them.
        first.freeze_batch_norm = matches!(p.lite_trainable, Trainable::All);
        let frozen = self.train(model, config, &first, None)?;
        if p.lite_unfrozen_steps == 0 {
            return Ok((frozen.clone(), frozen));
        }
        let second = Phase {
            trainable: Trainable::All,
            freeze_batch_norm: true,
            untraversable_weight: p.lite_unfrozen_untraversable_weight,
            learning_rate: p.lite_unfrozen_learning_rate,
            steps: p.lite_unfrozen_steps,
            after: Some((model.name(), &first)),
        };
        let unfrozen = model
            .unfrozen()
            .context("a second phase needs a network to make")?;
        let next = self.train(unfrozen, config, &second, Some(&frozen))?;
        Ok((frozen.clone(), frozen.followed_by(next)))
    }

    /// The held-out check of `plan` on `site`, from the pretrained network on `encoder`: run
    /// once per site, seed and encoder in one run of the study, so that `finetune_options`
    /// scores the very choice the study's own fine-tuning makes without paying for the check
    /// again. The second value says whether an earlier experiment ran it (its `seconds` are
    /// that run's).
    pub fn held_out_check(
        &mut self,
        site: &crate::context::Site,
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
    /// ([`crate::context::plan_for`]): the held-out check (once per site, seed and encoder),
    /// then the steps it chose, scored on `test`, with its checkpoint in `model`'s folder
    /// (emptied first).
    pub fn adapted_on(
        &mut self,
        site: &crate::context::Site,
        encoder: Backbone,
        test: &[Example],
        model: Model,
        progress: &mut dyn FnMut(energymap_model::Progress),
    ) -> Result<energymap_model::Adapted> {
        let net = self.pretrained_on(encoder)?.net;
        let dir = model.dir(&self.out);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let plan = crate::context::plan_for(self, site.seed, encoder);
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
        self.saved_or_pretrained(Model::Finetuned)
    }

    /// [`Self::garden_net`] on `encoder`: the pretrained-encoder network as
    /// `finetune_new_robot` fine-tuned it, or as pretrained.
    pub fn garden_net_on(&mut self, encoder: Backbone) -> Result<EnergyNet> {
        match encoder {
            Backbone::Scratch => self.garden_net(),
            Backbone::EfficientNetLite0 => {
                self.saved_or_pretrained_on(Model::FinetunedLite, encoder)
            }
        }
    }

    /// The network `model` on `encoder` that an earlier experiment saved, or the pretrained
    /// one when that experiment did not run.
    pub fn saved_or_pretrained_on(&mut self, model: Model, encoder: Backbone) -> Result<EnergyNet> {
        let saved = model.checkpoint(&self.out);
        if energymap_model::checkpoint_exists(&saved) {
            let config = match encoder {
                Backbone::Scratch => &self.profile.net,
                Backbone::EfficientNetLite0 => &self.profile.lite_net,
            };
            return Ok(EnergyNet::load(&saved, Some(config), &self.device)?.0);
        }
        Ok(self.pretrained_on(encoder)?.net)
    }

    /// The network `model` that an earlier experiment saved, or the pretrained one when that
    /// experiment did not run.
    pub fn saved_or_pretrained(&mut self, model: Model) -> Result<EnergyNet> {
        let saved = model.checkpoint(&self.out);
        if energymap_model::checkpoint_exists(&saved) {
            return Ok(EnergyNet::load(&saved, Some(&self.profile.net), &self.device)?.0);
        }
        Ok(self.pretrained()?.net)
    }

    pub(crate) fn rover(&self) -> Result<RobotProfile> {
        Ok(self.dataset.robot_of("cornfield-train")?)
    }

    /// Trains a network of `config` on the cornfield-train split mixed with the real
    /// pretraining tiles (randomised Rover costs on both), validated on `cornfield-val`, into
    /// `model`'s folder, as `phase` says: from the seed, or continuing `start` (the network of
    /// the phase before); resumes a run cut short.
    pub(crate) fn train(
        &self,
        model: Model,
        config: &UNetConfig,
        phase: &Phase<'_>,
        start: Option<&Trained>,
    ) -> Result<Trained> {
        let (dir, name) = (model.dir(&self.out), model.name());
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
        let resume = energymap_model::checkpoint_exists(&model.checkpoint(&self.out));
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
    pub(crate) fn phase_inputs(&self, config: &UNetConfig, phase: &Phase<'_>) -> serde_json::Value {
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
    pub(crate) fn pretraining_source(
        &self,
        robot: &RobotProfile,
    ) -> Result<(Box<dyn ExampleSource>, String)> {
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

    pub(crate) fn predict(
        &self,
        net: &EnergyNet,
        examples: &[Example],
        cost: f32,
    ) -> Result<Vec<Grid<f32>>> {
        let batch = self.profile.batch;
        Ok(net.predict_batched(examples, cost, batch, false, &self.device)?)
    }
}

/// The GP baseline's map from `m`: the posterior mean with hyperparameters fitted to `m`. A
/// crop the transects cross on a single pixel gets a constant-mean GP's answer there, the
/// measurement itself.
pub(crate) fn gp_map(m: &Measurements, gsd: f64, seed: u64) -> Result<Grid<f32>> {
    Ok(GpPredictor::new(seed).map(m, gsd)?)
}

/// The map with its untraversable (NaN) pixels at the fixed cost, as the metrics price them.
pub(crate) fn priced(map: &Grid<f32>, cost: f32) -> Grid<f32> {
    map.map(|&v| if v.is_nan() { cost } else { v })
}

/// A site's test crops, their maps and the robot measuring them.
pub type SiteMaps = (Vec<Sample>, Vec<EnergyMap>, RobotProfile);

/// The real held-out site's test crops with the maps the network fine-tuned on it by
/// `real_imagery` predicts (the pretrained network's when that did not run), and its robot;
/// `None` without the real imagery.
pub fn real_maps(cx: &mut Context, encoder: Backbone) -> Result<Option<SiteMaps>> {
    let Some(site) = crate::context::dubai(cx)? else {
        return Ok(None);
    };
    let saved = match encoder {
        Backbone::Scratch => Model::Dubai,
        Backbone::EfficientNetLite0 => Model::DubaiLite,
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
pub(crate) fn energy_maps(maps: Vec<Grid<f32>>, cost: f32, gsd: f64) -> Result<Vec<EnergyMap>> {
    maps.into_iter()
        .map(|m| Ok(EnergyMap::from_priced(m, cost, gsd)?))
        .collect()
}

/// A progress callback for fine-tuning runs: a bar over the steps.
pub(crate) fn step_progress(steps: u64) -> impl FnMut(energymap_model::Progress) {
    let bar = Bar::labelled("fine-tune", steps, "steps");
    move |p| {
        bar.set(p.step, || format!("loss {:.4}", p.loss));
        if p.step >= steps {
            bar.finish();
        }
    }
}

/// A new site and robot to adapt to: a few labelled images (the crops of each) and a test set.
pub struct Site {
    pub name: &'static str,
    /// `garden` or `dubai`: where its figures go in the results.
    pub key: &'static str,
    /// The seed of the study's own fine-tuning here (`finetune_new_robot` on the garden,
    /// `real_imagery` on the Dubai tiles); `finetune_options` checks with it too.
    pub seed: u64,
    pub images: Vec<Vec<Scene>>,
    pub robot: RobotProfile,
    pub sample: SampleConfig,
    pub test: Vec<Example>,
    /// The measured samples of `test`, in the same order (truth, labels, transects).
    pub samples: Vec<Sample>,
}

impl Site {
    /// The site as the model crate's fine-tuning takes it.
    pub fn new_site(&self) -> NewSite<'_> {
        NewSite {
            images: &self.images,
            robot: &self.robot,
            sample: &self.sample,
        }
    }

    /// Fine-tuning's examples: the site's images, re-measured by its robot as given.
    pub fn source(&self) -> SceneSource {
        SceneSource {
            scenes: self.images.iter().flatten().cloned().collect(),
            robot: self.robot.clone(),
            costs: CostRandomisation::none(),
            sample: self.sample.clone(),
            augment: Augment::geometric(),
        }
    }
}

/// The step size fine-tuning used before the warm-up (the options' reference).
pub(crate) const EARLIER_STEP_SIZE: f64 = 3e-4;

/// [`plan`] for the network on `encoder`: a pretrained encoder stays as pretraining left it
/// ([`crate::profile::Profile::lite_trainable`]), so a few images of one site move only the
/// decoder and the head.
pub fn plan_for(cx: &Context, seed: u64, encoder: energymap_model::Backbone) -> FinetunePlan {
    let mut plan = plan(cx, seed);
    if encoder == energymap_model::Backbone::EfficientNetLite0 {
        plan.train.trainable = cx.profile.lite_trainable;
    }
    plan
}

/// The plan the study fine-tunes with: the held-out check over the best option measured.
pub fn plan(cx: &Context, seed: u64) -> FinetunePlan {
    FinetunePlan {
        train: TrainConfig {
            learning_rate: cx.profile.finetune_learning_rate,
            batch_size: cx.profile.batch,
            freeze_batch_norm: true,
            ..TrainConfig::default()
        },
        max_steps: cx.profile.finetune_steps,
        check_every: (cx.profile.finetune_steps / 4).max(1),
        folds: 2,
        holdout_draws: 2,
        costs: CostRandomisation::none(),
        warmup_steps: (cx.profile.finetune_steps / 4).max(1),
        min_gain: energymap_model::DEFAULT_MIN_GAIN,
        seed,
        stop: Default::default(),
    }
}

/// The garden with the Husky: the garden-train images and the garden-test split.
pub fn garden(cx: &Context) -> Result<Site> {
    let robot = cx.dataset.robot_of("garden-train")?;
    let (samples, test) = cx.samples_and_examples("garden-test")?;
    let images = cx
        .dataset
        .samples("garden-train")?
        .into_iter()
        .map(|s| vec![s.scene])
        .collect();
    Ok(Site {
        name: "garden (Husky)",
        key: "garden",
        seed: cx.seed ^ 0x6761,
        images,
        robot,
        // Random crops of the pretraining's size: the quick profile's 128 px cost a quarter of
        // its 256 px images per step.
        sample: SampleConfig {
            size: cx.profile.train_size,
            ..cx.dataset.sample.clone()
        },
        test,
        samples,
    })
}

/// The real site held out from pretraining (tiles 5 and 6 of the Dubai imagery) with Husky
/// costs: 4 of its images to adapt on, the others' crops to test on. `None` without the
/// real imagery.
pub fn dubai(cx: &Context) -> Result<Option<Site>> {
    let Some(real) = &cx.real else {
        return Ok(None);
    };
    let robot = RobotProfile::resolve("husky", Some(real.folder.classes()))?;
    let size = cx.profile.train_size;
    let (adapt, test_images) = real.held_out();
    let images = adapt
        .iter()
        .map(|&i| Ok(vec![real.folder.scene(i)?]))
        .collect::<Result<Vec<_>>>()?;
    let mut test_scenes = Vec::new();
    for &i in &test_images {
        test_scenes.extend(real.folder.tiled_scenes(
            i,
            size,
            0,
            cx.profile.real_crops_per_image,
        )?);
    }
    let sample = SampleConfig {
        size,
        ..cx.dataset.sample.clone()
    };
    let (samples, test) = measured_samples(&test_scenes, &robot, &sample, cx.seed ^ 0x7265)?
        .into_iter()
        .unzip();
    Ok(Some(Site {
        name: "Dubai held-out tiles 5-6 (Husky)",
        key: "dubai",
        seed: cx.seed ^ 0x6475,
        images,
        robot,
        sample,
        test,
        samples,
    }))
}
