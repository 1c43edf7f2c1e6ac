//! Fine-tuning that checks itself. A few labelled images of a new site or robot are all a field
//! team has, so they also have to say how long to fine-tune and whether to at all: each fold
//! fine-tunes on some of the images and measures the others along fresh transects every few
//! steps; the step count with the lowest mean held-out error is then taken on all images, and
//! when no step beats the pretrained network, the pretrained weights are kept.

use std::path::Path;
use std::time::Instant;

use burn::tensor::Device;
use energymap_data::SampleConfig;
use energymap_data::{RobotProfile, Scene};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::net::EnergyNet;
use crate::run::{FinetuneReport, LrDecay, Progress, RunEnv, Schedule, StopFlag, finetune, run};
use crate::source::{Augment, CostRandomisation, SceneSource, measured_examples};
use crate::train::{TrainConfig, Trainer, evaluate};

/// How to fine-tune a pretrained network on a few labelled images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinetunePlan {
    /// Optimisation settings of every fine-tuning, in the check and on all images alike.
    pub train: TrainConfig,
    /// The most steps taken on all images.
    pub max_steps: u64,
    /// The held-out check looks every this many steps.
    pub check_every: u64,
    /// Folds of the check: fold f holds out the images i with i % folds == f and fine-tunes on
    /// the rest (one image per fold when there are as many folds as images). 0 skips the check
    /// and takes `max_steps`.
    pub folds: usize,
    /// Transect draws over each held-out crop (one draw is noisy on a few crops).
    pub holdout_draws: usize,
    /// The robot's costs while fine-tuning (the held-out check measures with them as given).
    pub costs: CostRandomisation,
    /// Steps of a linear warm-up to the step size, in the check and on all images alike
    /// ([`LrDecay::Warmup`]; constant after it). At the full step size from the first step,
    /// the test error of the quick study's network on the real site went from 6.5 % to 7 to
    /// 13 % within 2 steps before it recovered.
    #[serde(default)]
    pub warmup_steps: u64,
    /// The share of the pretrained network's held-out error a step count must save to be
    /// taken: a gain smaller than the check's own noise is no evidence that fine-tuning helps.
    #[serde(default = "default_min_gain")]
    pub min_gain: f64,
    /// Seeds the check's folds, their held-out transects and the run on all images.
    pub seed: u64,
    /// Ends the check after the current step (a Ctrl-C handler's flag), as an
    /// [`ModelError::Interrupted`] error.
    #[serde(skip)]
    pub stop: StopFlag,
}

/// [`FinetunePlan::min_gain`]'s default: 1 % of the pretrained network's held-out error.
pub const DEFAULT_MIN_GAIN: f64 = 0.01;

fn default_min_gain() -> f64 {
    DEFAULT_MIN_GAIN
}

/// Held-out tiles measured per image at most, spread over it: a large orthophoto gives
/// dozens, and every look of the check measures them all.
pub const HELD_OUT_TILES_PER_IMAGE: usize = 16;

/// What the held-out check found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepChoice {
    /// Steps to take on all images; 0 when none beat the pretrained network.
    pub steps: u64,
    /// Mean held-out error (mean absolute relative error) at every checked step, the
    /// pretrained network (step 0) first.
    pub curve: Vec<(u64, f64)>,
    /// Each fold's held-out error at the steps of `curve`: the spread its mean hides (a gain
    /// on the mean that only one fold shows did not hold on a real test).
    #[serde(default)]
    pub folds: Vec<Vec<f64>>,
    /// Wall time of the check (s).
    pub seconds: f64,
}

impl FinetunePlan {
    /// The examples fine-tuning draws from `scenes`: fresh transects and the plan's costs on
    /// every draw, randomly turned and mirrored.
    pub fn source(
        &self,
        scenes: Vec<Scene>,
        robot: &RobotProfile,
        sample: &SampleConfig,
    ) -> SceneSource {
        SceneSource {
            scenes,
            robot: robot.clone(),
            costs: self.costs.clone(),
            sample: sample.clone(),
            augment: Augment::geometric(),
        }
    }
}

impl StepChoice {
    /// Whether no step count beat the pretrained network, so its weights are kept.
    pub fn kept_pretrained(&self) -> bool {
        self.steps == 0
    }
}

/// A network adapted by [`finetune_checked`]: what the check chose and how it did on the test.
#[derive(Debug, Clone)]
pub struct Adapted {
    /// Fine-tuned for `choice.steps` on all images, or the pretrained network when kept.
    pub net: EnergyNet,
    /// What the held-out check found.
    pub choice: StepChoice,
    /// Before and after on the test examples; `after` equals `before` when the pretrained
    /// weights were kept.
    pub report: FinetuneReport,
}

/// The few labelled images of a new site, and how its robot measures them.
#[derive(Debug, Clone, Copy)]
pub struct NewSite<'a> {
    /// Each the crops of one labelled image: the held-out check holds out whole images.
    pub images: &'a [Vec<Scene>],
    /// The site's robot: its costs measure the images (and are randomised as the plan says).
    pub robot: &'a RobotProfile,
    /// Crop size, transects and logging of the measurements.
    pub sample: &'a SampleConfig,
}

