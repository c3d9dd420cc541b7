//! Chase-and-escape 2vs1 (paper Section 5.1): two predators chase one prey in the square
//! arena `[-1, 1]^2`.
//!
//! Agents 0 and 1 are the predators, agent 2 the prey. Each agent picks one of 13
//! actions: a unit acceleration in one of 12 directions every 30 degrees, measured
//! clockwise in the agent's *relative frame* whose 0-direction points at its target (a
//! predator's target is the prey, the prey's is its nearest predator), or action 12, no
//! acceleration. Dynamics per agent:
//! `v' = v (1 - damping) + (u / mass) speed dt`, `p' = p + v' dt`.
//!
//! Rewards: a predator gets +1 when it captures the prey (distance < 0.1) and -1 when it
//! leaves the arena; the prey gets -1 when captured and -1 when out (each event counts, so
//! -2 when both happen in one step, as a predator that captures while leaving gets 0).
//! Predators do not share rewards. An episode ends on a capture, on any agent leaving the arena, or after
//! `max_steps` steps.
//!
//! Observation of agent `i` (18 values; "frame" is `i`'s relative frame, whose x-axis
//! points at its target):
//!
//! | values | meaning |
//! |---|---|
//! | 0-1 | own position |
//! | 2-3 | own velocity |
//! | 4-5 | own velocity in the frame |
//! | 6-11 | first other agent: position, relative position in the frame, velocity in the frame |
//! | 12-17 | second other agent: the same |
//!
//! For a predator the first other agent is its mate and the second the prey; for the prey
//! the first is its nearest predator (its target) and the second the other predator.
//!
//! The relative frame needs no trigonometry: it is the normalised direction vector.

use crate::env::{EnvSpec, MultiAgentEnv, Recording, Status};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Number of agents: two predators then the prey.
pub const N_AGENTS: usize = 3;
/// Index of the prey.
pub const PREY: usize = 2;
/// Number of actions (12 directions and "no acceleration").
pub const N_ACTIONS: usize = 13;
/// The "no acceleration" action.
pub const IDLE: usize = 12;
/// Observation values per agent.
pub const OBS_DIM: usize = 18;
/// Global state values: every agent's position and velocity.
pub const STATE_DIM: usize = 4 * N_AGENTS;

/// Unit accelerations in the relative frame: action `k` points `-30 k` degrees away from
/// the target direction (clockwise, as in the authors' environment).
const FRAME_DIRECTIONS: [[f64; 2]; 12] = {
    const H: f64 = 0.866_025_403_784_438_6; // sqrt(3) / 2
    [
        [1.0, 0.0],
        [H, -0.5],
        [0.5, -H],
        [0.0, -1.0],
        [-0.5, -H],
        [-H, -0.5],
        [-1.0, 0.0],
        [-H, 0.5],
        [-0.5, H],
        [0.0, 1.0],
        [0.5, H],
        [H, 0.5],
    ]
};

/// Parameters of the chase task. The source and target environments of the paper are two
/// values of `ratio` (1.2 and 1.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChaseConfig {
    /// Mobility ratio: predator speed / prey speed.
    pub ratio: f64,
    /// Prey speed (acceleration scale).
    pub prey_speed: f64,
    /// Velocity damping per step.
    pub damping: f64,
    /// Agent mass.
    pub mass: f64,
    /// Time step in seconds.
    pub dt: f64,
    /// Steps before the episode times out (30 s at dt 0.1).
    pub max_steps: usize,
    /// A capture is a predator-prey distance below this (disks of diameter 0.1).
    pub capture_distance: f64,
    /// The arena is `[-arena, arena]^2`.
    pub arena: f64,
    /// Initial positions are uniform in `[-init_range, init_range]^2`.
    pub init_range: f64,
    /// The observation layout (written only when not ours, so that earlier datasets'
    /// environment descriptions stay as they were).
    #[serde(default, skip_serializing_if = "Observation::is_ours")]
    pub observation: Observation,
    /// A capture on the step an agent leaves the arena cancels the exit penalties (the
    /// reference environment's rule); `false`: both count.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub capture_wins: bool,
    /// What counts as the predators' success in evaluation and training statistics
    /// (written only when not captures alone). Rewards do not depend on it.
    #[serde(default, skip_serializing_if = "ChaseSuccess::is_capture")]
    pub success: ChaseSuccess,
}

