//! The CDS learner (the public code's `CDS_QMIX`): online and target agent networks and
//! mixers, the two observation predictors and their targets, the optimisers, recurrent
//! acting and the update on a batch of whole episodes.
//!
//! One update ([`CdsLearner::update`]): unroll the online agent network over every episode
//! from a zero state; unroll the target network (without gradient); pick the double-Q
//! next-state values; compute the intrinsic reward from the target predictors and the
//! online heads (without gradient); mix the chosen Q-values (online, `s_t`) and the
//! next-state values (target, `s_{t+1}`); minimise the masked TD error on `Q_tot` plus the
//! head regulariser (plus a supervised term per agent for the demonstration variants);
//! clip the global gradient norm; take an RMSprop step.
//!
//! Rows are time-major (`t * B + e`) for team values and agent-major then time-major for
//! per-agent values (`[agents, (T + 1) * B, ..]`), so the next state of row `t * B + e` is
//! row `(t + 1) * B + e`: one contiguous slice away.

use super::agent::{CdsAgent, RecurrentState, UnrollTape};
use super::batch::EpisodeBatch;
use super::config::CdsConfig;
use super::intrinsic::{intrinsic_reward, obs_divergence, policy_divergence};
use super::losses::{head_l1_loss, td_loss, td_target};
use super::method::Supervised;
use super::mixer::{MixerTape, QMixer};
use super::predictor::Predictors;
use super::predictor_fit::{HostPredictors, PredictorParams, PredictorRows};
use crate::learn::acting::QValues;
use crate::learn::diagnostics::NumericError;
use crate::learn::dq::losses::double_q_next;
use crate::learn::dq::losses::{action_supervision_loss, margin_loss};
use crate::learn::family::RngState;
use crate::learn::linalg::{scatter_rows, values};
use crate::learn::replay::NO_TARGET;
use crate::learn::supervision::Supervision;
use burn::module::{Module, ParamId};
use burn::optim::{GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The networks trained by the TD loss: the shared agent network and the mixer (one
/// optimiser and one gradient clip for both, as the code's `params`).
#[derive(Module, Debug)]
pub struct CdsNets {
    /// Agent network with per-agent heads.
    pub agent: CdsAgent,
    /// QMIX mixer.
    pub mixer: QMixer,
}

impl CdsNets {
    /// Every parameter id with its rank.
    fn param_ids(&self) -> Vec<(ParamId, usize)> {
        let mut ids = self.agent.param_ids();
        ids.extend(self.mixer.param_ids());
        ids
    }
}

/// Recurrent acting: the Q-values (`agents x envs x A`) for inputs `agents x envs x
/// (obs + A)` (agent-major, as [`crate::learn::acting::inputs_by_agent`] gathers them),
/// advancing each episode's GRU state.
impl QValues for CdsNets {
    type Memory = RecurrentState;

    fn memory(&self, episodes: usize) -> RecurrentState {
        RecurrentState::new(self.agent.agents(), episodes, self.agent.hidden())
    }

    fn q_values(&self, inputs: &[f32], hidden: &mut RecurrentState) -> Vec<f32> {
        let agent = &self.agent;
        let device = Device::flex();
        let (k, e, d) = (agent.agents(), hidden.envs(), agent.input_dim());
        let x = Tensor::<2>::from_data(TensorData::new(inputs.to_vec(), [k * e, d]), &device);
        let h = agent.step(x, hidden.tensor(&device));
        let (q, _) = agent.q_values(h.clone().reshape([k, e, agent.hidden()]));
        hidden.set(h);
        q.into_data().try_into_vec::<f32>().expect("f32 Q-values")
    }

    fn n_actions(&self) -> usize {
        self.agent.actions()
    }
}

impl CdsConfig {
    /// Fresh agent network and mixer for `agents` agents with `obs_dim` observations,
    /// `state_dim` global state values and `actions` actions (agent input: observation
    /// and one-hot previous action).
    pub fn init<R: Rng>(
        &self,
        agents: usize,
        obs_dim: usize,
        state_dim: usize,
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> CdsNets {
        let agent = CdsAgent::init(agents, obs_dim + actions, self.hidden, actions, rng, device);
        let mixer = QMixer::init(
            agents,
            state_dim,
            self.mixer_embed,
            self.hypernet_embed,
            rng,
            device,
        );
        CdsNets { agent, mixer }
    }

    /// Fresh observation predictors (see [`Predictors`]).
    pub fn init_predictors<R: Rng>(
        &self,
        agents: usize,
        obs_dim: usize,
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Predictors {
        Predictors::init(
            agents,
            obs_dim,
            actions,
            self.hidden,
            self.predictor_hidden,
            rng,
            device,
        )
    }
}

/// The parts of [`CdsLearner::update`], in order: [`CdsLearner::update_marked`] reports
/// the end of each, so a profiler can time them (the CPU backend runs every tensor
/// operation eagerly, so a part's work is done when its mark is called).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CdsPass {
    /// The online (taped) and target GRU unrolls over every episode.
    Unroll,
    /// Every agent's Q-values from the hidden states, online and target, the taken
    /// actions' values and the double-Q next-state values.
    Heads,
    /// The online and target QMIX mixers.
    Mixer,
    /// The intrinsic reward: both target predictors' log-likelihoods and every head on
    /// every agent's hidden state.
    Intrinsic,
    /// The TD target, the losses, the statistics read back and the priorities.
    Losses,
    /// Autodiff from the loss down to the Q-values (losses, mixer), then the heads by
    /// hand.
    Backward,
    /// The hand-written pass back through time (GRU, `fc1`).
    Through,
    /// The global gradient clip, the RMSprop step and the acting copy.
    Optimizer,
}

impl CdsPass {
    /// Every part, in the order they run.
    pub const ALL: [Self; 8] = [
        Self::Unroll,
        Self::Heads,
        Self::Mixer,
        Self::Intrinsic,
        Self::Losses,
        Self::Backward,
        Self::Through,
        Self::Optimizer,
    ];

    /// Its place in [`Self::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short lower-case name (`unroll`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Unroll => "GRU unrolls",
            Self::Heads => "heads, double-Q",
            Self::Mixer => "mixers",
            Self::Intrinsic => "intrinsic reward",
            Self::Losses => "losses, statistics",
            Self::Backward => "autodiff backward",
            Self::Through => "backward through time",
            Self::Optimizer => "clip, RMSprop",
        }
    }
}

/// What one update measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CdsStats {
    /// Masked TD loss on `Q_tot`.
    pub td: f32,
    /// Head regulariser (before its weight).
    pub head_l1: f32,
    /// Supervised loss, mean over agents (before its weight), 0 without supervision.
    pub sup: f32,
    /// Mean `|r_int|` over real steps.
    pub r_int_mean: f32,
    /// Largest `|r_int|` over real steps.
    pub r_int_max: f32,
    /// Fraction of real steps' agent actions that are the online network's greedy one.
    pub hit_prob: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Per episode, the mean squared TD error over its real steps: its new replay priority
    /// (the code's `update_prior`).
    pub priorities: Vec<f32>,
}

