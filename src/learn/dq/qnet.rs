//! The learning agents' Q-networks: one dueling MLP per agent, as in the authors' code,
//! stored *stacked* so that every layer of every agent is one batched matrix product.
//!
//! Per agent: `input -> hidden -> hidden` (ReLU), then a value head `hidden -> head -> 1`
//! and an advantage head `hidden -> head -> A`, combined as `Q = V + A - mean(A)`. Each
//! parameter tensor has a leading agent dimension, so agent `k`'s network is slice `k` of
//! every tensor; agents share no parameters. Stacking halves the number of tensor
//! operations (and their overhead) for two agents compared with one network each.

use crate::learn::kernels::{self, padded, Epilogue, LANES};
use crate::learn::linalg::{self, rows_times};
use burn::module::{Module, Param, ParamId};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::ops::Range;

/// Layer sizes of [`QNet`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QNetConfig {
    /// Width of the two shared hidden layers.
    pub hidden: usize,
    /// Width of the hidden layer of each dueling head.
    pub head_hidden: usize,
}

impl Default for QNetConfig {
    fn default() -> Self {
        Self {
            hidden: 64,
            head_hidden: 32,
        }
    }
}

/// One linear layer of every agent: `y[k] = x[k] W[k] + b[k]`.
#[derive(Module, Debug)]
pub struct StackedLinear {
    /// `[agents, d_in, d_out]`.
    weight: Param<Tensor<3>>,
    /// `[agents, 1, d_out]`.
    bias: Param<Tensor<3>>,
}

impl StackedLinear {
    /// `[agents, rows, d_in]` -> `[agents, rows, d_out]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        rows_times(x, self.weight.val()) + self.bias.val()
    }
}

/// Dueling MLP Q-networks of `agents` agents, stacked (see the module docs).
///
/// The two heads run as one layer each: `heads` holds the value head's hidden layer
/// (columns `..head`) beside the advantage head's (columns `head..`), and `out` maps them
/// to `[V, A_1 .. A_A]` through a block-diagonal weight (value rows to column 0,
/// advantage rows to the others). The off-diagonal blocks are masked out of the forward
/// pass, so they get no gradient and stay zero: the function and its parameters are those
/// of two separate heads, in fewer tensor operations. The dueling combination
/// `Q = V + A - mean(A)` is linear in `[V, A]`, so it is folded into `out` too (see
/// [`QNet::forward`]).
#[derive(Module, Debug)]
pub struct QNet {
    fc1: StackedLinear,
    fc2: StackedLinear,
    heads: StackedLinear,
    out: StackedLinear,
}

