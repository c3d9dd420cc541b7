//! The CDS family in the training loop: its learner, a prioritized replay of whole
//! episodes with their global states, and the public code's schedule, in which one
//! update stands for one episode (pymarl trains once per episode): an update on
//! `batch_episodes` episodes every `update_every` target steps once replay holds
//! `burn_in_episodes` agent episodes (every pre-training update), the predictors trained
//! every `predictor_every` updates (on `predictor_sample`'s episodes, on the update's
//! batch in pre-training), the targets copied every `target_update_episodes` updates.
//! Counting steps rather than episodes keeps the cost independent of how long the
//! episodes are. Target training explores by `[cds]`'s epsilon schedule.

use super::batch::EpisodeBatch;
use super::config::{CdsConfig, PredictorSample};
use super::learner::{CdsLearner, CdsNets, LearnerState};
use super::method::CdsMethod;
use crate::env::MultiAgentEnv;
use crate::learn::diagnostics::NumericError;
use crate::learn::dq::method::LossWeights;
use crate::learn::family::{init_rng, Family, Labelling, Resumable};
use crate::learn::replay::{EpisodeReplay, StoredEpisode};
use crate::learn::supervision::{Coverage, SupervisedRows};
use crate::learn::task::{demo_indices, demo_states, stored_demo, Task};
use crate::learn::train::{TrainConfig, Trainer};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A stored episode and its global states (`(len + 1) x state_dim`).
type WithStates = (StoredEpisode, Vec<f32>);

/// The family's state besides the files of its learner, in a snapshot.
#[derive(Serialize, Deserialize)]
pub struct CdsState {
    learner: LearnerState,
    replay: EpisodeReplay<WithStates>,
    clock: usize,
    pending: usize,
    /// The method's weights (switched to fine-tuning once target training started).
    weights: LossWeights,
}

/// The CDS learning agents with their replay (see the module docs).
pub struct CdsFamily {
    learner: CdsLearner,
    method: CdsMethod,
    replay: EpisodeReplay<WithStates>,
    state_dim: usize,
    /// Updates in both phases.
    clock: usize,
    /// Target steps not yet paid for by an update.
    pending: usize,
}

