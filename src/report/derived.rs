//! The files a results folder derives from its job files (the reports and the
//! comparisons), rebuilt in memory, and which committed ones are not what today's code
//! gives: a table or comparison left from an earlier set of jobs or an earlier format
//! would otherwise pass for a result.

use super::stats::{compare, compare_csv, compare_markdown, Baseline, Metric};
use super::{reports, Spread};
use crate::learn::method::MethodName;
use crate::runner::job::JobResult;
use crate::runner::store::Store;
use std::path::Path;

/// The metrics `dqaas compare` compares unless `--metric` names one.
pub const DEFAULT_METRICS: [Metric; 2] = [Metric::Reward, Metric::Dtw];

/// `compare_<baseline>[_<metric>]`: the file stem `dqaas compare` writes to, from the
/// baseline as given (a method, or point labels joined by `_`) and the `--metric`.
pub fn comparison_stem(baseline: &Baseline, metric: Option<Metric>) -> String {
    let name = match baseline {
        Baseline::Method(m) => m.as_str().to_string(),
        Baseline::Point(labels) => labels.join("_"),
    };
    match metric {
        None => format!("compare_{name}"),
        Some(m) => format!("compare_{name}_{}", m.as_str()),
    }
}

/// The Markdown and CSV of every row of `results` against `baseline` on `metric` (the
/// default metrics when `None`).
pub fn comparison_files(
    results: &[JobResult],
    baseline: &Baseline,
    metric: Option<Metric>,
) -> Result<(String, String), String> {
    let metrics = metric.map_or(DEFAULT_METRICS.to_vec(), |m| vec![m]);
    let comparisons = compare(results, baseline, &metrics)?;
    Ok((compare_markdown(&comparisons), compare_csv(&comparisons)))
}

/// A derived file's name and why it is not what the job files give.
pub type StaleFile = (String, String);

/// Every derived file of the results folder `dir` that is not what today's code gives
/// from its job files, with why: `summary.json`, `summary.csv`, `diagnostics.md`,
/// `table.md` (with either `±`) and each `compare_*.md`/`.csv` pair, whose baseline is
/// read from the CSV's `baseline` column and metric from the file name.
pub fn stale_files(dir: &Path) -> anyhow::Result<Vec<StaleFile>> {
    let derived = Derived::of(dir)?;
    let mut stale = Vec::new();
    for (name, today) in derived.files {
        let why = match (committed(dir, &name), today) {
            (None, Some(_)) => "missing, though the job files give it",
            (Some(_), None) => "the job files give no such file",
            (Some(c), Some(t)) if c != t => "not what the job files give today",
            _ => continue,
        };
        stale.push((name, why.to_string()));
    }
    stale.extend(derived.unreadable);
    Ok(stale)
}

/// Brings the derived files of `dir` to what the job files give today, as a run writes
/// them: each that differs is written (atomically), one they no longer give removed.
/// Returns the names changed, and what [`stale_files`] would still name: the
/// comparisons that cannot be rebuilt, with why.
pub fn rebuild_files(dir: &Path) -> anyhow::Result<(Vec<String>, Vec<StaleFile>)> {
    let derived = Derived::of(dir)?;
    let mut changed = Vec::new();
    for (name, today) in derived.files {
        let path = dir.join(&name);
        match (committed(dir, &name), today) {
            (c, Some(t)) if c.as_deref() != Some(t.as_str()) => {
                crate::fsio::write_atomic(&path, t.as_bytes())?
            }
            (Some(_), None) => std::fs::remove_file(&path)
                .map_err(|e| anyhow::anyhow!("cannot remove {}: {e}", path.display()))?,
            _ => continue,
        }
        changed.push(name);
    }
    Ok((changed, derived.unreadable))
}

/// The text of `dir/name`, if any.
fn committed(dir: &Path, name: &str) -> Option<String> {
    std::fs::read_to_string(dir.join(name)).ok()
}

/// What the job files of a results folder give today.
struct Derived {
    /// Each derived file with today's text (`None`: the job files give no such file).
    files: Vec<(String, Option<String>)>,
    /// The committed comparisons that cannot be rebuilt, with why.
    unreadable: Vec<StaleFile>,
}

impl Derived {
    /// The derived files of `dir`: the reports (`table.md` with the spread its caption
    /// names) and every committed comparison.
    fn of(dir: &Path) -> anyhow::Result<Self> {
        let results = Store {
            dir: dir.to_path_buf(),
        }
        .all()?;
        let spread =
            committed(dir, "table.md").map_or(Spread::StandardError, |t| Spread::of_table(&t));
        let r = reports(&results, dir, spread)?;
        let mut files = vec![
            ("summary.json".to_string(), Some(r.json)),
            ("summary.csv".to_string(), Some(r.csv)),
            ("diagnostics.md".to_string(), r.diagnostics),
            ("table.md".to_string(), Some(r.table)),
        ];
        let mut stems: Vec<String> = std::fs::read_dir(dir)?
            .flatten()
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter_map(|n| Some(n.strip_suffix(".csv")?.to_string()))
            .filter(|n| n.starts_with("compare_"))
            .collect();
        stems.sort();
        let mut unreadable = Vec::new();
        for stem in stems {
            let csv = committed(dir, &format!("{stem}.csv")).unwrap_or_default();
            match rebuild_comparison(&results, &stem, &csv) {
                Ok((md, csv)) => {
                    files.push((format!("{stem}.md"), Some(md)));
                    files.push((format!("{stem}.csv"), Some(csv)));
                }
                Err(e) => unreadable.push((format!("{stem}.csv"), e)),
            }
        }
        Ok(Self { files, unreadable })
    }
}

/// Today's Markdown and CSV of the comparison committed as `<stem>.csv` (text `csv`).
fn rebuild_comparison(
    results: &[JobResult],
    stem: &str,
    csv: &str,
) -> Result<(String, String), String> {
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let column = reader
        .headers()
        .ok()
        .and_then(|h| h.iter().position(|c| c == "baseline"))
        .ok_or("no `baseline` column: not a comparison `dqaas compare` writes")?;
    let name = reader
        .records()
        .flatten()
        .next()
        .and_then(|r| r.get(column).map(str::to_string))
        .ok_or("no comparison row, so no baseline to rebuild it from")?;
    let baseline = if name.contains('=') {
        Baseline::Point(name.split("; ").map(str::to_string).collect())
    } else {
        Baseline::Method(
            MethodName::parse(&name).ok_or(format!("baseline {name:?} is not a method"))?,
        )
    };
    let metric = Metric::ALL
        .into_iter()
        .find(|m| stem.ends_with(&format!("_{}", m.as_str())));
    comparison_files(results, &baseline, metric)
}
