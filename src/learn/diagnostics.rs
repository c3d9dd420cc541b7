//! What a learner family reports besides its losses: the error that stops a job on a
//! non-finite value, and the training diagnostics logged with the learning curve.

use serde::{Deserialize, Serialize};

/// A loss or Q-value that is not finite: the job stops with this error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("non-finite {term} ({value}) for agent {agent} at update {update}")]
pub struct NumericError {
    /// Which term: `td loss`, `supervised loss`, `l2 loss`.
    pub term: &'static str,
    /// The offending value.
    pub value: f32,
    /// Learning agent index.
    pub agent: usize,
    /// Update counter.
    pub update: usize,
}

/// Counts behind the training diagnostics, summed over updates and agents: how far the
/// TD targets leave the reward range, how decided the Q-values are, and how often the
/// supervised labels agree with the greedy action.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticCounts {
    /// Updates counted.
    pub updates: u64,
    /// Transition rows (per agent).
    pub transitions: u64,
    /// Transition rows whose TD target `y` lies outside `[-1, 1]`.
    pub td_outside: u64,
    /// Sum over transition rows of the best minus the second-best online Q-value.
    pub gap_sum: f64,
    /// Transition rows with a supervised label.
    pub labelled: u64,
    /// Labelled rows whose greedy action is the label.
    pub agree: u64,
}

/// What [`DiagnosticCounts`] say, as shares and means (logged with every learning-curve
/// point for the updates since the previous one).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Updates these numbers cover.
    pub updates: u64,
    /// Share of the TD targets outside `[-1, 1]` (the range of a chase return).
    pub td_outside: f64,
    /// Mean best-to-second Q-value gap.
    pub q_gap: f64,
    /// Share of labelled rows whose greedy action is the label; `None` without labels.
    pub label_agreement: Option<f64>,
}

impl DiagnosticCounts {
    /// Adds `other`'s counts.
    pub fn add(&mut self, other: &DiagnosticCounts) {
        self.updates += other.updates;
        self.transitions += other.transitions;
        self.td_outside += other.td_outside;
        self.gap_sum += other.gap_sum;
        self.labelled += other.labelled;
        self.agree += other.agree;
    }

    /// The shares and means, or `None` before any update.
    pub fn summary(&self) -> Option<Diagnostics> {
        (self.updates > 0).then(|| {
            let n = self.transitions.max(1) as f64;
            Diagnostics {
                updates: self.updates,
                td_outside: self.td_outside as f64 / n,
                q_gap: self.gap_sum / n,
                label_agreement: (self.labelled > 0)
                    .then(|| self.agree as f64 / self.labelled as f64),
            }
        })
    }
}
