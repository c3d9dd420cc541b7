//! The CDS agent network, shared by every agent: `fc1 -> ReLU -> GRU -> fc2`, plus one
//! linear head per agent, `Q_i = fc2(h) + head_i(h)` (the reference's `rnn_agent.py`). Its
//! input is an agent's observation and the one-hot encoding of its previous action.
//!
//! Rows of a step are agent-major (`agent * envs + env`), so the per-agent heads are one
//! batched product over a leading agent dimension, like the DQN family's stacked
//! networks.
//!
//! The GRU is written here rather than taken from `burn::nn::gru`: acting runs one step at
//! a time from a hidden state the caller keeps per episode, and training needs speed.
//! Autodiff through a step-by-step unroll costs a graph node per small operation per
//! step, and slicing a tracked tensor per step costs a full-size copy in the backward
//! pass, so the training unroll runs without autodiff, records what its backward pass
//! needs ([`UnrollTape`]), and [`CdsAgent::backward`] back-propagates through time by
//! hand: per step only the recurrence, and every weight gradient as one matrix product
//! over all steps. Autodiff takes over at the hidden states (heads, mixer, losses). The
//! cell is PyTorch's (`nn.GRU`, gate order r, z, n, the reset gate applied after the
//! hidden product) so the numbers follow the reference; a test checks the hand-written
//! gradients against autodiff through [`CdsAgent::unroll`].

use super::dense::{uniform, Dense, Init};
use crate::learn::linalg::{rows_times, times, transpose_times, Weights};
use burn::module::{Module, Param, ParamId};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

/// One GRU cell, PyTorch's equations: `r = s(W_ir x + b_ir + W_hr h + b_hr)`,
/// `z = s(W_iz x + .. )`, `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`,
/// `h' = (1 - z) n + z h`.
#[derive(Module, Debug)]
pub struct GruCell {
    /// `[d_in, 3 H]`, columns r, z, n.
    w_ih: Param<Tensor<2>>,
    /// `[1, 3 H]`.
    b_ih: Param<Tensor<2>>,
    /// `[H, 3 H]`.
    w_hh: Param<Tensor<2>>,
    /// `[1, 3 H]`.
    b_hh: Param<Tensor<2>>,
}

impl GruCell {
    fn init<R: Rng>(d_in: usize, h: usize, rng: &mut R, device: &Device) -> Self {
        let bound = 1.0 / (h as f32).sqrt();
        let mut p = |rows: usize| {
            Param::from_data(
                TensorData::new(uniform(rng, bound, rows * 3 * h), [rows, 3 * h]),
                device,
            )
        };
        Self {
            w_ih: p(d_in),
            b_ih: p(1),
            w_hh: p(h),
            b_hh: p(1),
        }
    }

    fn hidden(&self) -> usize {
        self.w_hh.dims()[0]
    }

    /// The next hidden state `[N, H]` from the input `x` `[N, d_in]` and `h` `[N, H]`.
    pub fn forward(&self, x: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
        let gi = times(&x, &self.w_ih.val(), Some(&self.b_ih.val()));
        self.gates(gi, &self.hidden_product(), h).0
    }

    /// `W_hh` and `b_hh`, read once for the steps of an unroll.
    fn hidden_product(&self) -> Weights {
        Weights::new(&self.w_hh.val(), Some(&self.b_hh.val()))
    }

    /// One step from the input product `gi = x W_ih + b_ih` and the hidden product's
    /// weights `hh` ([`Self::hidden_product`]): the next hidden state, and the gates
    /// `[r, z]`, the candidate `n` and the hidden product `W_hn h + b_hn` (what the
    /// backward pass needs).
    fn gates(
        &self,
        gi: Tensor<2>,
        hh: &Weights,
        h: Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>, Tensor<2>, Tensor<2>) {
        let hd = self.hidden();
        let gh = hh.times(&h);
        let rz = fast_sigmoid(gi.clone().narrow(1, 0, 2 * hd) + gh.clone().narrow(1, 0, 2 * hd));
        let (r, z) = (rz.clone().narrow(1, 0, hd), rz.clone().narrow(1, hd, hd));
        let ghn = gh.narrow(1, 2 * hd, hd);
        let n = fast_tanh(gi.narrow(1, 2 * hd, hd) + r * ghn.clone());
        (n.clone() + z * (h - n.clone()), rz, n, ghn)
    }

