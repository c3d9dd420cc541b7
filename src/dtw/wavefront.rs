//! The DTW recurrence as a vectorised wavefront over strips of rows ([`sweep`]), the
//! engine behind [`super::distance`], [`super::accumulated_cost`] and [`super::align`].

use super::{Series, Window};
use std::ops::Range;

/// Rows per strip of the wavefront (independent dependency chains in flight).
const STRIP: usize = 16;
pub(super) const INF: f64 = f64::INFINITY;

/// Runs the DTW recurrence in strips of [`STRIP`] rows and hands every finished strip to
/// `on_strip(i0, rows, cells, argmins)` (`cells` skewed, see [`Strip::run`], of which only
/// the first `rows` rows are the strip's; `argmins` the first column of minimal cost per
/// row). Returns `W[n-1][m-1]`.
///
/// Within a strip the rows advance as a wavefront: at step `q`, row `r` computes column
/// `q - r`. The strip's rows are then independent dependency chains the CPU overlaps, and
/// each new cell needs only values produced in the last two steps, kept in registers.
/// Cells are stored *skewed* (`[q][r]`), so every step writes one contiguous chunk, and a
/// step's local costs vectorise across the strip's rows. The arithmetic is the textbook
/// recurrence in dtaidistance's order, so results are bit-identical. Kept in one piece:
/// the strip's registers live across the whole wavefront.
pub(super) fn sweep(
    a: Series,
    b: Series,
    window: Window,
    level: crate::simd::Level,
    mut on_strip: impl FnMut(usize, usize, &[f64], &[usize]),
) -> f64 {
    assert_eq!(
        a.dim(),
        b.dim(),
        "both series need the same number of dimensions"
    );
    let (n, m, d) = (a.len(), b.len(), a.dim());
    assert!(n > 0 && m > 0, "DTW needs two non-empty series");
    let steps = m + STRIP - 1;
    let lane_len = m + 2 * STRIP;
    // The buffers of the last call on this thread (their sizes depend on `m` and `d`
    // only, the same for every alignment of a training run), taken so that a nested
    // call (none today) would get fresh ones.
    let mut scratch = SCRATCH.take();
    let Scratch {
        brev,
        cells,
        strip_a,
    } = &mut scratch;
    // b reversed and INF-padded per dimension, so the columns q - r of one step are
    // contiguous and columns outside the matrix cost INF.
    brev.resize(d * lane_len, INF);
    for (k, lane) in brev.chunks_exact_mut(lane_len).enumerate() {
        lane[..STRIP - 1].fill(INF);
        let column = b.values[k..].iter().step_by(d);
        for (v, &x) in lane[STRIP - 1..STRIP - 1 + m].iter_mut().rev().zip(column) {
            *v = x;
        }
        lane[STRIP - 1 + m..].fill(INF);
    }
    // Every step writes the cells the strip's rows read, so old values need no reset.
    cells.resize(steps * STRIP, INF);
    // A strip reads the row above it where the last strip left it (its last row, see
    // `Strip::run`); above the first strip that row is W[-1][..] = INF.
    for q in 0..m {
        cells[(q + STRIP - 1) * STRIP + STRIP - 1] = INF;
    }
    // W[-1][-1]: the path starts at (0, 0).
    let mut corner = 0.0;
    strip_a.resize(d * STRIP, 0.0);
    // Per row of a strip the band's columns, as `f64` (`None` for the full matrix):
    // cells outside cost INF and so stay INF. Outside the matrix the INF padding of
    // `brev` does that.
    let mut bounds = [[0.0; STRIP]; 2];
    let band = matches!(window, Window::Band(_));
    for i0 in (0..n).step_by(STRIP) {
        // Rows past `s` of the last strip hold the values of an earlier strip or call
        // (whatever they are: `on_strip` reads only rows below `s`, and the recurrence
        // only flows downwards, lane by lane).
        let s = STRIP.min(n - i0);
        for (k, lane) in strip_a.chunks_exact_mut(STRIP).enumerate() {
            let column = a.values[i0 * d + k..].iter().step_by(d);
            for (x, &v) in lane[..s].iter_mut().zip(column) {
                *x = v;
            }
        }
        if band {
            for r in 0..s {
                let (lo, hi) = window.columns(i0 + r, n, m);
                bounds[0][r] = lo as f64;
                bounds[1][r] = hi as f64;
            }
        }
        let strip = Strip {
            a: strip_a,
            brev,
            lane_len,
            columns: m,
            corner,
            bounds: band.then_some(&bounds),
            rows: s,
        };
        let argmins = strip.run(level, cells);
        on_strip(i0, s, cells, &argmins[..s]);
        corner = INF;
    }
    let last = (n - 1) % STRIP;
    let total = cells[(m - 1 + last) * STRIP + last];
    SCRATCH.set(scratch);
    total
}

