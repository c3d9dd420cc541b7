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

/// One SIMD vector of `f32` lanes and the operations the kernels use.
trait Lanes: Copy + 'static {
    const W: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: f32) -> Self;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn store(self, p: *mut f32);
    /// `a * b + self`, rounded once.
    unsafe fn fma(self, a: Self, b: Self) -> Self;
    unsafe fn add(self, b: Self) -> Self;
    /// `self` where `gate > 0` or `gate` is NaN, else 0.
    unsafe fn keep_positive(self, gate: Self) -> Self;
}

impl Lanes for f32 {
    const W: usize = 1;
    unsafe fn zero() -> Self {
        0.0
    }
    unsafe fn splat(x: f32) -> Self {
        x
    }
    unsafe fn load(p: *const f32) -> Self {
        unsafe { *p }
    }
    unsafe fn store(self, p: *mut f32) {
        unsafe { *p = self }
    }
    unsafe fn fma(self, a: Self, b: Self) -> Self {
        a.mul_add(b, self)
    }
    unsafe fn add(self, b: Self) -> Self {
        self + b
    }
    unsafe fn keep_positive(self, gate: Self) -> Self {
        if gate.is_nan() || gate > 0.0 {
            self
        } else {
            0.0
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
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
}

/// `R` rows by `V` vectors of [`linear`]'s output, starting at row `r0`, column `c0`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn linear_tile<S: Lanes, const R: usize, const V: usize>(
    x: *const f32,
    sx: usize,
    k: usize,
    w: *const f32,
    p: usize,
    epi: Epilogue,
    out: *mut f32,
    r0: usize,
    c0: usize,
) {
    unsafe {
        let mut acc = [[S::zero(); V]; R];
        let row = |r: usize| x.add((r0 + r) * sx);
        // The main tiles' chains in assembly ([`x86::linear_6x2`], [`x86::linear_6x4`]),
        // the others here.
        #[cfg(target_arch = "x86_64")]
        let done = {
            let any = &mut acc as &mut dyn std::any::Any;
            if let Some(acc) = any.downcast_mut() {
                x86::linear_6x2(std::array::from_fn(row), k, w.add(c0), p, acc);
                true
            } else if let Some(acc) = any.downcast_mut() {
                x86::linear_6x4(std::array::from_fn(row), k, w.add(c0), p, acc);
                true
            } else {
                false
            }
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = false;
        if !done {
            for kk in 0..k {
                let wrow = w.add(kk * p + c0);
                let wv: [S; V] = std::array::from_fn(|v| S::load(wrow.add(v * S::W)));
                for r in 0..R {
                    let xb = S::splat(*row(r).add(kk));
                    for v in 0..V {
                        acc[r][v] = acc[r][v].fma(xb, wv[v]);
                    }
                }
            }
        }
        for r in 0..R {
            for v in 0..V {
                let c = c0 + v * S::W;
                let y = match epi {
                    Epilogue::Plain => acc[r][v],
                    Epilogue::Bias(b) => acc[r][v].add(S::load(b.as_ptr().add(c))),
                    Epilogue::BiasRelu(b) => {
                        let y = acc[r][v].add(S::load(b.as_ptr().add(c)));
                        y.keep_positive(y)
                    }
                    Epilogue::ReluMask(act) => {
                        acc[r][v].keep_positive(S::load(act.as_ptr().add((r0 + r) * p + c)))
                    }
                };
                y.store(out.add((r0 + r) * p + c));
            }
        }
    }
}

/// [`linear`] over columns `cols` in groups of `V` vectors, rows in tiles of `R`. Each row
/// tile runs every column group before the next (its rows of `x` stay in the L1 cache),
/// so `x` streams through the cache once, not once per group.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn linear_groups<S: Lanes, const R: usize, const V: usize>(
    x: &[f32],
    sx: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    p: usize,
    epi: Epilogue,
    out: &mut [f32],
    cols: Range<usize>,
) {
    let (x, w, o) = (x.as_ptr(), w.as_ptr(), out.as_mut_ptr());
    let groups = cols.step_by(V * S::W);
    let mut r0 = 0;
    while r0 + R <= rows {
        for c0 in groups.clone() {
            unsafe { linear_tile::<S, R, V>(x, sx, k, w, p, epi, o, r0, c0) };
        }
        r0 += R;
    }
    // The last rows in tiles of 4 and 2 before single ones, whose one or two chains per
    // vector would wait on the fused multiply-add's latency.
    if R > 4 && r0 + 4 <= rows {
        for c0 in groups.clone() {
            unsafe { linear_tile::<S, 4, V>(x, sx, k, w, p, epi, o, r0, c0) };
        }
        r0 += 4;
    }
    if R > 2 && r0 + 2 <= rows {
        for c0 in groups.clone() {
            unsafe { linear_tile::<S, 2, V>(x, sx, k, w, p, epi, o, r0, c0) };
        }
        r0 += 2;
    }
    while r0 < rows {
        for c0 in groups.clone() {
            unsafe { linear_tile::<S, 1, V>(x, sx, k, w, p, epi, o, r0, c0) };
        }
        r0 += 1;
    }
}

/// The body of [`linear`] for vectors `S`: `R1 x V1` tiles over the widest column
/// groups, `R2 x V2` tiles (one [`LANES`] group) over the rest.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn linear_body<
    S: Lanes,
    const R1: usize,
    const V1: usize,
    const R2: usize,
    const V2: usize,
>(
    x: &[f32],
    sx: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    p: usize,
    epi: Epilogue,
    out: &mut [f32],
) {
    let wide = p / (V1 * S::W) * (V1 * S::W);
    unsafe {
        linear_groups::<S, R1, V1>(x, sx, rows, k, w, p, epi, out, 0..wide);
        linear_groups::<S, R2, V2>(x, sx, rows, k, w, p, epi, out, wide..p);
    }
}

/// `out = epi(x W)` for `x` `rows x k` (row stride `sx`), `W` `k x p` and `out`
/// `rows x p`: each element is the chain `fma(x[r][k-1], W[k-1][c], .. fma(x[r][0],
/// W[0][c], 0))`, then the epilogue.
#[allow(clippy::too_many_arguments)]
pub fn linear(
    x: &[f32],
    sx: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    p: usize,
    epi: Epilogue,
    out: &mut [f32],
) {
    assert!(
        (p.is_multiple_of(LANES) && k <= sx) || rows == 0,
        "linear: bad shape"
    );
    assert!(
        rows == 0 || x.len() >= (rows - 1) * sx + k,
        "linear: x too short"
    );
    assert!(
        w.len() >= k * p && out.len() >= rows * p,
        "linear: W or out too short"
    );
    match epi {
        Epilogue::Plain => {}
        Epilogue::Bias(b) | Epilogue::BiasRelu(b) => assert!(b.len() >= p),
        Epilogue::ReluMask(a) => assert!(a.len() >= rows * p),
    }
    // SAFETY: the shapes are checked above.
    unsafe { linear_at(level(), x, sx, rows, k, w, p, epi, out) }
}

/// [`linear`] at `level`.
///
/// # Safety
/// The shapes must pass [`linear`]'s checks.
#[allow(clippy::too_many_arguments)]
unsafe fn linear_at(
    level: Level,
    x: &[f32],
    sx: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    p: usize,
    epi: Epilogue,
    out: &mut [f32],
) {
    assert!(level.available(), "{level} does not run here");
    // SAFETY: the caller checked the shapes; the level runs on this CPU (asserted).
    unsafe {
        match level {
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => linear_v4(x, sx, rows, k, w, p, epi, out),
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => linear_v3(x, sx, rows, k, w, p, epi, out),
            #[cfg(target_arch = "x86_64")]
            _ if has_fma() => linear_fma(x, sx, rows, k, w, p, epi, out),
            _ => linear_body::<f32, 1, 16, 1, 16>(x, sx, rows, k, w, p, epi, out),
        }
    }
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

target_entry!(linear_v4, "avx2,fma,avx512f,avx512vl", linear_body::<__m512, 6, 4, 8, 1>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));
target_entry!(linear_v3, "avx2,fma", linear_body::<__m256, 6, 2, 6, 2>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));
target_entry!(linear_fma, "fma", linear_body::<f32, 1, 16, 1, 16>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));

