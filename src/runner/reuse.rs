//! Reusing finished jobs across experiments. An ablation's default point often is a job
//! another experiment has already run (the same method, seed and settings under another
//! experiment name or sweep label); runs are deterministic, so its result is copied rather
//! than recomputed, with `reused_from` naming the original.

use super::job::{JobConfig, JobResult};
use super::store::Store;
use std::collections::BTreeMap;
use std::path::Path;

/// Finished results under `out` (every experiment's `jobs/`), by [`JobConfig::work`].
/// Only jobs the current code would give the same id count, so a job file of an older
/// numerics version is never reused.
fn finished_work(out: &Path) -> BTreeMap<String, JobResult> {
    let mut found = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(out) else {
        return found;
    };
    let mut dirs: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    dirs.sort();
    for dir in dirs {
        let Some(name) = dir.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Ok(results) = Store::new(out, name).all() else {
            continue;
        };
        for r in results {
            if r.status == "ok" && r.reused_from.is_none() && r.config.current() {
                found.entry(r.config.work()).or_insert(r);
            }
        }
    }
    found
}

/// Copies, for each of `jobs` without a finished result of its own, the finished result
/// of an identical job of another experiment (or sweep point) under `out`, with its
/// network checkpoints. Returns how many were reused; with none to reuse, reads nothing
/// more than the results directories.
pub fn reuse_finished(jobs: &[JobConfig], out: &Path) -> anyhow::Result<usize> {
    let missing: Vec<&JobConfig> = jobs
        .iter()
        .filter(|j| Store::new(out, &j.experiment).finished(&j.id).is_none())
        .collect();
    if missing.is_empty() {
        return Ok(0);
    }
    let found = finished_work(out);
    let mut reused = 0;
    let mut sources = std::collections::BTreeSet::new();
    for j in missing {
        let Some(original) = found.get(&j.work()) else {
            continue;
        };
        let from = Store::new(out, &original.config.experiment);
        let to = Store::new(out, &j.experiment);
        copy_dir(
            &from.checkpoint_dir(&original.config.id),
            &to.checkpoint_dir(&j.id),
        )?;
        let mut r = original.clone();
        r.reused_from = Some(format!(
            "{}/{}",
            original.config.experiment, original.config.id
        ));
        r.config = j.clone();
        to.save(&r)?;
        to.finish_config(&j.id)?;
        sources.insert(from.dir.display().to_string());
        reused += 1;
    }
    if reused > 0 {
        let from: Vec<String> = sources.into_iter().collect();
        eprintln!(
            "{reused} jobs copied from identical finished jobs of {} (same method, seed and settings; `reused_from` in their job files)",
            from.join(", ")
        );
    }
    Ok(reused)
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
