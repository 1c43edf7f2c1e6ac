//! What `train`, `finetune` and `eval` share: labelled folders read at one GSD, the sampling
//! and schedule from the flags, resuming, and stopping on Ctrl-C with a checkpoint.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use crate::args::*;
use anyhow::{Context, Result, bail};
use energymap_data::SampleConfig;
use energymap_data::{ClassTable, Scene};
use energymap_eval::MapMetrics;
use energymap_formats::LabelledFolder;
use energymap_model::has_checkpoint;
use energymap_model::{LrDecay, Schedule, StopFlag};

/// The crops of a labelled folder's images (`range` of them, all when `None`) as scenes, and
/// the folder's classes; images at `sample`'s GSD ([`gsd_factors`]).
pub(crate) fn folder_scenes(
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
pub(crate) fn gsd_factors(folder: &LabelledFolder, gsd_m: f32) -> Result<Vec<f64>> {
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
pub(crate) fn sample_config(a: &SamplingArgs) -> Result<SampleConfig> {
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

pub(crate) fn schedule(a: &ScheduleArgs, seed: u64, notes: serde_json::Value) -> Schedule {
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
pub(crate) fn resuming(out: &Path, resume: bool) -> Result<bool> {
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
pub(crate) fn stop_on_signals() -> Result<StopFlag> {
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
pub(crate) fn interrupted(schedule: &Schedule, step: u64, out: &Path) -> Result<()> {
    if schedule.stop.is_requested() && step < schedule.steps {
        bail!(
            "interrupted at step {step} of {}: checkpoint written to {}; run the same command with --resume to continue",
            schedule.steps,
            out.display()
        );
    }
    Ok(())
}

pub(crate) fn describe(m: &MapMetrics) -> String {
    format!(
        "error {:.2} %, MAE {:.2} J/m, RMSE {:.2} J/m over {} px",
        100.0 * m.mare,
        m.mae_j_per_m,
        m.rmse_j_per_m,
        m.pixels
    )
}
