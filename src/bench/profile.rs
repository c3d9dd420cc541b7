//! `dqaas bench profile`: where the time of one update of the episode batch goes, and how
//! far each pass is from the core's matmul rate.
//!
//! The floating-point work is counted from the shapes (a matmul of `[m, k] x [k, n]` is
//! `2 m k n` FLOP; bias adds, ReLUs and their derivatives one per element; the losses and
//! the optimiser as noted at [`pass_work`]), the time of each pass is measured inside the
//! real update ([`Learner::update_marked`]), and the attainable rate is measured by timing
//! the same matrix products (same shapes, same transposed layouts as the backward pass)
//! through burn's matmul and through `gemm` directly on one thread.
//!
//! [`Learner::update_marked`]: crate::learn::dq::learner::Learner::update_marked

use super::{time_ms, UpdateWorkload};
use crate::learn::dq::learner::UpdatePass;
use burn::tensor::{Device, Tensor, TensorData};
use std::time::Instant;

/// One linear layer of every agent's network as the update multiplies it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layer {
    /// `fc1`, `fc2`, `heads`, `out`.
    pub name: &'static str,
    /// Input width.
    pub d_in: usize,
    /// Output width.
    pub d_out: usize,
    /// Followed by a ReLU.
    pub relu: bool,
}

/// The shapes of one update: `agents` networks, `rows` rows each, and the layers (the
/// output layer with the dueling combination folded in: `2 head -> actions`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UpdateShapes {
    /// Learning agents (stacked: every product is batched over them).
    pub agents: usize,
    /// Rows per agent (states of the batch, next states included).
    pub rows: usize,
    /// Actions.
    pub actions: usize,
    /// Input layer first.
    pub layers: Vec<Layer>,
}

impl UpdateShapes {
    /// The shapes of `w`'s networks and batch.
    fn of(w: &UpdateWorkload) -> Self {
        let (input, actions) = (w.learner.networks().input_dim(), w.actions);
        let (h, g) = (w.net.hidden, w.net.head_hidden);
        let layer = |name, d_in, d_out, relu| Layer {
            name,
            d_in,
            d_out,
            relu,
        };
        Self {
            agents: w.learner.networks().agents(),
            rows: w.batch.rows(),
            actions,
            layers: vec![
                layer("fc1", input, h, true),
                layer("fc2", h, h, true),
                layer("heads", h, 2 * g, true),
                layer("out", 2 * g, actions, false),
            ],
        }
    }

    /// Parameters per agent (weights and biases; the output layer as stored, `1 + A`
    /// columns).
    pub fn params_per_agent(&self) -> usize {
        self.layers
            .iter()
            .map(|l| {
                let d_out = if l.relu { l.d_out } else { l.d_out + 1 };
                (l.d_in + 1) * d_out
            })
            .sum()
    }
}

/// A matrix product of an update: `batch` products of `[m, k] x [k, n]`, the left or right
/// operand read transposed (as the backward pass reads its saved operands), in pass `P`
/// of the update (the DQN family's [`UpdatePass`] unless said).
#[derive(Clone, Debug, PartialEq)]
pub struct Product<P = UpdatePass> {
    /// `fc1 X W`, `fc1 dW = X^T dY`, ...
    pub label: String,
    /// The pass it belongs to (the DQN family's forward products run in both forward
    /// passes).
    pub pass: P,
    /// Products (one per agent).
    pub batch: usize,
    /// Rows of the result.
    pub m: usize,
    /// Inner dimension.
    pub k: usize,
    /// Columns of the result.
    pub n: usize,
    /// The left operand is stored `[k, m]` and read transposed.
    pub lhs_t: bool,
    /// The right operand is stored `[n, k]` and read transposed.
    pub rhs_t: bool,
}

impl<P> Product<P> {
    /// `2 m k n` per product.
    pub fn flop(&self) -> f64 {
        2.0 * (self.batch * self.m * self.k * self.n) as f64
    }
}

/// The update's products: per layer the forward `X W`, the weight gradient `X^T dY` and
/// (except the input layer, whose input needs no gradient) the input gradient `dY W^T`.
pub fn products(s: &UpdateShapes) -> Vec<Product> {
    let mut out = Vec::new();
    let p = |label: String, pass, m, k, n, lhs_t, rhs_t| Product {
        label,
        pass,
        batch: s.agents,
        m,
        k,
        n,
        lhs_t,
        rhs_t,
    };
    for (i, l) in s.layers.iter().enumerate() {
        let (r, di, d) = (s.rows, l.d_in, l.d_out);
        let name = l.name;
        out.push(p(
            format!("{name} Y = X W"),
            UpdatePass::OnlineForward,
            r,
            di,
            d,
            false,
            false,
        ));
        out.push(p(
            format!("{name} dW = X^T dY"),
            UpdatePass::Backward,
            di,
            r,
            d,
            true,
            false,
        ));
        if i > 0 {
            out.push(p(
                format!("{name} dX = dY W^T"),
                UpdatePass::Backward,
                r,
                d,
                di,
                false,
                true,
            ));
        }
    }
    out
}

