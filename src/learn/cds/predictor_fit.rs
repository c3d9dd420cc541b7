//! The observation predictors' training step by hand on host rows: forward, the loss's
//! gradient, back-propagation, clipping and Adam for a minibatch, each operation the one
//! autodiff through the loss as tensor operations runs (the tests' `tensor_loss`), in its order (burn's
//! backward formulas, burn-flex's sequential sums, the kernels' products, [`Adam`]), so
//! the numbers are the same bit for bit, without a tensor operation, a graph node and an
//! allocation per step of the formula.

use super::predictor::{Predictor, Predictors};
use crate::learn::dq::optim::{clip_scale, Adam};
use crate::learn::linalg::{
    affine_values_of, column_sums, times_transposed_values, transpose_times_values, values,
};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// PyTorch's Adam epsilon, the reference's (burn's default is 1e-5).
const EPSILON: f32 = 1e-8;

/// Every transition's predictor inputs and targets, rows agent-major then time-major
/// (`agent * T * B + t * B + e`).
pub struct PredictorRows {
    /// `[m, input]`: `[h_{t-1}, o_t, one-hot a_t]`.
    pub features: Vec<f32>,
    /// `[m, obs]`: `o_{t+1}`.
    pub next_obs: Vec<f32>,
    /// `[m, agents]`: one-hot agent ids.
    pub ids: Vec<f32>,
}

/// Both predictors' parameters on the host: `p`'s then `q`'s, each layer's weight
/// `[in, out]` and bias, `l1`, `l2`, `out`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PredictorParams {
    params: Vec<Vec<f32>>,
    /// `q`'s id columns (the number of agents).
    agents: usize,
}

impl PredictorParams {
    /// The values of `nets`.
    pub fn new(nets: &Predictors) -> Self {
        let params = [&nets.no_id, &nets.with_id]
            .into_iter()
            .flat_map(|p| p.layers())
            .flat_map(|d| [values(&d.weight.val()), values(&d.bias.val())])
            .collect::<Vec<_>>();
        let d_in = |p: &Predictor| p.layers()[0].weight.val().dims()[0];
        let agents = d_in(&nets.with_id) - d_in(&nets.no_id);
        Self { params, agents }
    }

    /// `log p(o'|.)` and `log q(o'|., id)` of every row of `data`: `-sum_c (pred_c -
    /// o'_c)^2`, the squares summed in order (the tensor formulation's bits).
    pub fn log_liks(&self, data: &PredictorRows) -> [Vec<f32>; 2] {
        self.log_liks_of(data, data.ids.len() / self.agents)
    }

    /// [`Self::log_liks`] of rows taken out of `whole` rows, each the bits it has among
    /// them ([`affine_values_of`]).
    pub fn log_liks_of(&self, data: &PredictorRows, whole: usize) -> [Vec<f32>; 2] {
        let m = data.ids.len() / self.agents;
        let w = data.next_obs.len() / m.max(1);
        [0, 1].map(|net| {
            let id = (net == 1).then_some(&data.ids[..]);
            let rows = Rows { m, whole };
            let f = forward(
                &self.params[6 * net..6 * net + 6],
                &data.features,
                id,
                self.agents,
                rows,
            );
            f.pred
                .chunks_exact(w)
                .zip(data.next_obs.chunks_exact(w))
                .map(|(p, o)| {
                    -p.iter()
                        .zip(o)
                        .fold(0.0f32, |s, (p, o)| s + (p - o) * (p - o))
                })
                .collect()
        })
    }
}

/// The predictors in training: their parameters and Adam state.
#[derive(Clone, Serialize, Deserialize)]
pub struct HostPredictors {
    nets: PredictorParams,
    adam: Adam,
}

/// A forward pass's `m` rows, out of a product of `whole` rows ([`affine_values_of`]).
#[derive(Clone, Copy)]
struct Rows {
    m: usize,
    whole: usize,
}

/// One predictor's activations on a minibatch.
struct Forward<'a> {
    /// The input, with the ids beside it for `q`.
    in1: Cow<'a, [f32]>,
    a1: Vec<f32>,
    /// `q`'s second input, `a1` with the ids beside it (`p`'s is `a1`).
    a1_ids: Option<Vec<f32>>,
    a2: Vec<f32>,
    pred: Vec<f32>,
}

impl Forward<'_> {
    /// The second layer's input.
    fn in2(&self) -> &[f32] {
        self.a1_ids.as_deref().unwrap_or(&self.a1)
    }
}

impl HostPredictors {
    /// The values of `nets`, with a fresh optimiser.
    pub fn new(nets: &Predictors) -> Self {
        Self {
            nets: PredictorParams::new(nets),
            adam: Adam::default(),
        }
    }

    /// The current parameters.
    pub fn params(&self) -> &PredictorParams {
        &self.nets
    }

