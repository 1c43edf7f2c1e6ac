//! `energymap train`: the network on labelled folders or fresh synthetic scenes.

use std::path::PathBuf;
use std::time::Instant;

use crate::args::*;
use crate::training::*;
use anyhow::{Context, Result};
use clap::Args;
use energymap_data::{ClassTable, Environment, RobotProfile, SampleConfig};
use energymap_model::{
    CostRandomisation, EpochRecord, Example, ExampleSource, RunEnv, SceneSource, SyntheticSource,
    UNetConfig, measured_examples,
};
use energymap_pipeline::{Bar, TrainingRun, open_trainer};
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

pub fn run(a: &TrainArgs, quiet: bool) -> Result<()> {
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
    let Training {
        mut source,
        robot,
        classes,
        what,
    } = training_source(a, &sample, costs)?;
    robot.validate()?;
    robot.class_costs(&classes)?;
    let validation = validation_examples(a, &robot, &sample)?;

    let train = a.schedule.train_config();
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
    print_report(a, trainer.steps(), start, records.last(), quiet);
    Ok(())
}

/// What `train` learns from: the examples, the robot resolved against their classes, and
/// what they are, for the run's notes.
struct Training {
    source: Box<dyn ExampleSource>,
    robot: RobotProfile,
    classes: ClassTable,
    what: String,
}

/// Fresh scenes of `--synthetic`'s environment, or crops of the `--data` folders (the
/// first folder's classes naming the robot's costs).
fn training_source(
    a: &TrainArgs,
    sample: &SampleConfig,
    costs: CostRandomisation,
) -> Result<Training> {
    if let Some(env) = a.synthetic {
        let classes = env.class_table();
        let robot = RobotProfile::resolve(&a.robot.robot, Some(&classes))?;
        let source = SyntheticSource {
            generate: energymap_synthetic::generate,
            environment: env,
            robot: robot.clone(),
            costs,
            sample: sample.clone(),
            augment: true,
        };
        return Ok(Training {
            source: Box::new(source),
            robot,
            classes,
            what: env.name().to_string(),
        });
    }
    let mut scenes = Vec::new();
    let mut classes = None;
    for dir in &a.data {
        let (s, c) = folder_scenes(dir, None, sample)?;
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
    Ok(Training {
        source: Box::new(source),
        robot,
        classes,
        what,
    })
}

/// The examples validated on after every epoch: `--val`'s folder, 16 fixed procedural scenes
/// with --synthetic, or none; measured on a seed of their own, apart from training's.
fn validation_examples(
    a: &TrainArgs,
    robot: &RobotProfile,
    sample: &SampleConfig,
) -> Result<Vec<Example>> {
    Ok(match (&a.val, a.synthetic) {
        (Some(dir), _) => {
            let (scenes, _) = folder_scenes(dir, None, sample)?;
            measured_examples(&scenes, robot, sample, a.common.seed ^ 0x0076_616c)?
        }
        (None, Some(_)) => {
            let mut val = SyntheticSource {
                generate: energymap_synthetic::generate,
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
    })
}

/// The run's result: one JSON object under --json, else two lines unless quiet.
fn print_report(
    a: &TrainArgs,
    steps: u64,
    start: Instant,
    last: Option<&EpochRecord>,
    quiet: bool,
) {
    let model = a.out.join(energymap_model::WEIGHTS_FILE);
    if a.common.json {
        println!(
            "{}",
            json!({
                "model": model.display().to_string(),
                "steps": steps,
                "seconds": start.elapsed().as_secs_f64(),
                "train_loss": last.map(|r| r.train_loss),
                "val": last.and_then(|r| r.val),
                "metrics_csv": a.out.join("metrics.csv").display().to_string(),
            })
        );
    } else if !quiet {
        println!(
            "{} steps in {:.1} s, last loss {:.4}{}",
            steps,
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
}