/// [`sweep`]'s buffers, kept per thread between calls.
#[derive(Default)]
struct Scratch {
    brev: Vec<f64>,
    cells: Vec<f64>,
    strip_a: Vec<f64>,
}

thread_local! {
    static SCRATCH: std::cell::Cell<Scratch> = std::cell::Cell::new(Scratch::default());
}

/// What one strip of the recurrence reads (see [`sweep`]).
struct Strip<'a> {
    /// The strip's rows, dimension-major (`a[k * STRIP + r]`).
    a: &'a [f64],
    /// `b` reversed and INF-padded per dimension (lanes of `lane_len`).
    brev: &'a [f64],
    lane_len: usize,
    /// Columns of the matrix (`b`'s length).
    columns: usize,
    /// `W[i0 - 1][-1]`: 0 for the first strip, where the path starts, INF after.
    corner: f64,
    /// Per row the band's first and end column, or `None` for the full matrix.
    bounds: Option<&'a [[f64; STRIP]; 2]>,
    /// The strip's rows of the matrix (the last strip's may be fewer than [`STRIP`]).
    rows: usize,
}

impl Strip<'_> {
    /// The strip's cells in skewed layout, `cells[q][r] = W[i0 + r][q - r]`, written over
    /// the last strip's (whose last row, [`STRIP`] - 1, is the row above this one; INF
    /// above the first strip), and the first column of minimal cost per row, with
    /// explicit vectors at the given level and a specialised loop for common dimension
    /// counts (the strip's values stay in registers where there are enough).
    fn run(&self, level: crate::simd::Level, cells: &mut [f64]) -> [usize; STRIP] {
        let m = self.columns;
        assert!(cells.len() == (m + STRIP - 1) * STRIP);
        assert!(
            self.lane_len >= m + 2 * STRIP - 2,
            "b's padded lanes are too short"
        );
        assert!(self.brev.len() >= self.a.len() / STRIP * self.lane_len);
        use crate::simd::Level;
        assert!(level.available(), "{level} does not run here");
        // A last strip of at most half the rows runs half as many lanes and steps.
        let half = self.rows <= STRIP / 2;
        macro_rules! dims {
            ($d:literal) => {
                // SAFETY: the lengths are checked above, and that the CPU runs the level.
                unsafe {
                    match level {
                        #[cfg(target_arch = "x86_64")]
                        Level::Avx512 if half => strip_v4::<1, $d>(self, cells),
                        #[cfg(target_arch = "x86_64")]
                        Level::Avx512 => strip_v4::<2, $d>(self, cells),
                        #[cfg(target_arch = "x86_64")]
                        Level::Avx2 if half => strip_v3::<2, $d>(self, cells),
                        #[cfg(target_arch = "x86_64")]
                        Level::Avx2 => strip_v3::<4, $d>(self, cells),
                        _ if half => strip_body::<f64, { STRIP / 2 }, $d>(self, cells),
                        _ => strip_body::<f64, STRIP, $d>(self, cells),
                    }
                }
            };
        }
        match self.a.len() / STRIP {
            1 => dims!(1),
            2 => dims!(2),
            3 => dims!(3),
            4 => dims!(4),
            6 => dims!(6),
            8 => dims!(8),
            _ => dims!(0),
        }
    }
}

