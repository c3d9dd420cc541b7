//! Evaluation: greedy (or epsilon-greedy, [`EvalConfig`]) episodes from held-out initial
//! states, scored by reward and by the DTW distance to the demonstration that started
//! from the same state.

use super::acting::{
    greedy_by_episode, inputs_by_agent, joint_actions, masks_by_agent, random_allowed, Memory,
    QValues,
};
use super::diagnostics::Diagnostics;
use super::task::{Score, Task};
use crate::dtw::{distance, Series, Window};
use crate::env::MultiAgentEnv;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// `[eval]`: how the learners act in evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Probability of a random allowed action instead of the greedy one (0: greedy; the
    /// authors' chase code tests at 0.1).
    pub epsilon: f64,
    /// Episodes played from every evaluation initial state (more than one only matters
    /// with `epsilon > 0`).
    pub repeats: usize,
    /// Which demonstrations' initial states are evaluated.
    #[serde(skip_serializing_if = "EvalStates::is_target_test")]
    pub states: EvalStates,
    /// Also every state's mirror image (`y -> -y`, for tasks whose field is symmetric:
    /// football).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mirror: bool,
}

/// Which initial states evaluation plays (from a dataset's split).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalStates {
    /// The target test states (the paper's protocol).
    #[default]
    TargetTest,
    /// Every real situation no training saw: the target test states and the initial
    /// states of the pre-training test split.
    HeldOut,
}

impl EvalStates {
    /// Whether this is [`EvalStates::TargetTest`].
    pub fn is_target_test(&self) -> bool {
        *self == EvalStates::TargetTest
    }
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            epsilon: 0.0,
            repeats: 1,
            states: EvalStates::TargetTest,
            mirror: false,
        }
    }
}

impl EvalConfig {
    /// Whether these are the defaults (greedy, one episode per state).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The evaluation episodes of `task`: `(dataset index, mirrored)`, each `repeats`
    /// times, the target test states first.
    fn episodes<E: MultiAgentEnv>(&self, task: &Task<E>) -> Vec<(usize, bool)> {
        let mut states = task.eval_indices();
        if let (EvalStates::HeldOut, Some(d)) = (self.states, task.demos) {
            states.extend(&d.split.pretrain_test);
        }
        let mirrors: &[bool] = if self.mirror {
            &[false, true]
        } else {
            &[false]
        };
        mirrors
            .iter()
            .flat_map(|&m| states.iter().map(move |&i| (i, m)))
            .flat_map(|e| std::iter::repeat_n(e, self.repeats.max(1)))
            .collect()
    }

    /// The exploration of the evaluation after `step` target steps: its own generator
    /// (stream 3 of `step`), the same for every job, so that evaluations stay paired.
    fn explore(&self, step: usize) -> Option<(f64, ChaCha8Rng)> {
        (self.epsilon > 0.0).then(|| {
            let mut rng = ChaCha8Rng::seed_from_u64(step as u64);
            rng.set_stream(3);
            (self.epsilon, rng)
        })
    }
}

/// Metrics of one checkpoint, averaged over the evaluation episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalMetrics {
    /// Target-environment steps taken before this checkpoint (0 = right after
    /// pre-training).
    pub step: usize,
    /// The task's reward ([`Score`]): the share of episodes in which the learning team
    /// reached its goal (chase: capture), or the learners' mean return (football).
    pub reward: f64,
    /// Mean return of the learning agents.
    pub team_return: f64,
    /// Mean DTW distance between the episode's positions (all agents) and its
    /// demonstration's; `None` without demonstrations.
    pub dtw: Option<f64>,
    /// Mean episode length in steps.
    pub length: f64,
    /// Episodes evaluated.
    pub episodes: usize,
    /// Share of the episodes in which the learning team succeeded (football: a goal);
    /// absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<f64>,
    /// The same metrics on the target test states alone (the paper's protocol), when
    /// evaluation plays more states ([`EvalConfig::states`], [`EvalConfig::mirror`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_test: Option<Box<EvalMetrics>>,
    /// The DQN family's training diagnostics over the updates since the previous
    /// evaluation (absent in files written before they existed, and for other learners).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
}

