//! `dqaas plot DIR [--episode K]`: regenerate an experiment's figures.

use super::{CliError, CliResult};
use std::path::PathBuf;

/// Arguments of `dqaas plot`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
    /// Which held-out initial state the trajectory figure shows.
    #[arg(long, default_value_t = 0)]
    episode: usize,
}

/// Writes DIR/figures/{trajectories,curves}.{svg,png}.
pub fn run(args: Args) -> CliResult {
    let files = dqaas::report::plot::plot(&args.dir, args.episode)
        .map_err(|e| CliError::Input(format!("{e:#}")))?;
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}
