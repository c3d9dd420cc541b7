//! Dense layers with parameters drawn from our own seeded RNG (deterministic per job,
//! whatever else runs in the process), as PyTorch initialises the reference's layers.

use crate::learn::linalg::{
    affine_values, cache_blocked, column_sums, times, times_transposed_values,
    transpose_times_values, values, ROW_BLOCK,
};
use burn::module::{Module, Param, ParamId};
use burn::optim::GradientsParams;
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

    /// [`Self::forward`] on host rows `x` (`rows x d_in` values), with `relu` applied:
    /// the same bits, the products cut into [`rows_times`](crate::learn::linalg::rows_times)'s
    /// blocks of rows as autodiff runs them when `tracked`.
    pub fn forward_rows(&self, x: &[f32], rows: usize, relu: bool, tracked: bool) -> Vec<f32> {
        let (w, b) = (values(&self.weight.val()), values(&self.bias.val()));
        let (d_in, d_out) = (w.len() / b.len(), b.len());
        if !(tracked && cache_blocked(d_in, d_out, rows)) {
            return affine_values(x, rows, &w, &b, relu);
        }
        let mut out = Vec::with_capacity(rows * d_out);
        for (r, len) in blocks(rows, true) {
            out.extend(affine_values(
                &x[r * d_in..(r + len) * d_in],
                len,
                &w,
                &b,
                relu,
            ));
        }
        out
    }

    /// Back-propagation through [`Self::forward`] on tracked rows `x` (`rows x d_in`) for
    /// the loss gradient `d` of the output (`rows x d_out`): registers the weight's and
    /// the bias's gradients in `grads` and, with `input`, returns the input's. Autodiff's
    /// sums: the weight's over the blocks of [`Self::forward_rows`], last block first;
    /// the input's block by block, each plus the other blocks' zeros.
    pub fn backward_rows(
        &self,
        x: &[f32],
        d: &[f32],
        rows: usize,
        input: bool,
        grads: &mut GradientsParams,
    ) -> Option<Vec<f32>> {
        let w = values(&self.weight.val());
        let d_out = self.bias.dims()[1];
        let d_in = w.len() / d_out;
        let blocked = cache_blocked(d_in, d_out, rows);
        let parts: Vec<(usize, usize)> = blocks(rows, blocked).collect();
        let dw = parts
            .iter()
            .rev()
            .map(|&(r, len)| {
                let (x, d) = (
                    &x[r * d_in..(r + len) * d_in],
                    &d[r * d_out..(r + len) * d_out],
                );
                transpose_times_values(x, len, d_in, d, d_out)
            })
            .reduce(|acc, part| acc.iter().zip(&part).map(|(a, p)| a + p).collect())
            .expect("at least one block");
        let dev = self.weight.val().device();
        let tensor = |v: Vec<f32>, shape: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v, shape), &dev)
        };
        grads.register(self.weight.id, tensor(dw, [d_in, d_out]));
        grads.register(self.bias.id, tensor(column_sums(d, d_out), [1, d_out]));
        input.then(|| {
            let mut dx = Vec::with_capacity(rows * d_in);
            for &(r, len) in &parts {
                let d = &d[r * d_out..(r + len) * d_out];
                dx.extend(times_transposed_values(d, len, &w, d_in));
            }
            if blocked {
                dx.iter_mut().for_each(|v| *v += 0.0);
            }
            dx
        })
    }

    /// The ids of the weight and the bias.
    pub fn param_ids(&self) -> [ParamId; 2] {
        [self.weight.id, self.bias.id]
    }
}

/// `(first row, rows)` of each block of `rows` rows: blocks of [`ROW_BLOCK`] when
/// `blocked`, else one.
fn blocks(rows: usize, blocked: bool) -> impl Iterator<Item = (usize, usize)> {
    let size = if blocked { ROW_BLOCK } else { rows.max(1) };
    (0..rows)
        .step_by(size)
        .map(move |r| (r, size.min(rows - r)))
}