impl QNetConfig {
    /// Fresh networks for `agents` agents with `input` features and `actions` actions.
    ///
    /// Every weight and bias of the six layers (trunk, value head, advantage head) is drawn
    /// like PyTorch's default, `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`, from our own seeded
    /// RNG (deterministic per job whatever else runs in the process), agent after agent
    /// and layer after layer, so agent `k`'s initial network does not depend on how many
    /// agents follow it.
    pub fn init<R: Rng>(
        &self,
        agents: usize,
        input: usize,
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> QNet {
        let (h, g, a) = (self.hidden, self.head_hidden, actions);
        let mut draw = |d_in: usize, n: usize| -> Vec<f32> {
            let bound = 1.0 / (d_in as f32).sqrt();
            (0..n).map(|_| rng.random_range(-bound..bound)).collect()
        };
        // Per layer: the agents' weights and biases, agent-major.
        let mut w: [Vec<f32>; 4] = Default::default();
        let mut b: [Vec<f32>; 4] = Default::default();
        for _ in 0..agents {
            for (l, d_in, d_out) in [(0, input, h), (1, h, h)] {
                w[l].extend(draw(d_in, d_in * d_out));
                b[l].extend(draw(d_in, d_out));
            }
            let (value_w, value_b) = (draw(h, h * g), draw(h, g));
            let (value_out_w, value_out_b) = (draw(g, g), draw(g, 1));
            let (adv_w, adv_b) = (draw(h, h * g), draw(h, g));
            let (adv_out_w, adv_out_b) = (draw(g, g * a), draw(g, a));
            for i in 0..h {
                w[2].extend_from_slice(&value_w[i * g..(i + 1) * g]);
                w[2].extend_from_slice(&adv_w[i * g..(i + 1) * g]);
            }
            b[2].extend(value_b.into_iter().chain(adv_b));
            let mut out = vec![0.0f32; 2 * g * (1 + a)];
            for j in 0..g {
                out[j * (1 + a)] = value_out_w[j];
                out[(g + j) * (1 + a) + 1..(g + j + 1) * (1 + a)]
                    .copy_from_slice(&adv_out_w[j * a..(j + 1) * a]);
            }
            w[3].extend(out);
            b[3].extend(value_out_b.into_iter().chain(adv_out_b));
        }
        let shapes = [(input, h), (h, h), (h, 2 * g), (2 * g, 1 + a)];
        let mut layers = shapes
            .iter()
            .zip(w.into_iter().zip(b))
            .map(|(&(d_in, d_out), (w, b))| StackedLinear {
                weight: Param::from_data(TensorData::new(w, [agents, d_in, d_out]), device),
                bias: Param::from_data(TensorData::new(b, [agents, 1, d_out]), device),
            });
        let mut next = || layers.next().expect("four layers");
        QNet {
            fc1: next(),
            fc2: next(),
            heads: next(),
            out: next(),
        }
    }

    /// Networks of this shape loaded from a burnpack `file` written by
    /// [`Module::save_file`] (a job checkpoint or a learned expert).
    pub fn load(
        &self,
        file: &std::path::Path,
        agents: usize,
        input: usize,
        actions: usize,
    ) -> Result<QNet, String> {
        // The initial values are overwritten by the file's: any seed does.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let shape = self.init(agents, input, actions, &mut rng, &Device::flex());
        shape
            .try_load_file(file)
            .map_err(|e| format!("{}: cannot load the networks: {e}", file.display()))
    }
}

impl QNet {
    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.fc1.weight.dims()[0]
    }

    /// Network input size.
    pub fn input_dim(&self) -> usize {
        self.fc1.weight.dims()[1]
    }

    /// The same networks with their parameter ids numbered in layer order (burn draws
    /// ids at random, and saves them), so that saving equal weights writes equal bytes.
    pub fn with_stable_ids(self) -> Self {
        let renumber = |l: StackedLinear, i: u64| StackedLinear {
            weight: Param::initialized(ParamId::from(2 * i), l.weight.val()),
            bias: Param::initialized(ParamId::from(2 * i + 1), l.bias.val()),
        };
        QNet {
            fc1: renumber(self.fc1, 0),
            fc2: renumber(self.fc2, 1),
            heads: renumber(self.heads, 2),
            out: renumber(self.out, 3),
        }
    }

    fn layers(&self) -> [&StackedLinear; 4] {
        [&self.fc1, &self.fc2, &self.heads, &self.out]
    }

    /// Number of actions.
    fn actions(&self) -> usize {
        self.out.weight.dims()[2] - 1
    }

    /// The output layer's effective weight `[agents, 2 head, A]` and bias
    /// `[agents, 1, A]`: `(W * M) C` and `b C`, where the mask `M` keeps the value rows of
    /// column 0 and the advantage rows of the others, and `C` (`(1 + A) x A`) is the
    /// dueling combination: `C[0][j] = 1`, `C[1 + i][j] = [i = j] - 1 / A`.
    fn dueling_out(&self) -> (Tensor<3>, Tensor<3>) {
        let (mask, combine) = self.dueling_matrices();
        let weight = (self.out.weight.val() * mask).matmul(combine.clone());
        (weight, self.out.bias.val().matmul(combine))
    }

