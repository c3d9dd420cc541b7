//! `expf` from our own code, with the bits of glibc's `__expf_fma`, the variant glibc picks
//! for `f32::exp` (and so for burn-flex's `exp`) on an x86-64 CPU with FMA and AVX2: the
//! exponentials of the DQN losses' softmax, four at a time, and no longer at the mercy of
//! the C library's choice of variant (its plain one rounds some inputs differently, and a
//! CPU without FMA or AVX2 gets it).
//!
//! The algorithm is glibc's (from Arm's optimized-routines): `x N / ln 2 = k + r` with
//! `N = 32`, then `exp(x) = 2^(k/N) 2^(r/N)`, the first from a table, the second a cubic in
//! `r`, all in `f64` with the fused multiply-adds its FMA build contracts (read from its
//! disassembly), then rounded to `f32` once. The tests check it against `f32::exp`, and
//! against [`ORDER_SENSITIVE`] on any CPU.

/// Table size `N`: `k mod N` picks the entry.
const N: u64 = 32;

/// `2^(i/N)` rounded to the nearest `f64`, as bits, minus `i << 47` (`i / N` in the
/// exponent field, which `k << 47` adds back with the integer part of `k / N`).
static TABLE: [u64; N as usize] = [
    0x3ff0000000000000,
    0x3fefd9b0d3158574,
    0x3fefb5586cf9890f,
    0x3fef9301d0125b51,
    0x3fef72b83c7d517b,
    0x3fef54873168b9aa,
    0x3fef387a6e756238,
    0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715,
    0x3feef1a7373aa9cb,
    0x3feedea64c123422,
    0x3feece086061892d,
    0x3feebfdad5362a27,
    0x3feeb42b569d4f82,
    0x3feeab07dd485429,
    0x3feea47eb03a5585,
    0x3feea09e667f3bcd,
    0x3fee9f75e8ec5f74,
    0x3feea11473eb0187,
    0x3feea589994cce13,
    0x3feeace5422aa0db,
    0x3feeb737b0cdc5e5,
    0x3feec49182a3f090,
    0x3feed503b23e255d,
    0x3feee89f995ad3ad,
    0x3feeff76f2fb5e47,
    0x3fef199bdd85529c,
    0x3fef3720dcef9069,
    0x3fef5818dcfba487,
    0x3fef7c97337b9b5f,
    0x3fefa4afa2a490da,
    0x3fefd0765b6e4540,
];

/// `N / ln 2` (0x1.71547652b82fep+5).
const INV_LN2_N: u64 = 0x40471547652b82fe;
/// `2^52 + 2^51`: adding it rounds `x N / ln 2` to an integer held in the low bits.
const SHIFT: u64 = 0x4338000000000000;
/// The cubic's coefficients of `r^3`, `r^2` and `r` (`2^(r/N) - 1` on `|r| <= 1/2`).
const POLY: [u64; 3] = [0x3ebc6af84b912394, 0x3f2ebfce50fac4f3, 0x3f962e42ff0c52d6];

/// `|x| >= 88` (or NaN): the exponent field's top at and above which the special cases
/// are tested first.
const SPECIAL_TOP: u32 = 0x42b;
/// Above `ln(2^128)` the result overflows.
const OVERFLOW: u32 = 0x42b17217;
/// Below `ln(2^-150)` it rounds to zero.
const UNDERFLOW: u32 = 0xc2cff1b4;
/// Below `ln(2^-149)` (and above [`UNDERFLOW`]) glibc returns the smallest subnormal.
const MAY_UNDERFLOW: u32 = 0xc2ce8ecf;

/// The inputs whose result changes when any one of the five multiply-adds is unfused (of
/// every `f32`, each tried unfused in turn): only unfusing `r = x N / ln 2 - kd` changes
/// anything, these two, as bits `(x, exp(x))` (glibc's `__expf_fma` on them, and ours;
/// its plain variant gives the float below on both).
pub const ORDER_SENSITIVE: [(u32, u32); 2] = [(0x4202422f, 0x56fc9f1c), (0xc27c65d9, 0x11fa2993)];

