//! NFootball: the paper's football environment (Section 5.2), our mechanics.
//!
//! `n_attackers` attackers (agents `0..n_attackers`, attacking the goal at `x = +1`)
//! against `n_defenders` defenders (the rest) on GFootball's pitch, `x` in `[-1, 1]`,
//! `y` in `[-0.42, 0.42]`, goal mouth `|y| <= 0.044` at `x = +1`; `dt` 0.1 s and 85 steps.
//!
//! Actions (as the demonstrations' labels, [`super::labels`]): 0-7 move at `move_speed`
//! in 8 directions every 45 degrees counter-clockwise from the direction to the centre of
//! the goal the player's team attacks (defenders attack `(-1, 0)`); 8 stand still;
//! 9 high pass, 10 short pass, 11 shot, allowed only to the ball holder
//! ([`MultiAgentEnv::action_mask`]; a masked action is taken as 8). A player passing or
//! shooting stands still in that step.
//!
//! The ball: held (it moves with its holder); passed (to the teammate best placed in the
//! passer's last movement direction by our rule, not GFootball's `AI_GetPass`: the largest
//! `cos(angle) - receiver_distance_weight * distance`), a short pass along the ground at
//! `short_pass_speed`, interceptable by any defender within `intercept_radius` of it, a
//! high pass at `high_pass_speed` in the air, not interceptable, landing where the
//! receiver stood; a landing ball is taken by the receiver within `receive_radius`, else
//! by the nearest player within `control_radius` of it, else it lies loose until a player
//! comes within `control_radius`. A defender within `tackle_radius` of the holder wins the
//! ball with probability `tackle_prob` per step. A shot is resolved when it is struck:
//! blocked when a defender stands within `block_radius` of its path to the goal centre,
//! otherwise a goal with probability 1 inside `sure_range` of the goal centre, falling
//! linearly to 0 at `shot_range`.
//!
//! Rewards (per agent, team rewards to every member): goal `+goal_reward` to attackers and
//! `-goal_reward` to defenders; ball won `+gain_reward` to defenders and `-gain_reward` to
//! attackers (a tackle, an interception, a blocked shot, a pass or loose ball taken by a
//! defender, the ball leaving the pitch); a shot `+shot_reward` to attackers; leaving the
//! pitch `-out_penalty` to that player (with `out_penalty = 0`, as with the paper's real
//! demonstrations, players are kept on the pitch instead). Any reward ends the episode.
//!
//! Randomness (tackles, shots) comes from an RNG seeded at every reset from the initial
//! state and `seed`, so an episode is a function of its initial state and actions.
//!
//! Observation of agent `i` (`5 n + 4` values, `n` agents, the layout of the
//! demonstrations): own x, y, vx, vy; every other agent in index order: x, y, vx, vy
//! relative to `i`; the ball: x, y, vx, vy relative to `i`; who holds the ball, one-hot
//! over the agents. The global state: every agent's x, y, vx, vy, the ball's, and the
//! holder one-hot (`5 n + 4` values, absolute).
//!
//! Initial state layout: `n_attackers, n_defenders`, then per agent x, y, vx, vy, the
//! ball's x, y, vx, vy, and the holder's index (`-1`: nobody).

