//! Statistics that say what is real with a handful of seeds: the 95% confidence interval
//! of a mean (t distribution), and paired comparisons of every method against a baseline:
//! the difference by seed, a paired t-test and an exact sign-flip permutation test, with
//! Holm's step-down correction across the methods compared.
//!
//! Runs are paired by seed index: every method of seed `i` starts from the same networks
//! and exploration noise, so the difference of two methods on seed `i` removes the
//! seed's own luck.

use super::{groups, row_label, step_label};
use crate::learn::eval::EvalMetrics;
use crate::learn::method::MethodName;
use crate::runner::job::JobResult;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;
use tabled::builder::Builder;
use tabled::settings::Style;

/// Most pairs the sign-flip test enumerates (`2^20` sign vectors); it is not computed for
/// more.
pub const MAX_SIGN_FLIP_PAIRS: usize = 20;

/// The Student t distribution with `df` degrees of freedom.
fn student(df: usize) -> StudentsT {
    StudentsT::new(0.0, 1.0, df as f64).expect("df >= 1 is a valid t distribution")
}

/// The 95% confidence interval `mean ± t(0.975, n - 1) se` of a mean of `n >= 2` values
/// with standard error `se`; `None` for fewer than two values.
pub fn ci95(mean: f64, se: f64, n: usize) -> Option<(f64, f64)> {
    (n >= 2).then(|| {
        let half = student(n - 1).inverse_cdf(0.975) * se;
        (mean - half, mean + half)
    })
}

/// A paired t-test of differences against zero.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TTest {
    /// Mean difference.
    pub mean: f64,
    /// Standard error of the mean difference.
    pub se: f64,
    /// The t statistic `mean / se`; `None` when `se` is 0 (t is infinite or undefined),
    /// or only rounding noise (below `1e-12` times the largest difference).
    pub t: Option<f64>,
    /// Two-sided p-value, `n - 1` degrees of freedom; `None` when the differences have no
    /// spread (`t` is `None`): a p-value from zero variance says nothing at a handful of
    /// seeds (the sign-flip test still answers).
    pub p: Option<f64>,
    /// The 95% confidence interval of the mean difference.
    pub ci95: (f64, f64),
    /// The smallest true mean difference these seeds would detect with 80% power in a
    /// two-sided test at 5%, at the spread observed: `(t(0.975) + t(0.80)) se`, `n - 1`
    /// degrees of freedom.
    pub detectable: f64,
}

/// The paired t-test of `diffs` (method minus baseline, one per seed); `None` for fewer
/// than two differences.
pub fn paired_t(diffs: &[f64]) -> Option<TTest> {
    let n = diffs.len();
    if n < 2 {
        return None;
    }
    let mean = diffs.iter().sum::<f64>() / n as f64;
    let var = diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let se = (var / n as f64).sqrt();
    let ci95 = ci95(mean, se, n).expect("n >= 2");
    let t = student(n - 1);
    let detectable = (t.inverse_cdf(0.975) + t.inverse_cdf(0.80)) * se;
    // Equal differences computed from different numbers (0.7 - 0.6, 0.3 - 0.2) differ in
    // their last bits: that spread is not evidence.
    let largest = diffs.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    if se <= 1e-12 * largest || se == 0.0 {
        return Some(TTest {
            mean,
            se,
            t: None,
            p: None,
            ci95,
            detectable,
        });
    }
    let t = mean / se;
    let p = (2.0 * student(n - 1).cdf(-t.abs())).min(1.0);
    Some(TTest {
        mean,
        se,
        t: Some(t),
        p: Some(p),
        detectable,
        ci95,
    })
}

