//! `dqaas reproduce`: every committed experiment rerun from scratch into another folder,
//! its tables rebuilt, and both compared with the committed files.

use super::{CliError, CliResult};
use dqaas::report::{write_reports, Spread};
use dqaas::runner::reproduce::{compare, distinct_work, Comparison};
use dqaas::runner::store::Store;
use dqaas::runner::{expand, run as run_jobs, RunOptions};
use dqaas::spec::load::{load, Loaded};
use std::path::{Path, PathBuf};

/// Arguments of `dqaas reproduce`.
#[derive(clap::Args)]
pub struct Args {
    /// Where the specs are (searched recursively); a spec whose name has a folder under
    /// `--results` is a committed experiment.
    #[arg(long, default_value = "experiments")]
    experiments: PathBuf,
    /// The committed results.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// Where the rerun writes: nothing is taken from `--results`; an interrupted
    /// reproduction resumes from the jobs already here.
    #[arg(long, default_value = "results/reproduced")]
    out: PathBuf,
    /// Jobs run in parallel (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Only the experiments of these names (repeatable).
    #[arg(long, value_name = "NAME")]
    only: Vec<String>,
    /// List the experiments, their jobs and the job time their files record; run nothing.
    #[arg(long)]
    plan: bool,
}

/// Every `.toml` file under `dir`, sorted.
fn spec_files(dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        CliError::Input(format!(
            "{}: {e}; expected the specs' folder",
            dir.display()
        ))
    })?;
    let mut out = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| CliError::Failed(e.into()))?.path();
        if path.is_dir() {
            out.extend(spec_files(&path)?);
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

/// The committed experiments: the specs of `args.experiments` with a results folder.
fn committed(args: &Args) -> Result<Vec<Loaded>, CliError> {
    let mut found = Vec::new();
    for file in spec_files(&args.experiments)? {
        let loaded = load(Some(&file), &[]).map_err(|e| CliError::Input(e.to_string()))?;
        let name = &loaded.spec.name;
        let wanted = args.only.is_empty() || args.only.contains(name);
        if wanted && args.results.join(name).join("jobs").is_dir() {
            found.push(loaded);
        }
    }
    for name in &args.only {
        if !found.iter().any(|l| &l.spec.name == name) {
            return Err(CliError::Input(format!(
                "--only {name}: no spec under {} named so has results under {}",
                args.experiments.display(),
                args.results.display()
            )));
        }
    }
    Ok(found)
}

/// Reruns the committed experiments (or with `--plan` lists them) and prints, per
/// experiment, whether its job files and tables came out the same.
pub fn run(args: Args) -> CliResult {
    let same_dir = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if same_dir(&args.out, &args.results) {
        return Err(CliError::Input(format!(
            "--out {}: that is the committed results folder; reproduce into another one",
            args.out.display()
        )));
    }
    let loaded = committed(&args)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if args.plan {
        return plan(&args, &loaded, jobs);
    }
    let mut configs = Vec::new();
    for l in &loaded {
        configs.extend(expand(l).map_err(|e| CliError::Input(e.to_string()))?);
    }
    let opts = RunOptions {
        jobs,
        out: args.out.clone(),
        fresh: false,
    };
    let t = std::time::Instant::now();
    // Identical work of several experiments runs once and is copied to the others.
    let summary = run_jobs(&configs, &opts)?;
    let mut differ = 0;
    for l in &loaded {
        write_reports(&Store::new(&args.out, &l.spec.name), Spread::StandardError)?;
        let c = compare(&args.results, &args.out, &l.spec.name)?;
        print_comparison(&l.spec.name, &c)?;
        differ += usize::from(!c.same());
    }
    outln!(
        "{} experiments, {} jobs run, {} copied, {} found from an earlier reproduction, in {:.0} s with --jobs {jobs}; {differ} differ from {}",
        loaded.len(),
        summary.ran,
        summary.reused,
        summary.skipped - summary.reused,
        t.elapsed().as_secs_f64(),
        args.results.display()
    )?;
    if differ > 0 || summary.failed > 0 {
        return Err(CliError::Failed(anyhow::anyhow!(
            "{differ} experiments differ from their committed files, {} jobs failed",
            summary.failed
        )));
    }
    Ok(())
}

/// One experiment's line, and the jobs and tables that differ.
fn print_comparison(name: &str, c: &Comparison) -> CliResult {
    let word = if c.same() { "same   " } else { "DIFFERS" };
    let tables: Vec<&str> = c.tables.iter().map(|t| t.0).collect();
    outln!(
        "{word} {name}: {}/{} jobs, {}",
        c.same,
        c.jobs,
        tables.join(" ")
    )?;
    for job in &c.differ {
        outln!("        other numbers: {job}")?;
    }
    for job in &c.missing {
        outln!("        not rerun:     {job}")?;
    }
    for (table, same) in &c.tables {
        if !same {
            outln!("        other table:   {table}")?;
        }
    }
    Ok(())
}

/// `--plan`: each experiment's jobs and the job time its files record, then the
/// distinct work of them all (what a reproduction runs) and its wall time at `jobs`.
fn plan(args: &Args, loaded: &[Loaded], jobs: usize) -> CliResult {
    let mut count = 0;
    for l in loaded {
        let c = compare(&args.results, &args.out, &l.spec.name)?;
        count += c.jobs;
        outln!(
            "{:<42} {:>4} jobs  {:>6.0} s of job time (copies included)",
            l.spec.name,
            c.jobs,
            c.job_s
        )?;
    }
    let names: Vec<String> = loaded.iter().map(|l| l.spec.name.clone()).collect();
    let (distinct, seconds) = distinct_work(&args.results, &names)?;
    outln!(
        "{} experiments, {count} jobs, {distinct} of them distinct work (the others are copied): \
         {:.1} h of job time, about {:.1} h of wall time with --jobs {jobs}",
        loaded.len(),
        seconds / 3600.0,
        seconds / 3600.0 / jobs as f64
    )?;
    Ok(())
}
