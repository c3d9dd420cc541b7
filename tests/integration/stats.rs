//! The statistics of the reports against independent reference values, and `dqaas
//! compare` / `dqaas table` through the binary.
//!
//! Reference values: scipy 1.17.1 and statsmodels 0.15.0, printed by
//! `tests/data/stats_reference.py` (its docstring says how to run it).

use dqaas::learn::dq::method::DqMethodName;
use dqaas::learn::eval::EvalMetrics;
use dqaas::learn::method::MethodName;
use dqaas::report::stats::{
    ci95, compare, compare_markdown, holm, paired_t, sign_flip_p, Baseline, Metric,
};
use dqaas::runner::job::{JobConfig, JobResult};
use std::path::Path;
use std::process::Output;

const A: [f64; 5] = [0.74, 0.61, 0.90, 0.55, 0.82];
const B: [f64; 5] = [0.52, 0.66, 0.41, 0.43, 0.60];

fn close(x: f64, y: f64) {
    assert!((x - y).abs() < 1e-9, "{x} != {y}");
}

fn diffs() -> Vec<f64> {
    A.iter().zip(B).map(|(a, b)| a - b).collect()
}

#[test]
fn confidence_interval_uses_the_t_distribution() {
    let (lo, hi) = ci95(0.724, 0.06469930447848724, 5).unwrap();
    close(lo, 0.5443659327710024);
    close(hi, 0.9036340672289975);
    let (lo, hi) = ci95(0.524, 0.04802082881417188, 5).unwrap();
    close(lo, 0.39067280489135137);
    close(hi, 0.6573271951086487);
    assert_eq!(ci95(0.5, 0.1, 1), None);
}

#[test]
fn paired_t_test_matches_scipy() {
    let t = paired_t(&diffs()).unwrap();
    close(t.t.unwrap(), 2.2806929798068922);
    close(t.p.unwrap(), 0.08472178265708107);
    close(t.ci95.0, -0.04347381517637475);
    close(t.ci95.1, 0.44347381517637474);
    let d7 = [1.2, -0.4, 2.5, 0.8, 1.9, -0.2, 1.1];
    let t = paired_t(&d7).unwrap();
    close(t.t.unwrap(), 2.4963323882588546);
    close(t.p.unwrap(), 0.046759705265946826);
    // (t.ppf(0.975, 6) + t.ppf(0.80, 6)) * se: the difference 80% power would detect.
    close(t.detectable, 1.3238303720775677);
    // No spread (identical methods, or a constant shift): no t and no p-value, at any n;
    // the sign-flip test answers instead.
    assert_eq!(paired_t(&[0.0; 5]).unwrap().p, None);
    let shift = paired_t(&[0.1; 5]).unwrap();
    assert_eq!((shift.t, shift.p), (None, None));
    assert_eq!(
        paired_t(&[0.1, 0.1]).unwrap().p,
        None,
        "n = 2: no p < 0.001"
    );
    assert!(paired_t(&[0.3]).is_none());
}

#[test]
fn sign_flip_test_is_exact() {
    assert_eq!(sign_flip_p(&diffs()), Some(0.125));
    assert_eq!(
        sign_flip_p(&[1.2, -0.4, 2.5, 0.8, 1.9, -0.2, 1.1]),
        Some(0.0625)
    );
    // Five differences of one sign: the smallest p-value five seeds can give, 2/32.
    assert_eq!(sign_flip_p(&[0.1, 0.2, 0.3, 0.4, 0.5]), Some(0.0625));
    assert_eq!(sign_flip_p(&[0.0; 5]), Some(1.0));
    assert_eq!(sign_flip_p(&[]), None);
    // The limit is inclusive: 20 pairs are tested exactly (only the all-positive and the
    // all-negative sign vectors are as extreme), 21 are not.
    assert_eq!(sign_flip_p(&[1.0; 20]), Some(2.0 / f64::from(1u32 << 20)));
    assert_eq!(sign_flip_p(&[1.0; 21]), None);
}

#[test]
fn holm_matches_statsmodels() {
    let adjusted = holm(&[0.01, 0.04, 0.03, 0.005, 0.5]);
    for (a, b) in adjusted.iter().zip([0.04, 0.09, 0.09, 0.025, 0.5]) {
        close(*a, b);
    }
    assert_eq!(holm(&[0.6, 0.6]), [1.0, 1.0]);
    assert!(holm(&[]).is_empty());
}

/// A successful job result of `method`, seed `seed`, with `reward` at steps 0 and 1000.
fn result(method: MethodName, seed: u64, reward: f64) -> JobResult {
    result_at(method, seed, reward, &[])
}

