//! A method is data: which supervised loss, with which weights, on which action target.
//! All five methods of the paper share one training loop ([`crate::learn::train`]).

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

/// Weights of the terms of Eq. 7.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossWeights {
    /// Weight of the TD loss (Eq. 2).
    pub td: f32,
    /// Weight of the supervised loss, lambda_1 (Eq. 3 or 4/6).
    pub sup: f32,
    /// Weight of the L2 regulariser, lambda_2.
    pub l2: f32,
    /// Margin `l(a_E, a)` for `a != a_E` (Eq. 3).
    pub margin: f32,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            td: 1.0,
            sup: 1.0,
            l2: 1e-5,
            margin: 0.8,
        }
    }
}

/// The methods compared in the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum DqMethodName {
    /// Double DQN with prioritized replay.
    #[serde(rename = "DQN")]
    Dqn,
    /// Deep Q-learning from demonstrations (margin loss).
    #[serde(rename = "DQfD")]
    Dqfd,
    /// DQfD with DTW-adapted expert actions.
    #[serde(rename = "DQfAD")]
    Dqfad,
    /// Deep Q-learning with action supervision (cross-entropy).
    #[serde(rename = "DQAS")]
    Dqas,
    /// DQAS with DTW-adapted expert actions (the paper's method).
    #[serde(rename = "DQAAS")]
    Dqaas,
}

impl DqMethodName {
    /// All methods in the paper's table order.
    pub const ALL: [DqMethodName; 5] =
        [Self::Dqn, Self::Dqfd, Self::Dqfad, Self::Dqas, Self::Dqaas];

    /// The name as written in specs and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dqn => "DQN",
            Self::Dqfd => "DQfD",
            Self::Dqfad => "DQfAD",
            Self::Dqas => "DQAS",
            Self::Dqaas => "DQAAS",
        }
    }

    /// Parses a name as written in specs (case-sensitive, as in the paper).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }
}

/// A method: its losses and its action target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Method {
    /// Which method of the paper this is.
    pub name: DqMethodName,
    /// The supervised term.
    pub supervision: Supervision,
    /// The action target of the supervised term.
    pub target: ActionTarget,
    /// Whether the L2 term is on.
    pub l2: bool,
    /// Loss weights.
    pub weights: LossWeights,
}

impl Method {
    /// The paper's definition of `name` with weights `weights`:
    /// DQN = TD + L2; DQfD = TD + margin + L2; DQfAD = DQfD with adapted targets;
    /// DQAS = TD + cross-entropy + L2; DQAAS = DQAS with adapted targets.
    pub fn new(name: DqMethodName, weights: LossWeights) -> Self {
        use ActionTarget::*;
        use Supervision::*;
        let (supervision, target) = match name {
            DqMethodName::Dqn => (None, SameTime),
            DqMethodName::Dqfd => (Margin, SameTime),
            DqMethodName::Dqfad => (Margin, Adapted),
            DqMethodName::Dqas => (CrossEntropy, SameTime),
            DqMethodName::Dqaas => (CrossEntropy, Adapted),
        };
        Self {
            name,
            supervision,
            target,
            l2: true,
            weights,
        }
    }
}
