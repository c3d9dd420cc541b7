//! `dqaas verify [DIR...]`: are the committed job files what today's binary computes?

use super::{CliError, CliResult};
use dqaas::report::derived::stale_files;
use dqaas::runner::verify::{sample, verify};
use std::path::{Path, PathBuf};

/// Arguments of `dqaas verify`.
#[derive(clap::Args)]
pub struct Args {
    /// Experiment results directories (default: every one under `results/`).
    dirs: Vec<PathBuf>,
    /// Where demonstrations are read, or generated when missing (default:
    /// `<DIR>/../cache/demos`).
    #[arg(long)]
    demo_cache: Option<PathBuf>,
}

/// Reruns the first checkpoint of one job per learner family in every directory and
/// prints a line per job; fails when any differs from its job file.
pub fn run(args: Args) -> CliResult {
    let dirs = if args.dirs.is_empty() {
        experiment_dirs(Path::new("results"))?
    } else {
        args.dirs
    };
    let scratch = tempfile::tempdir().map_err(|e| CliError::Failed(e.into()))?;
    let (mut differ, mut stale, mut stale_files_n) = (0, 0, 0);
    for dir in &dirs {
        let (jobs, old) = sample(dir).map_err(|e| CliError::Input(format!("{e:#}")))?;
        for job in &old {
            outln!("STALE   {job}: written under another numerics version or id rule")?;
        }
        stale += old.len();
        if jobs.is_empty() {
            outln!("{}: no finished job to verify", dir.display())?;
        }
        let cache = args.demo_cache.clone().unwrap_or_else(|| {
            let out = dir.parent().unwrap_or(Path::new("."));
            out.join("cache").join("demos")
        });
        for r in &jobs {
            let v = verify(r, &cache, scratch.path());
            let word = if v.same() { "same   " } else { "DIFFERS" };
            outln!("{word} {}  {:<24} ({:.0} s)", v.job, v.label, v.seconds)?;
            if !v.same() {
                differ += 1;
                let show = |m: &dqaas::learn::eval::EvalMetrics| {
                    format!(
                        "reward {} dtw {:?} length {} episodes {}",
                        m.reward, m.dtw, m.length, m.episodes
                    )
                };
                outln!("        committed: {}", show(&v.committed))?;
                match &v.recomputed {
                    Ok(m) => outln!("        today:     {}", show(m))?,
                    Err(e) => outln!("        today:     failed: {e}")?,
                }
            }
        }
        for (file, why) in stale_files(dir).map_err(|e| CliError::Input(format!("{e:#}")))? {
            outln!("STALE   {}: {why}", dir.join(&file).display())?;
            stale_files_n += 1;
        }
    }
    if differ > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{differ} jobs' first checkpoints differ from their job files: the code changed \
             their numbers (bump the family's numerics version and rerun them) or the files \
             are stale"
        )));
    }
    if stale > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{stale} job files are of an earlier numerics version or id rule: rerun their \
             specs (a run sets such files aside in <experiment>/stale/)"
        )));
    }
    if stale_files_n > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{stale_files_n} derived files are not what the job files give today: rebuild \
             them with `dqaas table DIR` and the `dqaas compare` commands beside them, or \
             delete those no README refers to"
        )));
    }
    Ok(())
}

/// Every directory under `root` that holds a `jobs/` folder, sorted.
fn experiment_dirs(root: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries = std::fs::read_dir(root).map_err(|e| {
        CliError::Input(format!(
            "{}: {e}; give the experiment directories to verify",
            root.display()
        ))
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("jobs").is_dir())
        .collect();
    dirs.sort();
    Ok(dirs)
}
