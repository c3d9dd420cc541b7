//! A job: one method, one seed, one sweep point; its stable id; and `run_job`, the one
//! function the runner, the `dqaas job` worker (and a cluster array task) call.

use crate::demo::Dataset;
use crate::env::MultiAgentEnv;
use crate::learn::cds::family::CdsFamily;
use crate::learn::cds::method::CdsMethod;
use crate::learn::dq::family::{DqConfig, DqFamily};
use crate::learn::dq::method::Method;
use crate::learn::eval::EvalMetrics;
use crate::learn::family::{Family, Resumable};
use crate::learn::method::MethodName;
use crate::learn::train::{Pretraining, Timings, TrainOutcome, Trainer};
use crate::spec::Settings;
use crate::tasks::{with_task, TaskDef, Visit};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything needed to run one job, resolved: what `dqaas job` reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobConfig {
    /// Stable id: a hash of the experiment, method, seed index, base seed, sweep point,
    /// settings and the numerics version of its family ([`MethodName::numerics`]).
    pub id: String,
    /// Experiment name.
    pub experiment: String,
    /// Method.
    pub method: MethodName,
    /// Seed index within the spec's seeds.
    pub seed_index: u64,
    /// The seed the job runs with, derived from the spec's base seed and the seed index
    /// only, so all methods and sweep points of seed index `i` share initial networks and
    /// exploration noise (paired comparisons, as the paper's identical pre-trained rows of
    /// DQfD/DQfAD and DQAS/DQAAS show).
    pub seed: u64,
    /// The spec's base seed (`seed`) the job's seed derives from (0 in job files written
    /// before it was recorded, the default).
    #[serde(default)]
    pub base_seed: u64,
    /// The sweep point, as `key=value` labels.
    pub point: Vec<String>,
    /// Resolved settings.
    pub settings: Settings,
}