/// What one predictor training call measured: the mean minibatch losses.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PredictorStats {
    /// Of `p(o'|.)`.
    pub no_id: f32,
    /// Of `q(o'|., id)`.
    pub with_id: f32,
}

/// An update's forward pass: the loss (autodiff from the Q-values, the heads' outputs
/// and `Q_tot` on: its leaves), what it measured, and what the hand-written backward
/// passes need (the taken actions' places, the mixer's tape and states, the hidden
/// states per agent, the unroll's tape).
struct Forward {
    loss: Tensor<1>,
    stats: CdsStats,
    q: Tensor<3>,
    local: Tensor<3>,
    q_tot: Tensor<1>,
    /// Where in `q` each taken action's value is, `[T * B, agents]`.
    chosen_at: Vec<usize>,
    mixer: MixerTape,
    /// The states the online mixer saw, `[T * B, state]`.
    states: Vec<f32>,
    hidden: Vec<f32>,
    tape: UnrollTape,
}

/// The CDS learning agents of one job (see the module docs).
pub struct CdsLearner {
    cfg: CdsConfig,
    online: CdsNets,
    /// `online.valid()` as of the last update: acting, double-Q action selection and the
    /// intrinsic reward's heads.
    acting: CdsNets,
    target: CdsNets,
    /// The predictors trained between updates, with their Adam state.
    predictors: HostPredictors,
    target_predictors: PredictorParams,
    optim: ModuleOptimizer,
    /// Drives the predictors' minibatch order.
    rng: rand_chacha::ChaCha8Rng,
    agents: usize,
    obs_dim: usize,
    n_actions: usize,
    updates: usize,
    last_sync_episode: usize,
    device: Device,
}

/// A snapshot's files of the online networks (as they act), their targets and RMSprop.
const ONLINE_FILE: &str = "online.bpk";
const TARGET_FILE: &str = "target.bpk";
const RMSPROP_FILE: &str = "rmsprop.bpk";

/// What a snapshot keeps of a [`CdsLearner`] besides its files: the predictors with their
/// Adam state and targets, the generator of their minibatches and the counters.
#[derive(Serialize, Deserialize)]
pub struct LearnerState {
    predictors: HostPredictors,
    target_predictors: PredictorParams,
    rng: RngState,
    updates: usize,
    last_sync_episode: usize,
}

/// Host values to tensors on `device`.
fn t1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

