//! Progress: a bar per running job and an overall one on a terminal, plain log lines
//! otherwise; one line per finished job with its metrics, speed and wall time.

use super::job::{JobConfig, JobResult};
use crate::learn::eval::EvalMetrics;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How far the current run is, for a signal handler (which can reach only statics).
pub struct Tally {
    total: AtomicUsize,
    finished: AtomicUsize,
    skipped: AtomicUsize,
}

/// The tally of this process's run.
pub static TALLY: Tally = Tally {
    total: AtomicUsize::new(0),
    finished: AtomicUsize::new(0),
    skipped: AtomicUsize::new(0),
};

impl Tally {
    /// `(jobs to run, finished so far, skipped as already finished)`.
    pub fn snapshot(&self) -> (usize, usize, usize) {
        (
            self.total.load(Ordering::Relaxed),
            self.finished.load(Ordering::Relaxed),
            self.skipped.load(Ordering::Relaxed),
        )
    }

    /// A run of `total` jobs starts, `skipped` more already finished.
    pub fn start(&self, total: usize, skipped: usize) {
        self.total.store(total, Ordering::Relaxed);
        self.finished.store(0, Ordering::Relaxed);
        self.skipped.store(skipped, Ordering::Relaxed);
    }
}

/// Progress of a whole run.
pub struct Progress {
    multi: Option<MultiProgress>,
    overall: Option<ProgressBar>,
}

/// Progress of one job.
pub struct JobBar {
    label: String,
    bar: Option<ProgressBar>,
}

impl Progress {
    /// Progress for `total` jobs to run (`skipped` already done).
    pub fn new(total: usize, skipped: usize) -> Self {
        if skipped > 0 {
            eprintln!("{skipped} finished jobs skipped (use --fresh to rerun them)");
        }
        if !std::io::stderr().is_terminal() {
            eprintln!("running {total} jobs");
            return Self {
                multi: None,
                overall: None,
            };
        }
        let multi = MultiProgress::new();
        let overall = multi.add(ProgressBar::new(total as u64));
        overall.set_style(
            ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} jobs, {elapsed}")
                .expect("template"),
        );
        overall.set_prefix("all");
        Self {
            multi: Some(multi),
            overall: Some(overall),
        }
    }

    /// A job starts.
    pub fn start(&self, job: &JobConfig) -> JobBar {
        let label = format!("{} {} seed {}", job.id, job.row_label(), job.seed_index);
        let bar = self.multi.as_ref().map(|m| {
            let b = m.add(ProgressBar::new(job.settings.train.target_steps as u64));
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} {msg:>40} {elapsed:>4} [{bar:20}] last checkpoint at {pos}/{len} steps",
                )
                .expect("template"),
            );
            b.set_message(label.clone());
            b.enable_steady_tick(std::time::Duration::from_millis(250));
            b
        });
        if bar.is_none() {
            eprintln!("start  {label}");
        }
        JobBar { label, bar }
    }

    /// A job ends.
    pub fn finish(&self, job: &JobBar, r: &JobResult) {
        let metrics: Vec<String> = r
            .checkpoints
            .iter()
            .map(|c| {
                format!(
                    "@{}: reward {:.2} dtw {} ({} held-out episodes)",
                    c.step,
                    c.reward,
                    c.dtw.map_or("-".into(), |d| format!("{d:.2}")),
                    c.episodes
                )
            })
            .collect();
        let line = match &r.error {
            None => format!(
                "done   {} in {:.1} s, {:.0} target steps/s; {}",
                job.label,
                r.wall_s,
                r.target_steps_per_s.unwrap_or(0.0),
                metrics.join("; ")
            ),
            Some(e) => format!("FAILED {} after {:.1} s: {e}", job.label, r.wall_s),
        };
        match (&self.multi, &job.bar) {
            (Some(m), Some(b)) => {
                b.finish_and_clear();
                m.remove(b);
                m.println(line).ok();
            }
            _ => eprintln!("{line}"),
        }
        if let Some(o) = &self.overall {
            o.inc(1);
        }
        TALLY.finished.fetch_add(1, Ordering::Relaxed);
    }
}

impl JobBar {
    /// The job reached a checkpoint.
    pub fn checkpoint(&self, m: &EvalMetrics) {
        if let Some(b) = &self.bar {
            b.set_position(m.step as u64);
        }
    }
}
