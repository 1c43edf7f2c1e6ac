//! The head ablation's second check: the map error against the number of transects driven
//! on the same images. More measurements must not make the map worse; the soft pooled head,
//! which mixes other segments' measurements into a pixel, did beyond about 8 transects.

use anyhow::Result;
use energymap_data::{Sample, TransectConfig, TransectSet};
use energymap_eval::MetricsAccumulator;
use energymap_grid::EnergyMap;
use energymap_model::{EnergyNet, Head, measured_example};
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::context::Context;
use crate::results::{DensityPoint, HeadDensity};

/// Transects per image, from the fewest the active-sampling stage starts with to twice the
/// most the reference draws.
const COUNTS: [usize; 6] = [2, 4, 8, 12, 16, 32];
/// Draws of transects per image and count.
const DRAWS: u64 = 2;

/// Each head's error on the similar area's images with each of [`COUNTS`] transects, drawn
/// as the reference draws them (the same draws for every head), into
/// `tables/transect_density.csv`.
pub(crate) fn transect_density(
    cx: &Context,
    nets: &[(Head, &EnergyNet)],
) -> Result<Vec<HeadDensity>> {
    let out: Vec<HeadDensity> = nets
        .iter()
        .map(|&(head, net)| {
            Ok(HeadDensity {
                head: head.name().to_string(),
                points: curve(cx, net)?,
            })
        })
        .collect::<Result<_>>()?;
    let rows = || {
        out.iter()
            .flat_map(|d| d.points.iter().map(move |p| (d, p)))
    };
    let mut df = df!(
        "head" => rows().map(|(d, _)| d.head.clone()).collect::<Vec<_>>(),
        "transects_per_image" => rows().map(|(_, p)| p.transects as u64).collect::<Vec<_>>(),
        "measured_pct" => rows().map(|(_, p)| 100.0 * p.measured).collect::<Vec<_>>(),
        "mare_pct" => rows().map(|(_, p)| 100.0 * p.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/transect_density.csv"), &mut df)?;
    Ok(out)
}

/// `net`'s error against the transects per image.
fn curve(cx: &Context, net: &EnergyNet) -> Result<Vec<DensityPoint>> {
    let split = "similar-area";
    let samples = cx.dataset.samples(split)?;
    let robot = cx.dataset.robot_of(split)?;
    let config = &cx.dataset.sample;
    let cost = robot.untraversable_cost;
    let gsd = f64::from(config.logging.gsd_m);
    let mut points = Vec::new();
    for transects in COUNTS {
        let (mut rel, mut pixels, mut measured) = (0.0, 0usize, 0.0);
        for draw in 0..DRAWS {
            for (i, s) in samples.iter().enumerate() {
                let seed = energymap_data::image_seed(cx.seed ^ 0x6465_6e73, i as u64, draw);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
                let count = TransectConfig {
                    count: transects..=transects,
                    ..config.transects.clone()
                };
                let plan = TransectSet::sample(&measurable, &count, &mut rng).transects;
                let m = Sample::measure_along(s.scene.clone(), &robot, config, plan, &mut rng)?;
                measured += m.coverage.fraction();
                let Some(ex) = measured_example(&m)? else {
                    continue;
                };
                let map = cx.predict(net, std::slice::from_ref(&ex), cost)?.remove(0);
                let evaluated = ex.truth(cost)?.evaluated;
                let truth = m
                    .true_energy
                    .map(|&e| if e.is_finite() && e < cost { e } else { cost });
                let mut acc = MetricsAccumulator::default();
                acc.add_map(&EnergyMap::new(map, gsd)?, &truth, cost, Some(&evaluated))?;
                let n = evaluated.as_slice().iter().filter(|&&e| e).count();
                rel += acc.finish()?.mare * n as f64;
                pixels += n;
            }
        }
        points.push(DensityPoint {
            transects,
            measured: measured / (DRAWS as usize * samples.len()).max(1) as f64,
            mare: rel / pixels.max(1) as f64,
        });
    }
    Ok(points)
}
