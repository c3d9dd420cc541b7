//! What is learned where: the target environment, which agents learn, who acts for the
//! others and the demonstrations; and how an agent's network input is made.

use super::replay::StoredEpisode;
use crate::demo::{Dataset, Episode};
use crate::env::{EnvSpec, MultiAgentEnv, Policy, Recording};

/// What evaluation reports as the reward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Score {
    /// The share of episodes in which the learning team succeeded (chase: a capture).
    SuccessRate,
    /// The learners' mean return (football: goals, shots and lost balls).
    TeamReturn,
}

/// What is learned where: the target environment, which agents learn, who acts for the
/// others, and the demonstrations (their split says which episodes serve pre-training,
/// target training and evaluation).
pub struct Task<'a, E> {
    /// The target environment (cloned for every parallel episode).
    pub env: E,
    /// Indices of the learning agents.
    pub learners: Vec<usize>,
    /// Acts for every agent; the learners' actions are then overwritten.
    pub fixed: Box<dyn Policy<E> + 'a>,
    /// Demonstrations, or `None` to learn from scratch from random initial states.
    pub demos: Option<&'a Dataset>,
    /// Initial states for evaluation without demonstrations.
    pub eval_initials: Vec<Vec<f64>>,
    /// What evaluation reports as the reward.
    pub score: Score,
}

impl<E: MultiAgentEnv> Task<'_, E> {
    /// Initial state `i`: of dataset episode `i`, or the `i`-th evaluation state.
    pub fn initial(&self, i: usize) -> Vec<f64> {
        match self.demos {
            Some(d) => d.episodes[i].initial.clone(),
            None => self.eval_initials[i].clone(),
        }
    }

    /// Indices of the evaluation initial states.
    pub fn eval_indices(&self) -> Vec<usize> {
        match self.demos {
            Some(d) => d.split.target_test.clone(),
            None => (0..self.eval_initials.len()).collect(),
        }
    }
}

/// The network input of `agent`: its observation and the one-hot encoding of its last
/// action (zeros at the start), appended to `out`. `obs` is scratch space.
pub fn input_of<E: MultiAgentEnv>(
    env: &E,
    agent: usize,
    last: Option<usize>,
    n_actions: usize,
    obs: &mut [f32],
    out: &mut Vec<f32>,
) {
    env.observe(agent, obs);
    out.extend_from_slice(obs);
    let start = out.len();
    out.resize(start + n_actions, 0.0);
    if let Some(a) = last {
        out[start + a] = 1.0;
    }
}

/// A demonstration as stored in replay: the learners' inputs, actions and rewards, and
/// its own actions as targets (a demonstration aligned with itself is same-time).
pub fn stored_demo(ep: &Episode, spec: &EnvSpec, learners: &[usize]) -> StoredEpisode {
    let (na, od, a) = (spec.n_agents, spec.obs_dim, spec.n_actions);
    let k = learners.len();
    let mut inputs = Vec::with_capacity((ep.len + 1) * k * (od + a));
    for t in 0..=ep.len {
        for &i in learners {
            let o = (t * na + i) * od;
            inputs.extend_from_slice(&ep.observations[o..o + od]);
            let start = inputs.len();
            inputs.resize(start + a, 0.0);
            if t > 0 {
                inputs[start + ep.actions[(t - 1) * na + i] as usize] = 1.0;
            }
        }
    }
    let pick = |v: &[u8]| -> Vec<u8> {
        (0..ep.len)
            .flat_map(|t| learners.iter().map(move |&i| v[t * na + i]))
            .collect()
    };
    let actions = pick(&ep.actions);
    let rewards = (0..ep.len)
        .flat_map(|t| learners.iter().map(move |&i| ep.rewards[t * na + i]))
        .collect();
    let a_n = spec.n_actions;
    let masks = if ep.masks.is_empty() {
        Vec::new()
    } else {
        (0..=ep.len)
            .flat_map(|t| {
                learners.iter().flat_map(move |&i| {
                    let at = (t * na + i) * a_n;
                    ep.masks[at..at + a_n].iter().copied()
                })
            })
            .collect()
    };
    StoredEpisode {
        masks,
        len: ep.len,
        inputs,
        targets: actions.clone(),
        actions,
        rewards,
        terminal: ep.terminal,
        demo: true,
    }
}

/// A demonstration's global states (`(len + 1) x state_dim`), rebuilt by `env` from what
/// the recording keeps ([`MultiAgentEnv::recorded_state`]).
pub fn demo_states<E: MultiAgentEnv>(env: &E, ep: &Episode) -> Vec<f32> {
    let sd = env.spec().state_dim;
    if sd == 0 {
        return Vec::new();
    }
    let rec = Recording {
        initial: &ep.initial,
        positions: &ep.positions,
        velocities: &ep.velocities,
        objects: &ep.objects,
        masks: &ep.masks,
    };
    let mut out = vec![0.0f32; (ep.len + 1) * sd];
    for (t, row) in out.chunks_exact_mut(sd).enumerate() {
        env.recorded_state(&rec, t, row);
    }
    out
}

/// The dataset episodes a family's replay holds: pre-training's, then target training's.
pub fn demo_indices<'t, E>(task: &'t Task<E>) -> impl Iterator<Item = usize> + 't {
    task.demos
        .into_iter()
        .flat_map(|d| d.split.pretrain_train.iter().chain(&d.split.target_train))
        .copied()
}
