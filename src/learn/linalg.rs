//! Matrix products whose sums are the same on every x86-64 CPU.
//!
//! burn-flex multiplies with the `gemm` crate, built here without its AVX-512 kernels
//! (`Cargo.toml`), so AVX2 and AVX-512 CPUs run the same AVX2+FMA micro-kernels and each
//! output element is the same chain of fused multiply-adds. One CPU-dependent choice is
//! left: a contraction longer than [`ROW_BLOCK`] with an output side wider than
//! [`NARROW`] is cut into blocks sized from the CPU's L1 cache (512 or 1,024 terms, say),
//! and the blocks' partial sums round differently. Every product whose contraction runs
//! over rows (a batch of samples: the weight gradients) therefore goes through this module,
//! which cuts such contractions into blocks of at most [`ROW_BLOCK`] itself, in a fixed
//! order, so `gemm` never blocks them by cache size.
//!
//! On tensors outside autodiff, [`times`] and [`transpose_times`] compute the same sums
//! with [`crate::learn::kernels`] (CDS's recurrent passes, its hand-written backward and
//! acting); the DQN update runs the kernels on its own host matrices; tracked products
//! stay with burn.

use crate::learn::kernels::{self, Epilogue};
use burn::tensor::{activation, Device, Tensor, TensorData};

pub use crate::learn::kernels::ROW_BLOCK;

/// Widest output side for which `gemm` blocks a contraction by [`ROW_BLOCK`] whatever
/// the cache (its small-matrix path, `m <= 64 && n <= 64`).
pub const NARROW: usize = 64;

/// Whether a contraction of `k` terms into an `m x n` output would be blocked by the
/// CPU's cache size.
pub fn cache_blocked(m: usize, n: usize, k: usize) -> bool {
    k > ROW_BLOCK && (m > NARROW || n > NARROW)
}

/// Whether `gemm` sums an `m x n` product over `k` terms with its packed micro-kernel
/// (one chain of fused multiply-adds per output element, which [`crate::learn::kernels`]
/// reproduces). It does not for its special shapes, whose sums split each chain into
/// vector lanes: `k <= 2` (`gevv`), a vector operand (`n <= 1` or `m <= 1`: `gemv`)
/// and, with a transposed operand, at most 256 outputs (its horizontal kernel). Products
/// of those shapes stay with burn, whose bits the committed results are.
pub fn packed_by_gemm(m: usize, n: usize, k: usize) -> bool {
    k > 2 && m > 1 && n > 1 && m * n > 256
}

/// `x w` for `x` `[.., rows, d_in]` and `w` `[.., d_in, d_out]`, computed in blocks of at
/// most [`ROW_BLOCK`] rows when its weight gradient `x^T dy` (a contraction over rows)
/// would otherwise be blocked by cache size. The forward values are the same either way.
pub fn rows_times<const D: usize>(x: Tensor<D>, w: Tensor<D>) -> Tensor<D> {
    let dims = x.dims();
    let (rows, d_in, d_out) = (dims[D - 2], dims[D - 1], w.dims()[D - 1]);
    if !cache_blocked(d_in, d_out, rows) {
        return x.matmul(w);
    }
    let parts = (0..rows)
        .step_by(ROW_BLOCK)
        .map(|r| {
            x.clone()
                .narrow(D - 2, r, ROW_BLOCK.min(rows - r))
                .matmul(w.clone())
        })
        .collect();
    Tensor::cat(parts, D - 2)
}

/// `x w`, plus `b` (`[1, n]`) when given, for `x` `[rows, k]` and `w` `[k, n]`: burn's
/// [`rows_times`] on autodiff tensors and for contractions longer than [`ROW_BLOCK`]
/// (which `gemm` may block by cache size) or of the shapes `gemm` does not sum in one
/// chain ([`packed_by_gemm`]), [`crate::learn::kernels`] (the same bits) on the others. [`Weights`] reads `w` and `b` once for many products.
pub fn times(x: &Tensor<2>, w: &Tensor<2>, b: Option<&Tensor<2>>) -> Tensor<2> {
    Weights::new(w, b).times(x)
}

/// A weight matrix `[k, n]` and an optional bias `[1, n]` ready for [`Weights::times`]:
/// outside autodiff, read out of the tensors once and padded for the kernels.
pub struct Weights {
    w: Tensor<2>,
    b: Option<Tensor<2>>,
    /// The values of `w` and `b`, rows padded to [`kernels::padded`] columns; `None`
    /// where burn multiplies (tracked tensors, whose graph its products keep, and
    /// contractions longer than [`ROW_BLOCK`]).
    host: Option<(Vec<f32>, Option<Vec<f32>>)>,
}

