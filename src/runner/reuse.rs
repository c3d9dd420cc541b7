//! Reusing finished jobs across experiments. An ablation's default point often is a job
//! another experiment has already run (the same method, seed and settings under another
//! experiment name or sweep label); runs are deterministic, so its result is copied rather
//! than recomputed, with `reused_from` naming the original.

use super::job::{JobConfig, JobResult};
use super::store::Store;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Finds and copies identical finished jobs under a results root; reads the root's job
/// files once, at the first job that asks.
pub struct Reuse {
    out: PathBuf,
    found: Option<BTreeMap<String, (JobResult, Store)>>,
    sources: BTreeSet<String>,
    /// Jobs copied so far.
    pub reused: usize,
}

impl Reuse {
    /// Reuse from the experiments under `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            out: out.to_path_buf(),
            found: None,
            sources: BTreeSet::new(),
            reused: 0,
        }
    }

    /// Copies to `job`'s store the finished result of an identical job of another
    /// experiment or sweep point (with its network checkpoints, where the original kept
    /// them); true when it did. Call it only for a job without a result of its own that
    /// nothing is running.
    pub fn try_job(&mut self, job: &JobConfig) -> anyhow::Result<bool> {
        let out = &self.out;
        let found = self.found.get_or_insert_with(|| finished_work(out));
        let Some((original, from)) = found.get(&job.work()) else {
            return Ok(false);
        };
        let to = Store::new(out, &job.experiment);
        copy_dir(
            &from.checkpoint_dir(&original.config.id),
            &to.checkpoint_dir(&job.id),
        )?;
        let mut r = original.clone();
        r.reused_from = Some(format!(
            "{}/{}",
            original.config.experiment, original.config.id
        ));
        r.config = job.clone();
        to.save(&r)?;
        to.finish_config(&job.id)?;
        self.sources.insert(from.dir.display().to_string());
        self.reused += 1;
        Ok(true)
    }

    /// Says on stderr how many jobs were copied and from where (nothing when none).
    pub fn report(&self) {
        if self.reused > 0 {
            let from: Vec<&str> = self.sources.iter().map(|s| s.as_str()).collect();
            eprintln!(
                "{} jobs copied from identical finished jobs of {} (same method, seed and settings; `reused_from` in their job files)",
                self.reused,
                from.join(", ")
            );
        }
    }
}

/// Finished results under `out` (every experiment's `jobs/`, then the job files a run set
/// aside in its `stale/`), by [`JobConfig::work`], with the store that holds each. Only
/// jobs the current code would give the same id count, so a job file of an older numerics
/// version is never reused; an experiment whose job files cannot all be read is not a
/// source.
fn finished_work(out: &Path) -> BTreeMap<String, (JobResult, Store)> {
    let mut found = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(out) else {
        return found;
    };
    let mut dirs: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    dirs.sort();
    let names: Vec<String> = dirs
        .iter()
        .filter_map(|d| d.file_name().and_then(|n| n.to_str()).map(String::from))
        .collect();
    let stale = names.iter().map(|n| format!("{n}/stale"));
    for name in names.clone().into_iter().chain(stale) {
        let store = Store::new(out, &name);
        let Ok(results) = store.all() else {
            continue;
        };
        for r in results {
            if r.status == "ok" && r.reused_from.is_none() && r.config.current() {
                found
                    .entry(r.config.work())
                    .or_insert_with(|| (r, store.clone()));
            }
        }
    }
    found
}

/// Copies the files of `from` (when it exists) into `to`.
fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    let Ok(entries) = std::fs::read_dir(from) else {
        return Ok(());
    };
    std::fs::create_dir_all(to)?;
    for e in entries.flatten() {
        if e.file_type()?.is_file() {
            std::fs::copy(e.path(), to.join(e.file_name()))?;
        }
    }
    Ok(())
}
