//! The DQN family in the training loop: its learner, its replay of transitions (or
//! episodes) and its schedule, an update every `update_every` target steps and a target
//! copy every `target_update` updates, counted over both phases.

use super::learner::{Learner, NumericError};
use super::method::{ActionTarget, Method, Supervision};
use super::qnet::QNet;
use crate::learn::family::Family;
use crate::learn::replay::{Replay, ReplayConfig, StoredEpisode};
use rand_chacha::ChaCha8Rng;

/// The DQN family's schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DqSchedule {
    /// Discount factor.
    pub gamma: f32,
    /// Environment steps per update during target training.
    pub update_every: usize,
    /// Updates between hard copies of the online into the target network.
    pub target_update: usize,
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
}

impl DqFamily {
    /// The family around a fresh `learner` and `replay` (holding the demonstrations).
    pub fn new(
        learner: Learner,
        replay: Replay,
        replay_cfg: ReplayConfig,
        method: Method,
        schedule: DqSchedule,
    ) -> Self {
        Self {
            learner,
            replay,
            replay_cfg,
            method,
            schedule,
            updates: 0,
            pending: 0,
        }
    }

    /// One update of every agent on one sampled batch; priorities follow the agents'
    /// mean absolute TD error; the importance-sampling exponent anneals with `progress`.
    fn update(&mut self, rng: &mut ChaCha8Rng, progress: f64) -> Result<(), NumericError> {
        let beta = self.replay_cfg.beta0 + (1.0 - self.replay_cfg.beta0) * progress;
        let batch = self.replay.sample(rng, beta);
        let (_, mean_td) = self
            .learner
            .update(&batch, &self.method, self.schedule.gamma)?;
        self.replay.update_priorities(&batch.leaves, &mean_td);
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

    fn supervision(&self) -> (Supervision, ActionTarget) {
        (self.method.supervision, self.method.target)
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