impl Weights {
    /// `w` and `b` for [`Weights::times`].
    pub fn new(w: &Tensor<2>, b: Option<&Tensor<2>>) -> Self {
        let [k, n] = w.dims();
        if let Some(b) = b {
            assert_eq!(b.dims(), [1, n], "a bias is one row as wide as the weights");
        }
        let by_burn = w.is_autodiff() || b.is_some_and(Tensor::is_autodiff) || k > ROW_BLOCK;
        let pad = |t: &Tensor<2>| padded_columns(values(t), n);
        Self {
            w: w.clone(),
            b: b.cloned(),
            host: (!by_burn).then(|| (pad(w), b.map(pad))),
        }
    }

    /// [`Self::times`] on host rows: `x` is `rows x k` values, the result `rows x n`.
    pub fn times_values(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let [k, n] = self.w.dims();
        assert_eq!(x.len(), rows * k, "x is rows x k values");
        match &self.host {
            Some((w, b)) if packed_by_gemm(rows, n, k) => {
                kernel_values(x, rows, k, w, b.as_deref(), n)
            }
            _ => values(&self.times(&host_tensor(x, [rows, k], &self.w.device()))),
        }
    }

    /// [`Self::times_values`] of `rows` rows out of a product of `whole` rows, each row
    /// the bits the whole product gives it (see [`affine_values_of`]).
    pub fn times_values_of(&self, x: &[f32], rows: usize, whole: usize) -> Vec<f32> {
        let [k, n] = self.w.dims();
        match &self.host {
            Some((w, b)) if packed_by_gemm(whole, n, k) => {
                kernel_values(x, rows, k, w, b.as_deref(), n)
            }
            _ => at_whole_shape(x, rows, whole, k, n, |x| self.times_values(x, whole)),
        }
    }

    /// `x w (+ b)` (see [`times`]).
    pub fn times(&self, x: &Tensor<2>) -> Tensor<2> {
        let [k, n] = self.w.dims();
        assert_eq!(x.dims()[1], k, "x's columns are the weights' rows");
        match &self.host {
            Some((w, b)) if !x.is_autodiff() && packed_by_gemm(x.dims()[0], n, k) => {
                kernel_times(x, w, b.as_deref(), n)
            }
            _ => {
                let y = rows_times(x.clone(), self.w.clone());
                match &self.b {
                    Some(b) => y + b.clone(),
                    None => y,
                }
            }
        }
    }
}

/// `x^T d` for `x` `[rows, a]` and `d` `[rows, b]` (a weight gradient: the contraction
/// runs over rows), summed block after block of at most [`ROW_BLOCK`] rows when `gemm`
/// would otherwise block it by cache size; by [`crate::learn::kernels`] (the same bits)
/// outside autodiff.
pub fn transpose_times(x: Tensor<2>, d: Tensor<2>) -> Tensor<2> {
    let [rows, a] = x.dims();
    let b = d.dims()[1];
    if !x.is_autodiff() && !d.is_autodiff() && packed_by_gemm(a, b, rows) {
        return kernel_transpose_times(&x, &d);
    }
    if !cache_blocked(a, b, rows) {
        return x.transpose().matmul(d);
    }
    (0..rows)
        .step_by(ROW_BLOCK)
        .map(|r| {
            let len = ROW_BLOCK.min(rows - r);
            x.clone()
                .narrow(0, r, len)
                .transpose()
                .matmul(d.clone().narrow(0, r, len))
        })
        .reduce(|acc, part| acc + part)
        .expect("at least one block")
}

/// [`Weights::times`] by [`kernels::linear`] for padded `w` (and `b`) of `n` columns: the
/// bits of burn's `x.matmul(w) (+ b)`, in register tiles at the CPU's widest vectors,
/// without packing per call.
fn kernel_times(x: &Tensor<2>, w: &[f32], b: Option<&[f32]>, n: usize) -> Tensor<2> {
    let [rows, k] = x.dims();
    let out = kernel_values(&values(x), rows, k, w, b, n);
    Tensor::from_data(TensorData::new(out, [rows, n]), &x.device())
}

