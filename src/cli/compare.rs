//! `dqaas compare DIR --baseline METHOD [--metric NAME]`: every method against a baseline,
//! paired by seed, with paired t-tests and exact sign-flip tests, Holm-corrected.

use super::{CliError, CliResult};
use dqaas::fsio::write_atomic;
use dqaas::learn::method::MethodName;
use dqaas::report::stats::{compare, compare_csv, compare_markdown, Metric};
use dqaas::runner::store::Store;
use std::path::PathBuf;

/// Arguments of `dqaas compare`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
    /// The method every other one is compared with: DQN, DQfD, DQfAD, DQAS or DQAAS.
    #[arg(long)]
    baseline: String,
    /// Compare only this metric: reward, dtw or length (default: reward and dtw, the
    /// table's metrics).
    #[arg(long)]
    metric: Option<String>,
}

/// Writes `DIR/compare_<BASELINE>[_<METRIC>].md` and `.csv` and prints the Markdown.
pub fn run(args: Args) -> CliResult {
    let names: Vec<&str> = MethodName::ALL.iter().map(|m| m.as_str()).collect();
    let baseline = MethodName::parse(&args.baseline).ok_or_else(|| {
        CliError::Input(format!(
            "--baseline {:?}: no such method; expected one of {}",
            args.baseline,
            names.join(", ")
        ))
    })?;
    let metrics = match &args.metric {
        None => vec![Metric::Reward, Metric::Dtw],
        Some(m) => vec![Metric::parse(m).ok_or_else(|| {
            let names: Vec<&str> = Metric::ALL.iter().map(|m| m.as_str()).collect();
            CliError::Input(format!(
                "--metric {m:?}: no such metric; expected one of {}",
                names.join(", ")
            ))
        })?],
    };
    let store = Store {
        dir: args.dir.clone(),
    };
    let results = store.all().map_err(|e| CliError::Input(format!("{e:#}")))?;
    let comparisons = compare(&results, baseline, &metrics)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.dir.display())))?;
    let markdown = compare_markdown(&comparisons);
    let stem = match &args.metric {
        None => format!("compare_{}", baseline.as_str()),
        Some(m) => format!("compare_{}_{m}", baseline.as_str()),
    };
    let write = |ext: &str, text: &str| {
        write_atomic(&args.dir.join(format!("{stem}.{ext}")), text.as_bytes())
            .map_err(|e| CliError::Failed(e.into()))
    };
    write("md", &markdown)?;
    write("csv", &compare_csv(&comparisons))?;
    out!("{markdown}")?;
    Ok(())
}
