//! `dqaas table DIR`: rebuild the reports from the job files; and the tables `dqaas run`
//! prints after either executor.

use super::{CliError, CliResult};
use dqaas::report::write_reports;
use dqaas::runner::store::Store;
use dqaas::spec::load::Loaded;
use std::path::{Path, PathBuf};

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

/// Rebuilds the reports of every spec's experiment under `out` and prints its table.
pub fn print_tables(loaded: &[Loaded], out: &Path) -> CliResult {
    for l in loaded {
        let store = Store::new(out, &l.spec.name);
        let table = write_reports(&store)?;
        outln!("\n{} ({}):\n\n{table}", l.spec.name, store.dir.display())?;
    }
    Ok(())
}
