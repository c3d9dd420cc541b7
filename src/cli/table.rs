//! `dqaas table DIR`: rebuild the reports from the job files; and the tables `dqaas run`
//! prints after either executor.

use super::{CliError, CliResult};
use dqaas::report::{write_reports, Spread};
use dqaas::runner::store::Store;
use dqaas::spec::load::Loaded;
use std::path::{Path, PathBuf};

/// Arguments of `dqaas table`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
    /// What `±` gives in table.md: the standard error of the mean (what `dqaas run`
    /// writes) or the standard deviation over seeds.
    #[arg(long, value_enum, default_value = "se")]
    spread: SpreadArg,
}

/// `--spread`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum SpreadArg {
    /// Standard error of the mean.
    Se,
    /// Standard deviation over seeds.
    Sd,
}

/// Rewrites summary.json, summary.csv and table.md and prints the table.
pub fn run(args: Args) -> CliResult {
    let store = Store {
        dir: args.dir.clone(),
    };
    let spread = match args.spread {
        SpreadArg::Se => Spread::StandardError,
        SpreadArg::Sd => Spread::StandardDeviation,
    };
    let table = write_reports(&store, spread).map_err(|e| CliError::Input(format!("{e:#}")))?;
    out!("{table}")?;
    Ok(())
}

/// Rebuilds the reports of every spec's experiment under `out` and prints its table.
pub fn print_tables(loaded: &[Loaded], out: &Path) -> CliResult {
    for l in loaded {
        let store = Store::new(out, &l.spec.name);
        let table = write_reports(&store, Spread::StandardError)?;
        outln!("\n{} ({}):\n\n{table}", l.spec.name, store.dir.display())?;
    }
    Ok(())
}