/// Keys added after the first results, each with the value that keeps the behaviour from
/// before it (`[table, key]`, value).
fn later_keys() -> [([&'static str; 2], serde_json::Value); 14] {
    use serde_json::{json, Value};
    [
        (["train", "finetune_lr"], Value::Null),
        (["loss", "finetune_sup"], Value::Null),
        (["loss", "l2_form"], json!("sum_squares")),
        (["loss", "rows"], json!("all")),
        (["loss", "coverage"], json!("clamp")),
        (["replay", "target_demos"], json!("from_start")),
        (["cds", "new_priority"], json!("max")),
        (["cds", "burn_in_episodes"], json!(0)),
        (["cds", "predictor_sample"], json!("latest")),
        (["cds", "epsilon_start"], json!(0.2)),
        (["cds", "epsilon_end"], json!(0.02)),
        (["cds", "epsilon_decay_steps"], json!(100_000)),
        (["cds", "finetune_lr"], Value::Null),
        (["train", "pretraining"], json!("per_seed")),
    ]
}

/// The settings as job ids hash them: without the [`later_keys`] that hold their earlier
/// behaviour, so that jobs which do not use a new key keep their ids (and their results).
fn id_settings(settings: &Settings) -> serde_json::Value {
    let mut v = serde_json::to_value(settings).expect("settings serialise");
    // A fine-tuning value equal to the one it overrides changes nothing: hash it as unset.
    for (table, key, base) in [
        ("loss", "finetune_sup", "sup"),
        ("train", "finetune_lr", "lr"),
        ("cds", "finetune_lr", "lr"),
    ] {
        if let Some(t) = v.get_mut(table).and_then(|t| t.as_object_mut()) {
            if t.get(key).is_some_and(|x| Some(x) == t.get(base)) {
                t.insert(key.into(), serde_json::Value::Null);
            }
        }
    }
    for ([table, key], old) in later_keys() {
        if let Some(t) = v.get_mut(table).and_then(|t| t.as_object_mut()) {
            if t.get(key) == Some(&old) {
                t.remove(key);
            }
        }
    }
    v
}

impl JobConfig {
    /// A job with its id derived from its content and its seed from `(base_seed,
    /// seed_index)`, so results depend neither on `--jobs` nor on order.
    pub fn new(
        experiment: &str,
        method: MethodName,
        seed_index: u64,
        base_seed: u64,
        point: Vec<String>,
        settings: Settings,
    ) -> Self {
        let content = serde_json::json!({
            "experiment": experiment, "method": method, "seed_index": seed_index,
            "base_seed": base_seed, "point": point, "settings": id_settings(&settings),
            "numerics": method.numerics(),
        });
        let hash = blake3::hash(content.to_string().as_bytes());
        let id = hash.to_hex()[..16].to_string();
        let seed = job_seed(base_seed, seed_index);
        Self {
            id,
            experiment: experiment.into(),
            method,
            seed_index,
            seed,
            base_seed,
            point,
            settings,
        }
    }

    /// What the job computes, whatever experiment or sweep point asks for it: a hash of
    /// the method, its numerics version, the seed and the settings. Two jobs with the same
    /// work give the same result (runs are deterministic), which lets one experiment reuse
    /// another's finished job ([`super::reuse`]).
    pub fn work(&self) -> String {
        self.work_from(self.method, self.seed)
    }

    /// The hash of [`JobConfig::work`] for `method`, its networks and pre-training drawn
    /// from `seed`.
    fn work_from(&self, method: MethodName, seed: u64) -> String {
        let content = serde_json::json!({
            "method": method, "numerics": method.numerics(),
            "seed": seed, "settings": id_settings(&self.settings),
        });
        blake3::hash(content.to_string().as_bytes()).to_hex()[..16].to_string()
    }

    /// Whether this job's id and seed are the ones the current code gives its content:
    /// false for a job file written under another numerics version or id rule, whose
    /// numbers the current code would not reproduce.
    pub fn current(&self) -> bool {
        let now = Self::new(
            &self.experiment,
            self.method,
            self.seed_index,
            self.base_seed,
            self.point.clone(),
            self.settings.clone(),
        );
        now.id == self.id && now.seed == self.seed
    }

    /// The seed the job's networks and pre-training draw from, and the seed of its target
    /// training when that differs: seed index 0's for a pre-training shared by the seeds
    /// (`train.pretraining`), for the methods that pre-train.
    pub fn seeds(&self) -> (u64, Option<u64>) {
        if self.shares_seeds_pretraining() && self.seed_index != 0 {
            (job_seed(self.base_seed, 0), Some(self.seed))
        } else {
            (self.seed, None)
        }
    }

    /// The name of the pre-training this job shares with other jobs: with the other seeds
    /// (`train.pretraining = "shared"`) and with its twin method, which pre-trains the same
    /// ([`MethodName::twin`]). A hash of what pre-training computes from: the pair's first
    /// method, the seed it draws from (seed index 0's when shared; target training's is
    /// not part of it) and the settings. `None` for a job whose pre-training no other job
    /// computes.
    pub fn shared_pretraining(&self) -> Option<String> {
        let twin = self.method.twin();
        if !self.method.uses_demos() || (twin.is_none() && !self.shares_seeds_pretraining()) {
            return None;
        }
        let method = twin.map_or(self.method, |t| t.min(self.method));
        Some(self.work_from(method, self.seeds().0))
    }

    /// Whether the seeds share this job's pre-training (`train.pretraining = "shared"`):
    /// the cached pre-training then serves later runs too, while one only twins share is
    /// removed once both have finished.
    pub fn shares_seeds_pretraining(&self) -> bool {
        self.settings.train.pretraining == Pretraining::Shared && self.method.uses_demos()
    }

    /// Row label in tables: the method, and the sweep point if any.
    pub fn row_label(&self) -> String {
        row_label(self.method.as_str(), &self.point)
    }
}

/// The seed of seed index `seed_index` under the spec's base seed.
fn job_seed(base_seed: u64, seed_index: u64) -> u64 {
    let hash = blake3::hash(format!("dqaas-seed:{base_seed}:{seed_index}").as_bytes());
    u64::from_le_bytes(hash.as_bytes()[..8].try_into().expect("8 bytes"))
}

/// A row's label: the method, and the sweep point if any.
pub fn row_label(method: &str, point: &[String]) -> String {
    if point.is_empty() {
        method.to_string()
    } else {
        format!("{method} [{}]", point.join(", "))
    }
}

/// What a job produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    /// The job.
    pub config: JobConfig,
    /// `ok` or `failed`.
    pub status: String,
    /// Why it failed.
    pub error: Option<String>,
    /// Metrics per checkpoint (empty when failed).
    pub checkpoints: Vec<EvalMetrics>,
    /// Metrics at every evaluation, for learning curves (empty when failed).
    pub curve: Vec<EvalMetrics>,
    /// Where the time went.
    pub timings: Option<Timings>,
    /// Target steps per second, updates included.
    pub target_steps_per_s: Option<f64>,
    /// Peak heap bytes the job held (its thread's live allocations; absent when the
    /// process does not count, as in library use without [`crate::memory::Counting`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_heap_bytes: Option<u64>,
    /// Wall time of the job in seconds.
    pub wall_s: f64,
    /// `<experiment>/<id>` of the identical finished job this result was copied from
    /// ([`super::reuse`]); absent when the job ran itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reused_from: Option<String>,
    /// dqaas version.
    pub dqaas_version: String,
    /// Git revision dqaas was built from (`unknown` outside git).
    pub git_rev: String,
}

/// Where a job finds shared inputs and puts its files.
#[derive(Clone, Debug)]
pub struct JobPaths {
    /// Directory of generated demonstrations, keyed by config hash.
    pub demo_cache: PathBuf,
    /// Directory for this job's network checkpoints.
    pub checkpoints: PathBuf,
    /// Directory of the pre-trainings that seeds share ([`JobConfig::shared_pretraining`]),
    /// each computed by the first job that needs it; `None`: every job pre-trains itself
    /// (as `dqaas verify` does, which checks the computation).
    pub pretrained: Option<PathBuf>,
}

/// The demonstrations of a job and the file they live in: the spec's file, or a cached
/// dataset generated once per configuration (telling `note` how that goes).
pub fn demonstrations(
    s: &Settings,
    cache: &Path,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<(Dataset, PathBuf)> {
    crate::tasks::demonstrations(&s.task, &s.demos, cache, note)
}

/// Prints a progress note of a long step on stderr, beside the jobs' progress lines.
pub fn note_on_stderr(line: &str) {
    eprintln!("{line}");
}

/// Runs one job to its result; failures become a `failed` result, never a panic.
pub fn run_job(
    job: &JobConfig,
    paths: &JobPaths,
    on_checkpoint: &mut dyn FnMut(&EvalMetrics),
) -> JobResult {
    let start = std::time::Instant::now();
    let (outcome, peak_heap_bytes) = crate::memory::peak_of(|| {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            train_job(job, paths, on_checkpoint)
        }))
    });
    let outcome = outcome.unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
        Err(anyhow::anyhow!("panicked: {}", msg.unwrap_or_default()))
    });
    let (status, error, checkpoints, curve, timings, sps) = match outcome {
        Ok(o) => (
            "ok",
            None,
            o.checkpoints,
            o.curve,
            Some(o.timings),
            Some(o.target_steps_per_s),
        ),
        Err(e) => (
            "failed",
            Some(format!("{e:#}")),
            Vec::new(),
            Vec::new(),
            None,
            None,
        ),
    };
    JobResult {
        config: job.clone(),
        status: status.into(),
        error,
        checkpoints,
        curve,
        timings,
        target_steps_per_s: sps,
        peak_heap_bytes,
        wall_s: start.elapsed().as_secs_f64(),
        reused_from: None,
        dqaas_version: env!("CARGO_PKG_VERSION").into(),
        git_rev: env!("BUILD_GIT_REVISION").into(),
    }
}

