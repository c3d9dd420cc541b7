//! The x86-64 levels: AVX2 (`__m256`) and AVX-512 (`__m512`) lanes, and the assembly of
//! the forward and input-gradient products' main tiles.

use super::Lanes;
use std::arch::x86_64::*;

/// One step of [`linear_6x2`]: the two vectors of `w`'s row at `[{wp}$w]` times each
/// of the six values at `[$b..]`, broadcast, added to the twelve accumulators with one
/// rounding each.
macro_rules! step_6x2 {
    ($w:literal, $b0:literal, $b1:literal, $b2:literal, $b3:literal, $b4:literal,
     $b5:literal) => {
        concat! {
            "vmovups {w0}, [{wp}", $w, "]\n",
            "vmovups {w1}, [{wp}", $w, " + 32]\n",
            "vbroadcastss {b}, [", $b0, "]\n",
            "vfmadd231ps {a00}, {b}, {w0}\n", "vfmadd231ps {a01}, {b}, {w1}\n",
            "vbroadcastss {b}, [", $b1, "]\n",
            "vfmadd231ps {a10}, {b}, {w0}\n", "vfmadd231ps {a11}, {b}, {w1}\n",
            "vbroadcastss {b}, [", $b2, "]\n",
            "vfmadd231ps {a20}, {b}, {w0}\n", "vfmadd231ps {a21}, {b}, {w1}\n",
            "vbroadcastss {b}, [", $b3, "]\n",
            "vfmadd231ps {a30}, {b}, {w0}\n", "vfmadd231ps {a31}, {b}, {w1}\n",
            "vbroadcastss {b}, [", $b4, "]\n",
            "vfmadd231ps {a40}, {b}, {w0}\n", "vfmadd231ps {a41}, {b}, {w1}\n",
            "vbroadcastss {b}, [", $b5, "]\n",
            "vfmadd231ps {a50}, {b}, {w0}\n", "vfmadd231ps {a51}, {b}, {w1}\n",
        }
    };
}

/// One step of [`linear_6x4`], as [`step_6x2`] with four AVX-512 vectors, in fixed
/// registers: the sums of row `r` in `zmm(4r)..zmm(4r + 3)`, `w`'s row in
/// `zmm24..zmm27`, the broadcast in `zmm28` (with `zmm_reg` operands, the registers
/// LLVM allocated past `zmm15` came out in the template as general registers' names,
/// `R28BH`, `r16d`, and did not assemble).
macro_rules! step_6x4 {
    ($w:literal, $b0:literal, $b1:literal, $b2:literal, $b3:literal, $b4:literal,
     $b5:literal) => {
        concat! {
            "vmovups zmm24, [{wp}", $w, "]\n",
            "vmovups zmm25, [{wp}", $w, " + 64]\n",
            "vmovups zmm26, [{wp}", $w, " + 128]\n",
            "vmovups zmm27, [{wp}", $w, " + 192]\n",
            "vbroadcastss zmm28, [", $b0, "]\n",
            "vfmadd231ps zmm0, zmm28, zmm24\n", "vfmadd231ps zmm1, zmm28, zmm25\n",
            "vfmadd231ps zmm2, zmm28, zmm26\n", "vfmadd231ps zmm3, zmm28, zmm27\n",
            "vbroadcastss zmm28, [", $b1, "]\n",
            "vfmadd231ps zmm4, zmm28, zmm24\n", "vfmadd231ps zmm5, zmm28, zmm25\n",
            "vfmadd231ps zmm6, zmm28, zmm26\n", "vfmadd231ps zmm7, zmm28, zmm27\n",
            "vbroadcastss zmm28, [", $b2, "]\n",
            "vfmadd231ps zmm8, zmm28, zmm24\n", "vfmadd231ps zmm9, zmm28, zmm25\n",
            "vfmadd231ps zmm10, zmm28, zmm26\n", "vfmadd231ps zmm11, zmm28, zmm27\n",
            "vbroadcastss zmm28, [", $b3, "]\n",
            "vfmadd231ps zmm12, zmm28, zmm24\n", "vfmadd231ps zmm13, zmm28, zmm25\n",
            "vfmadd231ps zmm14, zmm28, zmm26\n", "vfmadd231ps zmm15, zmm28, zmm27\n",
            "vbroadcastss zmm28, [", $b4, "]\n",
            "vfmadd231ps zmm16, zmm28, zmm24\n", "vfmadd231ps zmm17, zmm28, zmm25\n",
            "vfmadd231ps zmm18, zmm28, zmm26\n", "vfmadd231ps zmm19, zmm28, zmm27\n",
            "vbroadcastss zmm28, [", $b5, "]\n",
            "vfmadd231ps zmm20, zmm28, zmm24\n", "vfmadd231ps zmm21, zmm28, zmm25\n",
            "vfmadd231ps zmm22, zmm28, zmm26\n", "vfmadd231ps zmm23, zmm28, zmm27\n",
        }
    };
}

