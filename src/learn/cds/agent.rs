//! The CDS agent network, shared by every agent: `fc1 -> ReLU -> GRU -> fc2`, plus one
//! linear head per agent, `Q_i = fc2(h) + head_i(h)` (the reference's `rnn_agent.py`). Its
//! input is an agent's observation and the one-hot encoding of its previous action.
//!
//! Rows of a step are agent-major (`agent * envs + env`), so the per-agent heads are one
//! batched product over a leading agent dimension, like the DQN family's stacked
//! networks.
//!
//! The GRU ([`super::gru`]) is written by hand rather than taken from `burn::nn::gru`:
//! acting runs one step at a time from a hidden state the caller keeps per episode, and
//! the training unroll runs without autodiff, keeps what its backward pass needs
//! ([`UnrollTape`]), and [`CdsAgent::backward`] back-propagates through time by hand.
//! In training the heads run by hand too ([`CdsAgent::q_values_rows`],
//! [`CdsAgent::heads_backward`]), so autodiff starts at the Q-values. Tests check the
//! hand-written gradients against autodiff through the tensor formulation.

use super::dense::{uniform, Dense, Init};
use super::gru::{live_slots, GruCell, GruTape};
use crate::learn::linalg::{
    affine_values, affine_values_of, column_sums, gather_rows, rows_times, scatter_rows,
    times_transposed_values, transpose_times_values, values,
};
use burn::module::{Module, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

/// Agent `i`'s `len` values of per-agent rows `v`.
fn agent_rows(v: &[f32], i: usize, len: usize) -> &[f32] {
    &v[i * len..(i + 1) * len]
}

/// Host values as a tensor of `shape` on `dev`.
fn tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], dev: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), dev)
}

/// An unroll's hidden states and what [`CdsAgent::backward`] needs of it: the inputs,
/// `fc1`'s activations (host rows) and the GRU's tape.
pub struct UnrollTape {
    x: Vec<f32>,
    a1: Vec<f32>,
    gru: GruTape,
}

impl UnrollTape {
    /// The hidden state after every step, `[L, N, H]`.
    pub fn hidden_states(&self) -> &[f32] {
        self.gru.hidden_states()
    }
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
    /// does: `inputs` is `[L, N, input]` values (steps, then rows); returns the hidden
    /// state after every step, `[L, N, H]`. With `lens` (one per row), a row stops after
    /// that many steps: the hidden states of its padding are zero, not computed.
    pub fn unroll(
        &self,
        inputs: &[f32],
        steps: usize,
        rows: usize,
        lens: Option<&[usize]>,
    ) -> Vec<f32> {
        let tape = self.unroll_with(inputs.to_vec(), steps, rows, false, lens);
        tape.gru.into_hidden_states()
    }

    /// [`Self::unroll`] with its tape. `fc1` and the GRU's input product run once over all
    /// steps; only the recurrence runs step by step ([`GruCell::unroll`]). All on host
    /// rows, through the products [`Dense::forward`] takes (the same bits).
    pub fn unroll_taped(
        &self,
        inputs: Vec<f32>,
        steps: usize,
        rows: usize,
        lens: Option<&[usize]>,
    ) -> UnrollTape {
        self.unroll_with(inputs, steps, rows, true, lens)
    }

    /// The unroll, its GRU tape whole with `taped`; `fc1` and the input product only on
    /// the rows `lens` keeps (zero on the others), each row the bits of the whole product.
    fn unroll_with(
        &self,
        x: Vec<f32>,
        steps: usize,
        rows: usize,
        taped: bool,
        lens: Option<&[usize]>,
    ) -> UnrollTape {
        let all = steps * rows;
        assert_eq!(x.len(), all * self.input_dim(), "inputs are [L, N, input]");
        let (w1, b1) = (values(&self.fc1.weight.val()), values(&self.fc1.bias.val()));
        let live = live_slots(lens, 0..steps, rows);
        let (a1, gi) = if live.len() == all {
            let a1 = affine_values(&x, all, &w1, &b1, true);
            let gi = self.gru.input_product_values(&a1, all);
            (a1, gi)
        } else {
            let (d, hd, m) = (self.input_dim(), self.hidden(), live.len());
            let a1 = affine_values_of(&gather_rows(&x, d, &live), m, all, &w1, &b1, true);
            let gi = self.gru.input_product_values_of(&a1, m, all);
            (
                scatter_rows(&a1, hd, &live, all),
                scatter_rows(&gi, 3 * hd, &live, all),
            )
        };
        let h0 = vec![0.0; rows * self.hidden()];
        let gru = self.gru.unroll(&gi, &h0, steps, rows, taped, lens);
        UnrollTape { x, a1, gru }
    }

