//! The CDS methods of the paper's football 4vs8 table, as data: plain CDS (without
//! demonstrations), CDS+TD (TD pre-training on them, which stay in replay) and CDS with
//! each of the DQN family's supervised terms on each agent's Q-values. `+fAD` and `+AAS`
//! differ from `+fD` and `+AS` only in the expert actions the episodes carry (DTW-adapted,
//! Eq. 5-6, see [`crate::learn::targets`]).

use crate::learn::dq::method::LossWeights;
use crate::learn::supervision::{ActionTarget, Supervision};
use serde::{Deserialize, Serialize};

/// The CDS methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum CdsMethodName {
    /// CDS without demonstrations (the paper's CDS): no pre-training, no demonstrations
    /// in replay; its pre-trained checkpoint is the untrained network.
    #[serde(rename = "CDS")]
    Cds,
    /// CDS pre-trained with the TD loss on the demonstrations, which stay in its replay
    /// (no supervised term): what `CDS` meant before.
    #[serde(rename = "CDS+TD")]
    CdsTd,
    /// CDS + DQfD's margin loss.
    #[serde(rename = "CDS+fD")]
    CdsFd,
    /// CDS + the margin loss on DTW-adapted expert actions.
    #[serde(rename = "CDS+fAD")]
    CdsFad,
    /// CDS + cross-entropy action supervision.
    #[serde(rename = "CDS+AS")]
    CdsAs,
    /// CDS + action supervision on DTW-adapted expert actions.
    #[serde(rename = "CDS+AAS")]
    CdsAas,
}

impl CdsMethodName {
    /// All CDS methods in the paper's table order.
    pub const ALL: [Self; 6] = [
        Self::Cds,
        Self::CdsTd,
        Self::CdsFd,
        Self::CdsFad,
        Self::CdsAs,
        Self::CdsAas,
    ];

    /// The name as written in specs and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cds => "CDS",
            Self::CdsTd => "CDS+TD",
            Self::CdsFd => "CDS+fD",
            Self::CdsFad => "CDS+fAD",
            Self::CdsAs => "CDS+AS",
            Self::CdsAas => "CDS+AAS",
        }
    }

    /// The version of this method's numbers: [`crate::learn::NUMERICS_VERSION`], one
    /// ahead for `CDS`, which learns without demonstrations since (its jobs of version 3
    /// learnt from them, as CDS+TD does).
    pub fn numerics(self) -> u32 {
        match self {
            Self::Cds => crate::learn::NUMERICS_VERSION + 1,
            _ => crate::learn::NUMERICS_VERSION,
        }
    }

    /// Parses a name as written in specs (case-sensitive).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }
}

/// The supervised term an update adds to the CDS loss: `weight` times the mean over
/// agents of `kind`'s loss on each agent's Q-values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Supervised {
    /// Margin (Eq. 3) or cross-entropy (Eq. 4/6).
    pub kind: Supervision,
    /// Weight of the term (lambda_1).
    pub weight: f32,
    /// Margin `l(a_E, a)` for `a != a_E` (Eq. 3).
    pub margin: f32,
}

/// A CDS method: its supervised term, its action target, and whether it learns from the
/// demonstrations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CdsMethod {
    /// Which method this is.
    pub name: CdsMethodName,
    /// The supervised term (`Supervision::None` for CDS and CDS+TD).
    pub supervision: Supervision,
    /// Which expert action the episodes carry.
    pub target: ActionTarget,
    /// Whether the method pre-trains on the demonstrations and keeps them in replay.
    pub demos: bool,
    /// The supervised weight (`sup`, `finetune_sup`) and the margin (`margin`).
    pub weights: LossWeights,
}

impl CdsMethod {
    /// The paper's definition of `name`: CDS, CDS+TD = CDS pre-trained on the
    /// demonstrations, +fD = margin, +fAD = margin on adapted targets, +AS =
    /// cross-entropy, +AAS = cross-entropy on adapted targets.
    pub fn new(name: CdsMethodName, weights: LossWeights) -> Self {
        use ActionTarget::*;
        use Supervision::*;
        let (supervision, target) = match name {
            CdsMethodName::Cds | CdsMethodName::CdsTd => (None, SameTime),
            CdsMethodName::CdsFd => (Margin, SameTime),
            CdsMethodName::CdsFad => (Margin, Adapted),
            CdsMethodName::CdsAs => (CrossEntropy, SameTime),
            CdsMethodName::CdsAas => (CrossEntropy, Adapted),
        };
        Self {
            name,
            supervision,
            target,
            demos: name != CdsMethodName::Cds,
            weights,
        }
    }

    /// The supervised term to pass to [`super::learner::CdsLearner::update`], if any.
    pub fn supervised(&self) -> Option<Supervised> {
        (self.supervision != Supervision::None).then_some(Supervised {
            kind: self.supervision,
            weight: self.weights.sup,
            margin: self.weights.margin,
        })
    }
}
