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
//! order, so `gemm` never blocks them by cache size. (The DQN update computes the same
//! sums with its own kernels, [`crate::learn::kernels`]; burn's products remain for
//! acting and for CDS.)

use burn::tensor::Tensor;

/// Longest contraction `gemm` always runs as one block (its `kc` is at least 512).
pub const ROW_BLOCK: usize = 512;

/// Widest output side for which `gemm` blocks a contraction by [`ROW_BLOCK`] whatever
/// the cache (its small-matrix path, `m <= 64 && n <= 64`).
pub const NARROW: usize = 64;

/// Whether a contraction of `k` terms into an `m x n` output would be blocked by the
/// CPU's cache size.
pub fn cache_blocked(m: usize, n: usize, k: usize) -> bool {
    k > ROW_BLOCK && (m > NARROW || n > NARROW)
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

/// `x^T d` for `x` `[rows, a]` and `d` `[rows, b]` (a weight gradient: the contraction
/// runs over rows), summed block after block of at most [`ROW_BLOCK`] rows when `gemm`
/// would otherwise block it by cache size.
pub fn transpose_times(x: Tensor<2>, d: Tensor<2>) -> Tensor<2> {
    let [rows, a] = x.dims();
    let b = d.dims()[1];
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
}
