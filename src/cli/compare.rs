//! `dqaas compare DIR --baseline METHOD | --baseline-point K=V... [--metric NAME]`: every
//! row against a baseline (another method, or the same method at another sweep point),
//! paired by seed, with paired t-tests and exact sign-flip tests, Holm-corrected.

use super::{CliError, CliResult};
use dqaas::fsio::write_atomic;
use dqaas::learn::method::MethodName;
use dqaas::report::derived::{comparison_files, comparison_stem};
use dqaas::report::stats::{Baseline, Metric};
use dqaas::runner::store::Store;
use std::path::PathBuf;

/// Arguments of `dqaas compare`.
#[derive(clap::Args)]
#[command(
    override_usage = "dqaas compare <DIR> (--baseline <METHOD> | --baseline-point <KEY=VALUE>...) [--metric reward|dtw|length]"
)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1.
    dir: PathBuf,
    /// The method every other one is compared with at the same sweep point (DQN, DQfD,
    /// DQfAD, DQAS, DQAAS, ...).
    #[arg(
        long,
        required_unless_present = "baseline_point",
        conflicts_with = "baseline_point"
    )]
    baseline: Option<String>,
    /// Compare every method with itself at the sweep point with this `key=value` (as the
    /// table labels it, e.g. `loss.rows=all`; repeat for the keys of a zipped sweep).
    #[arg(long = "baseline-point", value_name = "KEY=VALUE")]
    baseline_point: Vec<String>,
    /// Compare only this metric: reward, dtw or length (default: reward and dtw, the
    /// table's metrics).
    #[arg(long)]
    metric: Option<String>,
}

/// Writes `DIR/compare_<BASELINE>[_<METRIC>].md` and `.csv` and prints the Markdown.
pub fn run(args: Args) -> CliResult {
    let baseline = match &args.baseline {
        Some(name) => Baseline::Method(MethodName::parse(name).ok_or_else(|| {
            let names: Vec<String> = MethodName::ALL.iter().map(|m| m.as_str().into()).collect();
            let hint = dqaas::spec::error::nearest(name, &names)
                .map_or(String::new(), |n| format!(" (did you mean {n}?)"));
            CliError::Input(format!(
                "--baseline {name:?}: no such method{hint}; expected one of {}",
                names.join(", ")
            ))
        })?),
        None => {
            if let Some(bad) = args.baseline_point.iter().find(|l| !l.contains('=')) {
                return Err(CliError::Input(format!(
                    "--baseline-point {bad:?}: expected KEY=VALUE as the table labels a sweep point, e.g. loss.rows=all"
                )));
            }
            Baseline::Point(args.baseline_point.clone())
        }
    };
    let metric = match &args.metric {
        None => None,
        Some(m) => Some(Metric::parse(m).ok_or_else(|| {
            let names: Vec<&str> = Metric::ALL.iter().map(|m| m.as_str()).collect();
            CliError::Input(format!(
                "--metric {m:?}: no such metric; expected one of {}",
                names.join(", ")
            ))
        })?),
    };
    let store = Store {
        dir: args.dir.clone(),
    };
    let results = store.all().map_err(|e| CliError::Input(format!("{e:#}")))?;
    let (markdown, csv) = comparison_files(&results, &baseline, metric)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.dir.display())))?;
    let stem = comparison_stem(&baseline, metric);
    let write = |ext: &str, text: &str| {
        write_atomic(&args.dir.join(format!("{stem}.{ext}")), text.as_bytes())
            .map_err(|e| CliError::Failed(e.into()))
    };
    write("md", &markdown)?;
    write("csv", &csv)?;
    out!("{markdown}")?;
    Ok(())
}