use super::labels::{
    goal_of, GOAL_HALF_WIDTH, HALF_WIDTH, HIGH_PASS, IDLE, N_ACTIONS, SHORT_PASS, SHOT,
};
use crate::env::{EnvSpec, MultiAgentEnv, Recording, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Mechanics of NFootball; every constant is a `[task.football.env]` spec key. Speeds are
/// in normalised pitch units per second (x: 52.5 m per unit; y: 80.95 m per unit, so one
/// unit per second is 52.5 m/s along x and 81 m/s along y), radii in normalised units.
/// The data figures beside the defaults are from match 2417 (`dqaas football frames`,
/// identified players' and the ball's speeds between consecutive frames).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootballConfig {
    /// Time step in seconds.
    pub dt: f64,
    /// Steps before the episode times out (8.5 s).
    pub max_steps: usize,
    /// Player speed of the movement actions (default 0.11: 5.8 m/s along x; the players'
    /// speeds in the data: median 2.6, p75 3.9, p90 5.4, p95 6.5 m/s).
    pub move_speed: f64,
    /// Ball speed of a short (ground) pass (default 0.25: 13 m/s along x; the moving
    /// ball in the data, 5-40 m/s: median 9.9, p75 15, p90 23.5 m/s).
    pub short_pass_speed: f64,
    /// Ball speed of a high pass (default 0.3: 16 m/s along x).
    pub high_pass_speed: f64,
    /// A defender this close to a ground ball intercepts it.
    pub intercept_radius: f64,
    /// The receiver takes a landing ball within this distance.
    pub receive_radius: f64,
    /// Any player takes a loose ball within this distance.
    pub control_radius: f64,
    /// A defender this close to the holder may tackle.
    pub tackle_radius: f64,
    /// Probability per step that a defender within `tackle_radius` wins the ball.
    pub tackle_prob: f64,
    /// A defender this close to a shot's path blocks it.
    pub block_radius: f64,
    /// Shots from within this distance of the goal centre score (unless blocked).
    pub sure_range: f64,
    /// Shots from this distance or farther miss.
    pub shot_range: f64,
    /// Weight of the distance in the receiver choice.
    pub receiver_distance_weight: f64,
    /// Reward of a goal (attackers; the defenders get its negative).
    pub goal_reward: f32,
    /// Reward of winning the ball (defenders; the attackers get its negative).
    pub gain_reward: f32,
    /// Reward of a shot to the attackers (the paper's, with real demonstrations).
    pub shot_reward: f32,
    /// Penalty of leaving the pitch; 0 keeps players on the pitch.
    pub out_penalty: f32,
    /// Seed mixed into every episode's RNG.
    pub seed: u64,
}

impl Default for FootballConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            max_steps: 85,
            move_speed: 0.11,
            short_pass_speed: 0.25,
            high_pass_speed: 0.3,
            intercept_radius: 0.02,
            receive_radius: 0.04,
            control_radius: 0.02,
            tackle_radius: 0.015,
            tackle_prob: 0.3,
            block_radius: 0.015,
            sure_range: 0.25,
            shot_range: 0.6,
            receiver_distance_weight: 1.0,
            goal_reward: 10.0,
            gain_reward: 1.0,
            shot_reward: 1.0,
            out_penalty: 0.0,
            seed: 0,
        }
    }
}

impl FootballConfig {
    /// Values that parse but make no sense: `(key, expected, found)`.
    pub fn check(&self) -> Vec<(String, String, String)> {
        let mut bad = Vec::new();
        let key = |k: &str| format!("task.football.env.{k}");
        for (k, v) in [
            ("dt", self.dt),
            ("move_speed", self.move_speed),
            ("short_pass_speed", self.short_pass_speed),
            ("high_pass_speed", self.high_pass_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bad.push((key(k), "a positive number".into(), v.to_string()));
            }
        }
        for (k, v) in [
            ("intercept_radius", self.intercept_radius),
            ("receive_radius", self.receive_radius),
            ("control_radius", self.control_radius),
            ("tackle_radius", self.tackle_radius),
            ("block_radius", self.block_radius),
            ("sure_range", self.sure_range),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bad.push((key(k), "a number >= 0".into(), v.to_string()));
            }
        }
        if !(0.0..=1.0).contains(&self.tackle_prob) {
            bad.push((
                key("tackle_prob"),
                "a probability in [0, 1]".into(),
                self.tackle_prob.to_string(),
            ));
        }
        if self.shot_range.partial_cmp(&self.sure_range) != Some(std::cmp::Ordering::Greater) {
            bad.push((
                key("shot_range"),
                format!("a number above sure_range ({})", self.sure_range),
                self.shot_range.to_string(),
            ));
        }
        if self.max_steps == 0 {
            bad.push((key("max_steps"), "at least 1".into(), "0".into()));
        }
        bad
    }
}

