//! Matrix kernels with the sums `gemm` computes, at every SIMD level: the DQN update's
//! products and CDS's outside autodiff (through [`crate::learn::linalg`]), and the copies
//! between packed rows and rows padded to [`LANES`].
//!
//! burn-flex multiplies through `gemm`, whose AVX2+FMA micro-kernel computes each output
//! element as one chain of fused multiply-adds over the contraction, in order, starting
//! from zero, and sums contractions longer than [`ROW_BLOCK`] block by block (see
//! [`crate::learn::linalg`]). These kernels compute exactly those chains, vectorised
//! *across output columns* rather than along the contraction, so the lane count never
//! enters a sum: AVX-512 (16 lanes), AVX2 (8) and the scalar code (`f32::mul_add`) give
//! the same bits as each other and as burn's products, only faster (register tiles, no
//! per-operation allocation, rows without a gradient skipped). The inner loops of the
//! forward and input-gradient products' main tiles (6 rows by 16 columns at AVX2, by 64
//! at AVX-512) are written in assembly, the same chains with fewer integer operations
//! than the compiler's.
//!
//! Matrices are row-major `f32` slices; an output's row stride (`p`) is its width rounded
//! up to [`LANES`], and padding columns are computed like the others (callers keep them
//! zero in the weights).

use crate::simd::{level, Level};
use std::ops::Range;

/// Longest contraction `gemm` always runs as one chain (its `kc` is at least 512): a
/// contraction over rows longer than this is summed block by block.
pub const ROW_BLOCK: usize = 512;

/// Output row strides are multiples of this (the widest vector).
pub const LANES: usize = 16;

/// `n` rounded up to a multiple of [`LANES`].
pub fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// Writes the first `a` values of each `padded(a)`-wide row of `src` into `dst`, packed,
/// a row at a time in whole vectors of [`LANES`] (a C library call per short row cost
/// more than the copy): a row's last vector spills into the next row's place, which that
/// row writes, so `dst` needs `LANES - 1` values of room past the last row (overwritten).
pub fn compact_rows(src: &[f32], a: usize, dst: &mut [f32]) {
    let p = padded(a);
    for (r, row) in src.chunks_exact(p).enumerate() {
        let o = r * a;
        for c in (0..a).step_by(LANES) {
            let v: &[f32; LANES] = row[c..c + LANES].try_into().expect("a whole vector");
            dst[o + c..o + c + LANES].copy_from_slice(v);
        }
    }
}

/// Writes row `r` of `src` (rows of `a` values, packed) for each `r` of `rows` into the
/// rows of `dst` (stride `padded(a)`, one per entry of `rows`), the padding zero, in whole
/// vectors of [`LANES`] as [`compact_rows`] does.
pub fn pad_rows(src: &[f32], a: usize, rows: impl IntoIterator<Item = usize>, dst: &mut [f32]) {
    let p = padded(a);
    for (out, r) in dst.chunks_exact_mut(p).zip(rows) {
        for (c, out) in (0..p).step_by(LANES).zip(out.chunks_exact_mut(LANES)) {
            let (at, valid) = (r * a + c, a.saturating_sub(c).min(LANES));
            let v: [f32; LANES] = match src.get(at..at + LANES) {
                Some(s) => std::array::from_fn(|l| if l < valid { s[l] } else { 0.0 }),
                // The last rows: no whole vector to read.
                None => std::array::from_fn(|l| if l < valid { src[at + l] } else { 0.0 }),
            };
            out.copy_from_slice(&v);
        }
    }
}

