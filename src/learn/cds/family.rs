//! The CDS family in the training loop: its learner, a prioritized replay of whole
//! episodes with their global states, and the public code's schedule counted in
//! episodes: an update on `batch_episodes` episodes every `update_every_episodes`
//! episodes played, the predictors trained on the latest `predictor_every` episodes every
//! `predictor_every` episodes, the targets copied every `target_update_episodes`. In
//! pre-training an update stands for an episode (one update per episode, as pymarl's
//! runner), so the same settings give the schedule of both phases.

use super::batch::EpisodeBatch;
use super::config::CdsConfig;
use super::learner::{CdsLearner, CdsNets};
use super::method::CdsMethod;
use crate::learn::dq::learner::NumericError;
use crate::learn::dq::method::{ActionTarget, Supervision};
use crate::learn::family::Family;
use crate::learn::replay::{EpisodeReplay, StoredEpisode};
use rand_chacha::ChaCha8Rng;

/// A stored episode and its global states (`(len + 1) x state_dim`).
type WithStates = (StoredEpisode, Vec<f32>);

/// The CDS learning agents with their replay (see the module docs).
pub struct CdsFamily {
    learner: CdsLearner,
    method: CdsMethod,
    replay: EpisodeReplay<WithStates>,
    state_dim: usize,
    /// Episodes so far: pre-training updates, then target-training episodes played.
    clock: usize,
    /// Episodes played since the last update.
    pending: usize,
    /// Episodes since the predictors were last trained.
    since_predictors: usize,
}

impl CdsFamily {
    /// The family around a fresh `learner`, with the demonstrations (and their global
    /// states, `state_dim` per step) in replay.
    pub fn new(
        learner: CdsLearner,
        method: CdsMethod,
        demos: Vec<WithStates>,
        state_dim: usize,
    ) -> Self {
        let cfg = *learner.config();
        Self {
            replay: EpisodeReplay::new(cfg.buffer_episodes, cfg.priority_alpha, demos),
            learner,
            method,
            state_dim,
            clock: 0,
            pending: 0,
            since_predictors: 0,
        }
    }

    fn cfg(&self) -> CdsConfig {
        *self.learner.config()
    }

    /// The episodes in `slots` as one padded batch.
    fn batch(&self, slots: &[usize]) -> EpisodeBatch {
        let eps: Vec<(&StoredEpisode, &[f32])> = slots
            .iter()
            .map(|&s| {
                let (ep, states) = self.replay.get(s);
                (ep, states.as_slice())
            })
            .collect();
        EpisodeBatch::from_episodes(&eps, self.state_dim)
    }

    /// One update on a prioritized batch, with the method's supervised term; returns the
    /// batch for the predictors.
    fn update(&mut self, rng: &mut ChaCha8Rng) -> Result<EpisodeBatch, NumericError> {
        let slots = self.replay.sample(rng, self.cfg().batch_episodes);
        let batch = self.batch(&slots);
        let stats = self
            .learner
            .update(&batch, self.method.supervised().as_ref())?;
        self.replay.update_priorities(&slots, &stats.priorities);
        Ok(batch)
    }
}

impl Family for CdsFamily {
    type Nets = CdsNets;

    fn networks(&self) -> &CdsNets {
        self.learner.networks()
    }

    fn centralised(&self) -> bool {
        true
    }

    fn supervision(&self) -> (Supervision, ActionTarget) {
        (self.method.supervision, self.method.target)
    }

    fn pretrain(&mut self, rng: &mut ChaCha8Rng) -> Result<(), NumericError> {
        let batch = self.update(rng)?;
        self.clock += 1;
        if self.clock.is_multiple_of(self.cfg().predictor_every) {
            self.learner.train_predictors(&batch);
        }
        self.learner.maybe_sync_target(self.clock);
        Ok(())
    }

    fn store(&mut self, episode: StoredEpisode, states: Vec<f32>) {
        self.replay.push((episode, states));
        self.clock += 1;
        self.pending += 1;
        self.since_predictors += 1;
    }

    fn learn(&mut self, rng: &mut ChaCha8Rng, _: usize, _: f64) -> Result<usize, NumericError> {
        let cfg = self.cfg();
        let every = cfg.update_every_episodes;
        let mut updates = 0;
        if self.replay.len() < cfg.batch_episodes {
            // As pymarl: no update before the buffer holds a batch, and no backlog after.
            self.pending = 0;
        }
        while self.pending >= every {
            self.pending -= every;
            self.update(rng)?;
            updates += 1;
        }
        if self.since_predictors >= cfg.predictor_every {
            self.since_predictors = 0;
            let latest = self.replay.latest(cfg.predictor_every);
            self.learner.train_predictors(&self.batch(&latest));
        }
        self.learner.maybe_sync_target(self.clock);
        Ok(updates)
    }
}
