//! Wall time and peak memory of inference (tiled) and planning as the map grows. Peak memory
//! is the most heap this process held above what it held before the step, counted by the
//! xtask's allocator.

use std::time::Instant;

use anyhow::{Context as _, Result};
use energymap_formats::io::write_png;
use energymap_model::{TileOptions, predict_tiled};
use energymap_planner::{CostMap, Untraversable};
use energymap_plot::viz::side_by_side;
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;

use crate::alloc::{peak_since, reset_peak};
use crate::context::Context;
use crate::results::{Outcome, Scaling};

pub fn scaling(cx: &mut Context) -> Result<Outcome> {
    let net = cx.pretrained()?.net;
    let base = cx.dataset.sample("cornfield-val", 0)?;
    let tile = 256usize;
    let (mut sides, mut infer_s, mut infer_mb, mut plan_s, mut plan_mb, mut tiles) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for &side in &cx.profile.scaling_sizes {
        // A mosaic of the validation scene, with its measurements repeated in every copy.
        let bw = base.scene.rgb.width() as usize;
        let rgb = image::RgbImage::from_fn(side as u32, side as u32, |x, y| {
            *base.scene.rgb.get_pixel(x % bw as u32, y % bw as u32)
        });
        let m = crate::orthophoto::mosaic_measurements(&base.measurements, bw, side)?;
        let options = TileOptions {
            tile,
            overlap: 32,
            batch_size: cx.profile.batch,
            untraversable_cost: f32::NAN,
            average_views: false,
        };
        let before = reset_peak();
        let t = Instant::now();
        let p = predict_tiled(&net, &rgb, &m, &options, &cx.device, &mut |_, _| {})?;
        let secs = t.elapsed().as_secs_f64();
        let mb = peak_since(before) as f64 / 1048576.0;
        let map = p.map;
        let cost = CostMap::new(
            &map,
            cx.dataset.sample.logging.gsd_m as f64,
            Untraversable::default(),
        )?;
        // A full cost field (Dijkstra to every reachable pixel): the search's whole work,
        // whatever the goal; from a start in a large connected region (corn splits fields).
        let traversable = (0..side * side)
            .filter(|i| cost.traversable(i % side, i / side))
            .count();
        let mut timed = None;
        for k in 0..64usize {
            let i = (k * 7919 * 4099 + side * side / 2) % (side * side);
            let start = (i % side, i / side);
            if !cost.traversable(start.0, start.1) {
                continue;
            }
            let before = reset_peak();
            let t = Instant::now();
            let field = cost.cost_field(start)?;
            let secs = t.elapsed().as_secs_f64();
            let mb = peak_since(before) as f64 / 1048576.0;
            let reached = field
                .to_grid()
                .as_slice()
                .iter()
                .filter(|e| e.is_finite())
                .count();
            timed = Some((secs, mb, reached));
            if reached * 3 >= traversable {
                break;
            }
        }
        let (psecs, pmb, reached) = timed.context("no traversable pixel")?;
        println!(
            "[scaling] {side}x{side}: inference {secs:.2} s, {mb:.0} MiB over {} tiles; planning \
             (cost field, {reached} pixels reached) {psecs:.2} s, {pmb:.0} MiB",
            p.tiles
        );
        sides.push(side as u32);
        infer_s.push(secs);
        infer_mb.push(mb);
        plan_s.push(psecs);
        plan_mb.push(pmb);
        tiles.push(p.tiles as u32);
        drop(map);
    }
    let mut df = df!(
        "side_px" => sides.clone(), "tiles" => tiles,
        "inference_seconds" => infer_s.clone(), "inference_peak_mib" => infer_mb.clone(),
        "planning_seconds" => plan_s.clone(), "planning_peak_mib" => plan_mb.clone(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/scaling.csv"), &mut df)?;
    let mp: Vec<f64> = sides.iter().map(|&s| (s as f64).powi(2) / 1e6).collect();
    let pts = |v: &[f64]| {
        mp.iter()
            .copied()
            .zip(v.iter().copied())
            .collect::<Vec<_>>()
    };
    let time = LineChart {
        title: "wall time".into(),
        x_label: "map size (megapixels)".into(),
        y_label: "seconds".into(),
        series: vec![
            Series {
                name: "inference (tiled U-Net)".into(),
                points: pts(&infer_s),
                markers: false,
            },
            Series {
                name: "planning (Dijkstra cost field)".into(),
                points: pts(&plan_s),
                markers: false,
            },
        ],
        reference_lines: vec![],
        log_y: true,
    };
    let memory = LineChart {
        title: "peak heap above the start".into(),
        x_label: "map size (megapixels)".into(),
        y_label: "MiB".into(),
        series: vec![
            Series {
                name: "inference".into(),
                points: pts(&infer_mb),
                markers: false,
            },
            Series {
                name: "planning".into(),
                points: pts(&plan_mb),
                markers: false,
            },
        ],
        reference_lines: vec![],
        log_y: true,
    };
    write_png(
        &cx.out.join("figures/scaling.png"),
        &side_by_side(
            &[line_chart(&time, 600, 400)?, line_chart(&memory, 600, 400)?],
            8,
        ),
    )?;
    let o = streamed_orthophoto(cx, &net)?;
    Ok(Outcome::Scaling(Scaling {
        largest_side_px: sides.last().map(|&s| s as usize),
        largest_inference_seconds: infer_s.last().copied(),
        largest_inference_peak_mib: infer_mb.last().copied(),
        orthophoto: o,
    }))
}

/// An orthophoto too large to hold (the profile's side), as `energymap predict` streams it
/// from a tiled GeoTIFF: its time and peak memory, also as `tables/scaling_orthophoto.csv`.
fn streamed_orthophoto(
    cx: &Context,
    net: &energymap_model::EnergyNet,
) -> Result<crate::orthophoto::Figures> {
    // An orthophoto too large to hold, as `energymap predict` streams it from a tiled GeoTIFF.
    let work = cx.out.join("orthophoto-work");
    let o = crate::orthophoto::stream(
        net,
        cx.profile.orthophoto_side,
        cx.profile.batch,
        &cx.device,
        &work,
    );
    let _ = std::fs::remove_dir_all(&work);
    let o = o?;
    println!(
        "[scaling] orthophoto {0}x{0} from a tiled GeoTIFF: {1:.0} s over {2} tiles, peak heap \
         {3:.0} MiB, peak resident {4}",
        o.side_px,
        o.predict_seconds,
        o.tiles,
        o.peak_heap_mib,
        o.peak_rss_mib
            .map(|m| format!("{m:.0} MiB"))
            .unwrap_or_else(|| "not measured".into())
    );
    let mut odf = df!(
        "side_px" => [o.side_px as u32], "tiles" => [o.tiles as u32],
        "measurements" => [o.measurements as u32],
        "predict_seconds" => [o.predict_seconds], "peak_heap_mib" => [o.peak_heap_mib],
        "peak_rss_mib" => [o.peak_rss_mib], "orthophoto_mib" => [o.orthophoto_mib],
        "map_mib" => [o.map_mib],
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/scaling_orthophoto.csv"), &mut odf)?;
    Ok(o)
}
