//! The `fusion_ablation` experiment.

use crate::models::Model;
use anyhow::Result;
use energymap_formats::io::write_png;
use energymap_model::{Backbone, Fusion, Head, UNetConfig, evaluate};
use energymap_plot::viz::stacked;
use polars::prelude::*;

use crate::context::*;
use crate::figures::*;
use crate::results::{FusionAblation, Outcome};

/// The head late fusion trains with: the study's, but the soft pooled head where the study's
/// reads the most likely segment. Trained straight through that hard readout, the late
/// network's untraversable logit fails to learn (quick profile: 16.82 % against 3.75 % soft,
/// 5.13 % against 3.65 % on EfficientNet-Lite0; docs/journal/2026-12-18-more-transects-worse-maps.md),
/// and the cause is not yet found.
pub(crate) fn late_head(head: Head) -> Head {
    match head {
        Head::PooledHard => Head::Pooled,
        other => other,
    }
}

/// Early against late fusion, same data and step budget, on either encoder.
pub fn fusion_ablation(cx: &mut Context) -> Result<Outcome> {
    let early = cx.pretrained()?;
    let late_config = UNetConfig {
        fusion: Fusion::Late,
        head: late_head(cx.profile.net.head),
        ..cx.profile.net.clone()
    };
    let late = cx.train_fresh(Model::Late, &late_config)?;
    let lite_early = cx.pretrained_on(Backbone::EfficientNetLite0)?;
    let lite_late_config = UNetConfig {
        fusion: Fusion::Late,
        head: late_head(cx.profile.lite_net.head),
        ..cx.profile.lite_net.clone()
    };
    let (_, lite_late) = cx.train_lite(Model::LiteLate, &lite_late_config)?;
    let cost = cx.rover()?.untraversable_cost;
    let val = cx.examples("cornfield-val")?;
    let runs = [&early, &late, &lite_early, &lite_late];
    let mut scores = Vec::new();
    for t in runs {
        scores.push(evaluate(&t.net, &val, cost, cx.profile.batch, &cx.device)?);
    }
    let (me, ml) = (scores[0], scores[1]);
    let mut df = df!(
        "encoder" => runs.map(|t| t.net.config().encoder.name()),
        "fusion" => ["early", "late", "early", "late"],
        "parameters" => runs.map(|t| t.net.num_params() as u64),
        "train_seconds" => runs.map(|t| t.seconds),
        "steps" => runs.map(|t| t.steps),
        "val_mae_j_per_m" => scores.iter().map(|m| m.mae_j_per_m).collect::<Vec<_>>(),
        "val_rmse_j_per_m" => scores.iter().map(|m| m.rmse_j_per_m).collect::<Vec<_>>(),
        "val_mare" => scores.iter().map(|m| m.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/fusion_ablation.csv"), &mut df)?;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let shown = &examples[..examples.len().min(3)];
    let (pe, pl) = (
        cx.predict(&early.net, shown, cost)?,
        cx.predict(&late.net, shown, cost)?,
    );
    let mut figure = Vec::new();
    for (k, ex) in shown.iter().enumerate() {
        let energymap_eval::Truth {
            map: truth,
            evaluated: mask,
        } = ex.truth(cost)?;
        let maps = [
            ("early fusion", pe[k].clone()),
            ("late fusion", pl[k].clone()),
        ];
        figure.push(comparison_row(&samples[k], &maps, &truth, &mask)?);
    }
    write_png(
        &cx.out.join("figures/fusion_ablation.png"),
        &stacked(&figure, 8),
    )?;
    write_learning_curve(
        &cx.out,
        &[
            ("early", &early.records),
            ("late", &late.records),
            ("early, EfficientNet-Lite0", &lite_early.records),
            ("late, EfficientNet-Lite0", &lite_late.records),
        ],
    )?;
    println!(
        "[fusion_ablation] early {:.2} % ({} steps), late {:.2} % ({} steps); on the pretrained encoder early {:.2} %, late {:.2} % ({} steps)",
        100.0 * me.mare,
        early.steps,
        100.0 * ml.mare,
        late.steps,
        100.0 * scores[2].mare,
        100.0 * scores[3].mare,
        lite_late.steps,
    );
    Ok(Outcome::FusionAblation(FusionAblation {
        early_mare: me.mare,
        late_mare: ml.mare,
        lite_early_mare: Some(scores[2].mare),
        lite_late_mare: Some(scores[3].mare),
    }))
}
