//! The Slurm executor of `dqaas run --executor slurm`: the same jobs, results and tables
//! as a local run, with one Slurm job array per experiment whose tasks run `dqaas job`.
//!
//! ```text
//! <out>/<experiment>/configs/<id>.json           configs of the unfinished jobs (the tasks' input)
//! <out>/<experiment>/jobs/<id>.json              results, written atomically by the tasks
//! <out>/<experiment>/slurm/submit-<k>.sbatch     the k-th array's script (readable, resubmittable)
//! <out>/<experiment>/slurm/submissions.json      every array: its Slurm id, script, jobs, outcomes
//! <out>/<experiment>/slurm/logs/<array>_<task>.out  each task's output
//! ```
//!
//! Shared inputs (demonstrations, experts) are produced locally before the submission.
//! Without accounting Slurm forgets a finished job after `MinJobAge` (300 s by default),
//! so the final state and exit code of every task a waiting `dqaas run` sees are kept in
//! `submissions.json`.

use super::job::JobConfig;
use super::store::Store;
use super::{set_aside_stale, shared_inputs};
use crate::fsio::write_atomic;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What the user sets for the tasks of an array, and how `dqaas run` behaves.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// Results root.
    pub out: PathBuf,
    /// Rerun jobs that already have a result.
    pub fresh: bool,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`...).
    pub time: Option<String>,
    /// `--cpus-per-task` (also the threads a task uses).
    pub cpus_per_task: usize,
    /// `--mem` per task (`4G`...).
    pub mem: Option<String>,
    /// Tasks of one array running at once (`--array=...%N`).
    pub parallelism: Option<usize>,
    /// Further `#SBATCH` arguments, one each (`--account=lab`).
    pub sbatch_args: Vec<String>,
    /// Wait for the tasks (with a progress bar) instead of returning after submitting.
    pub wait: bool,
    /// Seconds between two looks at the queue while waiting.
    pub poll_s: f64,
}

/// A task's state as Slurm reports it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskState {
    /// `PENDING`, `RUNNING`, `COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`...; `GONE` when
    /// Slurm has no record of the task.
    pub state: String,
    /// `code:signal` (`0:15` for a task cancelled while it ran).
    pub exit_code: String,
    /// Why a task waits (`Resources`, `JobArrayTaskLimit`...), `None` otherwise.
    pub reason: Option<String>,
}

impl TaskState {
    /// Whether the task may still run: not in a final state.
    pub fn active(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "COMPLETED"
                | "FAILED"
                | "CANCELLED"
                | "TIMEOUT"
                | "OUT_OF_MEMORY"
                | "NODE_FAIL"
                | "BOOT_FAIL"
                | "DEADLINE"
                | "PREEMPTED"
                | "GONE"
        )
    }

    /// A task Slurm no longer knows: cancelled before it started, or finished and
    /// forgotten.
    fn gone() -> Self {
        Self {
            state: "GONE".into(),
            exit_code: "-".into(),
            reason: None,
        }
    }

    /// The state in words: `RUNNING`, `PENDING (Resources)`, `CANCELLED, exit code 0:15`.
    pub fn describe(&self) -> String {
        match (&self.state[..], &self.reason) {
            ("GONE", _) => {
                "unknown to Slurm (cancelled before it started, or ended longer than MinJobAge ago)"
                    .into()
            }
            (s, Some(r)) if self.active() => format!("{s} ({r})"),
            (s, _) if self.active() => s.to_string(),
            (s, _) => format!("{s}, exit code {}", self.exit_code),
        }
    }
}

/// One array submitted for an experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// Slurm job id of the array.
    pub array: String,
    /// The sbatch script.
    pub script: PathBuf,
    /// The job id of every array task, by task index.
    pub ids: Vec<String>,
    /// Final states seen by a waiting `dqaas run`, by task index.
    #[serde(default)]
    pub outcomes: BTreeMap<usize, TaskState>,
}