/// The exact two-sided sign-flip permutation test of paired differences: under the null
/// hypothesis each difference is as likely to have either sign, so the p-value is the
/// share of the `2^n` sign vectors whose mean difference is at least as far from zero as
/// the observed one. `None` without differences or with more than
/// [`MAX_SIGN_FLIP_PAIRS`].
pub fn sign_flip_p(diffs: &[f64]) -> Option<f64> {
    let n = diffs.len();
    if n == 0 || n > MAX_SIGN_FLIP_PAIRS {
        return None;
    }
    let observed = diffs.iter().sum::<f64>().abs();
    // Sums of the same numbers in another order may differ in the last bits.
    let tolerance = 1e-9 * diffs.iter().map(|d| d.abs()).sum::<f64>();
    let mut extreme = 0u64;
    for signs in 0u64..(1 << n) {
        let s: f64 = diffs
            .iter()
            .enumerate()
            .map(|(i, d)| if signs >> i & 1 == 1 { -d } else { *d })
            .sum();
        if s.abs() >= observed - tolerance {
            extreme += 1;
        }
    }
    Some(extreme as f64 / (1u64 << n) as f64)
}

/// Holm's step-down adjusted p-values, in the order given: with `p` sorted ascending,
/// the `i`-th (from 0) becomes `max over j <= i of min(1, (m - j) p_j)`, so the
/// adjusted values are monotone in the raw ones.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// A metric of the evaluations that can be compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// Reward (chase: capture rate); higher is better.
    Reward,
    /// DTW distance to the demonstrations; lower is better.
    Dtw,
    /// Episode length.
    Length,
}

impl Metric {
    /// Every metric, in table order.
    pub const ALL: [Metric; 3] = [Metric::Reward, Metric::Dtw, Metric::Length];

    /// The name used on the command line and in CSV files.
    pub fn as_str(self) -> &'static str {
        match self {
            Metric::Reward => "reward",
            Metric::Dtw => "dtw",
            Metric::Length => "length",
        }
    }

    /// Parses a name as [`Metric::as_str`] writes it.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }

    /// The column title in tables.
    pub fn title(self) -> &'static str {
        match self {
            Metric::Reward => "Reward",
            Metric::Dtw => "DTW distance",
            Metric::Length => "Episode length",
        }
    }

    /// The metric's value in one evaluation (`None`: DTW without demonstrations).
    pub fn value(self, m: &EvalMetrics) -> Option<f64> {
        match self {
            Metric::Reward => Some(m.reward),
            Metric::Dtw => m.dtw,
            Metric::Length => Some(m.length),
        }
    }
}

/// One method against the baseline, paired by seed, at one sweep point, checkpoint and
/// metric.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// The metric.
    pub metric: Metric,
    /// Checkpoint (target steps).
    pub step: usize,
    /// Sweep point labels.
    pub point: Vec<String>,
    /// The method compared.
    pub method: String,
    /// The baseline: a method (at the same point) or point labels (same method).
    pub baseline: String,
    /// Seed indices present, successful and with the metric for both methods.
    pub seeds: Vec<u64>,
    /// The method's mean over those seeds.
    pub method_mean: f64,
    /// The baseline's mean over those seeds.
    pub baseline_mean: f64,
    /// Mean of the differences method minus baseline.
    pub diff: f64,
    /// Paired t-test of the differences (two or more seeds).
    pub t_test: Option<TTest>,
    /// The t-test's p-value after Holm's correction across the methods of this point,
    /// checkpoint and metric.
    pub p_t_holm: Option<f64>,
    /// Exact sign-flip permutation p-value.
    pub p_sign_flip: Option<f64>,
    /// The sign-flip p-value after Holm's correction across the same methods.
    pub p_sign_flip_holm: Option<f64>,
}

impl Comparison {
    fn label(&self) -> String {
        row_label(&self.method, &self.point)
    }
}

/// Holm-adjusts the `Some` values of `p` among themselves.
fn holm_some(p: &[Option<f64>]) -> Vec<Option<f64>> {
    let present: Vec<f64> = p.iter().flatten().copied().collect();
    let mut adjusted = holm(&present).into_iter();
    p.iter().map(|x| x.and_then(|_| adjusted.next())).collect()
}