/// `exp(x)`, the bits of glibc's `__expf_fma`.
pub fn exp(x: f32) -> f32 {
    match special(x) {
        Some(y) => y,
        None => core(f64::from(x)) as f32,
    }
}

/// `out[i] = exp(qs[i] - shift)` for every `i` (the subtraction in `f32`): a softmax's
/// exponentials, four lanes at a time at the AVX2 and AVX-512 levels.
pub fn exp_shifted(qs: &[f32], shift: f32, out: &mut [f32]) {
    assert_eq!(qs.len(), out.len(), "exp_shifted: lengths differ");
    #[cfg(target_arch = "x86_64")]
    {
        use crate::simd::Level;
        match crate::simd::level() {
            // SAFETY: `level` only returns a level the CPU runs; both have AVX2 and FMA.
            Level::Avx2 | Level::Avx512 => return unsafe { avx2::exp_shifted(qs, shift, out) },
            Level::Scalar if std::arch::is_x86_feature_detected!("fma") => {
                // SAFETY: the CPU has FMA.
                return unsafe { exp_shifted_fma(qs, shift, out) };
            }
            Level::Scalar => {}
        }
    }
    exp_shifted_body(qs, shift, out);
}

/// `out[i] = exp(xs[i])` for every `i`: [`exp_shifted`] by zero (`x - 0 = x` for every
/// `f32`, `-0` included).
pub fn exp_each(xs: &[f32], out: &mut [f32]) {
    exp_shifted(xs, 0.0, out);
}

/// [`exp_shifted`] with hardware fused multiply-adds (else `f64::mul_add` calls libm's
/// `fma`, for the same bits, slower).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
fn exp_shifted_fma(qs: &[f32], shift: f32, out: &mut [f32]) {
    exp_shifted_body(qs, shift, out);
}

/// The scalar [`exp_shifted`].
#[inline(always)]
fn exp_shifted_body(qs: &[f32], shift: f32, out: &mut [f32]) {
    for (y, &q) in out.iter_mut().zip(qs) {
        *y = exp(q - shift);
    }
}

/// glibc's results where `|x| >= 88` or `x` is NaN and they differ from the main path's;
/// `None` where the main path gives them.
#[inline(always)]
fn special(x: f32) -> Option<f32> {
    let bits = x.to_bits();
    if (bits >> 20) & 0x7ff < SPECIAL_TOP {
        return None;
    }
    if x == f32::NEG_INFINITY {
        Some(0.0)
    } else if !x.is_finite() {
        // NaN (made quiet) or +inf.
        Some(x + x)
    } else if x > f32::from_bits(OVERFLOW) {
        Some(f32::INFINITY)
    } else if x < f32::from_bits(UNDERFLOW) {
        Some(0.0)
    } else if x < f32::from_bits(MAY_UNDERFLOW) {
        Some(f32::from_bits(1))
    } else {
        None
    }
}

/// The main path on `xd = x as f64`, before the rounding to `f32`.
#[inline(always)]
fn core(xd: f64) -> f64 {
    let (inv, shift) = (f64::from_bits(INV_LN2_N), f64::from_bits(SHIFT));
    let c = POLY.map(f64::from_bits);
    let kd = inv.mul_add(xd, shift);
    let ki = kd.to_bits();
    let kd = kd - shift;
    let r = inv.mul_add(xd, -kd);
    let s = f64::from_bits(TABLE[(ki % N) as usize].wrapping_add(ki << 47));
    let z = c[0].mul_add(r, c[1]);
    let r2 = r * r;
    let y = c[2].mul_add(r, 1.0);
    z.mul_add(r2, y) * s
}

