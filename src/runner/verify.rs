//! Whether committed job files are what today's code computes: reruns a job's first
//! checkpoint (pre-training and the evaluation right after it, the part of a job every
//! later number grows from), or the whole job, and compares it with the job file's, to
//! the last bit.

use super::job::{run_job, JobPaths, JobResult};
use super::store::Store;
use crate::learn::eval::EvalMetrics;
use crate::learn::method::MethodName;
use std::path::Path;

/// How much of a job [`verify`] reruns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Depth {
    /// Pre-training and the step-0 evaluation: the first checkpoint.
    First,
    /// The whole job: every checkpoint and every point of the learning curve.
    Whole,
}

/// The verdict on one job.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// `<experiment>/<id>`.
    pub job: String,
    /// `<method> seed <i>`.
    pub label: String,
    /// The job file's evaluations that were rerun: its checkpoints (the first alone at
    /// [`Depth::First`]), then its curve at [`Depth::Whole`].
    pub committed: Vec<EvalMetrics>,
    /// Today's, in the same order, or why they could not be computed.
    pub recomputed: Result<Vec<EvalMetrics>, String>,
    /// Seconds the rerun took.
    pub seconds: f64,
}

impl Verdict {
    /// Whether today's evaluations are the committed ones, bit for bit (training
    /// diagnostics included).
    pub fn same(&self) -> bool {
        self.first_difference().is_none()
    }

    /// The first committed evaluation today's run does not give, with today's (`None`
    /// when the rerun failed or gave fewer evaluations); `None` when all are the same.
    pub fn first_difference(&self) -> Option<(&EvalMetrics, Option<&EvalMetrics>)> {
        let today = self.recomputed.as_deref().unwrap_or_default();
        if self.recomputed.is_ok() && today.len() > self.committed.len() {
            return today.get(self.committed.len()).map(|m| (m, None));
        }
        self.committed
            .iter()
            .enumerate()
            .find(|(i, c)| today.get(*i).is_none_or(|m| !equal(c, m)))
            .map(|(i, c)| (c, today.get(i)))
    }
}

/// Whether `today` is `committed`, leaving out fields recorded since the job file was
/// written.
fn equal(committed: &EvalMetrics, today: &EvalMetrics) -> bool {
    let mut m = today.clone();
    if committed.success.is_none() {
        m.success = None;
    }
    if committed.target_test.is_none() {
        m.target_test = None;
    }
    &m == committed
}

/// The job files of `dir` (an experiment's results folder) that [`verify`] reruns, and
/// those it cannot: the first finished current job by id of each learner family, so that
/// every family's numbers are checked, and the `<method> seed <i>` of every job file the
/// current code would not reproduce ([`super::job::JobConfig::current`]: written under
/// another numerics version or id rule).
pub fn sample(dir: &Path) -> anyhow::Result<(Vec<JobResult>, Vec<String>)> {
    let (out, name) = (dir.parent().unwrap_or(Path::new(".")), dir.file_name());
    let name = name.and_then(|n| n.to_str()).unwrap_or_default();
    let (mut picked, mut stale): (Vec<JobResult>, Vec<String>) = (Vec::new(), Vec::new());
    for r in Store::new(out, name).all()? {
        if !r.config.current() {
            stale.push(format!(
                "{}/{} {}",
                r.config.experiment,
                r.config.id,
                label(&r)
            ));
            continue;
        }
        let family = |m: MethodName| std::mem::discriminant(&m);
        let new_family = !picked
            .iter()
            .any(|p| family(p.config.method) == family(r.config.method));
        if r.status == "ok" && !r.checkpoints.is_empty() && new_family {
            picked.push(r);
        }
    }
    Ok((picked, stale))
}

/// `<method> seed <i>`.
fn label(r: &JobResult) -> String {
    format!("{} seed {}", r.config.row_label(), r.config.seed_index)
}

/// Reruns `r` to `depth` with `cache` for demonstrations (generated there when missing)
/// and `scratch` for the networks it saves.
pub fn verify(r: &JobResult, depth: Depth, cache: &Path, scratch: &Path) -> Verdict {
    let mut job = r.config.clone();
    let mut committed = r.checkpoints.clone();
    match depth {
        // Pre-training and the step-0 evaluation do not depend on the target budget.
        Depth::First => {
            job.settings.train.target_steps = 0;
            committed.truncate(1);
        }
        Depth::Whole => committed.extend(r.curve.iter().cloned()),
    }
    let paths = JobPaths {
        demo_cache: cache.to_path_buf(),
        checkpoints: scratch.join(&job.id),
    };
    let start = std::time::Instant::now();
    let rerun = run_job(&job, &paths, &mut |_| {});
    let recomputed = match (rerun.error, depth) {
        (Some(e), _) => Err(e),
        (None, Depth::First) => Ok(rerun.checkpoints.into_iter().take(1).collect()),
        (None, Depth::Whole) => Ok(rerun.checkpoints.into_iter().chain(rerun.curve).collect()),
    };
    Verdict {
        job: format!("{}/{}", r.config.experiment, r.config.id),
        label: label(r),
        committed,
        recomputed,
        seconds: start.elapsed().as_secs_f64(),
    }
}
