//! Every method of every learner family by its name in specs and tables: the DQN
//! family's six (the paper's five and `DQN+TD`) and CDS's six (the paper's five and
//! `CDS+TD`). A name serialises as the plain string (`"DQAAS"`,
//! `"CDS+AAS"`), so job ids of the DQN family are what they were before CDS existed.

use super::cds::method::CdsMethodName;
use super::dq::method::DqMethodName;
use serde::{Deserialize, Serialize};

/// A method of any family, ordered as the paper's tables: the DQN family, then CDS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MethodName {
    /// DQN, DQN+TD, DQfD, DQfAD, DQAS, DQAAS.
    Dq(DqMethodName),
    /// CDS, CDS+TD, CDS+fD, CDS+fAD, CDS+AS, CDS+AAS.
    Cds(CdsMethodName),
}

impl MethodName {
    /// All methods in table order.
    pub const ALL: [MethodName; 12] = [
        Self::Dq(DqMethodName::Dqn),
        Self::Dq(DqMethodName::DqnTd),
        Self::Dq(DqMethodName::Dqfd),
        Self::Dq(DqMethodName::Dqfad),
        Self::Dq(DqMethodName::Dqas),
        Self::Dq(DqMethodName::Dqaas),
        Self::Cds(CdsMethodName::Cds),
        Self::Cds(CdsMethodName::CdsTd),
        Self::Cds(CdsMethodName::CdsFd),
        Self::Cds(CdsMethodName::CdsFad),
        Self::Cds(CdsMethodName::CdsAs),
        Self::Cds(CdsMethodName::CdsAas),
    ];

    /// The name as written in specs and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dq(m) => m.as_str(),
            Self::Cds(m) => m.as_str(),
        }
    }

    /// Parses a name as written in specs (case-sensitive, as in the paper).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }

    /// The version of this method's numbers (its family's, see
    /// [`CdsMethodName::numerics`]).
    pub fn numerics(self) -> u32 {
        match self {
            Self::Dq(_) => super::dq::NUMERICS_VERSION,
            Self::Cds(m) => m.numerics(),
        }
    }

    /// Whether the method learns from the demonstrations (all but the paper's DQN and CDS).
    pub fn uses_demos(self) -> bool {
        !matches!(
            self,
            Self::Dq(DqMethodName::Dqn) | Self::Cds(CdsMethodName::Cds)
        )
    }

    /// The method that pre-trains exactly as this one: of the pairs that differ only in
    /// the action targets of target training (DQfD/DQfAD, DQAS/DQAAS, CDS+fD/CDS+fAD,
    /// CDS+AS/CDS+AAS), the other one. Pre-training learns from the demonstrations, whose
    /// targets are their own actions whichever alignment the method uses later.
    pub fn twin(self) -> Option<Self> {
        use CdsMethodName as C;
        use DqMethodName as D;
        let pairs = [
            (Self::Dq(D::Dqfd), Self::Dq(D::Dqfad)),
            (Self::Dq(D::Dqas), Self::Dq(D::Dqaas)),
            (Self::Cds(C::CdsFd), Self::Cds(C::CdsFad)),
            (Self::Cds(C::CdsAs), Self::Cds(C::CdsAas)),
        ];
        pairs.into_iter().find_map(|(a, b)| match self {
            m if m == a => Some(b),
            m if m == b => Some(a),
            _ => None,
        })
    }

    /// Every name, comma-separated, for messages.
    pub fn list() -> String {
        Self::ALL.map(Self::as_str).join(", ")
    }
}