/// The main path on four lanes of `f64` (AVX2 and FMA): the scalar code's operations,
/// lane by lane.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{INV_LN2_N, POLY, SHIFT, SPECIAL_TOP, TABLE};
    use std::arch::x86_64::*;

    /// [`super::exp_shifted`] with four lanes per step, the scalar code on the last
    /// values and on a step with a special input.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn exp_shifted(qs: &[f32], shift: f32, out: &mut [f32]) {
        let (inv, sh) = (
            _mm256_set1_pd(f64::from_bits(INV_LN2_N)),
            _mm256_set1_pd(f64::from_bits(SHIFT)),
        );
        let c = POLY.map(|c| _mm256_set1_pd(f64::from_bits(c)));
        let one = _mm256_set1_pd(1.0);
        let low = _mm256_set1_epi64x(31);
        let top = _mm_set1_epi32(SPECIAL_TOP as i32 - 1);
        let shift4 = _mm_set1_ps(shift);
        let whole = qs.len() / 4 * 4;
        for (q4, o4) in qs[..whole]
            .chunks_exact(4)
            .zip(out[..whole].chunks_exact_mut(4))
        {
            // SAFETY: the chunks hold four values.
            let x = _mm_sub_ps(unsafe { _mm_loadu_ps(q4.as_ptr()) }, shift4);
            let abstop = _mm_and_si128(
                _mm_srli_epi32::<20>(_mm_castps_si128(x)),
                _mm_set1_epi32(0x7ff),
            );
            if _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpgt_epi32(abstop, top))) != 0 {
                super::exp_shifted_body(q4, shift, o4);
                continue;
            }
            let xd = _mm256_cvtps_pd(x);
            let kd = _mm256_fmadd_pd(inv, xd, sh);
            let ki = _mm256_castpd_si256(kd);
            let kd = _mm256_sub_pd(kd, sh);
            let r = _mm256_fmsub_pd(inv, xd, kd);
            // SAFETY: every index is `k mod 32`, within the table.
            let t = unsafe {
                _mm256_i64gather_epi64::<8>(TABLE.as_ptr().cast(), _mm256_and_si256(ki, low))
            };
            let s = _mm256_castsi256_pd(_mm256_add_epi64(t, _mm256_slli_epi64::<47>(ki)));
            let z = _mm256_fmadd_pd(c[0], r, c[1]);
            let r2 = _mm256_mul_pd(r, r);
            let y = _mm256_fmadd_pd(c[2], r, one);
            let y = _mm256_mul_pd(_mm256_fmadd_pd(z, r2, y), s);
            // SAFETY: as above.
            unsafe { _mm_storeu_ps(o4.as_mut_ptr(), _mm256_cvtpd_ps(y)) };
        }
        super::exp_shifted_body(&qs[whole..], shift, &mut out[whole..]);
    }
}