/// Whether the CPU fuses multiply-adds in hardware. The scalar level's code then runs
/// with the `fma` target feature: without it every `f32::mul_add` is a call into libm's
/// software `fmaf`, for the same bits (`tests/numerics.rs` took ten times as long).
#[cfg(target_arch = "x86_64")]
fn has_fma() -> bool {
    std::arch::is_x86_feature_detected!("fma")
}

/// Rows of a weight gradient's block are summed this many at a time: a chunk's rows of
/// `a` and `d` (64-wide: 16 KB each) stay in the L1 cache together while every tile of
/// the output runs over them (128 rows measured slower at AVX2).
const GRAM_CHUNK: usize = 64;

/// `R` rows (`i0..`) by `V` vectors (from column `c0`) of `a^T d` over the first `rows`
/// rows of `a` and `d`, added to the chains in `chain` (`m x p`, the output's layout) when
/// `resume`, else from zero, and stored back there.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gram_tile<S: Lanes, const R: usize, const V: usize>(
    a: *const f32,
    sa: usize,
    d: *const f32,
    p: usize,
    rows: usize,
    chain: *mut f32,
    resume: bool,
    i0: usize,
    c0: usize,
) {
    unsafe {
        let at = |i: usize, v: usize| (i0 + i) * p + c0 + v * S::W;
        let mut acc = [[S::zero(); V]; R];
        if resume {
            for (i, acc) in acc.iter_mut().enumerate() {
                for (v, acc) in acc.iter_mut().enumerate() {
                    *acc = S::load(chain.add(at(i, v)));
                }
            }
        }
        for r in 0..rows {
            let drow = d.add(r * p + c0);
            let dv: [S; V] = std::array::from_fn(|v| S::load(drow.add(v * S::W)));
            for i in 0..R {
                let ab = S::splat(*a.add(r * sa + i0 + i));
                for v in 0..V {
                    acc[i][v] = acc[i][v].fma(ab, dv[v]);
                }
            }
        }
        for (i, acc) in acc.iter().enumerate() {
            for (v, acc) in acc.iter().enumerate() {
                acc.store(chain.add(at(i, v)));
            }
        }
    }
}

