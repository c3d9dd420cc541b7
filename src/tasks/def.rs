//! What every task provides, whatever its environment: [`TaskDef`], its description
//! ([`TaskInfo`]) and the generic `[demos]` table. Tasks implement it; the registry
//! ([`super::with_task`]) hands the configured task to a [`Visit`].

use crate::demo::Dataset;
use crate::env::MultiAgentEnv;
use crate::learn::task::Task;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What reports and plots need to know of a task: its agents and its ground.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskInfo {
    /// Agent names in index order (e.g. `predator 1`).
    pub agents: Vec<&'static str>,
    /// The agents that learn in the target environment.
    pub learners: Vec<usize>,
    /// What the task's reward metric counts (e.g. `capture rate`).
    pub reward: &'static str,
    /// What a successful episode is called (e.g. `capture`).
    pub success: &'static str,
    /// The ground, `[(x_min, x_max), (y_min, y_max)]` in the environment's units, for
    /// drawing trajectories.
    pub bounds: [(f64, f64); 2],
    /// Display units per environment unit on x and y (football: metres, the pitch's
    /// axes being normalised differently).
    pub scale: [f64; 2],
    /// The display unit, for axis labels (e.g. `m`, `arena units`).
    pub length_unit: &'static str,
    /// Lines drawn under the trajectories (a pitch's markings), in display units.
    pub markings: Vec<Vec<(f64, f64)>>,
    /// How to read the actions (figure notes).
    pub actions: &'static str,
    /// Actions worth marking where they are taken (football: passes and shots), with
    /// their names; empty when none is.
    pub marked_actions: Vec<(usize, &'static str)>,
}

/// `[demos]`: a dataset file, or how to generate one (cached by its config's hash).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoSpec {
    /// An existing `.dqd` file (relative to the spec file); generated when absent.
    pub path: Option<String>,
    /// Episodes to record (split 80/10/10; target states from the last 20%).
    pub episodes: usize,
    /// Seed of the recorded initial states, the split and any expert's training.
    pub seed: u64,
}

impl Default for DemoSpec {
    fn default() -> Self {
        Self {
            path: None,
            episodes: 500,
            seed: 0,
        }
    }
}

/// One task, configured: where its demonstrations come from and what is learned where.
pub trait TaskDef {
    /// The environment of the task.
    type Env: MultiAgentEnv + Clone;

    /// Who is who.
    fn info(&self) -> TaskInfo;

    /// The demonstrations and the file they live in: `demos.path`, or a dataset generated
    /// once per configuration under `cache`, telling `note` what takes long as it goes (one
    /// line at a time: generating, an expert's training progress, recording).
    fn demonstrations(
        &self,
        demos: &DemoSpec,
        cache: &Path,
        note: &mut dyn FnMut(&str),
    ) -> anyhow::Result<(Dataset, PathBuf)>;

    /// The target-training task: the target environment, the learners, the fixed policy of
    /// the others (which may live beside `demo_file`) and the demonstrations `data`.
    fn target<'a>(
        &self,
        data: &'a Dataset,
        demo_file: &Path,
    ) -> anyhow::Result<Task<'a, Self::Env>>;
}

/// Something to do with a task whatever its environment type: the generic code that the
/// registry calls with the configured task.
pub trait Visit {
    /// What it gives.
    type Out;
    /// Does it with `task`.
    fn visit<T: TaskDef>(self, task: &T) -> Self::Out;
}

/// Loads `demos.path` when a spec gives one (errors name the key).
pub fn given_demonstrations(demos: &DemoSpec) -> Option<anyhow::Result<(Dataset, PathBuf)>> {
    use anyhow::Context;
    let p = demos.path.as_ref()?;
    let path = PathBuf::from(p);
    Some(
        crate::demo::format::load(&path)
            .with_context(|| format!("demos.path = {p:?}"))
            .map(|data| (data, path)),
    )
}
