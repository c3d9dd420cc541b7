//! The `dqaas` command line.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Deep Q-learning with adaptive action supervision from multi-agent demonstrations.
#[derive(Parser)]
#[command(name = "dqaas", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// DTW distance and Eq. 5 alignment of two CSV trajectories.
    Dtw(cli::dtw::Args),
    /// Record demonstration datasets.
    #[command(subcommand)]
    Demos(cli::demos::Command),
    /// Time the hot paths (environment, DTW).
    Bench(cli::bench::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Dtw(args) => cli::dtw::run(args),
        Command::Demos(cmd) => cli::demos::run(cmd),
        Command::Bench(args) => cli::bench::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(e.exit_code())
        }
    }
}
