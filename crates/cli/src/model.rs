//! `train`, `finetune`, `predict` and `eval`: the network (and the GP baseline) on labelled
//! folders, images and measurement files.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use energymap_data::{ClassTable, Environment, RobotProfile, Scene};
use energymap_eval::MapMetrics;
use energymap_formats::LabelledFolder;
use energymap_model::{
    Backbone, CostRandomisation, EnergyNet, ExampleSource, FinetunePlan, Fusion, Head, LrDecay,
    RunEnv, SceneSource, Schedule, StopFlag, SyntheticSource, TrainConfig, Trainable, Trainer,
    UNetConfig, measured_examples,
};
use energymap_pipeline::{
    Bar, GpPredictor, MapPredictor, TrainingRun, UNetPredictor, checkpoint_path, evaluate_folder,
    has_checkpoint, open_trainer,
};
use energymap_synthetic::SampleConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

#[derive(Args)]
pub struct TrainArgs {
    /// Labelled folder to train on (images/, masks/, classes.toml); repeat for several.
    /// Images are cut into --size crops, re-measured along fresh transects at every draw.
    #[arg(long, required_unless_present = "synthetic")]
    data: Vec<PathBuf>,
    /// Train on fresh procedural scenes instead: cornfield, similar-cornfield or garden.
    #[arg(long, conflicts_with = "data")]
    synthetic: Option<Environment>,
    /// Labelled folder validated on after every epoch (with --synthetic: 16 fixed procedural
    /// scenes when absent).
    #[arg(long)]
    val: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArg,
    /// Folder for model.bpk (+ .json), optimizer.bpk and metrics.csv.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    net: NetArgs,
    #[command(flatten)]
    sampling: SamplingArgs,
    #[command(flatten)]
    schedule: ScheduleArgs,
    /// Robot costs per training image: randomised (x0.6-1.6 overall, x0.8-1.25 per class, so
    /// the network must read costs from the measurements) or fixed as given.
    #[arg(long, value_enum, default_value_t = Costs::Randomised)]
    costs: Costs,
    /// How crops of --data images are varied: `real` (turns, mirroring, GSD 0.7-1.4x, colour,
    /// exposure, blur and JPEG artefacts: what other flights and cameras change), `turns`
    /// (turns and mirroring only) or `none`. Synthetic scenes are always turned and mirrored.
    #[arg(long, value_enum, default_value_t = Augmentation::Real)]
    augment: Augmentation,
    /// Continue the run whose checkpoint is in --out.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args)]
pub struct FinetuneArgs {
    /// Checkpoint to start from (model.bpk, or the folder holding it).
    #[arg(long)]
    model: PathBuf,
    /// Labelled folder of the new site.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    robot: RobotArg,
    /// Labelled images used for fine-tuning: the folder's first N (sorted by name); the rest
    /// are the test set unless --test is given.
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1_000_000))]
    images: usize,
    /// Separate labelled test folder.
    #[arg(long)]
    test: Option<PathBuf>,
    /// Folder for the fine-tuned checkpoint and its metrics.csv.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    sampling: SamplingArgs,
    #[command(flatten)]
    schedule: FinetuneScheduleArgs,
    #[arg(long, value_enum, default_value_t = Costs::Fixed)]
    costs: Costs,
    /// Continue the interrupted fine-tuning whose checkpoint is in --out (to the step count
    /// its held-out check chose).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args)]