/// FLOP of a pass: `(matmul, other)`. Forward: the layers' products, plus a bias add and a
/// ReLU per output element and the output layer's fold (`2g (1 + A)` mask products and a
/// `2g x (1 + A) x A` product per agent). Losses (approximate): Double-DQN argmax and
/// gather, TD error, log-softmax and the weighted sums, about `6 A + 12` per row and agent,
/// their gradient with respect to the Q-values, about `4 A` more, and the priorities, `|td|`
/// and the mean over agents, 2 per row and agent. Backward: the weight and input
/// gradients, plus per output element the bias-gradient sum and the ReLU mask. Clip: a
/// square, a sum and a scale per parameter. Adam: about 14 per parameter (two moments,
/// bias corrections, square root, step).
pub fn pass_work(s: &UpdateShapes, pass: UpdatePass) -> (f64, f64) {
    let (k, r, a) = (s.agents as f64, s.rows as f64, s.actions as f64);
    let params = k * s.params_per_agent() as f64;
    let matmul = |want: UpdatePass| -> f64 {
        products(s)
            .iter()
            .filter(|p| p.pass == want)
            .map(Product::flop)
            .sum()
    };
    let elems: f64 = s
        .layers
        .iter()
        .map(|l| k * r * l.d_out as f64 * if l.relu { 2.0 } else { 1.0 })
        .sum();
    let g2 = s.layers.last().map_or(0, |l| l.d_in) as f64;
    let fold = k * (g2 * (1.0 + a) + 2.0 * g2 * (1.0 + a) * a + 2.0 * (1.0 + a) * a);
    match pass {
        UpdatePass::OnlineForward | UpdatePass::TargetForward => {
            (matmul(UpdatePass::OnlineForward), elems + fold)
        }
        UpdatePass::Losses => (0.0, k * r * (10.0 * a + 14.0)),
        UpdatePass::Backward => (matmul(UpdatePass::Backward), elems + fold),
        UpdatePass::Clip => (0.0, 3.0 * params),
        UpdatePass::Optimizer => (0.0, 14.0 * params),
    }
}

/// One product timed through burn's matmul (the output allocated each call, as in the
/// update) and through `gemm` directly into a kept buffer: GFLOP/s of each.
#[derive(Clone, Debug, PartialEq)]
pub struct ProductRate<P = UpdatePass> {
    /// What was multiplied.
    pub product: Product<P>,
    /// GFLOP/s through `Tensor::matmul` on the CPU backend.
    pub burn_gflops: f64,
    /// GFLOP/s through `gemm::gemm`, one thread.
    pub gemm_gflops: f64,
    /// GFLOP/s through our kernels ([`crate::learn::kernels`], at the
    /// [`crate::simd::level`]), which the update runs: the same sums as `gemm`'s.
    pub kernel_gflops: f64,
}

