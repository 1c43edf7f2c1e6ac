//! The `head_ablation` experiment.

use crate::models::Model;
use anyhow::Result;
use energymap_eval::MetricsAccumulator;
use energymap_grid::Grid;
use energymap_model::{Head, UNetConfig};
use polars::prelude::*;

use crate::context::*;
use crate::experiments::transect_density::transect_density;
use crate::results::{HeadAblation, HeadScores, Outcome};
use energymap_eval::MapMetrics;

/// The pooled heads against the reference's direct head, same data and step budget, with the
/// validation error split into class-boundary pixels (within 1 px of another class) and the
/// rest: the pooled head's gain is in the class values, what is left is mostly boundaries.
/// Also each head's error against the number of transects per image.
pub fn head_ablation(cx: &mut Context) -> Result<Outcome> {
    // The profile's network is one of the two (pooled unless `--head direct`).
    let mut of_head = |head: Head, model: Model| {
        if cx.profile.net.head == head {
            cx.pretrained()
        } else {
            let config = UNetConfig {
                head,
                ..cx.profile.net.clone()
            };
            cx.train_fresh(model, &config)
        }
    };
    let pooled = of_head(Head::Pooled, Model::Pooled)?;
    let hard = of_head(Head::PooledHard, Model::PooledHard)?;
    let direct = of_head(Head::Direct, Model::Direct)?;
    let cost = cx.rover()?.untraversable_cost;
    let (samples, examples) = cx.samples_and_examples("cornfield-val")?;
    let mut rows = Vec::new();
    for t in [&pooled, &hard, &direct] {
        let preds = cx.predict(&t.net, &examples, cost)?;
        let mut acc = [MetricsAccumulator::default(); 3];
        for ((pred, ex), s) in preds.iter().zip(&examples).zip(&samples) {
            let energymap_eval::Truth {
                map: truth,
                evaluated,
            } = ex.truth(cost)?;
            let edge = energymap_eval::boundary_mask(&s.scene.labels, 1);
            let pick = |on_edge: Option<bool>| {
                Grid::from_fn(ex.width, ex.height, |x, y| {
                    let i = y * ex.width + x;
                    evaluated.as_slice()[i] && on_edge.is_none_or(|e| edge.as_slice()[i] == e)
                })
            };
            for (a, which) in acc.iter_mut().zip([None, Some(true), Some(false)]) {
                a.add(pred, &truth, Some(&pick(which)))?;
            }
        }
        let [all, edge, interior] = acc.map(|a| a.finish());
        rows.push(HeadRow {
            trained: t,
            all: all?,
            edge: edge?,
            interior: interior?,
        });
    }
    let mut df = df!(
        "head" => HEADS.map(Head::name),
        "parameters" => rows.iter().map(|r| r.trained.net.num_params() as u64).collect::<Vec<_>>(),
        "train_seconds" => rows.iter().map(|r| r.trained.seconds).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.trained.steps).collect::<Vec<_>>(),
        "val_mae_j_per_m" => rows.iter().map(|r| r.all.mae_j_per_m).collect::<Vec<_>>(),
        "val_mare" => rows.iter().map(|r| r.all.mare).collect::<Vec<_>>(),
        "val_mare_boundary" => rows.iter().map(|r| r.edge.mare).collect::<Vec<_>>(),
        "val_mare_interior" => rows.iter().map(|r| r.interior.mare).collect::<Vec<_>>(),
        "boundary_pixel_share" => rows
            .iter()
            .map(|r| r.edge.pixels as f64 / r.all.pixels as f64)
            .collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/head_ablation.csv"), &mut df)?;
    for (head, r) in HEADS.iter().zip(&rows) {
        println!(
            "[head_ablation] {} {:.2} % (boundary {:.2} %, interior {:.2} %)",
            head.name(),
            100.0 * r.all.mare,
            100.0 * r.edge.mare,
            100.0 * r.interior.mare,
        );
    }
    let nets = [&pooled.net, &hard.net, &direct.net];
    let density = transect_density(cx, &HEADS.into_iter().zip(nets).collect::<Vec<_>>())?;
    let scores = |i: usize| HeadScores {
        mare: rows[i].all.mare,
        mare_boundary: rows[i].edge.mare,
        mare_interior: rows[i].interior.mare,
    };
    Ok(Outcome::HeadAblation(HeadAblation {
        pooled: scores(0),
        pooled_hard: Some(scores(1)),
        direct: scores(2),
        density,
    }))
}

/// The heads compared, in the table's order.
const HEADS: [Head; 3] = [Head::Pooled, Head::PooledHard, Head::Direct];

/// One head's validation errors: over every evaluated pixel, those within 1 px of another
/// class, and the rest.
struct HeadRow<'a> {
    trained: &'a crate::context::Trained,
    all: MapMetrics,
    edge: MapMetrics,
    interior: MapMetrics,
}
