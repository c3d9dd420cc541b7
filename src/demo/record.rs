//! Recording demonstrations: run an expert in a source environment from seeded initial
//! states and split the episodes as the paper does.

use super::{Dataset, DatasetMeta, Episode, Split};
use crate::env::{MultiAgentEnv, Policy, Status};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// How many episodes go where. [`SplitSizes::paper`] gives the paper's 400/50/50 and
/// 50/10 for 500 episodes and scales with the episode count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplitSizes {
    /// Pre-training episodes (the first ones recorded).
    pub pretrain: usize,
    /// Pre-training validation episodes (next).
    pub valid: usize,
    /// Pre-training test episodes (last).
    pub test: usize,
    /// Target-training initial states, drawn from the episodes outside `pretrain`.
    pub target_train: usize,
    /// Held-out evaluation initial states, drawn from the same episodes.
    pub target_test: usize,
}

impl SplitSizes {
    /// 80/10/10 for pre-training; half and a tenth of the remaining 20% for target
    /// training and evaluation (400/50/50 and 50/10 for 500 episodes).
    pub fn paper(episodes: usize) -> Self {
        let pretrain = episodes * 4 / 5;
        let rest = episodes - pretrain;
        Self {
            pretrain,
            valid: rest / 2,
            test: rest - rest / 2,
            target_train: rest / 2,
            target_test: (rest / 10).max(1).min(rest - rest / 2),
        }
    }

    /// Checks the sizes fit `episodes`, naming the problem otherwise.
    pub fn check(&self, episodes: usize) -> Result<(), String> {
        let outside = episodes.saturating_sub(self.pretrain);
        if self.pretrain + self.valid + self.test != episodes {
            return Err(format!(
                "the pre-training split {}/{}/{} does not add up to {episodes} episodes",
                self.pretrain, self.valid, self.test
            ));
        }
        if self.target_train + self.target_test > outside {
            return Err(format!(
                "{} target-train + {} target-test initial states need that many episodes outside the {} pre-training ones, but there are {outside}",
                self.target_train, self.target_test, self.pretrain
            ));
        }
        if self.pretrain == 0 || self.target_train == 0 || self.target_test == 0 {
            return Err("every split needs at least one episode".into());
        }
        Ok(())
    }

    /// The split for a seed: pre-training ranges in recording order, target states
    /// shuffled (seeded) from the episodes outside pre-training.
    fn split(&self, rng: &mut ChaCha8Rng) -> Split {
        let p = self.pretrain;
        let mut outside: Vec<usize> = (p..p + self.valid + self.test).collect();
        outside.shuffle(rng);
        Split {
            pretrain_train: (0..p).collect(),
            pretrain_valid: (p..p + self.valid).collect(),
            pretrain_test: (p + self.valid..p + self.valid + self.test).collect(),
            target_train: outside[..self.target_train].to_vec(),
            target_test: outside[self.target_train..self.target_train + self.target_test].to_vec(),
        }
    }
}

/// Plays one episode of `policy` from `initial` and records it.
pub fn record_episode<E: MultiAgentEnv>(
    env: &mut E,
    policy: &mut dyn Policy<E>,
    initial: &[f64],
) -> Episode {
    let spec = env.spec();
    let (na, od) = (spec.n_agents, spec.obs_dim);
    env.reset(initial);
    let mut ep = Episode {
        initial: initial.to_vec(),
        len: 0,
        positions: Vec::new(),
        velocities: Vec::new(),
        objects: Vec::new(),
        masks: Vec::new(),
        observations: Vec::new(),
        actions: Vec::new(),
        rewards: Vec::new(),
        terminal: false,
    };
    let mut pos = vec![0.0; na * spec.pos_dim];
    let mut objects = vec![0.0; spec.n_objects * spec.pos_dim];
    let mut masks = Vec::new();
    let mut mask = vec![true; spec.n_actions];
    let mut obs = vec![0.0f32; od];
    let mut actions = vec![0usize; na];
    let mut rewards = vec![0.0f32; na];
    let mut snapshot = |env: &E, ep: &mut Episode| {
        env.positions(&mut pos);
        ep.positions.extend(pos.iter().map(|&v| v as f32));
        env.velocities(&mut pos);
        ep.velocities.extend(pos.iter().map(|&v| v as f32));
        env.objects(&mut objects);
        ep.objects.extend(objects.iter().map(|&v| v as f32));
        for i in 0..na {
            env.action_mask(i, &mut mask);
            masks.extend_from_slice(&mask);
        }
        for i in 0..na {
            env.observe(i, &mut obs);
            ep.observations.extend_from_slice(&obs);
        }
    };
    snapshot(env, &mut ep);
    let mut last = vec![vec![None; na]];
    loop {
        policy.act(&[&*env], &last, &mut actions);
        last[0] = actions.iter().map(|&a| Some(a)).collect();
        let status = env.step(&actions, &mut rewards);
        ep.actions.extend(actions.iter().map(|&a| a as u8));
        ep.rewards.extend_from_slice(&rewards);
        ep.len += 1;
        snapshot(env, &mut ep);
        if status.is_done() {
            ep.terminal = status == Status::Terminal;
            // Masks are kept only where something is masked (chase masks nothing).
            if masks.iter().any(|&m| !m) {
                ep.masks = masks;
            }
            return ep;
        }
    }
}

/// Records `episodes` demonstrations of `policy` in `env` from initial states drawn with
/// `seed`, split by `sizes`; `task`, `env_json` and `expert` name them in the metadata.
pub fn record<E: MultiAgentEnv>(
    env: &mut E,
    policy: &mut dyn Policy<E>,
    meta: (&str, String, &str),
    episodes: usize,
    sizes: SplitSizes,
    seed: u64,
) -> Result<Dataset, String> {
    sizes.check(episodes)?;
    let (task, env_json, expert) = meta;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let initials: Vec<Vec<f64>> = (0..episodes)
        .map(|_| env.sample_initial(&mut rng))
        .collect();
    let recorded = initials
        .iter()
        .map(|init| record_episode(env, policy, init))
        .collect();
    Ok(Dataset {
        meta: DatasetMeta {
            task: task.into(),
            spec: env.spec(),
            env: env_json,
            expert: expert.into(),
            seed,
            dqaas_version: env!("CARGO_PKG_VERSION").into(),
        },
        episodes: recorded,
        split: sizes.split(&mut rng),
    })
}
