//! `dqaas run [SPEC...]` and its worker `dqaas job`.

use super::slurm::{Executor, SlurmArgs};
use super::spec_args::SpecArgs;
use super::table::print_tables;
use super::{CliError, CliResult};
use dqaas::fsio::write_atomic;
use dqaas::runner::job::{run_job, JobConfig, JobPaths};
use dqaas::runner::{run as run_jobs, RunOptions};
use std::path::{Path, PathBuf};

/// Arguments of `dqaas run`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    spec: SpecArgs,
    /// Jobs run in parallel (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Results root; each experiment writes to OUT/<name>/ (in a clone, results/ keeps
    /// only the committed experiments in git: other runs there are ignored).
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Rerun jobs that already have a result.
    #[arg(long)]
    fresh: bool,
    /// Where the jobs run: here, or as Slurm job arrays (same results and tables).
    #[arg(long, value_enum, default_value_t = Executor::Local)]
    executor: Executor,
    #[command(flatten)]
    slurm: SlurmArgs,
}

impl Args {
    /// `dqaas run` with no arguments: the embedded quickstart.
    pub fn quickstart() -> Self {
        Self {
            spec: SpecArgs {
                specs: Vec::new(),
                sets: Vec::new(),
                max_jobs: dqaas::spec::load::DEFAULT_MAX_JOBS,
            },
            jobs: None,
            out: PathBuf::from("results"),
            fresh: false,
            executor: Executor::Local,
            slurm: SlurmArgs::default(),
        }
    }
}

/// Runs every job, writes the reports and prints each experiment's table.
pub fn run(args: Args) -> CliResult {
    let (loaded, jobs) = args.spec.jobs()?;
    super::interrupt::explain_on_interrupt(args.out.clone());
    if args.executor == Executor::Slurm {
        if args.jobs.is_some() {
            return Err(CliError::Input(
                "--jobs applies to --executor local; on Slurm use --array-parallelism".into(),
            ));
        }
        return super::slurm::run(&loaded, &jobs, &args.out, args.fresh, &args.slurm);
    }
    if let Some(flag) = args.slurm.first_given() {
        return Err(CliError::Input(format!(
            "{flag} applies to --executor slurm only"
        )));
    }
    let opts = RunOptions {
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        out: args.out.clone(),
        fresh: args.fresh,
    };
    let t = std::time::Instant::now();
    let summary = run_jobs(&jobs, &opts)?;
    print_tables(&loaded, &args.out)?;
    eprintln!(
        "{} jobs run, {} skipped{}, {} failed in {:.1} s",
        summary.ran,
        summary.skipped,
        super::copied(summary.reused),
        summary.failed,
        t.elapsed().as_secs_f64()
    );
    if summary.failed > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{} jobs failed; their errors are in the job files",
            summary.failed
        )));
    }
    Ok(())
}

/// Arguments of `dqaas job`.
#[derive(clap::Args)]
pub struct JobArgs {
    /// A job config (JSON): one job, as `dqaas plan --split` writes them, or the array
    /// `dqaas plan --json` prints, with `--id`.
    config: PathBuf,
    /// Which job of an array of configs to run.
    #[arg(long)]
    id: Option<String>,
    /// Where to write the job result (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Directory of generated demonstrations (shared by jobs; written atomically).
    #[arg(long, default_value = "results/cache/demos")]
    demo_cache: PathBuf,
    /// Directory of the pre-trainings jobs share (the seeds', `train.pretraining =
    /// "shared"`; twin methods'), computed by the first job that needs one and read by the
    /// others.
    #[arg(long, default_value = "results/cache/pretrained")]
    pretrained_cache: PathBuf,
    /// Directory for the network checkpoints [default: beside the result, as `dqaas run`
    /// lays them out: `<experiment>/checkpoints/<id>/` for `--out <experiment>/jobs/<id>.json`,
    /// else `<out without .json>.checkpoints/`, so concurrent jobs never share a file].
    #[arg(long)]
    checkpoints: Option<PathBuf>,
}

/// The job of a config file: one config, or the one with `id` in an array of them.
fn read_job(file: &Path, id: Option<&str>) -> Result<JobConfig, CliError> {
    let name = file.display();
    let text = std::fs::read_to_string(file)
        .map_err(|e| CliError::Input(format!("{name}: cannot read the job config: {e}")))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{name}: not JSON: {e}")))?;
    let one = |v: serde_json::Value| {
        serde_json::from_value::<JobConfig>(v).map_err(|e| {
            CliError::Input(format!(
                "{name}: not a job config as `dqaas plan --json` writes them: {e}"
            ))
        })
    };
    match (value, id) {
        (serde_json::Value::Array(list), Some(id)) => {
            let ids: Vec<String> = list
                .iter()
                .filter_map(|j| j.get("id").and_then(|i| i.as_str()).map(String::from))
                .collect();
            let at = ids.iter().position(|i| i == id).ok_or_else(|| {
                CliError::Input(format!(
                    "--id {id}: no such job in {name}; it holds {} jobs ({}...)",
                    ids.len(),
                    ids.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
                ))
            })?;
            one(list[at].clone())
        }
        (serde_json::Value::Array(list), None) if list.len() == 1 => one(list[0].clone()),
        (serde_json::Value::Array(list), None) => Err(CliError::Input(format!(
            "{name}: holds {} job configs (the output of `dqaas plan --json`); choose one with --id, or write one file per job with `dqaas plan --split DIR`",
            list.len()
        ))),
        (value, Some(id)) => {
            let job = one(value)?;
            if job.id == id {
                Ok(job)
            } else {
                Err(CliError::Input(format!("--id {id}: {name} holds job {}", job.id)))
            }
        }
        (value, None) => one(value),
    }
}

/// Where a job writing its result to `out` keeps its networks by default.
fn default_checkpoints(out: &Path, id: &str) -> PathBuf {
    match out.parent() {
        Some(jobs) if jobs.file_name().is_some_and(|n| n == "jobs") => jobs
            .parent()
            .unwrap_or(Path::new("."))
            .join("checkpoints")
            .join(id),
        _ => out.with_extension("checkpoints"),
    }
}

/// Runs one job from its config file: the worker interface for schedulers.
pub fn job(args: JobArgs) -> CliResult {
    let job = read_job(&args.config, args.id.as_deref())?;
    let paths = JobPaths {
        demo_cache: args.demo_cache,
        checkpoints: args
            .checkpoints
            .unwrap_or_else(|| default_checkpoints(&args.out, &job.id)),
        pretrained: Some(args.pretrained_cache),
    };
    let r = run_job(&job, &paths, &mut |_| {});
    let json = serde_json::to_string_pretty(&r).expect("serialises") + "\n";
    write_atomic(&args.out, json.as_bytes()).map_err(|e| CliError::Failed(e.into()))?;
    match r.error {
        None => Ok(()),
        Some(e) => Err(CliError::Failed(anyhow::anyhow!(
            "job {} failed: {e}",
            job.id
        ))),
    }
}
