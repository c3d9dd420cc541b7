//! The CDS methods of the paper's football 4vs8 table, as data: plain CDS and CDS with
//! each of the DQN family's supervised terms on each agent's Q-values. `+fAD` and `+AAS`
//! differ from `+fD` and `+AS` only in the expert actions the episodes carry (DTW-adapted,
//! Eq. 5-6, see [`crate::learn::targets`]).

use crate::learn::supervision::{ActionTarget, Supervision};
use serde::{Deserialize, Serialize};

/// The CDS methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum CdsMethodName {
    /// CDS without demonstrations.
    #[serde(rename = "CDS")]
    Cds,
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
    pub const ALL: [Self; 5] = [
        Self::Cds,
        Self::CdsFd,
        Self::CdsFad,
        Self::CdsAs,
        Self::CdsAas,
    ];

    /// The name as written in specs and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cds => "CDS",
            Self::CdsFd => "CDS+fD",
            Self::CdsFad => "CDS+fAD",
            Self::CdsAs => "CDS+AS",
            Self::CdsAas => "CDS+AAS",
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

/// A CDS method: its supervised term and its action target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CdsMethod {
    /// Which method this is.
    pub name: CdsMethodName,
    /// The supervised term (`Supervision::None` for plain CDS).
    pub supervision: Supervision,
    /// Which expert action the episodes carry.
    pub target: ActionTarget,
    /// Weight of the supervised term.
    pub sup_weight: f32,
    /// Margin of the margin loss.
    pub margin: f32,
}

impl CdsMethod {
    /// The paper's definition of `name`: CDS, +fD = margin, +fAD = margin on adapted
    /// targets, +AS = cross-entropy, +AAS = cross-entropy on adapted targets.
    pub fn new(name: CdsMethodName, sup_weight: f32, margin: f32) -> Self {
        use ActionTarget::*;
        use Supervision::*;
        let (supervision, target) = match name {
            CdsMethodName::Cds => (None, SameTime),
            CdsMethodName::CdsFd => (Margin, SameTime),
            CdsMethodName::CdsFad => (Margin, Adapted),
            CdsMethodName::CdsAs => (CrossEntropy, SameTime),
            CdsMethodName::CdsAas => (CrossEntropy, Adapted),
        };
        Self {
            name,
            supervision,
            target,
            sup_weight,
            margin,
        }
    }

    /// The supervised term to pass to [`super::learner::CdsLearner::update`], if any.
    pub fn supervised(&self) -> Option<Supervised> {
        (self.supervision != Supervision::None).then_some(Supervised {
            kind: self.supervision,
            weight: self.sup_weight,
            margin: self.margin,
        })
    }
}