fn train_job(
    job: &JobConfig,
    paths: &JobPaths,
    on_checkpoint: &mut dyn FnMut(&EvalMetrics),
) -> anyhow::Result<TrainOutcome> {
    with_task(
        &job.settings.task,
        Train {
            job,
            paths,
            on_checkpoint,
        },
    )
}

/// Trains one job in its task: demonstrations, target task, both phases, checkpoints.
struct Train<'a, 'b> {
    job: &'a JobConfig,
    paths: &'a JobPaths,
    on_checkpoint: &'b mut dyn FnMut(&EvalMetrics),
}

impl Visit for Train<'_, '_> {
    type Out = anyhow::Result<TrainOutcome>;

    fn visit<T: TaskDef>(self, task: &T) -> Self::Out {
        let (job, s) = (self.job, &self.job.settings);
        // `dqaas run` generates the demonstrations before the jobs; a lone `dqaas job`
        // worker may have to, and its log should say so.
        let (data, demo_file) =
            task.demonstrations(&s.demos, &self.paths.demo_cache, &mut note_on_stderr)?;
        let target = task.target(&data, &demo_file)?;
        let (dir, on_checkpoint) = (&self.paths.checkpoints, self.on_checkpoint);
        match job.method {
            MethodName::Dq(name) => {
                let learner = DqConfig {
                    train: s.train.clone(),
                    network: s.network,
                    replay: s.replay,
                };
                let method = Method::new(name, s.loss);
                let (seed, target_seed) = job.seeds();
                let trainer = DqFamily::trainer(learner, method, target, seed).with_eval(s.eval);
                let trainer = with_seed(trainer, target_seed);
                train_saving(pretrained(trainer, job, self.paths)?, dir, on_checkpoint)
            }
            MethodName::Cds(name) => {
                let cds = s.cds.ok_or_else(|| {
                    anyhow::anyhow!("job {}: a CDS job without its [cds] settings", job.id)
                })?;
                let method = CdsMethod::new(name, s.loss);
                let (seed, target_seed) = job.seeds();
                let trainer = CdsFamily::trainer(s.train.clone(), cds, method, target, seed)
                    .with_eval(s.eval);
                let trainer = with_seed(trainer, target_seed);
                train_saving(pretrained(trainer, job, self.paths)?, dir, on_checkpoint)
            }
        }
    }
}