/// One evaluation episode's trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout {
    /// Per state, every agent's position then every object's (`(len + 1) x (n_agents +
    /// n_objects) x pos_dim`), the rows DTW compares.
    pub positions: Vec<f64>,
    /// Whether the learning team succeeded.
    pub success: bool,
    /// Sum of the learning agents' rewards divided by their number.
    pub team_return: f64,
    /// Steps.
    pub len: usize,
    /// Per step, every agent's action (`len x n_agents`), for figures that mark them.
    pub actions: Vec<usize>,
}

/// Appends the positions of every agent, then of every object, of `env`'s state to `out`.
fn push_state<E: MultiAgentEnv>(env: &E, scratch: &mut [f64], out: &mut Vec<f64>) {
    let spec = env.spec();
    let (agents, objects) = scratch.split_at_mut(spec.n_agents * spec.pos_dim);
    env.positions(agents);
    env.objects(objects);
    out.extend_from_slice(scratch);
}

impl Rollout {
    /// A rollout of no step yet from `env`'s state (`scratch` holds a state's positions).
    fn start<E: MultiAgentEnv>(env: &E, scratch: &mut [f64]) -> Self {
        let mut positions = Vec::new();
        push_state(env, scratch, &mut positions);
        Rollout {
            positions,
            success: false,
            team_return: 0.0,
            len: 0,
            actions: Vec::new(),
        }
    }
}

/// Replaces each greedy action of `chosen` (episode-major, `(learners, episodes,
/// actions)` = `shape`) by a random allowed one (`masks` agent-major) with probability
/// `eps`, one draw per action in order.
fn epsilon_greedy(
    chosen: &mut [usize],
    masks: &[bool],
    (eps, rng): &mut (f64, ChaCha8Rng),
    (k, n, a): (usize, usize, usize),
) {
    for (i, c) in chosen.iter_mut().enumerate() {
        if rng.random::<f64>() < *eps {
            let at = ((i % k) * n + i / k) * a;
            *c = random_allowed(rng, &masks[at..at + a]);
        }
    }
}

/// Plays greedy episodes of the learners' networks `nets` (with the task's fixed policy
/// for the other agents) from every initial state in `initials`, all at once so the
/// networks see one batch per step; recurrent networks start every episode afresh.
/// `explore`, when given, replaces each learner's action by a random allowed one with its
/// probability.
pub fn rollouts<E: MultiAgentEnv + Clone, N: QValues>(
    nets: &N,
    task: &mut Task<E>,
    initials: &[Vec<f64>],
    mut explore: Option<&mut (f64, ChaCha8Rng)>,
) -> Vec<Rollout> {
    let spec = task.env.spec();
    let na = spec.n_agents;
    let mut scratch = vec![0.0; (na + spec.n_objects) * spec.pos_dim];
    let mut envs: Vec<E> = initials
        .iter()
        .map(|init| {
            let mut e = task.env.clone();
            e.reset(init);
            e
        })
        .collect();
    let mut out: Vec<Rollout> = envs
        .iter()
        .map(|e| Rollout::start(e, &mut scratch))
        .collect();
    let mut last: Vec<Vec<Option<usize>>> = vec![vec![None; na]; envs.len()];
    let mut running: Vec<usize> = (0..envs.len()).collect();
    // One row per running episode, in the order of `running`.
    let mut memory = nets.memory(envs.len());
    let mut rewards = vec![0.0f32; na];
    let k = task.learners.len() as f64;
    while !running.is_empty() {
        let refs: Vec<&E> = running.iter().map(|&e| &envs[e]).collect();
        let lasts: Vec<Vec<Option<usize>>> = running.iter().map(|&e| last[e].clone()).collect();
        let inputs = inputs_by_agent(&refs, &lasts, &task.learners);
        let masks = masks_by_agent(&refs, &task.learners);
        let mut chosen = greedy_by_episode(nets, &inputs, &masks, &mut memory, running.len());
        if let Some(explore) = explore.as_deref_mut() {
            let shape = (task.learners.len(), running.len(), spec.n_actions);
            epsilon_greedy(&mut chosen, &masks, explore, shape);
        }
        let mut joint = vec![0usize; running.len() * na];
        joint_actions(
            task.fixed.as_mut(),
            &refs,
            &lasts,
            &task.learners,
            &chosen,
            &mut joint,
        );
        let mut still = Vec::with_capacity(running.len());
        let mut kept = Vec::with_capacity(running.len());
        for (r, &e) in running.iter().enumerate() {
            let actions = &joint[r * na..(r + 1) * na];
            let status = envs[e].step(actions, &mut rewards);
            for i in 0..na {
                last[e][i] = Some(actions[i]);
            }
            let ro = &mut out[e];
            ro.team_return += task
                .learners
                .iter()
                .map(|&i| f64::from(rewards[i]))
                .sum::<f64>()
                / k;
            ro.len += 1;
            ro.actions.extend_from_slice(actions);
            push_state(&envs[e], &mut scratch, &mut ro.positions);
            if status.is_done() {
                ro.success = envs[e].success();
            } else {
                still.push(e);
                kept.push(r);
            }
        }
        if kept.len() < running.len() {
            memory.retain(&kept);
        }
        running = still;
    }
    out
}

