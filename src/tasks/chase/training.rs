//! Training the chase expert for long: the learning curve of its training episodes (CSV
//! and figure), periodic snapshots it resumes from exactly, and the key under which a
//! finished expert is stored (`data/experts/chase/<key>.bpk`) and found again.

use super::env::{Chase, ChaseConfig};
use super::learned::LearnedChase;
use crate::env::{MultiAgentEnv, Nobody};
use crate::figure::{err, register_font};
use crate::learn::dq::family::{DqConfig, DqFamily};
use crate::learn::dq::method::{DqMethodName, LossWeights, Method};
use crate::learn::eval::EvalMetrics;
use crate::learn::task::{Score, Task};
use crate::learn::train::{TrainConfig, Trainer};
use plotters::prelude::*;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the expert's training recipe (epsilon schedule, evaluation states, budgets
/// besides `steps`): part of [`expert_key`], bumped when the recipe changes.
const RECIPE_VERSION: u32 = 1;

/// Episodes played at once by the expert's training: snapshots and curve points fall on
/// multiples of it, so where they fall never changes the numbers.
pub const EXPERT_PARALLEL_ENVS: usize = 8;

/// The key of the expert trained in `cfg` for `steps` steps from `seed`: a hash of
/// everything its networks depend on (environment, budget, seed, recipe and
/// [`crate::learn::dq::NUMERICS_VERSION`]).
pub fn expert_key(cfg: &ChaseConfig, steps: usize, seed: u64) -> String {
    let key = serde_json::json!({
        "task": "chase_2vs1 expert", "env": cfg, "steps": steps, "seed": seed,
        "recipe": RECIPE_VERSION, "numerics": crate::learn::dq::NUMERICS_VERSION,
    });
    blake3::hash(key.to_string().as_bytes()).to_hex()[..16].to_string()
}

/// The environment variable naming the data directory [`experts_dir`] reads.
pub const DATA_ENV_VAR: &str = "DQAAS_DATA";

/// Where committed experts live: `$DQAAS_DATA/experts/chase` when set, else
/// `data/experts/chase` under the current directory when it exists, else the one in the
/// source tree this binary was built from.
pub fn experts_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(DATA_ENV_VAR) {
        return PathBuf::from(d).join("experts/chase");
    }
    let here = PathBuf::from("data/experts/chase");
    if here.is_dir() {
        return here;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/experts/chase")
}

/// The network file of the expert with `key` in `dir`.
pub fn expert_file(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{key}.bpk"))
}

/// One point of the expert's learning curve: its training episodes (epsilon-greedy)
/// finished since the previous point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Environment steps so far.
    pub step: usize,
    /// Episodes finished since the previous point.
    pub episodes: usize,
    /// Share of them ending in a capture.
    pub capture_rate: f64,
    /// Their mean length in steps.
    pub mean_length: f64,
    /// Mean episode return of a predator (both averaged).
    pub predator_return: f64,
    /// Mean episode return of the prey.
    pub prey_return: f64,
}

/// How a long expert training reports and saves its progress.
#[derive(Clone, Debug)]
pub struct ExpertOutput {
    /// Directory of `curve.csv`, `curve.png` and the snapshots.
    pub dir: PathBuf,
    /// Steps between curve points (a multiple of [`EXPERT_PARALLEL_ENVS`]).
    pub log_every: usize,
    /// Steps between snapshots (a multiple of `log_every`).
    pub snapshot_every: usize,
}

impl ExpertOutput {
    /// Whether curve points and snapshots fall where they change no number: an error
    /// naming the flag (`--log-every`, `--snapshot-every`) and what it expects.
    pub fn check(&self) -> Result<(), String> {
        let n = EXPERT_PARALLEL_ENVS;
        if self.log_every == 0 || !self.log_every.is_multiple_of(n) {
            return Err(format!(
                "--log-every: expected a positive multiple of {n} (episodes played at once), found {}",
                self.log_every
            ));
        }
        if self.snapshot_every == 0 || !self.snapshot_every.is_multiple_of(self.log_every) {
            return Err(format!(
                "--snapshot-every: expected a positive multiple of --log-every ({}), found {}",
                self.log_every, self.snapshot_every
            ));
        }
        Ok(())
    }
}

/// What a finished expert training reports.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExpertReport {
    /// The expert's key ([`expert_key`]).
    pub key: String,
    /// The source environment.
    pub env: ChaseConfig,
    /// Training steps.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
    /// Greedy play on 100 random initial states after training.
    pub eval: EvalMetrics,
    /// The learning curve (empty without an [`ExpertOutput`]).
    pub curve: Vec<CurvePoint>,
    /// Wall time of this process's share of the training, in seconds.
    pub seconds: f64,
    /// The step this process resumed from (0: from scratch).
    pub resumed_from: usize,
}

