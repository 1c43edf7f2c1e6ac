//! The `similar_area` experiment.

use anyhow::Result;
use energymap_model::evaluate;
use polars::prelude::*;

use crate::context::*;
use crate::figures::*;
use crate::results::{Outcome, SimilarArea};

/// Sec. IV-E, Fig. 7: the network applied unchanged to the similar-area cornfield.
pub fn similar_area(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let cost = cx.rover()?.untraversable_cost;
    let (samples, examples) = cx.samples_and_examples("similar-area")?;
    let m = evaluate(&t.net, &examples, cost, cx.profile.batch, &cx.device)?;
    let val_examples = cx.examples("cornfield-val")?;
    let val = evaluate(&t.net, &val_examples, cost, cx.profile.batch, &cx.device)?;
    let mut df = df!(
        "split" => ["cornfield-val", "similar-area"],
        "images" => [val_examples.len() as u32, examples.len() as u32],
        "mae_j_per_m" => [val.mae_j_per_m, m.mae_j_per_m],
        "rmse_j_per_m" => [val.rmse_j_per_m, m.rmse_j_per_m],
        "mare" => [val.mare, m.mare],
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/similar_area.csv"), &mut df)?;
    write_map_figure(
        cx,
        &t.net,
        &samples,
        &examples,
        2,
        cost,
        "figures/similar_area.png",
    )?;
    println!(
        "[similar_area] error {:.2} % (validation {:.2} %)",
        100.0 * m.mare,
        100.0 * val.mare
    );
    Ok(Outcome::SimilarArea(SimilarArea { mare: m.mare }))
}