/// The body of [`WeightGradient::add`] for vectors `S` (tiles as in [`linear_body`]): the
/// rows in chunks of [`GRAM_CHUNK`], whose sums the next chunk's chains go on from (a
/// chain's value is an `f32` between any two steps, so the sums are the same).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gram_body<
    S: Lanes,
    const R1: usize,
    const V1: usize,
    const R2: usize,
    const V2: usize,
>(
    a: &[f32],
    sa: usize,
    m: usize,
    d: &[f32],
    p: usize,
    rows: usize,
    chain: &mut [f32],
    resume: bool,
) {
    let wide = p / (V1 * S::W) * (V1 * S::W);
    let (a, d, chain) = (a.as_ptr(), d.as_ptr(), chain.as_mut_ptr());
    for start in (0..rows).step_by(GRAM_CHUNK) {
        let n = GRAM_CHUNK.min(rows - start);
        let (a, d, resume) = unsafe { (a.add(start * sa), d.add(start * p), resume || start > 0) };
        unsafe {
            gram_groups::<S, R1, V1>(a, sa, m, d, p, n, chain, resume, 0..wide);
            gram_groups::<S, R2, V2>(a, sa, m, d, p, n, chain, resume, wide..p);
        }
    }
}

/// One chunk of [`gram_body`] over columns `cols` in groups of `V` vectors, the rows of
/// the output in tiles of `R`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gram_groups<S: Lanes, const R: usize, const V: usize>(
    a: *const f32,
    sa: usize,
    m: usize,
    d: *const f32,
    p: usize,
    rows: usize,
    chain: *mut f32,
    resume: bool,
    cols: Range<usize>,
) {
    for c0 in cols.step_by(V * S::W) {
        let mut i0 = 0;
        while i0 + R <= m {
            unsafe { gram_tile::<S, R, V>(a, sa, d, p, rows, chain, resume, i0, c0) };
            i0 += R;
        }
        // As in `linear_groups`.
        if R > 4 && i0 + 4 <= m {
            unsafe { gram_tile::<S, 4, V>(a, sa, d, p, rows, chain, resume, i0, c0) };
            i0 += 4;
        }
        if R > 2 && i0 + 2 <= m {
            unsafe { gram_tile::<S, 2, V>(a, sa, d, p, rows, chain, resume, i0, c0) };
            i0 += 2;
        }
        while i0 < m {
            unsafe { gram_tile::<S, 1, V>(a, sa, d, p, rows, chain, resume, i0, c0) };
            i0 += 1;
        }
    }
}

