//! `out = x w` (with an epilogue) at every SIMD level: register tiles of one chain of
//! fused multiply-adds per output element (see the module docs of [`super`]).

use super::*;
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
pub(super) unsafe fn linear_body<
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
pub(super) unsafe fn linear_at(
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

target_entry!(linear_v4, "avx2,fma,avx512f,avx512vl", linear_body::<__m512, 6, 4, 8, 1>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));
target_entry!(linear_v3, "avx2,fma", linear_body::<__m256, 6, 2, 6, 2>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));
target_entry!(linear_fma, "fma", linear_body::<f32, 1, 16, 1, 16>,
    (x: &[f32], sx: usize, rows: usize, k: usize, w: &[f32], p: usize, epi: Epilogue,
     out: &mut [f32]));