/// [`kernel_times`] on host rows `x` (`rows x k`), giving `rows x n` values.
fn kernel_values(
    x: &[f32],
    rows: usize,
    k: usize,
    w: &[f32],
    b: Option<&[f32]>,
    n: usize,
) -> Vec<f32> {
    let p = kernels::padded(n);
    let mut out = vec![0.0; rows * p];
    let epi = b.map_or(Epilogue::Plain, Epilogue::Bias);
    kernels::linear(x, k, rows, k, w, p, epi, &mut out);
    unpadded_columns(out, n)
}

/// [`transpose_times`] by [`kernels::transpose_times`], over blocks of [`ROW_BLOCK`] rows
/// first to last (as `gemm` sums a narrow product and [`transpose_times`] the blocks of a
/// wide one).
fn kernel_transpose_times(x: &Tensor<2>, d: &Tensor<2>) -> Tensor<2> {
    let ([rows, a], b) = (x.dims(), d.dims()[1]);
    assert_eq!(d.dims()[0], rows, "x and d have the same rows");
    let out = kernel_transpose_values(&values(x), rows, a, &values(d), b);
    Tensor::from_data(TensorData::new(out, [a, b]), &x.device())
}

/// [`kernel_transpose_times`] on host rows: `x` `rows x a`, `d` `rows x b`, every row.
fn kernel_transpose_values(x: &[f32], rows: usize, a: usize, d: &[f32], b: usize) -> Vec<f32> {
    let blocks: Vec<_> = (0..rows)
        .step_by(ROW_BLOCK)
        .map(|r| r..(r + ROW_BLOCK).min(rows))
        .collect();
    kernel_transpose_blocks(x, a, d, b, &blocks)
}

/// `x^T d` summed over `blocks` of rows, block by block, by [`kernels::transpose_times`].
fn kernel_transpose_blocks(
    x: &[f32],
    a: usize,
    d: &[f32],
    b: usize,
    blocks: &[std::ops::Range<usize>],
) -> Vec<f32> {
    let p = kernels::padded(b);
    let d = padded(d, b);
    let mut out = vec![0.0; a * p];
    kernels::transpose_times(x, a, a, &d, p, blocks, &mut out);
    unpadded_columns(out, b)
}

/// `relu(x w + b)` (with `relu`) or `x w + b` on host rows: `x` `rows x k`, `w` `k x n`,
/// `b` `n` values; the bits of burn's [`times`] (and `relu`) on tensors.
pub fn affine_values(x: &[f32], rows: usize, w: &[f32], b: &[f32], relu: bool) -> Vec<f32> {
    affine_values_of(x, rows, rows, w, b, relu)
}

/// [`affine_values`] of `rows` rows out of a product of `whole` rows (the rows of
/// padded transitions left out), each row the bits the whole product gives it: a
/// product the kernels compute sums each row on its own whatever the number of rows,
/// while the shapes left to burn ([`packed_by_gemm`]) run at the whole shape, the
/// missing rows zero.
pub fn affine_values_of(
    x: &[f32],
    rows: usize,
    whole: usize,
    w: &[f32],
    b: &[f32],
    relu: bool,
) -> Vec<f32> {
    let n = b.len();
    let k = w.len() / n;
    if !(packed_by_gemm(whole, n, k) && k <= ROW_BLOCK) {
        let dev = Device::default();
        return at_whole_shape(x, rows, whole, k, n, |x| {
            let y = times(
                &host_tensor(x, [whole, k], &dev),
                &host_tensor(w, [k, n], &dev),
                Some(&host_tensor(b, [1, n], &dev)),
            );
            values(&if relu { activation::relu(y) } else { y })
        });
    }
    let (w, b) = (padded(w, n), padded(b, n));
    let epi = if relu {
        Epilogue::BiasRelu(&b)
    } else {
        Epilogue::Bias(&b)
    };
    let mut out = vec![0.0; rows * kernels::padded(n)];
    kernels::linear(x, k, rows, k, &w, kernels::padded(n), epi, &mut out);
    unpadded_columns(out, n)
}

/// `product` (of `whole` rows of `k` values, giving rows of `n`) on the `rows` rows of
/// `x` followed by zero rows: the first `rows` rows of its result.
fn at_whole_shape(
    x: &[f32],
    rows: usize,
    whole: usize,
    k: usize,
    n: usize,
    product: impl FnOnce(&[f32]) -> Vec<f32>,
) -> Vec<f32> {
    assert!(rows <= whole, "{rows} rows out of a product of {whole}");
    if rows == whole {
        return product(x);
    }
    let mut full = x[..rows * k].to_vec();
    full.resize(whole * k, 0.0);
    let mut y = product(&full);
    y.truncate(rows * n);
    y
}

