//! The one training loop of every learner family ([`Family`]): pre-training on
//! demonstrations, then target training with epsilon-greedy episodes, both phases
//! updating every learning agent with its method's losses. The loop names no family: a
//! family ([`Family`]) builds itself in its own folder and is handed to
//! [`Trainer::with_family`]. Methods differ only by data: which supervised loss and which
//! action target the stored episodes carry ([`Labelling`]).

use super::acting::{
    greedy_by_episode, joint_actions, masks_by_agent, random_allowed, Memory, QValues,
};
use super::diagnostics::NumericError;
use super::eval::{evaluate, EvalConfig, EvalMetrics};
use super::family::{Family, Labelling, Resumable, RngState};
use super::replay::{StoredEpisode, NO_TARGET};
use super::supervision::{ActionTarget, Coverage, SupervisedRows, Supervision};
use super::targets::{adapted_targets, same_time_targets};
use super::task::{input_of, Task};
use crate::demo::Episode;
use crate::env::{EnvSpec, MultiAgentEnv, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Training budgets and hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Discount factor.
    pub gamma: f32,
    /// Adam learning rate (pre-training, and target training unless `finetune_lr` is set).
    pub lr: f64,
    /// Adam learning rate of target training (fine-tuning); `None`: `lr`. (DQN family.)
    pub finetune_lr: Option<f64>,
    /// Updates on demonstrations before target training.
    pub pretrain_updates: usize,
    /// Environment steps of target training.
    pub target_steps: usize,
    /// Evaluate and checkpoint (save networks, report in tables) every this many target
    /// steps, and at the end.
    pub eval_every: usize,
    /// Also evaluate every this many target steps for the learning curve (0: only at
    /// checkpoints).
    pub curve_every: usize,
    /// Environment steps per update during target training.
    pub update_every: usize,
    /// Updates between hard copies of the online into the target network.
    pub target_update: usize,
    /// Episodes played at once during target training (batched action selection).
    pub parallel_envs: usize,
    /// Exploration rate at the start of target training.
    pub epsilon_start: f64,
    /// Exploration rate after `epsilon_decay_steps` (linear in between).
    pub epsilon_end: f64,
    /// Steps over which epsilon decays.
    pub epsilon_decay_steps: usize,
    /// Whether the seeds of a method share its pre-training: `per_seed` (each seed draws
    /// its own initial networks and pre-training) or `shared` (every seed starts target
    /// training from the networks of seed index 0's pre-training; the seeds differ from
    /// there on). Methods without pre-training always draw their own networks.
    pub pretraining: Pretraining,
}

/// See [`TrainConfig::pretraining`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pretraining {
    /// Each seed pre-trains from its own initial networks.
    #[default]
    PerSeed,
    /// Every seed continues from seed index 0's pre-training.
    Shared,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            gamma: 0.9,
            lr: 5e-4,
            finetune_lr: None,
            pretrain_updates: 2000,
            target_steps: 500_000,
            eval_every: 500_000,
            curve_every: 50_000,
            update_every: 8,
            target_update: 500,
            parallel_envs: 8,
            epsilon_start: 0.2,
            epsilon_end: 0.02,
            epsilon_decay_steps: 100_000,
            pretraining: Pretraining::PerSeed,
        }
    }
}

/// Why a job stopped.
#[derive(Debug, thiserror::Error)]
#[error("{phase}, after {step} target steps: {source}")]
pub struct TrainError {
    /// `pre-training` or `target training`.
    pub phase: &'static str,
    /// Target steps taken so far.
    pub step: usize,
    /// The non-finite value.
    #[source]
    pub source: NumericError,
}

/// Where the time went, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Stepping environments (fixed policies included).
    pub env: f64,
    /// Action selection by the networks.
    pub act: f64,
    /// DTW alignment of finished episodes (Eq. 5).
    pub align: f64,
    /// Sampling and gradient updates.
    pub update: f64,
    /// Evaluation.
    pub eval: f64,
    /// Everything.
    pub total: f64,
}

/// The result of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOutcome {
    /// Metrics at every checkpoint, the first right after pre-training.
    pub checkpoints: Vec<EvalMetrics>,
    /// Metrics at every evaluation (checkpoints and learning-curve points).
    pub curve: Vec<EvalMetrics>,
    /// Where the time went.
    pub timings: Timings,
    /// Target steps per second (updates included).
    pub target_steps_per_s: f64,
    /// Gradient updates (per agent) in both phases.
    pub updates: usize,
}