/// What a snapshot directory's pointer file says (the curve so far is in the snapshot,
/// in binary, so that it resumes to the last bit).
#[derive(Serialize, Deserialize)]
struct SnapshotPointer {
    key: String,
    step: usize,
    dir: String,
}

const POINTER: &str = "snapshot.json";
const CURVE_FILE: &str = "curve.postcard";

/// A DQN trainer of the expert: every agent learns, from scratch, epsilon decaying over
/// the first half of `steps`, evaluated on 100 initial states of its own.
fn expert_trainer(cfg: ChaseConfig, steps: usize, seed: u64) -> Trainer<'static, Chase, DqFamily> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let env = Chase::new(cfg);
    let eval_initials = (0..100).map(|_| env.sample_initial(&mut rng)).collect();
    let task = Task {
        env,
        learners: vec![0, 1, 2],
        fixed: Box::new(Nobody),
        demos: None,
        eval_initials,
        score: Score::SuccessRate,
    };
    let train = TrainConfig {
        pretrain_updates: 0,
        target_steps: steps,
        eval_every: steps.max(1),
        curve_every: 0,
        parallel_envs: EXPERT_PARALLEL_ENVS,
        epsilon_start: 1.0,
        epsilon_end: 0.05,
        epsilon_decay_steps: steps / 2,
        ..TrainConfig::default()
    };
    let config = DqConfig {
        train,
        ..DqConfig::default()
    };
    let method = Method::new(DqMethodName::Dqn, LossWeights::default());
    DqFamily::trainer(config, method, task, seed)
}

/// Restores `trainer` from the snapshot in `o.dir` when it is of the expert `key`, and
/// returns the learning curve so far (empty when starting afresh).
fn resume(
    trainer: &mut Trainer<'static, Chase, DqFamily>,
    o: &ExpertOutput,
    key: &str,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<Vec<CurvePoint>> {
    o.check().map_err(|e| anyhow::anyhow!(e))?;
    let Some(p) = read_pointer(&o.dir)? else {
        return Ok(Vec::new());
    };
    if p.key != key {
        note(&format!(
            "  DQN expert: the snapshot in {} is of another expert ({}); starting afresh",
            o.dir.display(),
            p.key
        ));
        return Ok(Vec::new());
    }
    let snap = o.dir.join(&p.dir);
    trainer.restore(&snap)?;
    let file = snap.join(CURVE_FILE);
    let bytes =
        std::fs::read(&file).map_err(|e| anyhow::anyhow!("reading {}: {e}", file.display()))?;
    let curve = postcard::from_bytes(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: expected a learning curve: {e}", file.display()))?;
    note(&format!(
        "  DQN expert: resuming from the snapshot at step {} in {}",
        p.step,
        o.dir.display()
    ));
    Ok(curve)
}

/// Trains the chase expert: independent Double DQNs for both predators and the prey in
/// the source environment `cfg`, from random initial states, for `steps` steps. With
/// `out`, logs the learning curve there, snapshots every `snapshot_every` steps and, when
/// a snapshot of the same expert is there, resumes from it (same final networks as an
/// uninterrupted run). `note` hears a progress line every tenth of the steps.
pub fn train_chase_expert(
    cfg: ChaseConfig,
    steps: usize,
    seed: u64,
    out: Option<&ExpertOutput>,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<(LearnedChase, ExpertReport)> {
    let key = expert_key(&cfg, steps, seed);
    let mut trainer = expert_trainer(cfg, steps, seed);
    let mut curve = match out {
        Some(o) => resume(&mut trainer, o, &key, note)?,
        None => Vec::new(),
    };
    let resumed_from = trainer.steps();
    let start = std::time::Instant::now();
    // Progress lines every tenth, rounded to whole rounds of parallel episodes.
    let tenth = steps
        .div_ceil(10)
        .next_multiple_of(EXPERT_PARALLEL_ENVS)
        .max(1);
    let log_every = out.map_or(steps.max(1), |o| o.log_every);
    while trainer.steps() < steps {
        let now = trainer.steps();
        let next = ((now / log_every + 1) * log_every)
            .min((now / tenth + 1) * tenth)
            .min(steps);
        trainer.train_to(next)?;
        let done = trainer.steps();
        if done.is_multiple_of(tenth) || done == steps {
            note(&format!(
                "  DQN expert: {done}/{steps} training steps ({:.0}%) in {:.0} s",
                100.0 * done as f64 / steps.max(1) as f64,
                start.elapsed().as_secs_f64()
            ));
        }
        let Some(o) = out else { continue };
        if done.is_multiple_of(o.log_every) || done == steps {
            curve.push(curve_point(done, trainer.take_episode_stats()));
            write_curve(&o.dir, &curve)?;
        }
        if done.is_multiple_of(o.snapshot_every) && done < steps {
            write_snapshot(&trainer, &o.dir, &key, &curve)?;
            plot_curve(&o.dir.join("curve.png"), &curve)?;
        }
    }
    let eval = trainer.evaluate_now();
    let report = ExpertReport {
        key,
        env: cfg,
        steps,
        seed,
        eval,
        curve,
        seconds: start.elapsed().as_secs_f64(),
        resumed_from,
    };
    if let Some(o) = out {
        plot_curve(&o.dir.join("curve.png"), &report.curve)?;
    }
    Ok((LearnedChase::new(trainer.networks().clone()), report))
}

fn curve_point(step: usize, s: crate::learn::train::EpisodeStats) -> CurvePoint {
    let n = s.episodes.max(1) as f64;
    let ret = |i: usize| s.returns.get(i).copied().unwrap_or(0.0) / n;
    CurvePoint {
        step,
        episodes: s.episodes,
        capture_rate: s.successes as f64 / n,
        mean_length: s.steps as f64 / n,
        predator_return: (ret(0) + ret(1)) / 2.0,
        prey_return: ret(2),
    }
}

fn read_pointer(dir: &Path) -> anyhow::Result<Option<SnapshotPointer>> {
    let file = dir.join(POINTER);
    match std::fs::read_to_string(&file) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| anyhow::anyhow!("{}: expected a snapshot pointer: {e}", file.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow::anyhow!("reading {}: {e}", file.display())),
    }
}

/// Writes a snapshot into a fresh `snapshot-<step>` directory, then points
/// `snapshot.json` at it (an atomic rename: a crash leaves the previous snapshot in
/// force), then removes the older snapshot directories.
fn write_snapshot<E: MultiAgentEnv + Clone>(
    trainer: &Trainer<'_, E, DqFamily>,
    dir: &Path,
    key: &str,
    curve: &[CurvePoint],
) -> anyhow::Result<()> {
    let name = format!("snapshot-{}", trainer.steps());
    let snap = dir.join(&name);
    if snap.exists() {
        std::fs::remove_dir_all(&snap)?;
    }
    trainer.snapshot(&snap)?;
    crate::fsio::write_atomic(&snap.join(CURVE_FILE), &postcard::to_stdvec(curve)?)?;
    let pointer = SnapshotPointer {
        key: key.to_string(),
        step: trainer.steps(),
        dir: name.clone(),
    };
    let text = serde_json::to_string_pretty(&pointer)?;
    crate::fsio::write_atomic(&dir.join(POINTER), text.as_bytes())?;
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        let old = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("snapshot-") && n != name);
        if old && path.is_dir() {
            std::fs::remove_dir_all(&path)?;
        }
    }
    Ok(())
}