    /// Back-propagation through time of a taped unroll: the gradients of `fc1` and the GRU
    /// (ids with `[.., ..]` tensors) given the loss gradient `dh` (`[L, N, H]` values) of
    /// every step's hidden state.
    pub fn backward(&self, tape: &UnrollTape, dh: &[f32]) -> Vec<(ParamId, Tensor<2>)> {
        let (d, hd) = (self.input_dim(), self.hidden());
        let all = tape.a1.len() / hd;
        let gru = self.gru.backward(&tape.gru, &tape.a1, dh);
        // ReLU's gradient as burn's `grad * (a1 > 0).float()`.
        let dpre1: Vec<f32> = gru
            .input
            .iter()
            .zip(&tape.a1)
            .map(|(&g, &a)| g * f32::from(u8::from(a > 0.0)))
            .collect();
        let dev = self.fc1.weight.val().device();
        let dw = transpose_times_values(&tape.x, all, d, &dpre1, hd);
        let mut grads = vec![
            (self.fc1.weight.id, tensor(dw, [d, hd], &dev)),
            (
                self.fc1.bias.id,
                tensor(column_sums(&dpre1, hd), [1, hd], &dev),
            ),
        ];
        grads.extend(gru.params);
        grads
    }

    /// Q-values and the per-agent heads' outputs, both `[agents, R, A]`, from hidden
    /// states `[agents, R, H]`: `Q_i = fc2(h) + head_i(h)`.
    pub fn q_values(&self, h: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let local = rows_times(h.clone(), self.heads_w.val()) + self.heads_b.val();
        let shared = rows_times(h, self.fc2.weight.val().unsqueeze_dim(0))
            + self.fc2.bias.val().unsqueeze_dim(0);
        (shared + local.clone(), local)
    }

    /// [`Self::q_values`] on host rows, the same bits: the Q-values and the heads'
    /// outputs (both `[agents, R, A]` values) of hidden states `h` (`[agents, R, H]`).
    pub fn q_values_rows(&self, h: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (k, hd) = (self.agents(), self.hidden());
        let rows = h.len() / (k * hd);
        let (w, b) = (values(&self.heads_w.val()), values(&self.heads_b.val()));
        let (w2, b2) = (values(&self.fc2.weight.val()), values(&self.fc2.bias.val()));
        let a = b2.len();
        let (mut q, mut local) = (Vec::with_capacity(k * rows * a), Vec::new());
        for (i, h_i) in h.chunks_exact(rows * hd).enumerate() {
            let head = (&w[i * hd * a..(i + 1) * hd * a], &b[i * a..(i + 1) * a]);
            let local_i = affine_values(h_i, rows, head.0, head.1, false);
            let shared = affine_values(h_i, rows, &w2, &b2, false);
            q.extend(shared.iter().zip(&local_i).map(|(s, l)| s + l));
            local.extend(local_i);
        }
        (q, local)
    }