/// [`Strip::run`] with AVX-512, `V` vectors of eight rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
unsafe fn strip_v4<const V: usize, const D: usize>(
    strip: &Strip,
    cells: &mut [f64],
) -> [usize; STRIP] {
    unsafe { strip_body::<std::arch::x86_64::__m512d, V, D>(strip, cells) }
}

/// [`Strip::run`] with AVX2, `V` vectors of four rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn strip_v3<const V: usize, const D: usize>(
    strip: &Strip,
    cells: &mut [f64],
) -> [usize; STRIP] {
    unsafe { strip_body::<std::arch::x86_64::__m256d, V, D>(strip, cells) }
}

/// The body of [`Strip::run`] for `V` vectors `S` of the strip's first rows (`V * S::W`:
/// [`STRIP`], or half of it for a last strip of that many rows or fewer; the other rows'
/// cells are left as they are) and `D` dimensions (0: any, read from memory).
///
/// Vector `v` (rows `v W ..`, `W = S::W`) meets the matrix from step `v W` on and leaves
/// it after step `m + v W + W - 2`. Outside those steps its cells would all be INF: with
/// two or four vectors (and enough columns) it is skipped and INF stored. The steps run
/// in phases with a fixed set of vectors (the ramps' phases `W` steps long), so that the
/// loops over vectors stay unrolled (a branch per vector and step broke the schedule:
/// slower); otherwise every step runs all vectors.
///
/// # Safety
/// The lengths [`Strip::run`] checks; the CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn strip_body<S: Doubles, const V: usize, const D: usize>(
    strip: &Strip,
    cells: &mut [f64],
) -> [usize; STRIP] {
    let height = V * S::W;
    debug_assert!(height <= STRIP && strip.rows <= height);
    let (m, w) = (strip.columns, S::W);
    let steps = m + height - 1;
    unsafe {
        let inf = S::splat(INF);
        let a = strip.a.as_ptr();
        let mut wave = Wave::<S, V, D> {
            strip,
            rows: std::array::from_fn(|k| {
                std::array::from_fn(|v| S::load(a.add(k * STRIP + v * S::W)))
            }),
            cells: cells.as_mut_ptr(),
            offsets: std::array::from_fn(|v| S::iota(v * S::W)),
            cur: [inf; V],
            diag: [inf; V],
            best: [inf; V],
            at: [S::splat(0.0); V],
        };
        // Row 0's diagonal neighbour at column 0.
        wave.diag[0] = inf.shift_in(S::splat(strip.corner));
        // The step vector p joins the matrix at, and the first step after it left (with
        // too few columns for the phases to follow each other, every step runs all).
        let joins = |p: usize| p * w;
        let leaves = |p: usize| m + p * w + w - 1;
        match V {
            2 => {
                wave.run::<0, 1>(0..joins(1));
                wave.run::<0, 2>(joins(1)..leaves(0));
                wave.run::<1, 2>(leaves(0)..steps);
            }
            4 if leaves(0) >= joins(3) => {
                wave.run::<0, 1>(0..joins(1));
                wave.run::<0, 2>(joins(1)..joins(2));
                wave.run::<0, 3>(joins(2)..joins(3));
                wave.run::<0, 4>(joins(3)..leaves(0));
                wave.run::<1, 4>(leaves(0)..leaves(1));
                wave.run::<2, 4>(leaves(1)..leaves(2));
                wave.run::<3, 4>(leaves(2)..steps);
            }
            _ => wave.run::<0, V>(0..steps),
        }
        if S::TRACK_MINIMA {
            first_columns::<S, V>(&wave.at)
        } else {
            argmins::<S, V>(&cells[..steps * STRIP])
        }
    }
}

/// [`strip_body`]'s inputs and the wavefront's state between steps.
struct Wave<'a, S, const V: usize, const D: usize> {
    strip: &'a Strip<'a>,
    /// The strip's row values, per dimension and vector (read from here where they fit
    /// in registers, else from the strip).
    rows: [[S; V]; D],
    /// The strip's skewed cells.
    cells: *mut f64,
    /// Per vector its rows' offsets in the strip (a band's columns are `step - offset`).
    offsets: [S; V],
    /// The cells of the last step (each row's left neighbour now).
    cur: [S; V],
    /// The last step's upper neighbours, which are this step's diagonal ones.
    diag: [S; V],
    /// With registers to spare, per row the smallest cell so far and the step it was met
    /// at, as in [`argmins`]; else `argmins` after the strip.
    best: [S; V],
    at: [S; V],
}