/// [`result`] at the sweep point labelled `point`.
fn result_at(method: MethodName, seed: u64, reward: f64, point: &[&str]) -> JobResult {
    let point = point.iter().map(|l| l.to_string()).collect();
    let config = JobConfig::new("cmp", method, seed, 0, point, Default::default());
    let at = |step| EvalMetrics {
        step,
        reward,
        team_return: 0.0,
        dtw: Some(1.0 + reward),
        length: 10.0,
        episodes: 10,
        success: None,
        target_test: None,
        diagnostics: None,
    };
    JobResult {
        config,
        status: "ok".into(),
        error: None,
        checkpoints: vec![at(0), at(1000)],
        curve: Vec::new(),
        timings: None,
        target_steps_per_s: None,
        peak_heap_bytes: None,
        wall_s: 1.0,
        reused_from: None,
        dqaas_version: "test".into(),
        git_rev: "test".into(),
    }
}

fn write_jobs(dir: &Path, results: &[JobResult]) {
    let jobs = dir.join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    for r in results {
        let path = jobs.join(format!("{}.json", r.config.id));
        std::fs::write(path, serde_json::to_string_pretty(r).unwrap()).unwrap();
    }
}

fn dqaas(args: &[&str], dir: &Path) -> Output {
    super::common::bin().args(args).arg(dir).output().unwrap()
}

