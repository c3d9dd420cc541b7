//! Cross-play: any predator policy against any prey policy at any mobility ratio, and how
//! the episodes end (captures, exits of either side, time-outs). It shows whether a task
//! setting leaves the predators a chance to fail, whatever the learners.

use super::env::{sample_initial, Chase, ChaseConfig, IDLE, N_ACTIONS, N_AGENTS, PREY};
use super::expert::ScriptedChase;
use super::learned::LearnedChase;
use crate::env::{MultiAgentEnv, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// A chase policy by role: who acts for the predators or for the prey.
pub enum Player {
    /// Networks (the committed DQN expert's, say) for every agent of the role.
    Learned(Box<LearnedChase>),
    /// The scripted expert ([`ScriptedChase`]).
    Scripted,
    /// A uniformly random action every step (seeded).
    Random(Box<ChaCha8Rng>),
    /// No acceleration, ever.
    Idle,
    /// Straight at the target (action 0): pure pursuit for a predator, a run at the
    /// nearest predator for the prey.
    Pursuit,
    /// Straight away from the target (action 6: 180 degrees).
    Flee,
}

impl Player {
    /// The actions of every agent in every episode of `envs` (agent-major per episode).
    fn act(&mut self, envs: &[&Chase], last: &[Vec<Option<usize>>], out: &mut [usize]) {
        match self {
            Player::Learned(nets) => nets.act(envs, last, out),
            Player::Scripted => ScriptedChase.act(envs, last, out),
            Player::Random(rng) => out
                .iter_mut()
                .for_each(|a| *a = rng.random_range(0..N_ACTIONS)),
            Player::Idle => out.fill(IDLE),
            Player::Pursuit => out.fill(0),
            Player::Flee => out.fill(6),
        }
    }
}

/// How `episodes` cross-play episodes ended, as shares (an episode can end with a capture
/// and an exit on the same step: both are counted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CrossPlay {
    /// Episodes played.
    pub episodes: usize,
    /// Share ending in a capture.
    pub capture: f64,
    /// Share in which a predator left the arena.
    pub predator_exit: f64,
    /// Share in which the prey left the arena.
    pub prey_exit: f64,
    /// Share reaching the time limit.
    pub timeout: f64,
    /// Mean episode length in steps.
    pub mean_length: f64,
}

/// Plays `episodes` episodes of `predators` against `prey` in `cfg` from initial states
/// drawn with `seed`, all at once.
pub fn cross_play(
    cfg: ChaseConfig,
    predators: &mut Player,
    prey: &mut Player,
    episodes: usize,
    seed: u64,
) -> CrossPlay {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut envs: Vec<Chase> = (0..episodes)
        .map(|_| {
            let mut env = Chase::new(cfg);
            env.reset(&sample_initial(&cfg, &mut rng));
            env
        })
        .collect();
    let mut last = vec![vec![None; N_AGENTS]; episodes];
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut out = CrossPlay {
        episodes,
        ..CrossPlay::default()
    };
    let mut rewards = [0.0f32; N_AGENTS];
    while !running.is_empty() {
        let refs: Vec<&Chase> = running.iter().map(|&e| &envs[e]).collect();
        let lasts: Vec<Vec<Option<usize>>> = running.iter().map(|&e| last[e].clone()).collect();
        let (mut hunt, mut flee) = (
            vec![0; refs.len() * N_AGENTS],
            vec![0; refs.len() * N_AGENTS],
        );
        predators.act(&refs, &lasts, &mut hunt);
        prey.act(&refs, &lasts, &mut flee);
        let mut still = Vec::with_capacity(running.len());
        for (r, &e) in running.iter().enumerate() {
            let mut joint = [0usize; N_AGENTS];
            joint.copy_from_slice(&hunt[r * N_AGENTS..(r + 1) * N_AGENTS]);
            joint[PREY] = flee[r * N_AGENTS + PREY];
            let done = envs[e].step(&joint, &mut rewards).is_done();
            last[e] = joint.iter().map(|&a| Some(a)).collect();
            if !done {
                still.push(e);
                continue;
            }
            let s = &envs[e].state;
            out.capture += f64::from(u8::from(s.captured));
            out.prey_exit += f64::from(u8::from(s.prey_out));
            out.predator_exit += f64::from(u8::from(predator_out(&cfg, s)));
            out.timeout += f64::from(u8::from(!s.captured && !s.out));
            out.mean_length += s.t as f64;
        }
        running = still;
    }
    let n = episodes.max(1) as f64;
    for share in [
        &mut out.capture,
        &mut out.predator_exit,
        &mut out.prey_exit,
        &mut out.timeout,
        &mut out.mean_length,
    ] {
        *share /= n;
    }
    out
}

/// Whether a predator stands outside the arena.
fn predator_out(cfg: &ChaseConfig, s: &super::env::ChaseState) -> bool {
    s.pos[..PREY]
        .iter()
        .any(|p| p[0].abs() > cfg.arena || p[1].abs() > cfg.arena)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_way_an_episode_ends_is_counted() {
        let cfg = ChaseConfig {
            max_steps: 50,
            ..ChaseConfig::default()
        };
        // Nobody moves: an episode times out unless it starts within capture distance.
        let idle = cross_play(cfg, &mut Player::Idle, &mut Player::Idle, 20, 1);
        assert!(
            (idle.timeout + idle.capture - 1.0).abs() < 1e-12,
            "{idle:?}"
        );
        assert!(idle.timeout > 0.5 && idle.prey_exit + idle.predator_exit == 0.0);
        // Faster predators running straight at a standing prey always catch it.
        let caught = cross_play(cfg, &mut Player::Pursuit, &mut Player::Idle, 20, 1);
        assert_eq!((caught.capture, caught.timeout), (1.0, 0.0));
        // A prey fleeing from standing predators leaves the arena.
        let fled = cross_play(cfg, &mut Player::Idle, &mut Player::Flee, 20, 1);
        assert!(
            (fled.prey_exit + fled.capture - 1.0).abs() < 1e-12,
            "{fled:?}"
        );
        assert!(fled.prey_exit > 0.5 && fled.predator_exit == 0.0);
    }
}
