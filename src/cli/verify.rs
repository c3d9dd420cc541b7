//! `dqaas verify [DIR...]`: are the committed job files what today's binary computes?

use super::{CliError, CliResult};
use dqaas::report::derived::{rebuild_files, stale_files};
use dqaas::runner::verify::{sample, verify, Depth};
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
    /// Rerun each sampled job to its end and compare every checkpoint and every point of
    /// its learning curve (default: the first checkpoint alone).
    #[arg(long)]
    whole: bool,
    /// Write today's tables and comparisons over those not what the job files give
    /// (default: name them and fail).
    #[arg(long)]
    rebuild: bool,
}

/// Reruns the first checkpoint (or the whole, `--whole`) of one job per learner family in
/// every directory and prints a line per job; fails when any differs from its job file.
pub fn run(args: Args) -> CliResult {
    let dirs = if args.dirs.is_empty() {
        experiment_dirs(Path::new("results"))?
    } else {
        args.dirs
    };
    let scratch = tempfile::tempdir().map_err(|e| CliError::Failed(e.into()))?;
    let depth = if args.whole {
        Depth::Whole
    } else {
        Depth::First
    };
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
            let v = verify(r, depth, &cache, scratch.path());
            let word = if v.same() { "same   " } else { "DIFFERS" };
            outln!("{word} {}  {:<24} ({:.0} s)", v.job, v.label, v.seconds)?;
            if let Some((committed, today)) = v.first_difference() {
                differ += 1;
                let show = |m: &dqaas::learn::eval::EvalMetrics| {
                    format!(
                        "step {}: reward {} dtw {:?} length {} episodes {}",
                        m.step, m.reward, m.dtw, m.length, m.episodes
                    )
                };
                outln!("        committed: {}", show(committed))?;
                match (&v.recomputed, today) {
                    (Err(e), _) => outln!("        today:     failed: {e}")?,
                    (Ok(_), Some(m)) => outln!("        today:     {}", show(m))?,
                    (Ok(_), None) => outln!("        today:     no such evaluation")?,
                }
            }
        }
        if args.rebuild {
            for file in rebuild_files(dir).map_err(|e| CliError::Input(format!("{e:#}")))? {
                outln!("REBUILT {}", dir.join(&file).display())?;
            }
        }
        for (file, why) in stale_files(dir).map_err(|e| CliError::Input(format!("{e:#}")))? {
            outln!("STALE   {}: {why}", dir.join(&file).display())?;
            stale_files_n += 1;
        }
    }
    if differ > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{differ} jobs' evaluations differ from their job files: the code changed \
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
             them with `dqaas verify --rebuild DIR`, or delete those no README refers to"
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