/// A weight gradient `a^T d` (`m x p`) summed as `gemm` sums it: one chain of fused
/// multiply-adds from zero per block of rows (disjoint, not empty, each at most
/// [`ROW_BLOCK`] rows), the blocks' sums added one after the other in the order given.
/// Its rows come in order, a few at a time ([`WeightGradient::add`]), so that a caller
/// can hand each part over while it is still in the cache (the backward pass computes
/// `d` part by part).
/// Rows left out of every block are rows whose `d` is zero: their terms would add nothing
/// (a chain from `+0` never holds `-0`), as long as their `a` is finite (`inf * 0` is NaN
/// in the full product; only a run that has already diverged has infinite activations).
pub struct WeightGradient {
    m: usize,
    p: usize,
    /// The blocks, first row first.
    sorted: Vec<Range<usize>>,
    /// Each block's place (of `sorted`) in the order its sums are added.
    place: Vec<usize>,
    /// The block being added (of `sorted`) and the row its next part starts at.
    current: usize,
    next: usize,
    /// The chains of the block being added (empty until needed).
    chain: Vec<f32>,
    /// The sums of the first `folded` blocks (in the order given) added.
    sum: Vec<f32>,
    folded: usize,
    /// Finished blocks whose turn has not come, with their places (none when the blocks
    /// come in row order).
    waiting: Vec<(usize, Vec<f32>)>,
}

impl WeightGradient {
    /// An empty gradient of `m x p` (`p` a multiple of [`LANES`]) over `blocks`, whose
    /// sums are added in the order given.
    pub fn new(m: usize, p: usize, blocks: &[Range<usize>]) -> Self {
        assert!(p.is_multiple_of(LANES), "WeightGradient: bad shape");
        let mut by_start: Vec<usize> = (0..blocks.len()).collect();
        by_start.sort_by_key(|&b| blocks[b].start);
        let sorted: Vec<Range<usize>> = by_start.iter().map(|&b| blocks[b].clone()).collect();
        assert!(
            sorted.windows(2).all(|w| w[0].end <= w[1].start),
            "WeightGradient: blocks overlap"
        );
        assert!(
            blocks.iter().all(|b| b.start < b.end),
            "WeightGradient: an empty block"
        );
        Self {
            m,
            p,
            next: sorted.first().map_or(0, |b| b.start),
            current: 0,
            sorted,
            place: by_start,
            chain: Vec::new(),
            sum: Vec::new(),
            folded: 0,
            waiting: Vec::new(),
        }
    }

    /// Adds the terms of rows `rows`, the next rows of the blocks in row order (a part of
    /// one block): `a` holds their rows of `a` (row stride `sa`, `m` used), `d` theirs of
    /// `d` (row stride `p`). [`row_parts`] cuts the blocks into such parts.
    pub fn add(&mut self, a: &[f32], sa: usize, d: &[f32], rows: Range<usize>) {
        self.add_at(Some(level()), a, sa, d, rows);
    }