    /// The mask `M` (`[1, 2 head, 1 + A]`) and the combination `C` (`[1, 1 + A, A]`) of
    /// [`QNet::dueling_out`].
    fn dueling_matrices(&self) -> (Tensor<3>, Tensor<3>) {
        let [_, rows, cols] = self.out.weight.dims();
        let (g, a) = (rows / 2, cols - 1);
        let device = self.out.weight.device();
        let mask: Vec<f32> = (0..rows * cols)
            .map(|i| f32::from(u8::from((i / cols < g) == (i % cols == 0))))
            .collect();
        let combine: Vec<f32> = (0..cols * a)
            .map(|i| match (i / a, i % a) {
                (0, _) => 1.0,
                (r, j) => f32::from(u8::from(r - 1 == j)) - 1.0 / a as f32,
            })
            .collect();
        let mask = Tensor::<3>::from_data(TensorData::new(mask, [1, rows, cols]), &device);
        let combine = Tensor::<3>::from_data(TensorData::new(combine, [1, cols, a]), &device);
        (mask, combine)
    }

    /// Ids of the parameters whose first operation in [`QNet::forward`] is not the first
    /// of the graph: every one but the input layer's weight and the output layer's weight
    /// and bias (see `add_l2` in [`super::learner`]).
    pub fn deep_param_ids(&self) -> Vec<ParamId> {
        vec![
            self.fc1.bias.id,
            self.fc2.weight.id,
            self.fc2.bias.id,
            self.heads.weight.id,
            self.heads.bias.id,
        ]
    }

    /// Ids of all parameter tensors (each `[agents, ..]`).
    pub fn param_ids(&self) -> Vec<ParamId> {
        self.layers()
            .iter()
            .flat_map(|l| [l.weight.id, l.bias.id])
            .collect()
    }

