//! Reports: per method (and sweep point), the mean and standard error over seeds of every
//! checkpoint's metrics, as `summary.json`, `summary.csv` and the paper-style `table.md`,
//! and the training diagnostics as `diagnostics.md`.
//! Everything is computed from the job files alone, so `dqaas table` rebuilds the same
//! bytes.

pub mod derived;
pub mod plot;
pub mod stats;

use crate::fsio::write_atomic;
use crate::learn::diagnostics::Diagnostics;
use crate::learn::eval::EvalMetrics;
use crate::learn::eval::EvalStates;
use crate::learn::method::MethodName;
use crate::runner::job::{row_label, JobResult};
use crate::runner::store::Store;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use tabled::builder::Builder;
use tabled::settings::Style;

/// What a table's `±` gives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Spread {
    /// The standard error of the mean (sample standard deviation / sqrt(n)).
    #[default]
    StandardError,
    /// The sample standard deviation over the seeds.
    StandardDeviation,
}

impl Spread {
    /// The spread a `table.md` is written with, read from its caption (the standard
    /// error unless it names the standard deviation).
    pub fn of_table(table: &str) -> Self {
        if table.contains(Self::StandardDeviation.caption()) {
            Self::StandardDeviation
        } else {
            Self::StandardError
        }
    }

    fn caption(self) -> &'static str {
        match self {
            Self::StandardError => {
                "standard error over the n seeds of each row (sample standard deviation / sqrt(n))"
            }
            Self::StandardDeviation => "sample standard deviation over the n seeds of each row",
        }
    }
}

/// Mean, standard error and standard deviation (`summary.json` records the first two).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Standard error; `None` for fewer than two values.
    pub se: Option<f64>,
    /// Sample standard deviation; `None` for fewer than two values.
    #[serde(skip)]
    pub sd: Option<f64>,
    /// Number of values.
    pub n: usize,
    /// 95% confidence interval of the mean (t distribution, `n - 1` degrees of freedom);
    /// `None` for fewer than two values.
    pub ci95: Option<(f64, f64)>,
}

impl Stat {
    /// The statistic of `values` (`None` when empty).
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = (n > 1)
            .then(|| values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64);
        let se = var.map(|var| (var / n as f64).sqrt());
        let ci95 = se.and_then(|se| stats::ci95(mean, se, n));
        let sd = var.map(f64::sqrt);
        Some(Self {
            mean,
            se,
            sd,
            n,
            ci95,
        })
    }

    /// `mean ± standard error`.
    fn cell(&self) -> String {
        self.cell_with(Spread::StandardError)
    }

    /// `mean ± spread`.
    fn cell_with(&self, spread: Spread) -> String {
        let by = match spread {
            Spread::StandardError => self.se,
            Spread::StandardDeviation => self.sd,
        };
        match by {
            Some(e) => format!("{:.2} ± {:.2}", self.mean, e),
            None => format!("{:.2}", self.mean),
        }
    }

    /// The interval, clipped to the values the metric can take (`range`), a bound that
    /// was clipped marked `†` and `clipped` set.
    fn ci_cell(&self, range: (f64, f64), clipped: &std::cell::Cell<bool>) -> String {
        let Some((lo, hi)) = self.ci95 else {
            return "-".into();
        };
        let bound = |x: f64| {
            let c = x.clamp(range.0, range.1);
            if c != x {
                clipped.set(true);
                format!("{c:.2}†")
            } else {
                format!("{c:.2}")
            }
        };
        format!("[{}, {}]", bound(lo), bound(hi))
    }
}

/// One checkpoint of one row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckpointSummary {
    /// Target steps.
    pub step: usize,
    /// Reward (chase: capture rate).
    pub reward: Option<Stat>,
    /// DTW distance to the demonstrations.
    pub dtw: Option<Stat>,
    /// Episode length.
    pub length: Option<Stat>,
    /// Football: goals per episode x 10 (the scale of the paper's football rewards);
    /// absent for other tasks and for jobs that did not record successes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goals: Option<Stat>,
}

/// One row: a method at a sweep point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Method.
    pub method: String,
    /// Sweep point labels.
    pub point: Vec<String>,
    /// Successful seeds.
    pub n: usize,
    /// Failed seeds.
    pub failed: usize,
    /// Per checkpoint.
    pub checkpoints: Vec<CheckpointSummary>,
}