    fn param_ids(&self) -> [ParamId; 4] {
        [self.w_ih.id, self.b_ih.id, self.w_hh.id, self.b_hh.id]
    }
}

/// `1 / (1 + exp(-x))` from `exp`: the flex backend's `exp` is about twice as fast as its
/// `sigmoid` here.
fn fast_sigmoid(x: Tensor<2>) -> Tensor<2> {
    x.neg().exp().add_scalar(1.0).recip()
}

/// `tanh x = 2 sigmoid(2 x) - 1` (see [`fast_sigmoid`]).
fn fast_tanh(x: Tensor<2>) -> Tensor<2> {
    fast_sigmoid(x * 2.0) * 2.0 - 1.0
}

/// What [`CdsAgent::backward`] needs of an unroll: the inputs, `fc1`'s activations, and
/// per step the hidden state before it, the gates, the candidate and the hidden product.
pub struct UnrollTape {
    x: Tensor<2>,
    a1: Tensor<2>,
    h_prev: Vec<Tensor<2>>,
    rz: Vec<Tensor<2>>,
    n: Vec<Tensor<2>>,
    ghn: Vec<Tensor<2>>,
}

/// The agent network of every agent (see the module docs).
#[derive(Module, Debug)]
pub struct CdsAgent {
    fc1: Dense,
    gru: GruCell,
    fc2: Dense,
    /// Per-agent heads `[agents, H, A]`.
    heads_w: Param<Tensor<3>>,
    /// `[agents, 1, A]`.
    heads_b: Param<Tensor<3>>,
}

impl CdsAgent {
    /// A fresh network for `agents` agents with `input` features (observation + one-hot
    /// previous action), GRU width `hidden` and `actions` actions, drawn like PyTorch's
    /// defaults from `rng`: `fc1`, the GRU, `fc2`, then each agent's head.
    pub fn init<R: Rng>(
        agents: usize,
        input: usize,
        hidden: usize,
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let fc1 = Dense::init(input, hidden, Init::Uniform { fan: input }, rng, device);
        let gru = GruCell::init(hidden, hidden, rng, device);
        let fc2 = Dense::init(hidden, actions, Init::Uniform { fan: hidden }, rng, device);
        let bound = 1.0 / (hidden as f32).sqrt();
        let (mut w, mut b) = (Vec::new(), Vec::new());
        for _ in 0..agents {
            w.extend(uniform(rng, bound, hidden * actions));
            b.extend(uniform(rng, bound, actions));
        }
        Self {
            fc1,
            gru,
            fc2,
            heads_w: Param::from_data(TensorData::new(w, [agents, hidden, actions]), device),
            heads_b: Param::from_data(TensorData::new(b, [agents, 1, actions]), device),
        }
    }

    /// Number of agents (heads).
    pub fn agents(&self) -> usize {
        self.heads_w.dims()[0]
    }

    /// GRU width.
    pub fn hidden(&self) -> usize {
        self.heads_w.dims()[1]
    }

    /// Number of actions.
    pub fn actions(&self) -> usize {
        self.heads_w.dims()[2]
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.fc1.weight.dims()[0]
    }

    /// One recurrent step: the hidden states `[N, H]` after inputs `x` `[N, input]` from
    /// `h` `[N, H]`.
    pub fn step(&self, x: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
        self.gru.forward(relu(self.fc1.forward(x)), h)
    }

    /// Unrolls the network over whole episodes from a zero state, as the public code
    /// does: `inputs` is `[L, N, input]` (steps, then rows); returns the hidden state
    /// after every step, `[L, N, H]`.
    pub fn unroll(&self, inputs: Tensor<3>) -> Tensor<3> {
        self.unroll_taped(inputs).0
    }

