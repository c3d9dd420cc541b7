//! Is a reproduced experiment the committed one? Every committed job file's numbers
//! (checkpoints, curve, status) and the tables its run writes, compared with a fresh run's
//! byte for byte; timings and provenance (wall time, revision, reuse) are left out.

use super::job::JobResult;
use super::store::Store;
use std::collections::BTreeMap;
use std::path::Path;

/// The tables a run writes beside its job files.
pub const TABLES: [&str; 4] = ["table.md", "summary.csv", "summary.json", "diagnostics.md"];

/// What a reproduced experiment shares with its committed folder.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Committed job files.
    pub jobs: usize,
    /// Committed jobs whose numbers the reproduced run gave exactly.
    pub same: usize,
    /// Committed jobs the reproduced run gave other numbers for: `id  label`.
    pub differ: Vec<String>,
    /// Committed jobs the reproduced run did not write.
    pub missing: Vec<String>,
    /// Per committed table file ([`TABLES`]): whether the reproduced one is identical.
    pub tables: Vec<(&'static str, bool)>,
    /// Seconds of job time the committed files record (`wall_s`; a copied job's is its
    /// original's).
    pub job_s: f64,
}

impl Comparison {
    /// Whether everything committed was reproduced exactly.
    pub fn same(&self) -> bool {
        self.same == self.jobs && self.tables.iter().all(|t| t.1)
    }
}

/// A job file's numbers: what the code computes, without timings or provenance.
fn numbers(r: &JobResult) -> serde_json::Value {
    serde_json::json!({
        "config": r.config,
        "status": r.status,
        "error": r.error,
        "checkpoints": r.checkpoints,
        "curve": r.curve,
    })
}

/// The distinct work of the committed experiments `names` under `committed` (identical
/// jobs of several experiments run once in a reproduction, [`super::run`]): how many
/// jobs and the seconds of job time their files record.
pub fn distinct_work(committed: &Path, names: &[String]) -> anyhow::Result<(usize, f64)> {
    let mut seconds: BTreeMap<String, f64> = BTreeMap::new();
    for name in names {
        for r in Store::new(committed, name).all()? {
            seconds.entry(r.config.work()).or_insert(r.wall_s);
        }
    }
    Ok((seconds.len(), seconds.values().sum()))
}

/// Compares the experiment `name` under the committed root `committed` with the same
/// experiment under `reproduced`.
pub fn compare(committed: &Path, reproduced: &Path, name: &str) -> anyhow::Result<Comparison> {
    let (old, new) = (Store::new(committed, name), Store::new(reproduced, name));
    let fresh: BTreeMap<String, JobResult> = match new.all() {
        Ok(all) => all.into_iter().map(|r| (r.config.id.clone(), r)).collect(),
        Err(_) => BTreeMap::new(),
    };
    let mut c = Comparison::default();
    for r in old.all()? {
        c.jobs += 1;
        c.job_s += r.wall_s;
        let label = format!(
            "{}  {} seed {}",
            r.config.id,
            r.config.method.as_str(),
            r.config.seed_index
        );
        match fresh.get(&r.config.id) {
            None => c.missing.push(label),
            Some(f) if numbers(f) == numbers(&r) => c.same += 1,
            Some(_) => c.differ.push(label),
        }
    }
    for table in TABLES {
        let Ok(want) = std::fs::read(old.dir.join(table)) else {
            continue;
        };
        let got = std::fs::read(new.dir.join(table)).ok();
        c.tables
            .push((table, got.as_deref() == Some(want.as_slice())));
    }
    Ok(c)
}
