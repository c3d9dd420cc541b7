//! The per-agent Q-network: an MLP with dueling heads, as in the authors' code.
//!
//! `input -> hidden -> hidden` (ReLU), then a value head `hidden -> head -> 1` and an
//! advantage head `hidden -> head -> A`, combined as `Q = V + A - mean(A)`.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use serde::{Deserialize, Serialize};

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

/// Rows per block of [`QNet::forward`].
pub const BLOCK_ROWS: usize = 1024;

/// Dueling MLP Q-network of one agent.
#[derive(Module, Debug)]
pub struct QNet {
    fc1: Linear,
    fc2: Linear,
    value_hidden: Linear,
    value_out: Linear,
    adv_hidden: Linear,
    adv_out: Linear,
}

/// A linear layer initialised like PyTorch's default (`U(-1/sqrt(fan_in), 1/sqrt(fan_in))`
/// for weights and biases) from our own seeded RNG, so that initialisation is
/// deterministic per job whatever else runs in the process.
fn linear<R: Rng>(d_in: usize, d_out: usize, rng: &mut R, device: &Device) -> Linear {
    let bound = 1.0 / (d_in as f32).sqrt();
    let mut draw =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..bound)).collect() };
    let weight = TensorData::new(draw(d_in * d_out), [d_in, d_out]);
    let bias = TensorData::new(draw(d_out), [d_out]);
    Linear {
        weight: Param::from_data(weight, device),
        bias: Some(Param::from_data(bias, device)),
    }
}

impl QNet {
    /// A freshly initialised network for `input` features and `actions` actions.
    pub fn new<R: Rng>(
        cfg: &QNetConfig,
        input: usize,
        actions: usize,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let (h, g) = (cfg.hidden, cfg.head_hidden);
        Self {
            fc1: linear(input, h, rng, device),
            fc2: linear(h, h, rng, device),
            value_hidden: linear(h, g, rng, device),
            value_out: linear(g, 1, rng, device),
            adv_hidden: linear(h, g, rng, device),
            adv_out: linear(g, actions, rng, device),
        }
    }

    /// Q-values `[batch, actions]` for inputs `[batch, input]`. Large batches run in
    /// blocks of [`BLOCK_ROWS`] rows: a block's activations stay in the CPU cache, which
    /// makes the matrix products several times faster than on the whole batch at once.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let rows = x.dims()[0];
        if rows <= BLOCK_ROWS {
            return self.forward_block(x);
        }
        let blocks = (0..rows)
            .step_by(BLOCK_ROWS)
            .map(|start| {
                self.forward_block(x.clone().narrow(0, start, BLOCK_ROWS.min(rows - start)))
            })
            .collect();
        Tensor::cat(blocks, 0)
    }

    /// [`Self::forward`] on one block of rows.
    fn forward_block(&self, x: Tensor<2>) -> Tensor<2> {
        let h = relu(self.fc2.forward(relu(self.fc1.forward(x))));
        let value = self
            .value_out
            .forward(relu(self.value_hidden.forward(h.clone())));
        let adv = self.adv_out.forward(relu(self.adv_hidden.forward(h)));
        let centred = adv.clone() - adv.mean_dim(1);
        centred + value
    }

    /// Q-values (`n x A`, row-major) for `n` inputs of `input_dim` values.
    pub fn q_values(&self, inputs: &[f32], input_dim: usize) -> Vec<f32> {
        let n = inputs.len() / input_dim;
        let device = self.fc1.weight.val().device();
        let x = Tensor::<2>::from_data(TensorData::new(inputs.to_vec(), [n, input_dim]), &device);
        self.forward(x)
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 Q-values")
    }

    /// Greedy actions (the lowest index on ties) for `n` inputs.
    pub fn greedy(&self, inputs: &[f32], input_dim: usize) -> Vec<usize> {
        let q = self.q_values(inputs, input_dim);
        let a = q.len() / (inputs.len() / input_dim).max(1);
        q.chunks_exact(a.max(1))
            .map(|q| (1..q.len()).fold(0, |b, i| if q[i] > q[b] { i } else { b }))
            .collect()
    }

    /// Sum of squared weights and biases (the regulariser of paper Eq. 7).
    pub fn squared_norm(&self) -> Tensor<1> {
        let layers = [
            &self.fc1,
            &self.fc2,
            &self.value_hidden,
            &self.value_out,
            &self.adv_hidden,
            &self.adv_out,
        ];
        let mut total: Option<Tensor<1>> = None;
        for l in layers {
            let mut s = l.weight.val().powi_scalar(2).sum();
            if let Some(b) = &l.bias {
                s = s + b.val().powi_scalar(2).sum();
            }
            total = Some(match total {
                Some(t) => t + s,
                None => s,
            });
        }
        total.expect("six layers")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn squared_norm_is_the_sum_of_squared_parameters() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let net = QNet::new(
            &QNetConfig {
                hidden: 4,
                head_hidden: 3,
            },
            5,
            2,
            &mut rng,
            &Device::flex(),
        );
        let mut want = 0.0f64;
        for l in [
            &net.fc1,
            &net.fc2,
            &net.value_hidden,
            &net.value_out,
            &net.adv_hidden,
            &net.adv_out,
        ] {
            let mut vals = l.weight.val().into_data().try_into_vec::<f32>().unwrap();
            vals.extend(
                l.bias
                    .as_ref()
                    .unwrap()
                    .val()
                    .into_data()
                    .try_into_vec::<f32>()
                    .unwrap(),
            );
            want += vals
                .iter()
                .map(|&v| f64::from(v) * f64::from(v))
                .sum::<f64>();
        }
        let got = f64::from(net.squared_norm().into_scalar::<f32>());
        assert!((got - want).abs() < 1e-4 * want, "{got} vs {want}");
    }

    #[test]
    fn a_blocked_batch_gives_the_same_q_values_as_one_row() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let net = QNet::new(&QNetConfig::default(), 3, 4, &mut rng, &Device::flex());
        let rows = BLOCK_ROWS + 7;
        let inputs: Vec<f32> = (0..rows * 3)
            .map(|i| ((i * 37) % 11) as f32 / 11.0 - 0.5)
            .collect();
        let all = net.q_values(&inputs, 3);
        let one = net.q_values(&inputs[(rows - 1) * 3..], 3);
        for (a, b) in all[(rows - 1) * 4..].iter().zip(&one) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}
