//! A whole training (or fine-tuning) run: steps drawn from an example source, validation and a
//! metrics row every epoch, checkpoints every N steps and at the end, resumable, deterministic
//! given the seed (each step's data comes from a generator seeded by the seed and the step, so
//! a resumed run draws what the uninterrupted one would have).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use burn::tensor::Device;
use energymap_eval::MapMetrics;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::net::EnergyNet;
use crate::source::ExampleSource;
use crate::train::{StepLoss, TrainConfig, Trainer, evaluate};

/// How long to train and how often to look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Total optimiser steps (a resumed run counts the steps already taken).
    pub steps: u64,
    /// Steps per epoch: validation and one metrics row after each.
    pub steps_per_epoch: u64,
    /// Checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Stop early, after the current step, once this much wall time has passed.
    pub time_limit: Option<Duration>,
    /// With the step number, seeds each step's examples, so a resumed run draws the same.
    pub seed: u64,
    /// Stored in every checkpoint's JSON under `run` (the data and robot used, say).
    #[serde(default)]
    pub notes: serde_json::Value,
    /// How the step size changes over `steps`.
    #[serde(default)]
    pub decay: LrDecay,
    /// Set from elsewhere (a Ctrl-C handler) to end the run after its current step, with a
    /// checkpoint; not part of the configuration.
    #[serde(skip)]
    pub stop: StopFlag,
}

/// A request to end a [`run`] after its current step. Clones share one flag, so a signal
/// handler can hold one while the run checks another.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// Asks the run to stop after its current step (from any thread).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop has been asked for, by this flag or any clone of it.
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// The shared flag itself, for signal handlers that set an `AtomicBool`.
    pub fn as_atomic(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.0)
    }
}

/// A stop request is not configuration: two schedules compare equal whatever their flags.
impl PartialEq for StopFlag {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// How the step size changes over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LrDecay {
    /// The configured step size throughout.
    #[default]
    Constant,
    /// Half a cosine from the configured step size down to `floor` times it at the last step,
    /// so a run ends on settled weights rather than wherever its last large step left them
    /// (measured: at a constant 1e-3 the validation error of one quick run went 5.3 % -> 10.9 %
    /// over its last epoch).
    Cosine {
        /// The last step's share of the configured step size (clamped to 0 to 1).
        floor: f64,
    },
    /// A linear ramp over the first `steps` steps up to the configured step size, then that
    /// size. For fine-tuning: Adam's first steps move every weight by about the full step
    /// size whatever its gradient, which knocks a trained network off course before the
    /// moment estimates settle.
    Warmup {
        /// Steps of the ramp.
        steps: u64,
    },
}

impl LrDecay {
    /// The step-size multiplier for step `step` (0-based) of `steps`.
    pub fn factor(&self, step: u64, steps: u64) -> f64 {
        match *self {
            LrDecay::Constant => 1.0,
            LrDecay::Cosine { floor } => {
                let floor = if floor.is_finite() {
                    floor.clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let t = if steps <= 1 {
                    0.0
                } else {
                    (step.min(steps - 1) as f64) / (steps - 1) as f64
                };
                floor + (1.0 - floor) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
            LrDecay::Warmup { steps: ramp } => ((step + 1) as f64 / (ramp + 1) as f64).min(1.0),
        }
    }
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based; a run that stops mid-epoch writes a row for that partial epoch.
    pub epoch: u64,
    /// Optimiser steps taken when the row was written.
    pub step: u64,
    /// Wall time of the training so far, over all resumed runs (s).
    pub seconds: f64,
    /// Mean total loss over the epoch's steps.
    pub train_loss: f64,
    /// Validation metrics; `None` without a validation set.
    pub val: Option<MapMetrics>,
}

/// What a progress callback sees after every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Optimiser steps taken, this one included.
    pub step: u64,
    /// Steps the schedule runs to.
    pub steps: u64,
    /// This step's total loss.
    pub loss: f32,
    /// Validation MARE (a fraction) of the last epoch; `None` before the first or without
    /// validation examples.
    pub last_val_mare: Option<f64>,
}

/// What a run is judged on, where it writes and on which device: the parts of a [`run`] that
/// stay put while the trainer and its data change.
#[derive(Clone, Copy)]
pub struct RunEnv<'a> {
    /// Evaluated after every epoch of a [`run`] (validation), or before and after a fine-tuning
    /// (its test); may be empty.
    pub examples: &'a [Example],
    /// The cost the evaluation gives ground the network calls untraversable (J/m).
    pub untraversable_cost: f32,
    /// Where `model.bpk` (+ `.json`), `optimizer.bpk` and `metrics.csv` go; `None` writes
    /// nothing.
    pub out_dir: Option<&'a Path>,
    /// Where the evaluations run.
    pub device: &'a Device,
}