/// Writes the learning curve as `curve.csv` in `dir` (atomically).
fn write_curve(dir: &Path, curve: &[CurvePoint]) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for p in curve {
        w.serialize(p)?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    crate::fsio::write_atomic(&dir.join("curve.csv"), &bytes)?;
    Ok(())
}

/// `1.5M`, `200k` or `800`.
fn steps_label(x: f64) -> String {
    if x >= 1e6 {
        format!("{}M", x / 1e6)
    } else if x >= 1e3 {
        format!("{}k", x / 1e3)
    } else {
        format!("{x}")
    }
}

/// Draws the learning curve: capture rate, mean episode length and both sides' returns
/// against training steps.
pub fn plot_curve(file: &Path, curve: &[CurvePoint]) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(file, (1500, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((1, 3));
    let max_step = curve.last().map_or(1.0, |p| p.step.max(1) as f64);
    type Series<'a> = (&'a str, RGBColor, Box<dyn Fn(&CurvePoint) -> f64>);
    let series: [(&str, Vec<Series>); 3] = [
        (
            "capture rate",
            vec![("capture rate", RED, Box::new(|p| p.capture_rate))],
        ),
        (
            "mean episode length (steps)",
            vec![("length", BLUE, Box::new(|p| p.mean_length))],
        ),
        (
            "mean episode return",
            vec![
                ("predator", RED, Box::new(|p| p.predator_return)),
                ("prey", BLUE, Box::new(|p| p.prey_return)),
            ],
        ),
    ];
    for (panel, (title, lines)) in panels.iter().zip(&series) {
        let values = || lines.iter().flat_map(|(_, _, f)| curve.iter().map(f));
        let lo = values().fold(f64::INFINITY, f64::min);
        let hi = values().fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let pad = (hi - lo).max(1e-3) * 0.08;
        let mut chart = ChartBuilder::on(panel)
            .caption(*title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..max_step, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("training steps")
            .axis_desc_style(("sans-serif", 14))
            .x_labels(6)
            .x_label_formatter(&|x| steps_label(*x))
            .draw()
            .map_err(err)?;
        for (label, colour, f) in lines {
            let colour = *colour;
            chart
                .draw_series(LineSeries::new(
                    curve.iter().map(|p| (p.step as f64, f(p))),
                    colour.stroke_width(2),
                ))
                .map_err(err)?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        if lines.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}