/// Times `p` for about `seconds` each way.
pub fn product_rate<P: Clone>(p: &Product<P>, seconds: f64) -> ProductRate<P> {
    let (b, m, k, n) = (p.batch, p.m, p.k, p.n);
    let fill = |len: usize, seed: f32| -> Vec<f32> {
        (0..len)
            .map(|i| ((i as f32 * 0.618 + seed).fract() - 0.5) * 0.1)
            .collect()
    };
    let (lhs, rhs) = (fill(b * m * k, 0.1), fill(b * k * n, 0.7));
    let device = Device::flex();
    let lhs_t = if p.lhs_t {
        Tensor::<3>::from_data(TensorData::new(lhs.clone(), [b, k, m]), &device).swap_dims(1, 2)
    } else {
        Tensor::<3>::from_data(TensorData::new(lhs.clone(), [b, m, k]), &device)
    };
    let rhs_t = if p.rhs_t {
        Tensor::<3>::from_data(TensorData::new(rhs.clone(), [b, n, k]), &device).swap_dims(1, 2)
    } else {
        Tensor::<3>::from_data(TensorData::new(rhs.clone(), [b, k, n]), &device)
    };
    let burn_ms = time_ms(seconds, || {
        std::hint::black_box(lhs_t.clone().matmul(rhs_t.clone()));
    });
    // Element (i, j) of the left operand: row-major `[m, k]`, or `[k, m]` read transposed.
    let (lhs_cs, lhs_rs) = if p.lhs_t { (m, 1) } else { (1, k) };
    let (rhs_cs, rhs_rs) = if p.rhs_t { (k, 1) } else { (1, n) };
    let mut dst = vec![0.0f32; b * m * n];
    let gemm_ms = time_ms(seconds, || {
        for i in 0..b {
            // SAFETY: every pointer covers its `[m, k]`, `[k, n]` or `[m, n]` matrix with
            // the strides given (row-major storage, read transposed or not), the
            // destination is not aliased, and no thread pool is used.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    dst.as_mut_ptr().add(i * m * n),
                    1,
                    n as isize,
                    false,
                    lhs.as_ptr().add(i * m * k),
                    lhs_cs as isize,
                    lhs_rs as isize,
                    rhs.as_ptr().add(i * k * n),
                    rhs_cs as isize,
                    rhs_rs as isize,
                    0.0f32,
                    1.0f32,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        }
        std::hint::black_box(&dst);
    });
    let kernel_ms = kernel_ms(p, &lhs, &rhs, seconds);
    ProductRate {
        product: p.clone(),
        burn_gflops: p.flop() / burn_ms / 1e6,
        gemm_gflops: p.flop() / gemm_ms / 1e6,
        kernel_gflops: p.flop() / kernel_ms / 1e6,
    }
}

/// Milliseconds of `p` through our kernels, as the update calls them: the weight
/// gradient through [`kernels::transpose_times`], the others through [`kernels::linear`]
/// (a transposed right operand transposed once beforehand, as the update does per layer).
fn kernel_ms<P>(p: &Product<P>, lhs: &[f32], rhs: &[f32], seconds: f64) -> f64 {
    use crate::learn::kernels::{self, padded, Epilogue};
    let (b, m, k, n) = (p.batch, p.m, p.k, p.n);
    let pn = padded(n);
    // The right operand `[k, n]` with its rows padded to `pn` columns.
    let right: Vec<f32> = (0..b)
        .flat_map(|i| {
            let r = &rhs[i * k * n..(i + 1) * k * n];
            (0..k).flat_map(move |kk| {
                (0..pn).map(move |j| match (j < n, p.rhs_t) {
                    (false, _) => 0.0,
                    (true, false) => r[kk * n + j],
                    (true, true) => r[j * k + kk],
                })
            })
        })
        .collect();
    let zero = vec![0.0f32; pn];
    let mut dst = vec![0.0f32; m * pn];
    let blocks = kernels::row_blocks(&(0..k).collect::<Vec<_>>());
    time_ms(seconds, || {
        for i in 0..b {
            let w = &right[i * k * pn..(i + 1) * k * pn];
            if p.lhs_t {
                // `lhs` holds `[k, m]`: rows of the batch, read transposed.
                let a = &lhs[i * m * k..(i + 1) * m * k];
                kernels::transpose_times(a, m, m, w, pn, &blocks, &mut dst);
            } else {
                let x = &lhs[i * m * k..(i + 1) * m * k];
                kernels::linear(x, k, m, k, w, pn, Epilogue::Bias(&zero), &mut dst);
            }
        }
        std::hint::black_box(&dst);
    })
}

/// One pass of the profile.
#[derive(Clone, Debug, PartialEq)]
pub struct PassRow {
    /// Which pass.
    pub pass: UpdatePass,
    /// Matmul FLOP.
    pub matmul_flop: f64,
    /// Other FLOP (elementwise, reductions; see [`pass_work`]).
    pub other_flop: f64,
    /// Median milliseconds inside the update.
    pub ms: f64,
    /// Milliseconds its products take at the rate `gemm` attains on their shapes (0
    /// without products).
    pub gemm_floor_ms: f64,
}

impl PassRow {
    /// All FLOP per millisecond / 1e6.
    pub fn gflops(&self) -> f64 {
        (self.matmul_flop + self.other_flop) / self.ms / 1e6
    }

    /// The pass's matmul rate as a share of the rate `gemm` attains on the same products
    /// (`None` without products).
    pub fn share_of_gemm(&self) -> Option<f64> {
        (self.gemm_floor_ms > 0.0).then(|| self.gemm_floor_ms / self.ms)
    }
}