    /// [`WeightGradient::add`] at `level` (`None`: the plain code, compiled without target
    /// features, which the tests compare every level with).
    fn add_at(
        &mut self,
        level: Option<Level>,
        a: &[f32],
        sa: usize,
        d: &[f32],
        rows: Range<usize>,
    ) {
        let (m, p, n) = (self.m, self.p, rows.len());
        let block = self
            .sorted
            .get(self.current)
            .cloned()
            .expect("WeightGradient::add: every block's rows are added");
        assert!(
            rows.start == self.next && rows.start < rows.end && rows.end <= block.end,
            "WeightGradient::add: rows {rows:?} are not the next part of block {block:?} (at {})",
            self.next
        );
        assert!(
            m <= sa && a.len() >= (n - 1) * sa + m && d.len() >= n * p,
            "WeightGradient::add: a or d too short"
        );
        let resume = rows.start > block.start;
        if self.chain.is_empty() {
            self.chain = vec![0.0; m * p];
        }
        let chain = &mut self.chain;
        // SAFETY: the shapes are checked above.
        unsafe {
            match level {
                Some(l) => gram_at(l, a, sa, m, d, p, n, chain, resume),
                None => gram_body::<f32, 1, 16, 1, 16>(a, sa, m, d, p, n, chain, resume),
            }
        };
        self.next = rows.end;
        if rows.end == block.end {
            let place = self.place[self.current];
            let sums = std::mem::take(&mut self.chain);
            self.waiting.push((place, sums));
            // Add every finished block whose turn has come (at once, when the blocks come
            // in row order).
            while let Some(i) = self.waiting.iter().position(|w| w.0 == self.folded) {
                let (_, sums) = self.waiting.swap_remove(i);
                if self.folded == 0 {
                    self.sum = sums;
                } else {
                    for (o, s) in self.sum.iter_mut().zip(&sums) {
                        *o += s;
                    }
                    // Its buffer holds the next block's chains.
                    self.chain = sums;
                }
                self.folded += 1;
            }
            self.current += 1;
            self.next = self.sorted.get(self.current).map_or(block.end, |b| b.start);
        }
    }

    /// The gradient, `m x p`: the blocks' sums added in the order given.
    pub fn finish(self) -> Vec<f32> {
        assert_eq!(
            self.folded,
            self.sorted.len(),
            "WeightGradient::finish: rows not added"
        );
        if self.sorted.is_empty() {
            vec![0.0; self.m * self.p]
        } else {
            self.sum
        }
    }
}

/// `blocks` (disjoint) cut into parts of at most `len` rows, first row first, none across
/// a block's end: the parts [`WeightGradient::add`] takes.
pub fn row_parts(blocks: &[Range<usize>], len: usize) -> Vec<Range<usize>> {
    let mut sorted = blocks.to_vec();
    sorted.sort_by_key(|b| b.start);
    sorted
        .iter()
        .flat_map(|b| {
            (b.start..b.end)
                .step_by(len)
                .map(move |s| s..(s + len).min(b.end))
        })
        .collect()
}

/// `out = a^T d` (a weight gradient) for `a` `rows x m` (row stride `sa`), `d`
/// `rows x p` and `out` `m x p`, summed over `blocks` as [`WeightGradient`] sums it.
pub fn transpose_times(
    a: &[f32],
    sa: usize,
    m: usize,
    d: &[f32],
    p: usize,
    blocks: &[Range<usize>],
    out: &mut [f32],
) {
    assert!(out.len() >= m * p, "transpose_times: out too short");
    let mut g = WeightGradient::new(m, p, blocks);
    for rows in row_parts(blocks, ROW_BLOCK) {
        let (a, d) = (a.get(rows.start * sa..), d.get(rows.start * p..));
        g.add(
            a.expect("transpose_times: a too short"),
            sa,
            d.expect("transpose_times: d too short"),
            rows,
        );
    }
    out[..m * p].copy_from_slice(&g.finish());
}