impl<'a> RunEnv<'a> {
    /// Nothing evaluated, nothing written.
    pub fn bare(untraversable_cost: f32, device: &'a Device) -> Self {
        Self {
            examples: &[],
            untraversable_cost,
            out_dir: None,
            device,
        }
    }
}

/// Trains until `schedule.steps`, the time limit, a stop request (`schedule.stop`, checked
/// after every step), or an error, validating on `env.examples` every epoch. With
/// `env.out_dir`, writes the checkpoint and `metrics.csv` there, and always a checkpoint where
/// the run ends.
pub fn run(
    trainer: &mut Trainer,
    source: &mut dyn ExampleSource,
    schedule: &Schedule,
    env: RunEnv<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<EpochRecord>> {
    let RunEnv {
        examples: validation,
        untraversable_cost,
        out_dir,
        device,
    } = env;
    trainer.train_config().validate()?;
    let start = Instant::now();
    let per_epoch = schedule.steps_per_epoch.max(1);
    let Resumed {
        mut records,
        earlier,
        mut loss_sum,
        mut loss_n,
        earlier_seconds,
    } = resumed(trainer, out_dir, per_epoch)?;
    let batch = trainer.train_config().batch_size.max(1);
    let base_lr = trainer.train_config().learning_rate;
    // The step sizes of a resumed run follow from these: say so when they changed.
    let step_sizes = serde_json::json!({
        "learning_rate": base_lr, "decay": schedule.decay, "steps": schedule.steps,
    });
    if let Some(before) = earlier.as_ref().map(|m| &m.notes["step_sizes"])
        && !before.is_null()
        && *before != step_sizes
    {
        tracing::warn!(
            "resuming with other step sizes than the run so far ({before} before, {step_sizes} now)"
        );
    }
    let mut last_val = records.last().and_then(|r| r.val.map(|v| v.mare));
    // The next step's examples, drawn on a second thread while this step trains: drawing
    // (scene generation, crops, augmentation, transects) is serial and would leave a core idle.
    // A failed draw is reported when its step comes, after this step's records and checkpoint.
    let mut drawn: Option<Result<Vec<Example>>> = None;
    while trainer.steps() < schedule.steps {
        let step = trainer.steps();
        let examples = match drawn.take() {
            Some(examples) => examples?,
            None => draw_step(source, batch, schedule.seed, step)?,
        };
        trainer.set_learning_rate(base_lr * schedule.decay.factor(step, schedule.steps));
        let (loss, next_examples) = step_drawing_ahead(trainer, source, &examples, schedule, batch);
        trainer.set_learning_rate(base_lr);
        let loss = loss?;
        drawn = next_examples;
        loss_sum += loss.total as f64;
        loss_n += 1;
        let done = trainer.steps();
        progress(Progress {
            step: done,
            steps: schedule.steps,
            loss: loss.total,
            last_val_mare: last_val,
        });
        let out_of_time = schedule.time_limit.is_some_and(|t| start.elapsed() >= t)
            || schedule.stop.is_requested();
        let finished = done >= schedule.steps || out_of_time;
        if done.is_multiple_of(per_epoch) || finished {
            let val = if validation.is_empty() {
                None
            } else {
                Some(evaluate(
                    &trainer.snapshot(),
                    validation,
                    untraversable_cost,
                    batch,
                    device,
                )?)
            };
            last_val = val.map(|v| v.mare);
            records.push(EpochRecord {
                epoch: done.div_ceil(per_epoch),
                step: done,
                seconds: earlier_seconds + start.elapsed().as_secs_f64(),
                train_loss: loss_sum / loss_n.max(1) as f64,
                val,
            });
            // A partial epoch's row (the run stops here) keeps its sums for a resume.
            if done.is_multiple_of(per_epoch) {
                (loss_sum, loss_n) = (0.0, 0);
            }
            if let Some(dir) = out_dir {
                write_records(&dir.join("metrics.csv"), &records)?;
            }
        }
        let checkpoint =
            schedule.checkpoint_every > 0 && done.is_multiple_of(schedule.checkpoint_every);
        if let Some(dir) = out_dir
            && (checkpoint || finished)
        {
            trainer.save(
                dir,
                serde_json::json!({
                    "seed": schedule.seed,
                    "last": records.last(),
                    "untraversable_cost": untraversable_cost,
                    "run": schedule.notes,
                    "step_sizes": step_sizes,
                    "seconds": earlier_seconds + start.elapsed().as_secs_f64(),
                    // Losses of the epoch under way (none right after a row): for a resume.
                    "epoch_loss": { "step": done, "sum": loss_sum, "steps": loss_n },
                }),
            )?;
        }
        if out_of_time {
            break;
        }
    }
    Ok(records)
}

/// Where a run resumed from its output folder stands: the epoch rows so far, the checkpoint's
/// description, the losses of the epoch under way, and the seconds already spent.
struct Resumed {
    records: Vec<EpochRecord>,
    earlier: Option<crate::checkpoint::CheckpointMeta>,
    loss_sum: f64,
    loss_n: u64,
    earlier_seconds: f64,
}

/// [`Resumed`] for `trainer` and `out_dir` (nothing when it starts afresh).
fn resumed(trainer: &Trainer, out_dir: Option<&Path>, per_epoch: u64) -> Result<Resumed> {
    let resumed = out_dir.filter(|_| trainer.steps() > 0);
    let mut records = match resumed {
        Some(dir) => read_records(&dir.join("metrics.csv"))?,
        None => Vec::new(),
    };
    // Rows written after the checkpoint a resume starts from describe steps it will redo; a
    // row of a partial epoch (a run stopped by its time limit) is continued, not repeated.
    records.retain(|r| r.step <= trainer.steps() && r.step.is_multiple_of(per_epoch));
    // The checkpoint's description, read once (resolving it checksums the weights).
    let earlier =
        resumed.and_then(|dir| crate::checkpoint::read_meta(&dir.join(crate::WEIGHTS_FILE)).ok());
    // The losses of the epoch under way at the checkpoint, so its row averages all its steps.
    let (loss_sum, loss_n) = earlier
        .as_ref()
        .map_or((0.0f64, 0u64), |m| epoch_loss_of(m, trainer.steps()));
    let earlier_seconds = match resumed {
        Some(_) => earlier
            .as_ref()
            .and_then(|m| m.notes["seconds"].as_f64())
            .unwrap_or_else(|| records.last().map_or(0.0, |r| r.seconds)),
        None => 0.0,
    };
    Ok(Resumed {
        records,
        earlier,
        loss_sum,
        loss_n,
        earlier_seconds,
    })
}

/// One training step on `examples`, with the next step's examples drawn on a second thread
/// meanwhile (none after the last step).
fn step_drawing_ahead(
    trainer: &mut Trainer,
    source: &mut dyn ExampleSource,
    examples: &[Example],
    schedule: &Schedule,
    batch: usize,
) -> (Result<StepLoss>, Option<Result<Vec<Example>>>) {
    let next = trainer.steps() + 1;
    std::thread::scope(|s| {
        let ahead = (next < schedule.steps)
            .then(|| s.spawn(|| draw_step(source, batch, schedule.seed, next)));
        let loss = trainer.step(examples);
        let drawn = ahead.map(|h| {
            h.join()
                .unwrap_or_else(|_| Err(ModelError::Io("drawing examples panicked".into())))
        });
        (loss, drawn)
    })
}

/// Errors before and after fine-tuning, and what it cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinetuneReport {
    /// On the test examples before the first step.
    pub before: MapMetrics,
    /// On the test examples after the last step.
    pub after: MapMetrics,
    /// Wall time of the fine-tuning itself (s), evaluation excluded.
    pub seconds: f64,
    /// Optimiser steps of the network, those before a resume included.
    pub steps: u64,
    /// The fine-tuning's `metrics.csv` rows (no validation: `val` is `None`).
    pub records: Vec<EpochRecord>,
}

