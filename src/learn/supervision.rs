//! What every learner family's supervised term is made of (the paper's Eq. 3-6 choices):
//! the kind of supervision, the action target, the rows it labels and how far adapted
//! labels reach. The training loop attaches labels by these ([`crate::learn::family::Labelling`]).

use serde::{Deserialize, Serialize};

/// The supervised term added to the TD loss.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Supervision {
    /// No supervised term (DQN).
    None,
    /// DQfD's large-margin loss (Eq. 3).
    Margin,
    /// Cross-entropy action supervision (Eq. 4 / 6).
    CrossEntropy,
}

/// Which demonstration action supervises the RL step `t`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionTarget {
    /// `a_E(t)`: the demonstration's action at the same time step.
    SameTime,
    /// `a_E(t')`, `t' = argmin_j W[t, j]`: DTW-adapted (Eq. 5-6).
    Adapted,
}

/// Which sampled rows the supervised loss applies to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupervisedRows {
    /// Every row with an expert action: demonstration rows and RL rows with transferred
    /// labels (same-time or adapted).
    #[default]
    All,
    /// Demonstration rows only (Hester et al.'s DQfD): RL episodes carry no labels.
    Demonstrations,
}

/// How far adapted targets (Eq. 5-6) label an RL episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coverage {
    /// Every RL step: `t'` is clamped to the demonstration's last action.
    #[default]
    Clamp,
    /// Only the first `len(demonstration)` RL steps, as same-time targets do.
    DemoLength,
}
