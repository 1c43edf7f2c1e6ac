//! Where a trained network's validation error comes from: class boundaries, untraversable
//! terrain, classes the transects missed. `cargo run --profile dev -p energymap-model --example
//! error_breakdown -- <model.bpk> [paper|quick] [seed]`

use std::collections::BTreeMap;

use energymap_model::{EnergyNet, example_of};
use energymap_synthetic::DatasetConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    energymap_model::keep_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = args
        .first()
        .ok_or_else(|| anyhow::anyhow!("usage: <model.bpk> [paper|quick]"))?;
    let seed: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let dataset = match args.get(1).map(String::as_str) {
        Some("quick") => DatasetConfig::quick(seed),
        _ => DatasetConfig::paper(seed),
    };
    let device = energymap_model::device("cpu")?;
    let (net, _) = EnergyNet::load(std::path::Path::new(model), None, &device)?;
    let robot = dataset.robot_of("cornfield-val")?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // category -> (sum of relative error, pixel count)
    let mut acc: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    let mut total = (0.0f64, 0usize);
    for s in dataset.samples("cornfield-val")? {
        let Ok(ex) = example_of(&s, false, &mut rng) else {
            continue;
        };
        let pred = net
            .predict(&[&ex], robot.untraversable_cost, &device)?
            .remove(0);
        let (w, h) = (ex.width, ex.height);
        let labels = &s.scene.labels;
        let lab = |x: usize, y: usize| labels.as_slice()[y * w + x];
        // Pixels within 1, 2 and 3 px of another class.
        let edges: Vec<_> = (1..=3)
            .map(|r| energymap_eval::boundary_mask(labels, r))
            .collect();
        let measured: Vec<String> = s
            .truth
            .classes
            .iter()
            .filter(|c| c.value.is_some())
            .map(|c| c.class.clone())
            .collect();
        let truth = &s.truth.map;
        for y in 0..h {
            for x in 0..w {
                let t = truth.as_slice()[y * w + x];
                if !t.is_finite() {
                    continue;
                }
                let p = pred.as_slice()[y * w + x];
                let rel = ((p - t).abs() / t) as f64;
                let l = lab(x, y);
                let dist = edges
                    .iter()
                    .position(|e| e.as_slice()[y * w + x])
                    .map_or(99, |i| i + 1);
                let info = s.scene.classes.get(l).expect("label in table");
                let kind = if !info.traversable {
                    "untraversable".to_string()
                } else if measured.contains(&info.name) {
                    format!("{} measured", info.name)
                } else {
                    format!("{} UNmeasured", info.name)
                };
                let zone = if dist <= 3 {
                    format!("edge{dist}")
                } else {
                    "interior".into()
                };
                for key in [
                    format!("{kind} / {zone}"),
                    format!("ALL / {zone}"),
                    kind.clone(),
                ] {
                    let e = acc.entry(key).or_default();
                    e.0 += rel;
                    e.1 += 1;
                }
                total.0 += rel;
                total.1 += 1;
            }
        }
    }
    println!(
        "MARE {:.3} % over {} px",
        100.0 * total.0 / total.1 as f64,
        total.1
    );
    println!(
        "{:<40} {:>8} {:>8} {:>10}",
        "category", "px %", "MARE %", "share %"
    );
    for (k, (s, n)) in &acc {
        println!(
            "{:<40} {:>8.2} {:>8.2} {:>10.2}",
            k,
            100.0 * *n as f64 / total.1 as f64,
            100.0 * s / *n as f64,
            100.0 * s / total.0
        );
    }
    Ok(())
}