/// The loop of a 6-row tile over `k` steps, each step `$step`: four steps per
/// iteration, then the last `k % 4` one at a time. Row `r`'s values are read at
/// `[{x<r>} + {kk}*4]` for `r` in `0..6` (one index for all six), `w`'s rows at `{wp}`
/// (stride `{ps}` bytes); `$operands` are the tile's vector registers.
macro_rules! tile_loop {
    ($step:ident, $x:expr, $k:expr, $w:expr, $p:expr, $($operands:tt)*) => {
        std::arch::asm!(
            "test {n4}, {n4}",
            "jz 3f",
            "2:",
            $step!("", "{x0} + {kk}*4", "{x1} + {kk}*4", "{x2} + {kk}*4",
                "{x3} + {kk}*4", "{x4} + {kk}*4", "{x5} + {kk}*4"),
            $step!(" + {ps}", "{x0} + {kk}*4 + 4", "{x1} + {kk}*4 + 4",
                "{x2} + {kk}*4 + 4", "{x3} + {kk}*4 + 4", "{x4} + {kk}*4 + 4",
                "{x5} + {kk}*4 + 4"),
            $step!(" + {ps}*2", "{x0} + {kk}*4 + 8", "{x1} + {kk}*4 + 8",
                "{x2} + {kk}*4 + 8", "{x3} + {kk}*4 + 8", "{x4} + {kk}*4 + 8",
                "{x5} + {kk}*4 + 8"),
            $step!(" + {p3}", "{x0} + {kk}*4 + 12", "{x1} + {kk}*4 + 12",
                "{x2} + {kk}*4 + 12", "{x3} + {kk}*4 + 12", "{x4} + {kk}*4 + 12",
                "{x5} + {kk}*4 + 12"),
            "lea {wp}, [{wp} + {ps}*4]",
            "add {kk}, 4",
            "dec {n4}",
            "jnz 2b",
            "3:",
            "test {n1}, {n1}",
            "jz 4f",
            "5:",
            $step!("", "{x0} + {kk}*4", "{x1} + {kk}*4", "{x2} + {kk}*4",
                "{x3} + {kk}*4", "{x4} + {kk}*4", "{x5} + {kk}*4"),
            "add {wp}, {ps}",
            "inc {kk}",
            "dec {n1}",
            "jnz 5b",
            "4:",
            kk = inout(reg) 0usize => _,
            n4 = inout(reg) $k / 4 => _,
            n1 = inout(reg) $k % 4 => _,
            x0 = in(reg) $x[0],
            x1 = in(reg) $x[1],
            x2 = in(reg) $x[2],
            x3 = in(reg) $x[3],
            x4 = in(reg) $x[4],
            x5 = in(reg) $x[5],
            wp = inout(reg) $w => _,
            ps = in(reg) $p * 4,
            p3 = in(reg) $p * 12,
            $($operands)*
            options(nostack, readonly),
        )
    };
}

/// `acc[r][v] = fma(x[r][kk], w[kk][v], acc[r][v])` for `kk` in `0..k`, in order:
/// the loop of [`super::linear_tile`] for 6 rows by 2 AVX2 vectors. `x[r]` points to
/// row `r`'s first value, `w` to the tile's first column (row stride `p`).
///
/// In assembly because the compiler's loop spent eight integer operations per step
/// beside the twelve multiply-adds (five deriving the six rows' addresses anew),
/// some of them on the multiply-add ports; here the rows share one index and four
/// steps run per iteration, three micro-operations of loop control for the four.
///
/// # Safety
/// The CPU must have AVX2 and FMA; `x[r][..k]` and `w`'s `k` rows of 16 values must
/// be readable.
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn linear_6x2(
    x: [*const f32; 6],
    k: usize,
    w: *const f32,
    p: usize,
    acc: &mut [[__m256; 2]; 6],
) {
    // SAFETY: the caller guarantees the CPU features and the reads; nothing is
    // written but the accumulators.
    unsafe {
        tile_loop!(step_6x2, x, k, w, p,
            w0 = out(ymm_reg) _,
            w1 = out(ymm_reg) _,
            b = out(ymm_reg) _,
            a00 = inout(ymm_reg) acc[0][0],
            a01 = inout(ymm_reg) acc[0][1],
            a10 = inout(ymm_reg) acc[1][0],
            a11 = inout(ymm_reg) acc[1][1],
            a20 = inout(ymm_reg) acc[2][0],
            a21 = inout(ymm_reg) acc[2][1],
            a30 = inout(ymm_reg) acc[3][0],
            a31 = inout(ymm_reg) acc[3][1],
            a40 = inout(ymm_reg) acc[4][0],
            a41 = inout(ymm_reg) acc[4][1],
            a50 = inout(ymm_reg) acc[5][0],
            a51 = inout(ymm_reg) acc[5][1],
        );
    }
}