/// What [`linear`] does to each sum before storing it.
#[derive(Clone, Copy, Debug)]
pub enum Epilogue<'a> {
    /// `s`.
    Plain,
    /// `s + b[c]`.
    Bias(&'a [f32]),
    /// `relu(s + b[c])`, NaN kept (burn-flex's `relu`).
    BiasRelu(&'a [f32]),
    /// `s` where `act[r][c] > 0` or is NaN, else 0 (burn-flex's `relu_backward` with the
    /// layer's output `act`, row stride `p`).
    ReluMask(&'a [f32]),
}

/// Defines `$name`: `$body` compiled with the target features `$features` (the caller
/// checks that the CPU has them).
macro_rules! target_entry {
    ($name:ident, $features:literal, $body:expr, ($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $name($($arg: $ty),*) {
            #[allow(unused_imports)]
            use std::arch::x86_64::{__m256, __m512};
            unsafe { $body($($arg),*) }
        }
    };
}

/// Whether the CPU fuses multiply-adds in hardware. The scalar level's code then runs
/// with the `fma` target feature: without it every `f32::mul_add` is a call into libm's
/// software `fmaf`, for the same bits (`tests/integration/numerics.rs` took ten times as long).
#[cfg(target_arch = "x86_64")]
fn has_fma() -> bool {
    std::arch::is_x86_feature_detected!("fma")
}

mod gram;
mod lanes;
mod linear;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use gram::{add_column_sums, row_blocks, row_parts, transpose_times, WeightGradient};
use lanes::Lanes;
pub use linear::linear;
#[cfg(test)]
use {
    gram::column_sums_body,
    linear::{linear_at, linear_body},
};

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Tensor, TensorData};

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let h = (i as u32)
                    .wrapping_mul(2654435761)
                    .wrapping_add(seed.wrapping_mul(97));
                ((h >> 8) % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    fn burn2(v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &Device::flex())
    }

    fn host(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    /// Pads `rows x n` to `rows x padded(n)` with zeros.
    fn pad(v: &[f32], rows: usize, n: usize) -> Vec<f32> {
        let p = padded(n);
        let mut out = vec![0.0; rows * p];
        for r in 0..rows {
            out[r * p..r * p + n].copy_from_slice(&v[r * n..(r + 1) * n]);
        }
        out
    }

    fn unpad(v: &[f32], rows: usize, n: usize) -> Vec<f32> {
        let p = padded(n);
        (0..rows)
            .flat_map(|r| v[r * p..r * p + n].to_vec())
            .collect()
    }

    #[test]
    fn linear_gives_burns_bits() {
        // The update's shapes: an episode batch, a transition batch, the output layer.
        for (rows, k, n) in [(4832, 31, 64), (64, 64, 64), (4832, 64, 12), (700, 12, 64)] {
            let (x, w, b) = (values(rows * k, 1), values(k * n, 2), values(n, 3));
            let want = host(burn2(&x, rows, k).matmul(burn2(&w, k, n)) + burn2(&b, 1, n));
            let mut out = vec![0.0; rows * padded(n)];
            let bp = pad(&b, 1, n);
            linear(
                &x,
                k,
                rows,
                k,
                &pad(&w, k, n),
                padded(n),
                Epilogue::Bias(&bp),
                &mut out,
            );
            assert_eq!(unpad(&out, rows, n), want, "{rows}x{k}x{n}");
        }
    }

    #[test]
    fn weight_gradients_give_burns_bits() {
        for (rows, m, n) in [(4832, 31, 64), (4832, 64, 12), (64, 64, 64), (1100, 64, 64)] {
            let (a, d) = (values(rows * m, 4), values(rows * n, 5));
            let want = host(burn2(&a, rows, m).transpose().matmul(burn2(&d, rows, n)));
            let all: Vec<usize> = (0..rows).collect();
            let mut out = vec![0.0; m * padded(n)];
            transpose_times(
                &a,
                m,
                m,
                &pad(&d, rows, n),
                padded(n),
                &row_blocks(&all),
                &mut out,
            );
            assert_eq!(unpad(&out, m, n), want, "{rows}x{m}x{n}");
        }
    }

    #[test]
    fn skipping_zero_rows_changes_no_bit() {
        let (rows, m, n) = (1300, 8, 16);
        let a = values(rows * m, 6);
        let mut d = values(rows * n, 7);
        let active: Vec<usize> = (0..rows).filter(|r| r % 3 != 1).collect();
        for r in (0..rows).filter(|r| r % 3 == 1) {
            d[r * n..(r + 1) * n].fill(0.0);
        }
        let all: Vec<usize> = (0..rows).collect();
        let mut full = vec![0.0; m * n];
        transpose_times(&a, m, m, &d, n, &row_blocks(&all), &mut full);
        let pick = |v: &[f32], w: usize| -> Vec<f32> {
            active
                .iter()
                .flat_map(|&r| v[r * w..(r + 1) * w].to_vec())
                .collect()
        };
        let mut part = vec![0.0; m * n];
        transpose_times(
            &pick(&a, m),
            m,
            m,
            &pick(&d, n),
            n,
            &row_blocks(&active),
            &mut part,
        );
        assert_eq!(full, part);
    }

    #[test]
    fn every_level_gives_the_same_bits() {
        // Tiles of 6 or 4 rows, then of 4, 2 and 1 (41, 39 rows; 23 columns of `x`), and
        // weight gradients in chunks (341 rows) with their blocks in reverse order.
        let cases: [(usize, &[Range<usize>]); 3] = [
            (41, &[0..20, 20..41]),
            (39, &[0..30, 30..39]),
            (341, &[300..341, 0..300]),
        ];
        for (rows, blocks) in cases {
            every_level_gives_the_same_bits_on(rows, blocks);
        }
    }

    fn every_level_gives_the_same_bits_on(rows: usize, blocks: &[Range<usize>]) {
        let (k, n) = (23, 80);
        let (x, w, b) = (values(rows * k, 8), values(k * n, 9), values(n, 10));
        let d = values(rows * n, 12);
        // `None`: the plain code, compiled without target features (a CPU without FMA).
        let run = |level: Option<Level>| {
            let mut outs = Vec::new();
            for epi in [
                Epilogue::Plain,
                Epilogue::Bias(&b),
                Epilogue::BiasRelu(&b),
                Epilogue::ReluMask(&d),
            ] {
                let mut y = vec![0.0; rows * n];
                // SAFETY: the shapes pass `linear`'s checks.
                unsafe {
                    match level {
                        Some(l) => linear_at(l, &x, k, rows, k, &w, n, epi, &mut y),
                        None => {
                            linear_body::<f32, 1, 16, 1, 16>(&x, k, rows, k, &w, n, epi, &mut y)
                        }
                    }
                };
                outs.push(y);
            }
            // Whole blocks, and parts of 7 rows (chains resumed within a chunk).
            for len in [ROW_BLOCK, 7] {
                let mut g = WeightGradient::new(k, n, blocks);
                for rows in row_parts(blocks, len) {
                    let (a, dd) = (&x[rows.start * k..], &d[rows.start * n..]);
                    g.add_at(level, a, k, dd, rows);
                }
                outs.push(g.finish());
            }
            outs
        };
        let plain = run(None);
        assert!(plain[2].contains(&0.0) && plain[2].iter().any(|&v| v > 0.0));
        assert_eq!(plain[4], plain[5], "whole blocks and parts, {rows} rows");
        for level in Level::available_levels() {
            assert_eq!(run(Some(level)), plain, "{level}, {rows} rows");
        }
    }

    #[test]
    fn every_contraction_length_gives_the_chains_written_out() {
        // Lengths below, at and between the main tiles' four steps per iteration; 13 rows:
        // two tiles of 6 and a single row; 80 columns: 64 in AVX-512's main tile.
        let (rows, n) = (13, 80);
        for k in 0..=9 {
            let (x, w) = (values(rows * k, 15), values(k * n, 16));
            let want: Vec<f32> = (0..rows * n)
                .map(|e| {
                    (0..k).fold(0.0f32, |s, kk| {
                        x[e / n * k + kk].mul_add(w[kk * n + e % n], s)
                    })
                })
                .collect();
            for level in Level::available_levels() {
                let mut y = vec![f32::NAN; rows * n];
                // SAFETY: the shapes pass `linear`'s checks.
                unsafe { linear_at(level, &x, k, rows, k, &w, n, Epilogue::Plain, &mut y) };
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&y), bits(&want), "{level}, k = {k}");
            }
        }
    }

    #[test]
    fn weight_gradients_add_the_blocks_in_the_order_given() {
        // Reversed and shuffled blocks (three wait for their turn in the first, one in the
        // second), parts that do not divide them.
        let (rows, m, p) = (1100, 23, 32);
        let (a, d) = (values(rows * m, 13), values(rows * p, 14));
        let orders: [&[Range<usize>]; 2] = [
            &[1024..1100, 512..1024, 200..512, 0..200],
            &[512..1024, 0..512, 1024..1100],
        ];
        for blocks in orders {
            // The sums written out: one chain from zero per block, the blocks in turn.
            let mut want = vec![0.0f32; m * p];
            for (j, b) in blocks.iter().enumerate() {
                for i in 0..m {
                    for c in 0..p {
                        let s = b
                            .clone()
                            .fold(0.0f32, |acc, r| a[r * m + i].mul_add(d[r * p + c], acc));
                        want[i * p + c] = if j == 0 { s } else { want[i * p + c] + s };
                    }
                }
            }
            for len in [ROW_BLOCK, 100, 33] {
                let mut g = WeightGradient::new(m, p, blocks);
                for part in row_parts(blocks, len) {
                    g.add(&a[part.start * m..], m, &d[part.start * p..], part);
                }
                assert_eq!(g.finish(), want, "{blocks:?} in parts of {len}");
            }
        }
    }

    #[test]
    fn column_sums_are_burns_sum_over_rows() {
        // 64-column groups, 16-column ones after them; the baseline build and the level's.
        for (rows, n) in [(900, 16), (37, 64), (600, 80), (4832, 144)] {
            let d = values(rows * n, 11);
            let want = host(burn2(&d, rows, n).sum_dim(0));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mut out = vec![0.0; n];
            add_column_sums(&d, n, rows, &mut out);
            assert_eq!(bits(&out), bits(&want), "{rows}x{n}");
            let mut out = vec![0.0; n];
            column_sums_body(&d, n, &mut out);
            assert_eq!(bits(&out), bits(&want), "{rows}x{n}, baseline");
            // Part by part: the same running sums.
            let mut out = vec![0.0; n];
            for part in d.chunks(13 * n) {
                add_column_sums(part, n, part.len() / n, &mut out);
            }
            assert_eq!(bits(&out), bits(&want), "{rows}x{n}, in parts");
        }
    }

    #[test]
    fn row_blocks_follow_the_full_batch() {
        let active = [0, 5, 511, 512, 1000, 1024, 2000];
        assert_eq!(row_blocks(&active), vec![0..3, 3..5, 5..6, 6..7]);
    }

    #[test]
    fn rows_are_padded_and_compacted_back() {
        for a in [1, 13, 16, 17, 40] {
            let p = padded(a);
            for rows in [0, 1, 2, 5] {
                // Distinct values, -0.0 and a NaN among them, whose bits must survive.
                let mut src: Vec<f32> = (0..rows * a).map(|i| i as f32 - 3.0).collect();
                if let Some(x) = src.get_mut(1) {
                    *x = -0.0;
                }
                if let Some(x) = src.last_mut() {
                    *x = f32::from_bits(0x7fc0_1234);
                }
                let keep: Vec<usize> = (0..rows).rev().step_by(2).collect();
                let mut padded_rows = vec![f32::NAN; keep.len() * p];
                pad_rows(&src, a, keep.iter().copied(), &mut padded_rows);
                for (out, &r) in padded_rows.chunks_exact(p).zip(&keep) {
                    let want: Vec<u32> = src[r * a..(r + 1) * a]
                        .iter()
                        .map(|x| x.to_bits())
                        .chain(std::iter::repeat_n(0, p - a))
                        .collect();
                    assert_eq!(out.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), want);
                }
                let mut full = vec![0.0; rows * p];
                pad_rows(&src, a, 0..rows, &mut full);
                let mut back = vec![7.0; rows * a + LANES - 1];
                compact_rows(&full, a, &mut back);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&back[..rows * a]), bits(&src));
            }
        }
    }
}
