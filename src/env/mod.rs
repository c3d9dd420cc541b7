//! Multi-agent environments: the interface the learners, the evaluator and the
//! demonstration recorder share. The tasks that implement it live in [`crate::tasks`].

use rand::Rng;

/// The sizes a learner needs to build its networks and buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EnvSpec {
    /// Agents acting in every step (learning or not).
    pub n_agents: usize,
    /// Discrete actions per agent.
    pub n_actions: usize,
    /// Observation values per agent.
    pub obs_dim: usize,
    /// Position values per agent (2 in the plane); DTW runs over these.
    pub pos_dim: usize,
    /// Non-agent objects whose positions are recorded (the ball), 0 for chase.
    pub n_objects: usize,
    /// Values of the global state ([`MultiAgentEnv::state`]) a mixing network sees.
    pub state_dim: usize,
    /// Longest possible episode in steps (the time limit).
    pub max_steps: usize,
}

/// How an episode stands after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The episode goes on.
    Running,
    /// The episode ended in a terminal state (no value after it).
    Terminal,
    /// The episode was cut by the time limit (the last state still has a value).
    TimeLimit,
}

impl Status {
    /// True unless the episode goes on.
    pub fn is_done(self) -> bool {
        self != Status::Running
    }
}

/// A multi-agent environment with a joint discrete action and per-agent rewards.
///
/// An episode starts from an *initial state*, a task-defined flat vector of `f64`
/// (for the chase task: the agents' positions), so demonstrations, evaluation and
/// target training can all restart from exactly the same situation.
///
/// Rewards are always per agent: a team reward (football's goal) is written to every
/// member of the team, so independent and centralised learners read the same numbers.
pub trait MultiAgentEnv {
    /// Sizes of agents, actions, observations and positions.
    fn spec(&self) -> EnvSpec;

    /// Draws an initial state from the task's distribution.
    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64>;

    /// Restarts the episode from `initial` (as produced by [`Self::sample_initial`]).
    fn reset(&mut self, initial: &[f64]);

    /// Applies the joint action (one per agent), writes each agent's reward and returns
    /// whether the episode goes on. Stepping an ended episode is a logic error.
    fn step(&mut self, actions: &[usize], rewards: &mut [f32]) -> Status;

    /// Whether the learning team reached the task's goal in this episode so far (chase:
    /// a predator captured the prey). Evaluation reports its rate as the reward.
    fn success(&self) -> bool;

    /// Writes agent `agent`'s observation (`obs_dim` values).
    fn observe(&self, agent: usize, out: &mut [f32]);

    /// Writes every agent's position (`n_agents * pos_dim` values, agent-major).
    fn positions(&self, out: &mut [f64]);

    /// Writes every agent's velocity (same layout as [`Self::positions`]).
    fn velocities(&self, out: &mut [f64]);

    /// Writes the positions of the non-agent objects (`n_objects * pos_dim` values, e.g.
    /// the ball), recorded beside the agents' for DTW and plots. Chase has none.
    fn objects(&self, out: &mut [f64]) {
        debug_assert!(out.is_empty() || self.spec().n_objects > 0);
    }

    /// Writes the global state (`state_dim` values, absolute coordinates) that a
    /// centralised mixing network (QMIX) conditions on.
    fn state(&self, out: &mut [f32]);

    /// Writes the global state ([`Self::state`]'s layout) of state `t` of a recorded
    /// episode (a demonstration, which keeps no global state), from what it records.
    /// Values a recording lacks are rebuilt as the environment would have them (football:
    /// the ball's velocity from its positions, the holder from the action masks).
    fn recorded_state(&self, rec: &Recording<'_>, t: usize, out: &mut [f32]);

    /// The mirror image of an initial state across the field's long axis (`y -> -y`),
    /// for tasks whose field is symmetric; `None` where a task has none.
    fn mirrored(&self, initial: &[f64]) -> Option<Vec<f64>> {
        let _ = initial;
        None
    }

    /// Writes which of agent `agent`'s `n_actions` actions are allowed now (football: ball
    /// actions only for the holder). Every action is allowed unless a task says otherwise.
    fn action_mask(&self, agent: usize, out: &mut [bool]) {
        let _ = agent;
        out.fill(true);
    }
}

/// What a recorded episode keeps of its `len + 1` states, the layouts of
/// [`MultiAgentEnv::positions`], [`MultiAgentEnv::velocities`], [`MultiAgentEnv::objects`]
/// and [`MultiAgentEnv::action_mask`] per state, one after the other.
#[derive(Clone, Copy, Debug)]
pub struct Recording<'a> {
    /// The initial state the episode was reset from.
    pub initial: &'a [f64],
    /// Every agent's position, per state.
    pub positions: &'a [f32],
    /// Every agent's velocity, per state.
    pub velocities: &'a [f32],
    /// The objects' positions, per state.
    pub objects: &'a [f32],
    /// Every agent's allowed actions, per state; empty when every action always is.
    pub masks: &'a [bool],
}

/// Chooses the joint action of every agent of environments `E`: experts recording
/// demonstrations, and the fixed (non-learning) agents during target training. Policies
/// act on many episodes at once (networks then see one batch) and keep no state: the
/// caller passes each episode's previous joint action.
pub trait Policy<E> {
    /// For every episode `envs[e]`, whose previous joint action is `last[e]` (`None` at
    /// the start), writes one action per agent to `actions[e * n_agents..]`.
    fn act(&mut self, envs: &[&E], last: &[Vec<Option<usize>>], actions: &mut [usize]);
}

/// A policy that acts for nobody: used when every agent learns.
pub struct Nobody;

impl<E> Policy<E> for Nobody {
    fn act(&mut self, _: &[&E], _: &[Vec<Option<usize>>], _: &mut [usize]) {}
}
