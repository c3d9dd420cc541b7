//! The state of every job of an experiment, whichever executor runs it: done (a
//! successful result), pending (asked for, no result yet: queued or running on Slurm, or
//! in a local run) or failed (a failed result, or a Slurm task that ended without one).
//!
//! A job is asked for when its config is in `<experiment>/configs/` (both executors write
//! it before running the job and remove it once the job succeeds).

use super::job::{JobConfig, JobResult};
use super::slurm::{current_state, submissions, Arrays, Submission};
use super::store::Store;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;

/// Where a job stands.
#[derive(Clone, Debug, PartialEq)]
pub enum State {
    /// It has a successful result.
    Done,
    /// Asked for, no result yet; what is known of it.
    Pending(String),
    /// It failed; why, and where its log is.
    Failed(String),
}

/// One job's state.
#[derive(Clone, Debug, PartialEq)]
pub struct JobStatus {
    /// The job.
    pub job: JobConfig,
    /// Its state.
    pub state: State,
}

/// The configs in `<dir>/configs/`.
fn configs(dir: &Path) -> anyhow::Result<Vec<JobConfig>> {
    let dir = dir.join("configs");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for entry in entries {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "json") {
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
            out.push(
                serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a job config", path.display()))?,
            );
        }
    }
    Ok(out)
}

/// The state of every job of the experiment in `dir`, in the tables' row order, then by
/// seed. Asks Slurm about the tasks of unfinished jobs that ran there.
pub fn status(dir: &Path) -> anyhow::Result<Vec<JobStatus>> {
    if !dir.is_dir() {
        anyhow::bail!(
            "{}: no such directory; expected an experiment's results directory",
            dir.display()
        );
    }
    let store = Store {
        dir: dir.to_path_buf(),
    };
    let results: BTreeMap<String, JobResult> = if dir.join("jobs").is_dir() {
        store
            .all()?
            .into_iter()
            .map(|r| (r.config.id.clone(), r))
            .collect()
    } else {
        BTreeMap::new()
    };
    let asked: BTreeMap<String, JobConfig> = configs(dir)?
        .into_iter()
        .map(|c| (c.id.clone(), c))
        .collect();
    let subs = submissions(dir)?;
    let mut arrays = Arrays::new();
    let mut out = Vec::new();
    let mut ids: Vec<&String> = results.keys().chain(asked.keys()).collect();
    ids.sort();
    ids.dedup();
    for id in ids {
        let result = results.get(id);
        let Some(job) = asked.get(id).or(result.map(|r| &r.config)).cloned() else {
            continue;
        };
        let error = result.and_then(|r| r.error.clone());
        let state = if !asked.contains_key(id) {
            match error {
                None => State::Done,
                Some(e) => State::Failed(format!("error: {e}")),
            }
        } else {
            match latest_task(&subs, id) {
                Some((sub, task)) => {
                    let state = current_state(sub, task, &mut arrays)?;
                    let task_line =
                        format!("Slurm task {} {}", sub.task_name(task), state.describe());
                    let log = sub.log(dir, task);
                    if state.active() {
                        State::Pending(format!("{task_line}; log: {}", log.display()))
                    } else if result.is_some_and(|r| r.status == "ok") {
                        State::Done
                    } else {
                        let e = error.map_or(String::new(), |e| format!("; error: {e}"));
                        State::Failed(format!("{task_line}{e}; log: {}", log.display()))
                    }
                }
                None => match error {
                    Some(e) => State::Failed(format!("error: {e}")),
                    None => State::Pending(
                        "no result yet (running in a local `dqaas run`, or it was interrupted)"
                            .into(),
                    ),
                },
            }
        };
        out.push(JobStatus { job, state });
    }
    out.sort_by_key(|s| (s.job.point.clone(), s.job.method, s.job.seed_index));
    Ok(out)
}

/// The latest submission holding job `id`, and the job's task index in it.
fn latest_task<'a>(subs: &'a [Submission], id: &str) -> Option<(&'a Submission, usize)> {
    subs.iter()
        .rev()
        .find_map(|s| Some((s, s.ids.iter().position(|x| x == id)?)))
}