impl Submission {
    /// The log file of task `task`.
    pub fn log(&self, exp_dir: &Path, task: usize) -> PathBuf {
        log_dir(exp_dir).join(format!("{}_{task}.out", self.array))
    }

    /// `ARRAY_TASK`, as `scancel` and `squeue` write it.
    pub fn task_name(&self, task: usize) -> String {
        format!("{}_{task}", self.array)
    }
}

fn slurm_dir(exp_dir: &Path) -> PathBuf {
    exp_dir.join("slurm")
}

fn log_dir(exp_dir: &Path) -> PathBuf {
    slurm_dir(exp_dir).join("logs")
}

fn submissions_file(exp_dir: &Path) -> PathBuf {
    slurm_dir(exp_dir).join("submissions.json")
}

/// The arrays submitted for the experiment in `exp_dir`, oldest first (none when it has
/// never been run on Slurm).
pub fn submissions(exp_dir: &Path) -> anyhow::Result<Vec<Submission>> {
    let path = submissions_file(exp_dir);
    match std::fs::read_to_string(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(anyhow::anyhow!("{}: {e}", path.display())),
        Ok(text) => serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not a list of Slurm submissions written by dqaas",
                path.display()
            )
        }),
    }
}

fn save_submissions(exp_dir: &Path, subs: &[Submission]) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(subs)? + "\n";
    write_atomic(&submissions_file(exp_dir), text.as_bytes())?;
    Ok(())
}

/// Parses Slurm's task list `3`, `0-9`, `4-9%2` or `1,3,5-7%2` into task indices.
fn task_indices(spec: &str) -> Option<Vec<usize>> {
    let spec = spec.split('%').next()?;
    let mut out = Vec::new();
    for part in spec.split(',') {
        match part.split_once('-') {
            Some((a, b)) => out.extend(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?),
            None => out.push(part.parse().ok()?),
        }
    }
    Some(out)
}

/// Every task of array `array` Slurm knows (`scontrol show job`), by task index; `None`
/// when Slurm does not know the array (any more).
pub fn query(array: &str) -> anyhow::Result<Option<BTreeMap<usize, TaskState>>> {
    let out = Command::new("scontrol")
        .args(["-o", "show", "job", array])
        .output()
        .context("cannot run scontrol (is this a Slurm login node?)")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        if stderr.contains("Invalid job id") {
            return Ok(None);
        }
        anyhow::bail!("scontrol show job {array} failed: {}", stderr.trim());
    }
    let mut tasks = BTreeMap::new();
    for line in stdout.lines() {
        let fields: BTreeMap<&str, &str> = line
            .split_whitespace()
            .filter_map(|f| f.split_once('='))
            .collect();
        if fields.get("ArrayJobId") != Some(&array) {
            continue;
        }
        let Some(indices) = fields.get("ArrayTaskId").and_then(|s| task_indices(s)) else {
            continue;
        };
        let state = TaskState {
            state: fields.get("JobState").unwrap_or(&"UNKNOWN").to_string(),
            exit_code: fields.get("ExitCode").unwrap_or(&"-").to_string(),
            reason: fields
                .get("Reason")
                .filter(|r| **r != "None")
                .map(|r| r.to_string()),
        };
        for i in indices {
            tasks.insert(i, state.clone());
        }
    }
    Ok(Some(tasks))
}

/// Quotes `s` for a POSIX shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("{}: cannot make it absolute", p.display()))
}

