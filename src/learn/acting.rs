//! Acting in many episodes at once: network inputs gathered agent-major (so each agent's
//! network sees one batch), greedy actions among the allowed ones (the environment's
//! action masks) turned back episode-major, and the joint action in which the learners'
//! choices replace the fixed policy's. Training, evaluation and learned experts all act
//! through these.

use super::task::input_of;
use crate::env::{MultiAgentEnv, Policy};
use rand::Rng;

/// What acting needs of a learner family: every agent's Q-values, from the current
/// inputs and what the networks remember of each episode so far ([`Memory`]).
pub trait QValues {
    /// What the networks carry from step to step of each episode: nothing (`()`) for
    /// feed-forward networks, the GRU state for recurrent ones.
    type Memory: Memory;
    /// The memory of `episodes` episodes at their start.
    fn memory(&self, episodes: usize) -> Self::Memory;
    /// Q-values `agents x n x actions` for `agents x n x input` inputs, both agent-major,
    /// of `n` episodes whose memory is `memory` (advanced by this step).
    fn q_values(&self, inputs: &[f32], memory: &mut Self::Memory) -> Vec<f32>;
    /// Actions per agent.
    fn n_actions(&self) -> usize;
}

/// The per-episode memory of [`QValues`], one row per parallel episode.
pub trait Memory: Clone {
    /// Forgets episode `episode`'s past: it starts again.
    fn reset(&mut self, episode: usize);
    /// Keeps only the episodes `keep` (in that order), e.g. when the others ended.
    fn retain(&mut self, keep: &[usize]);
    /// Takes back episodes `from..` from `before`: they were acted on but not stepped.
    fn restore_from(&mut self, before: &Self, from: usize);
}

/// Feed-forward networks remember nothing.
impl Memory for () {
    fn reset(&mut self, _: usize) {}
    fn retain(&mut self, _: &[usize]) {}
    fn restore_from(&mut self, _: &Self, _: usize) {}
}

/// Which actions each of `agents` may take in every episode, laid out like
/// [`inputs_by_agent`]: `agents.len() x envs.len() x n_actions`.
pub fn masks_by_agent<E: MultiAgentEnv>(envs: &[&E], agents: &[usize]) -> Vec<bool> {
    let Some(first) = envs.first() else {
        return Vec::new();
    };
    let a = first.spec().n_actions;
    let mut out = vec![true; agents.len() * envs.len() * a];
    for (row, (agent, env)) in out.chunks_exact_mut(a).zip(
        agents
            .iter()
            .flat_map(|&i| envs.iter().map(move |e| (i, e))),
    ) {
        env.action_mask(agent, row);
    }
    out
}

/// The allowed action with the largest value (the lowest index on ties), or 0 when none
/// is allowed.
fn masked_argmax(q: &[f32], allowed: &[bool]) -> usize {
    let mut best: Option<usize> = None;
    for i in (0..q.len()).filter(|&i| allowed[i]) {
        best = match best {
            Some(b) if q[i] > q[b] => Some(i),
            Some(b) => Some(b),
            None => Some(i),
        };
    }
    best.unwrap_or(0)
}

/// A uniformly drawn allowed action (exploration); one draw of `0..n_allowed`, so with
/// every action allowed it is `rng.random_range(0..n_actions)`.
pub fn random_allowed<R: Rng + ?Sized>(rng: &mut R, allowed: &[bool]) -> usize {
    let n = allowed.iter().filter(|&&m| m).count().max(1);
    let k = rng.random_range(0..n);
    (0..allowed.len())
        .filter(|&i| allowed[i])
        .nth(k)
        .unwrap_or(0)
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

/// Greedy actions of `nets` among the allowed ones (`masks` as [`masks_by_agent`] lays
/// them out) for agent-major inputs of `episodes` episodes with memory `memory`, returned
/// episode-major (`episodes x agents`).
pub fn greedy_by_episode<N: QValues>(
    nets: &N,
    inputs: &[f32],
    masks: &[bool],
    memory: &mut N::Memory,
    episodes: usize,
) -> Vec<usize> {
    let q = nets.q_values(inputs, memory);
    let a = nets.n_actions();
    debug_assert_eq!(q.len(), masks.len(), "one mask entry per Q-value");
    let greedy: Vec<usize> = q
        .chunks_exact(a)
        .zip(masks.chunks_exact(a))
        .map(|(q, m)| masked_argmax(q, m))
        .collect();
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn greedy_takes_the_best_allowed_action_lowest_on_ties() {
        let q = [1.0, 3.0, 3.0, 2.0];
        assert_eq!(masked_argmax(&q, &[true; 4]), 1);
        assert_eq!(masked_argmax(&q, &[true, false, true, true]), 2);
        assert_eq!(masked_argmax(&q, &[true, false, false, true]), 3);
        assert_eq!(masked_argmax(&q, &[false; 4]), 0);
    }

    #[test]
    fn exploration_draws_only_allowed_actions_and_is_unchanged_without_masks() {
        let (mut a, mut b) = (
            rand_chacha::ChaCha8Rng::seed_from_u64(3),
            rand_chacha::ChaCha8Rng::seed_from_u64(3),
        );
        for _ in 0..200 {
            assert_eq!(random_allowed(&mut a, &[true; 13]), b.random_range(0..13));
        }
        let allowed = [false, true, false, true, false];
        let mut seen = [0usize; 5];
        for _ in 0..400 {
            seen[random_allowed(&mut a, &allowed)] += 1;
        }
        assert_eq!((seen[0], seen[2], seen[4]), (0, 0, 0));
        assert!(seen[1] > 150 && seen[3] > 150, "{seen:?}");
    }
}
