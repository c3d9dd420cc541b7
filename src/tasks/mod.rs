//! The task registry: each task is one folder (environment, experts, its spec table) and
//! one line in [`with_task`] (and [`TaskKind`]). The runner, the reports and the CLI reach a task only
//! through [`TaskDef`], so learners and the runner do not change when a task is added.

pub mod chase;
pub mod def;
pub mod football;

use crate::demo::Dataset;
pub use def::{DemoSpec, TaskDef, TaskInfo, Visit};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The tasks dqaas knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TaskKind {
    /// Chase-and-escape, two predators learn against a fixed prey.
    #[serde(rename = "chase_2vs1")]
    Chase2vs1,
    /// Football, passer and receiver against two fixed defenders.
    #[serde(rename = "football_2vs2")]
    Football2vs2,
    /// Football, four attackers against eight fixed defenders.
    #[serde(rename = "football_4vs8")]
    Football4vs8,
}

impl TaskKind {
    /// Every task.
    pub const ALL: [TaskKind; 3] = [
        TaskKind::Chase2vs1,
        TaskKind::Football2vs2,
        TaskKind::Football4vs8,
    ];

    /// The name as written in specs and datasets.
    pub fn as_str(self) -> &'static str {
        match self {
            TaskKind::Chase2vs1 => "chase_2vs1",
            TaskKind::Football2vs2 => "football_2vs2",
            TaskKind::Football4vs8 => "football_4vs8",
        }
    }

    /// The task of a name as written in specs and datasets.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// Who is who in this task.
    pub fn info(self) -> TaskInfo {
        match self {
            TaskKind::Chase2vs1 => chase::info(),
            TaskKind::Football2vs2 => football::task::info(2, 2),
            TaskKind::Football4vs8 => football::task::info(4, 8),
        }
    }
}

/// `[task]`: which task, and its own table (`[task.chase]`, ...). Only the table of the
/// chosen task is kept, so adding a task changes no other task's job ids.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSpec {
    /// Which task.
    pub kind: TaskKind,
    /// `[task.chase]`: the chase task's parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chase: Option<chase::ChaseSpec>,
    /// `[task.football]`: the football tasks' data, mechanics and defenders.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub football: Option<football::FootballSpec>,
}

impl Default for TaskSpec {
    fn default() -> Self {
        Self {
            kind: TaskKind::Chase2vs1,
            chase: None,
            football: None,
        }
    }
}

impl TaskSpec {
    /// Whether the chosen task is a football one.
    pub fn is_football(&self) -> bool {
        matches!(self.kind, TaskKind::Football2vs2 | TaskKind::Football4vs8)
    }

    /// This spec with the chosen task's table filled with its defaults where absent, and
    /// no other task's table.
    pub fn resolved(&self) -> Self {
        let chase =
            (self.kind == TaskKind::Chase2vs1).then(|| self.chase.clone().unwrap_or_default());
        let football = self
            .is_football()
            .then(|| self.football.clone().unwrap_or_default());
        Self {
            kind: self.kind,
            chase,
            football,
        }
    }

    /// Tables given for a task other than the chosen one: `(key, a task it is for)`.
    pub fn foreign_tables(&self) -> Vec<(&'static str, TaskKind)> {
        let mut out = Vec::new();
        if self.chase.is_some() && self.kind != TaskKind::Chase2vs1 {
            out.push(("task.chase", TaskKind::Chase2vs1));
        }
        if self.football.is_some() && !self.is_football() {
            out.push(("task.football", TaskKind::Football2vs2));
        }
        out
    }

    /// Values that parse but make no sense: `(key, expected, found)`.
    pub fn check(&self) -> Vec<(String, String, String)> {
        match self.kind {
            TaskKind::Chase2vs1 => self.chase.clone().unwrap_or_default().check(),
            TaskKind::Football2vs2 | TaskKind::Football4vs8 => {
                self.football.clone().unwrap_or_default().check()
            }
        }
    }
}

/// The registry: calls `visit` with the task `spec` configures.
pub fn with_task<V: Visit>(spec: &TaskSpec, visit: V) -> V::Out {
    match spec.kind {
        TaskKind::Chase2vs1 => visit.visit(&chase::ChaseTask::new(
            spec.chase.clone().unwrap_or_default(),
        )),
        TaskKind::Football2vs2 | TaskKind::Football4vs8 => {
            let formation = if spec.kind == TaskKind::Football2vs2 {
                football::Formation::TwoVsTwo
            } else {
                football::Formation::FourVsEight
            };
            let table = spec.football.clone().unwrap_or_default();
            visit.visit(&football::FootballTask::new(formation, table))
        }
    }
}

/// The demonstrations of a task and the file they live in (see [`TaskDef::demonstrations`]).
pub fn demonstrations(
    task: &TaskSpec,
    demos: &DemoSpec,
    cache: &Path,
    note: &mut dyn FnMut(&str),
) -> anyhow::Result<(Dataset, PathBuf)> {
    struct Demos<'a, 'b>(&'a DemoSpec, &'a Path, &'b mut dyn FnMut(&str));
    impl Visit for Demos<'_, '_> {
        type Out = anyhow::Result<(Dataset, PathBuf)>;
        fn visit<T: TaskDef>(self, task: &T) -> Self::Out {
            task.demonstrations(self.0, self.1, self.2)
        }
    }
    with_task(task, Demos(demos, cache, note))
}
