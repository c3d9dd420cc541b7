//! From specs to results: expand specs into jobs, run them in parallel (deterministic
//! per job whatever the thread count), store every result atomically, skip finished jobs
//! on a rerun, and report progress.

pub mod claim;
pub mod job;
pub mod pretrained;
pub mod progress;
pub mod reproduce;
pub mod reuse;
pub mod slurm;
pub mod status;
pub mod store;
pub mod verify;

use crate::learn::method::MethodName;
use crate::spec::error::SpecError;
use crate::spec::load::Loaded;
use job::{JobConfig, JobPaths, JobResult};
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use store::Store;

/// Expands a loaded spec into its jobs: sweep points x methods x seeds.
#[allow(clippy::result_large_err)] // see `spec::load`: a cold, once-per-command error
pub fn expand(loaded: &Loaded) -> Result<Vec<JobConfig>, SpecError> {
    let spec = &loaded.spec;
    let mut jobs = Vec::new();
    for point in &loaded.points {
        let labels: Vec<String> = point
            .assignments
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        for m in &spec.methods {
            let method = MethodName::parse(m).expect("methods are validated on load");
            let mut settings = loaded.settings(point, m)?;
            if let Some(p) = &settings.demos.path {
                let base = loaded.file.parent().unwrap_or(Path::new("."));
                settings.demos.path = Some(base.join(p).display().to_string());
            }
            for s in spec.seeds.indices() {
                jobs.push(JobConfig::new(
                    &spec.name,
                    method,
                    s,
                    spec.seed,
                    labels.clone(),
                    settings.clone(),
                ));
            }
        }
    }
    Ok(jobs)
}

/// Options of `dqaas run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Parallel jobs.
    pub jobs: usize,
    /// Results root.
    pub out: PathBuf,
    /// Rerun finished jobs too.
    pub fresh: bool,
}

/// How a run went.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// Jobs run now.
    pub ran: usize,
    /// Jobs skipped because a result existed.
    pub skipped: usize,
    /// Of the skipped, jobs whose result was copied from an identical finished job of
    /// another experiment ([`reuse`]).
    pub reused: usize,
    /// Jobs that failed.
    pub failed: usize,
}

/// Sets aside the job files of these jobs' experiments that these jobs do not include
/// (another version of the spec, other settings): moved, with their checkpoints and
/// configs, into `<experiment>/stale/`, so that tables, comparisons, figures and status
/// never pool runs of different settings. Nothing is deleted.
pub fn set_aside_stale(jobs: &[JobConfig], out: &Path) -> anyhow::Result<()> {
    let mut by_experiment: std::collections::BTreeMap<&str, std::collections::BTreeSet<&str>> =
        Default::default();
    for j in jobs {
        by_experiment
            .entry(&j.experiment)
            .or_default()
            .insert(&j.id);
    }
    for (experiment, ids) in by_experiment {
        let store = Store::new(out, experiment);
        let moved = store.set_aside(|id| !ids.contains(id))?;
        if moved > 0 {
            eprintln!(
                "note: {} held {moved} job files of other settings (an earlier version of the spec?); \
                 set aside in {}, so that its tables hold this spec's jobs only",
                store.dir.display(),
                store.dir.join("stale").display()
            );
        }
    }
    Ok(())
}

/// Produces the inputs that jobs share, once each, before the jobs run: every distinct
/// demonstration set (and the expert that records it) goes to `cache`.
pub fn shared_inputs<'a>(
    jobs: impl IntoIterator<Item = &'a JobConfig>,
    cache: &Path,
) -> anyhow::Result<()> {
    let mut seen = std::collections::BTreeSet::new();
    for j in jobs {
        let key =
            serde_json::to_string(&(&j.settings.task, &j.settings.demos)).expect("serialises");
        if seen.insert(key) {
            job::demonstrations(&j.settings, cache, &mut job::note_on_stderr)?;
        }
    }
    Ok(())
}

/// Runs `jobs` (which may span experiments) and writes every result, after setting
/// aside the job files of their experiments that they do not include, in the rounds of
/// [`rounds`]: identical work (the same method, seed and settings under several
/// experiments or sweep labels) runs once and the others are copied from it ([`reuse`];
/// with `opts.fresh` every job runs, as a copy could come from an old file), and a job
/// whose pre-training another computes reads it from the cache ([`pretrained`]).
pub fn run(jobs: &[JobConfig], opts: &RunOptions) -> anyhow::Result<RunSummary> {
    set_aside_stale(jobs, &opts.out)?;
    if opts.fresh {
        pretrained::forget(jobs, &opts.out);
    }
    let mut summary = RunSummary::default();
    let round = rounds(jobs.iter(), opts.fresh);
    for r in 0..3 {
        let these: Vec<JobConfig> = (jobs.iter().zip(&round))
            .filter(|(_, &of)| of == r)
            .map(|(j, _)| j.clone())
            .collect();
        if these.is_empty() {
            continue;
        }
        let more = run_jobs(&these, opts)?;
        summary.ran += more.ran;
        summary.skipped += more.skipped;
        summary.reused += more.reused;
        summary.failed += more.failed;
    }
    pretrained::forget_finished_twins(jobs, &opts.out);
    Ok(summary)
}