/// The learners' demonstration actions (`len x k`) and positions (`(len + 1) x k*pos_dim`).
fn demo_reference(ep: &Episode, spec: &EnvSpec, learners: &[usize]) -> (Vec<u8>, Vec<f64>) {
    let na = spec.n_agents;
    let actions = (0..ep.len)
        .flat_map(|t| learners.iter().map(move |&i| ep.actions[t * na + i]))
        .collect();
    (actions, ep.positions_of(spec, learners))
}

/// One episode being played during target training.
struct Slot<E> {
    env: E,
    demo: Option<usize>,
    /// The initial state and every joint action so far: enough to replay the episode
    /// into a fresh environment when training resumes from a snapshot.
    initial: Vec<f64>,
    joint: Vec<usize>,
    inputs: Vec<f32>,
    actions: Vec<u8>,
    rewards: Vec<f32>,
    positions: Vec<f64>,
    /// The learners' allowed actions per state (`(t + 1) x k x n_actions`).
    masks: Vec<bool>,
    /// The global state of every state (`(t + 1) x state_dim`), for centralised families.
    states: Vec<f32>,
    last: Vec<Option<usize>>,
}

/// What [`Trainer::on_progress`] calls: `(steps done, target steps)`.
pub type ProgressFn<'a> = &'a mut dyn FnMut(usize, usize);

/// Sums over the training episodes finished since they were last taken
/// ([`Trainer::take_episode_stats`]): the learning curve of a run without demonstrations.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Episodes finished.
    pub episodes: usize,
    /// Of which the environment calls a success (chase: a capture).
    pub successes: usize,
    /// Their steps.
    pub steps: usize,
    /// Per learning agent, the sum of its episode returns.
    pub returns: Vec<f64>,
}

/// A slot of a snapshot: the episode in progress, replayed on restore.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct SlotState {
    initial: Vec<f64>,
    joint: Vec<usize>,
    demo: Option<usize>,
}

/// A trainer's state besides the family's networks and optimiser (see
/// [`Trainer::snapshot`]): the loop's counters, generator and episodes in progress, and
/// the family's own state.
#[derive(Serialize, Deserialize)]
struct TrainerState<S> {
    steps: usize,
    updates: usize,
    target_started: bool,
    /// The trainer's generator.
    rng: RngState,
    slots: Option<Vec<SlotState>>,
    episodes: EpisodeStats,
    family: S,
}

/// The file of a snapshot's trainer state (replay, generator, counters, episodes).
/// (Version 2: the family's state in a field of its own; an earlier snapshot has another
/// file name, so it is never read as this layout.)
const STATE_FILE: &str = "trainer-v2.postcard.zst";

/// What the acting networks of family `F` remember of each episode.
type MemoryOf<F> = <<F as Family>::Nets as QValues>::Memory;

/// The trainer of one job, with the learners of family `F`.
pub struct Trainer<'a, E, F: Family> {
    cfg: TrainConfig,
    task: Task<'a, E>,
    spec: EnvSpec,
    family: F,
    /// One row per parallel episode of target training.
    memory: MemoryOf<F>,
    rng: ChaCha8Rng,
    /// The seed target training's generator restarts from, if not the trainer's own.
    target_seed: Option<u64>,
    updates: usize,
    steps: usize,
    /// Whether target training has begun (the family's fine-tuning switch made).
    target_started: bool,
    /// Whether pre-training is done (run, or read by [`Trainer::pretrain_cached`]).
    pretrained: bool,
    /// The episodes in progress, kept between calls of [`Trainer::train_to`].
    slots: Option<Vec<Slot<E>>>,
    episodes: EpisodeStats,
    timings: Timings,
    /// How evaluations act.
    eval: EvalConfig,
    /// Called every so many target steps, with the steps done and the total.
    progress: Option<(usize, ProgressFn<'a>)>,
}

