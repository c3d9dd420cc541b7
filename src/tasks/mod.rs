//! The task registry: each task is one folder (environment, experts, its spec table) and
//! one line in [`with_task`] (and [`TaskKind`]). The runner, the reports and the CLI reach a task only
//! through [`TaskDef`], so learners and the runner do not change when a task is added.

pub mod chase;
pub mod def;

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
}

impl TaskKind {
    /// Every task.
    pub const ALL: [TaskKind; 1] = [TaskKind::Chase2vs1];

    /// The name as written in specs and datasets.
    pub fn as_str(self) -> &'static str {
        match self {
            TaskKind::Chase2vs1 => "chase_2vs1",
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
}

impl Default for TaskSpec {
    fn default() -> Self {
        Self {
            kind: TaskKind::Chase2vs1,
            chase: None,
        }
    }
}

impl TaskSpec {
    /// This spec with the chosen task's table filled with its defaults where absent.
    pub fn resolved(&self) -> Self {
        match self.kind {
            TaskKind::Chase2vs1 => Self {
                kind: self.kind,
                chase: Some(self.chase.clone().unwrap_or_default()),
            },
        }
    }

    /// Tables given for a task other than the chosen one: `(key, task)`.
    pub fn foreign_tables(&self) -> Vec<(&'static str, TaskKind)> {
        let mut out = Vec::new();
        if self.chase.is_some() && self.kind != TaskKind::Chase2vs1 {
            out.push(("task.chase", TaskKind::Chase2vs1));
        }
        out
    }

    /// Values that parse but make no sense: `(key, expected, found)`.
    pub fn check(&self) -> Vec<(String, String, String)> {
        match self.kind {
            TaskKind::Chase2vs1 => self.chase.clone().unwrap_or_default().check(),
        }
    }
}

/// The registry: calls `visit` with the task `spec` configures.
pub fn with_task<V: Visit>(spec: &TaskSpec, visit: V) -> V::Out {
    match spec.kind {
        TaskKind::Chase2vs1 => visit.visit(&chase::ChaseTask::new(
            spec.chase.clone().unwrap_or_default(),
        )),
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