    /// Q-values `[agents, rows, actions]` for inputs `[agents, rows, input]`:
    /// `Q = V + A - mean(A)` with the combination folded into the output layer.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let (weight, bias) = self.dueling_out();
        let h = relu(self.fc2.forward(relu(self.fc1.forward(x))));
        let z = relu(self.heads.forward(h));
        rows_times(z, weight) + bias
    }

    /// The layers as host matrices (see [`HostNet`]), the output layer folded
    /// (`QNet::dueling_out`).
    pub fn host_net(&self) -> HostNet {
        let folded = self.dueling_out();
        let k = self.agents();
        let layer = |w: Tensor<3>, b: Tensor<3>| {
            let [_, d_in, d_out] = w.dims();
            let p = padded(d_out);
            let (w, b) = (linalg::values(&w), linalg::values(&b));
            let mut hw = vec![0.0; k * d_in * p];
            let mut hb = vec![0.0; k * p];
            for (row, dst) in w.chunks_exact(d_out).zip(hw.chunks_exact_mut(p)) {
                dst[..d_out].copy_from_slice(row);
            }
            for (row, dst) in b.chunks_exact(d_out).zip(hb.chunks_exact_mut(p)) {
                dst[..d_out].copy_from_slice(row);
            }
            HostLayer {
                d_in,
                d_out,
                w: hw,
                b: hb,
            }
        };
        let [fc1, fc2, heads, _] = self.layers();
        HostNet {
            agents: k,
            layers: [
                layer(fc1.weight.val(), fc1.bias.val()),
                layer(fc2.weight.val(), fc2.bias.val()),
                layer(heads.weight.val(), heads.bias.val()),
                layer(folded.0.clone(), folded.1.clone()),
            ],
        }
    }

    /// The gradient with respect to the output layer's weight and bias, given `grads`,
    /// the gradient with respect to the folded ones (agent-major, as
    /// [`HostNet::backward`] gives it): through the fold as burn's autodiff takes it,
    /// `dW = (dW' C^T) * M` and `db = db' C^T` (see `QNet::dueling_out`).
    pub fn unfold_gradient(&self, grads: (Vec<f32>, Vec<f32>)) -> (Vec<f32>, Vec<f32>) {
        let (mask, combine) = self.dueling_matrices();
        let [k, rows, cols] = self.out.weight.dims();
        let device = self.out.weight.device();
        let gw = Tensor::<3>::from_data(TensorData::new(grads.0, [k, rows, cols - 1]), &device);
        let gb = Tensor::<3>::from_data(TensorData::new(grads.1, [k, 1, cols - 1]), &device);
        let back = combine.transpose();
        (
            linalg::values(&(gw.matmul(back.clone()) * mask)),
            linalg::values(&gb.matmul(back)),
        )
    }

    /// Every parameter tensor's values (agent-major), in [`QNet::param_ids`]' order.
    pub fn param_values(&self) -> Vec<Vec<f32>> {
        self.layers()
            .iter()
            .flat_map(|l| {
                [
                    linalg::values(&l.weight.val()),
                    linalg::values(&l.bias.val()),
                ]
            })
            .collect()
    }

    /// These networks with the parameter values `values` ([`QNet::param_values`]'
    /// layout), the parameter ids kept.
    pub fn with_values(&self, values: &[Vec<f32>]) -> QNet {
        let param = |p: &Param<Tensor<3>>, v: &[f32]| {
            let t = p.val();
            let (dims, device) = (t.dims(), t.device());
            Param::initialized(
                p.id,
                Tensor::from_data(TensorData::new(v.to_vec(), dims), &device),
            )
        };
        let layer = |l: &StackedLinear, i: usize| StackedLinear {
            weight: param(&l.weight, &values[2 * i]),
            bias: param(&l.bias, &values[2 * i + 1]),
        };
        QNet {
            fc1: layer(&self.fc1, 0),
            fc2: layer(&self.fc2, 1),
            heads: layer(&self.heads, 2),
            out: layer(&self.out, 3),
        }
    }

    /// Every parameter tensor's shape, in [`QNet::param_ids`]' order.
    pub fn param_dims(&self) -> Vec<[usize; 3]> {
        self.layers()
            .iter()
            .flat_map(|l| [l.weight.dims(), l.bias.dims()])
            .collect()
    }

    /// Q-values for `n` inputs per agent, agent-major: `inputs` is `agents x n x input`
    /// and the result `agents x n x actions`, both row-major.
    pub fn q_values(&self, inputs: &[f32]) -> Vec<f32> {
        let (k, d) = (self.agents(), self.input_dim());
        let n = inputs.len() / (k * d);
        let device = self.fc1.weight.val().device();
        let x = Tensor::<3>::from_data(TensorData::new(inputs.to_vec(), [k, n, d]), &device);
        self.forward(x)
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 Q-values")
    }

    /// Every layer's weight and bias (each `[agents, ..]`), input layer first: what the
    /// burn reference of the regulariser of Eq. 7 sums over (in the learner's tests).
    #[cfg(test)]
    pub(crate) fn layer_params(&self) -> Vec<(Tensor<3>, Tensor<3>)> {
        self.layers()
            .iter()
            .map(|l| (l.weight.val(), l.bias.val()))
            .collect()
    }
}

/// One layer of every agent as host matrices: weight `agents x d_in x p` and bias
/// `agents x p`, the columns padded with zeros to `p = padded(d_out)`.
#[derive(Clone, Debug)]
struct HostLayer {
    d_in: usize,
    d_out: usize,
    w: Vec<f32>,
    b: Vec<f32>,
}

impl HostLayer {
    /// Padded width of the output.
    fn p(&self) -> usize {
        padded(self.d_out)
    }

    /// Agent `k`'s weight and bias.
    fn of(&self, k: usize) -> (&[f32], &[f32]) {
        let (wl, p) = (self.d_in * self.p(), self.p());
        (&self.w[k * wl..(k + 1) * wl], &self.b[k * p..(k + 1) * p])
    }