impl<'a, E: MultiAgentEnv + Clone, F: Resumable> Trainer<'a, E, F> {
    /// Saves everything [`Trainer::restore`] needs to continue exactly where this trainer
    /// is: the family's state (networks, optimiser, replay), random generator, counters and the episodes in
    /// progress (as their initial states and joint actions), into the directory `dir`.
    pub fn snapshot(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
        let state = TrainerState {
            steps: self.steps,
            updates: self.updates,
            target_started: self.target_started,
            rng: RngState::of(&self.rng),
            slots: self.slots.as_ref().map(|slots| {
                slots
                    .iter()
                    .map(|s| SlotState {
                        initial: s.initial.clone(),
                        joint: s.joint.clone(),
                        demo: s.demo,
                    })
                    .collect()
            }),
            episodes: self.episodes.clone(),
            family: self.family.snapshot(dir)?,
        };
        let bytes = postcard::to_stdvec(&state)?;
        let packed = zstd::encode_all(bytes.as_slice(), 3)?;
        crate::fsio::write_atomic(&dir.join(STATE_FILE), &packed)?;
        Ok(())
    }

    /// Continues from the snapshot in `dir` written by [`Trainer::snapshot`] of a trainer
    /// made with the same settings, method, task and seed.
    pub fn restore(&mut self, dir: &Path) -> anyhow::Result<()> {
        let file = dir.join(STATE_FILE);
        let bad = |e: &dyn std::fmt::Display| {
            anyhow::anyhow!("{}: not a training snapshot: {e}", file.display())
        };
        let packed = std::fs::read(&file).map_err(|e| bad(&e))?;
        let bytes = zstd::decode_all(packed.as_slice()).map_err(|e| bad(&e))?;
        let state: TrainerState<F::State> = postcard::from_bytes(&bytes).map_err(|e| bad(&e))?;
        self.family
            .restore(dir, state.family, state.target_started)?;
        self.steps = state.steps;
        self.updates = state.updates;
        self.target_started = state.target_started;
        self.rng = state.rng.rng();
        self.episodes = state.episodes;
        self.slots = state.slots.map(|slots| {
            let slots: Vec<Slot<E>> = slots.into_iter().map(|s| self.replayed_slot(s)).collect();
            self.memory = self.family.networks().memory(slots.len());
            slots
        });
        Ok(())
    }

    /// Pre-trains from the snapshot in `dir` if one is there, else here, saving the
    /// result there for the jobs that share it ([`TrainConfig::pretraining`]).
    /// [`Trainer::run`] then goes straight to the first evaluation; the numbers are the
    /// same either way, only the time differs.
    ///
    /// Returns a warning when the pre-training computed here could not be saved (a full
    /// disk, a folder without write access): the job goes on, and the jobs sharing it
    /// compute it themselves.
    pub fn pretrain_cached(&mut self, dir: &Path) -> anyhow::Result<Option<String>> {
        let start = Instant::now();
        let warning = self.pretrain_or_read(dir)?;
        self.timings.total += start.elapsed().as_secs_f64();
        Ok(warning)
    }

    /// [`Self::pretrain_cached`]'s work.
    fn pretrain_or_read(&mut self, dir: &Path) -> anyhow::Result<Option<String>> {
        if dir.join(STATE_FILE).is_file() {
            self.restore(dir).map_err(|e| {
                anyhow::anyhow!(
                    "{e:#}; it is a cached pre-training: delete {} and the job computes it again",
                    dir.display()
                )
            })?;
            self.pretrained = true;
            return Ok(None);
        }
        self.pretrain()?;
        let warning = self.save_pretraining(dir).err().map(|e| {
            format!("{e:#}: the pre-training is not cached, the jobs sharing it compute it again")
        });
        Ok(warning)
    }

    /// Saves the snapshot of a pre-training as `dir`: written beside it and renamed into
    /// place, so that a job reading it never sees half a snapshot; of two jobs writing it
    /// at once, the first rename wins.
    fn save_pretraining(&self, dir: &Path) -> anyhow::Result<()> {
        let parent = dir.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", parent.display()))?;
        let part = tempfile::Builder::new()
            .prefix(".part-")
            .tempdir_in(parent)
            .map_err(|e| anyhow::anyhow!("creating a folder in {}: {e}", parent.display()))?;
        self.snapshot(part.path())?;
        if std::fs::rename(part.path(), dir).is_err() && !dir.join(STATE_FILE).is_file() {
            anyhow::bail!("cannot move a pre-training snapshot to {}", dir.display());
        }
        Ok(())
    }

