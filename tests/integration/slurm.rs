//! `dqaas run --executor slurm` on a real Slurm cluster (`bash .ci/slurm.sh up` starts a
//! one-node one): the quick preset of Table 1 gives the local executor's table byte for
//! byte; a cancelled array task is reported with its exit code and log, and the rerun
//! submits only its job.
//!
//! Without a reachable cluster (no `sinfo`, or no answer) the test says so and passes,
//! unless `CI_REQUIRE_SLURM=1` (set by `.ci/run`), which makes it fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const SPEC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/experiments/chase_2vs1_quick.toml"
);

fn dqaas(dir: &Path, args: &[&str]) -> Output {
    super::common::bin()
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn ok(o: Output) -> (String, String) {
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(o.status.success(), "{err}");
    (out, err)
}

/// Why no cluster answers, if none does.
fn no_cluster() -> Option<String> {
    match Command::new("sinfo").args(["-h", "-o", "%t"]).output() {
        Err(e) => Some(format!("cannot run sinfo: {e}")),
        Ok(o) if !o.status.success() => Some(format!(
            "sinfo failed: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Ok(o) => {
            let states = String::from_utf8_lossy(&o.stdout);
            let usable = states
                .split_whitespace()
                .any(|s| ["idle", "mix", "alloc", "comp"].contains(&s));
            (!usable).then(|| format!("no node takes jobs (node states: {})", states.trim()))
        }
    }
}

fn table(out: &Path) -> Vec<u8> {
    std::fs::read(out.join("chase_2vs1_quick/table.md")).unwrap()
}

fn submissions(out: &Path) -> Vec<serde_json::Value> {
    let path = out.join("chase_2vs1_quick/slurm/submissions.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Cancels a running task of `array` whose job is not `finished` after the signal
/// (retrying while tasks finish under our feet); returns `ARRAY_TASK`.
fn cancel_a_running_task(array: &str, finished: impl Fn(&str) -> bool) -> String {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no task of array {array} could be cancelled while running"
        );
        let q = Command::new("squeue")
            .args(["-h", "-r", "-j", array, "-t", "RUNNING", "-o", "%i"])
            .output()
            .unwrap();
        let running = String::from_utf8_lossy(&q.stdout);
        if let Some(task) = running.split_whitespace().next() {
            let cancelled = Command::new("scancel").arg(task).status().unwrap();
            std::thread::sleep(Duration::from_millis(500));
            let state = Command::new("scontrol")
                .args(["-o", "show", "job", task])
                .output()
                .unwrap();
            let state = String::from_utf8_lossy(&state.stdout);
            // A task whose job wrote its result just before the signal is done, not
            // cancelled (nothing finished is lost): the next task is tried then.
            if cancelled.success() && state.contains("JobState=CANCELLED") && !finished(task) {
                return task.to_string();
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn slurm_executor_gives_the_local_table_and_resumes_a_cancelled_task() {
    if let Some(why) = no_cluster() {
        assert!(
            std::env::var("CI_REQUIRE_SLURM").as_deref() != Ok("1"),
            "CI_REQUIRE_SLURM=1 but no Slurm cluster: {why}"
        );
        eprintln!("skipped: no Slurm cluster ({why}); `bash .ci/slurm.sh up` starts one");
        return;
    }
    let t = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let path = |p: &str| -> PathBuf { dir.path().join(p) };
    ok(dqaas(dir.path(), &["run", SPEC, "--out", "local"]));

    // One command, the same table as the local executor, byte for byte.
    let (stdout, stderr) = ok(dqaas(
        dir.path(),
        &["run", SPEC, "--out", "slurm", "--executor", "slurm"],
    ));
    assert!(stderr.contains("submitted 10 jobs"), "{stderr}");
    assert_eq!(table(&path("slurm")), table(&path("local")), "{stdout}");
    let subs = submissions(&path("slurm"));
    let script = PathBuf::from(subs[0]["script"].as_str().unwrap());
    assert!(std::fs::read_to_string(script)
        .unwrap()
        .contains("#SBATCH --array=0-9"));
    let (status, _) = ok(dqaas(dir.path(), &["status", "slurm/chase_2vs1_quick"]));
    assert!(
        status.starts_with("slurm/chase_2vs1_quick: 10 jobs: 10 done, 0 pending, 0 failed"),
        "{status}"
    );
    // Nothing left to do: nothing submitted.
    let (_, stderr) = ok(dqaas(
        dir.path(),
        &["run", SPEC, "--out", "slurm", "--executor", "slurm"],
    ));
    assert!(stderr.contains("10 finished jobs skipped"), "{stderr}");
    assert_eq!(submissions(&path("slurm")).len(), 1);

    // Cancel a running task of an array submitted without waiting.
    let (stdout, _) = ok(dqaas(
        dir.path(),
        &[
            "run",
            SPEC,
            "--out",
            "cancel",
            "--executor",
            "slurm",
            "--no-wait",
            "--array-parallelism",
            "1",
        ],
    ));
    let array = stdout.trim().to_string();
    assert!(array.chars().all(|c| c.is_ascii_digit()), "{stdout}");
    let ids = submissions(&path("cancel"))[0]["ids"].clone();
    let job_of = |task: &str| -> String {
        let index: usize = task.split('_').nth(1).unwrap().parse().unwrap();
        ids[index].as_str().unwrap().to_string()
    };
    let task = cancel_a_running_task(&array, |task| {
        path(&format!(
            "cancel/chase_2vs1_quick/jobs/{}.json",
            job_of(task)
        ))
        .exists()
    });
    let cancelled_job = job_of(&task);
    let (status, _) = ok(dqaas(dir.path(), &["status", "cancel/chase_2vs1_quick"]));
    let line = status
        .lines()
        .find(|l| l.contains(&cancelled_job))
        .unwrap_or_else(|| panic!("{status}"));
    let log = format!("cancel/chase_2vs1_quick/slurm/logs/{task}.out");
    assert!(
        line.starts_with("failed")
            && line.contains(&format!("Slurm task {task} CANCELLED, exit code 0:15"))
            && line.contains(&log),
        "{status}"
    );
    assert!(path(&log).exists(), "{log}");

    // The rerun waits for the first array and submits only the cancelled job.
    let (_, stderr) = ok(dqaas(
        dir.path(),
        &["run", SPEC, "--out", "cancel", "--executor", "slurm"],
    ));
    assert!(
        stderr.contains(&format!("earlier attempt of {cancelled_job}"))
            && stderr.contains("submitted 1 jobs"),
        "{stderr}"
    );
    let subs = submissions(&path("cancel"));
    assert_eq!(subs.len(), 2);
    assert_eq!(subs[1]["ids"], serde_json::json!([cancelled_job]));
    assert_eq!(table(&path("cancel")), table(&path("local")));
    let (status, _) = ok(dqaas(dir.path(), &["status", "cancel/chase_2vs1_quick"]));
    assert!(status.contains("10 done, 0 pending, 0 failed"), "{status}");
    eprintln!("Slurm test: {:.1} s", t.elapsed().as_secs_f64());
}
