//! The pre-trainings that jobs share ([`JobConfig::shared_pretraining`]), cached under
//! `<out>/cache/pretrained/<name>/` by the first job that computes one. A pre-training the
//! seeds share (`train.pretraining = "shared"`) stays for later runs (more seeds, a rerun);
//! one only a twin method reads is removed once every job of the run that reads it has
//! finished, since nothing else would.

use super::job::JobConfig;
use super::store::Store;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The folder of the cached pre-trainings of runs writing to `out`.
pub fn cache_dir(out: &Path) -> PathBuf {
    out.join("cache").join("pretrained")
}

/// Removes from `out`'s cache the pre-trainings that only twins of `jobs` share, where
/// every job reading it has a successful result in `out`; one a job still needs (failed,
/// unfinished) stays for its rerun.
pub fn forget_finished_twins(jobs: &[JobConfig], out: &Path) {
    let cache = cache_dir(out);
    let mut done: BTreeMap<String, bool> = BTreeMap::new();
    for j in jobs.iter().filter(|j| !j.shares_seeds_pretraining()) {
        if let Some(name) = j.shared_pretraining() {
            let finished = Store::new(out, &j.experiment).finished(&j.id).is_some();
            *done.entry(name).or_insert(true) &= finished;
        }
    }
    for (name, _) in done.into_iter().filter(|(_, done)| *done) {
        // Absent when a copy or an earlier result made computing it unnecessary.
        let _ = std::fs::remove_dir_all(cache.join(name));
    }
}

/// Removes the cached pre-trainings of `jobs` from `out`'s cache (`--fresh`: every job
/// computes again what it runs).
pub fn forget(jobs: &[JobConfig], out: &Path) {
    let cache = cache_dir(out);
    for name in jobs.iter().filter_map(JobConfig::shared_pretraining) {
        let _ = std::fs::remove_dir_all(cache.join(name));
    }
}
