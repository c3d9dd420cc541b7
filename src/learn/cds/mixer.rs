//! QMIX (Rashid et al. 2018) as the reference's `qmix.py` configures it: a monotone
//! mixing network whose weights are produced from the global state by hypernetworks.
//!
//! `Q_tot = elu(q W1(s) + b1(s)) . wf(s) + V(s)`, `W1 = |hyper_w1(s)|` (`agents x embed`),
//! `wf = |hyper_wf(s)|` (`embed`), two-layer hypernetworks `s -> hyper -> ..` (ReLU),
//! `b1` linear in `s`, `V(s)` a two-layer MLP `s -> embed -> 1`. The absolute values make
//! `Q_tot` non-decreasing in every agent's Q.
//!
//! The update runs [`QMixer::forward_rows`] and [`QMixer::backward_rows`] on host rows,
//! each operation the one burn's tensor formulation (the tests' `tensor_forward`) or its
//! autodiff runs, in its order.

use super::dense::{Dense, Init};
use burn::module::{Module, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::Device;
use rand::Rng;

/// What [`QMixer::backward_rows`] needs of a forward pass on host rows: the agents'
/// Q-values and every layer's activations.
pub struct MixerTape {
    qs: Vec<f32>,
    a_w1: Vec<f32>,
    w1_pre: Vec<f32>,
    pre: Vec<f32>,
    hidden: Vec<f32>,
    a_wf: Vec<f32>,
    wf_pre: Vec<f32>,
    a_v: Vec<f32>,
}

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

    /// The tensor formulation's bits (the tests' `tensor_forward`): `Q_tot` (`R` values) of the
    /// agents' Q-values `qs` (`R x agents`) in states `states` (`R x state_dim`), and the
    /// activations [`Self::backward_rows`] needs. `tracked`: the products as autodiff
    /// runs them (the online mixer's; see [`Dense::forward_rows`]).
    pub fn forward_rows(&self, qs: &[f32], states: &[f32], tracked: bool) -> (Vec<f32>, MixerTape) {
        let rows = states.len() / self.w1_hidden.weight.dims()[0];
        let k = qs.len() / rows;
        let layer = |d: &Dense, x: &[f32], relu: bool| d.forward_rows(x, rows, relu, tracked);
        let a_w1 = layer(&self.w1_hidden, states, true);
        let w1_pre = layer(&self.w1_out, &a_w1, false);
        let e = w1_pre.len() / (rows * k);
        let b1 = layer(&self.b1, states, false);
        // `sum_dim(1)` of `q w1` over the agents, from zero; then `+ b1`.
        let mut pre = vec![0.0f32; rows * e];
        for (r, out) in pre.chunks_exact_mut(e).enumerate() {
            for i in 0..k {
                let (q, w1) = (qs[r * k + i], &w1_pre[(r * k + i) * e..(r * k + i + 1) * e]);
                out.iter_mut().zip(w1).for_each(|(o, w)| *o += q * w.abs());
            }
        }
        pre.iter_mut().zip(&b1).for_each(|(p, b)| *p += b);
        // elu as burn writes it: `(exp(x) - 1) * alpha` where `x <= 0`.
        let hidden: Vec<f32> = pre
            .iter()
            .map(|&x| if x <= 0.0 { (x.exp() - 1.0) * 1.0 } else { x })
            .collect();
        let a_wf = layer(&self.wf_hidden, states, true);
        let wf_pre = layer(&self.wf_out, &a_wf, false);
        let a_v = layer(&self.v_hidden, states, true);
        let v = layer(&self.v_out, &a_v, false);
        let q_tot = (hidden.chunks_exact(e).zip(wf_pre.chunks_exact(e)).zip(&v))
            .map(|((h, wf), v)| h.iter().zip(wf).map(|(h, w)| h * w.abs()).sum::<f32>() + v)
            .collect();
        let tape = MixerTape {
            qs: qs.to_vec(),
            a_w1,
            w1_pre,
            pre,
            hidden,
            a_wf,
            wf_pre,
            a_v,
        };
        (q_tot, tape)
    }

    /// Back-propagation through [`Self::forward_rows`] (tracked) in states `states`,
    /// given the loss gradient `g` of `Q_tot`: registers every parameter's gradient in
    /// `grads` and returns that of `qs` (`R x agents`). Each operation is the one
    /// autodiff through the tensor formulation runs (burn-autodiff's backward formulas,
    /// burn-flex's sequential sums), so the bits are the same.
    pub fn backward_rows(
        &self,
        t: &MixerTape,
        states: &[f32],
        g: &[f32],
        grads: &mut GradientsParams,
    ) -> Vec<f32> {
        let rows = g.len();
        let (k, e) = (t.qs.len() / rows, t.pre.len() / rows);
        let sign = |x: f32| {
            if x.is_nan() || x == 0.0 {
                0.0
            } else {
                1.0f32.copysign(x)
            }
        };
        // `Q_tot = sum_dim(hidden wf, 1) + V`: both terms get `g`; a size-one sum, then
        // times ones, spreads it over the embedding.
        let dp: Vec<f32> = g
            .iter()
            .map(|&g| 1.0 * std::iter::once(g).sum::<f32>())
            .collect();
        hypernet_backward([&self.v_hidden, &self.v_out], &t.a_v, g, states, grads);
        let spread = |i: usize| dp[i / e];
        let d_wf: Vec<f32> = (0..rows * e)
            .map(|i| spread(i) * t.hidden[i] * sign(t.wf_pre[i]))
            .collect();
        hypernet_backward(
            [&self.wf_hidden, &self.wf_out],
            &t.a_wf,
            &d_wf,
            states,
            grads,
        );
        // elu: the kept branch's gradient where `x > 0`, the exponential's elsewhere.
        let d_pre: Vec<f32> = (0..rows * e)
            .map(|i| {
                let (x, dh) = (t.pre[i], spread(i) * t.wf_pre[i].abs());
                let (mask, kept) = (x <= 0.0, if x <= 0.0 { 0.0 } else { dh });
                // `0 exp(x)` is 0 but where `exp(x)` overflows (or `x` is NaN).
                let exp = if mask || x.is_nan() || x > 88.0 {
                    x.exp()
                } else {
                    1.0
                };
                kept + (if mask { dh } else { 0.0 }) * 1.0 * exp
            })
            .collect();
        self.b1.backward_rows(states, &d_pre, rows, false, grads);
        // `sum_dim(1)` over the agents of `q w1`: each agent's product gets `d_pre`.
        let d_prod: Vec<f32> = d_pre.iter().map(|&d| 1.0 * (0.0 + d)).collect();
        let mut d_qs = vec![0.0f32; rows * k];
        let mut d_w1 = vec![0.0f32; rows * k * e];
        for r in 0..rows {
            let dp = &d_prod[r * e..(r + 1) * e];
            for i in 0..k {
                let at = (r * k + i) * e;
                let w1 = &t.w1_pre[at..at + e];
                d_qs[r * k + i] = dp.iter().zip(w1).map(|(d, w)| d * w.abs()).sum::<f32>();
                let q = t.qs[r * k + i];
                for j in 0..e {
                    d_w1[at + j] = dp[j] * q * sign(w1[j]);
                }
            }
        }
        hypernet_backward(
            [&self.w1_hidden, &self.w1_out],
            &t.a_w1,
            &d_w1,
            states,
            grads,
        );
        d_qs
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

/// Back-propagation through a two-layer network of the states, `[hidden, out]` with a
/// ReLU between (a hypernetwork or `V(s)`), given its hidden activations `a` and the
/// loss gradient `d` of its output: registers both layers' gradients in `grads` (the
/// states need none).
fn hypernet_backward(
    [hidden, out]: [&Dense; 2],
    a: &[f32],
    d: &[f32],
    states: &[f32],
    grads: &mut GradientsParams,
) {
    let rows = states.len() / hidden.weight.dims()[0];
    let d_a = out
        .backward_rows(a, d, rows, true, grads)
        .expect("an input gradient");
    // ReLU's gradient as burn-flex's: kept where the output is positive or NaN.
    let d_pre: Vec<f32> = (a.iter().zip(d_a))
        .map(|(&o, g)| if o.is_nan() || o > 0.0 { g } else { 0.0 })
        .collect();
    hidden.backward_rows(states, &d_pre, rows, false, grads);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::linalg::values;
    use burn::tensor::activation::{elu, relu};
    use burn::tensor::{Tensor, TensorData};
    use rand::SeedableRng;

    /// The mixer as burn tensor operations (the formulation whose bits
    /// [`QMixer::forward_rows`] gives, and a graph for autodiff): `Q_tot` `[R]` of the
    /// agents' Q-values `qs` `[R, agents]` in states `[R, state_dim]`.
    fn tensor_forward(m: &QMixer, qs: Tensor<2>, states: Tensor<2>) -> Tensor<1> {
        let [rows, agents] = qs.dims();
        let w1 = m
            .w1_out
            .forward(relu(m.w1_hidden.forward(states.clone())))
            .abs();
        let embed = w1.dims()[1] / agents;
        let mixed = (qs.reshape([rows, agents, 1]) * w1.reshape([rows, agents, embed]))
            .sum_dim(1)
            .reshape([rows, embed]);
        let hidden = elu(mixed + m.b1.forward(states.clone()), 1.0);
        let wf = m
            .wf_out
            .forward(relu(m.wf_hidden.forward(states.clone())))
            .abs();
        let v = m.v_out.forward(relu(m.v_hidden.forward(states)));
        ((hidden * wf).sum_dim(1) + v).reshape([rows])
    }

    #[test]
    fn the_mixer_by_hand_gives_autodiffs_bits() {
        let ad = Device::flex().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let vals = |len: usize, f: f32, scale: f32| -> Vec<f32> {
            (0..len).map(|i| ((i as f32) * f).sin() * scale).collect()
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // The 4vs8 and 2vs2 batches (8 episodes x 86 steps; 4vs8's first hypernetwork
        // output is cut into two blocks of rows), three blocks, and one small enough for
        // burn's own products.
        for (k, sd, rows) in [(4, 64, 688), (2, 24, 688), (4, 64, 1100), (3, 5, 7)] {
            let mixer = QMixer::init(k, sd, 32, 64, &mut rng, &ad);
            let (qs, states) = (vals(rows * k, 0.71, 3.0), vals(rows * sd, 0.37, 1.0));
            let g = vals(rows, 0.53, 1.0);
            let qs_t = Tensor::<2>::from_data(TensorData::new(qs.clone(), [rows, k]), &ad);
            let qs_t = qs_t.require_grad();
            let s_t = Tensor::<2>::from_data(TensorData::new(states.clone(), [rows, sd]), &ad);
            let q_tot = tensor_forward(&mixer, qs_t.clone(), s_t.clone());
            let g_t = Tensor::<1>::from_data(TensorData::new(g.clone(), [rows]), &ad);
            let grads = (q_tot.clone() * g_t).sum().backward();
            let valid = mixer.valid();
            let (got, tape) = valid.forward_rows(&qs, &states, true);
            assert_eq!(bits(&got), bits(&values(&q_tot)), "Q_tot {k} x {rows}");
            let untracked = tensor_forward(&valid, qs_t.clone().inner(), s_t.inner());
            let got = valid.forward_rows(&qs, &states, false).0;
            assert_eq!(
                bits(&got),
                bits(&values(&untracked)),
                "untracked {k} x {rows}"
            );
            let mut by_hand = GradientsParams::new();
            let d_qs = valid.backward_rows(&tape, &states, &g, &mut by_hand);
            let want = values(&qs_t.grad(&grads).expect("autodiff gradient"));
            assert_eq!(bits(&d_qs), bits(&want), "dQ {k} x {rows}");
            let layers = |m: &QMixer| {
                [
                    &m.w1_hidden,
                    &m.w1_out,
                    &m.wf_hidden,
                    &m.wf_out,
                    &m.b1,
                    &m.v_hidden,
                    &m.v_out,
                ]
                .map(|d| [d.weight.clone(), d.bias.clone()])
            };
            for p in layers(&mixer).into_iter().flatten() {
                let got = values(&by_hand.get::<2>(p.id).expect("a gradient by hand"));
                let want = values(&p.val().grad(&grads).expect("autodiff gradient"));
                assert_eq!(bits(&got), bits(&want), "{:?} {k} x {rows}", p.dims());
            }
        }
    }
}