    /// Agent `k`'s weight transposed, `d_out x padded(d_in)`: the right operand of the
    /// input gradient `dY W^T`.
    fn transposed(&self, k: usize) -> Vec<f32> {
        let (w, _) = self.of(k);
        let (p, q) = (self.p(), padded(self.d_in));
        let mut t = vec![0.0; self.d_out * q];
        for i in 0..self.d_in {
            for j in 0..self.d_out {
                t[j * q + i] = w[i * p + j];
            }
        }
        t
    }
}

/// [`QNet`]'s layers (trunk, heads, output with the dueling combination folded in) as
/// host matrices, run by the kernels of [`crate::learn::kernels`]: the same numbers, bit
/// for bit, as burn's forward pass and its autodiff backward (the learner's tests), in a
/// fraction of the time (no per-operation allocation, rows without a gradient skipped).
#[derive(Clone, Debug)]
pub struct HostNet {
    agents: usize,
    layers: [HostLayer; 4],
}

/// What [`HostNet::forward_into`] keeps for the backward pass: per agent, the outputs of the
/// three hidden layers (row stride their padded width) and the Q-values (row stride
/// `padded(actions)`), and the Q-values compacted, agent-major `agents x rows x actions`.
/// Every buffer is reused by the next pass.
#[derive(Default)]
pub struct Passes {
    rows: usize,
    hidden: [Vec<Vec<f32>>; 3],
    q: Vec<Vec<f32>>,
    values: Vec<f32>,
    /// [`HostNet::q_values_of`]'s picked input rows per agent.
    picked: Vec<Vec<f32>>,
    /// [`HostNet::q_values_of`]'s values spread back to every row.
    spread: Vec<f32>,
}

impl Passes {
    /// The Q-values of the last pass, agent-major `agents x rows x actions`.
    pub fn q_values(&self) -> &[f32] {
        &self.values
    }
}

impl HostNet {
    /// The forward pass over `rows` rows per agent (`inputs[k]` is agent `k`'s
    /// `rows x input` matrix) into `passes`, whose buffers are reused (an update's
    /// activations are megabytes: fresh ones would be zeroed pages at every update).
    pub fn forward_into(&self, inputs: &[Vec<f32>], rows: usize, passes: &mut Passes) {
        assert_eq!(inputs.len(), self.agents, "one input matrix per agent");
        passes.rows = rows;
        let k = self.agents;
        for buffers in passes.hidden.iter_mut().chain([&mut passes.q]) {
            buffers.resize_with(k, Vec::new);
        }
        for (k, x) in inputs.iter().enumerate().take(k) {
            for l in 0..4 {
                let layer = &self.layers[l];
                let (w, b) = layer.of(k);
                let p = layer.p();
                let (below, above) = passes.hidden.split_at_mut(l.min(3));
                let (input, stride): (&[f32], usize) = match l {
                    0 => (x, layer.d_in),
                    _ => (&below[l - 1][k], self.layers[l - 1].p()),
                };
                let out = if l < 3 {
                    &mut above[0][k]
                } else {
                    &mut passes.q[k]
                };
                // Every element is written by the kernel: only a longer batch grows it.
                out.resize(rows * p, 0.0);
                let epi = if l < 3 {
                    Epilogue::BiasRelu(b)
                } else {
                    Epilogue::Bias(b)
                };
                kernels::linear(input, stride, rows, layer.d_in, w, p, epi, out);
            }
        }
        let a = self.layers[3].d_out;
        let pa = padded(a);
        // Room for the last row's spill, then cut (each call zeroes the slack only, a
        // longer batch its new rows too).
        passes.values.resize(k * rows * a + LANES, 0.0);
        for (agent, q) in passes.q.iter().take(k).enumerate() {
            let out = &mut passes.values[agent * rows * a..];
            kernels::compact_rows(&q[..rows * pa], a, out);
        }
        passes.values.truncate(k * rows * a);
    }

