//! The DQN family in the training loop: its learner, its replay of transitions (or
//! episodes) and its schedule, an update every `update_every` target steps and a target
//! copy every `target_update` updates, counted over both phases.

use super::learner::Learner;
use super::method::Method;
use super::qnet::{QNet, QNetConfig};
use crate::env::MultiAgentEnv;
use crate::learn::diagnostics::{DiagnosticCounts, Diagnostics, NumericError};
use crate::learn::family::{init_rng, Family, Labelling, Resumable};
use crate::learn::replay::{Replay, ReplayConfig, StoredEpisode, TargetDemos};
use crate::learn::task::{stored_demo, Task};
use crate::learn::train::{TrainConfig, Trainer};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Everything a DQN-family trainer needs besides the method and the task.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DqConfig {
    /// Budgets and hyper-parameters.
    pub train: TrainConfig,
    /// Network sizes.
    pub network: QNetConfig,
    /// Replay settings.
    pub replay: ReplayConfig,
}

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

/// The family's state besides the networks and the optimiser, in a snapshot.
#[derive(Serialize, Deserialize)]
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
    /// A trainer of `method`'s learners on `task`: fresh networks (seeded by `seed`) and,
    /// when the method learns from them, the demonstrations in replay (those of the
    /// target-training initial states when `replay.target_demos` says).
    pub fn trainer<'a, E: MultiAgentEnv + Clone>(
        config: DqConfig,
        method: Method,
        task: Task<'a, E>,
        seed: u64,
    ) -> Trainer<'a, E, Self> {
        let family = Self::new(&config, method, &task, seed);
        Trainer::with_family(config.train, family, task, seed)
    }

    /// The family with fresh networks and its replay (see [`DqFamily::trainer`]).
    fn new<E: MultiAgentEnv>(config: &DqConfig, method: Method, task: &Task<E>, seed: u64) -> Self {
        let (cfg, replay_cfg) = (&config.train, config.replay);
        let spec = task.env.spec();
        let input_dim = spec.obs_dim + spec.n_actions;
        let k = task.learners.len();
        let learner = Learner::new(
            &config.network,
            k,
            input_dim,
            spec.n_actions,
            cfg.lr,
            &mut init_rng(seed),
        );
        let stored = |indices: &[usize]| -> Vec<StoredEpisode> {
            match task.demos.filter(|_| method.demos) {
                Some(d) => indices
                    .iter()
                    .map(|&i| stored_demo(&d.episodes[i], &spec, &task.learners))
                    .collect(),
                None => Vec::new(),
            }
        };
        let (mut demos, mut later_demos) = task.demos.map_or((Vec::new(), Vec::new()), |d| {
            (
                stored(&d.split.pretrain_train),
                stored(&d.split.target_train),
            )
        });
        match replay_cfg.target_demos {
            TargetDemos::FromStart => demos.append(&mut later_demos),
            TargetDemos::TargetTraining => {}
            TargetDemos::Never => later_demos.clear(),
        }
        let replay = Replay::new(
            replay_cfg,
            k,
            input_dim,
            spec.max_steps,
            demos,
            later_demos.len(),
        );
        Self {
            learner,
            replay,
            replay_cfg,
            method,
            schedule: DqSchedule {
                gamma: cfg.gamma,
                update_every: cfg.update_every,
                target_update: cfg.target_update,
                finetune_lr: cfg.finetune_lr,
            },
            updates: 0,
            pending: 0,
            later_demos,
            diagnostics: DiagnosticCounts::default(),
            network: config.network,
        }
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

impl Resumable for DqFamily {
    type State = DqState;

    fn snapshot(&self, dir: &Path) -> anyhow::Result<DqState> {
        self.learner.snapshot(dir)?;
        Ok(DqState {
            updates: self.updates,
            pending: self.pending,
            method: self.method,
            replay: self.replay.clone(),
            diagnostics: self.diagnostics,
        })
    }

    fn restore(&mut self, dir: &Path, state: DqState, target_started: bool) -> anyhow::Result<()> {
        self.learner.restore(&self.network, dir)?;
        if target_started {
            if let Some(lr) = self.schedule.finetune_lr {
                self.learner.set_lr(lr);
            }
            self.later_demos.clear();
        }
        self.updates = state.updates;
        self.pending = state.pending;
        // The job's own method with the snapshot's weights (switched to fine-tuning or
        // not): a twin's pre-training differs only in the action targets to come.
        self.method.weights = state.method.weights;
        self.replay = state.replay;
        self.diagnostics = state.diagnostics;
        Ok(())
    }
}
