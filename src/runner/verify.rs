//! Whether committed job files are what today's code computes: reruns a job's first
//! checkpoint (pre-training and the evaluation right after it, the part of a job every
//! later number grows from) and compares it with the job file's, to the last bit.

use super::job::{run_job, JobPaths, JobResult};
use super::store::Store;
use crate::learn::eval::EvalMetrics;
use crate::learn::method::MethodName;
use std::path::Path;

/// The verdict on one job.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// `<experiment>/<id>`.
    pub job: String,
    /// `<method> seed <i>`.
    pub label: String,
    /// The job file's first checkpoint.
    pub committed: EvalMetrics,
    /// Today's, or why it could not be computed.
    pub recomputed: Result<EvalMetrics, String>,
    /// Seconds the rerun took.
    pub seconds: f64,
}

impl Verdict {
    /// Whether today's first checkpoint is the committed one, bit for bit (training
    /// diagnostics included).
    pub fn same(&self) -> bool {
        self.recomputed.as_ref().is_ok_and(|m| {
            // Fields recorded since the job file was written are not compared.
            let mut m = m.clone();
            if self.committed.success.is_none() {
                m.success = None;
            }
            if self.committed.target_test.is_none() {
                m.target_test = None;
            }
            m == self.committed
        })
    }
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

/// Reruns `r`'s first checkpoint with `cache` for demonstrations (generated there when
/// missing) and `scratch` for the networks it saves.
pub fn verify(r: &JobResult, cache: &Path, scratch: &Path) -> Verdict {
    let mut job = r.config.clone();
    // Pre-training and the step-0 evaluation do not depend on the target budget.
    job.settings.train.target_steps = 0;
    let paths = JobPaths {
        demo_cache: cache.to_path_buf(),
        checkpoints: scratch.join(&job.id),
    };
    let start = std::time::Instant::now();
    let rerun = run_job(&job, &paths, &mut |_| {});
    let recomputed = match (rerun.error, rerun.checkpoints.into_iter().next()) {
        (Some(e), _) => Err(e),
        (None, Some(m)) => Ok(m),
        (None, None) => Err("the rerun produced no checkpoint".into()),
    };
    Verdict {
        job: format!("{}/{}", r.config.experiment, r.config.id),
        label: label(r),
        committed: r.checkpoints[0].clone(),
        recomputed,
        seconds: start.elapsed().as_secs_f64(),
    }
}
