//! A method is data: which supervised loss, with which weights, on which action target.
//! All five methods of the paper share one training loop ([`crate::learn::train`]).

use serde::{Deserialize, Serialize};

use crate::learn::supervision::{ActionTarget, Coverage, SupervisedRows, Supervision};

/// The form of the regulariser `J_L2` of Eq. 7.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum L2Form {
    /// The mean absolute value of the parameters, as the authors' code computes its
    /// "L2" term (REFERENCE.md).
    #[default]
    MeanAbs,
    /// The sum of the squared parameters (the textbook L2 penalty).
    SumSquares,
}

/// Weights of the terms of Eq. 7, and which rows the supervised term labels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossWeights {
    /// Weight of the TD loss (Eq. 2).
    pub td: f32,
    /// Weight of the supervised loss, lambda_1 (Eq. 3 or 4/6), in pre-training, and in
    /// target training unless `finetune_sup` is set.
    pub sup: f32,
    /// Weight of the supervised loss in target training (fine-tuning); `None`: `sup`.
    pub finetune_sup: Option<f32>,
    /// Weight of the L2 regulariser, lambda_2.
    pub l2: f32,
    /// What `J_L2` is.
    pub l2_form: L2Form,
    /// Margin `l(a_E, a)` for `a != a_E` (Eq. 3).
    pub margin: f32,
    /// Which rows are supervised.
    pub rows: SupervisedRows,
    /// How far adapted targets reach into an RL episode.
    pub coverage: Coverage,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            td: 1.0,
            sup: 1.0,
            finetune_sup: None,
            l2: 1e-5,
            l2_form: L2Form::default(),
            margin: 0.8,
            rows: SupervisedRows::default(),
            coverage: Coverage::default(),
        }
    }
}

impl LossWeights {
    /// These weights for target training: `sup` becomes `finetune_sup` when set.
    pub fn finetuning(self) -> Self {
        Self {
            sup: self.finetune_sup.unwrap_or(self.sup),
            ..self
        }
    }
}

/// The methods compared in the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum DqMethodName {
    /// Double DQN with prioritized replay, without demonstrations (the paper's DQN): no
    /// pre-training, no demonstrations in replay; its pre-trained checkpoint is the
    /// untrained network.
    #[serde(rename = "DQN")]
    Dqn,
    /// Double DQN pre-trained with the TD loss on the demonstrations, which stay in its
    /// replay (no supervised term): what `DQN` meant before.
    #[serde(rename = "DQN+TD")]
    DqnTd,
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
    /// Every method: the paper's, with `DQN+TD` after `DQN`.
    pub const ALL: [DqMethodName; 6] = [
        Self::Dqn,
        Self::DqnTd,
        Self::Dqfd,
        Self::Dqfad,
        Self::Dqas,
        Self::Dqaas,
    ];

    /// The paper's five methods in its table order (a spec's default `methods`).
    pub const PAPER: [DqMethodName; 5] =
        [Self::Dqn, Self::Dqfd, Self::Dqfad, Self::Dqas, Self::Dqaas];

    /// The name as written in specs and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dqn => "DQN",
            Self::DqnTd => "DQN+TD",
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
    /// Whether the method learns from the demonstrations (pre-training on them, keeping
    /// them in replay); without, it only starts its episodes from their initial states.
    pub demos: bool,
    /// Loss weights.
    pub weights: LossWeights,
}

impl Method {
    /// The paper's definition of `name` with weights `weights`:
    /// DQN = TD + L2 without demonstrations; DQN+TD = TD + L2 with them; DQfD = TD + margin + L2; DQfAD = DQfD with adapted targets;
    /// DQAS = TD + cross-entropy + L2; DQAAS = DQAS with adapted targets.
    pub fn new(name: DqMethodName, weights: LossWeights) -> Self {
        use ActionTarget::*;
        use Supervision::*;
        let (supervision, target) = match name {
            DqMethodName::Dqn | DqMethodName::DqnTd => (None, SameTime),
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
            demos: name != DqMethodName::Dqn,
            weights,
        }
    }
}
