//! `energymap dataset`: the synthetic splits, written as labelled folders.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use energymap_pipeline::Bar;
use energymap_synthetic::{DatasetConfig, write_dataset};

#[derive(Args)]
pub struct DatasetArgs {
    /// Folder to write the splits into: new or empty (see --replace). The dataset is built
    /// in a temporary folder beside it and appears under this name only once complete.
    #[arg(long)]
    out: PathBuf,
    /// Replace the contents of a non-empty --out (swapped out only once the new dataset is
    /// complete), instead of refusing to mix a new dataset with an old one.
    #[arg(long)]
    replace: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A small dataset (34 images) instead of the paper-shaped one (123 images).
    #[arg(long)]
    quick: bool,
    /// Image side in pixels (16 to 8192).
    #[arg(long, default_value_t = 256, allow_negative_numbers = true, value_parser = crate::flags::int_in(16..=8192))]
    size: usize,
    /// Images per split: cornfield-train, cornfield-val, similar-area, garden-train, garden-test
    /// (overrides --quick; 0 to 100000 each).
    #[arg(long, value_delimiter = ',', value_name = "N,N,N,N,N", allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=100_000))]
    counts: Option<Vec<usize>>,
}

pub fn run(a: &DatasetArgs, quiet: bool) -> Result<()> {
    let mut config = if a.quick {
        DatasetConfig::quick(a.seed)
    } else {
        DatasetConfig::paper(a.seed)
    };
    if let Some(c) = &a.counts {
        if c.len() != 5 {
            bail!(
                "--counts takes 5 numbers (cornfield-train, cornfield-val, similar-area, garden-train, garden-test), got {}",
                c.len()
            );
        }
        if c.iter().all(|&n| n == 0) {
            bail!("--counts: every split is empty; ask for at least one image");
        }
        config = DatasetConfig::with_counts(a.seed, a.size, [c[0], c[1], c[2], c[3], c[4]]);
    }
    config.sample.size = a.size;
    if config.sample.transects.length.start() > &a.size {
        let hi = a.size;
        config.sample.transects.length = (hi / 4).max(1)..=(hi / 2).max(1);
    }
    let bar = Bar::new(config.total() as u64, "images", quiet);
    let summaries = energymap_formats::io::write_dir_atomic(&a.out, a.replace, |dir| {
        write_dataset(dir, &config, |done, _| bar.set(done as u64, String::new))
    })
    .map_err(|e| match e {
        energymap_synthetic::Error::Format(energymap_formats::Error::Folder { path, message })
            if path == a.out =>
        {
            anyhow::anyhow!("--out {}: {message} (--replace)", path.display())
        }
        other => {
            anyhow::Error::new(other).context(format!("writing the dataset to {}", a.out.display()))
        }
    })?;
    bar.finish();
    if !quiet {
        for s in &summaries {
            println!(
                "{:<16} {:>4} images  robot {:<6} coverage {:.2} % planned, {:.2} % measured",
                s.name,
                s.images,
                s.robot,
                100.0 * s.mean_planned_coverage,
                100.0 * s.mean_measured_coverage
            );
        }
        println!("wrote {}", a.out.display());
    }
    Ok(())
}