    /// Back-propagation through [`Self::q_values_rows`] of hidden states `h`, given the
    /// loss gradients of the Q-values (`dq`) and of the heads' outputs other than through
    /// the Q-values (`dlocal`), both `[agents, R, A]`: registers the gradients of `fc2`
    /// and the heads in `grads` and returns that of `h`. Each sum is the one autodiff
    /// through [`Self::q_values`] takes: per agent the products' bits, the agents' terms of
    /// `fc2` added in agent order from zero, its bias summed over agents, then rows.
    pub fn heads_backward(
        &self,
        h: &[f32],
        dq: &[f32],
        dlocal: &[f32],
        grads: &mut GradientsParams,
    ) -> Vec<f32> {
        let (k, hd, a) = (self.agents(), self.hidden(), self.actions());
        let rows = h.len() / (k * hd);
        let (w, w2) = (values(&self.heads_w.val()), values(&self.fc2.weight.val()));
        let (mut dh, mut dw, mut db) = (Vec::with_capacity(h.len()), Vec::new(), Vec::new());
        let (mut dw2, mut dq_sum) = (vec![0.0f32; hd * a], vec![0.0f32; rows * a]);
        for i in 0..k {
            let (h_i, dq_i) = (agent_rows(h, i, rows * hd), agent_rows(dq, i, rows * a));
            let dl_i: Vec<f32> = (dq_i.iter().zip(agent_rows(dlocal, i, rows * a)))
                .map(|(q, l)| q + l)
                .collect();
            let via_fc2 = times_transposed_values(dq_i, rows, &w2, hd);
            let via_head =
                times_transposed_values(&dl_i, rows, &w[i * hd * a..(i + 1) * hd * a], hd);
            dh.extend(via_fc2.iter().zip(&via_head).map(|(f, h)| f + h));
            dw.extend(transpose_times_values(h_i, rows, hd, &dl_i, a));
            db.extend(column_sums(&dl_i, a));
            let fc2_i = transpose_times_values(h_i, rows, hd, dq_i, a);
            dw2.iter_mut().zip(&fc2_i).for_each(|(s, v)| *s += v);
            dq_sum.iter_mut().zip(dq_i).for_each(|(s, v)| *s += v);
        }
        let dev = self.heads_w.val().device();
        grads.register(self.heads_w.id, tensor(dw, [k, hd, a], &dev));
        grads.register(self.heads_b.id, tensor(db, [k, 1, a], &dev));
        grads.register(self.fc2.weight.id, tensor(dw2, [hd, a], &dev));
        grads.register(
            self.fc2.bias.id,
            tensor(column_sums(&dq_sum, a), [1, a], &dev),
        );
        dh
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
    fn the_heads_by_hand_give_autodiffs_bits() {
        let ad = Device::flex().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let vals =
            |len: usize, f: f32| -> Vec<f32> { (0..len).map(|i| ((i as f32) * f).sin()).collect() };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Per agent the 4vs8 and 2vs2 rows (87 steps of 8 episodes), and heads small
        // enough for burn's own products.
        for (k, hd, a, rows) in [(4, 64, 12, 696), (2, 64, 12, 696), (3, 5, 4, 7)] {
            let agent = CdsAgent::init(k, 10, hd, a, &mut rng, &ad);
            let h = vals(k * rows * hd, 0.37);
            let (wq, wl) = (vals(k * rows * a, 0.91), vals(k * rows * a, 0.53));
            // Loss sum(wq * Q) + sum(wl * local): the Q-values' gradient is wq, the heads'
            // outputs' wl besides.
            let h_t = tensor(h.clone(), [k, rows, hd], &ad).require_grad();
            let (q, local) = agent.q_values(h_t.clone());
            let loss = (q.clone() * tensor(wq.clone(), [k, rows, a], &ad)).sum()
                + (local.clone() * tensor(wl.clone(), [k, rows, a], &ad)).sum();
            let grads = loss.backward();
            let valid = agent.valid();
            let (q_rows, local_rows) = valid.q_values_rows(&h);
            assert_eq!(
                bits(&q_rows),
                bits(&values(&q.inner())),
                "Q {k} x {rows} x {hd}"
            );
            assert_eq!(bits(&local_rows), bits(&values(&local.inner())), "heads");
            let mut by_hand = GradientsParams::new();
            let dh = valid.heads_backward(&h, &wq, &wl, &mut by_hand);
            let want = |t: Tensor<3>| values(&t.grad(&grads).expect("autodiff gradient"));
            assert_eq!(bits(&dh), bits(&want(h_t)), "dh {k} x {rows} x {hd}");
            for p in [&agent.heads_w, &agent.heads_b] {
                let got = values(&by_hand.get::<3>(p.id).expect("a head gradient"));
                assert_eq!(bits(&got), bits(&want(p.val())), "heads {k} x {rows}");
            }
            for p in [&agent.fc2.weight, &agent.fc2.bias] {
                let got = values(&by_hand.get::<2>(p.id).expect("an fc2 gradient"));
                let want = values(&p.val().grad(&grads).expect("autodiff gradient"));
                assert_eq!(bits(&got), bits(&want), "fc2 {k} x {rows}");
            }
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
        // Loss sum(w * h): dL/dh = w, through the cell as tensor operations.
        let [l, n, d] = x.dims();
        let a1 = relu(agent.fc1.forward(x.clone().reshape([l * n, d])));
        let h = crate::learn::cds::gru::tests::tensor_unroll(&agent.gru, a1, l);
        let grads = (h * w.clone()).sum().backward();
        let valid = agent.valid();
        let tape = valid.unroll_taped(values(&x.inner()), l, n, None);
        for (id, got) in valid.backward(&tape, &values(&w.inner())) {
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
