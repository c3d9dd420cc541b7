//! QMIX (Rashid et al. 2018) as the reference's `qmix.py` configures it: a monotone
//! mixing network whose weights are produced from the global state by hypernetworks.
//!
//! `Q_tot = elu(q W1(s) + b1(s)) . wf(s) + V(s)`, `W1 = |hyper_w1(s)|` (`agents x embed`),
//! `wf = |hyper_wf(s)|` (`embed`), two-layer hypernetworks `s -> hyper -> ..` (ReLU),
//! `b1` linear in `s`, `V(s)` a two-layer MLP `s -> embed -> 1`. The absolute values make
//! `Q_tot` non-decreasing in every agent's Q.

use super::dense::{Dense, Init};
use burn::module::{Module, ParamId};
use burn::tensor::activation::{elu, relu};
use burn::tensor::{Device, Tensor};
use rand::Rng;

/// The QMIX mixer (see the module docs).
#[derive(Module, Debug)]
pub struct QMixer {
    w1_hidden: Dense,
    w1_out: Dense,
    wf_hidden: Dense,
    wf_out: Dense,
    b1: Dense,
    v_hidden: Dense,
    v_out: Dense,
}

impl QMixer {
    /// A fresh mixer of `agents` Q-values conditioned on `state_dim` values, embedding
    /// `embed`, hypernetwork width `hyper`, drawn like PyTorch's default `nn.Linear`.
    pub fn init<R: Rng>(
        agents: usize,
        state_dim: usize,
        embed: usize,
        hyper: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let mut dense = |d_in: usize, d_out: usize| {
            Dense::init(d_in, d_out, Init::Uniform { fan: d_in }, rng, device)
        };
        Self {
            w1_hidden: dense(state_dim, hyper),
            w1_out: dense(hyper, embed * agents),
            wf_hidden: dense(state_dim, hyper),
            wf_out: dense(hyper, embed),
            b1: dense(state_dim, embed),
            v_hidden: dense(state_dim, embed),
            v_out: dense(embed, 1),
        }
    }

    /// `Q_tot` `[R]` of the agents' Q-values `qs` `[R, agents]` in states `[R, state_dim]`.
    pub fn forward(&self, qs: Tensor<2>, states: Tensor<2>) -> Tensor<1> {
        let [rows, agents] = qs.dims();
        let w1 = self
            .w1_out
            .forward(relu(self.w1_hidden.forward(states.clone())))
            .abs();
        let embed = w1.dims()[1] / agents;
        let mixed = (qs.reshape([rows, agents, 1]) * w1.reshape([rows, agents, embed]))
            .sum_dim(1)
            .reshape([rows, embed]);
        let hidden = elu(mixed + self.b1.forward(states.clone()), 1.0);
        let wf = self
            .wf_out
            .forward(relu(self.wf_hidden.forward(states.clone())))
            .abs();
        let v = self.v_out.forward(relu(self.v_hidden.forward(states)));
        ((hidden * wf).sum_dim(1) + v).reshape([rows])
    }

    /// The ids of every parameter tensor (all of rank 2).
    pub fn param_ids(&self) -> Vec<(ParamId, usize)> {
        [
            &self.w1_hidden,
            &self.w1_out,
            &self.wf_hidden,
            &self.wf_out,
            &self.b1,
            &self.v_hidden,
            &self.v_out,
        ]
        .iter()
        .flat_map(|d| d.param_ids())
        .map(|id| (id, 2))
        .collect()
    }
}