/// The sbatch script of one array running `ids` of the experiment in `exp_dir`, with the
/// demonstrations in `cache` and the shared pre-trainings beside it (`../pretrained`, as
/// a local run lays them out).
fn script(
    exp_dir: &Path,
    experiment: &str,
    ids: &[&str],
    cache: &Path,
    opts: &SlurmOptions,
) -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("cannot find the dqaas executable")?;
    let cwd = std::env::current_dir().context("cannot read the working directory")?;
    let path = |p: &Path| sh_quote(&format!("{}/", p.display()));
    let mut s = format!(
        "#!/bin/bash\n\
         # {n} jobs of experiment {experiment} as one Slurm array, written by `dqaas run --executor slurm`.\n\
         # Resubmit with `sbatch THIS_FILE`: a task whose job has finished since (its config is\n\
         # gone) does nothing; `dqaas run SPEC --executor slurm` submits only unfinished jobs.\n",
        n = ids.len()
    );
    let mut sbatch = vec![
        format!("--job-name=dqaas-{experiment}"),
        format!(
            "--array=0-{}{}",
            ids.len() - 1,
            opts.parallelism.map_or(String::new(), |p| format!("%{p}"))
        ),
        format!("--output={}/%A_%a.out", log_dir(exp_dir).display()),
        format!("--chdir={}", cwd.display()),
        format!("--cpus-per-task={}", opts.cpus_per_task),
    ];
    sbatch.extend(opts.partition.iter().map(|p| format!("--partition={p}")));
    sbatch.extend(opts.time.iter().map(|t| format!("--time={t}")));
    sbatch.extend(opts.mem.iter().map(|m| format!("--mem={m}")));
    sbatch.extend(opts.sbatch_args.iter().cloned());
    for a in sbatch {
        s.push_str(&format!("#SBATCH {a}\n"));
    }
    s.push_str("set -u\nids=(\n");
    for id in ids {
        s.push_str(&format!("  {id}\n"));
    }
    s.push_str(&format!(
        ")\n\
         id=${{ids[$SLURM_ARRAY_TASK_ID]}}\n\
         config={configs}$id.json\n\
         if [ ! -e \"$config\" ]; then\n\
         \x20 echo \"job $id has finished since this script was written: nothing to do\"\n\
         \x20 exit 0\n\
         fi\n\
         echo \"dqaas job $id: task ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}} on $(hostname)\"\n\
         export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-1}}\n\
         {exe} job \"$config\" --out {jobs}$id.json --demo-cache {cache} --pretrained-cache {pretrained} --checkpoints {checkpoints}$id\n\
         code=$?\n\
         echo \"dqaas job $id: exit status $code\"\n\
         [ \"$code\" != 0 ] || rm -f \"$config\"\n\
         exit \"$code\"\n",
        configs = path(&exp_dir.join("configs")),
        exe = sh_quote(&exe.display().to_string()),
        jobs = path(&exp_dir.join("jobs")),
        cache = sh_quote(&cache.display().to_string()),
        pretrained = sh_quote(&cache.with_file_name("pretrained").display().to_string()),
        checkpoints = path(&exp_dir.join("checkpoints")),
    ));
    Ok(s)
}

/// Submits `script` with sbatch; returns the array's job id.
fn sbatch(script: &Path) -> anyhow::Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .context("cannot run sbatch (is this a Slurm login node?)")?;
    if !out.status.success() {
        anyhow::bail!(
            "sbatch {} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let id = stdout
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        anyhow::bail!("sbatch printed {:?}, not a job id", stdout.trim());
    }
    Ok(id)
}

/// A task `dqaas run` waits for.
struct Tracked {
    /// Index of the experiment in `Run::experiments`.
    experiment: usize,
    /// Index of the submission in that experiment's list.
    submission: usize,
    task: usize,
    job: JobConfig,
    state: Option<TaskState>,
}

/// One experiment of a run.
struct Experiment {
    store: Store,
    subs: Vec<Submission>,
}

/// How a Slurm run went.
#[derive(Clone, Debug, Default)]
pub struct SlurmSummary {
    /// Jobs submitted now.
    pub submitted: usize,
    /// Jobs already queued or running in an earlier array, waited for instead of
    /// resubmitted.
    pub in_flight: usize,
    /// Jobs skipped because a result existed.
    pub skipped: usize,
    /// Of the skipped, jobs whose result was copied from an identical finished job of
    /// another experiment.
    pub reused: usize,
    /// The arrays submitted now.
    pub arrays: Vec<String>,
    /// Jobs that failed, each described with its task's state, exit code and log.
    pub failed: Vec<String>,
}