impl Row {
    fn label(&self) -> String {
        row_label(&self.method, &self.point)
    }
}

/// One table row's key (sweep point labels, method) and its job results.
pub type Group<'a> = ((Vec<String>, MethodName), Vec<&'a JobResult>);

/// Job results grouped into table rows: by sweep point (numbers in numeric order), then
/// in the paper's method order.
pub fn groups(results: &[JobResult]) -> Vec<Group<'_>> {
    let mut groups: BTreeMap<_, Vec<&JobResult>> = BTreeMap::new();
    for r in results {
        groups
            .entry((r.config.point.clone(), r.config.method))
            .or_default()
            .push(r);
    }
    let mut out: Vec<_> = groups.into_iter().collect();
    out.sort_by(|((pa, ma), _), ((pb, mb), _)| compare_points(pa, pb).then(ma.cmp(mb)));
    out
}

/// Orders sweep points label by label; `key=value` labels with numeric values compare as
/// numbers, so `loss.sup=5` comes before `loss.sup=10`.
fn compare_points(a: &[String], b: &[String]) -> std::cmp::Ordering {
    for (x, y) in a.iter().zip(b) {
        let (kx, vx) = x.split_once('=').unwrap_or((x, ""));
        let (ky, vy) = y.split_once('=').unwrap_or((y, ""));
        let ord = kx
            .cmp(ky)
            .then_with(|| match (vx.parse::<f64>(), vy.parse::<f64>()) {
                (Ok(p), Ok(q)) => p.total_cmp(&q),
                _ => vx.cmp(vy),
            });
        if ord.is_ne() {
            return ord;
        }
    }
    a.len().cmp(&b.len())
}

/// Every evaluation step found in any of `series`, with each series' metrics there.
pub fn by_step<'a>(series: &[&'a [EvalMetrics]]) -> Vec<(usize, Vec<&'a EvalMetrics>)> {
    let mut steps: Vec<usize> = series
        .iter()
        .flat_map(|s| s.iter().map(|c| c.step))
        .collect();
    steps.sort_unstable();
    steps.dedup();
    steps
        .into_iter()
        .map(|step| {
            (
                step,
                series
                    .iter()
                    .filter_map(|s| s.iter().find(|c| c.step == step))
                    .collect(),
            )
        })
        .collect()
}

/// Aggregates job results into rows, ordered by sweep point then the paper's method order.
pub fn summarise(results: &[JobResult]) -> Vec<Row> {
    groups(results)
        .into_iter()
        .map(|((point, method), rs)| {
            let ok: Vec<&[EvalMetrics]> = rs
                .iter()
                .filter(|r| r.status == "ok")
                .map(|r| r.checkpoints.as_slice())
                .collect();
            let football = rs.iter().all(|r| r.config.settings.task.is_football());
            let checkpoints = by_step(&ok)
                .into_iter()
                .map(|(step, at)| {
                    let reward: Vec<f64> = at.iter().map(|c| c.reward).collect();
                    let dtw: Vec<f64> = at.iter().filter_map(|c| c.dtw).collect();
                    let length: Vec<f64> = at.iter().map(|c| c.length).collect();
                    let goals: Option<Vec<f64>> =
                        at.iter().map(|c| c.success.map(|s| 10.0 * s)).collect();
                    CheckpointSummary {
                        step,
                        reward: Stat::of(&reward),
                        dtw: Stat::of(&dtw),
                        length: Stat::of(&length),
                        goals: goals.filter(|_| football).and_then(|g| Stat::of(&g)),
                    }
                })
                .collect();
            Row {
                method: method.as_str().into(),
                n: ok.len(),
                failed: rs.len() - ok.len(),
                point,
                checkpoints,
            }
        })
        .collect()
}

/// `0` is "pre-trained"; other steps as `0.5M steps` or `20k steps`.
pub fn step_label(step: usize) -> String {
    match step {
        0 => "pre-trained".into(),
        s if s >= 100_000 => format!("{}M steps", trim(s as f64 / 1e6)),
        s if s >= 1000 => format!("{}k steps", trim(s as f64 / 1e3)),
        s => format!("{s} steps"),
    }
}