/// What counts as the predators' success.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChaseSuccess {
    /// A capture (what the reward pays for).
    #[default]
    Capture,
    /// A capture, or the prey leaving the arena (the paper's text: "the prey leaving the
    /// area also counts as the predators' success").
    CaptureOrPreyExit,
}

impl ChaseSuccess {
    /// Whether this is [`ChaseSuccess::Capture`].
    pub fn is_capture(&self) -> bool {
        *self == ChaseSuccess::Capture
    }
}

/// Which observation the agents get.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    /// Ours (module docs): vectors rotated into the frame towards the agent's target, the
    /// absolute own velocity at values 2-3.
    #[default]
    Ours,
    /// The reference environment's: vectors rotated by the angle of the agent's own
    /// absolute position, and the rotated own velocity at values 2-3 as well as 4-5.
    Reference,
}

impl Observation {
    /// Whether this is [`Observation::Ours`].
    pub fn is_ours(&self) -> bool {
        *self == Observation::Ours
    }
}

impl Default for ChaseConfig {
    fn default() -> Self {
        Self {
            ratio: 1.2,
            prey_speed: 3.0,
            damping: 0.25,
            mass: 1.0,
            dt: 0.1,
            max_steps: 300,
            capture_distance: 0.1,
            arena: 1.0,
            init_range: 0.5,
            observation: Observation::Ours,
            capture_wins: false,
            success: ChaseSuccess::Capture,
        }
    }
}

impl ChaseConfig {
    /// The default task with another mobility ratio.
    pub fn with_ratio(ratio: f64) -> Self {
        Self {
            ratio,
            ..Self::default()
        }
    }

    /// Acceleration scale of agent `i`.
    fn speed(&self, i: usize) -> f64 {
        if i == PREY {
            self.prey_speed
        } else {
            self.prey_speed * self.ratio
        }
    }
}

/// The full state of one chase episode.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ChaseState {
    /// Positions of predator 0, predator 1 and the prey.
    pub pos: [[f64; 2]; N_AGENTS],
    /// Velocities, same order.
    pub vel: [[f64; 2]; N_AGENTS],
    /// Steps taken.
    pub t: usize,
    /// Whether a predator has captured the prey.
    pub captured: bool,
    /// Whether an agent has left the arena.
    pub out: bool,
    /// Whether the prey has left the arena.
    pub prey_out: bool,
    /// Whether the episode has ended.
    pub done: bool,
}

impl ChaseState {
    /// A state at rest at the given positions (the initial state layout: x0 y0 x1 y1 x2 y2).
    pub fn at_rest(initial: &[f64]) -> Self {
        assert_eq!(
            initial.len(),
            2 * N_AGENTS,
            "a chase initial state has 6 values"
        );
        let mut s = Self::default();
        for (i, p) in s.pos.iter_mut().enumerate() {
            *p = [initial[2 * i], initial[2 * i + 1]];
        }
        s
    }

    /// The agent `i` steers relative to: the prey for a predator, the nearest predator
    /// (predator 0 on ties) for the prey.
    pub fn target_of(&self, i: usize) -> usize {
        if i != PREY {
            PREY
        } else if dist2(self.pos[0], self.pos[PREY]) <= dist2(self.pos[1], self.pos[PREY]) {
            0
        } else {
            1
        }
    }

    /// Unit vector from agent `i` towards its target: the x-axis of its relative frame.
    /// `(1, 0)` when both stand on the same point.
    pub fn frame(&self, i: usize) -> [f64; 2] {
        let t = self.pos[self.target_of(i)];
        let d = [t[0] - self.pos[i][0], t[1] - self.pos[i][1]];
        let norm = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if norm > 0.0 {
            [d[0] / norm, d[1] / norm]
        } else {
            [1.0, 0.0]
        }
    }