/// Evaluates the learners' networks `nets` after `step` target steps on the evaluation
/// episodes `cfg` gives ([`EvalConfig`]: which states, mirrored or not, how often, how
/// greedy).
pub fn evaluate<E: MultiAgentEnv + Clone, N: QValues>(
    nets: &N,
    task: &mut Task<E>,
    step: usize,
    cfg: &EvalConfig,
) -> EvalMetrics {
    let episodes = cfg.episodes(task);
    let initials: Vec<Vec<f64>> = episodes
        .iter()
        .map(|&(i, mirrored)| {
            let init = task.initial(i);
            if mirrored {
                task.env
                    .mirrored(&init)
                    .expect("eval.mirror is checked against the task")
            } else {
                init
            }
        })
        .collect();
    let mut explore = cfg.explore(step);
    let rolls = rollouts(nets, task, &initials, explore.as_mut());
    let spec = task.env.spec();
    let dtws: Option<Vec<f64>> = task.demos.map(|demos| {
        rolls
            .iter()
            .zip(&episodes)
            .map(|(r, &(i, mirrored))| {
                let mut demo = demos.episodes[i].trajectory(&spec);
                if mirrored {
                    // y is every second coordinate of the positions (pos_dim 2).
                    demo.iter_mut().skip(1).step_by(2).for_each(|y| *y = -*y);
                }
                let dim = (spec.n_agents + spec.n_objects) * spec.pos_dim;
                distance(
                    Series::new(&r.positions, dim),
                    Series::new(&demo, dim),
                    Window::Full,
                )
            })
            .collect()
    });
    let target_n = task.eval_indices().len() * cfg.repeats.max(1);
    let all = metrics(&rolls, dtws.as_deref(), task.score, step);
    let target_test = (target_n < rolls.len()).then(|| {
        let dtw = dtws.as_ref().map(|d| &d[..target_n]);
        Box::new(metrics(&rolls[..target_n], dtw, task.score, step))
    });
    EvalMetrics { target_test, ..all }
}

/// The metrics of the rollouts `rolls` with their DTW distances `dtws`.
fn metrics(rolls: &[Rollout], dtws: Option<&[f64]>, score: Score, step: usize) -> EvalMetrics {
    let n = rolls.len().max(1) as f64;
    let team_return = rolls.iter().map(|r| r.team_return).sum::<f64>() / n;
    let success = rolls.iter().filter(|r| r.success).count() as f64 / n;
    EvalMetrics {
        step,
        reward: match score {
            Score::SuccessRate => success,
            Score::TeamReturn => team_return,
        },
        team_return,
        dtw: dtws.map(|d| d.iter().sum::<f64>() / n),
        length: rolls.iter().map(|r| r.len as f64).sum::<f64>() / n,
        episodes: rolls.len(),
        success: Some(success),
        target_test: None,
        diagnostics: None,
    }
}