pub struct EvalArgs {
    /// Checkpoint (model.bpk or its folder); required with --method unet.
    #[arg(long, required_if_eq("method", "unet"))]
    model: Option<PathBuf>,
    /// Labelled folder to evaluate on.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    robot: RobotArg,
    /// unet: the network; gp: the GP baseline on the same transects.
    #[arg(long, value_enum, default_value_t = Method::Unet)]
    method: Method,
    #[command(flatten)]
    sampling: SamplingArgs,
    /// Crops per forward pass (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    batch: usize,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args)]
struct RobotArg {
    /// A built-in profile (rover, husky), a profile TOML file, or a cost key of the labelled
    /// folder's classes.toml.
    #[arg(long)]
    robot: String,
}

#[derive(Args)]
struct NetArgs {
    /// U-Net base width (channels of the first level, 1 to 512).
    #[arg(long, default_value_t = 16, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=512))]
    width: usize,
    /// U-Net depth (poolings, 1 to 10; default 4, and 5 with the pretrained encoder, which
    /// takes no other); image sides must be multiples of 2^depth.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=10))]
    depth: Option<usize>,
    /// scratch: the U-Net's own encoder, trained from nothing; efficientnet-lite0: the
    /// ImageNet-pretrained EfficientNet-Lite0 (fetched once by `energymap weights fetch`, or on
    /// first use). Checkpoints record it: finetune, predict and eval need no flag.
    #[arg(long, default_value = "scratch")]
    encoder: Backbone,
    /// early: RGB and measurements enter the first convolution together; late: separate
    /// encoders, concatenated at every level and fused in the decoder.
    #[arg(long, default_value = "early")]
    fusion: Fusion,
    /// pooled: soft segments, each taking the mean of the measurements on it, the direct
    /// value where nothing on a segment was measured (lower error than direct after the same
    /// training: `cargo xtask reproduce` measures both); direct: e per pixel from a 1x1
    /// convolution (the reference).
    #[arg(long, default_value = "pooled")]
    head: Head,
}

#[derive(Args)]
struct SamplingArgs {
    /// Crop side (px) the labelled images are cut into (16 to 8192).
    #[arg(long, default_value_t = 256, allow_negative_numbers = true, value_parser = crate::flags::int_in(16..=8192))]
    size: usize,
    /// Ground sample distance (m/px) the network works at: plain images are taken to be at
    /// it, and georeferenced ones (GeoTIFF, world file) at another GSD are resampled to it
    /// before cropping.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    gsd: f32,
}

#[derive(Args)]
struct ScheduleArgs {
    /// Optimiser steps in all (a resumed run counts the steps already taken).
    #[arg(long, default_value_t = 2000, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    steps: u64,
    /// Stop after this many minutes of wall time (after the current step, with a checkpoint).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    minutes: Option<f64>,
    /// Steps per epoch: a validation pass and a metrics.csv row after each.
    #[arg(long, default_value_t = 50, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    steps_per_epoch: u64,
    /// Checkpoint every this many steps (0: only at the end, on Ctrl-C and on --minutes).
    #[arg(long, default_value_t = 200, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    checkpoint_every: u64,
    /// Images per step (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    batch: usize,
    /// Adam step size (a positive number).
    #[arg(long, default_value_t = 1e-4, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    lr: f64,
    /// Step-size schedule over --steps: `cosine` decays it to a twentieth by the last step
    /// (a run stopped early by --minutes stops partway down), `constant` keeps it.
    #[arg(long, value_enum, default_value_t = Decay::Cosine)]
    lr_decay: Decay,
}

/// Fine-tuning's schedule: the defaults are the best setting measured by `cargo xtask
/// reproduce`'s `finetune_options` (docs/journal/2026-12-15-fine-tuning.md), sized to finish within 5 minutes on
/// 2 CPU cores at 256 px.
#[derive(Args)]
struct FinetuneScheduleArgs {
    /// The most optimiser steps on all images (the held-out check may choose fewer, or none).
    #[arg(long, default_value_t = 60, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    steps: u64,
    /// Held-out check: fold f fine-tunes on all images but every --folds-th (from f) and
    /// measures those along fresh transects every --check-every steps; the step count with the
    /// lowest mean error is then taken on all images, and none when no step beats the
    /// pretrained network by --min-gain. 0 skips the check and takes --steps.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=64))]
    folds: usize,
    /// Steps between two looks of the held-out check.
    #[arg(long, default_value_t = 15, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    check_every: u64,
    /// Transect draws over each held-out crop.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=64))]
    holdout_draws: usize,
    /// The share of the pretrained network's held-out error that fine-tuning must save for
    /// the check to take it (0 to below 1): a smaller gain is within the check's noise.
    #[arg(long, default_value_t = energymap_model::DEFAULT_MIN_GAIN, allow_negative_numbers = true, value_parser = crate::flags::share_below_one)]
    min_gain: f64,
    /// Batch norm: `frozen` normalises by the pretrained running statistics (its scale and
    /// shift still learn); `trained` normalises by each batch of the few images and moves the
    /// running statistics toward them, which made fine-tuned maps worse.
    #[arg(long, value_enum, default_value_t = BatchNormMode::Frozen)]
    batch_norm: BatchNormMode,
    /// What learns: all, decoder (and head), head.
    #[arg(long, value_enum, default_value_t = TrainableArg::All)]
    trainable: TrainableArg,
    /// Pull toward the pretrained weights after every step (a fraction, 0 to 1; L2-SP).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f64)]
    pull: f64,
    /// Stop after this many minutes of wall time (after the current step, with a checkpoint).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    minutes: Option<f64>,
    /// Steps per epoch: a metrics.csv row after each.
    #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(1))]
    steps_per_epoch: u64,
    /// Checkpoint every this many steps (0: only at the end, on Ctrl-C and on --minutes).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    checkpoint_every: u64,
    /// Images per step (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    batch: usize,
    /// Adam step size (a positive number), reached after --warmup steps (6e-4 beat 3e-4 and
    /// 1e-4 on both of the study's full-profile sites; see docs/journal/2026-12-15-fine-tuning.md).
    #[arg(long, default_value_t = 6e-4, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    lr: f64,
    /// Steps of a linear warm-up to --lr (0: the full step size from the first step, which
    /// can knock the pretrained network off course: see the study's finetune_options).
    #[arg(long, default_value_t = 15, allow_negative_numbers = true, value_parser = crate::flags::u64_at_least(0))]
    warmup: u64,
}

impl FinetuneScheduleArgs {
    fn schedule_args(&self) -> ScheduleArgs {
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

    fn train_config(&self) -> TrainConfig {
        TrainConfig {
            freeze_batch_norm: self.batch_norm == BatchNormMode::Frozen,
            trainable: match self.trainable {
                TrainableArg::All => Trainable::All,
                TrainableArg::Decoder => Trainable::Decoder,
                TrainableArg::Head => Trainable::Head,
            },
            pull_to_start: self.pull,
            ..train_config(&self.schedule_args())
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BatchNormMode {
    Frozen,
    Trained,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TrainableArg {
    All,
    Decoder,
    Head,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Decay {
    Cosine,
    Constant,
}

#[derive(Args)]
pub struct CommonArgs {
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
enum Costs {
    Randomised,
    Fixed,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Augmentation {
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
pub enum Method {
    Unet,
    Gp,
}

pub fn train(a: &TrainArgs, quiet: bool) -> Result<()> {
    let devices = energymap_model::devices(&a.common.device)?;
    let device = devices[0].clone();
    let sample = sample_config(&a.sampling)?;
    let config = UNetConfig {
        base_width: a.net.width,
        depth: a.net.depth.unwrap_or(a.net.encoder.default_depth()),
        fusion: a.net.fusion,
        head: a.net.head,
        encoder: a.net.encoder,
    };
    config.validate()?;
    config.check_input(sample.size, sample.size)?;
    let costs = match a.costs {
        Costs::Randomised => CostRandomisation::default(),
        Costs::Fixed => CostRandomisation::none(),
    };
    let (mut source, robot, classes, what): (Box<dyn ExampleSource>, _, _, String) =
        if let Some(env) = a.synthetic {
            let classes = env.class_table();
            let robot = RobotProfile::resolve(&a.robot.robot, Some(&classes))?;
            let source = SyntheticSource {
                environment: env,
                robot: robot.clone(),
                costs,
                sample: sample.clone(),
                augment: true,
            };
            (Box::new(source), robot, classes, env.name().to_string())
        } else {
            let mut scenes = Vec::new();
            let mut classes = None;
            for dir in &a.data {
                let (s, c) = folder_scenes(dir, None, &sample)?;
                scenes.extend(s);
                classes.get_or_insert(c);
            }
            let classes = classes.context("--data names no folder")?;
            let robot = RobotProfile::resolve(&a.robot.robot, Some(&classes))?;
            let source = SceneSource {
                scenes,
                robot: robot.clone(),
                costs,
                sample: sample.clone(),
                augment: a.augment.into(),
            };
            let what = a
                .data
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ");
            (Box::new(source), robot, classes, what)
        };
    robot.validate()?;
    robot.class_costs(&classes)?;
    let validation = match (&a.val, a.synthetic) {
        (Some(dir), _) => {
            let (scenes, _) = folder_scenes(dir, None, &sample)?;
            measured_examples(&scenes, &robot, &sample, a.common.seed ^ 0x0076_616c)?
        }
        (None, Some(_)) => {
            let mut val = SyntheticSource {
                environment: a.synthetic.unwrap_or(Environment::Cornfield),
                robot: robot.clone(),
                costs: CostRandomisation::none(),
                sample: sample.clone(),
                augment: false,
            };
            val.draw(
                16,
                &mut ChaCha8Rng::seed_from_u64(a.common.seed ^ 0x0076_616c),
            )?
        }
        (None, None) => Vec::new(),
    };

    let train = train_config(&a.schedule);
    let resume = resuming(&a.out, a.resume)?;
    let mut trainer = open_trainer(&a.out, resume, &config, a.common.seed, train, &device)?
        .with_data_parallel(&devices);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut schedule = schedule(
        &a.schedule,
        a.common.seed,
        json!({ "data": what, "robot": robot.name, "size": sample.size, "gsd_m": sample.logging.gsd_m }),
    );
    schedule.stop = stop_on_signals()?;
    let bar = Bar::new(schedule.steps, "steps", quiet);
    let start = Instant::now();
    let run = TrainingRun {
        schedule: &schedule,
        env: RunEnv {
            examples: &validation,
            untraversable_cost: robot.untraversable_cost,
            out_dir: Some(&a.out),
            device: &device,
        },
        bar: &bar,
    };
    let records = run.run(&mut trainer, source.as_mut())?;
    interrupted(&schedule, trainer.steps(), &a.out)?;
    let last = records.last();
    let model = a.out.join("model.bpk");
    if a.common.json {
        println!(
            "{}",
            json!({
                "model": model.display().to_string(),
                "steps": trainer.steps(),
                "seconds": start.elapsed().as_secs_f64(),
                "train_loss": last.map(|r| r.train_loss),
                "val": last.and_then(|r| r.val),
                "metrics_csv": a.out.join("metrics.csv").display().to_string(),
            })
        );
    } else if !quiet {
        println!(
            "{} steps in {:.1} s, last loss {:.4}{}",
            trainer.steps(),
            start.elapsed().as_secs_f64(),
            last.map_or(f64::NAN, |r| r.train_loss),
            last.and_then(|r| r.val)
                .map_or(String::new(), |v| format!(", {}", describe(&v)))
        );
        println!(
            "wrote {} and {}",
            model.display(),
            a.out.join("metrics.csv").display()
        );
    }
    Ok(())
}

pub fn finetune(a: &FinetuneArgs, quiet: bool) -> Result<()> {
    let device = energymap_model::device(&a.common.device)?;
    let sample = sample_config(&a.sampling)?;
    let model = checkpoint_path(&a.model);
    let (net, meta) = EnergyNet::load(&model, None, &device)?;
    let folder = LabelledFolder::open(&a.data)?;
    check_image_count(a, &folder)?;
    // One group of crops per image: the held-out check holds out whole images.
    let factors = gsd_factors(&folder, sample.logging.gsd_m)?;
    let images = (0..a.images)
        .map(|i| folder.scenes_scaled(Some(i..i + 1), sample.size, &factors))
        .collect::<energymap_data::Result<Vec<_>>>()?;
    let robot = RobotProfile::resolve(&a.robot.robot, Some(folder.classes()))?;
    robot.class_costs(folder.classes())?;
    let test_scenes = match &a.test {
        Some(dir) => folder_scenes(dir, None, &sample)?.0,
        None => folder.scenes_scaled(Some(a.images..folder.len()), sample.size, &factors)?,
    };
    let test = measured_examples(&test_scenes, &robot, &sample, a.common.seed ^ 0x7465_7374)?;
    let costs = match a.costs {
        Costs::Randomised => CostRandomisation::default(),
        Costs::Fixed => CostRandomisation::none(),
    };
    if a.schedule.folds > 0 && a.images < 2 && !a.resume {
        bail!(
            "the held-out check needs at least 2 labelled --images to hold some out, got {}; \
             pass --folds 0 to fine-tune without it",
            a.images
        );
    }
    let resume = resuming(&a.out, a.resume)?;
    let stop = stop_on_signals()?;
    let plan = FinetunePlan {
        train: a.schedule.train_config(),
        max_steps: a.schedule.steps,
        check_every: a.schedule.check_every,
        folds: a.schedule.folds,
        holdout_draws: a.schedule.holdout_draws,
        costs,
        warmup_steps: a.schedule.warmup,
        min_gain: a.schedule.min_gain,
        seed: a.common.seed,
        stop: stop.clone(),
    };
    // The pretrained network's error is the bar fine-tuning is judged against, resumed or not.
    let before = energymap_model::evaluate(
        &net,
        &test,
        robot.untraversable_cost,
        plan.train.batch_size,
        &device,
    )?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    // How many steps: what the interrupted run's check chose, or this run's check.
    let (steps, check) = if resume {
        let meta = energymap_model::read_meta(&a.out.join("model.bpk"))?;
        let chosen = meta.notes["run"]["check"]["steps"].as_u64();
        (chosen.unwrap_or(plan.max_steps), None)
    } else if plan.folds == 0 {
        (plan.max_steps, None)
    } else {
        let site = energymap_model::NewSite {
            images: &images,
            robot: &robot,
            sample: &sample,
        };
        let choice = held_out_check(&net, site, &plan, &device, quiet)?;
        (choice.steps, Some(choice))
    };
    let notes = json!({
        "finetuned_from": model.display().to_string(),
        "from_step": meta.step,
        "data": a.data.display().to_string(),
        "images": a.images,
        "robot": robot.name,
        "size": sample.size,
        "check": check,
    });
    let (report, kept) = if steps == 0 {
        // No step beat the pretrained network on held-out images: its weights are the result.
        net.save(&a.out.join("model.bpk"), meta.step, json!({ "run": notes }))?;
        (energymap_model::FinetuneReport::unchanged(before), true)
    } else {
        let trainer = if resume {
            let mut t = Trainer::resume(&a.out, Some(net.config()), plan.train.clone(), &device)?;
            t.anchor_to(&net)?;
            t
        } else {
            Trainer::new(net, plan.train.clone(), &device)
        };
        let mut schedule = schedule(&a.schedule.schedule_args(), a.common.seed, notes);
        schedule.steps = steps;
        schedule.stop = stop;
        schedule.decay = LrDecay::Warmup {
            steps: plan.warmup_steps,
        };
        let mut source = plan.source(images.into_iter().flatten().collect(), &robot, &sample);
        let bar = Bar::new(schedule.steps, "steps", quiet);
        bar.set(trainer.steps(), String::new);
        let report = energymap_model::finetune_from(
            before,
            trainer,
            &mut source,
            &schedule,
            energymap_model::RunEnv {
                examples: &test,
                untraversable_cost: robot.untraversable_cost,
                out_dir: Some(&a.out),
                device: &device,
            },
            &mut |p| bar.set(p.step, || format!("loss {:.4}", p.loss)),
        );
        bar.finish();
        let report = report?.1;
        interrupted(&schedule, report.steps, &a.out)?;
        (report, false)
    };
    let seconds = report.seconds + check.as_ref().map_or(0.0, |c| c.seconds);
    let outcome = Tuned {
        report: &report,
        kept,
        check: check.as_ref(),
        seconds,
        test_crops: test.len(),
    };
    print_finetune(a, &outcome, quiet);
    Ok(())
}

/// What a fine-tuning did, for its report.
struct Tuned<'a> {
    report: &'a energymap_model::FinetuneReport,
    kept: bool,
    check: Option<&'a energymap_model::StepChoice>,
    seconds: f64,
    test_crops: usize,
}

fn print_finetune(a: &FinetuneArgs, o: &Tuned<'_>, quiet: bool) {
    if a.common.json {
        println!(
            "{}",
            json!({
                "model": a.out.join("model.bpk").display().to_string(),
                "before": o.report.before,
                "after": o.report.after,
                "seconds": o.seconds,
                "steps": o.report.steps,
                "kept_pretrained": o.kept,
                "check": o.check,
                "images": a.images,
                "test_crops": o.test_crops,
            })
        );
    } else if !quiet {
        if let Some(c) = o.check {
            let curve: Vec<String> = c
                .curve
                .iter()
                .enumerate()
                .map(|(k, (s, e))| {
                    let folds: Vec<String> = c
                        .folds
                        .iter()
                        .filter_map(|f| f.get(k))
                        .map(|e| format!("{:.2}", 100.0 * e))
                        .collect();
                    format!("{s}: {:.2} % ({})", 100.0 * e, folds.join(" | "))
                })
                .collect();
            println!(
                "held-out check, error by step (each fold's in parentheses): {}",
                curve.join(", ")
            );
        }
        println!("before: {}", describe(&o.report.before));
        println!("after:  {}", describe(&o.report.after));
        if o.kept {
            println!(
                "no fine-tuning step beat the pretrained network on held-out images: kept its weights"
            );
        } else {
            println!(
                "fine-tuned on {} images ({} steps) in {:.1} s; tested on {} crops",
                a.images, o.report.steps, o.seconds, o.test_crops
            );
        }
        println!("wrote {}", a.out.join("model.bpk").display());
    }
}

/// `--images` must leave the folder images to test on, unless `--test` names others.
fn check_image_count(a: &FinetuneArgs, folder: &LabelledFolder) -> Result<()> {
    if a.images == 0 {
        bail!("--images must be at least 1");
    }
    if a.test.is_none() && a.images >= folder.len() {
        bail!(
            "{} has {} images: --images {} leaves none to test on (give --test or fewer --images)",
            a.data.display(),
            folder.len(),
            a.images
        );
    }
    if a.images > folder.len() {
        bail!(
            "--images {} but {} has only {}",
            a.images,
            a.data.display(),
            folder.len()
        );
    }
    Ok(())
}

/// The held-out check's choice of steps, on a bar; an interrupted check writes nothing.
fn held_out_check(
    net: &EnergyNet,
    site: energymap_model::NewSite<'_>,
    plan: &FinetunePlan,
    device: &energymap_model::Device,
    quiet: bool,
) -> Result<energymap_model::StepChoice> {
    let total = plan.max_steps * plan.folds.min(site.images.len()) as u64;
    let bar = Bar::new(total, "steps", quiet);
    bar.set(0, || "held-out check".into());
    let choice = energymap_model::choose_steps(net, site, plan, device, &mut |_| bar.inc(1));
    bar.finish();
    choice.map_err(|e| match e {
        energymap_model::ModelError::Interrupted(_) => {
            anyhow::anyhow!("interrupted during the held-out check: nothing written")
        }
        e => e.into(),
    })
}

pub fn eval(a: &EvalArgs, quiet: bool) -> Result<()> {
    let sample = sample_config(&a.sampling)?;
    let folder = LabelledFolder::open(&a.data)?;
    let robot = RobotProfile::resolve(&a.robot.robot, Some(folder.classes()))?;
    robot.class_costs(folder.classes())?;
    let device = energymap_model::device(&a.common.device)?;
    let predictor: Box<dyn MapPredictor> = match a.method {
        Method::Unet => {
            let model = a.model.as_deref().context("--method unet needs --model")?;
            let mut unet = UNetPredictor::load(model, &device, robot.untraversable_cost)?;
            unet.tiles.batch_size = a.batch.max(1);
            Box::new(unet)
        }
        Method::Gp => Box::new(GpPredictor::new(a.common.seed)),
    };
    let bar = Bar::new(folder.len() as u64, "images", quiet);
    let scores = evaluate_folder(
        &folder,
        &robot,
        &sample,
        predictor.as_ref(),
        a.common.seed,
        &mut |done| bar.set(done as u64, String::new),
    );
    bar.finish();
    let scores = scores?;
    let (m, method) = (&scores.total, predictor.name());
    if a.common.json {
        println!(
            "{}",
            json!({
                "method": method,
                "mare": m.mare,
                "mae_j_per_m": m.mae_j_per_m,
                "rmse_j_per_m": m.rmse_j_per_m,
                "pixels": m.pixels,
                "n_images": scores.per_image.len(),
                "n_crops": scores.crops(),
                "skipped_crops": scores.skipped,
                "per_image": scores.per_image.iter().map(|s| json!({
                    "image": s.image, "crops": s.crops, "mare": s.metrics.mare,
                    "mae_j_per_m": s.metrics.mae_j_per_m, "rmse_j_per_m": s.metrics.rmse_j_per_m,
                })).collect::<Vec<_>>(),
            })
        );
    } else if !quiet {
        println!(
            "{:<24} {:>6} {:>10} {:>11} {:>8}",
            "image", "crops", "MAE J/m", "RMSE J/m", "error %"
        );
        let row = |name: &str, crops: usize, m: &MapMetrics| {
            println!(
                "{:<24} {:>6} {:>10.2} {:>11.2} {:>8.2}",
                name,
                crops,
                m.mae_j_per_m,
                m.rmse_j_per_m,
                100.0 * m.mare
            );
        };
        for s in &scores.per_image {
            row(&s.image, s.crops, &s.metrics);
        }
        row(&format!("all ({method})"), scores.crops(), m);
        if scores.skipped > 0 {
            println!(
                "{} crops had no measurement (every transect on untraversable ground) and were skipped",
                scores.skipped
            );
        }
    }
    Ok(())
}

/// The crops of a labelled folder's images (`range` of them, all when `None`) as scenes, and
/// the folder's classes; images at `sample`'s GSD ([`gsd_factors`]).
fn folder_scenes(
    dir: &Path,
    range: Option<std::ops::Range<usize>>,
    sample: &SampleConfig,
) -> Result<(Vec<Scene>, ClassTable)> {
    let folder = LabelledFolder::open(dir)?;
    let factors = gsd_factors(&folder, sample.logging.gsd_m)?;
    let scenes = folder.scenes_scaled(range, sample.size, &factors)?;
    Ok((scenes, folder.classes().clone()))
}

/// Per image of `folder`, the resampling that puts it at `gsd_m` (m/px): its own GSD over
/// `gsd_m` where its georeferencing (GeoTIFF tags or a world file) states one, else 1 (a plain
/// image is taken to be at `--gsd`). One network then sees one ground scale, whatever mix of
/// flights the folder holds.
fn gsd_factors(folder: &LabelledFolder, gsd_m: f32) -> Result<Vec<f64>> {
    let target = f64::from(gsd_m);
    folder
        .entries()
        .iter()
        .map(|entry| {
            let Some(georef) = energymap_geo::georef_of(&entry.image)? else {
                return Ok(1.0);
            };
            let (w, h) = image::image_dimensions(&entry.image)
                .with_context(|| format!("{}: cannot read its size", entry.image.display()))?;
            let own = georef.gsd_m(w as usize, h as usize);
            anyhow::ensure!(
                own.is_finite() && own > 0.0,
                "{}: its georeferencing gives no usable ground sample distance ({own} m/px)",
                entry.image.display()
            );
            // Within 1 %: the same scale, not worth a resampling's blur.
            Ok(if (own / target - 1.0).abs() < 0.01 {
                1.0
            } else {
                own / target
            })
        })
        .collect()
}

/// The reference's transects (6-16 of 60-120 px) on `size` crops; on crops shorter than the
/// shortest transect, lengths of a quarter to a half of the side.
fn sample_config(a: &SamplingArgs) -> Result<SampleConfig> {
    if a.size < 16 {
        bail!("--size {} is too small: crops need at least 16 px", a.size);
    }
    if !(a.gsd.is_finite() && a.gsd > 0.0) {
        bail!(
            "--gsd must be a positive number of metres per pixel, got {}",
            a.gsd
        );
    }
    let mut s = SampleConfig {
        size: a.size,
        ..SampleConfig::default()
    };
    s.logging.gsd_m = a.gsd;
    if *s.transects.length.start() > a.size {
        s.transects.length = (a.size / 4).max(1)..=(a.size / 2).max(1);
    }
    Ok(s)
}

fn train_config(a: &ScheduleArgs) -> TrainConfig {
    TrainConfig {
        learning_rate: a.lr,
        batch_size: a.batch.max(1),
        ..TrainConfig::default()
    }
}

fn schedule(a: &ScheduleArgs, seed: u64, notes: serde_json::Value) -> Schedule {
    Schedule {
        steps: a.steps,
        steps_per_epoch: a.steps_per_epoch.max(1),
        checkpoint_every: a.checkpoint_every,
        time_limit: a
            .minutes
            .map(|m| Duration::try_from_secs_f64(m * 60.0).unwrap_or(Duration::MAX)),
        seed,
        notes,
        decay: match a.lr_decay {
            Decay::Cosine => LrDecay::Cosine { floor: 0.05 },
            Decay::Constant => LrDecay::Constant,
        },
        stop: StopFlag::default(),
    }
}

/// Whether a run continues the checkpoint in `out`: `--resume` needs one there, and without
/// it an existing one is never overwritten.
fn resuming(out: &Path, resume: bool) -> Result<bool> {
    match (resume, has_checkpoint(out)) {
        (true, false) => bail!(
            "--resume: {} holds no checkpoint (model.bpk) to continue from",
            out.display()
        ),
        (false, true) => bail!(
            "{} already holds a checkpoint: pass --resume to continue it, or choose another --out",
            out.display()
        ),
        _ => Ok(resume),
    }
}

/// Ctrl-C (SIGINT), SIGTERM and SIGQUIT end a training after its current step, with a
/// checkpoint; a second one ends the process at once.
fn stop_on_signals() -> Result<StopFlag> {
    let stop = StopFlag::default();
    let flag = stop.as_atomic();
    for &signal in signal_hook::consts::TERM_SIGNALS {
        // Registered first, so it sees the flag as the previous signal left it.
        signal_hook::flag::register_conditional_shutdown(signal, 1, Arc::clone(&flag))
            .context("installing the Ctrl-C handler")?;
        signal_hook::flag::register(signal, Arc::clone(&flag))
            .context("installing the Ctrl-C handler")?;
    }
    Ok(stop)
}

/// The error of a run a signal stopped: where its checkpoint is and how to go on.
fn interrupted(schedule: &Schedule, step: u64, out: &Path) -> Result<()> {
    if schedule.stop.is_requested() && step < schedule.steps {
        bail!(
            "interrupted at step {step} of {}: checkpoint written to {}; run the same command with --resume to continue",
            schedule.steps,
            out.display()
        );
    }
    Ok(())
}

fn describe(m: &MapMetrics) -> String {
    format!(
        "error {:.2} %, MAE {:.2} J/m, RMSE {:.2} J/m over {} px",
        100.0 * m.mare,
        m.mae_j_per_m,
        m.rmse_j_per_m,
        m.pixels
    )
}
