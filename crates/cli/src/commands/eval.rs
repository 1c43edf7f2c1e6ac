//! `energymap eval`: a network or the GP scored on a labelled folder with freshly drawn transects.

use std::path::PathBuf;

use crate::args::*;
use crate::training::*;
use anyhow::{Context, Result};
use clap::Args;
use energymap_data::RobotProfile;
use energymap_eval::MapMetrics;
use energymap_formats::LabelledFolder;
use energymap_pipeline::{Bar, GpPredictor, MapPredictor, UNetPredictor, evaluate_folder};
use serde_json::json;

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

pub fn run(a: &EvalArgs, quiet: bool) -> Result<()> {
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