    /// One Adam step of both predictors on the transitions `rows` of `data` (`mask` 1 for
    /// the real ones; learning rate `lr`, each predictor's gradient clipped to norm
    /// `clip`); returns both losses.
    pub fn step(
        &mut self,
        data: &PredictorRows,
        mask: &[f32],
        rows: &[usize],
        lr: f64,
        clip: f32,
    ) -> [f32; 2] {
        let (r, k) = (rows.len(), self.nets.agents);
        let m = mask.len();
        let (x, next, ids, mask) = (
            pick(&data.features, data.features.len() / m, rows),
            pick(&data.next_obs, data.next_obs.len() / m, rows),
            pick(&data.ids, k, rows),
            pick(mask, 1, rows),
        );
        let n = mask.iter().fold(0.0f32, |s, &m| s + m).max(1.0);
        let mut losses = [0.0; 2];
        let mut grads = Vec::with_capacity(12);
        for net in [0, 1] {
            let id = (net == 1).then_some(&ids[..]);
            let p = &self.nets.params[6 * net..6 * net + 6];
            let f = forward(p, &x, id, k, Rows { m: r, whole: r });
            let (loss, d_pred) = loss_gradient(&f.pred, &next, &mask, n);
            losses[net] = loss;
            let mut g = backward(p, &f, d_pred, r);
            clip_norm(&mut g, clip);
            grads.extend(g);
        }
        self.adam.step(lr, EPSILON, &mut self.nets.params, &grads);
        losses
    }
}

/// The rows `rows` of `v` (rows of `w` values).
fn pick(v: &[f32], w: usize, rows: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * w);
    for &i in rows {
        out.extend_from_slice(&v[i * w..(i + 1) * w]);
    }
    out
}

/// Rows of `x` (`w` values) with the rows of `id` (`k` values) after each: burn's
/// `cat([x, id], 1)`.
fn with_ids(x: &[f32], w: usize, id: &[f32], k: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.len() / w * (w + k));
    for (x, id) in x.chunks_exact(w).zip(id.chunks_exact(k)) {
        out.extend_from_slice(x);
        out.extend_from_slice(id);
    }
    out
}

/// A predictor's forward pass on `rows` rows `x`, the id columns `id` beside its input
/// and its first hidden layer for `q` (the reference's `predict_net.py`).
fn forward<'a>(
    p: &[Vec<f32>],
    x: &'a [f32],
    id: Option<&[f32]>,
    k: usize,
    Rows { m, whole }: Rows,
) -> Forward<'a> {
    let in1 = match id {
        Some(id) => Cow::Owned(with_ids(x, x.len() / m.max(1), id, k)),
        None => Cow::Borrowed(x),
    };
    let layer = |x: &[f32], w: &[f32], b: &[f32], relu| affine_values_of(x, m, whole, w, b, relu);
    let a1 = layer(&in1, &p[0], &p[1], true);
    let a1_ids = id.map(|id| with_ids(&a1, p[1].len(), id, k));
    let a2 = layer(a1_ids.as_deref().unwrap_or(&a1), &p[2], &p[3], true);
    let pred = layer(&a2, &p[4], &p[5], false);
    Forward {
        in1,
        a1,
        a1_ids,
        a2,
        pred,
    }
}

/// The reference's predictor loss `sum_r m_r sum_c (pred - o')^2 / n` and its gradient
/// in `pred`, as autodiff through the tensor form forms both: per row the squares
/// summed in order, `1 / n` then the mask, and the two terms of `err * err`'s derivative
/// added.
fn loss_gradient(pred: &[f32], next: &[f32], mask: &[f32], n: f32) -> (f32, Vec<f32>) {
    let w = pred.len() / mask.len();
    let g = 1.0 / n;
    let mut sum = 0.0f32;
    let mut d = vec![0.0; pred.len()];
    for (r, &m) in mask.iter().enumerate() {
        let gm = g * m;
        let mut sq = 0.0f32;
        for c in r * w..(r + 1) * w {
            let err = pred[c] - next[c];
            sq += err * err;
            d[c] = gm * err + gm * err;
        }
        sum += sq * m;
    }
    (sum / n, d)
}