    /// Advances the state by one joint action and writes the rewards. Returns `done`.
    pub fn step(
        &mut self,
        cfg: &ChaseConfig,
        actions: [usize; N_AGENTS],
        rewards: &mut [f32],
    ) -> bool {
        debug_assert!(!self.done, "stepping an ended chase episode");
        // Every agent decides in the frame of the state it observed, so frames first.
        let frames = [self.frame(0), self.frame(1), self.frame(2)];
        let mut push = [[0.0; 2]; N_AGENTS];
        for i in 0..N_AGENTS {
            let a = actions[i];
            assert!(a < N_ACTIONS, "chase action {a} out of range 0..13");
            push[i] = world_direction(frames[i], a);
        }
        self.advance(cfg, &push);
        rewards[..N_AGENTS].fill(0.0);
        let reach = cfg.capture_distance * cfg.capture_distance;
        for i in 0..PREY {
            if dist2(self.pos[i], self.pos[PREY]) < reach {
                rewards[i] += 1.0;
                self.captured = true;
            }
        }
        if self.captured {
            rewards[PREY] -= 1.0;
        }
        for i in 0..N_AGENTS {
            if self.pos[i][0].abs() > cfg.arena || self.pos[i][1].abs() > cfg.arena {
                if !(cfg.capture_wins && self.captured) {
                    rewards[i] -= 1.0;
                }
                self.out = true;
                self.prey_out |= i == PREY;
            }
        }
        self.t += 1;
        self.done = self.captured || self.out || self.t >= cfg.max_steps;
        self.done
    }

    /// The dynamics of one step: every agent accelerates by its world-frame unit vector
    /// `push[i]` (zero for none), `v' = v (1 - damping) + (u / mass) speed dt`,
    /// `p' = p + v' dt`. No rewards, no termination (experts simulate ahead with it).
    pub fn advance(&mut self, cfg: &ChaseConfig, push: &[[f64; 2]; N_AGENTS]) {
        let keep = 1.0 - cfg.damping;
        for (i, [ux, uy]) in push.iter().copied().enumerate() {
            let gain = cfg.speed(i) / cfg.mass * cfg.dt;
            let v = &mut self.vel[i];
            v[0] = v[0] * keep + ux * gain;
            v[1] = v[1] * keep + uy * gain;
            let p = &mut self.pos[i];
            p[0] += v[0] * cfg.dt;
            p[1] += v[1] * cfg.dt;
        }
    }

    /// Writes agent `i`'s 18-value observation of kind `kind` (layout in the module docs).
    pub fn observe(&self, kind: Observation, i: usize, out: &mut [f32]) {
        let [fx, fy] = match kind {
            Observation::Ours => self.frame(i),
            Observation::Reference => {
                let [x, y] = self.pos[i];
                let norm = (x * x + y * y).sqrt();
                if norm > 0.0 {
                    [x / norm, y / norm]
                } else {
                    [1.0, 0.0]
                }
            }
        };
        let rot = |v: [f64; 2]| [v[0] * fx + v[1] * fy, fx * v[1] - fy * v[0]];
        let (first, second) = match i {
            0 => (1, PREY),
            1 => (0, PREY),
            _ => {
                let near = self.target_of(PREY);
                (near, 1 - near)
            }
        };
        let own = self.pos[i];
        let mut vals = [0.0f64; OBS_DIM];
        vals[0..2].copy_from_slice(&own);
        let own_vel = rot(self.vel[i]);
        match kind {
            Observation::Ours => vals[2..4].copy_from_slice(&self.vel[i]),
            Observation::Reference => vals[2..4].copy_from_slice(&own_vel),
        }
        vals[4..6].copy_from_slice(&own_vel);
        for (slot, j) in [first, second].into_iter().enumerate() {
            let base = 6 + 6 * slot;
            let p = self.pos[j];
            vals[base..base + 2].copy_from_slice(&p);
            vals[base + 2..base + 4].copy_from_slice(&rot([p[0] - own[0], p[1] - own[1]]));
            vals[base + 4..base + 6].copy_from_slice(&rot(self.vel[j]));
        }
        for (o, v) in out[..OBS_DIM].iter_mut().zip(vals) {
            *o = v as f32;
        }
    }
}

