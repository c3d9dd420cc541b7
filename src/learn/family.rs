//! The seam between the one training loop ([`crate::learn::train`]) and a learner family
//! (the DQN family in [`crate::learn::dq`], CDS in [`crate::learn::cds`]). The loop owns
//! what the families share: the episodes (acting, exploration, recording, the expert
//! action targets by same-time or DTW alignment), the schedule of evaluations and the
//! pre-training phase; a family owns its networks, its replay of the stored episodes and
//! when it updates.

use super::acting::QValues;
use super::diagnostics::{Diagnostics, NumericError};
use super::replay::StoredEpisode;
use super::supervision::{ActionTarget, Coverage, SupervisedRows, Supervision};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::Path;

/// The RNG of a job's initial networks, whatever the family (stream 1 of `seed`; the
/// loop explores with stream 2).
pub fn init_rng(seed: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    rng
}

/// Where a ChaCha8 generator is (its seed, stream and word position), for snapshots.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct RngState([u8; 32], u64, u128);

impl RngState {
    /// The position of `rng`.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        Self(rng.get_seed(), rng.get_stream(), rng.get_word_pos())
    }

    /// A generator at this position.
    pub fn rng(self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.0);
        rng.set_stream(self.1);
        rng.set_word_pos(self.2);
        rng
    }
}

/// Which expert actions the loop attaches to a finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Labelling {
    /// The method's supervised term (none: no labels).
    pub supervision: Supervision,
    /// Same-time or DTW-adapted action targets.
    pub target: ActionTarget,
    /// Whether RL episodes get labels at all ([`SupervisedRows::All`]).
    pub rows: SupervisedRows,
    /// How far adapted labels reach into an RL episode.
    pub coverage: Coverage,
}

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

    /// Which expert actions the loop attaches to every finished episode.
    fn labelling(&self) -> Labelling;

    /// Whether the method learns from the demonstrations (pre-training and replay); the
    /// paper's DQN does not.
    fn uses_demos(&self) -> bool {
        true
    }

    /// Called once when target training starts (fine-tuning settings, demonstrations
    /// that join replay only then).
    fn begin_target(&mut self) {}

    /// The training diagnostics since the last call, if the family keeps any.
    fn take_diagnostics(&mut self) -> Option<Diagnostics> {
        None
    }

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

/// A family whose training can stop and continue exactly where it stopped (the loop's
/// snapshots, [`crate::learn::train::Trainer::snapshot`]).
pub trait Resumable: Family {
    /// What the family keeps besides the files it writes into a snapshot's folder.
    type State: Serialize + DeserializeOwned;

    /// Saves the networks and the optimiser into `dir` and returns the rest of the state.
    fn snapshot(&self, dir: &Path) -> anyhow::Result<Self::State>;

    /// Continues from a [`Resumable::snapshot`] (`dir` and its state), target training
    /// begun or not.
    fn restore(
        &mut self,
        dir: &Path,
        state: Self::State,
        target_started: bool,
    ) -> anyhow::Result<()>;
}