    /// The Q-values (agent-major `agents x rows x actions`) of the rows in `keep` (sorted)
    /// only, zero on the others: each row's values are those of [`HostNet::forward_into`].
    pub fn q_values_of<'p>(
        &self,
        inputs: &[Vec<f32>],
        rows: usize,
        keep: &[usize],
        passes: &'p mut Passes,
    ) -> &'p [f32] {
        let (d, a) = (self.layers[0].d_in, self.layers[3].d_out);
        // Rows are independent in every layer: with most rows kept, all of them run and
        // the others are zeroed, which spares copying the inputs twice.
        if keep.len() * 4 >= rows * 3 {
            debug_assert!(
                keep.windows(2).all(|w| w[0] < w[1]) && keep.last().is_none_or(|&r| r < rows),
                "q_values_of: keep must be increasing rows"
            );
            self.forward_into(inputs, rows, passes);
            let mut kept = keep.iter().peekable();
            for r in 0..rows {
                if kept.next_if_eq(&&r).is_none() {
                    for k in 0..self.agents {
                        passes.values[(k * rows + r) * a..(k * rows + r + 1) * a].fill(0.0);
                    }
                }
            }
            return &passes.values;
        }
        let mut picked = std::mem::take(&mut passes.picked);
        picked.resize_with(self.agents, Vec::new);
        for (x, rows) in inputs.iter().zip(picked.iter_mut()) {
            rows.clear();
            for &r in keep {
                rows.extend_from_slice(&x[r * d..(r + 1) * d]);
            }
        }
        self.forward_into(&picked, keep.len(), passes);
        passes.picked = picked;
        let (q, out) = (&passes.values, &mut passes.spread);
        out.clear();
        out.resize(self.agents * rows * a, 0.0);
        for k in 0..self.agents {
            for (i, &r) in keep.iter().enumerate() {
                let src = (k * keep.len() + i) * a;
                out[(k * rows + r) * a..(k * rows + r + 1) * a].copy_from_slice(&q[src..src + a]);
            }
        }
        out
    }

    /// The gradients of the loss with respect to every layer's weight and bias (agent-major
    /// `agents x d_in x d_out` and `agents x d_out`, the output layer's with respect to
    /// the folded weight and bias), given `dq`, its gradient with respect to the Q-values
    /// (`agents x rows x actions`), and the forward pass `passes` on `inputs`. Rows whose
    /// `dq` is zero add nothing to any gradient: when they are a quarter of the rows or
    /// more they are left out of the products. `scratch` holds the two gradient buffers
    /// between updates.
    ///
    /// The rows run [`BACKWARD_PART`] at a time through every layer, so that a part's
    /// gradients stay in the cache from the product that makes them to the weight
    /// gradient and bias sums that take them, rather than a layer at a time, which
    /// streamed the batch's gradient and activation matrices through the cache twice
    /// each. Rows are independent in the input gradients, and the weight gradients and
    /// bias sums take their rows in order, so the sums are those of a layer at a time.
    /// Kept in one piece for that reason: every layer's step runs inside the one loop
    /// over parts.
    pub fn backward<'a>(
        &self,
        inputs: &'a [Vec<f32>],
        passes: &'a Passes,
        dq: &[f32],
        scratch: &mut [Vec<f32>; 2],
    ) -> [(Vec<f32>, Vec<f32>); 4] {
        let (rows, a) = (passes.rows, self.layers[3].d_out);
        let mut grads: [(Vec<f32>, Vec<f32>); 4] = Default::default();
        for k in 0..self.agents {
            let dq = &dq[k * rows * a..(k + 1) * rows * a];
            let mut active: Vec<usize> = (0..rows)
                .filter(|&r| dq[r * a..(r + 1) * a].iter().any(|&g| g != 0.0))
                .collect();
            // Compacting the rows with a gradient pays when many have none (a transition
            // batch's next states); rows without one add nothing either way.
            let compact = active.len() < rows * 3 / 4;
            if !compact {
                active = (0..rows).collect();
            }
            let blocks = kernels::row_blocks(&active);
            // The active rows of a `rows x width` matrix (borrowed when all are).
            let rows_of = |m: &'a [f32], width: usize| -> Cow<'a, [f32]> {
                if compact {
                    let mut out = Vec::with_capacity(active.len() * width);
                    for &r in &active {
                        out.extend_from_slice(&m[r * width..(r + 1) * width]);
                    }
                    Cow::Owned(out)
                } else {
                    Cow::Borrowed(&m[..rows * width])
                }
            };
            let mut layers: Vec<LayerGradient> = self
                .layers
                .iter()
                .enumerate()
                .map(|(l, layer)| {
                    let (below, width) = match l {
                        0 => (rows_of(&inputs[k], layer.d_in), layer.d_in),
                        _ => (
                            rows_of(&passes.hidden[l - 1][k], self.layers[l - 1].p()),
                            self.layers[l - 1].p(),
                        ),
                    };
                    let wt = if l > 0 {
                        layer.transposed(k)
                    } else {
                        Vec::new()
                    };
                    // burn's forward cuts a product whose weight gradient gemm would block
                    // by cache size into 512-row parts (`linalg::rows_times`); autodiff then
                    // adds the parts' gradients from the last part to the first.
                    let order: Cow<'_, [Range<usize>]> =
                        if linalg::cache_blocked(layer.d_in, layer.d_out, rows) {
                            Cow::Owned(blocks.iter().rev().cloned().collect())
                        } else {
                            Cow::Borrowed(&blocks)
                        };
                    LayerGradient {
                        below,
                        width,
                        wt,
                        weight: kernels::WeightGradient::new(layer.d_in, layer.p(), &order),
                        bias: vec![0.0; layer.p()],
                    }
                })
                .collect();
            let widest = self.layers.iter().map(HostLayer::p).fold(0, usize::max);
            let [mut d, mut dx] = std::mem::take(scratch);
            // Every element used is written first: the values and the padding's zeros.
            d.resize(BACKWARD_PART * widest, 0.0);
            dx.resize(BACKWARD_PART * widest, 0.0);
            let pa = padded(a);
            for part in kernels::row_parts(&blocks, BACKWARD_PART) {
                let n = part.len();
                kernels::pad_rows(
                    dq,
                    a,
                    active[part.clone()].iter().copied(),
                    &mut d[..n * pa],
                );
                for (l, g) in layers.iter_mut().enumerate().rev() {
                    let (layer, width) = (&self.layers[l], g.width);
                    let p = layer.p();
                    let below = &g.below[part.start * width..part.end * width];
                    if l > 0 {
                        // The input gradient through the ReLU of the layer below (first: its
                        // mask brings `below` into the L1 cache for the weight gradient).
                        let epi = Epilogue::ReluMask(below);
                        let out = &mut dx[..n * width];
                        kernels::linear(&d, p, n, layer.d_out, &g.wt, width, epi, out);
                    }
                    g.weight.add(below, width, &d[..n * p], part.clone());
                    kernels::add_column_sums(&d, p, n, &mut g.bias);
                    if l > 0 {
                        std::mem::swap(&mut d, &mut dx);
                    }
                }
            }
            for (l, g) in layers.into_iter().enumerate() {
                let layer = &self.layers[l];
                for row in g.weight.finish().chunks_exact(layer.p()) {
                    grads[l].0.extend_from_slice(&row[..layer.d_out]);
                }
                grads[l].1.extend_from_slice(&g.bias[..layer.d_out]);
            }
            *scratch = [d, dx];
        }
        grads
    }
}

