//! The seam between the one training loop ([`crate::learn::train`]) and a learner family
//! (the DQN family in [`crate::learn::dq`], CDS in [`crate::learn::cds`]). The loop owns
//! what the families share: the episodes (acting, exploration, recording, the expert
//! action targets by same-time or DTW alignment), the schedule of evaluations and the
//! pre-training phase; a family owns its networks, its replay of the stored episodes and
//! when it updates.

use super::acting::QValues;
use super::dq::learner::NumericError;
use super::dq::method::{ActionTarget, Supervision};
use super::replay::StoredEpisode;
use rand_chacha::ChaCha8Rng;

/// A learner family as the training loop sees it.
pub trait Family {
    /// The networks that act (greedy, with their per-episode memory) and that
    /// checkpoints save.
    type Nets: QValues + burn::module::Module;

    /// The current networks.
    fn networks(&self) -> &Self::Nets;

    /// Whether stored episodes carry the global state of every step (a centralised
    /// mixer conditions on it); the loop records it only then.
    fn centralised(&self) -> bool;

    /// The method's supervised term and its action target: which expert actions the
    /// loop attaches to every finished episode.
    fn supervision(&self) -> (Supervision, ActionTarget);

    /// One pre-training update on the demonstrations.
    fn pretrain(&mut self, rng: &mut ChaCha8Rng) -> Result<(), NumericError>;

    /// Stores a finished target-training episode, with its global states
    /// (`(len + 1) x state_dim`, empty unless [`Self::centralised`]).
    fn store(&mut self, episode: StoredEpisode, states: Vec<f32>);

    /// Called after every round of `steps` target steps (the round's finished episodes
    /// already stored), `progress` being the share of target training done: runs the
    /// updates that are due and returns how many.
    fn learn(
        &mut self,
        rng: &mut ChaCha8Rng,
        steps: usize,
        progress: f64,
    ) -> Result<usize, NumericError>;
}
