//! Training and inference throughput of the U-Net (flex backend unless `ENERGYMAP_DEVICE`
//! names another device of the build). `cargo xtask bench` runs this beside PyTorch.
//! `cargo run --profile dev -p energymap-model --example throughput -- [width] [batch] [size] [steps]`

use energymap_model::{Fusion, UNetConfig, measure_throughput};

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let arg = |i: usize, default| args.get(i).copied().unwrap_or(default);
    let (width, batch, size, steps) = (arg(0, 16), arg(1, 4), arg(2, 256), arg(3, 3));
    let name = std::env::var("ENERGYMAP_DEVICE").unwrap_or_else(|_| "cpu".into());
    let device = energymap_model::device(&name)?;
    let config = UNetConfig {
        base_width: width,
        depth: 4,
        fusion: Fusion::Early,
        ..UNetConfig::default()
    };
    let t = measure_throughput(&config, batch, size, steps, &device)?;
    println!("params: {}", t.params);
    println!(
        "width {width} batch {batch} size {size}: train {:.3} images/s, infer {:.3} images/s",
        t.train_images_per_s, t.infer_images_per_s
    );
    Ok(())
}