fn trim(x: f64) -> String {
    let s = format!("{x:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Row `r`'s statistic of the column `col` at checkpoint `step`.
fn stat_at(r: &Row, step: usize, col: &str) -> Option<Stat> {
    r.checkpoints
        .iter()
        .find(|c| c.step == step)
        .and_then(|c| match col {
            "DTW distance" => c.dtw,
            "Goals x 10" => c.goals,
            _ => c.reward,
        })
}

/// A Markdown table of `rows` with a column per `(name, lower is better)` of `columns`
/// and checkpoint of `steps`, each cell written by `cell` (`-` where a row has none).
fn grid(rows: &[Row], columns: &[(&str, bool)], steps: &[usize], cell: &CellFn) -> String {
    let mut b = Builder::default();
    let mut header = vec!["Method".to_string(), "n".to_string()];
    for (name, _) in columns {
        for &s in steps {
            header.push(format!("{name} ({})", step_label(s)));
        }
    }
    b.push_record(header);
    for r in rows {
        let mut rec = vec![
            r.label(),
            if r.failed > 0 {
                format!("{} ({} failed)", r.n, r.failed)
            } else {
                r.n.to_string()
            },
        ];
        for &col in columns {
            for &s in steps {
                rec.push(stat_at(r, s, col.0).map_or("-".into(), |st| cell(st, s, col)));
            }
        }
        b.push_record(rec);
    }
    let mut t = b.build();
    t.with(Style::markdown());
    t.to_string()
}

/// The note under a table with an interval clipped at the values its metric can take.
fn clipped_note(what: &Measured, has_goals: bool) -> String {
    format!(
        "\n† An interval clipped at the values the metric can take: {}{}DTW >= 0.\n",
        match what.reward_range {
            (lo, hi) if hi.is_finite() => format!("a {} lies in [{lo}, {hi}]; ", what.reward),
            _ => String::new(),
        },
        if has_goals {
            "goals x 10 in [0, 10]; "
        } else {
            ""
        }
    )
}

/// The Markdown table: Reward and DTW-distance columns per checkpoint, `mean ± spread`,
/// the best of each column in bold (highest reward, lowest DTW distance), n per row; a
/// caption saying what ± means; then the same columns as 95% confidence intervals.
pub fn markdown_table(rows: &[Row], what: &Measured, spread: Spread) -> String {
    let mut steps: Vec<usize> = rows
        .iter()
        .flat_map(|r| r.checkpoints.iter().map(|c| c.step))
        .collect();
    steps.sort_unstable();
    steps.dedup();
    // (column, whether lower is better): reward, DTW, and football's goals x 10.
    let has_goals = rows
        .iter()
        .any(|r| r.checkpoints.iter().any(|c| c.goals.is_some()));
    let mut columns = vec![("Reward", false), ("DTW distance", true)];
    if has_goals {
        columns.insert(1, ("Goals x 10", false));
    }
    let best = |step: usize, col: &str, lower: bool| -> Option<f64> {
        let vals = rows
            .iter()
            .filter_map(|r| stat_at(r, step, col))
            .map(|s| s.mean);
        if lower {
            vals.reduce(f64::min)
        } else {
            vals.reduce(f64::max)
        }
    };
    let table = |cell: &CellFn| grid(rows, &columns, &steps, cell);
    let paper = table(&|st, s, (col, lower)| {
        if Some(st.mean) == best(s, col, lower) {
            format!("**{}**", st.cell_with(spread))
        } else {
            st.cell_with(spread)
        }
    });
    let clipped = std::cell::Cell::new(false);
    let intervals = table(&|st, _, (col, _)| {
        let range = match col {
            "DTW distance" => (0.0, f64::INFINITY),
            "Goals x 10" => (0.0, 10.0),
            _ => what.reward_range,
        };
        st.ci_cell(range, &clipped)
    });
    let note = if clipped.get() {
        clipped_note(what, has_goals)
    } else {
        String::new()
    };
    let goals = if has_goals {
        " Goals x 10: goals per episode times 10, the scale the paper's football rewards \
         are on (10 per goal, never negative); the reward column is our return (11 per \
         goal with its shot, -1 per lost ball, +1 per missed shot)."
    } else {
        ""
    };
    format!(
        "{paper}\n\nReward: the {} of the {} learners on {} held-out initial state{} per \
         seed{}; DTW distance: to the demonstration from the same state (lower is closer).{goals} \
         Mean ± {}; the best mean of each column in bold (the lowest for DTW). 95% confidence \
         intervals of the means (t distribution, n - 1 degrees of freedom):\n\n{intervals}\n{note}",
        what.reward,
        what.acting,
        what.episodes,
        if what.episodes == "1" { "" } else { "s" },
        what.states,
        spread.caption()
    )
}

/// How [`markdown_table`] writes one cell: the statistic, the checkpoint, and the column
/// (its title, whether lower is better).
type CellFn<'a> = dyn Fn(Stat, usize, (&str, bool)) -> String + 'a;

/// What a table's numbers measure, for its caption.
#[derive(Clone, Debug, PartialEq)]
pub struct Measured {
    /// What the reward is (the task's, e.g. `capture rate`).
    pub reward: String,
    /// Held-out initial states each evaluation plays (a range if jobs differ).
    pub episodes: String,
    /// How the learners act in evaluation (`greedy`, `epsilon-greedy (0.1)`, each state
    /// played once or `k` times).
    pub acting: String,
    /// The values the reward can take (a share: `[0, 1]`).
    pub reward_range: (f64, f64),
    /// Where the states come from, when not the target test states alone (` (...)`).
    pub states: String,
}

impl Measured {
    /// What the job results `results` measure.
    pub fn of(results: &[JobResult]) -> Self {
        let mut kinds: Vec<&str> = results
            .iter()
            .map(|r| r.config.settings.task.kind.info().reward)
            .collect();
        kinds.dedup();
        // States, not episodes: each state is played `eval.repeats` times.
        let counts: Vec<usize> = results
            .iter()
            .flat_map(|r| {
                let k = r.config.settings.eval.repeats.max(1);
                r.checkpoints.iter().map(move |c| c.episodes / k)
            })
            .collect();
        let (lo, hi) = (counts.iter().min(), counts.iter().max());
        let share = results
            .iter()
            .all(|r| r.config.settings.task.kind.info().reward.ends_with("rate"));
        let eval = results
            .first()
            .map(|r| r.config.settings.eval)
            .unwrap_or_default();
        let acting = match (eval.epsilon, eval.repeats) {
            (0.0, 1) => "greedy".to_string(),
            (0.0, k) => format!("greedy ({k} episodes per state)"),
            (e, 1) => format!("epsilon-greedy ({e})"),
            (e, k) => format!("epsilon-greedy ({e}, {k} episodes per state)"),
        };
        let states = match (eval.states, eval.mirror) {
            (EvalStates::TargetTest, false) => String::new(),
            (EvalStates::TargetTest, true) => {
                " (the target test states and their mirror images, y -> -y)".into()
            }
            (EvalStates::HeldOut, false) => {
                " (the target test states and the pre-training test split's)".into()
            }
            (EvalStates::HeldOut, true) => " (the target test states and the pre-training \
                                            test split's, and their mirror images, y -> -y)"
                .into(),
        };
        Self {
            states,
            acting,
            reward_range: if share {
                (0.0, 1.0)
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            },
            reward: kinds.join(" / "),
            episodes: match (lo, hi) {
                (Some(l), Some(h)) if l == h => l.to_string(),
                (Some(l), Some(h)) => format!("{l}-{h}"),
                _ => "no".into(),
            },
        }
    }
}

/// `summary.csv`: one line per row and checkpoint.
pub fn csv(rows: &[Row]) -> String {
    let mut out = String::from(
        "method,point,n,failed,step,reward_mean,reward_se,dtw_mean,dtw_se,length_mean,reward_ci_low,reward_ci_high,dtw_ci_low,dtw_ci_high\n",
    );
    let f = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
    for r in rows {
        for c in &r.checkpoints {
            out.push_str(&format!(
                "{},\"{}\",{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.method,
                r.point.join("; "),
                r.n,
                r.failed,
                c.step,
                f(c.reward.map(|s| s.mean)),
                f(c.reward.and_then(|s| s.se)),
                f(c.dtw.map(|s| s.mean)),
                f(c.dtw.and_then(|s| s.se)),
                f(c.length.map(|s| s.mean)),
                f(c.reward.and_then(|s| s.ci95).map(|c| c.0)),
                f(c.reward.and_then(|s| s.ci95).map(|c| c.1)),
                f(c.dtw.and_then(|s| s.ci95).map(|c| c.0)),
                f(c.dtw.and_then(|s| s.ci95).map(|c| c.1)),
            ));
        }
    }
    out
}

/// The training diagnostics of `r` over the updates after checkpoint `prev` up to
/// checkpoint `step` (pre-training for step 0): its evaluations' diagnostics in that
/// interval (curve points included), weighted by their updates.
fn interval_diagnostics(r: &JobResult, prev: Option<usize>, step: usize) -> Option<Diagnostics> {
    let inside = |s: usize| match prev {
        Some(p) => p < s && s <= step,
        None => s == step,
    };
    let evals = if r.curve.is_empty() {
        &r.checkpoints
    } else {
        &r.curve
    };
    let d: Vec<&Diagnostics> = evals
        .iter()
        .filter(|c| inside(c.step))
        .filter_map(|c| c.diagnostics.as_ref())
        .collect();
    let weighted = |f: &dyn Fn(&Diagnostics) -> Option<f64>| {
        let (sum, w) = d
            .iter()
            .filter_map(|d| f(d).map(|v| (v * d.updates as f64, d.updates as f64)))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        (w > 0.0).then(|| sum / w)
    };
    let updates: u64 = d.iter().map(|d| d.updates).sum();
    (updates > 0).then(|| Diagnostics {
        updates,
        td_outside: weighted(&|d| Some(d.td_outside)).unwrap_or_default(),
        q_gap: weighted(&|d| Some(d.q_gap)).unwrap_or_default(),
        label_agreement: weighted(&|d| d.label_agreement),
    })
}

/// The DQN family's training diagnostics per row and checkpoint (`None` when no job
/// recorded any): the evaluation episodes' length beside the share of TD targets outside
/// `[-1, 1]`, the best-to-second Q gap and the labels' agreement with the greedy action
/// over the updates since the previous checkpoint, each mean ± s.e. over the seeds that
/// recorded them.
pub fn diagnostics_table(results: &[JobResult]) -> Option<String> {
    let mut b = Builder::default();
    b.push_record([
        "Method",
        "n",
        "Checkpoint",
        "Episode length",
        "TD targets outside [-1, 1]",
        "Q gap (best - second)",
        "Label agreement",
    ]);
    let mut any = false;
    for ((point, method), rs) in groups(results) {
        let ok: Vec<&JobResult> = rs.into_iter().filter(|r| r.status == "ok").collect();
        let mut steps: Vec<usize> = ok
            .iter()
            .flat_map(|r| r.checkpoints.iter().map(|c| c.step))
            .collect();
        steps.sort_unstable();
        steps.dedup();
        for (k, &step) in steps.iter().enumerate() {
            let prev = k.checked_sub(1).map(|i| steps[i]);
            let seeds: Vec<(f64, Diagnostics)> = ok
                .iter()
                .filter_map(|r| {
                    let length = r.checkpoints.iter().find(|c| c.step == step)?.length;
                    Some((length, interval_diagnostics(r, prev, step)?))
                })
                .collect();
            if seeds.is_empty() {
                continue;
            }
            any = true;
            let cell = |v: Vec<f64>| Stat::of(&v).map_or("-".into(), |s| s.cell());
            b.push_record([
                row_label(method.as_str(), &point),
                seeds.len().to_string(),
                step_label(step),
                cell(seeds.iter().map(|s| s.0).collect()),
                cell(seeds.iter().map(|s| s.1.td_outside).collect()),
                cell(seeds.iter().map(|s| s.1.q_gap).collect()),
                cell(seeds.iter().filter_map(|s| s.1.label_agreement).collect()),
            ]);
        }
    }
    let mut t = b.build();
    t.with(Style::markdown());
    any.then(|| {
        format!(
            "{t}\n\nEpisode length: of the greedy evaluation episodes at the checkpoint. The \
             other columns cover the updates since the previous checkpoint (pre-training for \
             the pre-trained row), every evaluation between them weighted by its updates: \
             the share of TD targets outside [-1, 1] (the range of a chase return), the mean \
             gap between the best and second Q-value of the sampled rows, and the share of \
             labelled rows whose greedy action is the label (`-`: no labels). Mean ± \
             standard error over the n seeds that recorded them (the DQN family does).\n"
        )
    })
}

/// The results with every checkpoint's metrics on the target test states alone, when
/// their evaluations played more states ([`EvalMetrics::target_test`]).
fn target_test_only(results: &[JobResult]) -> Option<Vec<JobResult>> {
    let has = |r: &JobResult| r.checkpoints.iter().any(|c| c.target_test.is_some());
    results.iter().any(has).then(|| {
        results
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.config.settings.eval = crate::learn::eval::EvalConfig {
                    states: EvalStates::TargetTest,
                    mirror: false,
                    ..r.config.settings.eval
                };
                for c in &mut r.checkpoints {
                    if let Some(t) = c.target_test.take() {
                        *c = *t;
                    }
                }
                r
            })
            .collect()
    })
}