/// One layer's share of [`HostNet::backward`] for one agent.
struct LayerGradient<'a> {
    /// The layer's input on the rows with a gradient, row stride `width`.
    below: Cow<'a, [f32]>,
    width: usize,
    /// The layer's weight transposed, for its input gradient (empty for the first layer).
    wt: Vec<f32>,
    /// The weight gradient and the bias gradient's sums, added to part by part.
    weight: kernels::WeightGradient,
    bias: Vec<f32>,
}

/// Rows per part of [`HostNet::backward`]: a part's gradient rows (64-wide: 16 KB), the
/// activations they meet and the weights are read from the L1 and L2 caches, not from
/// L3 (32 and 48 rows measured slower, up to 192 the same).
const BACKWARD_PART: usize = 64;

impl crate::learn::acting::QValues for QNet {
    type Memory = ();

    fn memory(&self, _: usize) {}

    fn q_values(&self, inputs: &[f32], _: &mut ()) -> Vec<f32> {
        QNet::q_values(self, inputs)
    }

    fn n_actions(&self) -> usize {
        self.actions()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn net(agents: usize, seed: u64) -> QNet {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let cfg = QNetConfig {
            hidden: 4,
            head_hidden: 3,
        };
        cfg.init(agents, 5, 2, &mut rng, &Device::flex())
    }

    fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    #[test]
    fn the_folded_output_layer_is_the_dueling_combination_of_two_heads() {
        // Recompute Q = V + A - mean(A) by hand from the layers' parameters.
        let net = net(1, 5);
        let x: Vec<f32> = (0..5).map(|i| (i as f32 * 0.7).sin()).collect();
        let dense = |x: &[f32], l: &StackedLinear, relu: bool| -> Vec<f32> {
            let (w, b) = (host(l.weight.val()), host(l.bias.val()));
            (0..b.len())
                .map(|o| {
                    let v = b[o]
                        + x.iter()
                            .enumerate()
                            .map(|(i, xi)| xi * w[i * b.len() + o])
                            .sum::<f32>();
                    if relu {
                        v.max(0.0)
                    } else {
                        v
                    }
                })
                .collect()
        };
        let z = dense(
            &dense(&dense(&x, &net.fc1, true), &net.fc2, true),
            &net.heads,
            true,
        );
        let out = dense(&z, &net.out, false);
        let adv = &out[1..];
        let mean = adv.iter().sum::<f32>() / adv.len() as f32;
        let q = net.q_values(&x);
        for (qa, a) in q.iter().zip(adv) {
            assert!((qa - (out[0] + a - mean)).abs() < 1e-5, "{q:?} vs {out:?}");
        }
    }

    #[test]
    fn the_off_diagonal_output_blocks_get_no_gradient() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let device = Device::flex().autodiff();
        let net = QNetConfig::default().init(2, 5, 4, &mut rng, &device);
        let x = Tensor::<3>::from_data(
            TensorData::new(
                (0..2 * 7 * 5).map(|i| (i as f32).cos()).collect::<Vec<_>>(),
                [2, 7, 5],
            ),
            &device,
        );
        let grads = net.forward(x).powi_scalar(2).sum().backward();
        let g = net
            .out
            .weight
            .val()
            .grad(&grads)
            .expect("out weight gradient");
        let g = host(g);
        let [_, rows, cols] = net.out.weight.dims();
        let mut nonzero = 0;
        for (i, v) in g.iter().enumerate() {
            let (r, c) = ((i / cols) % rows, i % cols);
            if (r < rows / 2) != (c == 0) {
                assert_eq!(*v, 0.0, "off-diagonal gradient at row {r}, column {c}");
            } else {
                nonzero += usize::from(*v != 0.0);
            }
        }
        assert!(nonzero > 0, "the diagonal blocks learn");
    }

    #[test]
    fn each_agent_is_its_own_network() {
        // Agent 0 of a two-agent stack is the one-agent network drawn first from the same
        // seed, and its Q-values do not depend on agent 1's inputs.
        let (one, two) = (net(1, 3), net(2, 3));
        let x: Vec<f32> = (0..3 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        let y: Vec<f32> = (0..3 * 5).map(|i| (i as f32 * 0.91).cos()).collect();
        let alone = one.q_values(&x);
        let stacked = two.q_values(&[x.clone(), y].concat());
        assert_eq!(alone, stacked[..alone.len()]);
        let other = two.q_values(&[x, vec![0.0; 15]].concat());
        assert_eq!(stacked[..alone.len()], other[..alone.len()]);
        assert_ne!(stacked[alone.len()..], other[alone.len()..]);
    }
}