/// The profile of one update of two chase agents on 32 episodes x 150 steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// The shapes profiled.
    pub shapes: UpdateShapes,
    /// One row per pass, in update order.
    pub passes: Vec<PassRow>,
    /// Median milliseconds of a whole update (the sum of the passes' medians need not be).
    pub update_ms: f64,
    /// Each product's rates.
    pub products: Vec<ProductRate>,
    /// `gemm`'s rate on a 512 x 512 x 512 product, one thread: what the kernels attain
    /// when shapes are no obstacle.
    pub square_gflops: f64,
}

/// Profiles the episode-batch update for about `seconds` of updates (at least 10), then
/// times each product for `seconds / 10`.
pub fn profile(seconds: f64) -> Profile {
    let mut w = UpdateWorkload::new(32 * 150);
    let shapes = UpdateShapes::of(&w);
    let (mut times, mut totals) = time_passes(seconds, UpdatePass::ALL.len(), |mark| {
        w.learner
            .update_marked(&w.batch, &w.method, 0.9, &mut |pass| {
                mark(
                    UpdatePass::ALL
                        .iter()
                        .position(|&p| p == pass)
                        .expect("pass"),
                )
            })
            .expect("finite losses");
    });
    let each = (seconds / 10.0).max(0.05);
    let rates: Vec<ProductRate> = products(&shapes)
        .iter()
        .map(|p| product_rate(p, each))
        .collect();
    let passes = UpdatePass::ALL
        .iter()
        .zip(&mut times)
        .map(|(&pass, t)| {
            let (matmul_flop, other_flop) = pass_work(&shapes, pass);
            let in_pass = if pass == UpdatePass::TargetForward {
                UpdatePass::OnlineForward
            } else {
                pass
            };
            let gemm_floor_ms = rates
                .iter()
                .filter(|r| r.product.pass == in_pass)
                .map(|r| r.product.flop() / r.gemm_gflops / 1e6)
                .sum();
            PassRow {
                pass,
                matmul_flop,
                other_flop,
                ms: median(t),
                gemm_floor_ms,
            }
        })
        .collect();
    let square = Product {
        label: "512 x 512 x 512".into(),
        pass: UpdatePass::OnlineForward,
        batch: 1,
        m: 512,
        k: 512,
        n: 512,
        lhs_t: false,
        rhs_t: false,
    };
    Profile {
        square_gflops: product_rate(&square, each).gemm_gflops,
        shapes,
        passes,
        update_ms: median(&mut totals),
        products: rates,
    }
}

/// Milliseconds of each of an update's `passes` and of the whole, per update: `update`
/// runs one update, calling its mark with a pass's index as the pass ends; it runs three
/// times unmeasured, then for about `seconds` (at least 10 times).
pub(super) fn time_passes(
    seconds: f64,
    passes: usize,
    mut update: impl FnMut(&mut dyn FnMut(usize)),
) -> (Vec<Vec<f64>>, Vec<f64>) {
    for _ in 0..3 {
        update(&mut |_| {});
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); passes];
    let mut totals = Vec::new();
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < seconds || totals.len() < 10 {
        let t0 = Instant::now();
        let mut last = t0;
        update(&mut |i| {
            let now = Instant::now();
            times[i].push((now - last).as_secs_f64() * 1e3);
            last = now;
        });
        totals.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    (times, totals)
}

/// The median of `v` (sorted in place).
pub(super) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shapes() -> UpdateShapes {
        let w = UpdateWorkload::new(32 * 150);
        UpdateShapes::of(&w)
    }

    #[test]
    fn the_episode_batch_shapes_and_their_work() {
        let s = shapes();
        assert_eq!((s.agents, s.rows, s.actions), (2, 32 * 151, 13));
        let dims: Vec<(usize, usize)> = s.layers.iter().map(|l| (l.d_in, l.d_out)).collect();
        assert_eq!(dims, [(31, 64), (64, 64), (64, 64), (64, 13)]);
        // Forward: 2 agents x 4832 rows x 2 x (31*64 + 64*64 + 64*64 + 64*13).
        let (fwd, _) = pass_work(&s, UpdatePass::OnlineForward);
        assert_eq!(fwd, 2.0 * 4832.0 * 2.0 * 11_008.0);
        // Backward: every weight gradient, every input gradient but the first layer's.
        let (bwd, _) = pass_work(&s, UpdatePass::Backward);
        assert_eq!(bwd, 2.0 * fwd - 2.0 * 4832.0 * 2.0 * (31.0 * 64.0));
        assert_eq!(products(&s).len(), 11);
        // Parameters: (31+1)*64 + 65*64 + 65*64 + 65*14 per agent.
        assert_eq!(s.params_per_agent(), 32 * 64 + 65 * 64 * 2 + 65 * 14);
    }

    #[test]
    fn medians() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