/// The round (0, 1, 2) each of `jobs` runs in, each round done before the next starts:
/// the jobs that compute something new; those whose pre-training a job of the first round
/// computes (a twin method's, seed index 0's when the seeds share it); the copies of
/// identical work (none when `fresh`). So two jobs compute one pre-training side by side
/// only when the first failed before caching it (or an array runs them at once).
pub fn rounds<'a>(jobs: impl Iterator<Item = &'a JobConfig>, fresh: bool) -> Vec<usize> {
    let (mut work, mut pretrainings) = (BTreeSet::new(), BTreeSet::new());
    jobs.map(|j| {
        let copy = !work.insert(j.work()) && !fresh;
        let reads = j
            .shared_pretraining()
            .is_some_and(|p| !pretrainings.insert(p));
        if copy {
            2
        } else {
            usize::from(reads)
        }
    })
    .collect()
}

/// [`run`] without the setting aside or the ordering of identical work (also for the
/// jobs another run left unfinished).
fn run_jobs(jobs: &[JobConfig], opts: &RunOptions) -> anyhow::Result<RunSummary> {
    let cache = opts.out.join("cache").join("demos");
    let pretrained = pretrained::cache_dir(&opts.out);
    let mut summary = RunSummary::default();
    let mut todo = Vec::new();
    let mut reuse = reuse::Reuse::new(&opts.out);
    for j in jobs {
        let store = Store::new(&opts.out, &j.experiment);
        if !opts.fresh && (store.finished(&j.id).is_some() || reuse.try_job(j)?) {
            summary.skipped += 1;
        } else {
            todo.push((j, store));
        }
    }
    reuse.report();
    summary.reused = reuse.reused;
    // Jobs another live run of the same experiment is running are left to it.
    let mut claims = Vec::new();
    let mut waiting: Vec<(&JobConfig, Store)> = Vec::new();
    let mut mine = Vec::new();
    for (j, store) in todo {
        match claim::claim(&store, &j.id)? {
            // Another run may have finished it since it was looked at (`--fresh` reruns
            // finished jobs on purpose).
            Some(_) if !opts.fresh && store.finished(&j.id).is_some() => summary.skipped += 1,
            Some(c) => {
                claims.push(c);
                mine.push((j, store));
            }
            None => waiting.push((j, store)),
        }
    }
    let todo = mine;
    progress::TALLY.start(todo.len(), summary.skipped);
    shared_inputs(todo.iter().map(|(j, _)| *j), &cache)?;
    for (j, store) in &todo {
        store.save_config(j)?;
    }
    let progress = progress::Progress::new(todo.len(), summary.skipped);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()?;
    let results: Vec<(JobResult, std::io::Result<()>)> = pool.install(|| {
        todo.par_iter()
            .map(|(j, store)| {
                let paths = JobPaths {
                    demo_cache: cache.clone(),
                    checkpoints: store.checkpoint_dir(&j.id),
                    pretrained: Some(pretrained.clone()),
                };
                let bar = progress.start(j);
                let r = job::run_job(j, &paths, &mut |m| bar.checkpoint(m));
                let saved = store.save(&r).and_then(|()| match r.status.as_str() {
                    "ok" => store.finish_config(&j.id),
                    _ => Ok(()),
                });
                progress.finish(&bar, &r);
                (r, saved)
            })
            .collect()
    });
    for (_, store) in &todo {
        // Gone once every job of the run has succeeded (an empty folder says nothing).
        let _ = std::fs::remove_dir(store.dir.join("configs"));
    }
    for (r, saved) in results {
        saved?;
        summary.ran += 1;
        if r.status != "ok" {
            summary.failed += 1;
        }
    }
    drop(claims);
    wait_for_others(&waiting, opts, &mut summary)?;
    Ok(summary)
}

/// Waits until no other live run holds a claim on `waiting`'s jobs (saying so, with the
/// runs' process ids), then runs those it left without a result (a run that was killed).
fn wait_for_others(
    waiting: &[(&JobConfig, Store)],
    opts: &RunOptions,
    summary: &mut RunSummary,
) -> anyhow::Result<()> {
    if waiting.is_empty() {
        return Ok(());
    }
    let pids: std::collections::BTreeSet<u32> = waiting
        .iter()
        .filter_map(|(j, s)| claim::holder(s, &j.id))
        .collect();
    let pids: Vec<String> = pids.iter().map(|p| p.to_string()).collect();
    eprintln!(
        "waiting for {} jobs that another run of this experiment (pid {}) is running",
        waiting.len(),
        pids.join(", ")
    );
    while waiting
        .iter()
        .any(|(j, s)| claim::holder(s, &j.id).is_some())
    {
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    let left: Vec<JobConfig> = waiting
        .iter()
        .filter(|(j, s)| s.finished(&j.id).is_none())
        .map(|(j, _)| (*j).clone())
        .collect();
    summary.skipped += waiting.len() - left.len();
    if !left.is_empty() {
        let more = run_jobs(&left, opts)?;
        summary.ran += more.ran;
        summary.failed += more.failed;
    }
    Ok(())
}
