//! `energymap`: from a drone orthophoto and robot logs to an energy map and a planned path.
//! A thin layer over the library crates; every failure is one line naming what is wrong.

mod args;
mod commands;
mod flags;
mod gsd;
mod maps;
mod outputs;
mod shards;
mod training;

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
    // The CPU backend's activations are freed and allocated again every step: keep them in
    // the heap (docs/performance.md, "The allocator").
    energymap_model::keep_freed_memory();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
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

/// Help and version go to stdout (exit 0); a bad command line is one line naming the flag
/// (exit 1, like every other failure).
fn usage_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        let _ = e.print();
        return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
            ExitCode::FAILURE
        } else {
            ExitCode::SUCCESS
        };
    }
    let text = e.render().to_string();
    let message: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:"))
        .filter(|l| {
            !l.is_empty() && !l.starts_with("tip:") && !l.starts_with("For more information")
        })
        .collect();
    let message = message.join(" ");
    let message = message.strip_prefix("error: ").unwrap_or(&message);
    eprintln!("error: {message} (see --help)");
    ExitCode::FAILURE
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
    // Whatever a library put in its message, the promise is one line.
    energymap_formats::table::one_line(&out)
}
