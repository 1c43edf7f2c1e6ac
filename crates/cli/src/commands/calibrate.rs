//! `energymap calibrate`: fits how far a network's uncertainty holds on labelled images it
//! never trained on, and stores it in the checkpoint, so that `predict --uncertainty` writes
//! calibrated 90 % intervals and probabilities. With `--method gp`, the GP's posterior sd,
//! into a file of its own (`predict --method gp --calibration FILE`): the GP has no
//! checkpoint.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_data::RobotProfile;
use energymap_eval::{Calibration, SpreadSource};
use energymap_formats::LabelledFolder;
use energymap_gp_baseline::ReconstructOptions;
use energymap_model::{Device, EnergyNet};
use energymap_pipeline::{
    Bar, Measured, UncertainPixels, fit_calibration, fit_head_calibration, gp_uncertain_pixels,
    measure_each, uncertain_pixels,
};
use serde_json::json;

use crate::args::*;
use crate::training::*;

#[derive(Args)]
pub struct CalibrateArgs {
    /// Checkpoint (model.bpk or its folder); its JSON gains the calibration (unless --out).
    #[arg(long, required_if_eq("method", "unet"))]
    model: Option<PathBuf>,
    /// unet: the network's spread (see --spread); gp: the GP's posterior sd.
    #[arg(long, value_enum, default_value_t = Method::Unet)]
    method: Method,
    /// The network's spread: over its 8 views (8 passes per tile), or from a variance head
    /// fitted here (1 pass, so `predict --uncertainty` and `suggest` run about 7 times
    /// faster). The head is fitted on every other crop of --data, the intervals on the
    /// others.
    #[arg(long, value_enum, default_value_t = Spread::Views)]
    spread: Spread,
    /// Write the calibration to this JSON file (`predict --calibration`) instead of the
    /// checkpoint; needed with --method gp.
    #[arg(long)]
    out: Option<PathBuf>,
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
    if a.method == Method::Gp && a.out.is_none() && !a.dry_run {
        bail!("--method gp needs --out FILE: the GP has no checkpoint to keep its calibration in");
    }
    if a.method == Method::Gp && a.spread != Spread::Views {
        bail!("--spread is the network's: the GP's spread is its posterior sd");
    }
    let method = Scorer::new(a)?;
    let (measured, cost) = folder_examples(a, &a.data, quiet)?;
    let data = a.data.display().to_string();
    let (calibration, pixels) = match (&method, a.spread) {
        (Scorer::Net { net, device, .. }, Spread::Head) => {
            let examples = &measured.examples;
            fit_head_calibration(net, examples, cost, a.batch, &data, device)?
        }
        _ => {
            let pixels = score(a, &method, &measured, cost, &SpreadSource::Views)?;
            (
                fit_calibration(&pixels, &data, SpreadSource::Views)?,
                pixels,
            )
        }
    };
    let check = match &a.check {
        Some(folder) => {
            let (measured, cost) = folder_examples(a, folder, quiet)?;
            let check = score(a, &method, &measured, cost, &calibration.spread)?;
            Some(calibration.interval.coverage(&check.scored))
        }
        None => None,
    };
    let stored = match (&a.out, &method) {
        _ if a.dry_run => None,
        (Some(out), _) => {
            write_calibration(out, &calibration)?;
            Some(out.clone())
        }
        (None, Scorer::Net { weights, .. }) => {
            energymap_model::set_calibration(weights, calibration.clone())?;
            Some(energymap_model::meta_path(weights))
        }
        (None, Scorer::Gp) => None,
    };
    let fitted = calibration.interval.coverage(&pixels.scored);
    if a.common.json {
        println!(
            "{}",
            json!({
                "calibration": calibration,
                "stored": stored.is_some(),
                "stored_in": stored.as_ref().map(|p| p.display().to_string()),
                "inside_50_pct": 100.0 * fitted.0,
                "inside_90_pct": 100.0 * fitted.1,
                "check": check.map(|(c50, c90)| json!({
                    "inside_50_pct": 100.0 * c50, "inside_90_pct": 100.0 * c90,
                })),
            })
        );
    } else if !quiet {
        let i = &calibration.interval;
        let spread = match &calibration.spread {
            SpreadSource::Views => "the 8 views' spread".to_string(),
            SpreadSource::Head(h) => format!(
                "a variance head's spread (1 pass; fitted on {} pixels of the other crops)",
                h.pixels
            ),
        };
        println!(
            "spread: {spread}\n90 % interval: map ± {:.3} (spread + {:.0} J/m); 50 %: ± {:.3} (…); \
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
        match &stored {
            Some(path) => println!("stored in {}", path.display()),
            None => println!("not stored (--dry-run)"),
        }
    }
    Ok(())
}

/// Reads a calibration `calibrate --out` wrote.
pub fn read_calibration(path: &std::path::Path) -> Result<Calibration> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the calibration {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a calibration `energymap calibrate --out` wrote",
            path.display()
        )
    })
}

