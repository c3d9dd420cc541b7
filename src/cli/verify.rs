//! `dqaas verify [DIR...]`: are the committed job files what today's binary computes?

use super::{CliError, CliResult};
use dqaas::report::derived::{rebuild_files, stale_files};
use dqaas::runner::verify::{sample, verify, Depth, Difference};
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
    /// Write today's derived files (summaries, tables, comparisons) over those that are
    /// not what the job files give (default: name them and fail).
    #[arg(long)]
    rebuild: bool,
}

/// What verifying the folders found.
#[derive(Default)]
struct Found {
    /// Jobs whose rerun differs from their job file.
    differ: usize,
    /// Job files of an earlier numerics version or id rule.
    stale: usize,
    /// Derived files that are not what the job files give.
    stale_files: usize,
}

/// Reruns the first checkpoint (or the whole, `--whole`) of one job per learner family in
/// every directory and prints a line per job; fails when any differs from its job file.
pub fn run(args: Args) -> CliResult {
    let dirs = if args.dirs.is_empty() {
        experiment_dirs(Path::new("results"))?
    } else {
        args.dirs.clone()
    };
    let scratch = tempfile::tempdir().map_err(|e| CliError::Failed(e.into()))?;
    let mut found = Found::default();
    for dir in &dirs {
        verify_jobs(&args, dir, scratch.path(), &mut found)?;
        verify_files(&args, dir, &mut found)?;
    }
    if found.differ > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{} jobs' evaluations differ from their job files: the code changed their \
             numbers (bump the family's numerics version and rerun them) or the files are \
             stale",
            found.differ
        )));
    }
    if found.stale > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{} job files are of an earlier numerics version or id rule: rerun their \
             specs (a run sets such files aside in <experiment>/stale/)",
            found.stale
        )));
    }
    if found.stale_files > 0 {
        let fix = if args.rebuild {
            "comparisons that cannot be rebuilt (their CSV names no baseline): delete them, \
             or the README line that refers to them"
        } else {
            "rebuild with `dqaas verify --rebuild DIR`"
        };
        let n = found.stale_files;
        let files = if n == 1 {
            "derived file is"
        } else {
            "derived files are"
        };
        return Err(CliError::Failed(anyhow::anyhow!(
            "{n} {files} not what the job files give today: {fix}"
        )));
    }
    Ok(())
}

/// Reruns the sampled jobs of `dir` and prints a line per job (and where one differs).
fn verify_jobs(args: &Args, dir: &Path, scratch: &Path, found: &mut Found) -> CliResult {
    let depth = if args.whole {
        Depth::Whole
    } else {
        Depth::First
    };
    let (jobs, old) = sample(dir).map_err(|e| CliError::Input(format!("{e:#}")))?;
    for job in &old {
        outln!("STALE   {job}: written under another numerics version or id rule")?;
    }
    found.stale += old.len();
    if jobs.is_empty() {
        outln!("{}: no finished job to verify", dir.display())?;
    }
    let cache = args.demo_cache.clone().unwrap_or_else(|| {
        let out = dir.parent().unwrap_or(Path::new("."));
        out.join("cache").join("demos")
    });
    for r in &jobs {
        let v = verify(r, depth, &cache, scratch);
        let difference = v.difference();
        let word = if difference.is_none() {
            "same   "
        } else {
            "DIFFERS"
        };
        outln!("{word} {}  {:<24} ({:.0} s)", v.job, v.label, v.seconds)?;
        if let Some(d) = difference {
            found.differ += 1;
            print_difference(&d)?;
        }
    }
    Ok(())
}

/// The two lines under a `DIFFERS`: the committed evaluation and today's.
fn print_difference(d: &Difference) -> CliResult {
    let show = |kind: &str, m: Option<&dqaas::learn::eval::EvalMetrics>| match m {
        Some(m) => format!(
            "{}step {}: reward {} dtw {:?} length {} episodes {}",
            if kind == "curve" { "curve " } else { "" },
            m.step,
            m.reward,
            m.dtw,
            m.length,
            m.episodes
        ),
        None => format!("no such {kind} evaluation"),
    };
    match d {
        Difference::Failed(e) => outln!("        today:     failed: {e}"),
        Difference::Differs {
            kind,
            committed,
            today,
        } => {
            outln!("        committed: {}", show(kind, *committed))?;
            outln!("        today:     {}", show(kind, *today))
        }
    }
}

/// Names the derived files of `dir` that are not what its job files give (rebuilding
/// them first with `--rebuild`).
fn verify_files(args: &Args, dir: &Path, found: &mut Found) -> CliResult {
    let input = |e: anyhow::Error| CliError::Input(format!("{e:#}"));
    let stale = if args.rebuild {
        let (changed, left) = rebuild_files(dir).map_err(input)?;
        for file in changed {
            outln!("REBUILT {}", dir.join(&file).display())?;
        }
        left
    } else {
        stale_files(dir).map_err(input)?
    };
    for (file, why) in &stale {
        outln!("STALE   {}: {why}", dir.join(file).display())?;
    }
    if stale.is_empty() {
        outln!(
            "same    {}: summaries, table and comparisons as the job files give them",
            dir.display()
        )?;
    }
    found.stale_files += stale.len();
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
