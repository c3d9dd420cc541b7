//! The football tasks in the registry: `[task.football]`, the demonstrations of real
//! matches cached by configuration, the fixed defenders (trained once with DQAAS for all
//! players, as the paper does, and cached beside the demonstrations) and the target task
//! in which the attackers learn.

use super::dataset::{demos, FootballDemoConfig, Formation};
use super::env::{Football, FootballConfig};
use super::sequences::Rules;
use crate::demo::{format, Dataset};
use crate::env::{Nobody, Policy};
use crate::learn::acting::{greedy_by_episode, inputs_by_agent, masks_by_agent};
use crate::learn::dq::family::{DqConfig, DqFamily};
use crate::learn::dq::method::{DqMethodName, L2Form, LossWeights, Method};
use crate::learn::dq::qnet::{QNet, QNetConfig};
use crate::learn::replay::{ReplayConfig, TargetDemos};
use crate::learn::task::{Score, Task};
use crate::learn::train::TrainConfig;
use crate::tasks::def::{given_demonstrations, DemoSpec, TaskDef, TaskInfo};
use burn::module::Module;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[task.football.defenders]`: how the fixed defenders are trained (all players learn
/// with DQAAS from the demonstrations, then the defenders' networks are kept). The
/// values are those they were first trained with (the paper gives no recipe); keys at
/// their defaults are left out of job ids and of the defenders' cache name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DefendersSpec {
    /// Updates on the demonstrations before target training.
    pub pretrain_updates: usize,
    /// Environment steps of their target training.
    pub target_steps: usize,
    /// Discount.
    #[serde(skip_serializing_if = "is_default_gamma")]
    pub gamma: f32,
    /// Transitions per update.
    #[serde(skip_serializing_if = "is_default_batch")]
    pub batch_size: usize,
    /// Episodes played at once.
    #[serde(skip_serializing_if = "is_default_envs")]
    pub parallel_envs: usize,
}

impl Default for DefendersSpec {
    fn default() -> Self {
        Self {
            pretrain_updates: 2000,
            target_steps: 100_000,
            gamma: TrainConfig::default().gamma,
            batch_size: ReplayConfig::default().batch_size,
            parallel_envs: TrainConfig::default().parallel_envs,
        }
    }
}

fn is_default_gamma(x: &f32) -> bool {
    *x == DefendersSpec::default().gamma
}

fn is_default_batch(x: &usize) -> bool {
    *x == DefendersSpec::default().batch_size
}

fn is_default_envs(x: &usize) -> bool {
    *x == DefendersSpec::default().parallel_envs
}

/// `[task.football]`: the matches, the sequence rules, the mechanics and the defenders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootballSpec {
    /// SkillCorner open-data match directories (relative to the working directory).
    pub matches: Vec<String>,
    /// `[task.football.rules]`: how sequences and labels are read from the tracking data.
    pub rules: Rules,
    /// `[task.football.env]`: NFootball's mechanics.
    pub env: FootballConfig,
    /// `[task.football.defenders]`.
    pub defenders: DefendersSpec,
}

impl Default for FootballSpec {
    fn default() -> Self {
        Self {
            matches: vec!["data/skillcorner/2417".into()],
            rules: Rules::default(),
            env: FootballConfig::default(),
            defenders: DefendersSpec::default(),
        }
    }
}

impl FootballSpec {
    /// Values that parse but make no sense: `(key, expected, found)`.
    pub fn check(&self) -> Vec<(String, String, String)> {
        let mut bad = Vec::new();
        if self.matches.is_empty() {
            bad.push((
                "task.football.matches".into(),
                "at least one match directory".into(),
                "[]".into(),
            ));
        }
        for (i, m) in self.matches.iter().enumerate() {
            if !std::path::Path::new(m).is_dir() {
                bad.push((
                    "task.football.matches".into(),
                    format!(
                        "match {} a directory of tracking data, relative to the spec file or to the working directory (the committed specs name data/skillcorner/2417 from the repository's root)",
                        i + 1
                    ),
                    format!("{m:?}, which is not a directory here"),
                ));
            }
        }
        let d = &self.defenders;
        if !(d.gamma > 0.0 && d.gamma <= 1.0) {
            bad.push((
                "task.football.defenders.gamma".into(),
                "a number in (0, 1]".into(),
                d.gamma.to_string(),
            ));
        }
        for (key, v) in [
            ("batch_size", d.batch_size),
            ("parallel_envs", d.parallel_envs),
        ] {
            if v == 0 {
                bad.push((
                    format!("task.football.defenders.{key}"),
                    "at least 1".into(),
                    "0".into(),
                ));
            }
        }
        bad.extend(self.env.check());
        bad
    }
}

/// Who is who in a football task of `n_attackers` against `n_defenders`.
pub fn info(n_attackers: usize, n_defenders: usize) -> TaskInfo {
    const NAMES: [&str; 12] = [
        "attacker 1 (passer)",
        "attacker 2 (receiver)",
        "attacker 3",
        "attacker 4",
        "defender 1",
        "defender 2",
        "defender 3",
        "defender 4",
        "defender 5",
        "defender 6",
        "defender 7",
        "defender 8",
    ];
    let agents = NAMES[..n_attackers]
        .iter()
        .chain(&NAMES[4..4 + n_defenders])
        .copied()
        .collect();
    TaskInfo {
        agents,
        learners: (0..n_attackers).collect(),
        reward: "mean attacker return",
        success: "goal",
        bounds: [(-1.0, 1.0), (-0.42, 0.42)],
        scale: [
            super::pitch::HALF_LENGTH_M,
            super::pitch::HALF_WIDTH_M / 0.42,
        ],
        length_unit: "m",
        markings: super::pitch::markings(),
        actions: "Actions 0-7 move towards the goal centre (0) and then every 45 degrees \
                  counter-clockwise; 8 stands still; 9 high pass, 10 short pass, 11 shot.",
        marked_actions: vec![
            (usize::from(super::labels::HIGH_PASS), "high pass"),
            (usize::from(super::labels::SHORT_PASS), "short pass"),
            (usize::from(super::labels::SHOT), "shot"),
        ],
    }
}

/// A football task as configured by a spec.
#[derive(Clone, Debug, PartialEq)]
pub struct FootballTask {
    formation: Formation,
    spec: FootballSpec,
}

impl FootballTask {
    /// The 2vs2 or 4vs8 task of `[task.football]`.
    pub fn new(formation: Formation, spec: FootballSpec) -> Self {
        Self { formation, spec }
    }

    fn counts(&self) -> (usize, usize) {
        let sizes = self.formation.sizes();
        (sizes.attackers, sizes.defenders)
    }

    /// The target environment.
    pub fn env(&self) -> Football {
        let (a, d) = self.counts();
        Football::new(self.spec.env, a, d)
    }

    fn demo_config(&self, demos: &DemoSpec) -> FootballDemoConfig {
        FootballDemoConfig {
            matches: self.spec.matches.iter().map(PathBuf::from).collect(),
            task: self.formation,
            seed: demos.seed,
            rules: self.spec.rules.clone(),
        }
    }

    /// The demonstrations' configuration, hashed for the cache.
    fn demo_key(&self, demos: &DemoSpec) -> String {
        let key = serde_json::json!({
            "demos": self.demo_config(demos), "format": format::FORMAT_VERSION,
        });
        blake3::hash(key.to_string().as_bytes()).to_hex()[..16].to_string()
    }

    /// The defenders' file beside the dataset `path`: its name hashes everything their
    /// training depends on, so other mechanics or budgets train other defenders.
    fn defenders_file(&self, path: &Path) -> PathBuf {
        let key = serde_json::json!({
            "env": self.spec.env, "defenders": self.spec.defenders,
            "numerics": crate::learn::dq::NUMERICS_VERSION,
        });
        let hash = blake3::hash(key.to_string().as_bytes()).to_hex();
        path.with_extension(format!("defenders-{}.bpk", &hash[..12]))
    }

    /// Trains all players with DQAAS on `data` (the paper's first step) and saves the
    /// networks of all agents to `file`; the defenders' slices are then played fixed.
    fn train_defenders(
        &self,
        data: &Dataset,
        file: &Path,
        seed: u64,
        note: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        let env = self.env();
        let n = env.n();
        let d = &self.spec.defenders;
        let train = TrainConfig {
            pretrain_updates: d.pretrain_updates,
            target_steps: d.target_steps,
            eval_every: d.target_steps.max(1),
            curve_every: 0,
            gamma: d.gamma,
            parallel_envs: d.parallel_envs,
            ..TrainConfig::default()
        };
        // The recipe the defenders were first trained with: the textbook L2 and every
        // demonstration in replay from the start (the paper gives no recipe for them).
        let config = DqConfig {
            train,
            replay: ReplayConfig {
                target_demos: TargetDemos::FromStart,
                batch_size: d.batch_size,
                ..ReplayConfig::default()
            },
            ..DqConfig::default()
        };
        let task = Task {
            env,
            learners: (0..n).collect(),
            fixed: Box::new(Nobody),
            demos: Some(data),
            eval_initials: Vec::new(),
            score: Score::TeamReturn,
        };
        let weights = LossWeights {
            l2_form: L2Form::SumSquares,
            ..LossWeights::default()
        };
        let method = Method::new(DqMethodName::Dqaas, weights);
        note(&format!(
            "training the football defenders: all {n} players with DQAAS, {} pre-training updates and {} steps",
            d.pretrain_updates, d.target_steps
        ));
        let start = std::time::Instant::now();
        let mut report = |done: usize, total: usize| {
            note(&format!(
                "  defenders: {done}/{total} training steps in {:.0} s",
                start.elapsed().as_secs_f64()
            ))
        };
        let (out, nets) = {
            let mut trainer = DqFamily::trainer(config, method, task, seed);
            trainer.on_progress(d.target_steps.div_ceil(10).max(1), &mut report);
            let out = trainer.run(&mut |_, _| {})?;
            (out, trainer.networks().clone())
        };
        if let Some(m) = out.checkpoints.last() {
            note(&format!(
                "trained the defenders in {:.1} s: mean attacker return {:.2} on the held-out states",
                out.timings.total, m.reward
            ));
        }
        nets.save_file(file)
            .map_err(|e| anyhow::anyhow!("saving {}: {e}", file.display()))
    }
}

/// Greedy play of every player's network (the defenders' are what counts: the attackers'
/// actions are replaced by the learners').
#[derive(Clone, Debug)]
pub struct LearnedPlayers {
    nets: QNet,
}

impl LearnedPlayers {
    /// Loads all players' networks from `file`.
    pub fn load(
        file: &Path,
        n_agents: usize,
        obs_dim: usize,
        n_actions: usize,
    ) -> anyhow::Result<Self> {
        let nets = QNetConfig::default()
            .load(file, n_agents, obs_dim + n_actions, n_actions)
            .map_err(|e| anyhow::anyhow!("{e}; delete it to train the defenders again"))?;
        Ok(Self { nets })
    }
}

impl Policy<Football> for LearnedPlayers {
    fn act(&mut self, envs: &[&Football], last: &[Vec<Option<usize>>], actions: &mut [usize]) {
        let agents: Vec<usize> = (0..self.nets.agents()).collect();
        let inputs = inputs_by_agent(envs, last, &agents);
        let masks = masks_by_agent(envs, &agents);
        let greedy = greedy_by_episode(&self.nets, &inputs, &masks, &mut (), envs.len());
        actions[..greedy.len()].copy_from_slice(&greedy);
    }
}

impl TaskDef for FootballTask {
    type Env = Football;

    fn info(&self) -> TaskInfo {
        let (a, d) = self.counts();
        info(a, d)
    }

    fn demonstrations(
        &self,
        demos: &DemoSpec,
        cache: &Path,
        note: &mut dyn FnMut(&str),
    ) -> anyhow::Result<(Dataset, PathBuf)> {
        let (data, path) = match given_demonstrations(demos) {
            Some(given) => given?,
            None => {
                let path = cache.join(format!("{}.dqd", self.demo_key(demos)));
                match format::load_cached(&path, note) {
                    Some(d) => (d, path),
                    None => {
                        note(&format!(
                            "reading football sequences into {}",
                            path.display()
                        ));
                        let data = demos_of(&self.demo_config(demos))?;
                        format::save(&data, &path)?;
                        (data, path)
                    }
                }
            }
        };
        let file = self.defenders_file(&path);
        if !file.exists() {
            self.train_defenders(&data, &file, demos.seed, note)?;
        }
        Ok((data, path))
    }

    fn target<'a>(
        &self,
        data: &'a Dataset,
        demo_file: &Path,
    ) -> anyhow::Result<Task<'a, Football>> {
        let env = self.env();
        let spec = crate::env::MultiAgentEnv::spec(&env);
        let fixed = LearnedPlayers::load(
            &self.defenders_file(demo_file),
            spec.n_agents,
            spec.obs_dim,
            spec.n_actions,
        )?;
        Ok(Task {
            env,
            learners: self.info().learners,
            fixed: Box::new(fixed),
            demos: Some(data),
            eval_initials: Vec::new(),
            score: Score::TeamReturn,
        })
    }
}

/// The football demonstrations of `cfg`, errors phrased for a spec.
fn demos_of(cfg: &FootballDemoConfig) -> anyhow::Result<Dataset> {
    demos(cfg).map_err(|e| anyhow::anyhow!("task.football: {e}"))
}

/// How far NFootball is from the real matches: every demonstration replayed open loop in
/// the environment (its own action labels from its own initial state) and its DTW
/// distance to the real trajectory (players and ball), per episode in dataset order.
pub fn replay_gap(data: &Dataset, cfg: FootballConfig) -> anyhow::Result<Vec<f64>> {
    use crate::dtw::{distance, Series, Window};
    use crate::env::MultiAgentEnv;
    let spec = data.meta.spec;
    let n = spec.n_agents;
    let attackers = data
        .episodes
        .first()
        .map_or(0, |e| e.initial.first().copied().unwrap_or(0.0) as usize);
    let mut env = Football::new(cfg, attackers, n.saturating_sub(attackers));
    anyhow::ensure!(
        env.spec().obs_dim == spec.obs_dim,
        "{}: not a football dataset of this environment (observation size {} vs {})",
        data.meta.task,
        spec.obs_dim,
        env.spec().obs_dim
    );
    let dim = (n + spec.n_objects) * spec.pos_dim;
    let mut rewards = vec![0.0f32; n];
    let mut scratch = vec![0.0; dim];
    Ok(data
        .episodes
        .iter()
        .map(|ep| {
            env.reset(&ep.initial);
            let mut sim = Vec::with_capacity((ep.len + 1) * dim);
            let mut push = |env: &Football, sim: &mut Vec<f64>| {
                let (agents, ball) = scratch.split_at_mut(n * spec.pos_dim);
                env.positions(agents);
                env.objects(ball);
                sim.extend_from_slice(&scratch);
            };
            push(&env, &mut sim);
            for t in 0..ep.len {
                let actions: Vec<usize> = ep.actions[t * n..(t + 1) * n]
                    .iter()
                    .map(|&a| usize::from(a))
                    .collect();
                let status = env.step(&actions, &mut rewards);
                push(&env, &mut sim);
                if status.is_done() {
                    break;
                }
            }
            let real = ep.trajectory(&spec);
            distance(
                Series::new(&sim, dim),
                Series::new(&real, dim),
                Window::Full,
            )
        })
        .collect())
}
