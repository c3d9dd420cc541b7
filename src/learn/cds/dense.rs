//! Dense layers with parameters drawn from our own seeded RNG (deterministic per job,
//! whatever else runs in the process), as PyTorch initialises the reference's layers.

use crate::learn::linalg::times;
use burn::module::{Module, Param, ParamId};
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

/// How a layer's parameters are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// PyTorch's `nn.Linear` (and `nn.GRU`) default: weight and bias
    /// `U(-1/sqrt(fan), 1/sqrt(fan))`, `fan` the input width (GRU: the hidden width).
    Uniform {
        /// The fan that sets the bound.
        fan: usize,
    },
    /// Xavier-uniform weight `U(-sqrt(6 / (in + out)), ..)`, zero bias (the reference's
    /// predictors).
    Xavier,
}

/// Draws `n` values uniformly in `(-bound, bound)`.
pub(crate) fn uniform<R: Rng>(rng: &mut R, bound: f32, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

/// `y = x W + b` on rows: `x` is `[rows, d_in]`.
#[derive(Module, Debug)]
pub struct Dense {
    /// `[d_in, d_out]`.
    pub(crate) weight: Param<Tensor<2>>,
    /// `[1, d_out]`.
    pub(crate) bias: Param<Tensor<2>>,
}

impl Dense {
    /// A fresh `d_in -> d_out` layer.
    pub fn init<R: Rng>(
        d_in: usize,
        d_out: usize,
        init: Init,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let (w, b) = match init {
            Init::Uniform { fan } => {
                let bound = 1.0 / (fan as f32).sqrt();
                (
                    uniform(rng, bound, d_in * d_out),
                    uniform(rng, bound, d_out),
                )
            }
            Init::Xavier => {
                let bound = (6.0 / (d_in + d_out) as f32).sqrt();
                (uniform(rng, bound, d_in * d_out), vec![0.0; d_out])
            }
        };
        Self::from_values(w, b, d_in, d_out, device)
    }

    /// A layer with the given row-major weight `d_in x d_out` and bias `d_out`.
    pub fn from_values(
        w: Vec<f32>,
        b: Vec<f32>,
        d_in: usize,
        d_out: usize,
        device: &Device,
    ) -> Self {
        Self {
            weight: Param::from_data(TensorData::new(w, [d_in, d_out]), device),
            bias: Param::from_data(TensorData::new(b, [1, d_out]), device),
        }
    }

    /// `[rows, d_in]` -> `[rows, d_out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        times(&x, &self.weight.val(), Some(&self.bias.val()))
    }

    /// The ids of the weight and the bias.
    pub fn param_ids(&self) -> [ParamId; 2] {
        [self.weight.id, self.bias.id]
    }
}