/// [`linear_6x2`] for 6 rows by 4 AVX-512 vectors.
///
/// # Safety
/// The CPU must have AVX-512F; `x[r][..k]` and `w`'s `k` rows of 64 values must be
/// readable.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn linear_6x4(
    x: [*const f32; 6],
    k: usize,
    w: *const f32,
    p: usize,
    acc: &mut [[__m512; 4]; 6],
) {
    // SAFETY: as in `linear_6x2`.
    unsafe {
        tile_loop!(step_6x4, x, k, w, p,
            out("zmm24") _,
            out("zmm25") _,
            out("zmm26") _,
            out("zmm27") _,
            out("zmm28") _,
            inout("zmm0") acc[0][0],
            inout("zmm1") acc[0][1],
            inout("zmm2") acc[0][2],
            inout("zmm3") acc[0][3],
            inout("zmm4") acc[1][0],
            inout("zmm5") acc[1][1],
            inout("zmm6") acc[1][2],
            inout("zmm7") acc[1][3],
            inout("zmm8") acc[2][0],
            inout("zmm9") acc[2][1],
            inout("zmm10") acc[2][2],
            inout("zmm11") acc[2][3],
            inout("zmm12") acc[3][0],
            inout("zmm13") acc[3][1],
            inout("zmm14") acc[3][2],
            inout("zmm15") acc[3][3],
            inout("zmm16") acc[4][0],
            inout("zmm17") acc[4][1],
            inout("zmm18") acc[4][2],
            inout("zmm19") acc[4][3],
            inout("zmm20") acc[5][0],
            inout("zmm21") acc[5][1],
            inout("zmm22") acc[5][2],
            inout("zmm23") acc[5][3],
        );
    }
}

/// [`Lanes`] for one x86 vector type from its intrinsics; `keep` computes
/// `keep_positive` from `s` (the value) and `g` (the gate).
macro_rules! lanes {
    ($t:ty, $w:expr, $zero:ident, $set1:ident, $load:ident, $store:ident, $fma:ident,
     $add:ident, |$s:ident, $g:ident| $keep:expr) => {
        impl Lanes for $t {
            const W: usize = $w;
            #[inline(always)]
            unsafe fn zero() -> Self {
                unsafe { $zero() }
            }
            #[inline(always)]
            unsafe fn splat(x: f32) -> Self {
                unsafe { $set1(x) }
            }
            #[inline(always)]
            unsafe fn load(p: *const f32) -> Self {
                unsafe { $load(p) }
            }
            #[inline(always)]
            unsafe fn store(self, p: *mut f32) {
                unsafe { $store(p, self) }
            }
            #[inline(always)]
            unsafe fn fma(self, a: Self, b: Self) -> Self {
                unsafe { $fma(a, b, self) }
            }
            #[inline(always)]
            unsafe fn add(self, b: Self) -> Self {
                unsafe { $add(self, b) }
            }
            #[inline(always)]
            unsafe fn keep_positive(self, gate: Self) -> Self {
                let ($s, $g) = (self, gate);
                unsafe { $keep }
            }
        }
    };
}

// Not (gate <= 0), unordered: true for NaN.
lanes!(
    __m256,
    8,
    _mm256_setzero_ps,
    _mm256_set1_ps,
    _mm256_loadu_ps,
    _mm256_storeu_ps,
    _mm256_fmadd_ps,
    _mm256_add_ps,
    |s, g| _mm256_and_ps(s, _mm256_cmp_ps::<_CMP_NLE_UQ>(g, _mm256_setzero_ps()))
);
lanes!(
    __m512,
    16,
    _mm512_setzero_ps,
    _mm512_set1_ps,
    _mm512_loadu_ps,
    _mm512_storeu_ps,
    _mm512_fmadd_ps,
    _mm512_add_ps,
    |s, g| _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_NLE_UQ>(g, _mm512_setzero_ps()), s)
);
