//! The `map_building` experiment.

use anyhow::Result;
use energymap_eval::MapMetrics;
use energymap_model::{Backbone, evaluate};
use polars::prelude::*;

use crate::context::*;
use crate::figures::*;
use crate::results::{MapBuilding, Outcome};

/// Fig. 5 and Sec. IV-D: predicted maps of validation images, the table per split, and the
/// learning curve with the 2 % line.
pub fn map_building(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let lite = cx.pretrained_on(Backbone::EfficientNetLite0)?;
    let frozen = cx.lite_frozen()?;
    let cost = cx.rover()?.untraversable_cost;
    let mut split_col = Vec::new();
    let mut method_col = Vec::new();
    let mut rows: Vec<MapMetrics> = Vec::new();
    let mut images = Vec::new();
    let first_phase = format!(
        "unet-early-efficientnet-lite0, first phase ({})",
        cx.profile.lite_first_phase()
    );
    for (method, net) in [
        ("unet-early", &t.net),
        ("unet-early-efficientnet-lite0", &lite.net),
        (first_phase.as_str(), &frozen.net),
    ] {
        for split in ["cornfield-train", "cornfield-val"] {
            let ex = cx.examples(split)?;
            let m = evaluate(net, &ex, cost, cx.profile.batch, &cx.device)?;
            split_col.push(split.to_string());
            method_col.push(method);
            images.push(ex.len() as u32);
            rows.push(m);
        }
    }
    let mut df = df!(
        "split" => split_col,
        "method" => method_col,
        "images" => images,
        "mae_j_per_m" => rows.iter().map(|m| m.mae_j_per_m).collect::<Vec<_>>(),
        "rmse_j_per_m" => rows.iter().map(|m| m.rmse_j_per_m).collect::<Vec<_>>(),
        "mare" => rows.iter().map(|m| m.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/map_building.csv"), &mut df)?;
    let lite_curve = format!("early, EfficientNet-Lite0 ({})", cx.profile.lite_schedule());
    write_learning_curve(
        &cx.out,
        &[("early", &t.records), (lite_curve.as_str(), &lite.records)],
    )?;

    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    write_map_figure(
        cx,
        &t.net,
        &samples,
        &examples,
        3,
        cost,
        "figures/map_building.png",
    )?;
    let (val, lite_val, frozen_val) = (rows[1], rows[3], rows[5]);
    println!(
        "[map_building] validation error {:.2} % (MAE {:.2} J/m) after {:.0} s, {} steps; on the pretrained encoder {:.2} % after {:.0} s, {} steps ({:.2} % after its first phase, {}, {:.0} s)",
        100.0 * val.mare,
        val.mae_j_per_m,
        t.seconds,
        t.steps,
        100.0 * lite_val.mare,
        lite.seconds,
        lite.steps,
        100.0 * frozen_val.mare,
        cx.profile.lite_first_phase(),
        frozen.seconds,
    );
    Ok(Outcome::MapBuilding(MapBuilding {
        val_mare: val.mare,
        val_mae_j_per_m: val.mae_j_per_m,
        train_seconds: t.seconds,
        train_steps: t.steps,
        lite_val_mare: Some(lite_val.mare),
        lite_train_seconds: Some(lite.seconds),
        lite_frozen_val_mare: Some(frozen_val.mare),
        lite_frozen_train_seconds: Some(frozen.seconds),
    }))
}