/// `trainer`, pre-trained from the cache when another job shares its pre-training
/// ([`JobConfig::shared_pretraining`]; computed and cached here if not there yet).
fn pretrained<'t, E: MultiAgentEnv + Clone, F: Resumable>(
    mut trainer: Trainer<'t, E, F>,
    job: &JobConfig,
    paths: &JobPaths,
) -> anyhow::Result<Trainer<'t, E, F>> {
    if let Some((root, name)) = paths.pretrained.as_ref().zip(job.shared_pretraining()) {
        if let Some(warning) = trainer.pretrain_cached(&root.join(name))? {
            note_on_stderr(&format!("job {}: {warning}", job.id));
        }
    }
    Ok(trainer)
}

/// `trainer`, with target training on `target_seed`'s generator when given.
fn with_seed<'a, E: MultiAgentEnv + Clone, F: Family>(
    trainer: Trainer<'a, E, F>,
    target_seed: Option<u64>,
) -> Trainer<'a, E, F> {
    match target_seed {
        Some(seed) => trainer.with_target_seed(seed),
        None => trainer,
    }
}

/// Runs both phases of `trainer`, saving the networks at every checkpoint to `dir`.
fn train_saving<E: MultiAgentEnv + Clone, F: Family>(
    mut trainer: Trainer<'_, E, F>,
    dir: &Path,
    on_checkpoint: &mut dyn FnMut(&EvalMetrics),
) -> anyhow::Result<TrainOutcome> {
    let mut save_error = None;
    let out = trainer.run(&mut |m, nets| {
        std::fs::create_dir_all(dir).ok();
        let file = dir.join(format!("step-{}.bpk", m.step));
        if let Err(e) = burn::module::Module::save_file(nets.clone(), &file) {
            save_error.get_or_insert(format!(
                "saving {}: {e}; free space (or fix the permissions) and rerun: finished jobs are kept",
                file.display()
            ));
        }
        on_checkpoint(m);
    })?;
    if let Some(e) = save_error {
        anyhow::bail!(e);
    }
    Ok(out)
}
