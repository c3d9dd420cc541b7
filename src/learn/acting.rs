//! Acting in many episodes at once: network inputs gathered agent-major (so each agent's
//! network sees one batch), greedy actions turned back episode-major, and the joint
//! action in which the learners' choices replace the fixed policy's. Training,
//! evaluation and learned experts all act through these.

use super::task::input_of;
use crate::env::{MultiAgentEnv, Policy};

/// What acting needs of a learner family: greedy actions of every agent's network.
pub trait Greedy {
    /// Greedy actions (lowest index on ties), `agents x n`, for `agents x n x input`
    /// inputs, both agent-major.
    fn greedy(&self, inputs: &[f32]) -> Vec<usize>;
}

/// The inputs of `agents` in every episode `envs[e]` (whose previous joint action is
/// `last[e]`), agent-major: `agents.len() x envs.len() x (obs_dim + n_actions)`.
pub fn inputs_by_agent<E: MultiAgentEnv>(
    envs: &[&E],
    last: &[Vec<Option<usize>>],
    agents: &[usize],
) -> Vec<f32> {
    let Some(first) = envs.first() else {
        return Vec::new();
    };
    let spec = first.spec();
    let mut obs = vec![0.0f32; spec.obs_dim];
    let mut inputs =
        Vec::with_capacity(agents.len() * envs.len() * (spec.obs_dim + spec.n_actions));
    for &agent in agents {
        for (env, l) in envs.iter().zip(last) {
            input_of(*env, agent, l[agent], spec.n_actions, &mut obs, &mut inputs);
        }
    }
    inputs
}

/// Greedy actions of `nets` for agent-major inputs of `episodes` episodes, returned
/// episode-major (`episodes x agents`).
pub fn greedy_by_episode(nets: &impl Greedy, inputs: &[f32], episodes: usize) -> Vec<usize> {
    let greedy = nets.greedy(inputs);
    let episodes = episodes.max(1);
    let agents = greedy.len() / episodes;
    let mut out = vec![0usize; greedy.len()];
    for (i, g) in greedy.into_iter().enumerate() {
        out[(i % episodes) * agents + i / episodes] = g;
    }
    out
}

/// The joint actions (`envs.len() x n_agents`) of every episode: `fixed` acts for every
/// agent, then each learner's action from `chosen` (`envs.len() x learners.len()`)
/// replaces the fixed policy's.
pub fn joint_actions<E>(
    fixed: &mut dyn Policy<E>,
    envs: &[&E],
    last: &[Vec<Option<usize>>],
    learners: &[usize],
    chosen: &[usize],
    joint: &mut [usize],
) {
    fixed.act(envs, last, joint);
    let (k, na) = (learners.len(), joint.len() / envs.len().max(1));
    for (e, actions) in joint.chunks_exact_mut(na).enumerate() {
        for (li, &i) in learners.iter().enumerate() {
            actions[i] = chosen[e * k + li];
        }
    }
}
