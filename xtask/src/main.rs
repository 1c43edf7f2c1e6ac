//! Project tasks: `cargo xtask reproduce` (the study) and `cargo xtask samples` (README
//! pictures). A thin layer over the library crates.

mod alloc;
mod reproduce;

#[global_allocator]
static ALLOC: alloc::Counting = alloc::Counting;

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(about = "energymap project tasks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Regenerate the study's tables and figures into experiments/results/<profile>/.
    Reproduce(reproduce::Args),
    /// Regenerate the README's sample scene pictures.
    Samples {
        #[arg(long, default_value = "docs/images")]
        out: PathBuf,
        #[arg(long, default_value_t = 3)]
        seed: u64,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Samples { out, seed } => {
            let root = workspace_root();
            let paths = reproduce::write_scene_samples(&root.join(out), seed, false)?;
            for p in paths {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
    }
}

/// The workspace root, so tasks work from any directory.
pub fn workspace_root() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    root.canonicalize().unwrap_or(root)
}
