//! `dqaas table DIR`: rebuild the reports from the job files.

use super::{CliError, CliResult};
use dqaas::report::write_reports;
use dqaas::runner::store::Store;
use std::path::PathBuf;

/// Arguments of `dqaas table`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
}

/// Rewrites summary.json, summary.csv and table.md and prints the table.
pub fn run(args: Args) -> CliResult {
    let store = Store {
        dir: args.dir.clone(),
    };
    let table = write_reports(&store).map_err(|e| CliError::Input(format!("{e:#}")))?;
    out!("{table}")?;
    Ok(())
}
