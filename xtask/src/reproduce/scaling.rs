//! Wall time and peak memory of inference (tiled) and planning as the map grows. Peak memory
//! is the most heap this process held above what it held before the step, counted by the
//! xtask's allocator.

use std::time::Instant;

use anyhow::{Context as _, Result};
use energymap_data::io::write_png;
use energymap_data::viz::side_by_side;
use energymap_data::{Measurement, Measurements};
use energymap_model::{TileOptions, predict_tiled};
use energymap_planner::{Algorithm, CostMap, Untraversable};
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;
use serde_json::json;

use super::network::{Context, Numbers};
use crate::alloc::{peak_since, reset_peak};

pub fn scaling(cx: &mut Context) -> Result<Numbers> {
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
        let mut points = Vec::new();
        for oy in (0..side).step_by(bw) {
            for ox in (0..side).step_by(bw) {
                for p in base.measurements.points() {
                    if ox + p.x < side && oy + p.y < side {
                        points.push(Measurement {
                            x: ox + p.x,
                            y: oy + p.y,
                            ..*p
                        });
                    }
                }
            }
        }
        let m = Measurements::new(side, side, points)?;
        let options = TileOptions {
            tile,
            overlap: 32,
            batch_size: cx.profile.batch,
            untraversable_cost: f32::NAN,
        };
        let before = reset_peak();
        let t = Instant::now();
        let p = predict_tiled(&net, &rgb, &m, &options, &cx.device, &mut |_, _| {})?;
        let secs = t.elapsed().as_secs_f64();
        let mb = peak_since(before) as f64 / 1048576.0;
        let map = p.map;
        let before = reset_peak();
        let t = Instant::now();
        let cost = CostMap::new(
            &map,
            cx.dataset.sample.logging.gsd_m as f64,
            Untraversable::default(),
        )?;
        let (s, g) = (
            corner(&cost, false).context("no traversable pixel")?,
            corner(&cost, true).context("no traversable pixel")?,
        );
        let planned = cost.energy_path(s, g, Algorithm::AStar).is_ok();
        let psecs = t.elapsed().as_secs_f64();
        let pmb = peak_since(before) as f64 / 1048576.0;
        println!(
            "[scaling] {side}x{side}: inference {secs:.2} s, {mb:.0} MiB over {} tiles; planning {psecs:.2} s, {pmb:.0} MiB{}",
            p.tiles,
            if planned {
                ""
            } else {
                " (no path between the corners)"
            }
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
    energymap_data::table::write_csv(&cx.out.join("tables/scaling.csv"), &mut df)?;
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
                name: "planning (A*, corner to corner)".into(),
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
    Ok(vec![(
        "scaling_largest",
        json!({ "side_px": sides.last(), "inference_seconds": infer_s.last(), "inference_peak_mib": infer_mb.last() }),
    )])
}

/// The traversable pixel nearest the top-left (or bottom-right) corner.
fn corner(map: &CostMap, far: bool) -> Option<(usize, usize)> {
    let (w, h) = (map.width(), map.height());
    for d in 0..(w + h) {
        for i in 0..=d {
            let (x, y) = (i, d - i);
            if x < w && y < h {
                let p = if far { (w - 1 - x, h - 1 - y) } else { (x, y) };
                if map.traversable(p.0, p.1) {
                    return Some(p);
                }
            }
        }
    }
    None
}