    /// [`Self::unroll`] and its tape. `fc1` and the GRU's input product run once over all
    /// steps; only the recurrence runs step by step.
    pub fn unroll_taped(&self, inputs: Tensor<3>) -> (Tensor<3>, UnrollTape) {
        let [l, n, d] = inputs.dims();
        let hd = self.hidden();
        let x = inputs.reshape([l * n, d]);
        let a1 = relu(self.fc1.forward(x.clone()));
        let gru = &self.gru;
        let gi = times(&a1, &gru.w_ih.val(), Some(&gru.b_ih.val())).reshape([l, n, 3 * hd]);
        let mut h = Tensor::<2>::zeros([n, hd], &x.device());
        let mut tape = UnrollTape {
            x,
            a1,
            h_prev: Vec::with_capacity(l),
            rz: Vec::with_capacity(l),
            n: Vec::with_capacity(l),
            ghn: Vec::with_capacity(l),
        };
        let mut out = Vec::with_capacity(l);
        let hh = self.gru.hidden_product();
        for t in 0..l {
            let gi_t = gi.clone().narrow(0, t, 1).reshape([n, 3 * hd]);
            let (next, rz, cand, ghn) = self.gru.gates(gi_t, &hh, h.clone());
            tape.h_prev.push(h);
            tape.rz.push(rz);
            tape.n.push(cand);
            tape.ghn.push(ghn);
            out.push(next.clone());
            h = next;
        }
        (Tensor::stack(out, 0), tape)
    }

    /// Back-propagation through time of an unroll: the gradients of `fc1` and the GRU
    /// (ids with `[.., ..]` tensors) given the loss gradient `dh` `[L, N, H]` of every
    /// step's hidden state. Run on tensors without autodiff.
    pub fn backward(&self, tape: UnrollTape, dh: Tensor<3>) -> Vec<(ParamId, Tensor<2>)> {
        let [l, n, hd] = dh.dims();
        let w_hh_t = Weights::new(&self.gru.w_hh.val().inner().transpose(), None);
        let mut carry = Tensor::<2>::zeros([n, hd], &dh.device());
        let (mut dgi, mut dgh) = (Vec::with_capacity(l), Vec::with_capacity(l));
        for t in (0..l).rev() {
            let g = dh.clone().narrow(0, t, 1).reshape([n, hd]) + carry;
            let rz = tape.rz[t].clone();
            let (r, z) = (rz.clone().narrow(1, 0, hd), rz.clone().narrow(1, hd, hd));
            let cand = tape.n[t].clone();
            // h' = n + z (h - n): through n (tanh), z (sigmoid) and the carried h.
            let dn_pre = g.clone()
                * z.clone().neg().add_scalar(1.0)
                * cand.clone().powi_scalar(2).neg().add_scalar(1.0);
            let dz = g.clone() * (tape.h_prev[t].clone() - cand);
            let dr = dn_pre.clone() * tape.ghn[t].clone();
            let drz_pre = Tensor::cat(vec![dr, dz], 1) * (rz.clone() * rz.neg().add_scalar(1.0));
            let dgh_t = Tensor::cat(vec![drz_pre.clone(), dn_pre.clone() * r], 1);
            carry = g * z + w_hh_t.times(&dgh_t);
            dgi.push(Tensor::cat(vec![drz_pre, dn_pre], 1));
            dgh.push(dgh_t);
        }
        dgi.reverse();
        dgh.reverse();
        let dgi = Tensor::cat(dgi, 0);
        let dgh = Tensor::cat(dgh, 0);
        let h_prev = Tensor::cat(tape.h_prev, 0);
        let sum_rows = |t: Tensor<2>| t.sum_dim(0);
        let da1 = times(&dgi, &self.gru.w_ih.val().inner().transpose(), None);
        let dpre1 = da1 * tape.a1.clone().greater_elem(0.0).float();
        vec![
            (self.fc1.weight.id, transpose_times(tape.x, dpre1.clone())),
            (self.fc1.bias.id, sum_rows(dpre1)),
            (self.gru.w_ih.id, transpose_times(tape.a1, dgi.clone())),
            (self.gru.b_ih.id, sum_rows(dgi)),
            (self.gru.w_hh.id, transpose_times(h_prev, dgh.clone())),
            (self.gru.b_hh.id, sum_rows(dgh)),
        ]
    }

    /// Q-values and the per-agent heads' outputs, both `[agents, R, A]`, from hidden
    /// states `[agents, R, H]`: `Q_i = fc2(h) + head_i(h)`.
    pub fn q_values(&self, h: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let local = rows_times(h.clone(), self.heads_w.val()) + self.heads_b.val();
        let shared = rows_times(h, self.fc2.weight.val().unsqueeze_dim(0))
            + self.fc2.bias.val().unsqueeze_dim(0);
        (shared + local.clone(), local)
    }

