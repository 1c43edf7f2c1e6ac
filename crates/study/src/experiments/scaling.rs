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

/// Mosaics of a validation scene at every side of the profile, each predicted tiled and
/// planned on: `tables/scaling.csv`, `figures/scaling.png`, then the streamed orthophoto.
pub fn scaling(cx: &mut Context) -> Result<Outcome> {
    let net = cx.pretrained()?.net;
    let base = cx.dataset.sample("cornfield-val", 0)?;
    let tile = 256usize;
    let mut c = Columns::default();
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
        let (psecs, pmb, reached) = time_planning(&cost, side)?;
        println!(
            "[scaling] {side}x{side}: inference {secs:.2} s, {mb:.0} MiB over {} tiles; planning \
             (cost field, {reached} pixels reached) {psecs:.2} s, {pmb:.0} MiB",
            p.tiles
        );
        c.sides.push(side as u32);
        c.infer_s.push(secs);
        c.infer_mb.push(mb);
        c.plan_s.push(psecs);
        c.plan_mb.push(pmb);
        c.tiles.push(p.tiles as u32);
        drop(map);
    }
    c.write_table(cx)?;
    c.write_figure(cx)?;
    let o = streamed_orthophoto(cx, &net)?;
    Ok(Outcome::Scaling(Scaling {
        largest_side_px: c.sides.last().map(|&s| s as usize),
        largest_inference_seconds: c.infer_s.last().copied(),
        largest_inference_peak_mib: c.infer_mb.last().copied(),
        orthophoto: o,
    }))
}

/// Times planning on the `side`² map: its time (s), peak heap (MiB) and the pixels reached.
fn time_planning(cost: &CostMap, side: usize) -> Result<(f64, f64, usize)> {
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
    timed.context("no traversable pixel")
}

/// The table's columns, a row per map side: wall times (s) and peak heaps (MiB).
#[derive(Default)]
struct Columns {
    sides: Vec<u32>,
    infer_s: Vec<f64>,
    infer_mb: Vec<f64>,
    plan_s: Vec<f64>,
    plan_mb: Vec<f64>,
    tiles: Vec<u32>,
}

impl Columns {
    /// `tables/scaling.csv`.
    fn write_table(&self, cx: &Context) -> Result<()> {
        let mut df = df!(
            "side_px" => self.sides.clone(), "tiles" => self.tiles.clone(),
            "inference_seconds" => self.infer_s.clone(), "inference_peak_mib" => self.infer_mb.clone(),
            "planning_seconds" => self.plan_s.clone(), "planning_peak_mib" => self.plan_mb.clone(),
        )?;
        energymap_formats::table::write_csv(&cx.out.join("tables/scaling.csv"), &mut df)?;
        Ok(())
    }

    /// `figures/scaling.png`: wall time and peak heap against the map's megapixels.
    fn write_figure(&self, cx: &Context) -> Result<()> {
        let mp: Vec<f64> = self
            .sides
            .iter()
            .map(|&s| (s as f64).powi(2) / 1e6)
            .collect();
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
                    points: pts(&self.infer_s),
                    markers: false,
                },
                Series {
                    name: "planning (Dijkstra cost field)".into(),
                    points: pts(&self.plan_s),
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
                    points: pts(&self.infer_mb),
                    markers: false,
                },
                Series {
                    name: "planning".into(),
                    points: pts(&self.plan_mb),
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
        Ok(())
    }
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