    /// A slot whose environment has replayed the snapshot's episode in progress.
    fn replayed_slot(&self, state: SlotState) -> Slot<E> {
        let mut slot = self.empty_slot();
        slot.demo = state.demo;
        slot.env.reset(&state.initial);
        slot.initial = state.initial;
        self.record_state(&mut slot);
        let na = self.spec.n_agents;
        let mut rewards = vec![0.0f32; na];
        for actions in state.joint.chunks_exact(na) {
            self.play(&mut slot, actions, &mut rewards);
        }
        slot
    }
}

/// The loop's generator for `seed` (its stream 2; the networks draw from stream 1,
/// [`crate::learn::family::init_rng`]).
fn loop_rng(seed: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(2);
    rng
}

impl<'a, E: MultiAgentEnv + Clone, F: Family> Trainer<'a, E, F> {
    /// A trainer of `family`'s learners on `task`, exploring with the RNG of `seed`.
    pub fn with_family(cfg: TrainConfig, family: F, task: Task<'a, E>, seed: u64) -> Self {
        let spec = task.env.spec();
        Self {
            memory: family.networks().memory(0),
            cfg,
            task,
            spec,
            family,
            rng: loop_rng(seed),
            target_seed: None,
            updates: 0,
            steps: 0,
            target_started: false,
            pretrained: false,
            slots: None,
            episodes: EpisodeStats::default(),
            timings: Timings::default(),
            eval: EvalConfig::default(),
            progress: None,
        }
    }

    /// This trainer with evaluations acting as `eval` says (default: greedy, once).
    pub fn with_eval(mut self, eval: EvalConfig) -> Self {
        self.eval = eval;
        self
    }

    /// Target steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The training episodes' sums since the last call (and resets them).
    pub fn take_episode_stats(&mut self) -> EpisodeStats {
        std::mem::take(&mut self.episodes)
    }

    /// Evaluates the current networks on the task's evaluation states.
    pub fn evaluate_now(&mut self) -> EvalMetrics {
        evaluate(
            self.family.networks(),
            &mut self.task,
            self.steps,
            &self.eval,
        )
    }

    /// Target training (no pre-training, no evaluations) up to `until` steps (at most
    /// `train.target_steps`); the episodes in progress carry over to the next call. Calls
    /// that stop on multiples of `train.parallel_envs` (or at the end) give exactly the
    /// numbers of one uninterrupted call.
    pub fn train_to(&mut self, until: usize) -> Result<(), TrainError> {
        self.begin_target();
        self.target_phase(until.min(self.cfg.target_steps), &mut |_, _| {})
    }

    /// Switches to target training once (the family's fine-tuning settings).
    fn begin_target(&mut self) {
        if !std::mem::replace(&mut self.target_started, true) {
            self.family.begin_target();
            if let Some(seed) = self.target_seed {
                self.rng = loop_rng(seed);
            }
        }
    }

    /// This trainer with target training exploring and sampling with the RNG of `seed`
    /// rather than the one it was built with (a pre-training shared by seeds,
    /// [`TrainConfig::pretraining`]).
    pub fn with_target_seed(mut self, seed: u64) -> Self {
        self.target_seed = Some(seed);
        self
    }

    /// Calls `f(steps, target_steps)` whenever target training passes a multiple of
    /// `every` steps (and at its end), e.g. for progress lines; it changes no numbers.
    pub fn on_progress(&mut self, every: usize, f: ProgressFn<'a>) {
        self.progress = Some((every.max(1), f));
    }

    /// The learning agents' current networks.
    pub fn networks(&self) -> &F::Nets {
        self.family.networks()
    }

    /// Runs both phases, calling `on_checkpoint` after every evaluation.
    pub fn run(
        &mut self,
        on_checkpoint: &mut dyn FnMut(&EvalMetrics, &F::Nets),
    ) -> Result<TrainOutcome, TrainError> {
        let start = Instant::now();
        let (mut checkpoints, mut curve) = (Vec::new(), Vec::new());
        self.pretrain()?;
        let mut evaluation = |t: &mut Self, is_checkpoint: bool| {
            let t0 = Instant::now();
            let mut m = t.evaluate_now();
            m.diagnostics = t.family.take_diagnostics();
            t.timings.eval += t0.elapsed().as_secs_f64();
            if is_checkpoint {
                on_checkpoint(&m, t.family.networks());
                checkpoints.push(m.clone());
            }
            curve.push(m);
        };
        evaluation(self, true);
        let target_start = Instant::now();
        self.begin_target();
        self.target_phase(self.cfg.target_steps, &mut evaluation)?;
        let target_s = target_start.elapsed().as_secs_f64();
        // Added to the time `pretrain_cached` took before.
        self.timings.total += start.elapsed().as_secs_f64();
        Ok(TrainOutcome {
            checkpoints,
            curve,
            timings: self.timings,
            target_steps_per_s: self.steps as f64 / target_s.max(1e-9),
            updates: self.updates,
        })
    }