/// The rows `at` of `v` (rows of `width` values), in that order.
pub fn gather_rows(v: &[f32], width: usize, at: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(at.len() * width);
    for &r in at {
        out.extend_from_slice(&v[r * width..(r + 1) * width]);
    }
    out
}

/// [`gather_rows`]'s inverse: `rows` rows of `width` values, row `at[i]` being row `i`
/// of `v` and the others zero.
pub fn scatter_rows(v: &[f32], width: usize, at: &[usize], rows: usize) -> Vec<f32> {
    let mut out = vec![0.0; rows * width];
    for (src, &r) in v.chunks_exact(width).zip(at) {
        out[r * width..(r + 1) * width].copy_from_slice(src);
    }
    out
}

/// `d w^T` on host rows (an input gradient): `d` `rows x n`, `w` `k x n`, giving `rows x
/// k`; the bits of burn's `d.matmul(w.transpose())`.
pub fn times_transposed_values(d: &[f32], rows: usize, w: &[f32], k: usize) -> Vec<f32> {
    times_transposed_values_of(d, rows, rows, w, k)
}

/// [`times_transposed_values`] of `rows` rows out of a product of `whole` rows, each
/// row the bits the whole product gives it (as [`affine_values_of`]).
pub fn times_transposed_values_of(
    d: &[f32],
    rows: usize,
    whole: usize,
    w: &[f32],
    k: usize,
) -> Vec<f32> {
    let n = w.len() / k;
    if !(packed_by_gemm(whole, k, n) && n <= ROW_BLOCK) {
        let dev = Device::default();
        return at_whole_shape(d, rows, whole, n, k, |d| {
            let w = host_tensor(w, [k, n], &dev).transpose();
            values(&host_tensor(d, [whole, n], &dev).matmul(w))
        });
    }
    let mut wt = vec![0.0; n * k];
    for (i, row) in w.chunks_exact(n).enumerate() {
        for (j, &v) in row.iter().enumerate() {
            wt[j * k + i] = v;
        }
    }
    let (wt, p) = (padded(&wt, k), kernels::padded(k));
    let mut out = vec![0.0; rows * p];
    kernels::linear(d, n, rows, n, &wt, p, Epilogue::Plain, &mut out);
    unpadded_columns(out, k)
}

/// [`transpose_times_values`] over a contraction of `whole` rows of which only the
/// rows `active` (sorted) have a nonzero `d`: `x` and `d` hold those rows alone. A
/// zero term adds nothing to a sum from zero, so the kernels leave those rows out,
/// keeping the whole contraction's blocks ([`kernels::row_blocks`]); burn's shapes run
/// whole, the other rows zero.
pub fn transpose_times_values_of(
    x: &[f32],
    a: usize,
    d: &[f32],
    b: usize,
    active: &[usize],
    whole: usize,
) -> Vec<f32> {
    if !packed_by_gemm(a, b, whole) {
        let (x, d) = (
            scatter_rows(x, a, active, whole),
            scatter_rows(d, b, active, whole),
        );
        return transpose_times_values(&x, whole, a, &d, b);
    }
    kernel_transpose_blocks(x, a, d, b, &kernels::row_blocks(active))
}

/// [`transpose_times`] on host rows: `x` `rows x a`, `d` `rows x b`, giving `a x b`.
pub fn transpose_times_values(x: &[f32], rows: usize, a: usize, d: &[f32], b: usize) -> Vec<f32> {
    if packed_by_gemm(a, b, rows) {
        return kernel_transpose_values(x, rows, a, d, b);
    }
    let dev = Device::default();
    values(&transpose_times(
        host_tensor(x, [rows, a], &dev),
        host_tensor(d, [rows, b], &dev),
    ))
}

/// Each column's sum over the rows of `d` (`n` columns), rows in order from zero:
/// burn-flex's `sum_dim(0)` (a bias gradient).
pub fn column_sums(d: &[f32], n: usize) -> Vec<f32> {
    let mut sums = vec![0.0f32; n];
    for row in d.chunks_exact(n) {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
    sums
}

/// Host values as a tensor on `dev`.
fn host_tensor(v: &[f32], shape: [usize; 2], dev: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), dev)
}

/// `v` (`n` columns) with rows widened to `padded(n)` columns, borrowed when they are.
fn padded(v: &[f32], n: usize) -> std::borrow::Cow<'_, [f32]> {
    if kernels::padded(n) == n {
        std::borrow::Cow::Borrowed(v)
    } else {
        std::borrow::Cow::Owned(padded_columns(v.to_vec(), n))
    }
}