impl<S: Doubles, const V: usize, const D: usize> Wave<'_, S, V, D> {
    /// Steps `qs` of the wavefront with the vectors `LO..HI` in the matrix.
    ///
    /// # Safety
    /// As [`strip_body`]; the other vectors' cells are INF at these steps.
    #[inline(always)]
    unsafe fn run<const LO: usize, const HI: usize>(&mut self, qs: Range<usize>) {
        for q in qs {
            unsafe { self.step::<LO, HI>(q) };
        }
    }

    /// Step `q` first computes its local costs, `c[r] = sum_k (a[r][k] - b[q-r][k])^2`
    /// over `k` in order (a multiply, then an add, as dtaidistance), INF outside the
    /// band. Then, with `cur` the cells of the last step (each row's left neighbour),
    /// every row's upper neighbour is `cur` shifted down one row (row 0's from the row
    /// above the strip), and its diagonal neighbour the last step's upper one: `new = c +
    /// min(min(diag, left), up)`. That is the textbook recurrence's value (a `min` is
    /// exact; no NaN or `-0` occurs), ordered so that only the shift, one `min` and the
    /// add wait for the last step. The costs do not depend on the recurrence at all: the
    /// CPU computes them while the recurrence's chain of dependent operations waits.
    ///
    /// # Safety
    /// As [`Wave::run`].
    #[inline(always)]
    unsafe fn step<const LO: usize, const HI: usize>(&mut self, q: usize) {
        let strip = self.strip;
        let m = strip.columns;
        let hi = HI.min(V);
        unsafe {
            let inf = S::splat(INF);
            let base = m + STRIP - 2 - q;
            let step = S::splat(q as f64);
            let dims = if D > 0 { D } else { strip.a.len() / STRIP };
            let a = strip.a.as_ptr();
            let row = |k: usize, v: usize| {
                if D > 0 && D * V <= S::REGS {
                    self.rows[k][v]
                } else {
                    S::load(a.add(k * STRIP + v * S::W))
                }
            };
            let lane = |k: usize| strip.brev.as_ptr().add(k * strip.lane_len);
            let diff = |k: usize, v: usize| {
                let t = row(k, v).sub(S::load(lane(k).add(base + v * S::W)));
                t.mul(t)
            };
            // dtaidistance starts its sum at 0.0; `0.0 + t * t` is `t * t` exactly (a
            // square is never -0.0), so the first add is left out.
            let mut c = [inf; V];
            for (v, c) in c.iter_mut().enumerate().take(hi).skip(LO) {
                *c = diff(0, v);
            }
            for k in 1..dims {
                for (v, c) in c.iter_mut().enumerate().take(hi).skip(LO) {
                    *c = c.add(diff(k, v));
                }
            }
            if let Some([lo, hi_col]) = strip.bounds {
                for (v, c) in c.iter_mut().enumerate().take(hi).skip(LO) {
                    let j = step.sub(self.offsets[v]);
                    let (lo, hi_col) = (
                        S::load(lo.as_ptr().add(v * S::W)),
                        S::load(hi_col.as_ptr().add(v * S::W)),
                    );
                    *c = S::pick_less(j, lo, inf, *c);
                    *c = S::pick_less(j, hi_col, *c, inf);
                }
            }
            let w = self.cells;
            // Row 0 is at column q; its upper neighbour is the last strip's last row,
            // still in `cells` at step q + STRIP - 1, which this strip writes only
            // later. (Past the matrix, q >= m, row 0's cells cost INF whatever their
            // neighbours.) A vector's upper neighbours past the first active one's are
            // the (finished) vector before it.
            let mut up_in = if LO == 0 {
                let above = (q + STRIP - 1) * STRIP + STRIP - 1;
                S::splat(if q < m { *w.add(above) } else { INF })
            } else {
                self.cur[LO - 1]
            };
            for v in (0..LO).chain(hi..V) {
                inf.store(w.add(q * STRIP + v * S::W));
            }
            for v in LO..hi {
                let left = self.cur[v];
                let up = left.shift_in(up_in);
                up_in = left;
                let new = c[v].add(self.diag[v].min(left).min(up));
                new.store(w.add(q * STRIP + v * S::W));
                if S::TRACK_MINIMA {
                    track_minimum(new, step, &mut self.best[v], &mut self.at[v]);
                }
                self.cur[v] = new;
                self.diag[v] = up;
            }
        }
    }
}