    /// Every agent's head on every agent's hidden state, `[agents k, agents j, R, A]`:
    /// `fc2(h_j) + head_k(h_j)`. This is what the public code gets from one forward pass
    /// per cyclic permutation of the agents' inputs: the hidden state does not depend on
    /// the slot an input is fed to (there is no agent id in the input), only the head does.
    pub fn cross_q(&self, h: Tensor<3>) -> Tensor<4> {
        let [k, r, hd] = h.dims();
        let a = self.actions();
        let shared = rows_times(h.clone(), self.fc2.weight.val().unsqueeze_dim(0))
            + self.fc2.bias.val().unsqueeze_dim(0);
        let heads = rows_times(h.reshape([1, k * r, hd]), self.heads_w.val()) + self.heads_b.val();
        heads.reshape([k, k, r, a]) + shared.unsqueeze_dim(0)
    }

    /// The ids of every parameter tensor with its rank.
    pub fn param_ids(&self) -> Vec<(ParamId, usize)> {
        let mut ids: Vec<(ParamId, usize)> = self
            .fc1
            .param_ids()
            .into_iter()
            .chain(self.gru.param_ids())
            .chain(self.fc2.param_ids())
            .map(|id| (id, 2))
            .collect();
        ids.extend([(self.heads_w.id, 3), (self.heads_b.id, 3)]);
        ids
    }
}

impl crate::learn::acting::Memory for RecurrentState {
    fn reset(&mut self, episode: usize) {
        RecurrentState::reset(self, episode);
    }

    fn retain(&mut self, keep: &[usize]) {
        let h = self.hidden;
        let mut values = Vec::with_capacity(self.agents * keep.len() * h);
        for a in 0..self.agents {
            for &e in keep {
                let at = (a * self.envs + e) * h;
                values.extend_from_slice(&self.values[at..at + h]);
            }
        }
        self.envs = keep.len();
        self.values = values;
    }

    fn restore_from(&mut self, before: &Self, from: usize) {
        let h = self.hidden;
        for a in 0..self.agents {
            let (start, end) = ((a * self.envs + from) * h, (a + 1) * self.envs * h);
            self.values[start..end].copy_from_slice(&before.values[start..end]);
        }
    }
}

/// The agents' GRU states in a set of parallel episodes, kept by the caller between
/// steps: `agents x envs x H` values, agent-major as the network's rows. Zero at an
/// episode's start; reset an episode's rows when it restarts.
#[derive(Clone, Debug, PartialEq)]
pub struct RecurrentState {
    agents: usize,
    envs: usize,
    hidden: usize,
    values: Vec<f32>,
}

impl RecurrentState {
    /// The zero state of `agents` agents in `envs` episodes, GRU width `hidden`.
    pub fn new(agents: usize, envs: usize, hidden: usize) -> Self {
        Self {
            agents,
            envs,
            hidden,
            values: vec![0.0; agents * envs * hidden],
        }
    }

    /// Number of parallel episodes.
    pub fn envs(&self) -> usize {
        self.envs
    }

    /// Zeroes the state of every agent in episode `env` (it starts again).
    pub fn reset(&mut self, env: usize) {
        for a in 0..self.agents {
            let at = (a * self.envs + env) * self.hidden;
            self.values[at..at + self.hidden].fill(0.0);
        }
    }

    /// Zeroes every episode's state.
    pub fn reset_all(&mut self) {
        self.values.fill(0.0);
    }

    /// The state as a `[agents * envs, H]` tensor.
    pub(crate) fn tensor(&self, device: &Device) -> Tensor<2> {
        Tensor::from_data(
            TensorData::new(self.values.clone(), [self.agents * self.envs, self.hidden]),
            device,
        )
    }

