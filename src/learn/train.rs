//! The one training loop: pre-training on demonstrations, then target training with
//! epsilon-greedy episodes, both phases updating every learning agent with its method's
//! losses. Methods differ only by data ([`Method`]): which supervised loss and which
//! action target the stored episodes carry.

use super::eval::{evaluate, EvalMetrics};
use super::learner::{Learner, NumericError};
use super::method::{ActionTarget, Method, Supervision};
use super::qnet::{QNet, QNetConfig};
use super::replay::{Replay, ReplayConfig, StoredEpisode, NO_TARGET};
use super::targets::{adapted_targets, same_time_targets};
use crate::demo::expert::Policy;
use crate::demo::{Dataset, Episode};
use crate::env::{EnvSpec, MultiAgentEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Training budgets and hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Discount factor.
    pub gamma: f32,
    /// Adam learning rate.
    pub lr: f64,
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
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            gamma: 0.9,
            lr: 5e-4,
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
        }
    }
}

/// Everything a trainer needs besides the method and the task.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerConfig {
    /// Budgets and hyper-parameters.
    pub train: TrainConfig,
    /// Network sizes.
    pub network: QNetConfig,
    /// Replay settings.
    pub replay: ReplayConfig,
}

/// What is learned where: the target environment, which agents learn, who acts for the
/// others, and the demonstrations (their split says which episodes serve pre-training,
/// target training and evaluation).
pub struct Task<'a, E> {
    /// The target environment (cloned for every parallel episode).
    pub env: E,
    /// Indices of the learning agents.
    pub learners: Vec<usize>,
    /// Acts for every agent; the learners' actions are then overwritten.
    pub fixed: Box<dyn Policy<E> + 'a>,
    /// Demonstrations, or `None` to learn from scratch from random initial states.
    pub demos: Option<&'a Dataset>,
    /// Initial states for evaluation without demonstrations.
    pub eval_initials: Vec<Vec<f64>>,
}

