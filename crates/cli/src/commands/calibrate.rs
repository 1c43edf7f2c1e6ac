//! `energymap calibrate`: fits how far a network's uncertainty holds on labelled images it
//! never trained on, and stores it in the checkpoint, so that `predict --uncertainty` writes
//! calibrated 90 % intervals and probabilities.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_data::RobotProfile;
use energymap_formats::LabelledFolder;
use energymap_model::{Device, EnergyNet, Example};
use energymap_pipeline::{Bar, UncertainPixels, fit_calibration, measure_each, uncertain_pixels};
use serde_json::json;

use crate::args::*;
use crate::training::*;

#[derive(Args)]
pub struct CalibrateArgs {
    /// Checkpoint (model.bpk or its folder); its JSON gains the calibration.
    #[arg(long)]
    model: PathBuf,
    /// Labelled folder the network never trained on (a validation set, or a new site's
    /// labelled images), measured along freshly drawn transects (seeded).
    #[arg(long)]
    data: PathBuf,
    /// Another labelled folder to check the calibration on: the shares of its pixels inside
    /// the 50 % and 90 % intervals are reported.
    #[arg(long)]
    check: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArg,
    #[command(flatten)]
    sampling: SamplingArgs,
    /// Crops per forward pass (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    batch: usize,
    /// Report the calibration without storing it.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    common: CommonArgs,
}

pub fn run(a: &CalibrateArgs, quiet: bool) -> Result<()> {
    let device = energymap_model::device(&a.common.device)?;
    let weights = energymap_model::weights_path(&a.model);
    let (net, _) = EnergyNet::load(&weights, None, &device)
        .with_context(|| format!("--model {}", a.model.display()))?;
    let pixels = folder_pixels(a, &net, &a.data, &device, quiet)?;
    let data = a.data.display().to_string();
    let calibration = fit_calibration(&pixels, &data)?;
    let check = match &a.check {
        Some(folder) => {
            let check = folder_pixels(a, &net, folder, &device, quiet)?;
            Some(calibration.interval.coverage(&check.scored))
        }
        None => None,
    };
    if !a.dry_run {
        energymap_model::set_calibration(&weights, calibration.clone())?;
    }
    let fitted = calibration.interval.coverage(&pixels.scored);
    if a.common.json {
        println!(
            "{}",
            json!({
                "calibration": calibration,
                "stored": !a.dry_run,
                "inside_50_pct": 100.0 * fitted.0,
                "inside_90_pct": 100.0 * fitted.1,
                "check": check.map(|(c50, c90)| json!({
                    "inside_50_pct": 100.0 * c50, "inside_90_pct": 100.0 * c90,
                })),
            })
        );
    } else if !quiet {
        let i = &calibration.interval;
        println!(
            "90 % interval: map ± {:.3} (spread + {:.0} J/m); 50 %: ± {:.3} (…); \
             untraversable probability read as sigmoid({:.2} logit(p) {:+.2}); from {} pixels \
             of {} crops",
            i.q90,
            i.floor,
            i.q50,
            calibration.probability.a,
            calibration.probability.b,
            calibration.pixels,
            calibration.images
        );
        if let Some((c50, c90)) = check {
            println!(
                "on {}: {:.1} % of the pixels inside the 50 % interval, {:.1} % inside the 90 %",
                a.check.as_deref().unwrap_or(&a.data).display(),
                100.0 * c50,
                100.0 * c90
            );
        }
        if a.dry_run {
            println!("not stored (--dry-run)");
        } else {
            println!(
                "stored in {}",
                energymap_model::meta_path(&weights).display()
            );
        }
    }
    Ok(())
}

/// The network's uncertainty on every crop of a labelled folder.
fn folder_pixels(
    a: &CalibrateArgs,
    net: &EnergyNet,
    folder: &std::path::Path,
    device: &Device,
    quiet: bool,
) -> Result<UncertainPixels> {
    let sample = sample_config(&a.sampling)?;
    let labelled = LabelledFolder::open(folder)?;
    let robot = RobotProfile::resolve(&a.robot.robot, Some(labelled.classes()))?;
    robot.class_costs(labelled.classes())?;
    let bar = Bar::new(labelled.len() as u64, "images", quiet);
    let mut examples: Vec<Example> = Vec::new();
    for i in 0..labelled.len() {
        let scenes = labelled.scenes(Some(i..i + 1), sample.size)?;
        let crops = measure_each(scenes, &robot, &sample, |k| {
            energymap_data::image_seed(a.common.seed, i as u64, k as u64)
        })?;
        examples.extend(crops.examples);
        bar.set(i as u64 + 1, String::new);
    }
    bar.finish();
    if examples.is_empty() {
        bail!(
            "{}: no crop had a measurement to predict from",
            folder.display()
        );
    }
    let cost = robot.untraversable_cost;
    Ok(uncertain_pixels(net, &examples, cost, a.batch, device)?)
}