impl CdsLearner {
    /// Fresh learners for `n_agents` agents (targets = online), drawn from `rng`.
    pub fn new<R: Rng>(
        cfg: &CdsConfig,
        n_agents: usize,
        obs_dim: usize,
        state_dim: usize,
        n_actions: usize,
        rng: &mut R,
    ) -> Self {
        let device = Device::flex();
        let ad = device.clone().autodiff();
        let online = cfg.init(n_agents, obs_dim, state_dim, n_actions, rng, &ad);
        let predictors = cfg.init_predictors(n_agents, obs_dim, n_actions, rng, &device);
        let acting = online.valid();
        Self {
            cfg: *cfg,
            target: acting.clone(),
            acting,
            online,
            predictors: HostPredictors::new(&predictors),
            target_predictors: PredictorParams::new(&predictors),
            // PyTorch's RMSprop has no momentum; burn's default has 0.9.
            optim: RmsPropConfig::new()
                .with_alpha(cfg.rms_alpha)
                .with_epsilon(cfg.rms_eps)
                .with_momentum(0.0)
                .init(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(rng.random()),
            agents: n_agents,
            obs_dim,
            n_actions,
            updates: 0,
            last_sync_episode: 0,
            device,
        }
    }

    /// The settings.
    pub fn config(&self) -> &CdsConfig {
        &self.cfg
    }

    /// Sets the RMSprop learning rate of the agent network and the mixer (fine-tuning).
    pub fn set_lr(&mut self, lr: f64) {
        self.cfg.lr = lr;
    }

    /// The current online networks, for acting elsewhere and saving
    /// ([`Module::save_file`]).
    pub fn networks(&self) -> &CdsNets {
        &self.acting
    }

    /// Replaces the online and target networks by those of a burnpack `file` written
    /// from [`Self::networks`] (a checkpoint or a pre-trained model).
    pub fn load_networks(&mut self, file: &std::path::Path) -> Result<(), String> {
        let nets = self
            .acting
            .clone()
            .try_load_file(file)
            .map_err(|e| format!("{}: cannot load the networks: {e}", file.display()))?;
        self.online = nets.clone().to_device(&self.device.clone().autodiff());
        self.target = nets.clone();
        self.acting = nets;
        Ok(())
    }

    /// Saves the networks, their targets and RMSprop's state into `dir` and returns the
    /// rest ([`crate::learn::family::Resumable`]).
    pub fn snapshot(&self, dir: &Path) -> anyhow::Result<LearnerState> {
        let saving = |name: &str, e: &dyn std::fmt::Display| {
            anyhow::anyhow!("saving {name} in {}: {e}", dir.display())
        };
        for (nets, name) in [(&self.acting, ONLINE_FILE), (&self.target, TARGET_FILE)] {
            let file = dir.join(name);
            nets.clone().save_file(file).map_err(|e| saving(name, &e))?;
        }
        // The record keys RMSprop's state by parameter id, which the network files keep.
        let file = dir.join(RMSPROP_FILE);
        self.optim
            .save(file)
            .map_err(|e| saving(RMSPROP_FILE, &e))?;
        Ok(LearnerState {
            predictors: self.predictors.clone(),
            target_predictors: self.target_predictors.clone(),
            rng: RngState::of(&self.rng),
            updates: self.updates,
            last_sync_episode: self.last_sync_episode,
        })
    }

    /// Continues from what [`Self::snapshot`] saved in `dir` (and returned), into this
    /// learner built with the same shapes.
    pub fn restore(&mut self, dir: &Path, state: LearnerState) -> anyhow::Result<()> {
        let loading = |name: &str, e: &dyn std::fmt::Display| {
            anyhow::anyhow!("{}: cannot load: {e}", dir.join(name).display())
        };
        let load = |nets: &CdsNets, name: &str| {
            let nets = nets.clone().try_load_file(dir.join(name));
            nets.map_err(|e| loading(name, &e))
        };
        // Into the online networks as they train (on the autodiff device, tracked).
        self.online = load(&self.online, ONLINE_FILE)?;
        self.target = load(&self.target, TARGET_FILE)?;
        self.acting = self.online.valid();
        let optim = self.optim.clone().load(dir.join(RMSPROP_FILE));
        self.optim = optim.map_err(|e| loading(RMSPROP_FILE, &e))?;
        self.predictors = state.predictors;
        self.target_predictors = state.target_predictors;
        self.rng = state.rng.rng();
        self.updates = state.updates;
        self.last_sync_episode = state.last_sync_episode;
        Ok(())
    }

    /// A zero recurrent state for `envs` parallel episodes.
    pub fn recurrent_state(&self, envs: usize) -> RecurrentState {
        self.acting.memory(envs)
    }

    /// One acting step of the current networks (see [`CdsNets`]'s [`QValues`]).
    pub fn q_values(&self, inputs: &[f32], hidden: &mut RecurrentState) -> Vec<f32> {
        self.acting.q_values(inputs, hidden)
    }

    /// Copies the online networks and predictors into their targets (hard update).
    pub fn sync_target(&mut self) {
        self.target = self.acting.clone();
        self.target_predictors = self.predictors.params().clone();
    }

    /// The code's schedule: copies the targets when `episode` (episodes played so far) is
    /// at least `target_update_episodes` past the last copy. Returns whether it copied.
    pub fn maybe_sync_target(&mut self, episode: usize) -> bool {
        let due = episode >= self.last_sync_episode + self.cfg.target_update_episodes;
        if due {
            self.sync_target();
            self.last_sync_episode = episode;
        }
        due
    }

    /// The batch's network inputs `[T + 1, agents * B, input]` (steps, then agent-major
    /// rows), as values.
    fn step_inputs(&self, b: &EpisodeBatch) -> Vec<f32> {
        let (n, l, k, d) = (b.episodes, b.steps + 1, b.agents, b.input_dim);
        let mut x = Vec::with_capacity(l * k * n * d);
        for t in 0..l {
            for a in 0..k {
                for e in 0..n {
                    let at = ((e * l + t) * k + a) * d;
                    x.extend_from_slice(&b.inputs[at..at + d]);
                }
            }
        }
        x
    }

    /// The online and target unrolls of `b`'s inputs: the online one's tape, and the
    /// target's hidden states per agent (`[agents, (T + 1) * B, H]` values).
    fn unrolls(&self, b: &EpisodeBatch) -> (UnrollTape, Vec<f32>) {
        let (l, rows, lens) = (b.steps + 1, b.agents * b.episodes, unroll_lens(b));
        let x = self.step_inputs(b);
        let target = self.target.agent.unroll(&x, l, rows, Some(&lens));
        let tape = self.acting.agent.unroll_taped(x, l, rows, Some(&lens));
        (tape, self.per_agent(&target, b.episodes))
    }

    /// Hidden states `[T + 1, agents * B, H]` to per-agent rows `[agents, (T + 1) * B, H]`.
    fn per_agent(&self, h: &[f32], episodes: usize) -> Vec<f32> {
        let block = episodes * self.hidden();
        swap_blocks(h, h.len() / (self.agents * block), self.agents, block)
    }

    /// The inverse of [`Self::per_agent`]: per-agent rows back to step-major ones.
    fn per_step(&self, h: &[f32], episodes: usize) -> Vec<f32> {
        let block = episodes * self.hidden();
        swap_blocks(h, self.agents, h.len() / (self.agents * block), block)
    }

    /// The agent network's GRU width.
    fn hidden(&self) -> usize {
        self.acting.agent.hidden()
    }

    /// The predictors' rows ([`PredictorRows`], without gradient) from the hidden states
    /// `h` (`[agents, (T + 1) * B, H]` values) of the online network: every transition
    /// slot's (agent-major, then time-major), or with `real_only` the real transitions'.
    fn predictor_data(&self, b: &EpisodeBatch, h: &[f32], real_only: bool) -> PredictorRows {
        let (n, t_max, k, d, od, a) = (
            b.episodes,
            b.steps,
            b.agents,
            b.input_dim,
            self.obs_dim,
            self.n_actions,
        );
        let (hd, m) = (self.hidden(), k * t_max * n);
        let mut features = Vec::with_capacity(m * (hd + od + a));
        let mut next_obs = Vec::with_capacity(m * od);
        let mut ids = Vec::with_capacity(m * k);
        for ag in 0..k {
            for t in 0..t_max {
                for e in (0..n).filter(|&e| !real_only || b.mask[e * t_max + t] > 0.0) {
                    // h_{t-1}: the hidden state after step t - 1, zero before the first step.
                    match t {
                        0 => features.resize(features.len() + hd, 0.0),
                        _ => {
                            let at = ((ag * (t_max + 1) + t - 1) * n + e) * hd;
                            features.extend_from_slice(&h[at..at + hd]);
                        }
                    }
                    let at = |s: usize| ((e * (t_max + 1) + s) * k + ag) * d;
                    features.extend_from_slice(&b.inputs[at(t)..at(t) + od]);
                    let act = features.len();
                    features.resize(act + a, 0.0);
                    features[act + b.actions[(e * t_max + t) * k + ag] as usize] = 1.0;
                    next_obs.extend_from_slice(&b.inputs[at(t + 1)..at(t + 1) + od]);
                    ids.extend((0..k).map(|i| f32::from(u8::from(i == ag))));
                }
            }
        }
        PredictorRows {
            features,
            next_obs,
            ids,
        }
    }

    /// The next states' masked actions as a penalty `[agents, T * B, A]` (rows as the
    /// next-state Q-values: agent-major, then `t * B + e` for state `t + 1`), or `None`
    /// when every action is allowed.
    fn disallowed_next(&self, b: &EpisodeBatch, device: &Device) -> Option<Tensor<3>> {
        if b.masks.is_empty() {
            return None;
        }
        let (n, t_max, k, a) = (b.episodes, b.steps, b.agents, self.n_actions);
        let mut penalty = Vec::with_capacity(k * t_max * n * a);
        for ag in 0..k {
            for t in 1..=t_max {
                for e in 0..n {
                    let at = ((e * (t_max + 1) + t) * k + ag) * a;
                    penalty.extend(
                        b.masks[at..at + a]
                            .iter()
                            .map(|&ok| if ok { 0.0 } else { -1e9 }),
                    );
                }
            }
        }
        Some(Tensor::from_data(
            TensorData::new(penalty, [k, t_max * n, a]),
            device,
        ))
    }

    /// Every parameter's gradient of the loss [`Self::update`] would minimise on `batch`,
    /// flattened in parameter order (agent network, then mixer), before clipping: for
    /// tests and diagnostics. Nothing is changed.
    pub fn flat_gradients(
        &self,
        batch: &EpisodeBatch,
        sup: Option<&Supervised>,
    ) -> Result<Vec<f32>, NumericError> {
        let forward = self.loss(batch, sup, &mut |_| {})?;
        let (grads, _) = self.gradients(forward, batch.episodes, &mut |_| {});
        let mut out = Vec::new();
        for (id, rank) in self.online.param_ids() {
            let g = match rank {
                2 => grads.get::<2>(id).map(|g| g.into_data()),
                _ => grads.get::<3>(id).map(|g| g.into_data()),
            };
            if let Some(g) = g {
                out.extend(g.try_into_vec::<f32>().expect("f32 gradient"));
            }
        }
        Ok(out)
    }

    /// The update's total loss (with gradient) and what it measured, or the first
    /// non-finite term. Kept in one piece: it is the update's forward pass, step by step
    /// in the order of the module doc, each step a call.
    fn loss(
        &self,
        b: &EpisodeBatch,
        sup: Option<&Supervised>,
        mark: &mut dyn FnMut(CdsPass),
    ) -> Result<Forward, NumericError> {
        let cfg = &self.cfg;
        let (n, t_max, k) = (b.episodes, b.steps, b.agents);
        assert!(t_max > 0, "an episode batch has a transition");
        let rows = t_max * n;
        let dev = &self.device;
        let ad = self.device.clone().autodiff();

        // Online unroll (taped for the hand-written backward pass through time, autodiff
        // from the hidden states on) and target unroll.
        let (tape, h_target) = self.unrolls(b);
        let l = t_max + 1;
        let h_rows = self.per_agent(tape.hidden_states(), n);
        mark(CdsPass::Unroll);
        // Autodiff starts at the Q-values, the heads' outputs and `Q_tot` (the heads' and
        // the mixer's backward passes are by hand, [`CdsAgent::heads_backward`] and
        // [`QMixer::backward_rows`]).
        let q_shape = [k, l * n, self.n_actions];
        let (q, local) = self.acting.agent.q_values_rows(&h_rows);
        let chosen_at = chosen_positions(b, self.n_actions);
        let chosen: Vec<f32> = chosen_at.iter().map(|&at| q[at]).collect();
        let q = Tensor::<3>::from_data(TensorData::new(q, q_shape), &ad).require_grad();
        let local = Tensor::<3>::from_data(TensorData::new(local, q_shape), &ad).require_grad();
        let q_target = self.target.agent.q_values_rows(&h_target).0;
        let q_target = Tensor::<3>::from_data(TensorData::new(q_target, q_shape), dev);

        let actions = taken_actions(b, &ad);
        let q_t = q.clone().narrow(1, 0, rows);
        let q_inner = q.clone().inner();
        let next = double_q_next(
            q_inner.clone().narrow(1, n, rows),
            q_target.narrow(1, n, rows),
            self.disallowed_next(b, dev),
        )
        .swap_dims(0, 1);
        mark(CdsPass::Heads);

        let (states, sd) = (states_time_major(b), b.state_dim);
        let (q_tot, mixer) = (self.acting.mixer).forward_rows(&chosen, &states[..rows * sd], true);
        let q_tot = Tensor::<1>::from_data(TensorData::new(q_tot, [rows]), &ad).require_grad();
        let next_states = &states[n * sd..(n + rows) * sd];
        let q_tot_next = self
            .target
            .mixer
            .forward_rows(&values(&next), next_states, false)
            .0;
        let q_tot_next = t1(q_tot_next, dev);
        mark(CdsPass::Mixer);

        let h_inner = Tensor::from_data(
            TensorData::new(h_rows.clone(), [k, l * n, self.hidden()]),
            dev,
        );
        let r_int = self.intrinsic(b, &h_rows, h_inner, q_inner.clone().narrow(1, 0, rows), dev);
        mark(CdsPass::Intrinsic);

        let mask_host = b.time_major(&b.mask);
        let mask = t1(mask_host.clone(), dev);
        let not_done = t1(b.time_major(&b.terminated), dev).neg().add_scalar(1.0);
        let y = td_target(
            t1(b.time_major(&b.rewards), dev),
            r_int.clone(),
            q_tot_next,
            not_done,
            cfg.beta,
            cfg.gamma,
        );
        let mask_ad = Tensor::from_inner(mask.clone());
        let (td, sq) = td_loss(q_tot.clone(), Tensor::from_inner(y), mask_ad.clone());
        let l1 = head_l1_loss(local.clone().narrow(1, 0, rows), mask_ad);
        let sup_loss = sup
            .filter(|s| s.kind != Supervision::None)
            .map(|s| self.supervised_loss(b, s, q_t.clone(), &ad));

        let host = self.statistics(
            [&td, &l1],
            sup_loss.as_ref(),
            r_int.abs() * mask.clone(),
            &mask_host,
            q_inner.narrow(1, 0, rows).argmax(2).equal(actions.inner()),
        )?;
        let priorities = priorities(b, sq.inner(), dev);
        mark(CdsPass::Losses);

        let mut loss = td + l1 * cfg.head_l1;
        if let (Some(s), Some(l)) = (sup, sup_loss) {
            loss = loss + l * s.weight;
        }
        let stats = CdsStats {
            td: host[0],
            head_l1: host[1],
            sup: host[2],
            r_int_mean: host[3],
            r_int_max: host[4],
            hit_prob: host[5],
            grad_norm: 0.0,
            priorities,
        };
        Ok(Forward {
            loss,
            stats,
            q,
            local,
            q_tot,
            chosen_at,
            mixer,
            states: states[..rows * sd].to_vec(),
            hidden: h_rows,
            tape,
        })
    }

    /// CDS's intrinsic reward `[T * B]` (without gradient) from the online hidden
    /// states `h` `[agents, (T + 1) * B, H]` (`h_rows` their values) and Q-values `q`
    /// `[agents, T * B, A]`.
    fn intrinsic(
        &self,
        b: &EpisodeBatch,
        h_rows: &[f32],
        h: Tensor<3>,
        q: Tensor<3>,
        dev: &Device,
    ) -> Tensor<1> {
        let (k, rows, beta1) = (b.agents, b.steps * b.episodes, self.cfg.beta1);
        // The real transitions only; the padding's terms are zero (and masked).
        let mask = b.time_major(&b.mask);
        let real: Vec<usize> = (0..k * rows).filter(|&i| mask[i % rows] > 0.0).collect();
        let [log_p, log_q] = self
            .target_predictors
            .log_liks_of(&self.predictor_data(b, h_rows, true), k * rows)
            .map(|v| {
                let v = scatter_rows(&v, 1, &real, k * rows);
                Tensor::<2>::from_data(TensorData::new(v, [k, rows]), dev)
            });
        let obs_div = obs_divergence(log_q, log_p, beta1);
        let cross = self.acting.agent.cross_q(h.narrow(1, 0, rows));
        let pi_div = policy_divergence(q, cross, beta1);
        intrinsic_reward(obs_div, pi_div, self.cfg.beta2)
    }

    /// The update's statistics, read back from the device at once: the TD and head
    /// losses, the supervised loss, the mean and largest `|r_int|` over real steps
    /// (`abs_r`, masked) and how often the greedy action is the taken one (`hit`
    /// `[agents, T * B]`); or the first non-finite loss term.
    fn statistics(
        &self,
        [td, l1]: [&Tensor<1>; 2],
        sup_loss: Option<&Tensor<1>>,
        abs_r: Tensor<1>,
        mask_host: &[f32],
        hit: Tensor<3, Bool>,
    ) -> Result<[f32; 6], NumericError> {
        let dev = &self.device;
        let [k, rows, _] = hit.dims();
        let mask = t1(mask_host.to_vec(), dev);
        let n_real = mask_host.iter().sum::<f32>().max(1.0);
        let hit = hit.float().reshape([k, rows]).mean_dim(0).reshape([rows]) * mask;
        let zero = Tensor::<1>::zeros([1], dev);
        let host = Tensor::cat(
            vec![
                td.clone().inner(),
                l1.clone().inner(),
                sup_loss.map_or(zero, |s| s.clone().inner()),
                abs_r.clone().sum() / n_real,
                abs_r.max(),
                hit.sum() / n_real,
            ],
            0,
        )
        .into_data()
        .try_into_vec::<f32>()
        .expect("f32 statistics");
        for (term, value) in [
            ("td loss", host[0]),
            ("head l1 loss", host[1]),
            ("supervised loss", host[2]),
            ("intrinsic reward", host[4]),
        ] {
            if !value.is_finite() {
                return Err(NumericError {
                    term,
                    value,
                    agent: 0,
                    update: self.updates,
                });
            }
        }
        Ok(std::array::from_fn(|i| host[i]))
    }

    /// The gradients of the forward pass's loss for every online parameter: autodiff down
    /// to the hidden states, then back through time by hand.
    fn gradients(
        &self,
        f: Forward,
        episodes: usize,
        mark: &mut dyn FnMut(CdsPass),
    ) -> (GradientsParams, CdsStats) {
        let mut grads = f.loss.backward();
        let d_tot = f
            .q_tot
            .grad_remove(&mut grads)
            .expect("a gradient of Q_tot");
        let dq_sup = f.q.grad_remove(&mut grads).map(|g| values(&g));
        let dlocal = f
            .local
            .grad_remove(&mut grads)
            .expect("a gradient of the heads");
        let mut params = GradientsParams::from_grads(grads, &self.online);
        let mixer = &self.acting.mixer;
        let d_chosen = mixer.backward_rows(&f.mixer, &f.states, &values(&d_tot), &mut params);
        // The taken actions' gather: its backward pass scatters into zeros; then the
        // supervised loss's gradient, if any.
        let mut dq = vec![0.0f32; f.q.shape().num_elements()];
        for (&at, &d) in f.chosen_at.iter().zip(&d_chosen) {
            dq[at] += d;
        }
        if let Some(sup) = dq_sup {
            dq.iter_mut().zip(sup).for_each(|(d, s)| *d += s);
        }
        let agent = &self.acting.agent;
        let dh = agent.heads_backward(&f.hidden, &dq, &values(&dlocal), &mut params);
        mark(CdsPass::Backward);
        let dh = self.per_step(&dh, episodes);
        for (id, g) in self.acting.agent.backward(&f.tape, &dh) {
            params.register(id, g);
        }
        mark(CdsPass::Through);
        (params, f.stats)
    }

    /// The DQN family's supervised loss on each agent's Q-values `[agents, T * B, A]` at
    /// the steps with an expert action, averaged over agents.
    fn supervised_loss(
        &self,
        b: &EpisodeBatch,
        s: &Supervised,
        q: Tensor<3>,
        ad: &Device,
    ) -> Tensor<1> {
        let (n, t_max, k, a) = (b.episodes, b.steps, b.agents, self.n_actions);
        let rows = t_max * n;
        let expert: Vec<u8> = (0..k * rows)
            .map(|i| {
                let (ag, r) = (i / rows, i % rows);
                b.targets[((r % n) * t_max + r / n) * k + ag]
            })
            .collect();
        // Only real steps with an expert action count (padding carries none, but the
        // mask decides).
        let mask = b.time_major(&b.mask);
        let mut weight = vec![0.0f32; k * rows];
        for ag in 0..k {
            let row = &expert[ag * rows..(ag + 1) * rows];
            let has = |r: usize| row[r] != NO_TARGET && mask[r] > 0.0;
            let n_expert = (0..rows).filter(|&r| has(r)).count().max(1);
            for r in 0..rows {
                weight[ag * rows + r] = f32::from(u8::from(has(r))) / n_expert as f32;
            }
        }
        let idx: Vec<i64> = expert
            .iter()
            .map(|&e| if e == NO_TARGET { 0 } else { i64::from(e) })
            .collect();
        let weight = Tensor::<2>::from_data(TensorData::new(weight, [k, rows]), ad);
        let per_agent = match s.kind {
            Supervision::Margin => {
                let mut onehot = vec![0.0f32; k * rows * a];
                for (i, &e) in idx.iter().enumerate() {
                    onehot[i * a + e as usize] = 1.0;
                }
                let onehot = Tensor::<3>::from_data(TensorData::new(onehot, [k, rows, a]), ad);
                let idx = Tensor::<3, Int>::from_data(TensorData::new(idx, [k, rows, 1]), ad);
                margin_loss(q, idx, onehot, weight, s.margin)
            }
            _ => {
                let idx = Tensor::<3, Int>::from_data(TensorData::new(idx, [k, rows, 1]), ad);
                action_supervision_loss(q, idx, weight)
            }
        };
        per_agent.mean()
    }

    /// One update on `batch` (see the module docs), with the supervised term `sup` of a
    /// demonstration variant on the episodes' expert actions. Returns what it measured,
    /// including each episode's new priority, or the first non-finite term (nothing is
    /// changed then).
    pub fn update(
        &mut self,
        batch: &EpisodeBatch,
        sup: Option<&Supervised>,
    ) -> Result<CdsStats, NumericError> {
        self.update_marked(batch, sup, &mut |_| {})
    }

    /// [`Self::update`], calling `mark` at the end of each of its parts, in the order of
    /// [`CdsPass::ALL`] (a non-finite term ends it after [`CdsPass::Losses`]).
    pub fn update_marked(
        &mut self,
        batch: &EpisodeBatch,
        sup: Option<&Supervised>,
        mark: &mut dyn FnMut(CdsPass),
    ) -> Result<CdsStats, NumericError> {
        let forward = self.loss(batch, sup, mark)?;
        self.updates += 1;
        let (mut grads, mut stats) = self.gradients(forward, batch.episodes, mark);
        stats.grad_norm = clip_grad_norm(&mut grads, &self.online.param_ids(), self.cfg.grad_clip);
        self.online = self.optim.step(self.cfg.lr, self.online.clone(), grads);
        self.acting = self.online.valid();
        mark(CdsPass::Optimizer);
        Ok(stats)
    }

    /// Trains both predictors on `batch` (the code's `train_predict`): `predictor_epochs`
    /// passes over its transitions (every agent's), in shuffled minibatches of
    /// `predictor_batch` (the last one smaller); each minibatch with real transitions
    /// takes one Adam step per predictor after clipping its gradient norm
    /// ([`HostPredictors::step`]).
    pub fn train_predictors(&mut self, batch: &EpisodeBatch) -> PredictorStats {
        let (n, k) = (batch.episodes, batch.agents);
        let x = self.step_inputs(batch);
        let lens = unroll_lens(batch);
        let h = self
            .acting
            .agent
            .unroll(&x, batch.steps + 1, k * n, Some(&lens));
        let data = self.predictor_data(batch, &self.per_agent(&h, n), false);
        let mask: Vec<f32> = (0..k).flat_map(|_| batch.time_major(&batch.mask)).collect();
        let (mut sum, mut count) = ([0.0f32; 2], 0usize);
        let mut order: Vec<usize> = (0..mask.len()).collect();
        for _ in 0..self.cfg.predictor_epochs {
            order.shuffle(&mut self.rng);
            for chunk in order.chunks(self.cfg.predictor_batch.max(1)) {
                if chunk.iter().all(|&i| mask[i] == 0.0) {
                    continue;
                }
                let (lr, clip) = (self.cfg.predictor_lr, self.cfg.predictor_clip);
                let losses = self.predictors.step(&data, &mask, chunk, lr, clip);
                sum[0] += losses[0];
                sum[1] += losses[1];
                count += 1;
            }
        }
        let c = count.max(1) as f32;
        PredictorStats {
            no_id: sum[0] / c,
            with_id: sum[1] / c,
        }
    }
}

/// The states each unroll row (agent-major, then episode) runs: its episode's
/// transitions and the state after the last; the padding after them is left out (no
/// loss term reads it: the mask, the targets and the next-state values see to that).
fn unroll_lens(b: &EpisodeBatch) -> Vec<usize> {
    let (n, t) = (b.episodes, b.steps);
    let len = |e: usize| {
        b.mask[e * t..(e + 1) * t]
            .iter()
            .filter(|&&m| m > 0.0)
            .count()
    };
    (0..b.agents * n).map(|r| len(r % n) + 1).collect()
}

/// Every agent's taken action `[agents, T * B, 1]`, rows agent-major then time-major.
fn taken_actions(b: &EpisodeBatch, ad: &Device) -> Tensor<3, Int> {
    let (n, t_max, k) = (b.episodes, b.steps, b.agents);
    let rows = t_max * n;
    let actions: Vec<i64> = (0..k * rows)
        .map(|i| {
            let (ag, r) = (i / rows, i % rows);
            i64::from(b.actions[((r % n) * t_max + r / n) * k + ag])
        })
        .collect();
    Tensor::from_data(TensorData::new(actions, [k, rows, 1]), ad)
}

/// The global states `[(T + 1) * B, state]` values, time-major.
fn states_time_major(b: &EpisodeBatch) -> Vec<f32> {
    let (n, t_max, sd) = (b.episodes, b.steps, b.state_dim);
    (0..(t_max + 1) * n)
        .flat_map(|r| {
            let at = ((r % n) * (t_max + 1) + r / n) * sd;
            b.states[at..at + sd].iter().copied()
        })
        .collect()
}

/// `v` as `[outer, inner]` blocks of `block` values, reordered to `[inner, outer]`.
fn swap_blocks(v: &[f32], outer: usize, inner: usize, block: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(v.len());
    for i in 0..inner {
        for o in 0..outer {
            let at = (o * inner + i) * block;
            out.extend_from_slice(&v[at..at + block]);
        }
    }
    out
}

/// Where each taken action's value is in the Q-values `[agents, (T + 1) * B, A]`, for
/// the transitions' rows `[T * B, agents]` (time-major, agents side by side): the
/// mixer's input.
fn chosen_positions(b: &EpisodeBatch, actions: usize) -> Vec<usize> {
    let (n, t_max, k) = (b.episodes, b.steps, b.agents);
    let per_agent = (t_max + 1) * n;
    (0..t_max * n * k)
        .map(|i| {
            let (r, ag) = (i / k, i % k);
            let a = b.actions[((r % n) * t_max + r / n) * k + ag] as usize;
            (ag * per_agent + r) * actions + a
        })
        .collect()
}

/// Each episode's replay priority: its summed squared TD error `sq` `[T * B]` over its
/// real steps.
fn priorities(b: &EpisodeBatch, sq: Tensor<1>, dev: &Device) -> Vec<f32> {
    let (n, t_max) = (b.episodes, b.steps);
    let sq = sq.reshape([t_max, n]).sum_dim(0).reshape([n]);
    let per_ep = t1(
        (0..n)
            .map(|e| {
                b.mask[e * t_max..(e + 1) * t_max]
                    .iter()
                    .sum::<f32>()
                    .max(1.0)
            })
            .collect(),
        dev,
    );
    (sq / per_ep)
        .into_data()
        .try_into_vec::<f32>()
        .expect("f32 priorities")
}

/// Rescales the gradients of the parameters `ids` (with their ranks) together to an L2
/// norm of at most `max_norm`, as `torch.nn.utils.clip_grad_norm_`; returns the norm
/// before clipping.
pub(super) fn clip_grad_norm(
    grads: &mut GradientsParams,
    ids: &[(ParamId, usize)],
    max_norm: f32,
) -> f32 {
    let squared = ids
        .iter()
        .filter_map(|&(id, rank)| match rank {
            2 => grads.get::<2>(id).map(|g| g.powi_scalar(2).sum()),
            _ => grads.get::<3>(id).map(|g| g.powi_scalar(2).sum()),
        })
        .reduce(|a, b| a + b);
    let Some(squared) = squared else { return 0.0 };
    let norm = squared.sqrt();
    let scale = (norm.clone().add_scalar(1e-6).recip() * max_norm).clamp_max(1.0);
    for &(id, rank) in ids {
        match rank {
            2 => {
                if let Some(g) = grads.remove::<2>(id) {
                    grads.register(id, g * scale.clone().reshape([1, 1]));
                }
            }
            _ => {
                if let Some(g) = grads.remove::<3>(id) {
                    grads.register(id, g * scale.clone().reshape([1, 1, 1]));
                }
            }
        }
    }
    norm.into_scalar()
}
