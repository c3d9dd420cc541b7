//! The DQN family in the training loop: its learner, its replay of transitions (or
//! episodes) and its schedule, an update every `update_every` target steps and a target
//! copy every `target_update` updates, counted over both phases.

use super::learner::{DiagnosticCounts, Diagnostics, Learner, NumericError};
use super::method::Method;
use super::qnet::{QNet, QNetConfig};
use crate::learn::family::{Family, Labelling};
use crate::learn::replay::{Replay, ReplayConfig, StoredEpisode};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The DQN family's schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DqSchedule {
    /// Discount factor.
    pub gamma: f32,
    /// Environment steps per update during target training.
    pub update_every: usize,
    /// Updates between hard copies of the online into the target network.
    pub target_update: usize,
    /// Adam learning rate of target training (`None`: the pre-training one).
    pub finetune_lr: Option<f64>,
}

/// The DQN family's learning agents with their replay (see the module docs).
pub struct DqFamily {
    learner: Learner,
    replay: Replay,
    replay_cfg: ReplayConfig,
    method: Method,
    schedule: DqSchedule,
    updates: usize,
    /// Target steps not yet paid for by an update.
    pending: usize,
    /// The target-training demonstrations still to enter replay (at target training).
    later_demos: Vec<StoredEpisode>,
    diagnostics: DiagnosticCounts,
    network: QNetConfig,
}

/// The family's state besides the networks and the optimiser, in a snapshot (laid out
/// by [`crate::learn::train`]'s snapshot, so that one file format holds both).
pub struct DqState {
    /// Updates so far (both phases).
    pub updates: usize,
    /// Target steps not yet paid for by an update.
    pub pending: usize,
    /// The method (its weights switched to fine-tuning once target training started).
    pub method: Method,
    /// The replay buffer.
    pub replay: Replay,
    /// Diagnostic counts since the last evaluation.
    pub diagnostics: DiagnosticCounts,
}

impl DqFamily {
    /// The family around a fresh `learner` (of networks `network`) and `replay` (holding
    /// the demonstrations of pre-training), with `later_demos` to add when target
    /// training starts.
    pub fn new(
        learner: Learner,
        network: QNetConfig,
        replay: (Replay, ReplayConfig, Vec<StoredEpisode>),
        method: Method,
        schedule: DqSchedule,
    ) -> Self {
        let (replay, replay_cfg, later_demos) = replay;
        Self {
            learner,
            replay,
            replay_cfg,
            method,
            schedule,
            updates: 0,
            pending: 0,
            later_demos,
            diagnostics: DiagnosticCounts::default(),
            network,
        }
    }

    /// Saves the networks and the optimiser into `dir` and returns the rest of the state.
    pub fn snapshot(&self, dir: &Path) -> anyhow::Result<DqState> {
        self.learner.snapshot(dir)?;
        Ok(DqState {
            updates: self.updates,
            pending: self.pending,
            method: self.method,
            replay: self.replay.clone(),
            diagnostics: self.diagnostics,
        })
    }

    /// Continues from a [`DqFamily::snapshot`] (`dir` and its state), target training
    /// begun or not.
    pub fn restore(
        &mut self,
        dir: &Path,
        state: DqState,
        target_started: bool,
    ) -> anyhow::Result<()> {
        self.learner.restore(&self.network, dir)?;
        if target_started {
            if let Some(lr) = self.schedule.finetune_lr {
                self.learner.set_lr(lr);
            }
            self.later_demos.clear();
        }
        self.updates = state.updates;
        self.pending = state.pending;
        self.method = state.method;
        self.replay = state.replay;
        self.diagnostics = state.diagnostics;
        Ok(())
    }

    /// One update of every agent on one sampled batch; priorities follow the agents'
    /// mean absolute TD error; the importance-sampling exponent anneals with `progress`.
    fn update(&mut self, rng: &mut ChaCha8Rng, progress: f64) -> Result<(), NumericError> {
        let beta = self.replay_cfg.beta0 + (1.0 - self.replay_cfg.beta0) * progress;
        let batch = self.replay.sample(rng, beta);
        let out = self
            .learner
            .update(&batch, &self.method, self.schedule.gamma)?;
        self.diagnostics.add(&out.diagnostics);
        self.replay.update_priorities(&batch.leaves, &out.abs_td);
        self.updates += 1;
        if self
            .updates
            .is_multiple_of(self.schedule.target_update.max(1))
        {
            self.learner.sync_target();
        }
        Ok(())
    }
}

impl Family for DqFamily {
    type Nets = QNet;

    fn networks(&self) -> &QNet {
        self.learner.networks()
    }

    fn centralised(&self) -> bool {
        false
    }

    fn labelling(&self) -> Labelling {
        Labelling {
            supervision: self.method.supervision,
            target: self.method.target,
            rows: self.method.weights.rows,
            coverage: self.method.weights.coverage,
        }
    }

    fn uses_demos(&self) -> bool {
        self.method.demos
    }

    fn begin_target(&mut self) {
        self.method.weights = self.method.weights.finetuning();
        if let Some(lr) = self.schedule.finetune_lr {
            self.learner.set_lr(lr);
        }
        for ep in std::mem::take(&mut self.later_demos) {
            self.replay.add_demo(ep);
        }
    }

    fn take_diagnostics(&mut self) -> Option<Diagnostics> {
        std::mem::take(&mut self.diagnostics).summary()
    }

    fn pretrain(&mut self, rng: &mut ChaCha8Rng) -> Result<(), NumericError> {
        self.update(rng, 0.0)
    }

    fn store(&mut self, episode: StoredEpisode, _: Vec<f32>) {
        self.replay.push(episode);
    }

    fn learn(
        &mut self,
        rng: &mut ChaCha8Rng,
        steps: usize,
        progress: f64,
    ) -> Result<usize, NumericError> {
        let every = self.schedule.update_every.max(1);
        self.pending += steps;
        let mut updates = 0;
        // Without demonstrations the buffer fills only as episodes end: updates wait.
        while self.pending >= every && self.replay.transitions() > 0 {
            self.pending -= every;
            self.update(rng, progress)?;
            updates += 1;
        }
        Ok(updates)
    }
}
