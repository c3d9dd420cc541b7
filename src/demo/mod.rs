//! Demonstrations: the recorded dataset, its file format and the recorder. The experts
//! that act while recording belong to their tasks ([`crate::tasks`]).

pub mod format;
pub mod record;

use crate::env::EnvSpec;
use serde::{Deserialize, Serialize};

/// One recorded episode. Arrays are time-major then agent-major; `len` is the number of
/// steps, so per-state arrays hold `len + 1` rows (the initial state included) and
/// per-step arrays `len` rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The initial state the episode was reset from (task layout, exact).
    pub initial: Vec<f64>,
    /// Steps taken.
    pub len: usize,
    /// `(len + 1) x n_agents x pos_dim` positions.
    pub positions: Vec<f32>,
    /// `(len + 1) x n_agents x pos_dim` velocities.
    pub velocities: Vec<f32>,
    /// `(len + 1) x n_objects x pos_dim` positions of non-agent objects (the ball).
    pub objects: Vec<f32>,
    /// `(len + 1) x n_agents x n_actions`: the actions each agent could take in each state
    /// (football: ball actions only with the ball); empty when every action always could.
    pub masks: Vec<bool>,
    /// `(len + 1) x n_agents x obs_dim` observations.
    pub observations: Vec<f32>,
    /// `len x n_agents` actions.
    pub actions: Vec<u8>,
    /// `len x n_agents` rewards.
    pub rewards: Vec<f32>,
    /// Whether the episode ended in a terminal state (capture, exit) rather than at the
    /// time limit; learners bootstrap from the last state only when it is not terminal.
    pub terminal: bool,
}

impl Episode {
    /// Positions of the given agents as one row per state (`len + 1` rows of
    /// `agents.len() * pos_dim` values), the layout DTW takes.
    pub fn positions_of(&self, spec: &EnvSpec, agents: &[usize]) -> Vec<f64> {
        let row = spec.n_agents * spec.pos_dim;
        let mut out = Vec::with_capacity((self.len + 1) * agents.len() * spec.pos_dim);
        for state in self.positions.chunks_exact(row) {
            for &a in agents {
                out.extend(
                    state[a * spec.pos_dim..(a + 1) * spec.pos_dim]
                        .iter()
                        .map(|&v| f64::from(v)),
                );
            }
        }
        out
    }

    /// Per state, every agent's position then every object's (`(len + 1) x (n_agents +
    /// n_objects) x pos_dim`): the rows the DTW metric compares.
    pub fn trajectory(&self, spec: &EnvSpec) -> Vec<f64> {
        let agents = spec.n_agents * spec.pos_dim;
        let objects = spec.n_objects * spec.pos_dim;
        let mut out = Vec::with_capacity((self.len + 1) * (agents + objects));
        for t in 0..=self.len {
            let states = [
                &self.positions[t * agents..(t + 1) * agents],
                &self.objects[t * objects..(t + 1) * objects],
            ];
            out.extend(states.concat().iter().map(|&v| f64::from(v)));
        }
        out
    }

    /// Total reward of agent `agent`.
    pub fn return_of(&self, spec: &EnvSpec, agent: usize) -> f32 {
        self.rewards
            .chunks_exact(spec.n_agents)
            .map(|r| r[agent])
            .sum()
    }
}

/// Which episodes serve which purpose (indices into [`Dataset::episodes`]).
///
/// As in the paper, pre-training uses `pretrain_train` (400 of 500), and the target-RL
/// initial states (`target_train`, 50, and `target_test`, 10) are drawn from the
/// episodes outside it, so pre-training never sees a test situation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Pre-training data.
    pub pretrain_train: Vec<usize>,
    /// Pre-training validation.
    pub pretrain_valid: Vec<usize>,
    /// Pre-training test.
    pub pretrain_test: Vec<usize>,
    /// Initial states (and their demonstrations) for target training.
    pub target_train: Vec<usize>,
    /// Held-out initial states for evaluation in the target environment.
    pub target_test: Vec<usize>,
}

/// How a dataset was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    /// Task name, e.g. `chase_2vs1`.
    pub task: String,
    /// Sizes of the task.
    pub spec: EnvSpec,
    /// The source environment's parameters, as JSON.
    pub env: String,
    /// The expert that acted, e.g. `scripted`.
    pub expert: String,
    /// Seed of the initial states and the split.
    pub seed: u64,
    /// dqaas version that wrote the file.
    pub dqaas_version: String,
}

/// A demonstration dataset: episodes recorded in the source environment and their split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Provenance.
    pub meta: DatasetMeta,
    /// The recorded episodes.
    pub episodes: Vec<Episode>,
    /// Which episode serves which phase.
    pub split: Split,
}

impl Dataset {
    /// Share of episodes in which agent `agent` collected a positive return (for the chase
    /// task and a predator: the capture rate).
    pub fn success_rate(&self, agents: &[usize]) -> f64 {
        let spec = self.meta.spec;
        let wins = self
            .episodes
            .iter()
            .filter(|e| agents.iter().any(|&a| e.return_of(&spec, a) > 0.0))
            .count();
        wins as f64 / self.episodes.len().max(1) as f64
    }

    /// Mean episode length in steps.
    pub fn mean_len(&self) -> f64 {
        let total: usize = self.episodes.iter().map(|e| e.len).sum();
        total as f64 / self.episodes.len().max(1) as f64
    }
}