/// A job in words: `<id> <row label> seed <k>`.
fn label(j: &JobConfig) -> String {
    format!("{} {} seed {}", j.id, j.row_label(), j.seed_index)
}

/// What went wrong with a task that ended without a successful result.
fn failure(exp: &Experiment, t: &Tracked) -> String {
    let sub = &exp.subs[t.submission];
    let state = t.state.clone().unwrap_or_else(TaskState::gone);
    let error = exp
        .store
        .result(&t.job.id)
        .and_then(|r| r.error)
        .map_or(String::new(), |e| format!("; error: {e}"));
    format!(
        "{}: Slurm task {} {}{error}; log: {}",
        label(&t.job),
        sub.task_name(t.task),
        state.describe(),
        sub.log(&exp.store.dir, t.task).display()
    )
}

/// Slurm's answers by array (`None`: Slurm does not know it), asked once each.
pub type Arrays = BTreeMap<String, Option<BTreeMap<usize, TaskState>>>;

/// The state of task `task` of `sub`: its recorded outcome, or what Slurm says now
/// (`GONE` when it has no record of it).
pub fn current_state(
    sub: &Submission,
    task: usize,
    arrays: &mut Arrays,
) -> anyhow::Result<TaskState> {
    if let Some(o) = sub.outcomes.get(&task) {
        return Ok(o.clone());
    }
    if !arrays.contains_key(&sub.array) {
        arrays.insert(sub.array.clone(), query(&sub.array)?);
    }
    Ok(arrays[&sub.array]
        .as_ref()
        .and_then(|tasks| tasks.get(&task).cloned())
        .unwrap_or_else(TaskState::gone))
}

/// Runs `jobs` (which may span experiments) on Slurm: one array per experiment for the
/// jobs without a successful result (all with `fresh`) that no earlier array is running,
/// then, with `wait`, waits for those and the earlier arrays' tasks.
pub fn run(jobs: &[JobConfig], opts: &SlurmOptions) -> anyhow::Result<SlurmSummary> {
    let cache = absolute(&opts.out.join("cache").join("demos"))?;
    set_aside_stale(jobs, &opts.out)?;
    if opts.fresh {
        super::pretrained::forget(jobs, &opts.out);
    }
    let mut summary = SlurmSummary::default();
    let mut experiments: Vec<Experiment> = Vec::new();
    let mut by_name: BTreeMap<&str, usize> = BTreeMap::new();
    let mut tracked: Vec<Tracked> = Vec::new();
    let mut todo: Vec<(usize, &JobConfig)> = Vec::new();
    let mut arrays = Arrays::new();
    let mut reuse = super::reuse::Reuse::new(&opts.out);
    // One submission per experiment at a time: a second run waits, then sees the first
    // one's arrays in `submissions.json` and submits only what they do not hold.
    let mut locks = Vec::new();
    for j in jobs {
        let e = open_experiment(j, &opts.out, &mut experiments, &mut by_name, &mut locks)?;
        let exp = &experiments[e];
        let latest = latest_attempt(exp, j, &mut arrays)?;
        if let Some((s, task, state)) = &latest {
            if state.active() {
                summary.in_flight += 1;
                tracked.push(Tracked {
                    experiment: e,
                    submission: *s,
                    task: *task,
                    job: j.clone(),
                    state: Some(state.clone()),
                });
                continue;
            }
        }
        if !opts.fresh && (exp.store.finished(&j.id).is_some() || reuse.try_job(j)?) {
            summary.skipped += 1;
            continue;
        }
        if let Some((s, task, state)) = latest {
            let sub = &exp.subs[s];
            eprintln!(
                "earlier attempt of {}: Slurm task {} {}; log: {}",
                label(j),
                sub.task_name(task),
                state.describe(),
                sub.log(&exp.store.dir, task).display()
            );
        }
        todo.push((e, j));
    }
    reuse.report();
    summary.reused = reuse.reused;
    if summary.skipped > 0 {
        eprintln!(
            "{} finished jobs skipped (use --fresh to rerun them)",
            summary.skipped
        );
    }
    // Within an array, the twins and the later seeds of a shared pre-training come after
    // the job that computes it: they read it when it is done by the time they start.
    let round = super::rounds(todo.iter().map(|(_, j)| *j), opts.fresh);
    let mut todo: Vec<_> = round.into_iter().zip(todo).collect();
    todo.sort_by_key(|(r, _)| *r);
    let todo: Vec<(usize, &JobConfig)> = todo.into_iter().map(|(_, t)| t).collect();
    shared_inputs(todo.iter().map(|(_, j)| *j), &cache)?;
    submit_todo(
        &mut experiments,
        &todo,
        &cache,
        opts,
        &mut tracked,
        &mut summary,
    )?;
    drop(locks);
    if summary.in_flight > 0 {
        let then = if opts.wait {
            "waiting for them"
        } else {
            "not resubmitted"
        };
        eprintln!(
            "{} jobs are queued or running in earlier arrays: {then}",
            summary.in_flight
        );
    }
    if opts.wait {
        wait(&mut experiments, &mut tracked, opts.poll_s, &mut summary)?;
        super::pretrained::forget_finished_twins(jobs, &opts.out);
    }
    Ok(summary)
}

