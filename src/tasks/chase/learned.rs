//! The learned chase expert, as the paper builds its demonstrations: a DQN trained from
//! scratch in the source environment for the predators and the prey together (see
//! [`super::training`]), then played greedily.

use super::env::{Chase, N_ACTIONS, N_AGENTS, OBS_DIM};
use crate::env::Policy;
use crate::learn::acting::{greedy_by_episode, inputs_by_agent, masks_by_agent};
use crate::learn::dq::qnet::{QNet, QNetConfig};
use burn::module::Module;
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
        self.save_file(&Self::file(path))
    }

    /// Saves the networks as the burnpack file `file` (the same bytes for the same
    /// weights: [`QNet::with_stable_ids`]).
    pub fn save_file(&self, file: &Path) -> anyhow::Result<()> {
        if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        self.nets
            .clone()
            .with_stable_ids()
            .save_file(file)
            .map_err(|e| anyhow::anyhow!("saving {}: {e}", file.display()))
    }

    /// Loads the networks saved next to the dataset `path`.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        Self::load_file(&Self::file(path)).map_err(|e| {
            anyhow::anyhow!(
                "{e}; regenerate the demonstrations with `dqaas demos chase --expert dqn`"
            )
        })
    }

    /// Loads the networks of the burnpack file `file`.
    pub fn load_file(file: &Path) -> anyhow::Result<Self> {
        let nets = QNetConfig::default()
            .load(file, N_AGENTS, OBS_DIM + N_ACTIONS, N_ACTIONS)
            .map_err(|e| anyhow::anyhow!(e))?;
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
