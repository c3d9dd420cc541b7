//! The learned chase expert, as the paper builds its demonstrations: a DQN trained from
//! scratch in the source environment for the predators and the prey together, then
//! played greedily.

use super::env::{Chase, ChaseConfig, N_ACTIONS, N_AGENTS, OBS_DIM};
use crate::env::{MultiAgentEnv, Nobody, Policy};
use crate::learn::acting::{greedy_by_episode, inputs_by_agent, masks_by_agent};
use crate::learn::dq::method::{DqMethodName, LossWeights, Method};
use crate::learn::dq::qnet::{QNet, QNetConfig};
use crate::learn::task::{Score, Task};
use crate::learn::train::{LearnerConfig, TrainConfig, TrainOutcome, Trainer};
use burn::module::Module;
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// Greedy play of one network per chase agent (input: observation + one-hot last
/// action), stacked in one [`QNet`] of `N_AGENTS` agents.
#[derive(Clone, Debug)]
pub struct LearnedChase {
    nets: QNet,
}

impl LearnedChase {
    /// Plays agent `i`'s network of `nets` for agent `i`.
    pub fn new(nets: QNet) -> Self {
        assert_eq!(nets.agents(), N_AGENTS, "one network per chase agent");
        Self { nets }
    }

    /// The networks.
    pub fn networks(&self) -> &QNet {
        &self.nets
    }

    /// The file `save` writes next to a dataset `path` (`x.dqd` -> `x.expert.bpk`).
    pub fn file(path: &Path) -> PathBuf {
        path.with_extension("expert.bpk")
    }

    /// Saves the networks next to the dataset `path`.
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file = Self::file(path);
        self.nets
            .clone()
            .save_file(&file)
            .map_err(|e| anyhow::anyhow!("saving {}: {e:?}", file.display()))
    }

    /// Loads the networks saved next to the dataset `path`.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let nets = QNetConfig::default()
            .load(&Self::file(path), N_AGENTS, OBS_DIM + N_ACTIONS, N_ACTIONS)
            .map_err(|e| {
                anyhow::anyhow!(
                    "{e}; regenerate the demonstrations with `dqaas demos chase --expert dqn`"
                )
            })?;
        Ok(Self::new(nets))
    }
}

impl Policy<Chase> for LearnedChase {
    fn act(&mut self, envs: &[&Chase], last: &[Vec<Option<usize>>], actions: &mut [usize]) {
        let agents: Vec<usize> = (0..N_AGENTS).collect();
        let inputs = inputs_by_agent(envs, last, &agents);
        let masks = masks_by_agent(envs, &agents);
        let greedy = greedy_by_episode(&self.nets, &inputs, &masks, &mut (), envs.len());
        actions[..greedy.len()].copy_from_slice(&greedy);
    }
}

/// Trains the chase expert: independent Double DQNs for both predators and the prey in
/// the source environment `cfg`, from random initial states, for `steps` steps; `note`
/// hears a progress line every tenth of them.
pub fn train_chase_expert(
    cfg: ChaseConfig,
    steps: usize,
    seed: u64,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<(LearnedChase, TrainOutcome)> {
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
        epsilon_start: 1.0,
        epsilon_end: 0.05,
        epsilon_decay_steps: steps / 2,
        ..TrainConfig::default()
    };
    let config = LearnerConfig {
        train,
        ..LearnerConfig::default()
    };
    let method = Method::new(DqMethodName::Dqn, LossWeights::default());
    let start = std::time::Instant::now();
    let mut report = |done: usize, total: usize| {
        note(&format!(
            "  DQN expert: {done}/{total} training steps ({:.0}%) in {:.0} s",
            100.0 * done as f64 / total.max(1) as f64,
            start.elapsed().as_secs_f64()
        ))
    };
    let mut trainer = Trainer::new(config, method, task, seed);
    trainer.on_progress(steps.div_ceil(10), &mut report);
    let out = trainer.run(&mut |_, _| {})?;
    Ok((LearnedChase::new(trainer.networks().clone()), out))
}
