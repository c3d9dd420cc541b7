//! The Slurm options of `dqaas run` and `dqaas run --executor slurm`.

use super::table::print_tables;
use super::{CliError, CliResult};
use dqaas::runner::job::JobConfig;
use dqaas::runner::slurm::{run as run_slurm, SlurmOptions};
use dqaas::spec::load::Loaded;
use std::path::Path;

/// Where the jobs of `dqaas run` run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Executor {
    /// On this machine, `--jobs` at a time.
    #[default]
    Local,
    /// On a Slurm cluster: one job array per experiment, submitted with sbatch.
    Slurm,
}

/// Options of the tasks of `--executor slurm`.
#[derive(clap::Args, Clone, Debug, Default)]
#[command(next_help_heading = "Slurm (--executor slurm)")]
pub struct SlurmArgs {
    /// Partition of the tasks (default: the cluster's default partition).
    #[arg(long, value_name = "NAME")]
    partition: Option<String>,
    /// Time limit per task, in Slurm's formats: `30` (minutes), `2:00:00`, `1-00`.
    #[arg(long, value_name = "LIMIT")]
    time: Option<String>,
    /// CPUs per task, also the threads a job uses [default: 1].
    #[arg(long, value_name = "N")]
    cpus_per_task: Option<usize>,
    /// Memory per task, in Slurm's format: `4G`, `500M`.
    #[arg(long, value_name = "SIZE")]
    mem: Option<String>,
    /// Tasks of an array running at once (sbatch `--array=...%N`).
    #[arg(long, value_name = "N")]
    array_parallelism: Option<usize>,
    /// A further sbatch argument, written as an `#SBATCH` line of the script
    /// (`--sbatch-arg=--account=lab`; repeatable).
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Return after submitting and print the arrays' Slurm job ids; `dqaas status DIR`
    /// follows them, and rerunning the command waits for them.
    #[arg(long)]
    no_wait: bool,
}

impl SlurmArgs {
    /// The first Slurm option given, for the error of `--executor local`.
    pub fn first_given(&self) -> Option<&'static str> {
        [
            (self.partition.is_some(), "--partition"),
            (self.time.is_some(), "--time"),
            (self.cpus_per_task.is_some(), "--cpus-per-task"),
            (self.mem.is_some(), "--mem"),
            (self.array_parallelism.is_some(), "--array-parallelism"),
            (!self.sbatch_args.is_empty(), "--sbatch-arg"),
            (self.no_wait, "--no-wait"),
        ]
        .into_iter()
        .find_map(|(given, name)| given.then_some(name))
    }

    /// The options, checked: one word each (they become `#SBATCH` lines), counts >= 1.
    fn options(&self, out: &Path, fresh: bool) -> Result<SlurmOptions, CliError> {
        let word = |flag: &str, v: &Option<String>| match v {
            Some(s) if s.is_empty() || s.chars().any(char::is_whitespace) => {
                Err(CliError::Input(format!(
                    "{flag} {s:?}: expected one word without spaces (it becomes an #SBATCH line)"
                )))
            }
            _ => Ok(v.clone()),
        };
        let count = |flag: &str, v: Option<usize>| match v {
            Some(0) => Err(CliError::Input(format!("{flag} 0: expected at least 1"))),
            _ => Ok(v),
        };
        for a in &self.sbatch_args {
            if !a.starts_with('-') || a.contains(['\n', '\r']) {
                return Err(CliError::Input(format!(
                    "--sbatch-arg {a:?}: expected one sbatch option on one line, such as --sbatch-arg=--account=lab"
                )));
            }
        }
        Ok(SlurmOptions {
            out: out.to_path_buf(),
            fresh,
            partition: word("--partition", &self.partition)?,
            time: word("--time", &self.time)?,
            cpus_per_task: count("--cpus-per-task", self.cpus_per_task)?.unwrap_or(1),
            mem: word("--mem", &self.mem)?,
            parallelism: count("--array-parallelism", self.array_parallelism)?,
            sbatch_args: self.sbatch_args.clone(),
            wait: !self.no_wait,
            poll_s: 2.0,
        })
    }
}

/// `dqaas run --executor slurm`: submits the unfinished jobs, waits for them (unless
/// `--no-wait`) and prints the tables.
pub fn run(
    loaded: &[Loaded],
    jobs: &[JobConfig],
    out: &Path,
    fresh: bool,
    args: &SlurmArgs,
) -> CliResult {
    let opts = args.options(out, fresh)?;
    let t = std::time::Instant::now();
    let summary = run_slurm(jobs, &opts)?;
    if !opts.wait {
        for a in &summary.arrays {
            outln!("{a}")?;
        }
        eprintln!(
            "{} jobs submitted, {} queued or running in earlier arrays, {} skipped; \
             follow them with `dqaas status DIR`; rerun this command to wait for them and build the tables",
            summary.submitted, summary.in_flight, summary.skipped
        );
        return Ok(());
    }
    print_tables(loaded, out)?;
    eprintln!(
        "{} jobs run on Slurm ({} submitted now, {} from earlier arrays), {} skipped{}, {} failed in {:.1} s",
        summary.submitted + summary.in_flight,
        summary.submitted,
        summary.in_flight,
        summary.skipped,
        super::copied(summary.reused),
        summary.failed.len(),
        t.elapsed().as_secs_f64()
    );
    if !summary.failed.is_empty() {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{} jobs failed (rerun the command to resubmit them):\n  {}",
            summary.failed.len(),
            summary.failed.join("\n  ")
        )));
    }
    Ok(())
}
