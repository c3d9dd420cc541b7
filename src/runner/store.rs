//! The results directory of an experiment:
//!
//! ```text
//! <out>/<experiment>/jobs/<id>.json         one per job, written atomically
//! <out>/<experiment>/configs/<id>.json      jobs asked for and not finished yet
//! <out>/<experiment>/checkpoints/<id>/      networks per checkpoint (burnpack)
//! <out>/<experiment>/stale/                 job files of other settings, set aside by a run
//! <out>/<experiment>/summary.json|.csv      aggregated over seeds
//! <out>/<experiment>/table.md               the paper-style table
//! <out>/cache/demos/<hash>.dqd              generated demonstrations
//! ```

use super::job::{JobConfig, JobResult};
use crate::fsio::write_atomic;
use std::path::{Path, PathBuf};

/// An experiment's results directory.
#[derive(Clone, Debug)]
pub struct Store {
    /// `<out>/<experiment>`.
    pub dir: PathBuf,
}

impl Store {
    /// The store of `experiment` under `out`.
    pub fn new(out: &Path, experiment: &str) -> Self {
        Self {
            dir: out.join(experiment),
        }
    }

    /// Path of a job's result file.
    pub fn job_file(&self, id: &str) -> PathBuf {
        self.dir.join("jobs").join(format!("{id}.json"))
    }

    /// Path of the config of a job that is asked for and has not finished yet.
    pub fn config_file(&self, id: &str) -> PathBuf {
        self.dir.join("configs").join(format!("{id}.json"))
    }

    /// Writes a job's config (as `dqaas plan --json` prints it) before it runs, so
    /// `dqaas status` and a cluster's tasks find it; [`Store::finish_config`] removes it
    /// once the job has succeeded.
    pub fn save_config(&self, job: &JobConfig) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(job).expect("a config serialises");
        write_atomic(&self.config_file(&job.id), format!("{text}\n").as_bytes())
    }

    /// Removes the config of a job that has succeeded (nothing to do when it is gone).
    pub fn finish_config(&self, id: &str) -> std::io::Result<()> {
        match std::fs::remove_file(self.config_file(id)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }

    /// Directory of a job's network checkpoints.
    pub fn checkpoint_dir(&self, id: &str) -> PathBuf {
        self.dir.join("checkpoints").join(id)
    }

    /// A finished (successful) result of job `id`, if there is one.
    pub fn finished(&self, id: &str) -> Option<JobResult> {
        self.result(id).filter(|r| r.status == "ok")
    }

    /// The result of job `id`, successful or failed, if there is a readable one.
    pub fn result(&self, id: &str) -> Option<JobResult> {
        let text = std::fs::read_to_string(self.job_file(id)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Saves a job's result atomically.
    pub fn save(&self, r: &JobResult) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(r).expect("a result serialises");
        write_atomic(&self.job_file(&r.config.id), format!("{text}\n").as_bytes())
    }

    /// Moves the job files whose id `stale` picks, with their checkpoints and configs,
    /// into `stale/` (replacing what an earlier move left there); returns how many.
    pub fn set_aside(&self, stale: impl Fn(&str) -> bool) -> anyhow::Result<usize> {
        let Ok(entries) = std::fs::read_dir(self.dir.join("jobs")) else {
            return Ok(0);
        };
        let ids: Vec<String> = entries
            .flatten()
            .filter_map(|e| {
                let path = e.path();
                let id = path.file_stem()?.to_str()?.to_string();
                (path.extension()? == "json" && stale(&id)).then_some(id)
            })
            .collect();
        let aside = self.dir.join("stale");
        for id in &ids {
            for (from, to) in [
                (
                    self.job_file(id),
                    aside.join("jobs").join(format!("{id}.json")),
                ),
                (
                    self.config_file(id),
                    aside.join("configs").join(format!("{id}.json")),
                ),
                (self.checkpoint_dir(id), aside.join("checkpoints").join(id)),
            ] {
                if !from.exists() {
                    continue;
                }
                let parent = to.parent().expect("a path under stale/");
                std::fs::create_dir_all(parent)
                    .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", parent.display()))?;
                if to.is_dir() {
                    std::fs::remove_dir_all(&to).ok();
                }
                std::fs::rename(&from, &to).map_err(|e| {
                    anyhow::anyhow!("cannot move {} to {}: {e}", from.display(), to.display())
                })?;
            }
        }
        Ok(ids.len())
    }

    /// Every job result in the directory, by seed index and then id: a table's means
    /// then add the same seeds in the same order in every experiment that holds them.
    pub fn all(&self) -> anyhow::Result<Vec<JobResult>> {
        let dir = self.dir.join("jobs");
        let mut out = Vec::new();
        let entries = std::fs::read_dir(&dir).map_err(|e| {
            anyhow::anyhow!(
                "{}: {e}; expected a results directory written by `dqaas run`",
                dir.display()
            )
        })?;
        for entry in entries {
            let path = entry?.path();
            if path.extension().is_some_and(|e| e == "json") {
                let text = std::fs::read_to_string(&path)?;
                let r: JobResult = serde_json::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("{}: not a job result: {e}", path.display()))?;
                out.push(r);
            }
        }
        out.sort_by(|a, b| {
            (a.config.seed_index, &a.config.id).cmp(&(b.config.seed_index, &b.config.id))
        });
        Ok(out)
    }
}