/// The world-frame unit acceleration of `action` for an agent whose relative frame has
/// x-axis `frame` (zero for [`IDLE`]).
#[inline(always)]
pub fn world_direction(frame: [f64; 2], action: usize) -> [f64; 2] {
    if action == IDLE {
        return [0.0, 0.0];
    }
    let [c, s] = FRAME_DIRECTIONS[action];
    let [fx, fy] = frame;
    [c * fx - s * fy, c * fy + s * fx]
}

#[inline(always)]
fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// Draws a chase initial state: positions uniform in `[-init_range, init_range]^2`.
pub fn sample_initial<R: Rng + ?Sized>(cfg: &ChaseConfig, rng: &mut R) -> Vec<f64> {
    (0..2 * N_AGENTS)
        .map(|_| rng.random_range(-cfg.init_range..=cfg.init_range))
        .collect()
}

/// One chase episode behind the [`MultiAgentEnv`] interface.
#[derive(Clone, Debug)]
pub struct Chase {
    /// Task parameters.
    pub cfg: ChaseConfig,
    /// Current state.
    pub state: ChaseState,
}

impl Chase {
    /// A new environment; call [`MultiAgentEnv::reset`] before stepping.
    pub fn new(cfg: ChaseConfig) -> Self {
        Self {
            cfg,
            state: ChaseState::default(),
        }
    }
}

impl MultiAgentEnv for Chase {
    fn spec(&self) -> EnvSpec {
        EnvSpec {
            n_agents: N_AGENTS,
            n_actions: N_ACTIONS,
            obs_dim: OBS_DIM,
            pos_dim: 2,
            n_objects: 0,
            state_dim: STATE_DIM,
            max_steps: self.cfg.max_steps,
        }
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        sample_initial(&self.cfg, rng)
    }

    fn reset(&mut self, initial: &[f64]) {
        self.state = ChaseState::at_rest(initial);
    }

    fn step(&mut self, actions: &[usize], rewards: &mut [f32]) -> Status {
        let s = &mut self.state;
        if !s.step(&self.cfg, [actions[0], actions[1], actions[2]], rewards) {
            Status::Running
        } else if s.captured || s.out {
            Status::Terminal
        } else {
            Status::TimeLimit
        }
    }

    fn success(&self) -> bool {
        let s = &self.state;
        match self.cfg.success {
            ChaseSuccess::Capture => s.captured,
            ChaseSuccess::CaptureOrPreyExit => s.captured || s.prey_out,
        }
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        self.state.observe(self.cfg.observation, agent, out);
    }

    fn positions(&self, out: &mut [f64]) {
        out[..6].copy_from_slice(self.state.pos.as_flattened());
    }

    fn velocities(&self, out: &mut [f64]) {
        out[..6].copy_from_slice(self.state.vel.as_flattened());
    }

    fn state(&self, out: &mut [f32]) {
        let s = &self.state;
        let values = s.pos.as_flattened().iter().chain(s.vel.as_flattened());
        for (o, &v) in out[..STATE_DIM].iter_mut().zip(values) {
            *o = v as f32;
        }
    }

    fn recorded_state(&self, rec: &Recording<'_>, t: usize, out: &mut [f32]) {
        let n = 2 * N_AGENTS;
        out[..n].copy_from_slice(&rec.positions[t * n..(t + 1) * n]);
        out[n..2 * n].copy_from_slice(&rec.velocities[t * n..(t + 1) * n]);
    }
}

/// Many chase episodes stepped together (evaluation, demonstration recording and
/// benchmarks run thousands). Ended episodes are skipped until reset.
#[derive(Clone, Debug)]
pub struct ChaseBatch {
    /// Task parameters shared by every episode.
    pub cfg: ChaseConfig,
    /// One state per episode.
    pub states: Vec<ChaseState>,
}

