//! The `dqaas` command line.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// mimalloc keeps freed tensor buffers for reuse; the system allocator hands them back to
/// the kernel and page-faults them in again on every update. Counted, for the peak memory
/// of each job.
#[global_allocator]
static ALLOC: dqaas::memory::Counting<mimalloc::MiMalloc> =
    dqaas::memory::Counting(mimalloc::MiMalloc);

/// Deep Q-learning with adaptive action supervision from multi-agent demonstrations.
#[derive(Parser)]
#[command(name = "dqaas", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the jobs of experiment specs (without a spec: the quickstart).
    Run(cli::run::Args),
    /// Validate specs and print them resolved.
    Check(cli::check::CheckArgs),
    /// What each spec key means, with its default (`dqaas keys cds.`).
    Keys(cli::keys::Args),
    /// List the jobs specs expand to.
    Plan(cli::check::PlanArgs),
    /// Run one job from its JSON config (the worker of `run`, for schedulers).
    Job(cli::run::JobArgs),
    /// Show an experiment's done, pending and failed jobs (either executor).
    Status(cli::status::Args),
    /// Rebuild an experiment's summary and table from its job files.
    Table(cli::table::Args),
    /// Compare every method with a baseline, paired by seed (t-test, sign-flip test, Holm).
    Compare(cli::compare::Args),
    /// Draw an experiment's figures (trajectories and Q-values, learning curves).
    Plot(cli::plot::Args),
    /// DTW distance and Eq. 5 alignment of two CSV trajectories.
    Dtw(cli::dtw::Args),
    /// Record demonstration datasets.
    #[command(subcommand)]
    Demos(cli::demos::Command),
    /// Train an expert for long (learning curve, snapshots, resume).
    #[command(subcommand)]
    Expert(cli::expert::Command),
    /// Real football tracking data: CSV export, pictures of demonstrations.
    #[command(subcommand)]
    Football(cli::football::Command),
    /// Rerun the first checkpoint of committed jobs and compare it with their job files.
    Verify(cli::verify::Args),
    /// Rerun every committed experiment from scratch elsewhere and compare it with the
    /// committed job files and tables.
    Reproduce(cli::reproduce::Args),
    /// Time the hot paths (environments, DTW, the updates and their profile, parallel jobs,
    /// football data) beside the Python anchors with `--python`.
    Bench(cli::bench::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = dqaas::simd::from_env() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let command = cli
        .command
        .unwrap_or_else(|| Command::Run(cli::run::Args::quickstart()));
    let result = match command {
        Command::Run(args) => cli::run::run(args),
        Command::Check(args) => cli::check::check(args),
        Command::Keys(args) => cli::keys::run(args),
        Command::Plan(args) => cli::check::plan(args),
        Command::Job(args) => cli::run::job(args),
        Command::Status(args) => cli::status::run(args),
        Command::Table(args) => cli::table::run(args),
        Command::Compare(args) => cli::compare::run(args),
        Command::Plot(args) => cli::plot::run(args),
        Command::Dtw(args) => cli::dtw::run(args),
        Command::Demos(cmd) => cli::demos::run(cmd),
        Command::Expert(cmd) => cli::expert::run(cmd),
        Command::Football(cmd) => cli::football::run(cmd),
        Command::Bench(args) => cli::bench::run(args),
        Command::Verify(args) => cli::verify::run(args),
        Command::Reproduce(args) => cli::reproduce::run(args),
    };
    match result {
        Ok(()) | Err(cli::CliError::Closed) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(e.exit_code())
        }
    }
}
