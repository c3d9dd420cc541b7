//! The scripted chase expert: interception for the predators, look-ahead evasion for the
//! prey.

use super::env::{world_direction, Chase, ChaseConfig, ChaseState, IDLE, N_AGENTS, PREY};
use crate::env::Policy;
use nalgebra::Vector2;

/// A hand-written chase expert: predators steer towards the point where the prey will be
/// when they arrive (interception), the prey flees its predators and keeps off the walls.
///
/// It is deterministic. Its capture rate with the default task is printed by
/// `dqaas demos chase --expert scripted` and recorded in `docs/chase.md`.
#[derive(Clone, Copy, Debug, Default)]
pub struct ScriptedChase;

fn v2(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

/// Terminal speed of an agent accelerating constantly: `gain / damping`.
fn top_speed(cfg: &ChaseConfig, speed: f64) -> f64 {
    speed / cfg.mass * cfg.dt / cfg.damping
}

impl ScriptedChase {
    /// The action whose world direction best matches the desired acceleration `want`
    /// (the lowest such action on ties).
    fn best_action(s: &ChaseState, agent: usize, want: Vector2<f64>) -> usize {
        let frame = s.frame(agent);
        let score = |a: usize| v2(world_direction(frame, a)).dot(&want);
        (1..IDLE).fold(0, |best, a| if score(a) > score(best) { a } else { best })
    }

    /// Interception: aim at the prey's position extrapolated by the time needed to cover
    /// the distance at terminal speed, and correct for the predator's own velocity.
    fn predator(cfg: &ChaseConfig, s: &ChaseState, i: usize) -> Vector2<f64> {
        let top = top_speed(cfg, cfg.prey_speed * cfg.ratio);
        let (me, prey, prey_vel) = (v2(s.pos[i]), v2(s.pos[PREY]), v2(s.vel[PREY]));
        let tau = (prey - me).norm() / top;
        let aim = prey + prey_vel * tau;
        unit(aim - me) * top - v2(s.vel[i])
    }

    /// Evasion by look-ahead: try each action held for `LOOKAHEAD` steps against
    /// predators in pure pursuit, and keep the one whose closest approach is farthest
    /// (leaving the arena in the simulation loses; earlier exits lose more).
    fn prey(cfg: &ChaseConfig, s: &ChaseState) -> usize {
        let frame = s.frame(PREY);
        let score = |a: usize| {
            let mut sim = *s;
            let push = v2(world_direction(frame, a));
            let mut closest = f64::INFINITY;
            for step in 0..LOOKAHEAD {
                let mut dirs = [[push.x, push.y]; N_AGENTS];
                for (i, d) in dirs.iter_mut().enumerate().take(PREY) {
                    let u = unit(v2(sim.pos[PREY]) - v2(sim.pos[i]));
                    *d = [u.x, u.y];
                }
                sim.advance(cfg, &dirs);
                let me = v2(sim.pos[PREY]);
                if me.x.abs() > cfg.arena || me.y.abs() > cfg.arena {
                    return step as f64 - LOOKAHEAD as f64 - 10.0;
                }
                for i in 0..PREY {
                    closest = closest.min((me - v2(sim.pos[i])).norm());
                }
            }
            closest
        };
        (1..=IDLE).fold(0, |best, a| if score(a) > score(best) { a } else { best })
    }
}

/// Steps the prey looks ahead.
const LOOKAHEAD: usize = 8;

impl Policy<Chase> for ScriptedChase {
    fn act(&mut self, envs: &[&Chase], _last: &[Vec<Option<usize>>], actions: &mut [usize]) {
        for (env, out) in envs.iter().zip(actions.chunks_exact_mut(N_AGENTS)) {
            let s = &env.state;
            for (i, a) in out.iter_mut().enumerate() {
                *a = if i == PREY {
                    Self::prey(&env.cfg, s)
                } else {
                    Self::best_action(s, i, Self::predator(&env.cfg, s, i))
                };
            }
        }
    }
}

fn unit(a: Vector2<f64>) -> Vector2<f64> {
    a.try_normalize(0.0).unwrap_or_else(Vector2::x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::MultiAgentEnv;

    fn act(initial: &[f64]) -> [usize; 3] {
        let mut env = Chase::new(ChaseConfig::default());
        env.reset(initial);
        let mut a = [0; 3];
        ScriptedChase.act(&[&env], &[vec![None; 3]], &mut a);
        a
    }

    #[test]
    fn predators_head_for_a_resting_prey_and_the_prey_runs_away() {
        // Prey at the origin, predator 0 to its right, predator 1 far in a corner.
        let a = act(&[0.3, 0.0, -0.9, 0.9, 0.0, 0.0]);
        assert_eq!(a[0], 0, "predator 0 accelerates straight at the prey");
        assert_eq!(a[1], 0, "predator 1 too");
        // The prey accelerates away from both predators (right and upper left).
        let dir = world_direction([1.0, 0.0], a[2]);
        assert!(
            dir[0] < 0.0 && -0.9 * dir[0] + 0.9 * dir[1] < 0.0,
            "prey chose {}",
            a[2]
        );
    }
}
