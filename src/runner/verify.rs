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

/// A job's evaluations, as [`verify`] compares them.
#[derive(Clone, Debug, Default)]
pub struct Evaluations {
    /// At its checkpoints (the first alone at [`Depth::First`]).
    pub checkpoints: Vec<EvalMetrics>,
    /// Along its learning curve (none at [`Depth::First`]).
    pub curve: Vec<EvalMetrics>,
}

/// The verdict on one job.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// `<experiment>/<id>`.
    pub job: String,
    /// `<method> seed <i>`.
    pub label: String,
    /// The job file's evaluations that were rerun.
    pub committed: Evaluations,
    /// Today's, or why they could not be computed.
    pub recomputed: Result<Evaluations, String>,
    /// Seconds the rerun took.
    pub seconds: f64,
}

/// Where today's run first departs from the job file.
#[derive(Debug, PartialEq)]
pub enum Difference<'a> {
    /// The rerun failed, with why.
    Failed(&'a str),
    /// The first evaluation of a kind that differs.
    Differs {
        /// `checkpoint` or `curve`.
        kind: &'static str,
        /// The job file's (`None`: it has fewer evaluations of the kind).
        committed: Option<&'a EvalMetrics>,
        /// Today's (`None`: the rerun gave fewer).
        today: Option<&'a EvalMetrics>,
    },
}

impl Verdict {
    /// The first difference between the job file and today's run, bit for bit (training
    /// diagnostics included; `None`: the same): the checkpoints compared first, then the
    /// curve, each in order and then by count.
    pub fn difference(&self) -> Option<Difference<'_>> {
        let today = match &self.recomputed {
            Err(e) => return Some(Difference::Failed(e)),
            Ok(t) => t,
        };
        let kinds = [
            (
                "checkpoint",
                &self.committed.checkpoints,
                &today.checkpoints,
            ),
            ("curve", &self.committed.curve, &today.curve),
        ];
        for (kind, committed, today) in kinds {
            let differs = |i: &usize| match (committed.get(*i), today.get(*i)) {
                (Some(c), Some(t)) => !equal(c, t),
                _ => true,
            };
            if let Some(i) = (0..committed.len().max(today.len())).find(differs) {
                return Some(Difference::Differs {
                    kind,
                    committed: committed.get(i),
                    today: today.get(i),
                });
            }
        }
        None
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
/// those it cannot: the first finished current job of each learner family by seed index,
/// then id (a seed-0 job where one is finished), so that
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
    if depth == Depth::First {
        // Pre-training and the step-0 evaluation do not depend on the target budget.
        job.settings.train.target_steps = 0;
    }
    let rerun_of = |checkpoints: &[EvalMetrics], curve: &[EvalMetrics]| match depth {
        Depth::First => Evaluations {
            checkpoints: checkpoints.iter().take(1).cloned().collect(),
            curve: Vec::new(),
        },
        Depth::Whole => Evaluations {
            checkpoints: checkpoints.to_vec(),
            curve: curve.to_vec(),
        },
    };
    let paths = JobPaths {
        demo_cache: cache.to_path_buf(),
        checkpoints: scratch.join(&job.id),
        pretrained: None,
    };
    let start = std::time::Instant::now();
    let rerun = run_job(&job, &paths, &mut |_| {});
    let recomputed = match rerun.error {
        Some(e) => Err(e),
        None => Ok(rerun_of(&rerun.checkpoints, &rerun.curve)),
    };
    Verdict {
        job: format!("{}/{}", r.config.experiment, r.config.id),
        label: label(r),
        committed: rerun_of(&r.checkpoints, &r.curve),
        recomputed,
        seconds: start.elapsed().as_secs_f64(),
    }
}
