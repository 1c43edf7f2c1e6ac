//! `energymap`: from a drone orthophoto and robot logs to an energy map and a planned path.
//! A thin layer over the library crates; every failure is one line naming what is wrong.

mod commands;
mod model;
mod plan;

use std::process::ExitCode;

use clap::{ArgAction, Parser};

use commands::Command;

#[derive(Parser)]
#[command(
    name = "energymap",
    version,
    about = "Energy-cost maps and energy-efficient paths for ground robots",
    long_about = "Energy-cost maps and energy-efficient paths for battery-powered ground robots.\n\n\
        Builds the map a robot would measure (unit-distance energy, J/m, per pixel) from an \
        aerial image and a few driven transects, and plans paths that save energy on it."
)]
struct Cli {
    /// Less output (errors only).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// More output (-v info, -vv debug).
    #[arg(short, long, global = true, action = ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "error",
        (_, 0) => "warn",
        (_, 1) => "info",
        _ => "debug",
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("ENERGYMAP_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level)),
        )
        .with_writer(std::io::stderr)
        .without_time()
        .init();
    match commands::run(cli.command, cli.quiet) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, without repeating a cause already in the message.
fn one_line(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !out.contains(&c) {
            out.push_str(": ");
            out.push_str(&c);
        }
    }
    out
}