/// The standard output of a command that must succeed.
fn stdout_of(out: Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The CSV's rows as maps from column to value.
fn csv_rows(text: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            header
                .iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn compare_pairs_by_seed_and_corrects_across_methods() {
    let dir = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for s in 0..5 {
        results.push(result(MethodName::Dq(DqMethodName::Dqas), s as u64, B[s]));
        results.push(result(MethodName::Dq(DqMethodName::Dqaas), s as u64, A[s]));
        // DQfD: the baseline plus a constant; DQN: one seed fewer.
        results.push(result(
            MethodName::Dq(DqMethodName::Dqfd),
            s as u64,
            B[s] + 0.1,
        ));
        if s > 0 {
            results.push(result(MethodName::Dq(DqMethodName::Dqn), s as u64, B[s]));
        }
    }
    write_jobs(dir.path(), &results);
    let out = dqaas(
        &["compare", "--baseline", "DQAS", "--metric", "reward"],
        dir.path(),
    );
    let md = stdout_of(out);
    assert_eq!(
        md,
        std::fs::read_to_string(dir.path().join("compare_DQAS_reward.md")).unwrap()
    );
    assert!(
        md.contains("Reward (pre-trained):") && md.contains("Reward (1k steps):"),
        "{md}"
    );
    // Each row is labelled with its method (the rows of one table: DQN, DQfD, DQAAS).
    for label in ["| DQN ", "| DQfD ", "| DQAAS "] {
        assert_eq!(
            md.lines().filter(|l| l.starts_with(label)).count(),
            2,
            "{label}: one row per checkpoint:\n{md}"
        );
    }
    let csv = std::fs::read_to_string(dir.path().join("compare_DQAS_reward.csv")).unwrap();
    let rows = csv_rows(&csv);
    assert_eq!(rows.len(), 6, "3 methods x 2 checkpoints:\n{csv}");
    let num = |row: &std::collections::HashMap<String, String>, k: &str| -> f64 {
        row[k].parse().unwrap()
    };
    let adaptive = rows
        .iter()
        .find(|r| r["method"] == "DQAAS" && r["step"] == "1000")
        .unwrap();
    assert_eq!(adaptive["n"], "5");
    close(num(adaptive, "t"), 2.2806929798068922);
    close(num(adaptive, "p_t"), 0.08472178265708107);
    close(num(adaptive, "diff_ci_low"), -0.04347381517637475);
    close(num(adaptive, "p_sign_flip"), 0.125);
    let dqfd = rows
        .iter()
        .find(|r| r["method"] == "DQfD" && r["step"] == "1000")
        .unwrap();
    assert_eq!((dqfd["t"].as_str(), dqfd["p_t"].as_str()), ("", ""));
    close(num(dqfd, "p_sign_flip"), 0.0625);
    let dqn = rows
        .iter()
        .find(|r| r["method"] == "DQN" && r["step"] == "1000")
        .unwrap();
    assert_eq!((dqn["n"].as_str(), dqn["seeds"].as_str()), ("4", "1 2 3 4"));
    assert_eq!(num(dqn, "p_sign_flip"), 1.0);
    // Holm across the three methods of one checkpoint.
    let at_step: Vec<_> = rows.iter().filter(|r| r["step"] == "1000").collect();
    let raw: Vec<f64> = at_step.iter().map(|r| num(r, "p_sign_flip")).collect();
    for (r, h) in at_step.iter().zip(holm(&raw)) {
        close(num(r, "p_sign_flip_holm"), h);
    }
    close(num(adaptive, "p_sign_flip_holm"), 0.25);

    // Both metrics by default; files named without the metric.
    let out = dqaas(&["compare", "--baseline", "DQAAS"], dir.path());
    assert!(out.status.success());
    let csv = std::fs::read_to_string(dir.path().join("compare_DQAAS.csv")).unwrap();
    let metrics: std::collections::BTreeSet<String> = csv_rows(&csv)
        .into_iter()
        .map(|r| r["metric"].clone())
        .collect();
    assert_eq!(
        metrics.into_iter().collect::<Vec<_>>(),
        [Metric::Dtw.as_str(), Metric::Reward.as_str()]
    );
}

#[test]
fn compare_pairs_each_method_with_itself_at_a_baseline_point() {
    let dir = tempfile::tempdir().unwrap();
    let (dqas, dqaas_) = (
        MethodName::Dq(DqMethodName::Dqas),
        MethodName::Dq(DqMethodName::Dqaas),
    );
    let mut results = Vec::new();
    for s in 0..5 {
        let k = s as u64;
        // String values are labelled as TOML writes them, quoted.
        let all = ["loss.rows=\"all\"", "train.lr=1"];
        let demos = ["loss.rows=\"demonstrations\"", "train.lr=1"];
        results.push(result_at(dqas, k, B[s], &all));
        results.push(result_at(dqaas_, k, A[s], &all));
        results.push(result_at(dqas, k, B[s] + 0.1, &demos));
        results.push(result_at(dqaas_, k, B[s], &demos));
    }
    write_jobs(dir.path(), &results);
    let out = dqaas(
        &[
            "compare",
            "--baseline-point",
            "loss.rows=all",
            "--metric",
            "reward",
        ],
        dir.path(),
    );
    let md = stdout_of(out);
    assert!(
        md.contains("Each method against itself at loss.rows=all"),
        "{md}"
    );
    let csv = std::fs::read_to_string(dir.path().join("compare_loss.rows=all_reward.csv")).unwrap();
    let rows = csv_rows(&csv);
    assert_eq!(rows.len(), 4, "2 methods x 2 checkpoints:\n{csv}");
    let at = |m: &str| {
        rows.iter()
            .find(|r| r["method"] == m && r["step"] == "1000")
            .unwrap()
    };
    assert_eq!(at("DQAS")["point"], "loss.rows=demonstrations; train.lr=1");
    close(at("DQAS")["diff"].parse().unwrap(), 0.1);
    // B - A is the negated DQAAS - DQAS of the method comparison above.
    close(at("DQAAS")["t"].parse().unwrap(), -2.2806929798068922);
    // Several labels (a zipped sweep's keys): the CSV still parses, one baseline column.
    stdout_of(dqaas(
        &[
            "compare",
            "--baseline-point",
            "loss.rows=all",
            "--baseline-point",
            "train.lr=1",
            "--metric",
            "reward",
        ],
        dir.path(),
    ));
    let csv = std::fs::read_to_string(
        dir.path()
            .join("compare_loss.rows=all_train.lr=1_reward.csv"),
    )
    .unwrap();
    let rows = csv_rows(&csv);
    assert_eq!(rows.len(), 4, "{csv}");
    assert_eq!(rows[0]["baseline"], "loss.rows=all; train.lr=1");
    // Numbers match as numbers: `train.lr=1.0` is the point `train.lr=1`.
    stdout_of(dqaas(
        &[
            "compare",
            "--baseline-point",
            "loss.rows=all",
            "--baseline-point",
            "train.lr=1.0",
            "--metric",
            "reward",
        ],
        dir.path(),
    ));
    let csv = std::fs::read_to_string(
        dir.path()
            .join("compare_loss.rows=all_train.lr=1.0_reward.csv"),
    )
    .unwrap();
    assert_eq!(csv_rows(&csv).len(), 4, "{csv}");

    let out = dqaas(
        &["compare", "--baseline-point", "loss.rows=none"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(
        e.contains("no sweep point here has loss.rows=none")
            && e.contains("loss.rows=all, train.lr=1"),
        "{e}"
    );
    let out = dqaas(&["compare", "--baseline-point", "loss.rows"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected KEY=VALUE"));

    // A row whose baseline point has no jobs (one key of a zip given): an error.
    let zip = tempfile::tempdir().unwrap();
    write_jobs(
        zip.path(),
        &[
            result_at(dqas, 0, 0.5, &["loss.sup=1", "train.lr=1"]),
            result_at(dqas, 0, 0.6, &["loss.sup=50", "train.lr=2"]),
        ],
    );
    let out = dqaas(&["compare", "--baseline-point", "loss.sup=1"], zip.path());
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(
        e.contains("DQAS [loss.sup=1, train.lr=2], which has no jobs here")
            && e.contains("every key of the zip"),
        "{e}"
    );
}

#[test]
fn compare_holm_corrects_within_each_sweep_point() {
    let [dqn, dqas, dqaas_] =
        [DqMethodName::Dqn, DqMethodName::Dqas, DqMethodName::Dqaas].map(MethodName::Dq);
    let mut results = Vec::new();
    for s in 0..5 {
        for point in [["train.lr=1"], ["train.lr=2"]] {
            results.push(result_at(dqn, s as u64, B[s], &point));
            // DQAS gains 1 by the second checkpoint: each checkpoint pairs its own values.
            let mut later = result_at(dqas, s as u64, A[s], &point);
            later.checkpoints[1].reward += 1.0;
            results.push(later);
            results.push(result_at(dqaas_, s as u64, A[s] + 0.05 * s as f64, &point));
        }
    }
    let cs = compare(&results, &Baseline::Method(dqn), &[Metric::Reward]).unwrap();
    assert_eq!(cs.len(), 8, "2 methods x 2 points x 2 checkpoints");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for c in &cs {
        let gain = if c.method == "DQAS" && c.step == 1000 {
            1.0
        } else {
            0.0
        };
        let spread = if c.method == "DQAAS" { 0.1 } else { 0.0 };
        close(c.method_mean, mean(&A) + gain + spread);
        close(c.baseline_mean, mean(&B));
        close(c.diff, mean(&A) + gain + spread - mean(&B));
    }
    // Each checkpoint's table holds that checkpoint's rows.
    let md = compare_markdown(&cs);
    let (pre, later) = md
        .split_once("Reward (1k steps)")
        .expect("a table per checkpoint");
    let dqas_row = |table: &str| {
        table
            .lines()
            .find(|l| l.starts_with("| DQAS [train.lr=1]"))
            .expect("a DQAS row")
            .to_string()
    };
    assert!(
        pre.contains("Reward (pre-trained)") && dqas_row(pre).contains("| 0.72 "),
        "{md}"
    );
    assert!(dqas_row(later).contains("| 1.72 "), "{md}");
    for step in [0, 1000] {
        for point in ["train.lr=1", "train.lr=2"] {
            // One family per point: Holm over its two comparisons, not the four of the step.
            let family: Vec<_> = cs
                .iter()
                .filter(|c| c.step == step && c.point == [point])
                .collect();
            assert_eq!(family.len(), 2);
            let p: Vec<f64> = family
                .iter()
                .map(|c| c.t_test.as_ref().unwrap().p.unwrap())
                .collect();
            for (c, want) in family.iter().zip(holm(&p)) {
                close(c.p_t_holm.unwrap(), want);
            }
        }
    }
}

#[test]
fn compare_rejects_bad_input_with_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    write_jobs(
        dir.path(),
        &[result(MethodName::Dq(DqMethodName::Dqas), 0, 0.5)],
    );
    let err = |args: &[&str], dir: &Path| {
        let out = dqaas(args, dir);
        assert_eq!(out.status.code(), Some(2));
        String::from_utf8(out.stderr).unwrap()
    };
    let e = err(&["compare", "--baseline", "DQX"], dir.path());
    assert!(
        e.contains("--baseline \"DQX\"") && e.contains("DQAAS"),
        "{e}"
    );
    let e = err(
        &["compare", "--baseline", "DQAS", "--metric", "speed"],
        dir.path(),
    );
    assert!(
        e.contains("--metric \"speed\"") && e.contains("reward, dtw, length"),
        "{e}"
    );
    let e = err(&["compare", "--baseline", "DQN"], dir.path());
    assert!(
        e.contains("baseline DQN has no jobs here") && e.contains("DQAS"),
        "{e}"
    );
    let e = err(
        &["compare", "--baseline", "DQN"],
        &dir.path().join("nowhere"),
    );
    assert!(e.contains("nowhere"), "{e}");
}

#[test]
fn table_says_what_plus_minus_means_and_gives_intervals() {
    let dir = tempfile::tempdir().unwrap();
    let results: Vec<JobResult> = (0..5)
        .map(|s| result(MethodName::Dq(DqMethodName::Dqaas), s as u64, A[s]))
        .collect();
    write_jobs(dir.path(), &results);
    let table = stdout_of(dqaas(&["table"], dir.path()));
    assert!(table.contains("| DQAAS  | 5 | **0.72 ± 0.06**"), "{table}");
    assert!(table.contains("standard error over the n seeds"), "{table}");
    assert!(table.contains("| DQAAS  | 5 | [0.54, 0.90]"), "{table}");
    let csv = std::fs::read_to_string(dir.path().join("summary.csv")).unwrap();
    let row = &csv_rows(&csv)[0];
    close(row["reward_ci_low"].parse().unwrap(), 0.5443659327710024);
    close(row["reward_ci_high"].parse().unwrap(), 0.9036340672289975);
}