/// Per row of a strip's skewed `cells`, the first column of minimal cost, for `V`
/// vectors `S` of rows. Per row the smallest cell so far and the block of [`BLOCK`]
/// steps it was met in (strict `<` keeps the first block on ties, since a row's column
/// grows with the step; infinite cells outside the matrix never win), then the first
/// step of that block holding the minimum. A minimum over a block is one `min` per step
/// where tracking every step takes four operations.
///
/// # Safety
/// `cells` holds whole steps of [`STRIP`] values; the CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn argmins<S: Doubles, const V: usize>(cells: &[f64]) -> [usize; STRIP] {
    const BLOCK: usize = 4;
    let steps = cells.len() / STRIP;
    let (mut best, mut at) = ([S::splat(INF); V], [S::splat(0.0); V]);
    // Whole blocks' minima over a constant length (an unrolled loop), the last one's over
    // the steps left.
    let whole = steps / BLOCK;
    for b in 0..steps.div_ceil(BLOCK) {
        let step = unsafe { S::splat(b as f64) };
        for v in 0..V {
            // SAFETY: `cells` holds the block's steps.
            unsafe {
                let first = cells.as_ptr().add(b * BLOCK * STRIP + v * S::W);
                let low = if b < whole {
                    lowest_of::<S>(first, BLOCK)
                } else {
                    lowest_of::<S>(first, steps - b * BLOCK)
                };
                track_minimum(low, step, &mut best[v], &mut at[v]);
            }
        }
    }
    let (lowest, blocks) = unsafe { (lanes(&best), lanes(&at)) };
    let mut columns = [0; STRIP];
    for (r, column) in columns.iter_mut().enumerate().take(V * S::W) {
        // The block's steps holding the minimum, without a branch (where in the block it
        // lies is unpredictable); none only for a NaN, which is unsupported.
        let start = blocks[r] as usize * BLOCK;
        let mut hits = 0u32;
        for i in 0..BLOCK {
            let cell = cells.get((start + i) * STRIP + r);
            hits |= u32::from(cell == Some(&lowest[r])) << i;
        }
        let first = if hits == 0 { 0 } else { hits.trailing_zeros() };
        *column = (start + first as usize).saturating_sub(r);
    }
    columns
}

/// The lane-wise minimum of `steps` steps of a strip's cells from `first`, from INF
/// with each cell first in the `min`, so that NaN cells are passed over, as
/// [`track_minimum`] passes them over at the other levels.
///
/// # Safety
/// `first` points at that many steps; the CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn lowest_of<S: Doubles>(first: *const f64, steps: usize) -> S {
    unsafe {
        let mut low = S::splat(INF);
        for q in 0..steps {
            low = S::load(first.add(q * STRIP)).min(low);
        }
        low
    }
}

/// Keeps `best`, the smallest `cell` per lane so far, and `at`, the `step` it was met at.
///
/// # Safety
/// The CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn track_minimum<S: Doubles>(cell: S, step: S, best: &mut S, at: &mut S) {
    unsafe {
        *at = S::later_if_less(cell, *best, step, *at);
        *best = cell.min(*best);
    }
}

/// The columns of the steps `at` (per row of a strip) at which each row's minimum was met.
///
/// # Safety
/// The CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn first_columns<S: Doubles, const V: usize>(at: &[S; V]) -> [usize; STRIP] {
    let steps = unsafe { lanes(at) };
    std::array::from_fn(|r| (steps[r] as usize).saturating_sub(r))
}