impl<E: MultiAgentEnv> Task<'_, E> {
    /// Initial state `i`: of dataset episode `i`, or the `i`-th evaluation state.
    pub fn initial(&self, i: usize) -> Vec<f64> {
        match self.demos {
            Some(d) => d.episodes[i].initial.clone(),
            None => self.eval_initials[i].clone(),
        }
    }

    /// Indices of the evaluation initial states.
    pub fn eval_indices(&self) -> Vec<usize> {
        match self.demos {
            Some(d) => d.split.target_test.clone(),
            None => (0..self.eval_initials.len()).collect(),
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

/// The network input of `agent`: its observation and the one-hot encoding of its last
/// action (zeros at the start), appended to `out`. `obs` is scratch space.
pub fn input_of<E: MultiAgentEnv>(
    env: &E,
    agent: usize,
    last: Option<usize>,
    n_actions: usize,
    obs: &mut [f32],
    out: &mut Vec<f32>,
) {
    env.observe(agent, obs);
    out.extend_from_slice(obs);
    let start = out.len();
    out.resize(start + n_actions, 0.0);
    if let Some(a) = last {
        out[start + a] = 1.0;
    }
}

/// A demonstration as stored in replay: the learners' inputs, actions and rewards, and
/// its own actions as targets (a demonstration aligned with itself is same-time).
pub fn stored_demo(ep: &Episode, spec: &EnvSpec, learners: &[usize]) -> StoredEpisode {
    let (na, od, a) = (spec.n_agents, spec.obs_dim, spec.n_actions);
    let k = learners.len();
    let mut inputs = Vec::with_capacity((ep.len + 1) * k * (od + a));
    for t in 0..=ep.len {
        for &i in learners {
            let o = (t * na + i) * od;
            inputs.extend_from_slice(&ep.observations[o..o + od]);
            let start = inputs.len();
            inputs.resize(start + a, 0.0);
            if t > 0 {
                inputs[start + ep.actions[(t - 1) * na + i] as usize] = 1.0;
            }
        }
    }
    let pick = |v: &[u8]| -> Vec<u8> {
        (0..ep.len)
            .flat_map(|t| learners.iter().map(move |&i| v[t * na + i]))
            .collect()
    };
    let actions = pick(&ep.actions);
    let rewards = (0..ep.len)
        .flat_map(|t| learners.iter().map(move |&i| ep.rewards[t * na + i]))
        .collect();
    StoredEpisode {
        len: ep.len,
        inputs,
        targets: actions.clone(),
        actions,
        rewards,
        terminal: ep.terminal,
        demo: true,
    }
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
    inputs: Vec<f32>,
    actions: Vec<u8>,
    rewards: Vec<f32>,
    positions: Vec<f64>,
    last: Vec<Option<usize>>,
}

/// The trainer of one job.
pub struct Trainer<'a, E> {
    cfg: TrainConfig,
    replay_cfg: ReplayConfig,
    method: Method,
    task: Task<'a, E>,
    spec: EnvSpec,
    learner: Learner,
    replay: Replay,
    rng: ChaCha8Rng,
    updates: usize,
    steps: usize,
    timings: Timings,
}

impl<'a, E: MultiAgentEnv + Clone> Trainer<'a, E> {
    /// A trainer with fresh networks (seeded by `seed`) and the demonstrations in replay.
    pub fn new(config: LearnerConfig, method: Method, task: Task<'a, E>, seed: u64) -> Self {
        let LearnerConfig {
            train: cfg,
            network,
            replay: replay_cfg,
        } = config;
        let spec = task.env.spec();
        let input_dim = spec.obs_dim + spec.n_actions;
        let mut init_rng = ChaCha8Rng::seed_from_u64(seed);
        init_rng.set_stream(1);
        let learner = Learner::new(
            &network,
            task.learners.len(),
            input_dim,
            spec.n_actions,
            cfg.lr,
            &mut init_rng,
        );
        let demos = task.demos.map_or_else(Vec::new, |d| {
            d.split
                .pretrain_train
                .iter()
                .chain(&d.split.target_train)
                .map(|&i| stored_demo(&d.episodes[i], &spec, &task.learners))
                .collect()
        });
        let replay = Replay::new(
            replay_cfg,
            task.learners.len(),
            input_dim,
            spec.max_steps,
            demos,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        Self {
            cfg,
            replay_cfg,
            method,
            task,
            spec,
            learner,
            replay,
            rng,
            updates: 0,
            steps: 0,
            timings: Timings::default(),
        }
    }

    /// The learning agents' current networks.
    pub fn networks(&self) -> &QNet {
        self.learner.networks()
    }

    /// Runs both phases, calling `on_checkpoint` after every evaluation.
    pub fn run(
        &mut self,
        on_checkpoint: &mut dyn FnMut(&EvalMetrics, &QNet),
    ) -> Result<TrainOutcome, TrainError> {
        let start = Instant::now();
        let (mut checkpoints, mut curve) = (Vec::new(), Vec::new());
        if self.task.demos.is_some() {
            for _ in 0..self.cfg.pretrain_updates {
                self.update("pre-training")?;
            }
        }
        let mut evaluation = |t: &mut Self, is_checkpoint: bool| {
            let t0 = Instant::now();
            let idx = t.task.eval_indices();
            let m = evaluate(t.learner.networks(), &mut t.task, &idx, t.steps);
            t.timings.eval += t0.elapsed().as_secs_f64();
            if is_checkpoint {
                on_checkpoint(&m, t.learner.networks());
                checkpoints.push(m.clone());
            }
            curve.push(m);
        };
        evaluation(self, true);
        let target_start = Instant::now();
        self.target_phase(&mut evaluation)?;
        let target_s = target_start.elapsed().as_secs_f64();
        self.timings.total = start.elapsed().as_secs_f64();
        Ok(TrainOutcome {
            checkpoints,
            curve,
            timings: self.timings,
            target_steps_per_s: self.steps as f64 / target_s.max(1e-9),
            updates: self.updates,
        })
    }

    /// One update of every agent on one sampled batch; priorities follow the agents'
    /// mean absolute TD error; the target networks are copied every `target_update`.
    fn update(&mut self, phase: &'static str) -> Result<(), TrainError> {
        let t0 = Instant::now();
        let progress = (self.steps as f64 / self.cfg.target_steps.max(1) as f64).min(1.0);
        let beta = self.replay_cfg.beta0 + (1.0 - self.replay_cfg.beta0) * progress;
        let batch = self.replay.sample(&mut self.rng, beta);
        let (_, mean_td) = self
            .learner
            .update(&batch, &self.method, self.cfg.gamma)
            .map_err(|source| TrainError {
                phase,
                step: self.steps,
                source,
            })?;
        self.replay.update_priorities(&batch.leaves, &mean_td);
        self.updates += 1;
        if self.updates.is_multiple_of(self.cfg.target_update.max(1)) {
            self.learner.sync_target();
        }
        self.timings.update += t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn epsilon(&self) -> f64 {
        let c = &self.cfg;
        let f = (self.steps as f64 / c.epsilon_decay_steps.max(1) as f64).min(1.0);
        c.epsilon_start + (c.epsilon_end - c.epsilon_start) * f
    }

    /// Starts a new episode in `slot`: from a target-training initial state (with its
    /// demonstration) or a random one.
    fn reset_slot(&mut self, slot: &mut Slot<E>) {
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
        slot.inputs.clear();
        slot.actions.clear();
        slot.rewards.clear();
        slot.positions.clear();
        slot.last.iter_mut().for_each(|l| *l = None);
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
        }
    }

    /// Stores the slot's finished episode with its action targets.
    fn finish_episode(&mut self, slot: &Slot<E>, terminal: bool) {
        let t0 = Instant::now();
        let k = self.task.learners.len();
        let len = slot.actions.len() / k;
        let targets = match (self.method.supervision, self.task.demos, slot.demo) {
            (Supervision::None, _, _) | (_, None, _) | (_, _, None) => vec![NO_TARGET; len * k],
            (_, Some(d), Some(i)) => {
                let (demo_actions, demo_positions) =
                    demo_reference(&d.episodes[i], &self.spec, &self.task.learners);
                match self.method.target {
                    ActionTarget::SameTime => same_time_targets(len, &demo_actions, k),
                    ActionTarget::Adapted => adapted_targets(
                        &slot.positions,
                        &demo_positions,
                        k * self.spec.pos_dim,
                        &demo_actions,
                        k,
                    ),
                }
            }
        };
        self.timings.align += t0.elapsed().as_secs_f64();
        self.replay.push(StoredEpisode {
            len,
            inputs: slot.inputs.clone(),
            actions: slot.actions.clone(),
            rewards: slot.rewards.clone(),
            targets,
            terminal,
            demo: false,
        });
    }

    /// Target training: `parallel_envs` episodes at a time, epsilon-greedy learners, the
    /// fixed policy for the others; an update every `update_every` steps.
    fn target_phase(
        &mut self,
        evaluation: &mut dyn FnMut(&mut Self, bool),
    ) -> Result<(), TrainError> {
        let (na, a) = (self.spec.n_agents, self.spec.n_actions);
        let k = self.task.learners.len();
        let input_dim = self.spec.obs_dim + a;
        let mut slots: Vec<Slot<E>> = (0..self.cfg.parallel_envs.max(1))
            .map(|_| Slot {
                env: self.task.env.clone(),
                demo: None,
                inputs: Vec::new(),
                actions: Vec::new(),
                rewards: Vec::new(),
                positions: Vec::new(),
                last: vec![None; na],
            })
            .collect();
        for slot in &mut slots {
            self.reset_slot(slot);
        }
        let mut joint = vec![0usize; slots.len() * na];
        let mut rewards = vec![0.0f32; na];
        let mut pending = 0usize;
        let mut next_eval = self.cfg.eval_every.max(1);
        let mut next_curve = self.cfg.curve_every.max(1);
        while self.steps < self.cfg.target_steps {
            // Step only as many episodes as land exactly on the next evaluation.
            let mut boundary = next_eval.min(self.cfg.target_steps);
            if self.cfg.curve_every > 0 {
                boundary = boundary.min(next_curve);
            }
            let active = slots.len().min(boundary - self.steps);
            let t0 = Instant::now();
            let eps = self.epsilon();
            // Inputs agent-major (`k x slots x input_dim`); `chosen` is slot-major.
            let mut inputs = Vec::with_capacity(k * slots.len() * input_dim);
            for li in 0..k {
                for s in &slots {
                    let t = s.inputs.len() / (k * input_dim) - 1;
                    let at = (t * k + li) * input_dim;
                    inputs.extend_from_slice(&s.inputs[at..at + input_dim]);
                }
            }
            let greedy = self.learner.greedy(&inputs);
            let mut chosen = vec![0usize; slots.len() * k];
            for (i, g) in greedy.into_iter().enumerate() {
                chosen[(i % slots.len()) * k + i / slots.len()] = g;
            }
            for c in chosen.iter_mut() {
                if self.rng.random::<f64>() < eps {
                    *c = self.rng.random_range(0..a);
                }
            }
            self.timings.act += t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let envs: Vec<&E> = slots.iter().map(|s| &s.env).collect();
            let lasts: Vec<Vec<Option<usize>>> = slots.iter().map(|s| s.last.clone()).collect();
            self.task.fixed.act(&envs, &lasts, &mut joint);
            for (si, slot) in slots.iter_mut().enumerate().take(active) {
                let actions = &mut joint[si * na..(si + 1) * na];
                for (li, &i) in self.task.learners.iter().enumerate() {
                    actions[i] = chosen[si * k + li];
                }
                let status = slot.env.step(actions, &mut rewards);
                for i in 0..na {
                    slot.last[i] = Some(actions[i]);
                }
                for &i in &self.task.learners {
                    slot.actions.push(actions[i] as u8);
                    slot.rewards.push(rewards[i]);
                }
                self.record_state(slot);
                self.steps += 1;
                if status.is_done() {
                    self.finish_episode(slot, status == crate::env::Status::Terminal);
                    self.reset_slot(slot);
                }
            }
            self.timings.env += t1.elapsed().as_secs_f64();
            pending += active;
            // Without demonstrations the buffer fills only as episodes end: updates wait.
            while pending >= self.cfg.update_every.max(1) && self.replay.transitions() > 0 {
                pending -= self.cfg.update_every.max(1);
                self.update("target training")?;
            }
            let is_checkpoint = self.steps >= next_eval || self.steps >= self.cfg.target_steps;
            if is_checkpoint || (self.cfg.curve_every > 0 && self.steps >= next_curve) {
                evaluation(self, is_checkpoint);
            }
            while next_eval <= self.steps {
                next_eval += self.cfg.eval_every.max(1);
            }
            while self.cfg.curve_every > 0 && next_curve <= self.steps {
                next_curve += self.cfg.curve_every;
            }
        }
        Ok(())
    }
}