/// What every row of a table is compared with.
#[derive(Clone, Debug, PartialEq)]
pub enum Baseline {
    /// Another method at the same sweep point.
    Method(MethodName),
    /// The same method at the sweep point with these `key=value` labels in place of the
    /// row's own values of those keys (an ablation's default point).
    Point(Vec<String>),
}

impl Baseline {
    /// The baseline's name in captions and file names.
    pub fn name(&self) -> String {
        match self {
            Baseline::Method(m) => m.as_str().into(),
            // `; ` as the CSV's point column joins labels: no comma to quote.
            Baseline::Point(labels) => labels.join("; "),
        }
    }

    /// The baseline row of `(point, method)`, with `point` as [`unquoted`] labels:
    /// `None` for a baseline row itself.
    fn row_of(&self, point: &[String], method: MethodName) -> Option<(Vec<String>, MethodName)> {
        match self {
            Baseline::Method(m) => (*m != method).then(|| (point.to_vec(), *m)),
            Baseline::Point(labels) => {
                let key = |l: &str| l.split('=').next().unwrap_or_default().to_string();
                let base: Vec<String> = point
                    .iter()
                    .map(|l| {
                        labels
                            .iter()
                            .find(|b| key(b) == key(l))
                            .map_or_else(|| l.clone(), |b| unquoted(b))
                    })
                    .collect();
                (base != point).then_some((base, method))
            }
        }
    }
}

/// A `key=value` label with a quoted string value unquoted (tables label string sweep
/// values as TOML writes them, `loss.rows="all"`; users type `loss.rows=all`).
fn unquoted(label: &str) -> String {
    match label.split_once('=') {
        Some((k, v)) if v.len() >= 2 && v.starts_with('"') && v.ends_with('"') => {
            format!("{k}={}", &v[1..v.len() - 1])
        }
        _ => label.to_string(),
    }
}

/// A table's rows: (sweep point with unquoted labels, method) and their jobs.
type Rows<'a> = Vec<((Vec<String>, MethodName), Vec<&'a JobResult>)>;

/// Compares every row with its `baseline` row at every sweep point, checkpoint and
/// metric of `metrics`, pairing successful runs by seed index. Ordered by metric,
/// checkpoint, then the table's row order. Errors when no row is a baseline row.
pub fn compare(
    results: &[JobResult],
    baseline: &Baseline,
    metrics: &[Metric],
) -> Result<Vec<Comparison>, String> {
    let rows: Rows = groups(results)
        .into_iter()
        .map(|((p, m), rs)| ((p.iter().map(|l| unquoted(l)).collect::<Vec<_>>(), m), rs))
        .collect();
    let baseline = &resolve_baseline(baseline, &rows);
    check_baseline(baseline, &rows)?;
    let mut out = Vec::new();
    for &metric in metrics {
        let mut steps: Vec<usize> = results
            .iter()
            .flat_map(|r| r.checkpoints.iter().map(|c| c.step))
            .collect();
        steps.sort_unstable();
        steps.dedup();
        for step in steps {
            // One family of tests (Holm-adjusted together) per sweep point.
            let mut family: Vec<Comparison> = Vec::new();
            let mut current_point: Option<&Vec<String>> = None;
            for ((point, method), rs) in &rows {
                if current_point != Some(point) {
                    out.append(&mut holm_adjusted(std::mem::take(&mut family)));
                    current_point = Some(point);
                }
                let Some((base_point, base_method)) = baseline.row_of(point, *method) else {
                    continue;
                };
                let Some((_, base_rs)) = rows
                    .iter()
                    .find(|((p, m), _)| *p == base_point && *m == base_method)
                else {
                    if matches!(baseline, Baseline::Point(_)) {
                        return Err(format!(
                            "the baseline of {} would be {}, which has no jobs here; \
                             for a zipped sweep give every key of the zip",
                            row_label(method.as_str(), point),
                            row_label(base_method.as_str(), &base_point)
                        ));
                    }
                    continue;
                };
                let at = Checkpoint { metric, step };
                family.extend(at.paired(point, *method, baseline, rs, base_rs));
            }
            out.append(&mut holm_adjusted(family));
        }
    }
    Ok(out)
}