impl CdsFamily {
    /// A trainer of `method`'s learners on `task`: fresh networks (seeded by `seed`) and,
    /// when the method learns from them, the demonstrations with their global states in
    /// replay. `train` gives the budgets and the evaluation schedule; `cds` the
    /// exploration and everything the family learns by.
    pub fn trainer<'a, E: MultiAgentEnv + Clone>(
        train: TrainConfig,
        cds: CdsConfig,
        method: CdsMethod,
        task: Task<'a, E>,
        seed: u64,
    ) -> Trainer<'a, E, Self> {
        let spec = task.env.spec();
        let learner = CdsLearner::new(
            &cds,
            task.learners.len(),
            spec.obs_dim,
            spec.state_dim,
            spec.n_actions,
            &mut init_rng(seed),
        );
        let demos = match task.demos.filter(|_| method.demos) {
            Some(d) => demo_indices(&task)
                .map(|i| {
                    let ep = &d.episodes[i];
                    let stored = stored_demo(ep, &spec, &task.learners);
                    (stored, demo_states(&task.env, ep))
                })
                .collect(),
            None => Vec::new(),
        };
        let family = Self::new(learner, method, demos, spec.state_dim);
        let train = TrainConfig {
            epsilon_start: cds.epsilon_start,
            epsilon_end: cds.epsilon_end,
            epsilon_decay_steps: cds.epsilon_decay_steps,
            ..train
        };
        Trainer::with_family(train, family, task, seed)
    }

    /// The family around a fresh `learner`, with the demonstrations (and their global
    /// states, `state_dim` per step) in replay.
    fn new(
        learner: CdsLearner,
        method: CdsMethod,
        demos: Vec<WithStates>,
        state_dim: usize,
    ) -> Self {
        let cfg = *learner.config();
        Self {
            replay: EpisodeReplay::new(
                cfg.buffer_episodes,
                cfg.priority_alpha,
                cfg.new_priority,
                demos,
            ),
            learner,
            method,
            state_dim,
            clock: 0,
            pending: 0,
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

    /// One update on a prioritized batch, with the method's supervised term, then the
    /// predictors (in target training on `predictor_sample`'s episodes, in pre-training
    /// on the update's batch) and the target copy when due.
    fn update(&mut self, rng: &mut ChaCha8Rng, target: bool) -> Result<(), NumericError> {
        let cfg = self.cfg();
        let slots = self.replay.sample(rng, cfg.batch_episodes);
        let batch = self.batch(&slots);
        let stats = self
            .learner
            .update(&batch, self.method.supervised().as_ref())?;
        self.replay.update_priorities(&slots, &stats.priorities);
        self.clock += 1;
        if self.clock.is_multiple_of(cfg.predictor_every) {
            let slots = match cfg.predictor_sample {
                _ if !target => Vec::new(),
                PredictorSample::Uniform => self.replay.uniform(rng, cfg.batch_episodes),
                PredictorSample::Latest => self.replay.latest(cfg.predictor_every),
            };
            let own = (!slots.is_empty()).then(|| self.batch(&slots));
            self.learner
                .train_predictors(own.as_ref().unwrap_or(&batch));
        }
        self.learner.maybe_sync_target(self.clock);
        Ok(())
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

    fn labelling(&self) -> Labelling {
        Labelling {
            supervision: self.method.supervision,
            target: self.method.target,
            rows: SupervisedRows::All,
            coverage: Coverage::Clamp,
        }
    }

    fn uses_demos(&self) -> bool {
        self.method.demos
    }

    fn begin_target(&mut self) {
        if !self.method.demos {
            return;
        }
        self.method.weights = self.method.weights.finetuning();
        if let Some(lr) = self.cfg().finetune_lr {
            self.learner.set_lr(lr);
        }
    }

    fn pretrain(&mut self, rng: &mut ChaCha8Rng) -> Result<(), NumericError> {
        self.update(rng, false)
    }

    fn store(&mut self, episode: StoredEpisode, states: Vec<f32>) {
        self.replay.push((episode, states));
    }

    fn learn(&mut self, rng: &mut ChaCha8Rng, steps: usize, _: f64) -> Result<usize, NumericError> {
        let cfg = self.cfg();
        let every = cfg.update_every;
        if self.replay.agent_episodes() < cfg.burn_in_episodes
            || self.replay.len() < cfg.batch_episodes
        {
            // As pymarl: no update before the buffer holds its burn-in and a batch, and no
            // backlog after.
            self.pending = 0;
            return Ok(0);
        }
        self.pending += steps;
        let mut updates = 0;
        while self.pending >= every {
            self.pending -= every;
            self.update(rng, true)?;
            updates += 1;
        }
        Ok(updates)
    }
}

impl Resumable for CdsFamily {
    type State = CdsState;

    fn snapshot(&self, dir: &Path) -> anyhow::Result<CdsState> {
        Ok(CdsState {
            learner: self.learner.snapshot(dir)?,
            replay: self.replay.clone(),
            clock: self.clock,
            pending: self.pending,
            weights: self.method.weights,
        })
    }

    fn restore(&mut self, dir: &Path, state: CdsState, target_started: bool) -> anyhow::Result<()> {
        self.learner.restore(dir, state.learner)?;
        if target_started && self.method.demos {
            if let Some(lr) = self.cfg().finetune_lr {
                self.learner.set_lr(lr);
            }
        }
        self.replay = state.replay;
        self.clock = state.clock;
        self.pending = state.pending;
        // The job's own method with the snapshot's weights: a twin's pre-training differs
        // only in the action targets to come.
        self.method.weights = state.weights;
        Ok(())
    }
}