impl FinetuneReport {
    /// No fine-tuning took place: the network's error before is its error after.
    pub fn unchanged(before: MapMetrics) -> Self {
        Self {
            before,
            after: before,
            seconds: 0.0,
            steps: 0,
            records: Vec::new(),
        }
    }
}

/// Fine-tunes a trained network on a new site and robot (`source`, typically a
/// [`crate::SceneSource`] of a few labelled images): evaluates on the test `env.examples`,
/// trains for `schedule`, evaluates again.
pub fn finetune(
    net: EnergyNet,
    source: &mut dyn ExampleSource,
    train: TrainConfig,
    schedule: &Schedule,
    env: RunEnv<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<(EnergyNet, FinetuneReport)> {
    let before = evaluate(
        &net,
        env.examples,
        env.untraversable_cost,
        train.batch_size,
        env.device,
    )?;
    let trainer = Trainer::new(net, train, env.device);
    finetune_from(before, trainer, source, schedule, env, progress)
}

/// Fine-tuning continued from a trainer (one resumed from an interrupted fine-tuning's
/// checkpoint, say); `before` is the pretrained network's error on the test `env.examples`.
pub fn finetune_from(
    before: MapMetrics,
    mut trainer: Trainer,
    source: &mut dyn ExampleSource,
    schedule: &Schedule,
    env: RunEnv<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<(EnergyNet, FinetuneReport)> {
    let batch = trainer.train_config().batch_size;
    let start = Instant::now();
    let training = RunEnv {
        examples: &[],
        ..env
    };
    let records = run(&mut trainer, source, schedule, training, progress)?;
    let seconds = start.elapsed().as_secs_f64();
    let tuned = trainer.snapshot();
    let after = evaluate(
        &tuned,
        env.examples,
        env.untraversable_cost,
        batch,
        env.device,
    )?;
    Ok((
        tuned,
        FinetuneReport {
            before,
            after,
            seconds,
            steps: trainer.steps(),
            records,
        },
    ))
}

/// The epoch-loss sums a checkpoint at `step` recorded (zero when absent or of another step).
fn epoch_loss_of(meta: &crate::checkpoint::CheckpointMeta, step: u64) -> (f64, u64) {
    Some(&meta.notes["epoch_loss"])
        .filter(|e| e["step"].as_u64() == Some(step))
        .map_or((0.0, 0), |e| {
            (
                e["sum"].as_f64().unwrap_or(0.0),
                e["steps"].as_u64().unwrap_or(0),
            )
        })
}

/// The examples of `step`: a function of the seed and the step alone, so drawing them ahead
/// (or after a resume) gives the same batch.
fn draw_step(
    source: &mut dyn ExampleSource,
    batch: usize,
    seed: u64,
    step: u64,
) -> Result<Vec<Example>> {
    let mut rng = ChaCha8Rng::seed_from_u64(step_seed(seed, step));
    source.draw(batch, &mut rng)
}

fn step_seed(seed: u64, step: u64) -> u64 {
    energymap_data::image_seed(seed, 0x0074_7261_696e, step)
}

fn write_records(path: &Path, records: &[EpochRecord]) -> Result<()> {
    let col = |f: &dyn Fn(&EpochRecord) -> f64| records.iter().map(f).collect::<Vec<f64>>();
    let val = |f: fn(&MapMetrics) -> f64| {
        records
            .iter()
            .map(|r| r.val.as_ref().map(f))
            .collect::<Vec<Option<f64>>>()
    };
    use energymap_formats::table::{Column, write_columns};
    write_columns(
        path,
        vec![
            (
                "epoch",
                Column::U64(records.iter().map(|r| r.epoch).collect()),
            ),
            (
                "step",
                Column::U64(records.iter().map(|r| r.step).collect()),
            ),
            ("seconds", Column::F64(col(&|r| r.seconds))),
            ("train_loss", Column::F64(col(&|r| r.train_loss))),
            (
                "val_mae_j_per_m",
                Column::OptionalF64(val(|m| m.mae_j_per_m)),
            ),
            (
                "val_rmse_j_per_m",
                Column::OptionalF64(val(|m| m.rmse_j_per_m)),
            ),
            ("val_mare", Column::OptionalF64(val(|m| m.mare))),
        ],
    )?;
    Ok(())
}

/// Rows of an earlier run's `metrics.csv` (none if the file is absent).
pub fn read_records(path: &Path) -> Result<Vec<EpochRecord>> {
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let df = energymap_formats::table::read_table(path)?;
    let get = |name: &str| energymap_formats::table::f64_column(&df, name, path);
    let (epoch, step, seconds, loss) = (
        get("epoch")?,
        get("step")?,
        get("seconds")?,
        get("train_loss")?,
    );
    let opt = |name: &str| energymap_formats::table::optional_f64_column(&df, name);
    let (mae, rmse, mare) = (
        opt("val_mae_j_per_m"),
        opt("val_rmse_j_per_m"),
        opt("val_mare"),
    );
    Ok((0..df.height())
        .map(|i| EpochRecord {
            epoch: epoch[i] as u64,
            step: step[i] as u64,
            seconds: seconds[i],
            train_loss: loss[i],
            val: match (mae[i], rmse[i], mare[i]) {
                (Some(a), Some(r), Some(m)) => Some(MapMetrics {
                    mae_j_per_m: a,
                    rmse_j_per_m: r,
                    mare: m,
                    pixels: 0,
                }),
                _ => None,
            },
        })
        .collect())
}