/// A baseline whose point labels name the points' values as the points do when the
/// numbers are equal (`loss.sup=1` is the point `loss.sup=1.0`).
fn resolve_baseline(baseline: &Baseline, rows: &Rows) -> Baseline {
    let numeric_match = |label: &String| -> String {
        let l = unquoted(label);
        let Some((k, v)) = l.split_once('=') else {
            return l.clone();
        };
        let same = |p: &&String| {
            p.split_once('=').is_some_and(|(pk, pv)| {
                let (a, b) = (pv.parse::<f64>(), v.parse::<f64>());
                pk == k && matches!((a, b), (Ok(a), Ok(b)) if a == b)
            })
        };
        let found = rows.iter().flat_map(|((p, _), _)| p.iter()).find(same);
        found.cloned().unwrap_or_else(|| l.clone())
    };
    match baseline {
        Baseline::Point(labels) => Baseline::Point(labels.iter().map(numeric_match).collect()),
        b => b.clone(),
    }
}

/// Fails when no row is the baseline's, saying which methods or points there are.
fn check_baseline(baseline: &Baseline, rows: &Rows) -> Result<(), String> {
    match baseline {
        Baseline::Method(b) if !rows.iter().any(|((_, m), _)| m == b) => {
            let found: Vec<&str> = rows.iter().map(|((_, m), _)| m.as_str()).collect();
            Err(format!(
                "baseline {} has no jobs here; the methods found are {}",
                b.as_str(),
                if found.is_empty() {
                    "none".to_string()
                } else {
                    found.join(", ")
                }
            ))
        }
        Baseline::Point(labels)
            if !rows
                .iter()
                .any(|((p, _), _)| labels.iter().all(|l| p.contains(&unquoted(l)))) =>
        {
            let mut found: Vec<String> = rows.iter().map(|((p, _), _)| p.join(", ")).collect();
            found.dedup();
            Err(format!(
                "no sweep point here has {}; the points found are {}",
                labels.join(", "),
                if found.iter().all(|p| p.is_empty()) {
                    "none (no sweep)".to_string()
                } else {
                    found.join("; ")
                }
            ))
        }
        _ => Ok(()),
    }
}

/// One metric at one checkpoint.
#[derive(Clone, Copy)]
struct Checkpoint {
    metric: Metric,
    step: usize,
}

impl Checkpoint {
    /// The successful runs of `rs`, by seed index, with this checkpoint's value.
    fn by_seed(self, rs: &[&JobResult]) -> BTreeMap<u64, f64> {
        rs.iter()
            .filter(|r| r.status == "ok")
            .filter_map(|r| {
                let c = r.checkpoints.iter().find(|c| c.step == self.step)?;
                Some((r.config.seed_index, self.metric.value(c)?))
            })
            .collect()
    }

    /// The row `(point, method)` of jobs `rs` against its baseline row's jobs `base_rs`,
    /// paired by seed; `None` when no seed has both.
    fn paired(
        self,
        point: &[String],
        method: MethodName,
        baseline: &Baseline,
        rs: &[&JobResult],
        base_rs: &[&JobResult],
    ) -> Option<Comparison> {
        let (mine, base) = (self.by_seed(rs), self.by_seed(base_rs));
        let pairs: Vec<(u64, f64, f64)> = mine
            .iter()
            .filter_map(|(&s, &a)| Some((s, a, *base.get(&s)?)))
            .collect();
        if pairs.is_empty() {
            return None;
        }
        let n = pairs.len() as f64;
        let diffs: Vec<f64> = pairs.iter().map(|(_, a, b)| a - b).collect();
        Some(Comparison {
            metric: self.metric,
            step: self.step,
            point: point.to_vec(),
            method: method.as_str().into(),
            baseline: baseline.name(),
            seeds: pairs.iter().map(|p| p.0).collect(),
            method_mean: pairs.iter().map(|p| p.1).sum::<f64>() / n,
            baseline_mean: pairs.iter().map(|p| p.2).sum::<f64>() / n,
            diff: diffs.iter().sum::<f64>() / n,
            t_test: paired_t(&diffs),
            p_t_holm: None,
            p_sign_flip: sign_flip_p(&diffs),
            p_sign_flip_holm: None,
        })
    }
}

