//! The two observation predictors of CDS (the reference's `predict_net.py`): MLPs
//! `in -> 128 -> 128 -> obs` (ReLU) predicting an agent's next observation `o_{t+1}` from
//! `[h_{t-1}, o_t, one-hot a_t]`. `p` sees only that; `q` also sees the agent's one-hot id,
//! in its input and again beside its first hidden layer. Their log-likelihoods are a
//! unit-variance Gaussian's up to a constant: `-sum (pred - o')^2`.

use super::dense::{Dense, Init};
use burn::module::Module;
use burn::tensor::Device;
use rand::Rng;

/// One predictor, with or without the agent id (see the module docs).
#[derive(Module, Debug)]
pub struct Predictor {
    l1: Dense,
    l2: Dense,
    out: Dense,
}

impl Predictor {
    /// A fresh predictor of `obs` values from `input` features, hidden width `hidden`,
    /// with `ids` id columns (0: `p`, the number of agents: `q`); Xavier-uniform weights
    /// and zero biases, as the reference.
    pub fn init<R: Rng>(
        input: usize,
        hidden: usize,
        obs: usize,
        ids: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        Self {
            l1: Dense::init(input + ids, hidden, Init::Xavier, rng, device),
            l2: Dense::init(hidden + ids, hidden, Init::Xavier, rng, device),
            out: Dense::init(hidden, obs, Init::Xavier, rng, device),
        }
    }

    /// A predictor with the given layers (`l1` and `l2` include the id columns of `q`).
    pub fn from_layers(l1: Dense, l2: Dense, out: Dense) -> Self {
        Self { l1, l2, out }
    }

    /// Its layers, `l1`, `l2`, `out`.
    pub fn layers(&self) -> [&Dense; 3] {
        [&self.l1, &self.l2, &self.out]
    }
}

/// Both predictors, as drawn; [`super::predictor_fit`] trains and evaluates them on host
/// rows.
#[derive(Module, Debug)]
pub struct Predictors {
    /// `p(o'|h, o, a)`.
    pub no_id: Predictor,
    /// `q(o'|h, o, a, id)`.
    pub with_id: Predictor,
}

impl Predictors {
    /// Fresh predictors for `agents` agents: input `hidden + obs + actions`, width `width`.
    pub fn init<R: Rng>(
        agents: usize,
        obs: usize,
        actions: usize,
        hidden: usize,
        width: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let input = hidden + obs + actions;
        Self {
            no_id: Predictor::init(input, width, obs, 0, rng, device),
            with_id: Predictor::init(input, width, obs, agents, rng, device),
        }
    }
}