    /// Replaces the state by `h` (`[agents * envs, H]`).
    pub(crate) fn set(&mut self, h: Tensor<2>) {
        self.values = h
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 hidden state");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::acting::Memory;
    use rand::SeedableRng;

    #[test]
    fn memory_rows_follow_their_episodes() {
        // 2 agents, 3 episodes, width 1: value = 10 * agent + episode.
        let state = |envs: usize, v: Vec<f32>| RecurrentState {
            agents: 2,
            envs,
            hidden: 1,
            values: v,
        };
        let mut m = state(3, vec![0.0, 1.0, 2.0, 10.0, 11.0, 12.0]);
        let before = m.clone();
        m.values.iter_mut().for_each(|v| *v += 100.0);
        m.restore_from(&before, 1);
        assert_eq!(m.values, vec![100.0, 1.0, 2.0, 110.0, 11.0, 12.0]);
        m.retain(&[0, 2]);
        assert_eq!(m, state(2, vec![100.0, 2.0, 110.0, 12.0]));
        m.reset(1);
        assert_eq!(m.values, vec![100.0, 0.0, 110.0, 0.0]);
    }

    #[test]
    fn the_gru_cell_follows_pytorch_equations() {
        let dev = Device::flex();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (d, h) = (3, 2);
        let cell = GruCell::init(d, h, &mut rng, &dev);
        let vals = |p: &Param<Tensor<2>>| p.val().into_data().try_into_vec::<f32>().unwrap();
        let (wi, bi, wh, bh) = (
            vals(&cell.w_ih),
            vals(&cell.b_ih),
            vals(&cell.w_hh),
            vals(&cell.b_hh),
        );
        let x = [0.3f32, -0.7, 1.1];
        let h0 = [0.5f32, -0.2];
        let got = cell
            .forward(
                Tensor::from_data(TensorData::new(x.to_vec(), [1, d]), &dev),
                Tensor::from_data(TensorData::new(h0.to_vec(), [1, h]), &dev),
            )
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        // Gate g's column c: W[i][g * h + c].
        let gi = |g: usize, c: usize| {
            f64::from(bi[g * h + c])
                + (0..d)
                    .map(|i| f64::from(x[i] * wi[i * 3 * h + g * h + c]))
                    .sum::<f64>()
        };
        let gh = |g: usize, c: usize| {
            f64::from(bh[g * h + c])
                + (0..h)
                    .map(|i| f64::from(h0[i] * wh[i * 3 * h + g * h + c]))
                    .sum::<f64>()
        };
        for c in 0..h {
            let r = sig(gi(0, c) + gh(0, c));
            let z = sig(gi(1, c) + gh(1, c));
            let n = (gi(2, c) + r * gh(2, c)).tanh();
            let want = (1.0 - z) * n + z * f64::from(h0[c]);
            assert!((f64::from(got[c]) - want).abs() < 1e-6, "{got:?} vs {want}");
        }
    }

    #[test]
    fn the_hand_written_backward_pass_matches_autodiff() {
        let ad = Device::flex().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let (k, d, hd, a, l, n) = (2, 5, 6, 3, 7, 4);
        let agent = CdsAgent::init(k, d, hd, a, &mut rng, &ad);
        let vals =
            |len: usize, f: f32| -> Vec<f32> { (0..len).map(|i| ((i as f32) * f).sin()).collect() };
        let x = Tensor::<3>::from_data(TensorData::new(vals(l * n * d, 0.37), [l, n, d]), &ad);
        let w = Tensor::<3>::from_data(TensorData::new(vals(l * n * hd, 0.91), [l, n, hd]), &ad);
        // Loss sum(w * h): dL/dh = w.
        let grads = (agent.unroll(x.clone()) * w.clone()).sum().backward();
        let valid = agent.valid();
        let (_, tape) = valid.unroll_taped(x.inner());
        for (id, got) in valid.backward(tape, w.inner()) {
            let want = [
                &agent.fc1.weight,
                &agent.fc1.bias,
                &agent.gru.w_ih,
                &agent.gru.b_ih,
            ]
            .into_iter()
            .chain([&agent.gru.w_hh, &agent.gru.b_hh])
            .find(|p| p.id == id)
            .expect("a parameter of fc1 or the GRU")
            .val()
            .grad(&grads)
            .expect("autodiff gradient");
            let (got, want) = (
                got.into_data().try_into_vec::<f32>().unwrap(),
                want.into_data().try_into_vec::<f32>().unwrap(),
            );
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() < 1e-4 * (1.0 + w.abs()),
                    "{got:?} vs {want:?}"
                );
            }
        }
    }
}