/// Submits one array per experiment for its jobs in `todo` (experiment index, job),
/// tracking each task.
fn submit_todo(
    experiments: &mut [Experiment],
    todo: &[(usize, &JobConfig)],
    cache: &Path,
    opts: &SlurmOptions,
    tracked: &mut Vec<Tracked>,
    summary: &mut SlurmSummary,
) -> anyhow::Result<()> {
    for (e, exp) in experiments.iter_mut().enumerate() {
        let mine: Vec<&JobConfig> = todo
            .iter()
            .filter(|(x, _)| *x == e)
            .map(|(_, j)| *j)
            .collect();
        if !mine.is_empty() {
            let array = submit(exp, &mine, cache, opts)?;
            tracked.extend(mine.iter().enumerate().map(|(task, j)| Tracked {
                experiment: e,
                submission: exp.subs.len() - 1,
                task,
                job: (*j).clone(),
                state: None,
            }));
            summary.submitted += mine.len();
            summary.arrays.push(array);
        }
    }
    Ok(())
}

/// The latest array task of `j` in its experiment's submissions, as (submission, task),
/// with its state now.
fn latest_attempt(
    exp: &Experiment,
    j: &JobConfig,
    arrays: &mut Arrays,
) -> anyhow::Result<Option<(usize, usize, TaskState)>> {
    let latest = exp.subs.iter().enumerate().rev().find_map(|(s, sub)| {
        let task = sub.ids.iter().position(|id| *id == j.id)?;
        Some((s, task))
    });
    match latest {
        Some((s, task)) => Ok(Some((s, task, current_state(&exp.subs[s], task, arrays)?))),
        None => Ok(None),
    }
}

/// The index in `experiments` of `j`'s experiment, opened the first time: its
/// submission lock taken (waiting for another run's) into `locks`, its submissions read.
fn open_experiment<'a>(
    j: &'a JobConfig,
    out: &Path,
    experiments: &mut Vec<Experiment>,
    by_name: &mut BTreeMap<&'a str, usize>,
    locks: &mut Vec<super::claim::Claim>,
) -> anyhow::Result<usize> {
    if let Some(&e) = by_name.get(j.experiment.as_str()) {
        return Ok(e);
    }
    let dir = absolute(&out.join(&j.experiment))?;
    let store = Store { dir: dir.clone() };
    locks.push(super::claim::claim_waiting(
        &store,
        "slurm-submission",
        &mut |pid| {
            eprintln!(
                "waiting for another run (pid {pid}) to finish submitting {}",
                j.experiment
            )
        },
    )?);
    experiments.push(Experiment {
        subs: submissions(&dir)?,
        store: Store { dir },
    });
    by_name.insert(&j.experiment, experiments.len() - 1);
    Ok(experiments.len() - 1)
}