/// A family of comparisons with Holm's adjustment of both tests' p-values over it.
fn holm_adjusted(mut family: Vec<Comparison>) -> Vec<Comparison> {
    let t: Vec<Option<f64>> = family.iter().map(|c| c.t_test.and_then(|t| t.p)).collect();
    let s: Vec<Option<f64>> = family.iter().map(|c| c.p_sign_flip).collect();
    for ((c, t), s) in family.iter_mut().zip(holm_some(&t)).zip(holm_some(&s)) {
        c.p_t_holm = t;
        c.p_sign_flip_holm = s;
    }
    family
}

/// A p-value with three decimals (`< 0.001` below), `-` when not computed.
fn p_cell(p: Option<f64>) -> String {
    match p {
        Some(p) if p < 0.001 => "< 0.001".into(),
        Some(p) => format!("{p:.3}"),
        None => "-".into(),
    }
}

/// The comparisons as Markdown: a caption, then one table per metric and checkpoint.
pub fn compare_markdown(comparisons: &[Comparison]) -> String {
    let Some(first) = comparisons.first() else {
        return "No comparisons: no method shares a seed with the baseline.\n".into();
    };
    let baseline = &first.baseline;
    let (against, minus) = if baseline.contains('=') {
        (format!("itself at {baseline}"), "baseline".to_string())
    } else {
        (baseline.clone(), baseline.clone())
    };
    let mut out = format!(
        "Each method against {against}, paired by seed (difference = method - {minus}, \
         mean over the n seeds both have; 95% confidence interval from the t distribution \
         with n - 1 degrees of freedom). p-values are two-sided: the paired t-test and the \
         exact sign-flip permutation test (all 2^n sign vectors; its smallest possible \
         value is 2/2^n), each also Holm-corrected across the methods of the same table \
         (and sweep point). Detectable (80%): the smallest true difference these seeds \
         would find significant (t-test, 5%) four times in five, at the spread observed.\n"
    );
    let mut sections: Vec<(Metric, usize)> =
        comparisons.iter().map(|c| (c.metric, c.step)).collect();
    sections.dedup();
    for (metric, step) in sections {
        let mut b = Builder::default();
        b.push_record([
            "Method".to_string(),
            "n".into(),
            "Method mean".into(),
            if baseline.contains('=') {
                "Baseline mean".to_string()
            } else {
                format!("{baseline} mean")
            },
            "Difference (95% CI)".into(),
            "t".into(),
            "p (t)".into(),
            "p (t, Holm)".into(),
            "p (sign-flip)".into(),
            "p (sign-flip, Holm)".into(),
            "Detectable (80%)".into(),
        ]);
        for c in comparisons
            .iter()
            .filter(|c| c.metric == metric && c.step == step)
        {
            let diff = match c.t_test {
                Some(t) => format!("{:.2} [{:.2}, {:.2}]", c.diff, t.ci95.0, t.ci95.1),
                None => format!("{:.2}", c.diff),
            };
            b.push_record([
                c.label(),
                c.seeds.len().to_string(),
                format!("{:.2}", c.method_mean),
                format!("{:.2}", c.baseline_mean),
                diff,
                c.t_test
                    .and_then(|t| t.t)
                    .map_or("-".into(), |t| format!("{t:.2}")),
                p_cell(c.t_test.and_then(|t| t.p)),
                p_cell(c.p_t_holm),
                p_cell(c.p_sign_flip),
                p_cell(c.p_sign_flip_holm),
                c.t_test
                    .filter(|t| t.t.is_some())
                    .map_or("-".into(), |t| format!("{:.2}", t.detectable)),
            ]);
        }
        let mut t = b.build();
        t.with(Style::markdown());
        out.push_str(&format!(
            "\n{} ({}):\n\n{t}\n",
            metric.title(),
            step_label(step)
        ));
    }
    out
}