/// The lanes of `V` vectors of a strip's rows, one value per row (0 past `V * S::W`).
///
/// # Safety
/// The CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn lanes<S: Doubles, const V: usize>(x: &[S; V]) -> [f64; STRIP] {
    let mut out = [0.0f64; STRIP];
    for (v, x) in x.iter().enumerate() {
        // SAFETY: `V * S::W <= STRIP` values.
        unsafe { x.store(out.as_mut_ptr().add(v * S::W)) };
    }
    out
}

/// A vector of `f64` lanes (one per strip row) and what [`strip_body`] does with it.
trait Doubles: Copy {
    const W: usize;
    /// How many of the strip's row values (vectors) stay in registers; the others are
    /// read from memory every step (AVX2 has sixteen vector registers, AVX-512 32).
    const REGS: usize;
    /// Whether the step loop tracks each row's minimum too (else a pass after the
    /// strip does, which is faster where registers are short).
    const TRACK_MINIMA: bool;
    unsafe fn splat(x: f64) -> Self;
    unsafe fn load(p: *const f64) -> Self;
    unsafe fn store(self, p: *mut f64);
    unsafe fn add(self, b: Self) -> Self;
    unsafe fn sub(self, b: Self) -> Self;
    unsafe fn mul(self, b: Self) -> Self;
    /// `[first, first + 1, ..]`.
    unsafe fn iota(first: usize) -> Self;
    /// `if self < b { self } else { b }` per lane (the scalar [`min`]).
    unsafe fn min(self, b: Self) -> Self;
    /// The lanes shifted up one place: `[prev[W - 1], self[0], .., self[W - 2]]`.
    unsafe fn shift_in(self, prev: Self) -> Self;
    /// `if a < b { then } else { other }` per lane.
    unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self;
    /// `pick_less(a, b, step, at)` for a `step` at least `at`, and `at` `+0.0` or more.
    unsafe fn later_if_less(a: Self, b: Self, step: Self, at: Self) -> Self {
        unsafe { Self::pick_less(a, b, step, at) }
    }
}