/// Where the ball is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ball {
    /// With this player.
    Held(usize),
    /// Travelling to `target` for `receiver`; `high` passes cannot be intercepted.
    Flying {
        /// Where it lands.
        target: [f64; 2],
        /// Who it is for.
        receiver: usize,
        /// Ball speed.
        speed: f64,
        /// In the air (a high pass).
        high: bool,
    },
    /// Lying on the pitch.
    Loose,
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Still running.
    None,
    /// The attackers scored.
    Goal,
    /// The defenders won the ball.
    Gained,
    /// A shot missed.
    Missed,
    /// A player left the pitch.
    Out,
    /// The time limit.
    TimeUp,
}

/// One NFootball episode.
#[derive(Clone, Debug)]
pub struct Football {
    /// Mechanics.
    pub cfg: FootballConfig,
    /// Attackers (agents `0..n_attackers`).
    pub n_attackers: usize,
    /// Defenders (the agents after the attackers).
    pub n_defenders: usize,
    /// Player positions.
    pub pos: Vec<[f64; 2]>,
    /// Player velocities (units per second).
    pub vel: Vec<[f64; 2]>,
    /// Ball position.
    pub ball_pos: [f64; 2],
    /// Ball velocity.
    pub ball_vel: [f64; 2],
    /// Where the ball is.
    pub ball: Ball,
    /// Each player's last movement direction (unit vector; the pass direction).
    pub heading: Vec<[f64; 2]>,
    /// Steps taken.
    pub t: usize,
    /// How the episode ended.
    pub outcome: Outcome,
    rng: ChaCha8Rng,
}

