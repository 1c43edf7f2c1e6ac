//! `cargo xtask orthophoto`: an orthophoto too large to hold (a 32,768 px square by
//! default) predicted from a tiled GeoTIFF as `energymap predict` streams it, with an untrained
//! network (time and memory do not depend on the weights); see `energymap_study::orthophoto`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use energymap_model::{EnergyNet, UNetConfig};
use energymap_study::orthophoto::stream;

#[derive(clap::Args)]
pub struct Args {
    /// Side of the square orthophoto (px).
    #[arg(long, default_value_t = 32768)]
    side: usize,
    /// U-Net width (the study's quick profile uses 16).
    #[arg(long, default_value_t = 16)]
    width: usize,
    /// Tiles per forward pass.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Folder for the orthophoto and the map (several GiB at full size); removed afterwards.
    #[arg(long, default_value = "target/orthophoto-bench")]
    work: PathBuf,
}

pub fn run(args: &Args, root: &Path) -> Result<()> {
    let config = UNetConfig {
        base_width: args.width,
        ..UNetConfig::default()
    };
    let device = energymap_model::device("cpu")?;
    let net = EnergyNet::new(&config, &device, 0)?;
    let work = root.join(&args.work);
    let figures = stream(&net, args.side, args.batch, &device, &work)?;
    let _ = std::fs::remove_dir_all(&work);
    let text = serde_json::to_string_pretty(&figures)?;
    energymap_formats::io::write_text(&root.join("experiments/results/orthophoto.json"), &text)?;
    println!("{text}");
    Ok(())
}