    /// Pre-training on the demonstrations, once (nothing for a method without them).
    fn pretrain(&mut self) -> Result<(), TrainError> {
        if std::mem::replace(&mut self.pretrained, true) {
            return Ok(());
        }
        if self.task.demos.is_some() && self.family.uses_demos() {
            for _ in 0..self.cfg.pretrain_updates {
                let t0 = Instant::now();
                self.family
                    .pretrain(&mut self.rng)
                    .map_err(|source| self.error("pre-training", source))?;
                self.updates += 1;
                self.timings.update += t0.elapsed().as_secs_f64();
            }
        }
        Ok(())
    }

    fn error(&self, phase: &'static str, source: NumericError) -> TrainError {
        TrainError {
            phase,
            step: self.steps,
            source,
        }
    }

    fn epsilon(&self) -> f64 {
        let c = &self.cfg;
        let f = (self.steps as f64 / c.epsilon_decay_steps.max(1) as f64).min(1.0);
        c.epsilon_start + (c.epsilon_end - c.epsilon_start) * f
    }

    /// Starts a new episode in slot `index`: from a target-training initial state (with
    /// its demonstration) or a random one, the networks' memory of it forgotten.
    fn reset_slot(&mut self, slot: &mut Slot<E>, index: usize) {
        let init = match self.task.demos {
            Some(d) => {
                let pick =
                    d.split.target_train[self.rng.random_range(0..d.split.target_train.len())];
                slot.demo = Some(pick);
                d.episodes[pick].initial.clone()
            }
            None => slot.env.sample_initial(&mut self.rng),
        };
        slot.env.reset(&init);
        slot.initial = init;
        slot.joint.clear();
        slot.inputs.clear();
        slot.actions.clear();
        slot.rewards.clear();
        slot.positions.clear();
        slot.masks.clear();
        slot.states.clear();
        slot.last.iter_mut().for_each(|l| *l = None);
        self.memory.reset(index);
        self.record_state(slot);
    }

    /// Appends the learners' inputs and positions of the slot's current state.
    fn record_state(&self, slot: &mut Slot<E>) {
        let (a, pd) = (self.spec.n_actions, self.spec.pos_dim);
        let mut obs = vec![0.0f32; self.spec.obs_dim];
        for &i in &self.task.learners {
            input_of(&slot.env, i, slot.last[i], a, &mut obs, &mut slot.inputs);
        }
        let mut pos = vec![0.0; self.spec.n_agents * pd];
        slot.env.positions(&mut pos);
        for &i in &self.task.learners {
            slot.positions.extend_from_slice(&pos[i * pd..(i + 1) * pd]);
            let start = slot.masks.len();
            slot.masks.resize(start + a, true);
            slot.env.action_mask(i, &mut slot.masks[start..]);
        }
        if self.family.centralised() {
            let start = slot.states.len();
            slot.states.resize(start + self.spec.state_dim, 0.0);
            slot.env.state(&mut slot.states[start..]);
        }
    }

    /// Stores the slot's finished episode with its action targets.
    fn finish_episode(&mut self, slot: &Slot<E>, terminal: bool) {
        let t0 = Instant::now();
        let k = self.task.learners.len();
        let len = slot.actions.len() / k;
        let Labelling {
            supervision,
            target,
            rows,
            coverage,
        } = self.family.labelling();
        let labelled = supervision != Supervision::None && rows == SupervisedRows::All;
        let targets = match (labelled, self.task.demos, slot.demo) {
            (false, _, _) | (_, None, _) | (_, _, None) => vec![NO_TARGET; len * k],
            (true, Some(d), Some(i)) => {
                let (demo_actions, demo_positions) =
                    demo_reference(&d.episodes[i], &self.spec, &self.task.learners);
                match target {
                    ActionTarget::SameTime => same_time_targets(len, &demo_actions, k),
                    ActionTarget::Adapted => {
                        let mut t = adapted_targets(
                            &slot.positions,
                            &demo_positions,
                            k * self.spec.pos_dim,
                            &demo_actions,
                            k,
                        );
                        if coverage == Coverage::DemoLength {
                            let end = demo_actions.len().min(t.len());
                            t[end..].fill(NO_TARGET);
                        }
                        t
                    }
                }
            }
        };
        let e = &mut self.episodes;
        e.episodes += 1;
        e.successes += usize::from(slot.env.success());
        e.steps += len;
        e.returns.resize(k, 0.0);
        for (li, r) in slot.rewards.iter().enumerate() {
            e.returns[li % k] += f64::from(*r);
        }
        self.timings.align += t0.elapsed().as_secs_f64();
        let episode = StoredEpisode {
            len,
            inputs: slot.inputs.clone(),
            actions: slot.actions.clone(),
            rewards: slot.rewards.clone(),
            targets,
            terminal,
            demo: false,
            // Kept only where something is masked (chase masks nothing).
            masks: if slot.masks.iter().all(|&m| m) {
                Vec::new()
            } else {
                slot.masks.clone()
            },
        };
        self.family.store(episode, slot.states.clone());
    }

