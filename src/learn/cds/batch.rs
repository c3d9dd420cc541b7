//! A batch of whole episodes for the CDS learner, padded to the longest one, laid out
//! `[episodes, steps, agents, ..]` like the public code's episode batches (which carry
//! `T + 1` state slots for `T` transitions and a mask of the filled ones).

use crate::learn::replay::{StoredEpisode, NO_TARGET};

/// Episodes padded to `steps` transitions (`steps + 1` states). Padding is zeros (inputs,
/// states, rewards), action 0, no expert action and `mask = 0`: it must stay finite,
/// because masked terms are multiplied by 0.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeBatch {
    /// Episodes `B`.
    pub episodes: usize,
    /// Transitions `T` of the longest episode.
    pub steps: usize,
    /// Learning agents.
    pub agents: usize,
    /// Network input width: observation then one-hot previous action.
    pub input_dim: usize,
    /// Global state width.
    pub state_dim: usize,
    /// `[B, T + 1, agents, input_dim]`: observation and one-hot previous action (zeros at
    /// the start), as [`StoredEpisode::inputs`].
    pub inputs: Vec<f32>,
    /// `[B, T + 1, state_dim]` global states.
    pub states: Vec<f32>,
    /// `[B, T, agents]` actions taken.
    pub actions: Vec<u8>,
    /// `[B, T]` team rewards.
    pub rewards: Vec<f32>,
    /// `[B, T]`: 1 on an episode's last transition when it ended in a terminal state.
    pub terminated: Vec<f32>,
    /// `[B, T]`: 1 on real transitions, 0 on padding.
    pub mask: Vec<f32>,
    /// `[B, T, agents]` expert actions (same-time or adapted) or [`NO_TARGET`].
    pub targets: Vec<u8>,
    /// `[B, T + 1, agents, A]` allowed actions (padding allows all), as
    /// [`StoredEpisode::masks`]; empty when no episode records any.
    pub masks: Vec<bool>,
}

impl EpisodeBatch {
    /// Stored episodes with their global states (`(len + 1) x state_dim` each), padded to
    /// the longest. The team reward of a step is the mean of the learners' rewards (a team
    /// reward is written to every member, see [`crate::env::MultiAgentEnv`]).
    pub fn from_episodes(episodes: &[(&StoredEpisode, &[f32])], state_dim: usize) -> Self {
        let first = episodes
            .first()
            .expect("an episode batch holds an episode")
            .0;
        let agents = first.actions.len() / first.len.max(1);
        let input_dim = first.inputs.len() / ((first.len + 1) * agents);
        let b = episodes.len();
        let t_max = episodes.iter().map(|(e, _)| e.len).max().unwrap_or(0);
        let (slot_in, slot_s) = ((t_max + 1) * agents * input_dim, (t_max + 1) * state_dim);
        let mut out = Self {
            episodes: b,
            steps: t_max,
            agents,
            input_dim,
            state_dim,
            inputs: vec![0.0; b * slot_in],
            states: vec![0.0; b * slot_s],
            actions: vec![0; b * t_max * agents],
            rewards: vec![0.0; b * t_max],
            terminated: vec![0.0; b * t_max],
            mask: vec![0.0; b * t_max],
            targets: vec![NO_TARGET; b * t_max * agents],
            masks: Vec::new(),
        };
        let n_actions = episodes
            .iter()
            .find(|(e, _)| !e.masks.is_empty())
            .map(|(e, _)| e.masks.len() / ((e.len + 1) * agents));
        if let Some(a) = n_actions {
            out.masks = vec![true; b * (t_max + 1) * agents * a];
        }
        let slot_m = (t_max + 1) * agents * n_actions.unwrap_or(0);
        for (i, (ep, states)) in episodes.iter().enumerate() {
            let len = ep.len;
            assert_eq!(states.len(), (len + 1) * state_dim, "states of every step");
            out.inputs[i * slot_in..i * slot_in + ep.inputs.len()].copy_from_slice(&ep.inputs);
            out.states[i * slot_s..i * slot_s + states.len()].copy_from_slice(states);
            let (ta, tt) = (i * t_max * agents, i * t_max);
            out.actions[ta..ta + len * agents].copy_from_slice(&ep.actions);
            out.targets[ta..ta + len * agents].copy_from_slice(&ep.targets);
            if !ep.masks.is_empty() {
                out.masks[i * slot_m..i * slot_m + ep.masks.len()].copy_from_slice(&ep.masks);
            }
            for t in 0..len {
                let r = &ep.rewards[t * agents..(t + 1) * agents];
                out.rewards[tt + t] = r.iter().sum::<f32>() / agents as f32;
                out.mask[tt + t] = 1.0;
            }
            if ep.terminal && len > 0 {
                out.terminated[tt + len - 1] = 1.0;
            }
        }
        out
    }

    /// Transitions `[B, T]` as time-major rows (`t * B + e`), the learner's layout.
    pub(crate) fn time_major(&self, v: &[f32]) -> Vec<f32> {
        let (b, t) = (self.episodes, self.steps);
        (0..t * b).map(|i| v[(i % b) * t + i / b]).collect()
    }
}
