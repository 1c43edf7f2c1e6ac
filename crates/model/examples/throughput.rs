//! Training and inference throughput of the U-Net (flex backend unless `ENERGYMAP_DEVICE`
//! names another device of the build). `cargo xtask bench` runs this beside PyTorch.
//! `cargo run --profile dev -p energymap-model --example throughput -- [width] [batch] [size]
//! [steps] [scratch|efficientnet-lite0]`

use energymap_model::{Backbone, Fusion, UNetConfig, measure_throughput};

fn main() -> anyhow::Result<()> {
    energymap_model::keep_freed_memory();
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<usize> = raw.iter().filter_map(|a| a.parse().ok()).collect();
    let encoder = match raw.iter().find(|a| a.parse::<usize>().is_err()) {
        Some(name) => name.parse::<Backbone>()?,
        None => Backbone::Scratch,
    };
    let arg = |i: usize, default| args.get(i).copied().unwrap_or(default);
    let (width, batch, size, steps) = (arg(0, 16), arg(1, 4), arg(2, 256), arg(3, 3));
    let name = std::env::var("ENERGYMAP_DEVICE").unwrap_or_else(|_| "cpu".into());
    let device = energymap_model::device(&name)?;
    let config = UNetConfig {
        base_width: width,
        depth: encoder.default_depth(),
        fusion: Fusion::Early,
        encoder,
        ..UNetConfig::default()
    };
    let t = measure_throughput(
        energymap_synthetic::generate,
        &config,
        batch,
        size,
        steps,
        &device,
    )?;
    println!("params: {}", t.params);
    println!(
        "{} width {width} batch {batch} size {size}: train {:.3} images/s, infer {:.3} images/s",
        encoder.name(),
        t.train_images_per_s,
        t.infer_images_per_s
    );
    Ok(())
}