fn unit(d: [f64; 2]) -> [f64; 2] {
    let n = d[0].hypot(d[1]);
    if n > 0.0 {
        [d[0] / n, d[1] / n]
    } else {
        [1.0, 0.0]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`-`b`.
fn segment_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let s = if len2 > 0.0 {
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + s * ab[0], a[1] + s * ab[1]])
}

/// The unit direction of movement action `a` (0-7) for a player at `p` attacking `goal`:
/// `45 a` degrees counter-clockwise from the direction to the goal centre.
pub fn move_direction(p: [f64; 2], goal: [f64; 2], a: usize) -> [f64; 2] {
    let [fx, fy] = unit([goal[0] - p[0], goal[1] - p[1]]);
    let (s, c) = (std::f64::consts::FRAC_PI_4 * a as f64).sin_cos();
    [c * fx - s * fy, s * fx + c * fy]
}

impl Football {
    /// A new environment; call [`MultiAgentEnv::reset`] before stepping.
    pub fn new(cfg: FootballConfig, n_attackers: usize, n_defenders: usize) -> Self {
        let n = n_attackers + n_defenders;
        Self {
            cfg,
            n_attackers,
            n_defenders,
            pos: vec![[0.0; 2]; n],
            vel: vec![[0.0; 2]; n],
            ball_pos: [0.0; 2],
            ball_vel: [0.0; 2],
            ball: Ball::Loose,
            heading: vec![[1.0, 0.0]; n],
            t: 0,
            outcome: Outcome::None,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
        }
    }

    /// Number of players.
    pub fn n(&self) -> usize {
        self.n_attackers + self.n_defenders
    }

    fn is_attacker(&self, i: usize) -> bool {
        i < self.n_attackers
    }

    /// The holder, if someone holds the ball.
    pub fn holder(&self) -> Option<usize> {
        match self.ball {
            Ball::Held(i) => Some(i),
            _ => None,
        }
    }

    /// The teammate of `passer` best placed in its heading (our rule, see the module docs).
    fn receiver(&self, passer: usize) -> Option<usize> {
        let team = self.is_attacker(passer);
        let h = self.heading[passer];
        (0..self.n())
            .filter(|&j| j != passer && self.is_attacker(j) == team)
            .map(|j| {
                let d = [
                    self.pos[j][0] - self.pos[passer][0],
                    self.pos[j][1] - self.pos[passer][1],
                ];
                let u = unit(d);
                let score = u[0] * h[0] + u[1] * h[1]
                    - self.cfg.receiver_distance_weight * d[0].hypot(d[1]);
                (j, score)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }

    /// The nearest player within `radius` of `p` (lowest index on ties).
    fn nearest_within(
        &self,
        p: [f64; 2],
        radius: f64,
        who: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        (0..self.n())
            .filter(|&j| who(j))
            .map(|j| (j, dist(self.pos[j], p)))
            .filter(|&(_, d)| d <= radius)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }

    /// The ball goes to player `j`: possession for an attacker, a gain for a defender.
    fn take(&mut self, j: usize) {
        if self.is_attacker(j) {
            self.ball = Ball::Held(j);
            self.ball_pos = self.pos[j];
        } else {
            self.outcome = Outcome::Gained;
        }
    }

    /// Resolves a shot by `i` at the goal centre.
    fn shoot(&mut self, i: usize) {
        let from = self.pos[i];
        let aim = [1.0, from[1].clamp(-GOAL_HALF_WIDTH, GOAL_HALF_WIDTH)];
        let blocked = (self.n_attackers..self.n())
            .any(|j| segment_dist(self.pos[j], from, aim) <= self.cfg.block_radius);
        let d = dist(from, [1.0, 0.0]);
        let c = &self.cfg;
        let p_goal = ((c.shot_range - d) / (c.shot_range - c.sure_range).max(1e-9)).clamp(0.0, 1.0);
        // One draw per shot, whatever the outcome, so the stream does not depend on it.
        let draw: f64 = self.rng.random();
        self.outcome = if blocked {
            Outcome::Gained
        } else if draw < p_goal {
            self.ball_pos = aim;
            Outcome::Goal
        } else {
            Outcome::Missed
        };
    }

    /// Moves a flying or loose ball and settles who has it.
    fn move_ball(&mut self) {
        match self.ball {
            Ball::Held(i) => {
                self.ball_pos = self.pos[i];
                self.ball_vel = self.vel[i];
            }
            Ball::Flying {
                target,
                receiver,
                speed,
                high,
            } => {
                let step = speed * self.cfg.dt;
                let to_go = dist(self.ball_pos, target);
                let from = self.ball_pos;
                let landed = to_go <= step;
                self.ball_pos = if landed {
                    target
                } else {
                    let u = unit([target[0] - from[0], target[1] - from[1]]);
                    [from[0] + u[0] * step, from[1] + u[1] * step]
                };
                self.ball_vel = [
                    (self.ball_pos[0] - from[0]) / self.cfg.dt,
                    (self.ball_pos[1] - from[1]) / self.cfg.dt,
                ];
                if !high {
                    let na = self.n_attackers;
                    let cut = (na..self.n()).find(|&j| {
                        segment_dist(self.pos[j], from, self.ball_pos) <= self.cfg.intercept_radius
                    });
                    if cut.is_some() {
                        self.outcome = Outcome::Gained;
                        return;
                    }
                }
                if landed {
                    self.ball_vel = [0.0; 2];
                    if dist(self.pos[receiver], self.ball_pos) <= self.cfg.receive_radius {
                        self.take(receiver);
                    } else {
                        self.ball = Ball::Loose;
                        self.pick_up();
                    }
                }
            }
            Ball::Loose => self.pick_up(),
        }
    }

    /// A loose ball goes to the nearest player within `control_radius`.
    fn pick_up(&mut self) {
        if let Some(j) = self.nearest_within(self.ball_pos, self.cfg.control_radius, |_| true) {
            self.take(j);
        }
    }

    /// Rewards of the outcome, written per agent.
    fn reward(&self, rewards: &mut [f32], shot: bool) {
        let c = &self.cfg;
        for (i, r) in rewards.iter_mut().enumerate().take(self.n()) {
            let att = self.is_attacker(i);
            let sign = if att { 1.0 } else { -1.0 };
            *r += match self.outcome {
                Outcome::Goal => sign * c.goal_reward,
                Outcome::Gained => -sign * c.gain_reward,
                _ => 0.0,
            };
            if shot && att {
                *r += c.shot_reward;
            }
        }
    }

    /// Advances the episode by one joint action; returns whether it ended. Kept in one
    /// piece: the step's phases (moves, the holder's kick, the ball's flight, possession,
    /// the outcome) read and write the same state in that order.
    fn advance(&mut self, actions: &[usize], rewards: &mut [f32]) -> bool {
        let n = self.n();
        rewards[..n].fill(0.0);
        let holder = self.holder();
        let mut kick = None;
        for i in 0..n {
            let a = actions[i];
            assert!(a < N_ACTIONS, "football action {a} out of range 0..12");
            let goal = goal_of(self.is_attacker(i));
            self.vel[i] = if a < IDLE as usize {
                let d = move_direction(self.pos[i], goal, a);
                self.heading[i] = d;
                [d[0] * self.cfg.move_speed, d[1] * self.cfg.move_speed]
            } else {
                if a > IDLE as usize && holder == Some(i) {
                    kick = Some((i, a as u8));
                }
                [0.0; 2]
            };
        }
        for i in 0..n {
            self.pos[i][0] += self.vel[i][0] * self.cfg.dt;
            self.pos[i][1] += self.vel[i][1] * self.cfg.dt;
        }
        let mut shot = false;
        if let Some((i, a)) = kick {
            match a {
                SHOT => {
                    shot = true;
                    self.shoot(i);
                }
                _ => {
                    if let Some(r) = self.receiver(i) {
                        let high = a == HIGH_PASS;
                        debug_assert!(high || a == SHORT_PASS);
                        let speed = if high {
                            self.cfg.high_pass_speed
                        } else {
                            self.cfg.short_pass_speed
                        };
                        self.ball = Ball::Flying {
                            target: self.pos[r],
                            receiver: r,
                            speed,
                            high,
                        };
                    }
                }
            }
        }
        if self.outcome == Outcome::None {
            self.move_ball();
        }
        if self.outcome == Outcome::None {
            if let Some(h) = self.holder() {
                let near = (self.n_attackers..n)
                    .any(|j| dist(self.pos[j], self.pos[h]) <= self.cfg.tackle_radius);
                if near && self.rng.random::<f64>() < self.cfg.tackle_prob {
                    self.outcome = Outcome::Gained;
                }
            }
        }
        let off = |p: [f64; 2]| p[0].abs() > 1.0 || p[1].abs() > HALF_WIDTH;
        if self.outcome == Outcome::None && off(self.ball_pos) {
            self.outcome = Outcome::Gained;
        }
        for i in 0..n {
            if off(self.pos[i]) {
                if self.cfg.out_penalty > 0.0 {
                    rewards[i] -= self.cfg.out_penalty;
                    if self.outcome == Outcome::None {
                        self.outcome = Outcome::Out;
                    }
                } else {
                    self.pos[i] = [
                        self.pos[i][0].clamp(-1.0, 1.0),
                        self.pos[i][1].clamp(-HALF_WIDTH, HALF_WIDTH),
                    ];
                    if self.holder() == Some(i) {
                        self.ball_pos = self.pos[i];
                    }
                }
            }
        }
        self.reward(rewards, shot);
        self.t += 1;
        let rewarded = rewards[..n].iter().any(|&r| r != 0.0);
        if self.outcome == Outcome::None && (rewarded || shot) {
            self.outcome = Outcome::Missed;
        }
        if self.outcome == Outcome::None && self.t >= self.cfg.max_steps {
            self.outcome = Outcome::TimeUp;
        }
        self.outcome != Outcome::None
    }
}

impl MultiAgentEnv for Football {
    fn spec(&self) -> EnvSpec {
        let n = self.n();
        EnvSpec {
            n_agents: n,
            n_actions: N_ACTIONS,
            obs_dim: 5 * n + 4,
            pos_dim: 2,
            n_objects: 1,
            state_dim: 5 * n + 4,
            max_steps: self.cfg.max_steps,
        }
    }

    /// Attackers spread in the attacking half, the first holding the ball, defenders
    /// between them and the goal.
    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        let mut out = vec![self.n_attackers as f64, self.n_defenders as f64];
        let mut first = [0.0; 2];
        for i in 0..self.n() {
            let x = if self.is_attacker(i) {
                rng.random_range(0.2..0.7)
            } else {
                rng.random_range(0.6..0.95)
            };
            let y = rng.random_range(-0.3..0.3);
            if i == 0 {
                first = [x, y];
            }
            out.extend([x, y, 0.0, 0.0]);
        }
        out.extend([first[0], first[1], 0.0, 0.0, 0.0]);
        out
    }

    fn reset(&mut self, initial: &[f64]) {
        let n = self.n();
        assert_eq!(
            (initial[0] as usize, initial[1] as usize, initial.len()),
            (self.n_attackers, self.n_defenders, 2 + 4 * n + 5),
            "a football initial state of this task: n_attackers, n_defenders, 4 values per agent, the ball, the holder"
        );
        for i in 0..n {
            let v = &initial[2 + 4 * i..6 + 4 * i];
            self.pos[i] = [v[0], v[1]];
            self.vel[i] = [v[2], v[3]];
            let goal = goal_of(self.is_attacker(i));
            self.heading[i] = if v[2] != 0.0 || v[3] != 0.0 {
                unit([v[2], v[3]])
            } else {
                unit([goal[0] - v[0], goal[1] - v[1]])
            };
        }
        let b = &initial[2 + 4 * n..];
        self.ball_pos = [b[0], b[1]];
        self.ball_vel = [b[2], b[3]];
        self.ball = match b[4] {
            h if h >= 0.0 && (h as usize) < n => Ball::Held(h as usize),
            _ => Ball::Loose,
        };
        self.t = 0;
        self.outcome = Outcome::None;
        let hash = initial.iter().fold(blake3::Hasher::new(), |mut h, v| {
            h.update(&v.to_le_bytes());
            h
        });
        let bytes = hash.finalize();
        let seed = u64::from_le_bytes(bytes.as_bytes()[..8].try_into().expect("8 bytes"));
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ self.cfg.seed);
    }

    fn step(&mut self, actions: &[usize], rewards: &mut [f32]) -> Status {
        if !self.advance(actions, rewards) {
            Status::Running
        } else if self.outcome == Outcome::TimeUp {
            Status::TimeLimit
        } else {
            Status::Terminal
        }
    }

    fn success(&self) -> bool {
        self.outcome == Outcome::Goal
    }

    /// The pitch and both goals are symmetric in `y`: every y position and y velocity
    /// (agents', then the ball's) changes sign.
    fn mirrored(&self, initial: &[f64]) -> Option<Vec<f64>> {
        let mut out = initial.to_vec();
        let n = self.n();
        for i in 0..=n {
            // Agent i's values at 2 + 4i (x, y, vx, vy); the ball's at 2 + 4n.
            out[2 + 4 * i + 1] = -out[2 + 4 * i + 1];
            out[2 + 4 * i + 3] = -out[2 + 4 * i + 3];
        }
        Some(out)
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        // Written slot by slot (no iterator chain): observations are most of a step's work.
        let n = self.n();
        let (p, v) = (self.pos[agent], self.vel[agent]);
        out[..4].copy_from_slice(&[p[0] as f32, p[1] as f32, v[0] as f32, v[1] as f32]);
        let mut k = 4;
        let mut relative = |q: [f64; 2], w: [f64; 2], out: &mut [f32]| {
            out[k] = (q[0] - p[0]) as f32;
            out[k + 1] = (q[1] - p[1]) as f32;
            out[k + 2] = (w[0] - v[0]) as f32;
            out[k + 3] = (w[1] - v[1]) as f32;
            k += 4;
        };
        for j in (0..n).filter(|&j| j != agent) {
            relative(self.pos[j], self.vel[j], out);
        }
        relative(self.ball_pos, self.ball_vel, out);
        let holder = &mut out[4 * n + 4..5 * n + 4];
        holder.fill(0.0);
        if let Some(h) = self.holder() {
            holder[h] = 1.0;
        }
    }

    fn positions(&self, out: &mut [f64]) {
        out[..2 * self.n()].copy_from_slice(self.pos.as_flattened());
    }

    fn velocities(&self, out: &mut [f64]) {
        out[..2 * self.n()].copy_from_slice(self.vel.as_flattened());
    }

    fn objects(&self, out: &mut [f64]) {
        out[..2].copy_from_slice(&self.ball_pos);
    }

    fn state(&self, out: &mut [f32]) {
        let holder = self.holder();
        let n = self.n();
        let values = self
            .pos
            .iter()
            .zip(&self.vel)
            .chain(std::iter::once((&self.ball_pos, &self.ball_vel)))
            .flat_map(|(p, v)| [p[0], p[1], v[0], v[1]])
            .chain((0..n).map(|j| if holder == Some(j) { 1.0 } else { 0.0 }));
        for (o, x) in out.iter_mut().zip(values) {
            *o = x as f32;
        }
    }

    fn recorded_state(&self, rec: &Recording<'_>, t: usize, out: &mut [f32]) {
        let n = self.n();
        for i in 0..n {
            let at = (t * n + i) * 2;
            out[4 * i..4 * i + 2].copy_from_slice(&rec.positions[at..at + 2]);
            out[4 * i + 2..4 * i + 4].copy_from_slice(&rec.velocities[at..at + 2]);
        }
        let ball = &mut out[4 * n..4 * n + 4];
        ball[..2].copy_from_slice(&rec.objects[2 * t..2 * t + 2]);
        // The ball's velocity is its displacement over the last step (as `advance` sets
        // it), the initial state's at the start.
        for d in 0..2 {
            ball[2 + d] = if t == 0 {
                rec.initial[2 + 4 * n + 2 + d] as f32
            } else {
                (rec.objects[2 * t + d] - rec.objects[2 * (t - 1) + d]) / self.cfg.dt as f32
            };
        }
        // The holder is the one player allowed ball actions.
        let a = N_ACTIONS;
        for j in 0..n {
            let held = !rec.masks.is_empty() && rec.masks[(t * n + j) * a + IDLE as usize + 1];
            out[4 * n + 4 + j] = if held { 1.0 } else { 0.0 };
        }
    }

    fn action_mask(&self, agent: usize, out: &mut [bool]) {
        let has_ball = self.holder() == Some(agent);
        for (a, m) in out.iter_mut().enumerate() {
            *m = a <= IDLE as usize || has_ball;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2vs2 initial state: positions of the four players, the holder.
    fn initial(p: [[f64; 2]; 4], holder: f64) -> Vec<f64> {
        let mut v = vec![2.0, 2.0];
        for q in p {
            v.extend([q[0], q[1], 0.0, 0.0]);
        }
        let b = p[holder.max(0.0) as usize];
        v.extend([b[0], b[1], 0.0, 0.0, holder]);
        v
    }

    fn env(initial: &[f64]) -> Football {
        let mut e = Football::new(FootballConfig::default(), 2, 2);
        e.reset(initial);
        e
    }

    #[test]
    fn action_zero_runs_at_the_goal_and_the_numbering_turns_counter_clockwise() {
        let mut e = env(&initial(
            [[0.0, 0.0], [0.0, 0.2], [-0.5, 0.3], [-0.5, -0.3]],
            0.0,
        ));
        let mut r = [0.0; 4];
        e.step(&[0, 2, IDLE as usize, IDLE as usize], &mut r);
        let step = 0.11 * 0.1;
        assert!((e.pos[0][0] - step).abs() < 1e-12 && e.pos[0][1].abs() < 1e-12);
        // Player 1 at (0, 0.2): the goal direction points right and slightly down; action
        // 2 is 90 degrees to its left, so up and slightly right.
        assert!(e.pos[1][1] > 0.2 && e.pos[1][0] > 0.0);
        assert_eq!(e.ball_pos, e.pos[0], "the ball moves with its holder");
    }

    #[test]
    fn a_shot_from_close_range_scores_and_rewards_both_teams() {
        let mut e = env(&initial(
            [[0.85, 0.0], [0.5, 0.2], [-0.5, 0.3], [-0.5, -0.3]],
            0.0,
        ));
        let mut r = [0.0; 4];
        let status = e.step(
            &[SHOT as usize, IDLE as usize, IDLE as usize, IDLE as usize],
            &mut r,
        );
        assert_eq!(status, Status::Terminal);
        assert!(e.success());
        assert_eq!(r, [11.0, 11.0, -10.0, -10.0], "goal plus the shot reward");
    }

    #[test]
    fn a_defender_in_the_path_blocks_a_shot() {
        let mut e = env(&initial(
            [[0.85, 0.0], [0.5, 0.2], [0.92, 0.0], [-0.5, -0.3]],
            0.0,
        ));
        let mut r = [0.0; 4];
        e.step(
            &[SHOT as usize, IDLE as usize, IDLE as usize, IDLE as usize],
            &mut r,
        );
        assert_eq!(e.outcome, Outcome::Gained);
        assert_eq!(
            r,
            [0.0, 0.0, 1.0, 1.0],
            "shot +1 and ball lost -1 for the attackers"
        );
    }

    /// Passer at (0, 0), receiver at (0.3, 0), a defender on the lane at (0.15, 0.005).
    fn passing_lane() -> Football {
        env(&initial(
            [[0.0, 0.0], [0.3, 0.0], [0.15, 0.005], [-0.8, 0.3]],
            0.0,
        ))
    }

    fn play_until_done(e: &mut Football, first: usize) -> (Status, [f32; 4]) {
        let mut r = [0.0; 4];
        let idle = IDLE as usize;
        let mut status = e.step(&[first, idle, idle, idle], &mut r);
        while status == Status::Running {
            status = e.step(&[idle; 4], &mut r);
        }
        (status, r)
    }

    #[test]
    fn a_defender_on_the_lane_intercepts_a_short_pass_but_not_a_high_one() {
        let mut e = passing_lane();
        let (status, r) = play_until_done(&mut e, SHORT_PASS as usize);
        assert_eq!((status, e.outcome), (Status::Terminal, Outcome::Gained));
        assert_eq!(r, [-1.0, -1.0, 1.0, 1.0]);
        let mut e = passing_lane();
        let mut r = [0.0; 4];
        let idle = IDLE as usize;
        e.step(&[HIGH_PASS as usize, idle, idle, idle], &mut r);
        for _ in 0..20 {
            if e.holder().is_some() {
                break;
            }
            assert_eq!(e.step(&[idle; 4], &mut r), Status::Running);
        }
        assert_eq!(e.holder(), Some(1), "the receiver has the high pass");
    }

    #[test]
    fn ball_actions_are_masked_without_the_ball() {
        let e = passing_lane();
        let mut m = [false; N_ACTIONS];
        e.action_mask(0, &mut m);
        assert!(m.iter().all(|&x| x));
        e.action_mask(1, &mut m);
        assert_eq!(m.iter().filter(|&&x| x).count(), 9);
    }

    #[test]
    fn leaving_the_pitch_costs_the_penalty_and_ends_the_episode() {
        let cfg = FootballConfig {
            out_penalty: 5.0,
            ..FootballConfig::default()
        };
        let mut e = Football::new(cfg, 2, 2);
        e.reset(&initial(
            [[0.0, 0.0], [0.3, 0.419], [-0.5, 0.3], [-0.5, -0.3]],
            0.0,
        ));
        let mut r = [0.0; 4];
        // Player 1 moves 90 degrees left of the goal direction: up, off the pitch.
        let status = e.step(&[IDLE as usize, 2, IDLE as usize, IDLE as usize], &mut r);
        assert_eq!((status, e.outcome), (Status::Terminal, Outcome::Out));
        assert_eq!(r, [0.0, -5.0, 0.0, 0.0]);
        // Without the penalty (real demonstrations) the player stays on the pitch.
        let mut e = env(&initial(
            [[0.0, 0.0], [0.3, 0.419], [-0.5, 0.3], [-0.5, -0.3]],
            0.0,
        ));
        assert_eq!(
            e.step(&[IDLE as usize, 2, IDLE as usize, IDLE as usize], &mut r),
            Status::Running
        );
        assert!(e.pos[1][1] <= HALF_WIDTH);
    }

    #[test]
    fn episodes_are_a_function_of_the_initial_state_and_actions() {
        let init = initial([[0.6, 0.0], [0.5, 0.2], [0.605, 0.0], [-0.5, -0.3]], 0.0);
        let run = || {
            let mut e = env(&init);
            let mut r = [0.0; 4];
            let mut trace = Vec::new();
            for t in 0..85 {
                let s = e.step(&[t % 8, IDLE as usize, 4, IDLE as usize], &mut r);
                trace.push((e.pos.clone(), r));
                if s != Status::Running {
                    break;
                }
            }
            trace
        };
        assert_eq!(run(), run());
    }
}