/// [`WeightGradient::add`]'s sums at `level`.
///
/// # Safety
/// The shapes must pass [`WeightGradient::add`]'s checks.
#[allow(clippy::too_many_arguments)]
unsafe fn gram_at(
    level: Level,
    a: &[f32],
    sa: usize,
    m: usize,
    d: &[f32],
    p: usize,
    rows: usize,
    chain: &mut [f32],
    resume: bool,
) {
    assert!(level.available(), "{level} does not run here");
    // SAFETY: as in `linear_at`.
    unsafe {
        match level {
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => gram_v4(a, sa, m, d, p, rows, chain, resume),
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => gram_v3(a, sa, m, d, p, rows, chain, resume),
            #[cfg(target_arch = "x86_64")]
            _ if has_fma() => gram_fma(a, sa, m, d, p, rows, chain, resume),
            _ => gram_body::<f32, 1, 16, 1, 16>(a, sa, m, d, p, rows, chain, resume),
        }
    }
}

target_entry!(gram_v4, "avx2,fma,avx512f,avx512vl", gram_body::<__m512, 4, 4, 8, 1>,
    (a: &[f32], sa: usize, m: usize, d: &[f32], p: usize, rows: usize, chain: &mut [f32],
     resume: bool));
target_entry!(gram_v3, "avx2,fma", gram_body::<__m256, 6, 2, 6, 2>,
    (a: &[f32], sa: usize, m: usize, d: &[f32], p: usize, rows: usize, chain: &mut [f32],
     resume: bool));
target_entry!(gram_fma, "fma", gram_body::<f32, 1, 16, 1, 16>,
    (a: &[f32], sa: usize, m: usize, d: &[f32], p: usize, rows: usize, chain: &mut [f32],
     resume: bool));

/// `sums[c] += d[r][c]` for each of `rows` rows in order (from zero: burn-flex's
/// `sum_dim` over rows, a bias gradient; a running sum is an `f32` between rows, so adding
/// the rows part by part gives the same bits), for `d` with row stride `p`, a multiple of
/// [`LANES`].
pub fn add_column_sums(d: &[f32], p: usize, rows: usize, sums: &mut [f32]) {
    assert!(p.is_multiple_of(LANES), "add_column_sums: bad shape");
    column_sums_at(&d[..rows * p], p, &mut sums[..p]);
}

crate::simd::leveled! {
    /// [`column_sums_body`] at the [`crate::simd::level`] (element-wise adds in row order:
    /// the same bits at every level).
    fn column_sums_at<>(d: &[f32], p: usize, sums: &mut [f32]) = column_sums_body;
}

/// The body of [`add_column_sums`]: 64 columns at a time where there are (at AVX2 eight
/// vectors of sums in flight rather than one waiting on its last add), then 16.
#[inline(always)]
fn column_sums_body(d: &[f32], p: usize, sums: &mut [f32]) {
    let mut c0 = 0;
    while c0 + 64 <= p {
        column_sums_of::<64>(d, p, c0, sums);
        c0 += 64;
    }
    while c0 < p {
        column_sums_of::<LANES>(d, p, c0, sums);
        c0 += LANES;
    }
}

/// [`add_column_sums`] of the `W` columns from `c0`.
#[inline(always)]
fn column_sums_of<const W: usize>(d: &[f32], p: usize, c0: usize, sums: &mut [f32]) {
    let mut acc: [f32; W] = sums[c0..c0 + W].try_into().expect("W sums");
    for row in d.chunks_exact(p) {
        for (a, v) in acc.iter_mut().zip(&row[c0..c0 + W]) {
            *a += v;
        }
    }
    sums[c0..c0 + W].copy_from_slice(&acc);
}

/// The blocks [`transpose_times`] sums for `active`, the sorted original indices of the
/// rows kept (compacted to `0..active.len()`): rows whose original indices fall in the
/// same [`ROW_BLOCK`] of the full batch form one block.
pub fn row_blocks(active: &[usize]) -> Vec<Range<usize>> {
    let mut blocks: Vec<Range<usize>> = Vec::new();
    for (i, &r) in active.iter().enumerate() {
        match blocks.last_mut() {
            Some(b) if active[b.start] / ROW_BLOCK == r / ROW_BLOCK => b.end = i + 1,
            _ => blocks.push(i..i + 1),
        }
    }
    blocks
}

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
