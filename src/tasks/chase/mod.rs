//! Chase-and-escape 2vs1 (paper Section 5.1): the environment ([`env`]), the scripted
//! expert ([`expert`]), the learned DQN expert ([`learned`]) and its long training
//! ([`training`]), the `[task.chase]` spec table and the task's entry in the registry
//! ([`ChaseTask`]).

pub mod crossplay;
pub mod env;
pub mod expert;
pub mod learned;
pub mod training;

use super::def::{given_demonstrations, DemoSpec, TaskDef, TaskInfo};
use crate::demo::record::{record, SplitSizes};
use crate::demo::{format, Dataset};
use crate::env::Policy;
use crate::learn::task::{Score, Task};
use env::{Chase, ChaseConfig, ChaseSuccess, Observation};
use expert::ScriptedChase;
use learned::LearnedChase;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use training::{expert_file, expert_key, experts_dir, train_chase_expert, ExpertReport};

/// The expert that records chase demonstrations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExpertKind {
    /// The scripted interception / evasion expert.
    Scripted,
    /// A DQN trained in the source environment for predators and prey (the paper's).
    Dqn,
}

/// `[task.chase]`: the source and target mobility, the time limit and the expert.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChaseSpec {
    /// Mobility ratio (predator / prey speed) where the demonstrations are recorded.
    pub source_ratio: f64,
    /// Mobility ratio of the target environment the agents learn in.
    pub target_ratio: f64,
    /// Time limit in steps.
    pub max_steps: usize,
    /// Expert for generated demonstrations.
    pub expert: ExpertKind,
    /// Training steps of the DQN expert.
    pub expert_steps: usize,
    /// The agents' observation: ours (relative frame towards the target) or the
    /// reference environment's (frame of the agent's own position angle).
    pub observation: Observation,
    /// Whether a capture on the step an agent leaves the arena cancels the exit
    /// penalties (the reference environment's rule); ours adds both.
    pub capture_wins: bool,
    /// What evaluation counts as the predators' success: `capture` (what the reward
    /// pays for) or `capture_or_prey_exit` (the paper's text). Absent from job ids when
    /// `capture`, so earlier jobs keep theirs.
    #[serde(skip_serializing_if = "ChaseSuccess::is_capture")]
    pub success: ChaseSuccess,
}

impl Default for ChaseSpec {
    fn default() -> Self {
        Self {
            source_ratio: 1.2,
            target_ratio: 1.1,
            max_steps: 300,
            expert: ExpertKind::Scripted,
            expert_steps: 1_000_000,
            observation: Observation::default(),
            capture_wins: false,
            success: ChaseSuccess::Capture,
        }
    }
}

impl ChaseSpec {
    /// Values that parse but make no sense: `(key, expected, found)`.
    pub fn check(&self) -> Vec<(String, String, String)> {
        let mut bad = Vec::new();
        for (key, v) in [
            ("task.chase.source_ratio", self.source_ratio),
            ("task.chase.target_ratio", self.target_ratio),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bad.push((key.into(), "a positive number".into(), v.to_string()));
            }
        }
        if self.max_steps == 0 {
            bad.push((
                "task.chase.max_steps".into(),
                "at least 1".into(),
                self.max_steps.to_string(),
            ));
        }
        bad
    }

    /// The environment at mobility `ratio` with this spec's time limit, observation and
    /// capture rule.
    pub fn env(&self, ratio: f64) -> ChaseConfig {
        ChaseConfig {
            ratio,
            max_steps: self.max_steps,
            observation: self.observation,
            capture_wins: self.capture_wins,
            ..ChaseConfig::default()
        }
    }
}