/// Whether this process's `f32::exp` is glibc's FMA variant (the tests' reference for
/// burn's `exp`): it gives [`ORDER_SENSITIVE`]'s bits. The inputs pass through
/// `black_box`: on constants the optimiser would evaluate `exp` at compile time, with
/// its own correctly rounded routine instead of the C library's.
#[cfg(test)]
pub(crate) fn libm_is_ours() -> bool {
    ORDER_SENSITIVE
        .iter()
        .all(|&(x, y)| std::hint::black_box(f32::from_bits(x)).exp().to_bits() == y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every level this CPU runs gives `f32::exp`'s bits on `xs` (NaN for NaN), and the
    /// vector lanes the scalar code's on `xs` shifted. Where the C library's `expf` is not
    /// glibc's FMA variant, only our levels are compared.
    fn check(xs: &[f32]) {
        let glibc = libm_is_ours();
        let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        let shift = 0.75;
        let (mut simd, mut shifted) = (vec![0.0f32; xs.len()], vec![0.0f32; xs.len()]);
        let vector = crate::simd::Level::Avx2.available();
        #[cfg(target_arch = "x86_64")]
        if vector {
            // SAFETY: the CPU runs AVX2 and FMA.
            unsafe {
                avx2::exp_shifted(xs, 0.0, &mut simd);
                avx2::exp_shifted(xs, shift, &mut shifted);
            }
        }
        for (i, &x) in xs.iter().enumerate() {
            let ours = exp(x);
            if glibc {
                assert!(
                    same(ours, x.exp()),
                    "exp({x:e}) = {ours:e}, glibc {:e}",
                    x.exp()
                );
            }
            if vector {
                assert!(
                    same(simd[i], ours),
                    "avx2 exp({x:e}) = {:e}, scalar {ours:e}",
                    simd[i]
                );
                let want = exp(x - shift);
                assert!(
                    same(shifted[i], want),
                    "avx2 exp({x:e} - {shift}) = {:e}, scalar {want:e}",
                    shifted[i]
                );
            }
        }
    }

    #[test]
    fn gives_the_fma_variants_bits_where_the_order_matters() {
        let xs: Vec<f32> = ORDER_SENSITIVE
            .iter()
            .map(|&(x, _)| f32::from_bits(x))
            .collect();
        for (&x, &(_, y)) in xs.iter().zip(&ORDER_SENSITIVE) {
            assert_eq!(exp(x).to_bits(), y, "exp({x:e})");
        }
        // In a vector's every lane, beside values of the losses' range.
        for lane in 0..4 {
            for &(x, y) in &ORDER_SENSITIVE {
                let mut qs = [-1.5f32, -0.25, -3.0, -0.5, -2.0];
                qs[lane] = f32::from_bits(x);
                let mut out = [0.0; 5];
                exp_shifted(&qs, 0.0, &mut out);
                assert_eq!(out[lane].to_bits(), y, "lane {lane}");
                for (o, q) in out.iter().zip(&qs) {
                    assert_eq!(o.to_bits(), exp(*q).to_bits());
                }
            }
        }
        check(&xs);
    }

    #[test]
    fn gives_glibcs_bits_on_a_sample_of_every_float() {
        // Every 4099th bit pattern (all signs, exponents, NaNs), and densely where the
        // losses call it: [-30, 0].
        let mut xs: Vec<f32> = (0..=u32::MAX / 4099)
            .map(|i| f32::from_bits(i * 4099))
            .collect();
        xs.extend((0..300_000).map(|i| -30.0 * i as f32 / 300_000.0));
        check(&xs);
    }

    /// Every `f32` (about 40 s on two cores, the vector path checked twice):
    /// `cargo test --release -- --ignored every_float`.
    #[test]
    #[ignore]
    fn gives_glibcs_bits_on_every_float() {
        use rayon::prelude::*;
        (0..1u64 << 20).into_par_iter().for_each(|block| {
            let xs: Vec<f32> = (0..4096)
                .map(|i| f32::from_bits((block << 12 | i) as u32))
                .collect();
            check(&xs);
        });
    }

    #[test]
    fn gives_glibcs_bits_at_the_special_cases() {
        let mut xs = vec![
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
        ];
        for b in [SPECIAL_TOP << 20, OVERFLOW, UNDERFLOW, MAY_UNDERFLOW] {
            for d in -3i32..=3 {
                let at = b.wrapping_add_signed(d);
                xs.extend([f32::from_bits(at), f32::from_bits(at ^ 0x8000_0000)]);
            }
        }
        check(&xs);
    }

    #[test]
    fn exp_shifted_covers_short_tails() {
        // Whole vectors of ordinary values first (the vector path with a shift), then a
        // vector with a special value and a tail.
        let qs = [
            0.5f32,
            -1.0,
            3.0,
            2.5,
            2.0,
            1.0,
            -200.0,
            f32::NAN,
            0.25,
            -4.0,
        ];
        for n in 0..=qs.len() {
            let mut out = vec![0.0; n];
            exp_shifted(&qs[..n], 3.0, &mut out);
            for (o, q) in out.iter().zip(&qs) {
                let want = exp(q - 3.0);
                assert!(o.to_bits() == want.to_bits() || (o.is_nan() && want.is_nan()));
            }
        }
    }
}
