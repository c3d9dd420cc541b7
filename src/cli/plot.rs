//! `dqaas plot DIR [--episode K] [--method M]... [--point KEY=VALUE]...`: regenerate an
//! experiment's figures.

use super::{CliError, CliResult};
use dqaas::report::plot::PlotOptions;
use std::path::PathBuf;

/// Arguments of `dqaas plot`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
    /// Which held-out initial state the trajectory figure shows.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// A method whose model the trajectory figure rolls out (repeatable; default DQfD and
    /// DQAAS, or the first two methods in table order).
    #[arg(long = "method", value_name = "METHOD")]
    methods: Vec<String>,
    /// The sweep point of the trajectory figure, one `key=value` per flag as in the table's
    /// row labels (default: the first point in table order).
    #[arg(long = "point", value_name = "KEY=VALUE")]
    point: Vec<String>,
}

/// Writes DIR/figures/{trajectories,curves}.{svg,png}.
pub fn run(args: Args) -> CliResult {
    let opts = PlotOptions {
        episode: args.episode,
        methods: args.methods,
        point: args.point,
    };
    let files = dqaas::report::plot::plot(&args.dir, &opts)
        .map_err(|e| CliError::Input(format!("{e:#}")))?;
    for f in files {
        outln!("wrote {}", f.display())?;
    }
    Ok(())
}