/// What is calibrated: a network, or the GP.
enum Scorer {
    Net {
        net: Box<EnergyNet>,
        weights: PathBuf,
        device: Device,
    },
    Gp,
}

impl Scorer {
    fn new(a: &CalibrateArgs) -> Result<Self> {
        if a.method == Method::Gp {
            return Ok(Self::Gp);
        }
        let model = a.model.as_deref().context("--method unet needs --model")?;
        let device = energymap_model::device(&a.common.device)?;
        let weights = energymap_model::weights_path(model);
        let (net, _) = EnergyNet::load(&weights, None, &device)
            .with_context(|| format!("--model {}", model.display()))?;
        Ok(Self::Net {
            net: Box::new(net),
            weights,
            device,
        })
    }
}

/// Writes `calibration` as JSON, atomically.
fn write_calibration(path: &std::path::Path, calibration: &Calibration) -> Result<()> {
    let text = serde_json::to_string_pretty(calibration)?;
    energymap_formats::io::write_text(path, &text)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Where `calibrate --spread` takes the network's spread from.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Spread {
    Views,
    Head,
}

/// Every crop of a labelled folder, measured along freshly drawn transects, and the robot's
/// cost of untraversable ground.
fn folder_examples(
    a: &CalibrateArgs,
    folder: &std::path::Path,
    quiet: bool,
) -> Result<(Measured, f32)> {
    let sample = sample_config(&a.sampling)?;
    let labelled = LabelledFolder::open(folder)?;
    let robot = RobotProfile::resolve(&a.robot.robot, Some(labelled.classes()))?;
    robot.class_costs(labelled.classes())?;
    let bar = Bar::new(labelled.len() as u64, "images", quiet);
    let mut all = Measured::default();
    for i in 0..labelled.len() {
        let scenes = labelled.scenes(Some(i..i + 1), sample.size)?;
        let crops = measure_each(scenes, &robot, &sample, |k| {
            energymap_data::image_seed(a.common.seed, i as u64, k as u64)
        })?;
        all.samples.extend(crops.samples);
        all.examples.extend(crops.examples);
        bar.set(i as u64 + 1, String::new);
    }
    bar.finish();
    if all.examples.is_empty() {
        bail!(
            "{}: no crop had a measurement to predict from",
            folder.display()
        );
    }
    Ok((all, robot.untraversable_cost))
}

/// The method's uncertainty on measured crops, a network's from `spread`.
fn score(
    a: &CalibrateArgs,
    method: &Scorer,
    all: &Measured,
    cost: f32,
    spread: &SpreadSource,
) -> Result<UncertainPixels> {
    Ok(match method {
        Scorer::Net { net, device, .. } => {
            uncertain_pixels(net, &all.examples, cost, a.batch, spread, device)?
        }
        Scorer::Gp => {
            let options = ReconstructOptions {
                seed: a.common.seed,
                ..ReconstructOptions::default()
            };
            let gsd = f64::from(sample_config(&a.sampling)?.logging.gsd_m);
            gp_uncertain_pixels(all, gsd, cost, &options)?
        }
    })
}