    /// A slot with nothing recorded, its environment a clone of the task's.
    fn empty_slot(&self) -> Slot<E> {
        Slot {
            env: self.task.env.clone(),
            demo: None,
            initial: Vec::new(),
            joint: Vec::new(),
            inputs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            positions: Vec::new(),
            masks: Vec::new(),
            states: Vec::new(),
            last: vec![None; self.spec.n_agents],
        }
    }

    /// Fresh episode slots, one per parallel environment, each reset.
    fn new_slots(&mut self) -> Vec<Slot<E>> {
        let mut slots: Vec<Slot<E>> = (0..self.cfg.parallel_envs.max(1))
            .map(|_| self.empty_slot())
            .collect();
        self.memory = self.family.networks().memory(slots.len());
        for (i, slot) in slots.iter_mut().enumerate() {
            self.reset_slot(slot, i);
        }
        slots
    }

    /// The joint action of every slot: the learners epsilon-greedy on their current
    /// inputs (one batch for all slots), the fixed policy for the others. Only the first
    /// `active` slots will step: the others' memory stays as it was.
    fn choose_actions(&mut self, slots: &[Slot<E>], joint: &mut [usize], active: usize) {
        let t0 = Instant::now();
        let k = self.task.learners.len();
        let input_dim = self.spec.obs_dim + self.spec.n_actions;
        // The current inputs are the slots' last recorded rows, gathered agent-major.
        let mut inputs = Vec::with_capacity(k * slots.len() * input_dim);
        for li in 0..k {
            for s in slots {
                let t = s.inputs.len() / (k * input_dim) - 1;
                let at = (t * k + li) * input_dim;
                inputs.extend_from_slice(&s.inputs[at..at + input_dim]);
            }
        }
        let envs: Vec<&E> = slots.iter().map(|s| &s.env).collect();
        let masks = masks_by_agent(&envs, &self.task.learners);
        let before = (active < slots.len()).then(|| self.memory.clone());
        let nets = self.family.networks();
        let mut chosen = greedy_by_episode(nets, &inputs, &masks, &mut self.memory, slots.len());
        if let Some(before) = before {
            self.memory.restore_from(&before, active);
        }
        let eps = self.epsilon();
        let a = self.spec.n_actions;
        for (i, c) in chosen.iter_mut().enumerate() {
            if self.rng.random::<f64>() < eps {
                // `chosen` is slot-major, `masks` agent-major.
                let (slot, li) = (i / k, i % k);
                let at = (li * slots.len() + slot) * a;
                *c = random_allowed(&mut self.rng, &masks[at..at + a]);
            }
        }
        self.timings.act += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let lasts: Vec<Vec<Option<usize>>> = slots.iter().map(|s| s.last.clone()).collect();
        let learners = &self.task.learners;
        joint_actions(
            self.task.fixed.as_mut(),
            &envs,
            &lasts,
            learners,
            &chosen,
            joint,
        );
        self.timings.env += t1.elapsed().as_secs_f64();
    }

    /// Steps `slot` by the joint action `actions` and records the step.
    fn play(&self, slot: &mut Slot<E>, actions: &[usize], rewards: &mut [f32]) -> Status {
        let status = slot.env.step(actions, rewards);
        slot.joint.extend_from_slice(actions);
        for (i, &a) in actions.iter().enumerate() {
            slot.last[i] = Some(a);
        }
        for &i in &self.task.learners {
            slot.actions.push(actions[i] as u8);
            slot.rewards.push(rewards[i]);
        }
        self.record_state(slot);
        status
    }

