//! `dqaas dtw A.csv B.csv [--window W] [--json]`.

use super::{CliError, CliResult};
use dqaas::dtw::{align, Window};
use dqaas::trajectory::read_csv;
use std::path::PathBuf;

/// Arguments of `dqaas dtw`.
#[derive(clap::Args)]
pub struct Args {
    /// First trajectory (the one aligned, e.g. the RL episode): one row per step.
    a: PathBuf,
    /// Second trajectory (e.g. the demonstration), same number of columns.
    b: PathBuf,
    /// Sakoe-Chiba band, with dtaidistance's `window` semantics.
    #[arg(long)]
    window: Option<usize>,
    /// Print `{"distance": .., "alignment": [..]}` only.
    #[arg(long)]
    json: bool,
}

/// Prints the DTW distance and the alignment of A's rows onto B's.
pub fn run(args: Args) -> CliResult {
    let a = read_csv(&args.a).map_err(|e| CliError::Input(e.0))?;
    let b = read_csv(&args.b).map_err(|e| CliError::Input(e.0))?;
    if a.dim != b.dim {
        return Err(CliError::Input(format!(
            "{} has {} columns but {} has {}; both trajectories need the same dimensions",
            args.a.display(),
            a.dim,
            args.b.display(),
            b.dim
        )));
    }
    let al = align(a.series(), b.series(), Window::from_option(args.window));
    if args.json {
        let out = serde_json::json!({"distance": al.distance, "alignment": al.indices});
        outln!("{out}")?;
    } else {
        outln!("distance: {}", al.distance)?;
        outln!(
            "alignment ({} rows of {} onto {} rows of {}):",
            a.len(),
            args.a.display(),
            b.len(),
            args.b.display()
        )?;
        let cells: Vec<String> = al.indices.iter().map(|j| j.to_string()).collect();
        outln!("{}", cells.join(" "))?;
    }
    Ok(())
}