/// A results folder's reports, as [`write_reports`] writes them.
pub struct Reports {
    /// `summary.json`.
    pub json: String,
    /// `summary.csv`.
    pub csv: String,
    /// `table.md`.
    pub table: String,
    /// `diagnostics.md`, when jobs recorded training diagnostics.
    pub diagnostics: Option<String>,
}

/// The reports of the jobs `results` of the folder `dir` (named in the failed-jobs note),
/// the table's `±` being `spread`.
pub fn reports(results: &[JobResult], dir: &Path, spread: Spread) -> anyhow::Result<Reports> {
    let rows = summarise(results);
    let failed: Vec<&JobResult> = results.iter().filter(|r| r.status != "ok").collect();
    let mut table = if failed.len() == results.len() && !results.is_empty() {
        format!(
            "No job of {} succeeded: there is no table.\n",
            dir.display()
        )
    } else {
        markdown_table(&rows, &Measured::of(results), spread)
    };
    if !failed.is_empty() {
        table.push_str(&format!(
            "\nFailed jobs (left out of the table; `dqaas status {}` lists them, a rerun retries them):\n\n",
            dir.display()
        ));
        for r in &failed {
            let why = r.error.as_deref().unwrap_or("no error recorded");
            let first = why.lines().next().unwrap_or_default();
            table.push_str(&format!(
                "- {} {} seed {}: {first}\n",
                r.config.id,
                r.config.row_label(),
                r.config.seed_index
            ));
        }
    }
    if let Some(only) = target_test_only(results) {
        table.push_str(&format!(
            "\nThe target test states alone (the paper's protocol):\n\n{}",
            markdown_table(&summarise(&only), &Measured::of(&only), spread)
        ));
    }
    Ok(Reports {
        json: serde_json::to_string_pretty(&rows)? + "\n",
        csv: csv(&rows),
        table,
        diagnostics: diagnostics_table(results),
    })
}