impl ChaseBatch {
    /// `initials.len() / 6` episodes starting at rest from the given positions.
    pub fn new(cfg: ChaseConfig, initials: &[Vec<f64>]) -> Self {
        Self {
            cfg,
            states: initials.iter().map(|s| ChaseState::at_rest(s)).collect(),
        }
    }

    /// Steps every running episode: `actions` and `rewards` hold 3 values per episode.
    /// Returns how many episodes are still running.
    pub fn step(&mut self, actions: &[usize], rewards: &mut [f32]) -> usize {
        let mut running = 0;
        for (k, s) in self.states.iter_mut().enumerate() {
            if s.done {
                continue;
            }
            let a = [actions[3 * k], actions[3 * k + 1], actions[3 * k + 2]];
            if !s.step(&self.cfg, a, &mut rewards[3 * k..3 * k + 3]) {
                running += 1;
            }
        }
        running
    }

    /// Writes every agent's observation of every episode (`3 * 18` values per episode).
    pub fn observe(&self, out: &mut [f32]) {
        for (s, o) in self
            .states
            .iter()
            .zip(out.chunks_exact_mut(N_AGENTS * OBS_DIM))
        {
            for i in 0..N_AGENTS {
                s.observe(
                    self.cfg.observation,
                    i,
                    &mut o[i * OBS_DIM..(i + 1) * OBS_DIM],
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_zero_accelerates_towards_the_target() {
        let cfg = ChaseConfig::default();
        let mut s = ChaseState::at_rest(&[0.0, 0.0, 0.5, 0.5, 0.0, 0.4]);
        let mut r = [0.0; 3];
        s.step(&cfg, [0, IDLE, IDLE], &mut r);
        // Predator 0 moves straight up, towards the prey at (0, 0.4): v = 3.6 * 0.1.
        assert!((s.vel[0][1] - 0.36).abs() < 1e-12 && s.vel[0][0].abs() < 1e-12);
        assert!((s.pos[0][1] - 0.036).abs() < 1e-12);
        assert_eq!(s.vel[1], [0.0, 0.0]);
    }

    #[test]
    fn action_three_is_ninety_degrees_clockwise() {
        let cfg = ChaseConfig::default();
        let mut s = ChaseState::at_rest(&[0.0, 0.0, 0.5, 0.5, 0.0, 0.4]);
        let mut r = [0.0; 3];
        s.step(&cfg, [3, IDLE, IDLE], &mut r);
        assert!((s.vel[0][0] - 0.36).abs() < 1e-12 && s.vel[0][1].abs() < 1e-12);
    }

    #[test]
    fn capture_rewards_only_the_capturing_predator() {
        let cfg = ChaseConfig::default();
        let mut s = ChaseState::at_rest(&[0.0, 0.0, 0.9, 0.9, 0.05, 0.0]);
        let mut r = [0.0; 3];
        assert!(s.step(&cfg, [IDLE; 3], &mut r));
        assert_eq!(r, [1.0, 0.0, -1.0]);
        assert!(s.captured);
    }

    #[test]
    fn leaving_the_arena_ends_the_episode_and_costs_one() {
        let cfg = ChaseConfig::default();
        let mut s = ChaseState::at_rest(&[0.0, 0.0, 0.0, 0.5, 0.0, 0.999]);
        s.vel[PREY] = [0.0, 0.5];
        let mut r = [0.0; 3];
        assert!(s.step(&cfg, [IDLE; 3], &mut r));
        assert_eq!(r, [0.0, 0.0, -1.0]);
        assert!(!s.captured);
    }

    #[test]
    fn time_limit_ends_the_episode() {
        let cfg = ChaseConfig {
            max_steps: 3,
            ..ChaseConfig::default()
        };
        let mut s = ChaseState::at_rest(&[-0.5, -0.5, -0.5, 0.5, 0.5, 0.0]);
        let mut r = [0.0; 3];
        assert!(!s.step(&cfg, [IDLE; 3], &mut r));
        assert!(!s.step(&cfg, [IDLE; 3], &mut r));
        assert!(s.step(&cfg, [IDLE; 3], &mut r));
    }

    #[test]
    fn observation_puts_the_target_on_the_frame_axis() {
        let s = ChaseState::at_rest(&[0.0, 0.0, 0.5, 0.5, 0.0, 0.4]);
        let mut o = [0.0f32; OBS_DIM];
        s.observe(Observation::Ours, 0, &mut o);
        // Predator 0: second other agent is the prey, 0.4 straight ahead in the frame.
        assert!((o[14] - 0.4).abs() < 1e-6 && o[15].abs() < 1e-6);
        s.observe(Observation::Ours, PREY, &mut o);
        // The prey's first other agent is its nearest predator (predator 0).
        assert_eq!(&o[6..8], &[0.0, 0.0]);
    }

    #[test]
    fn reference_observation_rotates_by_the_own_position_angle() {
        // Predator 0 at (0, 0.5): its position angle is 90 degrees, so a velocity along +y
        // reads as +x, twice (values 2-3 and 4-5); the prey 0.4 above it reads as +x too.
        let mut s = ChaseState::at_rest(&[0.0, 0.5, -0.5, 0.0, 0.0, 0.9]);
        s.vel[0] = [0.0, 0.2];
        let mut o = [0.0f32; OBS_DIM];
        s.observe(Observation::Reference, 0, &mut o);
        for v in [&o[2..4], &o[4..6]] {
            assert!((v[0] - 0.2).abs() < 1e-6 && v[1].abs() < 1e-6, "{o:?}");
        }
        assert!((o[14] - 0.4).abs() < 1e-6 && o[15].abs() < 1e-6, "{o:?}");
        s.observe(Observation::Ours, 0, &mut o);
        assert_eq!(
            &o[2..4],
            &[0.0, 0.2],
            "ours keeps the absolute own velocity"
        );
    }

    #[test]
    fn a_capture_can_cancel_the_exit_penalty() {
        // The prey leaves the arena on the step predator 0 catches it.
        let at = [0.0, 0.97, 0.9, 0.9, 0.0, 0.999];
        let mut r = [0.0; 3];
        let mut s = ChaseState::at_rest(&at);
        s.vel[PREY] = [0.0, 0.5];
        s.vel[0] = [0.0, 0.5];
        let mut both = s;
        assert!(both.step(&ChaseConfig::default(), [IDLE; 3], &mut r));
        assert!(both.captured && both.out);
        let ours = r;
        let cfg = ChaseConfig {
            capture_wins: true,
            ..ChaseConfig::default()
        };
        assert!(s.step(&cfg, [IDLE; 3], &mut r));
        assert_eq!(r[PREY], -1.0, "capture only");
        assert!(ours[PREY] < r[PREY], "ours adds the exit: {ours:?}");
    }

    #[test]
    fn batch_matches_single_episodes() {
        use rand::SeedableRng;
        let cfg = ChaseConfig::with_ratio(1.1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let inits: Vec<Vec<f64>> = (0..8).map(|_| sample_initial(&cfg, &mut rng)).collect();
        let mut batch = ChaseBatch::new(cfg, &inits);
        let mut singles: Vec<Chase> = inits
            .iter()
            .map(|i| {
                let mut e = Chase::new(cfg);
                e.reset(i);
                e
            })
            .collect();
        let mut rb = vec![0.0; 24];
        let mut rs = [0.0; 3];
        for t in 0..50 {
            let acts: Vec<usize> = (0..24).map(|k| (k * 7 + t * 3) % N_ACTIONS).collect();
            batch.step(&acts, &mut rb);
            for (k, e) in singles.iter_mut().enumerate() {
                if !e.state.done {
                    let _ = e.step(&acts[3 * k..3 * k + 3], &mut rs);
                    assert_eq!(&rb[3 * k..3 * k + 3], &rs);
                }
                assert_eq!(e.state, batch.states[k]);
            }
        }
    }
}