/// Chooses the number of fine-tuning steps on the site's images by the held-out check of
/// `plan`. Fewer than two images leave nothing to hold out: an error.
pub fn choose_steps(
    net: &EnergyNet,
    site: NewSite<'_>,
    plan: &FinetunePlan,
    device: &Device,
    progress: &mut dyn FnMut(Progress),
) -> Result<StepChoice> {
    let NewSite {
        images,
        robot,
        sample,
    } = site;
    let start = Instant::now();
    let folds = plan.folds.min(images.len());
    if folds < 2 && plan.folds > 0 {
        return Err(ModelError::InvalidTraining(format!(
            "the held-out check needs at least two labelled images, got {}",
            images.len()
        )));
    }
    if plan.folds == 0 {
        return Ok(StepChoice {
            steps: plan.max_steps,
            curve: Vec::new(),
            folds: Vec::new(),
            seconds: 0.0,
        });
    }
    let every = plan.check_every.clamp(1, plan.max_steps.max(1));
    let cost = robot.untraversable_cost;
    // Every fold looks at the same steps; its errors there, fold by fold.
    let mut looks: Vec<u64> = Vec::new();
    let mut fold_curves: Vec<Vec<f64>> = Vec::with_capacity(folds);
    for fold in 0..folds {
        let (held, train): (Vec<_>, Vec<_>) = images
            .iter()
            .enumerate()
            .partition(|(i, _)| i % folds == fold);
        let held: Vec<&Vec<Scene>> = held.into_iter().map(|(_, scenes)| scenes).collect();
        let holdout = holdout_examples(&held, plan, fold, robot, sample)?;
        let scenes = train.into_iter().flat_map(|(_, s)| s.clone()).collect();
        let mut source = plan.source(scenes, robot, sample);
        let before = evaluate(net, &holdout, cost, plan.train.batch_size, device)?;
        let mut trainer = Trainer::new(net.clone(), plan.train.clone(), device);
        let mut curve = vec![(0, finite_or_worst(before.mare))];
        // One run per look, each continuing the last; a run that diverges makes every later
        // look the worst, rather than ending the check.
        let mut diverged = false;
        for look in (every..=plan.max_steps)
            .step_by(every as usize)
            .chain((!plan.max_steps.is_multiple_of(every)).then_some(plan.max_steps))
        {
            if diverged {
                curve.push((look, f64::INFINITY));
                continue;
            }
            let schedule = Schedule {
                steps: look,
                steps_per_epoch: every,
                checkpoint_every: 0,
                time_limit: None,
                seed: plan.seed ^ fold as u64,
                notes: serde_json::Value::Null,
                decay: LrDecay::Warmup {
                    steps: plan.warmup_steps,
                },
                stop: plan.stop.clone(),
            };
            match run(
                &mut trainer,
                &mut source,
                &schedule,
                RunEnv::bare(cost, device),
                progress,
            ) {
                Ok(_) => {}
                Err(ModelError::Diverged { .. } | ModelError::NonFiniteWeights { .. }) => {
                    diverged = true;
                    curve.push((look, f64::INFINITY));
                    continue;
                }
                Err(e) => return Err(e),
            }
            if plan.stop.is_requested() {
                return Err(ModelError::Interrupted("during the held-out check"));
            }
            let e = evaluate(
                &trainer.snapshot(),
                &holdout,
                cost,
                plan.train.batch_size,
                device,
            )?;
            curve.push((look, finite_or_worst(e.mare)));
        }
        let (steps, errors): (Vec<u64>, Vec<f64>) = curve.into_iter().unzip();
        debug_assert!(looks.is_empty() || looks == steps);
        looks = steps;
        fold_curves.push(errors);
    }
    let mean: Vec<(u64, f64)> = looks
        .iter()
        .enumerate()
        .map(|(k, &step)| {
            let e = fold_curves.iter().map(|f| f[k] / folds as f64).sum();
            (step, e)
        })
        .collect();
    Ok(StepChoice {
        steps: pick_steps(&mean, plan.min_gain),
        curve: mean,
        folds: fold_curves,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The held-out examples of one fold: a spread of tiles of each held-out image, measured
/// along `plan.holdout_draws` sets of transects.
fn holdout_examples(
    held: &[&Vec<Scene>],
    plan: &FinetunePlan,
    fold: usize,
    robot: &RobotProfile,
    sample: &SampleConfig,
) -> Result<Vec<Example>> {
    let held_scenes: Vec<Scene> = held
        .iter()
        .flat_map(|scenes| {
            let tiles: Vec<Scene> = scenes.iter().flat_map(|s| tiles(s, sample.size)).collect();
            let stride = tiles.len().div_ceil(HELD_OUT_TILES_PER_IMAGE).max(1);
            tiles.into_iter().step_by(stride)
        })
        .collect();
    let mut holdout = Vec::new();
    for draw in 0..plan.holdout_draws.max(1) as u64 {
        let seed = plan.seed ^ (0x686f_6c64 + 97 * fold as u64 + draw);
        holdout.extend(measured_examples(&held_scenes, robot, sample, seed)?);
    }
    if holdout.is_empty() {
        return Err(ModelError::NoMeasurements);
    }
    Ok(holdout)
}

/// Fine-tunes `net` on the site's images for as many steps as the held-out check chooses (or
/// keeps it), and reports the errors on `test` before and after. With `out_dir`, the network
/// it returns is written there as `model.bpk`, fine-tuned or kept.
pub fn finetune_checked(
    net: EnergyNet,
    site: NewSite<'_>,
    plan: &FinetunePlan,
    test: &[Example],
    out_dir: Option<&Path>,
    device: &Device,
    progress: &mut dyn FnMut(Progress),
) -> Result<Adapted> {
    let choice = choose_steps(&net, site, plan, device, progress)?;
    finetune_chosen(net, site, plan, choice, test, out_dir, device, progress)
}

/// [`finetune_checked`] with the check's `choice` already made (by [`choose_steps`] with the
/// same network, site and plan), so that two experiments on one site run the check once.
#[allow(clippy::too_many_arguments)]
pub fn finetune_chosen(
    net: EnergyNet,
    site: NewSite<'_>,
    plan: &FinetunePlan,
    choice: StepChoice,
    test: &[Example],
    out_dir: Option<&Path>,
    device: &Device,
    progress: &mut dyn FnMut(Progress),
) -> Result<Adapted> {
    let cost = site.robot.untraversable_cost;
    if choice.kept_pretrained() {
        let before = evaluate(&net, test, cost, plan.train.batch_size, device)?;
        if let Some(dir) = out_dir {
            let notes = serde_json::json!({ "kept_pretrained": true, "check": choice });
            net.save(&dir.join(crate::WEIGHTS_FILE), 0, notes)?;
        }
        return Ok(Adapted {
            net,
            report: FinetuneReport::unchanged(before),
            choice,
        });
    }
    let scenes = site.images.iter().flatten().cloned().collect();
    let mut source = plan.source(scenes, site.robot, site.sample);
    let schedule = Schedule {
        steps: choice.steps,
        steps_per_epoch: choice.steps,
        checkpoint_every: 0,
        time_limit: None,
        seed: plan.seed,
        notes: serde_json::json!({ "check": choice }),
        decay: LrDecay::Warmup {
            steps: plan.warmup_steps,
        },
        stop: plan.stop.clone(),
    };
    let env = RunEnv {
        examples: test,
        untraversable_cost: cost,
        out_dir,
        device,
    };
    let (tuned, report) = finetune(
        net,
        &mut source,
        plan.train.clone(),
        &schedule,
        env,
        progress,
    )?;
    Ok(Adapted {
        net: tuned,
        choice,
        report,
    })
}

/// A NaN error (weights gone bad) as the worst there is.
fn finite_or_worst(e: f64) -> f64 {
    if e.is_nan() { f64::INFINITY } else { e }
}

/// The `size` x `size` tiles of a scene, as many as fit (the scene itself when it is that size).
fn tiles(scene: &Scene, size: usize) -> Vec<Scene> {
    let (w, h) = (scene.labels.width(), scene.labels.height());
    energymap_formats::folder::crops(w, h, size)
        .into_iter()
        .filter_map(|win| scene.crop(win.x, win.y, win.width, win.height))
        .collect()
}

/// The fewest steps with the lowest held-out error (a tie keeps the network closer to
/// pretrained), or 0 when that error does not undercut the pretrained one (`curve`'s first
/// point) by `min_gain` of it.
fn pick_steps(curve: &[(u64, f64)], min_gain: f64) -> u64 {
    let Some(&(_, pretrained)) = curve.first() else {
        return 0;
    };
    let best = curve
        .iter()
        .copied()
        .fold(None::<(u64, f64)>, |best, (s, e)| match best {
            Some((_, b)) if b <= e => best,
            _ => Some((s, e)),
        });
    match best {
        Some((steps, e)) if e < pretrained * (1.0 - min_gain.clamp(0.0, 1.0)) => steps,
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::pick_steps;

    #[test]
    fn a_gain_within_the_margin_keeps_the_pretrained_network() {
        let curve = [(0, 0.0774), (2, 0.0770), (4, 0.0768), (6, 0.0790)];
        // 0.8 % better: not enough at a 1 % margin, enough without one.
        assert_eq!(pick_steps(&curve, 0.01), 0);
        assert_eq!(pick_steps(&curve, 0.0), 4);
        // A clear gain is taken; of equal errors, the fewest steps.
        let clear = [(0, 0.05), (15, 0.03), (30, 0.03), (45, 0.04)];
        assert_eq!(pick_steps(&clear, 0.01), 15);
        // Worse everywhere, or nothing measured: keep the pretrained network.
        assert_eq!(pick_steps(&[(0, 0.05), (15, f64::INFINITY)], 0.01), 0);
        assert_eq!(pick_steps(&[], 0.01), 0);
    }
}