/// A tensor's values, row-major.
pub fn values<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.clone()
        .into_data()
        .try_into_vec::<f32>()
        .expect("f32 tensor")
}

/// `v` (rows of `padded(n)` columns) with each row cut to its first `n`.
fn unpadded_columns(v: Vec<f32>, n: usize) -> Vec<f32> {
    let p = kernels::padded(n);
    if p == n {
        return v;
    }
    let rows = v.len() / p;
    let mut out = vec![0.0; rows * n + kernels::LANES - 1];
    kernels::compact_rows(&v, n, &mut out);
    out.truncate(rows * n);
    out
}

/// `v` (`n` columns) with each row widened to `padded(n)` columns by zeros.
fn padded_columns(v: Vec<f32>, n: usize) -> Vec<f32> {
    let p = kernels::padded(n);
    if p == n {
        return v;
    }
    let rows = v.len() / n;
    let mut out = vec![0.0; rows * p];
    kernels::pad_rows(&v, n, 0..rows, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn tensor(rows: usize, cols: usize, seed: u32) -> Tensor<2> {
        let v: Vec<f32> = (0..rows * cols)
            .map(|i| ((i as u32).wrapping_mul(2654435761).wrapping_add(seed) % 1000) as f32 / 1e3)
            .collect();
        Tensor::from_data(TensorData::new(v, [rows, cols]), &Device::default())
    }

    #[test]
    fn blocked_products_equal_the_plain_ones_up_to_rounding() {
        let (x, w) = (tensor(1300, 80, 1), tensor(80, 96, 2));
        let plain = x.clone().matmul(w.clone()).into_data();
        let blocked = rows_times(x.clone(), w).into_data();
        assert_eq!(plain, blocked, "forward rows do not interact");
        let d = tensor(1300, 192, 3);
        let plain: Vec<f32> = x
            .clone()
            .transpose()
            .matmul(d.clone())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let blocked: Vec<f32> = transpose_times(x, d)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (p, b) in plain.iter().zip(&blocked) {
            assert!((p - b).abs() <= 1e-4 * p.abs().max(1.0), "{p} vs {b}");
        }
    }

    #[test]
    fn host_products_give_burns_bits() {
        // CDS's shapes (4vs8 and 2vs2): fc1 and the GRU's input product over all steps,
        // one recurrent step, the backward's products with transposed weights.
        for (rows, k, n) in [
            (2752, 76, 64),
            (2752, 64, 192),
            (32, 64, 192),
            (16, 64, 192),
            (1376, 36, 64),
            (600, 20, 13),
            // The mixer's V(s) output layer (one column; `gemm`'s vector paths on either
            // side of its 256-output limit), a contraction of two terms, one row, and a
            // product of at most 256 outputs (the horizontal kernel with W^T).
            (2752, 32, 1),
            (680, 32, 1),
            (256, 32, 1),
            (200, 32, 1),
            (600, 2, 13),
            (1, 64, 192),
            (3, 64, 64),
        ] {
            let (x, w, b) = (tensor(rows, k, 4), tensor(k, n, 5), tensor(1, n, 6));
            let plain = values(&x.clone().matmul(w.clone()));
            assert_eq!(values(&times(&x, &w, None)), plain, "{rows}x{k}x{n}");
            let biased = values(&(x.clone().matmul(w.clone()) + b.clone()));
            assert_eq!(values(&times(&x, &w, Some(&b))), biased);
            let wt = tensor(n, k, 7).transpose();
            let want = values(&x.clone().matmul(wt.clone()));
            assert_eq!(values(&times(&x, &wt, None)), want, "{rows}x{k}x{n} W^T");
        }
        for (rows, a, b) in [
            (2752, 76, 64),
            (2752, 64, 192),
            (1376, 36, 64),
            (1376, 64, 192),
            (300, 64, 192),
            (700, 13, 20),
            (680, 32, 1),
            (680, 1, 32),
            (2, 64, 64),
            (700, 12, 16),
        ] {
            let (x, d) = (tensor(rows, a, 8), tensor(rows, b, 9));
            // On an autodiff device `transpose_times` takes burn's products.
            let ad = Device::flex().autodiff();
            let on_ad = |t: &Tensor<2>| Tensor::<2>::from_data(t.clone().into_data(), &ad);
            let want = transpose_times(on_ad(&x), on_ad(&d)).inner();
            let got = transpose_times(x.clone(), d.clone());
            assert_eq!(values(&got), values(&want), "{rows}x{a}x{b}");
        }
    }
}