/// Who is who in the chase task.
pub fn info() -> TaskInfo {
    TaskInfo {
        agents: vec!["predator 1", "predator 2", "prey"],
        learners: vec![0, 1],
        reward: "capture rate",
        success: "capture",
        bounds: [(-1.0, 1.0), (-1.0, 1.0)],
        scale: [1.0, 1.0],
        // The paper gives the arena no physical size.
        length_unit: "arena units",
        markings: vec![vec![
            (-1.0, -1.0),
            (1.0, -1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (-1.0, -1.0),
        ]],
        actions: "Action 0 accelerates towards the target (a predator's: the prey), \
                  actions 1-11 turn clockwise in 30-degree steps, 12 is no acceleration.",
        marked_actions: Vec::new(),
    }
}

/// The chase task as configured by a spec.
#[derive(Clone, Debug, PartialEq)]
pub struct ChaseTask {
    spec: ChaseSpec,
}

impl ChaseTask {
    /// The task of `[task.chase]`.
    pub fn new(spec: ChaseSpec) -> Self {
        Self { spec }
    }

    /// The source environment, its expert and the demonstrations, hashed for the cache.
    fn demo_key(&self, demos: &DemoSpec) -> String {
        let s = &self.spec;
        let dqn = s.expert == ExpertKind::Dqn;
        let mut key = serde_json::json!({
            "task": "chase_2vs1", "ratio": s.source_ratio, "max_steps": s.max_steps,
            "expert": s.expert, "episodes": demos.episodes, "seed": demos.seed,
            "expert_steps": dqn.then_some(s.expert_steps),
            "numerics": dqn.then_some(crate::learn::dq::NUMERICS_VERSION),
            "format": format::FORMAT_VERSION,
        });
        // Keys added later enter only when set, so earlier caches keep their names.
        if s.observation != Observation::default() {
            key["observation"] = serde_json::json!(s.observation);
        }
        if s.capture_wins {
            key["capture_wins"] = serde_json::json!(true);
        }
        blake3::hash(key.to_string().as_bytes()).to_hex()[..16].to_string()
    }
}

/// Demonstrations just recorded, with the DQN expert that acted when there is one (and
/// how its training went, when it was trained here rather than found in
/// [`experts_dir`]).
pub struct Recorded {
    /// The dataset.
    pub data: Dataset,
    /// The learned expert, to save beside the dataset.
    pub expert: Option<(LearnedChase, Option<ExpertReport>)>,
}

/// The DQN expert of `spec` with demonstration seed `seed`: the committed one in
/// [`experts_dir`] when its key matches, else trained now (without snapshots).
pub fn dqn_expert(
    spec: &ChaseSpec,
    seed: u64,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<(LearnedChase, Option<ExpertReport>)> {
    let cfg = spec.env(spec.source_ratio);
    let file = expert_file(&experts_dir(), &expert_key(&cfg, spec.expert_steps, seed));
    if file.exists() {
        note(&format!(
            "using the committed DQN expert {}",
            file.display()
        ));
        let report = std::fs::read_to_string(file.with_extension("json"))
            .ok()
            .and_then(|text| serde_json::from_str(&text).ok());
        return Ok((LearnedChase::load_file(&file)?, report));
    }
    note(&format!(
        "no committed DQN expert {}: training one for {} steps",
        file.display(),
        spec.expert_steps
    ));
    let (expert, report) = train_chase_expert(cfg, spec.expert_steps, seed, None, note)?;
    Ok((expert, Some(report)))
}

/// The file beside a dataset `path` that describes its DQN expert (`x.dqd` ->
/// `x.expert.json`).
pub fn expert_report_file(path: &Path) -> PathBuf {
    LearnedChase::file(path).with_extension("json")
}

/// Saves the DQN expert beside the dataset `path`, with its report when known.
pub fn save_expert(
    path: &Path,
    expert: &LearnedChase,
    report: Option<&ExpertReport>,
) -> anyhow::Result<()> {
    expert.save(path)?;
    if let Some(r) = report {
        let file = expert_report_file(path);
        crate::fsio::write_atomic(&file, serde_json::to_string_pretty(r)?.as_bytes())
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", file.display()))?;
    }
    Ok(())
}

/// Records `episodes` chase demonstrations in the environment of mobility `ratio` (time
/// limit `max_steps`) by the `expert` (the DQN one trained for `expert_steps` first),
/// from initial states drawn with `seed`, split as the paper does; `note` hears how the
/// expert's training goes.
pub fn record_demos(
    spec: &ChaseSpec,
    episodes: usize,
    seed: u64,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<Recorded> {
    let cfg = spec.env(spec.source_ratio);
    let sizes = SplitSizes::paper(episodes);
    let bad_count = |e: String| anyhow::anyhow!("demos.episodes = {episodes}: {e}");
    sizes.check(episodes).map_err(bad_count)?;
    let env_json = serde_json::to_string(&cfg).expect("config serialises");
    let mut env = Chase::new(cfg);
    let (data, expert) = match spec.expert {
        ExpertKind::Scripted => {
            let meta = ("chase_2vs1", env_json, "scripted");
            let data = record(&mut env, &mut ScriptedChase, meta, episodes, sizes, seed);
            (data.map_err(bad_count)?, None)
        }
        ExpertKind::Dqn => {
            let (mut expert, outcome) = dqn_expert(spec, seed, note)?;
            note(&format!(
                "recording {episodes} episodes with the trained expert"
            ));
            let name = format!("dqn ({} steps)", spec.expert_steps);
            let meta = ("chase_2vs1", env_json, name.as_str());
            let data = record(&mut env, &mut expert, meta, episodes, sizes, seed);
            (data.map_err(bad_count)?, Some((expert, outcome)))
        }
    };
    Ok(Recorded { data, expert })
}

impl TaskDef for ChaseTask {
    type Env = Chase;

    fn info(&self) -> TaskInfo {
        info()
    }

    fn demonstrations(
        &self,
        demos: &DemoSpec,
        cache: &Path,
        note: &mut dyn FnMut(&str),
    ) -> anyhow::Result<(Dataset, PathBuf)> {
        if let Some(given) = given_demonstrations(demos) {
            return given;
        }
        let path = cache.join(format!("{}.dqd", self.demo_key(demos)));
        let complete =
            self.spec.expert == ExpertKind::Scripted || LearnedChase::file(&path).exists();
        if complete {
            if let Some(d) = format::load_cached(&path, note) {
                return Ok((d, path));
            }
        }
        let s = &self.spec;
        let expert = match s.expert {
            ExpertKind::Scripted => "the scripted expert".to_string(),
            ExpertKind::Dqn => format!(
                "a DQN expert of {} steps (the committed one when its key matches, else trained first)",
                s.expert_steps
            ),
        };
        note(&format!(
            "generating demonstrations: {} chase episodes at ratio {} by {expert} (once; cached as {})",
            demos.episodes,
            s.source_ratio,
            path.display()
        ));
        let t = std::time::Instant::now();
        let recorded = record_demos(s, demos.episodes, demos.seed, note)?;
        if let Some((expert, report)) = &recorded.expert {
            save_expert(&path, expert, report.as_ref())?;
        }
        format::save(&recorded.data, &path)?;
        note(&format!(
            "demonstrations ready in {:.1} s",
            t.elapsed().as_secs_f64()
        ));
        Ok((recorded.data, path))
    }

    /// The two predators learn in the target environment; the prey keeps the expert's
    /// policy (scripted, or the DQN expert saved beside `demo_file`).
    fn target<'a>(&self, data: &'a Dataset, demo_file: &Path) -> anyhow::Result<Task<'a, Chase>> {
        let fixed: Box<dyn Policy<Chase>> = if data.meta.expert.starts_with("dqn") {
            Box::new(LearnedChase::load(demo_file)?)
        } else {
            Box::new(ScriptedChase)
        };
        Ok(Task {
            // The success rule scores target training only: the source environment (and
            // so the expert's and the demonstrations' keys) does not depend on it.
            env: Chase::new(ChaseConfig {
                success: self.spec.success,
                ..self.spec.env(self.spec.target_ratio)
            }),
            learners: info().learners,
            fixed,
            demos: Some(data),
            eval_initials: Vec::new(),
            score: Score::SuccessRate,
        })
    }
}