/// The comparisons as CSV, one line each, every number at full precision.
pub fn compare_csv(comparisons: &[Comparison]) -> String {
    let mut out = String::from(
        "metric,step,method,point,baseline,n,seeds,method_mean,baseline_mean,diff,diff_ci_low,diff_ci_high,t,p_t,p_t_holm,p_sign_flip,p_sign_flip_holm,detectable\n",
    );
    let f = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
    for c in comparisons {
        let seeds: Vec<String> = c.seeds.iter().map(|s| s.to_string()).collect();
        out.push_str(&format!(
            "{},{},{},\"{}\",{},{},\"{}\",{},{},{},{},{},{},{},{},{},{},{}\n",
            c.metric.as_str(),
            c.step,
            c.method,
            c.point.join("; "),
            c.baseline,
            c.seeds.len(),
            seeds.join(" "),
            c.method_mean,
            c.baseline_mean,
            c.diff,
            f(c.t_test.map(|t| t.ci95.0)),
            f(c.t_test.map(|t| t.ci95.1)),
            f(c.t_test.and_then(|t| t.t)),
            f(c.t_test.and_then(|t| t.p)),
            f(c.p_t_holm),
            f(c.p_sign_flip),
            f(c.p_sign_flip_holm),
            f(c.t_test.filter(|t| t.t.is_some()).map(|t| t.detectable)),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{p_cell, paired_t, sign_flip_p, unquoted};

    #[test]
    fn sign_flips_that_tie_but_for_rounding_count_as_ties() {
        // Every sign vector is at least as extreme as the observed one in exact arithmetic
        // (flipping both 4092.2s leaves |6.6|), but the sums round differently at this
        // magnitude: the tolerance, relative to the differences' size, keeps them ties.
        assert_eq!(sign_flip_p(&[6.6, 4092.2, -4092.2]), Some(1.0));
    }

    #[test]
    fn a_spread_of_rounding_noise_gives_no_t_at_any_scale() {
        // Two differences of 1000 apart by a few units in the last place: a spread of about
        // 1e-13, below 1e-12 times the largest difference (1e-9).
        let noisy = paired_t(&[1000.0, 1000.0 + 4.0 * 1000.0 * f64::EPSILON]).unwrap();
        assert!(noisy.se > 0.0 && noisy.se < 1e-9, "{noisy:?}");
        assert_eq!((noisy.t, noisy.p), (None, None));
        // A real spread at the same scale is evidence.
        assert!(paired_t(&[1000.0, 1001.0]).unwrap().t.is_some());
    }

    #[test]
    fn labels_lose_only_a_pair_of_quotes() {
        assert_eq!(unquoted("loss.rows=\"all\""), "loss.rows=all");
        assert_eq!(unquoted("loss.rows=\"\""), "loss.rows=");
        for kept in ["x=\"all", "x=all\"", "x=\"", "x=all", "no key"] {
            assert_eq!(unquoted(kept), kept);
        }
    }

    #[test]
    fn p_cells_have_three_decimals_and_a_floor() {
        assert_eq!(p_cell(Some(0.000_99)), "< 0.001");
        assert_eq!(p_cell(Some(0.001)), "0.001");
        assert_eq!(p_cell(Some(0.0625)), "0.062");
        assert_eq!(p_cell(None), "-");
    }
}