/// Submits the jobs `mine` of the experiment `exp` as one array (their configs saved,
/// the script written beside the earlier ones) and records it in `submissions.json`;
/// returns the array's id.
fn submit(
    exp: &mut Experiment,
    mine: &[&JobConfig],
    cache: &Path,
    opts: &SlurmOptions,
) -> anyhow::Result<String> {
    for j in mine {
        exp.store.save_config(j)?;
    }
    std::fs::create_dir_all(log_dir(&exp.store.dir))?;
    let experiment = &mine[0].experiment;
    let ids: Vec<&str> = mine.iter().map(|j| j.id.as_str()).collect();
    let text = script(&exp.store.dir, experiment, &ids, cache, opts)?;
    let path = slurm_dir(&exp.store.dir).join(format!("submit-{}.sbatch", exp.subs.len() + 1));
    write_atomic(&path, text.as_bytes())?;
    let array = sbatch(&path)?;
    eprintln!(
        "submitted {} jobs of {experiment} as Slurm array {array}: {}; logs in {}",
        ids.len(),
        path.display(),
        log_dir(&exp.store.dir).display()
    );
    exp.subs.push(Submission {
        array: array.clone(),
        script: path,
        ids: ids.iter().map(|s| s.to_string()).collect(),
        outcomes: BTreeMap::new(),
    });
    save_submissions(&exp.store.dir, &exp.subs)?;
    Ok(array)
}

/// A bar of the `n` tasks ended, on a terminal only.
fn progress_bar(n: usize) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let b = ProgressBar::new(n as u64);
        b.set_style(
            ProgressStyle::with_template(
                "[{bar:30}] {pos}/{len} Slurm tasks ended, {elapsed} {msg}",
            )
            .expect("template"),
        );
        b
    })
}

/// Waits until every tracked task has ended, with a progress bar of ended tasks; keeps
/// every final state in `submissions.json` and lists the failures in `summary`.
fn wait(
    experiments: &mut [Experiment],
    tracked: &mut [Tracked],
    poll_s: f64,
    summary: &mut SlurmSummary,
) -> anyhow::Result<()> {
    let bar = progress_bar(tracked.len());
    let say = |line: String| match &bar {
        Some(b) => b.println(line),
        None => eprintln!("{line}"),
    };
    if bar.is_none() {
        eprintln!("waiting for {} Slurm tasks", tracked.len());
    }
    let mut ended = vec![false; tracked.len()];
    loop {
        let mut arrays = Arrays::new();
        for (t, done) in tracked.iter_mut().zip(&mut ended) {
            if *done {
                continue;
            }
            let exp = &mut experiments[t.experiment];
            let sub = &mut exp.subs[t.submission];
            let state = current_state(sub, t.task, &mut arrays)?;
            t.state = Some(state.clone());
            if state.active() {
                continue;
            }
            *done = true;
            sub.outcomes.insert(t.task, state.clone());
            save_submissions(&exp.store.dir, &exp.subs)?;
            // A task Slurm forgot before we looked succeeded if its result did.
            let ok = matches!(state.state.as_str(), "COMPLETED" | "GONE")
                && exp.store.finished(&t.job.id).is_some();
            if ok {
                say(format!(
                    "done   {} (task {})",
                    label(&t.job),
                    exp.subs[t.submission].task_name(t.task)
                ));
            } else {
                let f = failure(exp, t);
                say(format!("FAILED {f}"));
                summary.failed.push(f);
            }
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
        if ended.iter().all(|d| *d) {
            break;
        }
        if let Some(b) = &bar {
            let count = |s: &str| {
                tracked
                    .iter()
                    .zip(&ended)
                    .filter(|(t, d)| !**d && t.state.as_ref().is_some_and(|x| x.state == s))
                    .count()
            };
            b.set_message(format!(
                "({} running, {} pending, {} failed)",
                count("RUNNING"),
                count("PENDING"),
                summary.failed.len()
            ));
        }
        std::thread::sleep(std::time::Duration::from_secs_f64(poll_s));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(())
}