impl Doubles for f64 {
    const W: usize = 1;
    const REGS: usize = 0;
    const TRACK_MINIMA: bool = true;
    unsafe fn splat(x: f64) -> Self {
        x
    }
    unsafe fn load(p: *const f64) -> Self {
        unsafe { *p }
    }
    unsafe fn store(self, p: *mut f64) {
        unsafe { *p = self }
    }
    unsafe fn add(self, b: Self) -> Self {
        self + b
    }
    unsafe fn sub(self, b: Self) -> Self {
        self - b
    }
    unsafe fn mul(self, b: Self) -> Self {
        self * b
    }
    unsafe fn iota(first: usize) -> Self {
        first as f64
    }
    unsafe fn min(self, b: Self) -> Self {
        min(self, b)
    }
    unsafe fn shift_in(self, prev: Self) -> Self {
        prev
    }
    unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self {
        if a < b {
            then
        } else {
            other
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Doubles;
    use std::arch::x86_64::*;

    /// [`Doubles`] for one x86 vector type from its intrinsics; `shift` computes
    /// `shift_in` from `s` (self) and `p` (prev), `pick` computes `pick_less`.
    macro_rules! doubles {
        ($t:ty, $w:expr, $regs:expr, $track:expr, $set1:ident, $load:ident, $store:ident,
         $add:ident, $sub:ident, $mul:ident, $min:ident, |$s:ident, $p:ident| $shift:expr,
         |$a:ident, $b:ident, $then:ident, $other:ident| $pick:expr,
         |$la:ident, $lb:ident, $step:ident, $at:ident| $later:expr) => {
            impl Doubles for $t {
                const W: usize = $w;
                const REGS: usize = $regs;
                const TRACK_MINIMA: bool = $track;
                #[inline(always)]
                unsafe fn splat(x: f64) -> Self {
                    unsafe { $set1(x) }
                }
                #[inline(always)]
                unsafe fn load(p: *const f64) -> Self {
                    unsafe { $load(p) }
                }
                #[inline(always)]
                unsafe fn store(self, p: *mut f64) {
                    unsafe { $store(p, self) }
                }
                #[inline(always)]
                unsafe fn add(self, b: Self) -> Self {
                    unsafe { $add(self, b) }
                }
                #[inline(always)]
                unsafe fn sub(self, b: Self) -> Self {
                    unsafe { $sub(self, b) }
                }
                #[inline(always)]
                unsafe fn mul(self, b: Self) -> Self {
                    unsafe { $mul(self, b) }
                }
                #[inline(always)]
                unsafe fn iota(first: usize) -> Self {
                    let lanes: [f64; $w] = std::array::from_fn(|i| (first + i) as f64);
                    unsafe { $load(lanes.as_ptr()) }
                }
                #[inline(always)]
                unsafe fn min(self, b: Self) -> Self {
                    // `vminpd` returns its second operand unless the first is smaller.
                    unsafe { $min(self, b) }
                }
                #[inline(always)]
                unsafe fn shift_in(self, prev: Self) -> Self {
                    let ($s, $p) = (self, prev);
                    unsafe { $shift }
                }
                #[inline(always)]
                unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self {
                    let ($a, $b, $then, $other) = (a, b, then, other);
                    unsafe { $pick }
                }
                #[inline(always)]
                unsafe fn later_if_less(a: Self, b: Self, step: Self, at: Self) -> Self {
                    let ($la, $lb, $step, $at) = (a, b, step, at);
                    unsafe { $later }
                }
            }
        };
    }

    // Two vectors of eight rows: the strip's values stay in registers, and the minima
    // are tracked in the step loop.
    doubles!(
        __m512d,
        8,
        16,
        true,
        _mm512_set1_pd,
        _mm512_loadu_pd,
        _mm512_storeu_pd,
        _mm512_add_pd,
        _mm512_sub_pd,
        _mm512_mul_pd,
        _mm512_min_pd,
        |s, p| _mm512_castsi512_pd(_mm512_alignr_epi64::<7>(
            _mm512_castpd_si512(s),
            _mm512_castpd_si512(p)
        )),
        |a, b, then, other| _mm512_mask_blend_pd(
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b),
            other,
            then
        ),
        // A masked blend is one instruction already.
        |a, b, step, at| Doubles::pick_less(a, b, step, at)
    );
    // Four vectors of four rows: sixteen registers hold the recurrence, not the strip's
    // values nor the minima. The shift: both vectors rotated up one lane, then lane 0
    // from `prev`'s; a vector's rotation serves its own shift and the next vector's (one
    // lane-crossing permute per vector, where a 128-bit permute and a shuffle took two).
    doubles!(
        __m256d,
        4,
        4,
        false,
        _mm256_set1_pd,
        _mm256_loadu_pd,
        _mm256_storeu_pd,
        _mm256_add_pd,
        _mm256_sub_pd,
        _mm256_mul_pd,
        _mm256_min_pd,
        |s, p| _mm256_blend_pd::<0b0001>(
            _mm256_permute4x64_pd::<0b10_01_00_11>(s),
            _mm256_permute4x64_pd::<0b10_01_00_11>(p)
        ),
        |a, b, then, other| _mm256_blendv_pd(other, then, _mm256_cmp_pd::<_CMP_LT_OQ>(a, b)),
        |a, b, step, at| _mm256_max_pd(at, _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(a, b), step))
    );
}

/// Copies row `r` of a strip out of the skewed layout: `out[j] = cells[j + r][r]`.
pub(super) fn unskew(cells: &[f64], r: usize, out: &mut [f64]) {
    // `(j + r) * STRIP + r`, as a stride (no bounds check per cell).
    let row = cells[r * (STRIP + 1)..].iter().step_by(STRIP);
    assert!(row.len() >= out.len(), "the strip has fewer columns");
    for (o, &c) in out.iter_mut().zip(row) {
        *o = c;
    }
}

/// `min` without NaN handling (there are no NaNs in the recurrence), which compiles to
/// one instruction.
#[inline(always)]
fn min(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}