/// Writes `summary.json`, `summary.csv`, `table.md` (`±` being `spread`) and, when jobs
/// recorded training diagnostics, `diagnostics.md` of a store; returns the table.
pub fn write_reports(store: &Store, spread: Spread) -> anyhow::Result<String> {
    let r = reports(&store.all()?, &store.dir, spread)?;
    write_atomic(&store.dir.join("summary.json"), r.json.as_bytes())?;
    write_atomic(&store.dir.join("summary.csv"), r.csv.as_bytes())?;
    write_atomic(&store.dir.join("table.md"), r.table.as_bytes())?;
    let diagnostics = store.dir.join("diagnostics.md");
    match r.diagnostics {
        Some(d) => write_atomic(&diagnostics, d.as_bytes())?,
        None => match std::fs::remove_file(&diagnostics) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e.into()),
            _ => {}
        },
    }
    Ok(r.table)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_error_is_sample_sd_over_sqrt_n() {
        let s = Stat::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        let sd = (5.0f64 / 3.0).sqrt();
        assert!((s.se.unwrap() - sd / 2.0).abs() < 1e-12);
        assert!((s.sd.unwrap() - sd).abs() < 1e-12);
        assert_eq!(s.cell_with(Spread::StandardError), "2.50 ± 0.65");
        assert_eq!(s.cell_with(Spread::StandardDeviation), "2.50 ± 1.29");
        assert_eq!(Stat::of(&[7.0]).unwrap().se, None);
        assert_eq!(
            Stat::of(&[7.0])
                .unwrap()
                .cell_with(Spread::StandardDeviation),
            "7.00"
        );
        assert_eq!(step_label(500_000), "0.5M steps");
        assert_eq!(step_label(20_000), "20k steps");
    }

    #[test]
    fn sweep_points_sort_numerically() {
        let p = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert!(compare_points(&p(&["loss.sup=5.0"]), &p(&["loss.sup=10.0"])).is_lt());
        assert!(compare_points(
            &p(&["loss.l2=0.0", "loss.sup=10.0"]),
            &p(&["loss.l2=0.00001", "loss.sup=0.0"])
        )
        .is_lt());
    }
}
