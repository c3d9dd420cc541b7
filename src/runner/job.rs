//! A job: one method, one seed, one sweep point; its stable id; and `run_job`, the one
//! function the runner, the `dqaas job` worker (and a cluster array task) call.

use crate::demo::expert::{Policy, ScriptedChase};
use crate::demo::learned::{train_chase_expert, LearnedChase};
use crate::demo::record::{record_chase, SplitSizes};
use crate::demo::{format, Dataset};
use crate::env::chase::{Chase, ChaseConfig};
use crate::learn::eval::EvalMetrics;
use crate::learn::method::{Method, MethodName};
use crate::learn::train::{LearnerConfig, Task, Timings, Trainer};
use crate::spec::{ExpertKind, Settings, TaskKind};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything needed to run one job, resolved: what `dqaas job` reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobConfig {
    /// Stable id: a hash of the experiment, method, seed index, base seed, sweep point,
    /// settings and [`crate::learn::NUMERICS_VERSION`].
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
    /// The sweep point, as `key=value` labels.
    pub point: Vec<String>,
    /// Resolved settings.
    pub settings: Settings,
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
            "base_seed": base_seed, "point": point, "settings": settings,
            "numerics": crate::learn::NUMERICS_VERSION,
        });
        let hash = blake3::hash(content.to_string().as_bytes());
        let id = hash.to_hex()[..16].to_string();
        let seed_hash = blake3::hash(format!("dqaas-seed:{base_seed}:{seed_index}").as_bytes());
        let seed = u64::from_le_bytes(seed_hash.as_bytes()[..8].try_into().expect("8 bytes"));
        Self {
            id,
            experiment: experiment.into(),
            method,
            seed_index,
            seed,
            point,
            settings,
        }
    }

    /// Row label in tables: the method, and the sweep point if any.
    pub fn row_label(&self) -> String {
        crate::report::row_label(self.method.as_str(), &self.point)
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
    /// Wall time of the job in seconds.
    pub wall_s: f64,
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
}

/// The source environment and expert of a job's demonstrations, hashed for the cache.
fn demo_key(s: &Settings) -> String {
    let key = serde_json::json!({
        "task": s.task.kind, "ratio": s.task.source_ratio, "max_steps": s.task.max_steps,
        "expert": s.demos.expert, "episodes": s.demos.episodes, "seed": s.demos.seed,
        "expert_steps": (s.demos.expert == ExpertKind::Dqn).then_some(s.demos.expert_steps),
        "numerics": (s.demos.expert == ExpertKind::Dqn).then_some(crate::learn::NUMERICS_VERSION),
        "format": format::FORMAT_VERSION,
    });
    blake3::hash(key.to_string().as_bytes()).to_hex()[..16].to_string()
}

/// The demonstrations of a job and the file they live in: the spec's file, or a cached
/// dataset generated once per configuration (with the DQN expert's networks beside it).
pub fn demonstrations(s: &Settings, cache: &Path) -> anyhow::Result<(Dataset, PathBuf)> {
    if let Some(p) = &s.demos.path {
        let path = PathBuf::from(p);
        let data = format::load(&path).with_context(|| format!("demos.path = {p:?}"))?;
        return Ok((data, path));
    }
    let path = cache.join(format!("{}.dqd", demo_key(s)));
    let complete = s.demos.expert == ExpertKind::Scripted || LearnedChase::file(&path).exists();
    if complete {
        if let Ok(d) = format::load(&path) {
            return Ok((d, path));
        }
    }
    let data = generate(s, &path)?;
    Ok((data, path))
}

/// Records the demonstrations a spec asks for and saves them to `path`.
fn generate(s: &Settings, path: &Path) -> anyhow::Result<Dataset> {
    let cfg = ChaseConfig {
        ratio: s.task.source_ratio,
        max_steps: s.task.max_steps,
        ..ChaseConfig::default()
    };
    let (n, seed) = (s.demos.episodes, s.demos.seed);
    let sizes = SplitSizes::paper(n);
    let episodes_error = |e: String| anyhow::anyhow!("demos.episodes = {n}: {e}");
    let data = match s.demos.expert {
        ExpertKind::Scripted => record_chase(cfg, &mut ScriptedChase, "scripted", n, sizes, seed)
            .map_err(episodes_error)?,
        ExpertKind::Dqn => {
            let (mut expert, _) = train_chase_expert(cfg, s.demos.expert_steps, seed)?;
            let name = format!("dqn ({} steps)", s.demos.expert_steps);
            let data =
                record_chase(cfg, &mut expert, &name, n, sizes, seed).map_err(episodes_error)?;
            expert.save(path)?;
            data
        }
    };
    format::save(&data, path)?;
    Ok(data)
}

/// Runs one job to its result; failures become a `failed` result, never a panic.
pub fn run_job(
    job: &JobConfig,
    paths: &JobPaths,
    on_checkpoint: &mut dyn FnMut(&EvalMetrics),
) -> JobResult {
    let start = std::time::Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train_job(job, paths, on_checkpoint)
    }))
    .unwrap_or_else(|p| {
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
        wall_s: start.elapsed().as_secs_f64(),
        dqaas_version: env!("CARGO_PKG_VERSION").into(),
        git_rev: env!("BUILD_GIT_REVISION").into(),
    }
}

fn train_job(
    job: &JobConfig,
    paths: &JobPaths,
    on_checkpoint: &mut dyn FnMut(&EvalMetrics),
) -> anyhow::Result<crate::learn::train::TrainOutcome> {
    let s = &job.settings;
    let (data, demo_file) = demonstrations(s, &paths.demo_cache)?;
    let task = target_task(s, &data, &demo_file)?;
    let learner = LearnerConfig {
        train: s.train.clone(),
        network: s.network,
        replay: s.replay,
    };
    let method = Method::new(job.method, s.loss);
    let mut trainer = Trainer::new(learner, method, task, job.seed);
    let dir = &paths.checkpoints;
    let mut save_error = None;
    let out = trainer.run(&mut |m, nets| {
        std::fs::create_dir_all(dir).ok();
        let file = dir.join(format!("step-{}.bpk", m.step));
        if let Err(e) = burn::module::Module::save_file(nets.clone(), &file) {
            save_error.get_or_insert(format!("saving {}: {e:?}", file.display()));
        }
        on_checkpoint(m);
    })?;
    if let Some(e) = save_error {
        anyhow::bail!(e);
    }
    Ok(out)
}

/// The target-training task of a job: the target environment, the two predators as
/// learners, and the expert's prey (scripted, or the DQN expert saved beside
/// `demo_file`).
pub fn target_task<'a>(
    s: &Settings,
    data: &'a Dataset,
    demo_file: &Path,
) -> anyhow::Result<Task<'a, Chase>> {
    let TaskKind::Chase2vs1 = s.task.kind;
    // The prey keeps the expert's policy while the predators learn.
    let fixed: Box<dyn Policy<Chase>> = if data.meta.expert.starts_with("dqn") {
        Box::new(LearnedChase::load(demo_file)?)
    } else {
        Box::new(ScriptedChase)
    };
    let env_cfg = ChaseConfig {
        ratio: s.task.target_ratio,
        max_steps: s.task.max_steps,
        ..ChaseConfig::default()
    };
    Ok(Task {
        env: Chase::new(env_cfg),
        learners: vec![0, 1],
        fixed,
        demos: Some(data),
        eval_initials: Vec::new(),
    })
}