/// The gradients of a predictor's six parameters from the loss gradient `d_pred` of its
/// prediction: through each layer the bias's column sums, the weight's `in^T d`, and the
/// input's `d W^T` masked by the ReLU (the id columns' dropped).
fn backward(p: &[Vec<f32>], f: &Forward, d_pred: Vec<f32>, rows: usize) -> Vec<Vec<f32>> {
    let h = p[1].len();
    let d_a2 = times_transposed_values(&d_pred, rows, &p[4], h);
    let d_z2 = relu_backward(&f.a2, d_a2);
    let d_in2 = times_transposed_values(&d_z2, rows, &p[2], p[2].len() / h);
    let mut d_a1 = Vec::with_capacity(rows * h);
    for row in d_in2.chunks_exact(p[2].len() / h) {
        d_a1.extend_from_slice(&row[..h]);
    }
    let d_z1 = relu_backward(&f.a1, d_a1);
    let layer = |x: &[f32], d: &[f32], n: usize| {
        let a = x.len() / rows;
        [transpose_times_values(x, rows, a, d, n), column_sums(d, n)]
    };
    let [w1, b1] = layer(&f.in1, &d_z1, h);
    let [w2, b2] = layer(f.in2(), &d_z2, h);
    let [w3, b3] = layer(&f.a2, &d_pred, p[5].len());
    vec![w1, b1, w2, b2, w3, b3]
}

/// burn-flex's `relu_backward`: the gradient where the layer's output is positive or NaN
/// (not at most zero).
fn relu_backward(out: &[f32], mut grad: Vec<f32>) -> Vec<f32> {
    for (g, &o) in grad.iter_mut().zip(out) {
        *g = if o <= 0.0 { 0.0 } else { *g };
    }
    grad
}

