//! `dqaas status DIR`: done, pending and failed jobs of an experiment.

use super::{CliError, CliResult};
use dqaas::runner::status::{status, State};
use std::path::PathBuf;

/// Arguments of `dqaas status`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's results directory, e.g. results/chase_2vs1, or its spec file (its
    /// results under `--out`).
    dir: PathBuf,
    /// Results root a spec's experiment is found under.
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

/// Prints a count line, then one line per job: failed, pending, then done.
pub fn run(mut args: Args) -> CliResult {
    if args.dir.is_file() && args.dir.extension().is_some_and(|e| e == "toml") {
        let loaded = dqaas::spec::load::load(Some(&args.dir), &[])
            .map_err(|e| CliError::Input(e.to_string()))?;
        args.dir = args.out.join(&loaded.spec.name);
    }
    let jobs = status(&args.dir).map_err(|e| CliError::Input(format!("{e:#}")))?;
    let count = |f: fn(&State) -> bool| jobs.iter().filter(|j| f(&j.state)).count();
    let (done, pending, failed) = (
        count(|s| matches!(s, State::Done)),
        count(|s| matches!(s, State::Pending(_))),
        count(|s| matches!(s, State::Failed(_))),
    );
    outln!(
        "{}: {} jobs: {done} done, {pending} pending, {failed} failed",
        args.dir.display(),
        jobs.len()
    )?;
    for pass in [0, 1, 2] {
        for j in &jobs {
            let (word, detail) = match (&j.state, pass) {
                (State::Failed(d), 0) => ("failed ", d.as_str()),
                (State::Pending(d), 1) => ("pending", d.as_str()),
                (State::Done, 2) => ("done   ", ""),
                _ => continue,
            };
            let label = format!("{} seed {}", j.job.row_label(), j.job.seed_index);
            let line = format!("{word} {}  {label:<24} {detail}", j.job.id);
            outln!("{}", line.trim_end())?;
        }
    }
    Ok(())
}
