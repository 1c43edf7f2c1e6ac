//! `energymap finetune`: a trained network adapted to a new robot or site on a few labelled images, with a held-out check of how many steps help.

use std::path::PathBuf;

use crate::args::*;
use crate::training::*;
use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_data::{RobotProfile, SampleConfig, Scene};
use energymap_formats::LabelledFolder;
use energymap_model::{
    CostRandomisation, EnergyNet, Example, FinetunePlan, LrDecay, StopFlag, Trainer,
    measured_examples,
};
use energymap_model::{WEIGHTS_FILE, weights_path};
use energymap_pipeline::Bar;
use serde_json::json;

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

pub fn run(a: &FinetuneArgs, quiet: bool) -> Result<()> {
    let device = energymap_model::device(&a.common.device)?;
    let sample = sample_config(&a.sampling)?;
    let model = weights_path(&a.model);
    let (net, meta) = EnergyNet::load(&model, None, &device)?;
    let Site {
        images,
        robot,
        test,
    } = read_site(a, &sample)?;
    if a.schedule.folds > 0 && a.images < 2 && !a.resume {
        bail!(
            "the held-out check needs at least 2 labelled --images to hold some out, got {}; \
             pass --folds 0 to fine-tune without it",
            a.images
        );
    }
    let resume = resuming(&a.out, a.resume)?;
    let stop = stop_on_signals()?;
    let plan = finetune_plan(a, stop.clone());
    // The pretrained network's error is the bar fine-tuning is judged against, resumed or not.
    let before = energymap_model::evaluate(
        &net,
        &test,
        robot.untraversable_cost,
        plan.train.batch_size,
        &device,
    )?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let site = energymap_model::NewSite {
        images: &images,
        robot: &robot,
        sample: &sample,
    };
    let (steps, check) = step_count(a, resume, &net, site, &plan, &device, quiet)?;
    let notes = json!({
        "finetuned_from": model.display().to_string(),
        "from_step": meta.step,
        "data": a.data.display().to_string(),
        "images": a.images,
        "robot": robot.name,
        "size": sample.size,
        "gsd_m": sample.logging.gsd_m,
        "check": check,
    });
    let (report, kept) = if steps == 0 {
        // No step beat the pretrained network on held-out images: its weights are the result.
        net.save(
            &a.out.join(WEIGHTS_FILE),
            meta.step,
            json!({ "run": notes }),
        )?;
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

/// The new site as `finetune` uses it: the first `--images` images, each its own group of
/// crops (the held-out check holds out whole images), the robot, and the test examples.
struct Site {
    images: Vec<Vec<Scene>>,
    robot: RobotProfile,
    test: Vec<Example>,
}

/// The new site from `--data` (and `--test`), its images scaled to the sampling's GSD.
fn read_site(a: &FinetuneArgs, sample: &SampleConfig) -> Result<Site> {
    let folder = LabelledFolder::open(&a.data)?;
    check_image_count(a, &folder)?;
    let factors = gsd_factors(&folder, sample.logging.gsd_m)?;
    let images = (0..a.images)
        .map(|i| folder.scenes_scaled(Some(i..i + 1), sample.size, &factors))
        .collect::<energymap_formats::Result<Vec<_>>>()?;
    let robot = RobotProfile::resolve(&a.robot.robot, Some(folder.classes()))?;
    robot.class_costs(folder.classes())?;
    let test_scenes = match &a.test {
        Some(dir) => folder_scenes(dir, None, sample)?.0,
        None => folder.scenes_scaled(Some(a.images..folder.len()), sample.size, &factors)?,
    };
    let test = measured_examples(&test_scenes, &robot, sample, a.common.seed ^ 0x7465_7374)?;
    Ok(Site {
        images,
        robot,
        test,
    })
}

/// The fine-tuning as the flags set it, stopped by `stop`.
fn finetune_plan(a: &FinetuneArgs, stop: StopFlag) -> FinetunePlan {
    let costs = match a.costs {
        Costs::Randomised => CostRandomisation::default(),
        Costs::Fixed => CostRandomisation::none(),
    };
    FinetunePlan {
        train: a.schedule.train_config(),
        max_steps: a.schedule.steps,
        check_every: a.schedule.check_every,
        folds: a.schedule.folds,
        holdout_draws: a.schedule.holdout_draws,
        costs,
        warmup_steps: a.schedule.warmup,
        min_gain: a.schedule.min_gain,
        seed: a.common.seed,
        stop,
    }
}

/// How many steps to fine-tune: what the interrupted run's check chose (so a resumed run
/// ends where it would have), all of them without a check, or this run's check, with it.
fn step_count(
    a: &FinetuneArgs,
    resume: bool,
    net: &EnergyNet,
    site: energymap_model::NewSite<'_>,
    plan: &FinetunePlan,
    device: &energymap_model::Device,
    quiet: bool,
) -> Result<(u64, Option<energymap_model::StepChoice>)> {
    Ok(if resume {
        let meta = energymap_model::read_meta(&a.out.join(WEIGHTS_FILE))?;
        let chosen = meta.notes["run"]["check"]["steps"].as_u64();
        (chosen.unwrap_or(plan.max_steps), None)
    } else if plan.folds == 0 {
        (plan.max_steps, None)
    } else {
        let choice = held_out_check(net, site, plan, device, quiet)?;
        (choice.steps, Some(choice))
    })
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
                "model": a.out.join(WEIGHTS_FILE).display().to_string(),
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
        println!("wrote {}", a.out.join(WEIGHTS_FILE).display());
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