    /// Steps the first `active` slots with their joint actions, records each step, and
    /// stores and restarts every episode that ends.
    fn step_slots(&mut self, slots: &mut [Slot<E>], joint: &[usize], active: usize) {
        let t0 = Instant::now();
        let na = self.spec.n_agents;
        let mut rewards = vec![0.0f32; na];
        for (si, slot) in slots.iter_mut().enumerate().take(active) {
            let status = self.play(slot, &joint[si * na..(si + 1) * na], &mut rewards);
            self.steps += 1;
            if status.is_done() {
                self.finish_episode(slot, status == Status::Terminal);
                self.reset_slot(slot, si);
            }
        }
        self.timings.env += t0.elapsed().as_secs_f64();
    }

    /// Target training up to `until` steps: `parallel_envs` episodes at a time,
    /// epsilon-greedy learners, the fixed policy for the others; the family's updates
    /// after every round of steps; evaluations on the schedule of `eval_every`
    /// (checkpoints) and `curve_every`.
    fn target_phase(
        &mut self,
        until: usize,
        evaluation: &mut dyn FnMut(&mut Self, bool),
    ) -> Result<(), TrainError> {
        let mut slots = match self.slots.take() {
            Some(slots) => slots,
            None => self.new_slots(),
        };
        let mut joint = vec![0usize; slots.len() * self.spec.n_agents];
        let mut schedule = Schedule::new(&self.cfg, self.steps);
        while self.steps < until {
            // Step only as many episodes as land exactly on the next evaluation.
            let active = slots.len().min(schedule.boundary().min(until) - self.steps);
            self.choose_actions(&slots, &mut joint, active);
            self.step_slots(&mut slots, &joint, active);
            if let Some((every, f)) = self.progress.as_mut() {
                let (now, before) = (self.steps, self.steps - active);
                if now / *every > before / *every || now == self.cfg.target_steps {
                    f(now, self.cfg.target_steps);
                }
            }
            let t0 = Instant::now();
            let progress = (self.steps as f64 / self.cfg.target_steps.max(1) as f64).min(1.0);
            match self.family.learn(&mut self.rng, active, progress) {
                Ok(n) => self.updates += n,
                Err(source) => {
                    self.slots = Some(slots);
                    return Err(self.error("target training", source));
                }
            }
            self.timings.update += t0.elapsed().as_secs_f64();
            if let Some(is_checkpoint) = schedule.due(self.steps) {
                evaluation(self, is_checkpoint);
            }
        }
        self.slots = Some(slots);
        Ok(())
    }
}

/// When target training evaluates: checkpoints every `eval_every` steps and at the end,
/// learning-curve points every `curve_every` (0: none besides checkpoints).
struct Schedule {
    eval_every: usize,
    curve_every: usize,
    end: usize,
    next_eval: usize,
    next_curve: usize,
}

impl Schedule {
    /// The schedule of `cfg` from step `from` on (its next evaluations lie past `from`).
    fn new(cfg: &TrainConfig, from: usize) -> Self {
        let next = |every: usize| (from / every + 1) * every;
        Self {
            eval_every: cfg.eval_every.max(1),
            curve_every: cfg.curve_every,
            end: cfg.target_steps,
            next_eval: next(cfg.eval_every.max(1)),
            next_curve: next(cfg.curve_every.max(1)),
        }
    }

    /// The next step at which an evaluation is due.
    fn boundary(&self) -> usize {
        let b = self.next_eval.min(self.end);
        if self.curve_every > 0 {
            b.min(self.next_curve)
        } else {
            b
        }
    }

    /// Whether an evaluation is due after `steps` steps (`Some(true)` for a checkpoint),
    /// moving the schedule past `steps`.
    fn due(&mut self, steps: usize) -> Option<bool> {
        let is_checkpoint = steps >= self.next_eval || steps >= self.end;
        let due = is_checkpoint || (self.curve_every > 0 && steps >= self.next_curve);
        while self.next_eval <= steps {
            self.next_eval += self.eval_every;
        }
        while self.curve_every > 0 && self.next_curve <= steps {
            self.next_curve += self.curve_every;
        }
        due.then_some(is_checkpoint)
    }
}
