//! Project tasks: `cargo xtask reproduce` (the study), `cargo xtask bench` (speed beside
//! the peers), `cargo xtask hygiene` (the sources' shape), `cargo xtask samples` (the scene
//! pictures) and `cargo xtask vendor` (the patched
//! burn-flex). A thin layer over the library
//! crates.

mod bench;
mod field_run;
mod hygiene;
mod orthophoto;
mod peer_bench;
mod process;
mod reproduce;
mod ros_bench;
mod suggest_bench;
mod vendor;

#[global_allocator]
static ALLOC: energymap_study::alloc::Counting = energymap_study::alloc::Counting;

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
    /// energymap beside its peers, each pair in one run: the U-Net's training and inference
    /// beside PyTorch's, the planner end to end beside scikit-image, the GP beside
    /// scikit-learn; writes experiments/results/bench.{md,json} and the tables of
    /// docs/performance.md.
    Bench(bench::Args),
    /// Predict an orthophoto too large to hold (32,768 px square by default) from a tiled
    /// GeoTIFF into a tiled GeoTIFF map; writes its time and peak memory to
    /// experiments/results/orthophoto.json.
    Orthophoto(orthophoto::Args),
    /// The ROS 2 figures beside their peers: an hour-long recording ingested against its CSV,
    /// and a sharded prediction against one process; writes experiments/results/ros_bench.json
    /// and the table in docs/ros.md.
    RosBench(ros_bench::Args),
    /// `energymap suggest` on a 1,024 px orthophoto beside `predict` with and without its
    /// uncertainty, in one run; writes experiments/results/suggest_bench.json and the table
    /// in docs/performance.md.
    SuggestBench(suggest_bench::Args),
    /// Write the inputs of the CLI guide's field run in map coordinates: a Dubai orthophoto as a UTM
    /// GeoTIFF and GPS logs of simulated drives over it.
    FieldRun {
        #[arg(long, default_value = "target/field-run")]
        out: PathBuf,
    },
    /// Check the shape rules of the sources: files of at most 700 lines, functions of at most
    /// 120, no circle of imports inside a crate.
    Hygiene,
    /// Rewrite docs/results.md from the last quick and full runs' summary.json (reproduce
    /// does it after every run).
    Results,
    /// Regenerate the sample scene pictures of docs/method.md.
    Samples {
        #[arg(long, default_value = "docs/images")]
        out: PathBuf,
        #[arg(long, default_value_t = 3)]
        seed: u64,
    },
    /// Rebuild vendor/burn-flex from its crates.io release and vendor/patches; with `--check`,
    /// only verify that the committed copy equals them; with `--new NAME`, write the edits made
    /// in vendor/burn-flex as the next patch.
    Vendor {
        #[arg(long, conflicts_with = "new")]
        check: bool,
        #[arg(long, value_name = "NAME", requires = "subject")]
        new: Option<String>,
        /// The new patch's one-line subject.
        #[arg(long)]
        subject: Option<String>,
    },
}

fn main() -> Result<()> {
    // As the CLI does: the CPU backend's freed activations stay in the heap for the next step.
    energymap_model::keep_freed_memory();
    let cli = Cli::parse();
    match cli.command {
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Bench(args) => bench::run(&args, &workspace_root()),
        Command::Hygiene => hygiene::run(&workspace_root()),
        Command::Orthophoto(args) => orthophoto::run(&args, &workspace_root()),
        Command::RosBench(args) => ros_bench::run(&args, &workspace_root()),
        Command::SuggestBench(args) => suggest_bench::run(&args, &workspace_root()),
        Command::Results => {
            energymap_study::results_page::write_results_page(&workspace_root())?;
            println!("wrote {}", energymap_study::results_page::PAGE);
            Ok(())
        }
        Command::FieldRun { out } => field_run::run(&workspace_root(), &out),
        Command::Samples { out, seed } => {
            let root = workspace_root();
            let paths = energymap_study::write_scene_samples(&root.join(out), seed, false)?;
            for p in paths {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Vendor {
            new: Some(name),
            subject,
            ..
        } => {
            let file = vendor::new_patch(&workspace_root(), &name, &subject.unwrap_or_default())?;
            println!(
                "wrote {}: explain it below its subject line",
                file.display()
            );
            Ok(())
        }
        Command::Vendor { check, .. } => {
            let root = workspace_root();
            let patches = if check {
                vendor::check(&root)?
            } else {
                vendor::apply(&root)?
            };
            let verb = if check { "is" } else { "rebuilt as" };
            println!(
                "vendor/{} {verb} {} {} + {} patches",
                vendor::CRATE,
                vendor::CRATE,
                vendor::VERSION,
                patches.len()
            );
            Ok(())
        }
    }
}

/// The workspace root, so tasks work from any directory.
pub fn workspace_root() -> PathBuf {
    // Cargo's value at run time first: see `energymap_study::workspace_root`.
    let root = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .join("..");
    root.canonicalize().unwrap_or(root)
}