/// Rescales the gradients `g` together to an L2 norm of at most `max_norm`, as
/// `torch.nn.utils.clip_grad_norm_`: each tensor's squares summed in order, the tensors'
/// sums added in order, then [`clip_scale`].
fn clip_norm(g: &mut [Vec<f32>], max_norm: f32) {
    let squared = g
        .iter()
        .map(|t| t.iter().fold(0.0f32, |s, v| s + v * v))
        .reduce(|a, b| a + b)
        .unwrap_or(0.0);
    let scale = clip_scale(squared, max_norm);
    for v in g.iter_mut().flatten() {
        *v *= scale;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::learn::cds::learner::clip_grad_norm;
    use crate::learn::linalg::gather_rows;
    use burn::module::{Module, ParamId};
    use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
    use burn::tensor::activation::relu;
    use burn::tensor::{Device, Int, Tensor, TensorData};
    use rand::{Rng, SeedableRng};

    /// A predictor's prediction as tensor operations (autodiff's graph): `x` `[R, input]`
    /// and, for `q`, the one-hot ids `[R, agents]` beside its input and its first layer.
    fn tensor_forward(p: &Predictor, x: Tensor<2>, id: Option<Tensor<2>>) -> Tensor<2> {
        let with_id = |t: Tensor<2>| match &id {
            Some(id) => Tensor::cat(vec![t, id.clone()], 1),
            None => t,
        };
        let [l1, l2, out] = p.layers();
        let h = relu(l1.forward(with_id(x)));
        out.forward(relu(l2.forward(with_id(h))))
    }

    /// `log p(o'|.) = -sum_d (pred_d - o'_d)^2` per row as tensor operations.
    pub(crate) fn tensor_log_lik(
        p: &Predictor,
        x: Tensor<2>,
        next: Tensor<2>,
        id: Option<Tensor<2>>,
    ) -> Tensor<1> {
        let rows = x.dims()[0];
        let err = tensor_forward(p, x, id) - next;
        err.powi_scalar(2).sum_dim(1).reshape([rows]).neg()
    }

    /// The reference's predictor loss as tensor operations: the summed squared error of
    /// each row, averaged over the rows with `mask = 1`.
    fn tensor_loss(
        p: &Predictor,
        x: Tensor<2>,
        next: Tensor<2>,
        id: Option<Tensor<2>>,
        mask: Tensor<1>,
    ) -> Tensor<1> {
        let n = mask.clone().sum().clamp_min(1.0);
        (tensor_log_lik(p, x, next, id).neg() * mask).sum() / n
    }

    fn ids_of(p: &Predictor) -> Vec<(ParamId, usize)> {
        p.layers()
            .iter()
            .flat_map(|d| d.param_ids())
            .map(|id| (id, 2))
            .collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Random rows for `agents` agents: features of `64 + obs + 13` values, next
    /// observations, ids, and a mask with every fifth row padding.
    fn rows(m: usize, agents: usize, obs: usize, rng: &mut impl Rng) -> (PredictorRows, Vec<f32>) {
        let mut v =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (features, next_obs) = (v(m * (64 + obs + 13)), v(m * obs));
        let ids = (0..m)
            .flat_map(|r| (0..agents).map(move |a| f32::from(u8::from(r % agents == a))))
            .collect();
        let mask = (0..m).map(|r| f32::from(u8::from(r % 5 != 3))).collect();
        (
            PredictorRows {
                features,
                next_obs,
                ids,
            },
            mask,
        )
    }

    /// 4vs8's and 2vs2's shapes (GRU 64, observations 64 or 24, 13 actions, width 128,
    /// minibatches of 256 and a last smaller one), and one small enough for burn's own
    /// products in every layer (minibatches of 1 to 3 rows): agents, observations, width,
    /// rows, minibatch.
    const SHAPES: [(usize, usize, usize, usize, usize); 3] = [
        (4, 64, 128, 600, 256),
        (2, 24, 128, 300, 256),
        (2, 2, 3, 7, 3),
    ];

    #[test]
    fn log_likelihoods_give_the_tensor_operations_bits() {
        let dev = Device::flex();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for (agents, obs, width, m, _) in SHAPES {
            let nets = Predictors::init(agents, obs, 13, 64, width, &mut rng, &dev);
            let (data, _) = rows(m, agents, obs, &mut rng);
            let t = |v: &[f32], w: usize| {
                Tensor::<2>::from_data(TensorData::new(v.to_vec(), [v.len() / w, w]), &dev)
            };
            let (x, next, ids) = (
                t(&data.features, 64 + obs + 13),
                t(&data.next_obs, obs),
                t(&data.ids, agents),
            );
            let want = [
                values(&tensor_log_lik(&nets.no_id, x.clone(), next.clone(), None)),
                values(&tensor_log_lik(&nets.with_id, x, next, Some(ids))),
            ];
            let got = PredictorParams::new(&nets).log_liks(&data);
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(bits(g), bits(w), "{obs} x {width}");
            }
            // The real rows only, and two rows alone (a product `gemm` would not pack on
            // its own): each row keeps its bits among all `m`.
            let real = (0..m).filter(|r| r % 5 != 3).collect::<Vec<_>>();
            for keep in [real, vec![1, m - 1]] {
                let pick = |v: &[f32], w: usize| gather_rows(v, w, &keep);
                let sub = PredictorRows {
                    features: pick(&data.features, 64 + obs + 13),
                    next_obs: pick(&data.next_obs, obs),
                    ids: pick(&data.ids, agents),
                };
                let got = PredictorParams::new(&nets).log_liks_of(&sub, m);
                for (g, w) in got.iter().zip(&want) {
                    assert_eq!(bits(g), bits(&pick(w, 1)), "{obs} x {width}, {keep:?}");
                }
            }
        }
    }

    #[test]
    fn steps_give_autodiffs_bits() {
        let ad = Device::flex().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (agents, obs, width, m, batch) in SHAPES {
            let input = 64 + obs + 13;
            let mut nets = Predictors::init(agents, obs, 13, 64, width, &mut rng, &ad);
            let mut host = HostPredictors::new(&nets.valid());
            let (data, mask) = rows(m, agents, obs, &mut rng);
            let t = |v: &[f32], w: usize| {
                Tensor::<2>::from_data(TensorData::new(v.to_vec(), [v.len() / w, w]), &ad)
            };
            let (tf, tn, ti) = (
                t(&data.features, input),
                t(&data.next_obs, obs),
                t(&data.ids, agents),
            );
            let tm = Tensor::<1>::from_data(TensorData::new(mask.clone(), [m]), &ad);
            let mut optim: ModuleOptimizer = AdamConfig::new().with_epsilon(1e-8).init();
            let order: Vec<usize> = (0..m).rev().collect();
            for chunk in order.chunks(batch).chain(order.chunks(batch.div_ceil(2))) {
                let idx: Vec<i64> = chunk.iter().map(|&i| i as i64).collect();
                let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [chunk.len()]), &ad);
                let pick = |x: &Tensor<2>| x.clone().select(0, idx.clone());
                let mk = tm.clone().select(0, idx.clone());
                let l_no = tensor_loss(&nets.no_id, pick(&tf), pick(&tn), None, mk.clone());
                let l_id = tensor_loss(&nets.with_id, pick(&tf), pick(&tn), Some(pick(&ti)), mk);
                let want = [values(&l_no)[0], values(&l_id)[0]];
                let mut grads = GradientsParams::from_grads((l_no + l_id).backward(), &nets);
                clip_grad_norm(&mut grads, &ids_of(&nets.no_id), 0.5);
                clip_grad_norm(&mut grads, &ids_of(&nets.with_id), 0.5);
                nets = optim.step(3e-2, nets, grads);
                let got = host.step(&data, &mask, chunk, 3e-2, 0.5);
                let what = format!("{obs} x {width}, {} rows", chunk.len());
                assert_eq!(
                    got.map(f32::to_bits),
                    want.map(f32::to_bits),
                    "losses, {what}"
                );
                let now = PredictorParams::new(&nets.valid());
                assert!(
                    host.params()
                        .params
                        .iter()
                        .zip(&now.params)
                        .all(|(h, w)| bits(h) == bits(w)),
                    "parameters, {what}"
                );
            }
        }
    }
}
