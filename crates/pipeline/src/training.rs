//! A training (or fine-tuning) run as the CLI and the study both drive it: a trainer that
//! starts fresh or continues a checkpoint, steps with a progress bar, and the records of a run
//! that finished earlier.

use std::path::Path;

use energymap_model::{
    Device, EnergyNet, EpochRecord, ExampleSource, RunEnv, Schedule, TrainConfig, Trainer,
    UNetConfig, read_records,
};

use crate::error::Result;
use crate::progress::Bar;

/// A trainer for `dir`: continuing its checkpoint when `resume` (of the architecture
/// `config`, else a named error), otherwise a fresh network of `config` from `seed`.
pub fn open_trainer(
    dir: &Path,
    resume: bool,
    config: &UNetConfig,
    seed: u64,
    train: TrainConfig,
    device: &Device,
) -> Result<Trainer> {
    Ok(if resume {
        Trainer::resume(dir, Some(config), train, device)?
    } else {
        Trainer::new(EnergyNet::new(config, device, seed)?, train, device)
    })
}

/// One run of a trainer over a schedule, shown on a bar.
pub struct TrainingRun<'a> {
    /// When the run ends (steps, time limit, stop flag).
    pub schedule: &'a Schedule,
    /// What it validates on, where it writes and on which device.
    pub env: RunEnv<'a>,
    /// Shows the step, the loss and the last validation error.
    pub bar: &'a Bar,
}

impl TrainingRun<'_> {
    /// Steps `trainer` on `source` until the schedule ends (or its stop flag, or time limit),
    /// the bar showing the loss and the last validation error. Its epoch records; with an
    /// output folder, those of an earlier part of a resumed run too.
    pub fn run(
        &self,
        trainer: &mut Trainer,
        source: &mut dyn ExampleSource,
    ) -> Result<Vec<EpochRecord>> {
        self.bar.set(trainer.steps(), String::new);
        let records = energymap_model::run(trainer, source, self.schedule, self.env, &mut |p| {
            self.bar.set(p.step, || match p.last_val_mare {
                Some(m) => format!("loss {:.4}  val error {:.2} %", p.loss, 100.0 * m),
                None => format!("loss {:.4}", p.loss),
            });
        });
        self.bar.finish();
        Ok(records?)
    }
}

/// The records of a run that finished earlier in `dir` (its `metrics.csv`).
pub fn finished_records(dir: &Path) -> Result<Vec<EpochRecord>> {
    Ok(read_records(&dir.join("metrics.csv"))?)
}
