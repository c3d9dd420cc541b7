//! Dynamic time warping (DTW) between multi-dimensional trajectories.
//!
//! This is *dependent* multi-dimensional DTW exactly as dtaidistance's `dtw_ndim` computes
//! it, so distances are comparable with the paper's numbers:
//!
//! - local cost `c(i, j) = sum_k (a[i][k] - b[j][k])^2` (squared Euclidean over all dims);
//! - steps diagonal, up and left: `W[i][j] = c(i, j) + min(W[i-1][j-1], W[i-1][j], W[i][j-1])`;
//! - distance `sqrt(W[n-1][m-1])`;
//! - an optional Sakoe-Chiba band with dtaidistance's `window` semantics (see [`Window`]).
//!
//! [`align`] is the paper's Eq. 5: for every step `t` of the first series (the RL
//! trajectory) the index `j` of the second (the demonstration) minimising `W[t][j]`.
//!
//! ```
//! use dqaas::dtw::{align, distance, Series, Window};
//! let a = Series::new(&[0.0, 1.0, 2.0], 1);
//! let b = Series::new(&[0.0, 0.0, 1.0, 2.0], 1);
//! assert_eq!(distance(a, b, Window::Full), 0.0);
//! assert_eq!(align(a, b, Window::Full).indices, vec![0, 2, 3]);
//! ```

use nalgebra::DMatrix;

/// A borrowed trajectory: `len` rows of `dim` values, stored row-major.
#[derive(Clone, Copy, Debug)]
pub struct Series<'a> {
    values: &'a [f64],
    dim: usize,
}

impl<'a> Series<'a> {
    /// Wraps row-major `values` with `dim` values per time step.
    ///
    /// # Panics
    /// If `dim` is zero or does not divide `values.len()`.
    pub fn new(values: &'a [f64], dim: usize) -> Self {
        assert!(dim > 0, "a series needs at least one dimension");
        assert!(
            values.len().is_multiple_of(dim),
            "{} values do not split into rows of {dim}",
            values.len()
        );
        Self { values, dim }
    }

    /// Number of time steps.
    pub fn len(&self) -> usize {
        self.values.len() / self.dim
    }

    /// True when the series has no time step.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Values per time step.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The values of time step `i`.
    pub fn row(&self, i: usize) -> &'a [f64] {
        &self.values[i * self.dim..(i + 1) * self.dim]
    }
}

/// Which cells of the warping matrix may be visited.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Window {
    /// Every cell (dtaidistance `window=None`).
    Full,
    /// dtaidistance's `window=w`: row `i` of an `n x m` problem visits the columns
    /// `max(0, i - max(0, n - m) - w + 1) .. min(m, i + max(0, m - n) + w)`, so the band
    /// always contains both corner cells.
    Band(usize),
}

impl Window {
    /// `Full` for `None`, a band of `w` otherwise (the CLI's `--window`).
    pub fn from_option(w: Option<usize>) -> Self {
        w.map_or(Window::Full, Window::Band)
    }

    /// The half-open column range row `i` may visit in an `n x m` problem.
    fn columns(self, i: usize, n: usize, m: usize) -> (usize, usize) {
        let w = match self {
            Window::Full => n.max(m),
            Window::Band(w) => w,
        };
        let start = (i + 1).saturating_sub(n.saturating_sub(m) + w);
        let end = m.min(i + m.saturating_sub(n) + w);
        (start, end)
    }
}

/// Result of [`align`]: the DTW distance and, per row of the first series, the matched
/// row of the second.
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// `sqrt` of the accumulated cost at the last cell.
    pub distance: f64,
    /// `indices[t] = argmin_j W[t][j]`, the first such `j` on ties (paper Eq. 5).
    pub indices: Vec<usize>,
}

/// Rows per strip of the wavefront (independent dependency chains in flight).
const STRIP: usize = 16;
const INF: f64 = f64::INFINITY;

/// Runs the DTW recurrence in strips of [`STRIP`] rows and hands every finished strip to
/// `on_strip(i0, rows, cells, argmins)` (`cells` skewed, see [`wavefront`]; `argmins`
/// the first column of minimal cost per row). Returns `W[n-1][m-1]`.
///
/// Within a strip the rows advance as a wavefront: at step `q`, row `r` computes column
/// `q - r`. The strip's rows are then independent dependency chains the CPU overlaps, and
/// each new cell needs only values produced in the last two steps, kept in registers.
/// Costs and cells are stored *skewed* (`[q][r]`), so every step reads and writes one
/// contiguous chunk and local costs vectorise across the strip's rows. The arithmetic is
/// the textbook recurrence in dtaidistance's order, so results are bit-identical.
fn sweep(
    a: Series,
    b: Series,
    window: Window,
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
    // b reversed and INF-padded per dimension, so the columns q - r of one step are
    // contiguous and columns outside the matrix cost INF.
    let lane_len = m + 2 * STRIP;
    let mut brev = vec![INF; d * lane_len];
    for j in 0..m {
        for (k, &v) in b.row(j).iter().enumerate() {
            brev[k * lane_len + STRIP - 1 + (m - 1 - j)] = v;
        }
    }
    // above[1 + j] = W[i0 - 1][j]; above[0] = W[i0 - 1][-1].
    let mut above = vec![INF; m + 1];
    above[0] = 0.0; // W[-1][-1]: the path starts at (0, 0).
    let mut cost = vec![0.0; steps * STRIP];
    let mut cells = vec![INF; steps * STRIP];
    let mut strip_a = vec![0.0; d * STRIP];
    for i0 in (0..n).step_by(STRIP) {
        let s = STRIP.min(n - i0);
        for r in 0..s {
            for (k, &v) in a.row(i0 + r).iter().enumerate() {
                strip_a[k * STRIP + r] = v;
            }
        }
        strip_costs(&strip_a, &brev, lane_len, m, &mut cost);
        // Cells outside the band cost INF and so stay INF (outside the matrix, the INF
        // padding of `brev` does that). Rows past `s` of the last strip compute finite
        // garbage that nothing reads: the recurrence only flows downwards.
        if let Window::Band(_) = window {
            for r in 0..s {
                let (lo, hi) = window.columns(i0 + r, n, m);
                for q in r..lo + r {
                    cost[q * STRIP + r] = INF;
                }
                for q in hi + r..m + r {
                    cost[q * STRIP + r] = INF;
                }
            }
        }
        let argmins = wavefront(&above, &cost, &mut cells);
        on_strip(i0, s, &cells, &argmins[..s]);
        above[0] = INF;
        unskew(&cells, s - 1, &mut above[1..]);
    }
    above[m]
}

/// Local costs of one strip in skewed layout: `cost[q][r] = sum_k (a[r][k] - b[q-r][k])^2`,
/// summed over `k` in order (as dtaidistance). `strip_a` is the strip's rows
/// dimension-major; `brev` holds `b` reversed and padded per dimension. Common dimension
/// counts get a specialised loop whose strip values stay in registers.
fn strip_costs(strip_a: &[f64], brev: &[f64], lane_len: usize, m: usize, cost: &mut [f64]) {
    match strip_a.len() / STRIP {
        1 => strip_costs_d::<1>(strip_a, brev, lane_len, m, cost),
        2 => strip_costs_d::<2>(strip_a, brev, lane_len, m, cost),
        3 => strip_costs_d::<3>(strip_a, brev, lane_len, m, cost),
        4 => strip_costs_d::<4>(strip_a, brev, lane_len, m, cost),
        6 => strip_costs_d::<6>(strip_a, brev, lane_len, m, cost),
        8 => strip_costs_d::<8>(strip_a, brev, lane_len, m, cost),
        _ => strip_costs_any(strip_a, brev, lane_len, m, cost),
    }
}

crate::simd::leveled! {
    /// [`strip_costs`] for `D` dimensions, at the [`crate::simd::level`].
    fn strip_costs_d<const D: usize>(
        strip_a: &[f64],
        brev: &[f64],
        lane_len: usize,
        m: usize,
        cost: &mut [f64],
    ) = strip_costs_d_body;
}

/// The body of [`strip_costs_d`].
#[inline(always)]
fn strip_costs_d_body<const D: usize>(
    strip_a: &[f64],
    brev: &[f64],
    lane_len: usize,
    m: usize,
    cost: &mut [f64],
) {
    let a: [[f64; STRIP]; D] =
        std::array::from_fn(|k| std::array::from_fn(|r| strip_a[k * STRIP + r]));
    let lanes: [&[f64]; D] = std::array::from_fn(|k| &brev[k * lane_len..(k + 1) * lane_len]);
    for (q, out) in cost.chunks_exact_mut(STRIP).enumerate() {
        let base = m + STRIP - 2 - q;
        let mut acc = [0.0f64; STRIP];
        for k in 0..D {
            let bq: &[f64; STRIP] = lanes[k][base..base + STRIP]
                .try_into()
                .expect("padded lane");
            for r in 0..STRIP {
                let t = a[k][r] - bq[r];
                acc[r] += t * t;
            }
        }
        out.copy_from_slice(&acc);
    }
}

/// [`strip_costs`] for any number of dimensions.
fn strip_costs_any(strip_a: &[f64], brev: &[f64], lane_len: usize, m: usize, cost: &mut [f64]) {
    for (q, out) in cost.chunks_exact_mut(STRIP).enumerate() {
        let base = m + STRIP - 2 - q;
        let mut acc = [0.0f64; STRIP];
        for (ak, bk) in strip_a.chunks_exact(STRIP).zip(brev.chunks_exact(lane_len)) {
            for ((c, &x), &y) in acc.iter_mut().zip(ak).zip(&bk[base..base + STRIP]) {
                let t = x - y;
                *c += t * t;
            }
        }
        out.copy_from_slice(&acc);
    }
}

/// One strip of the recurrence in skewed layout: `cells[q][r] = W[i0 + r][q - r]`, from
/// the row above the strip (`above`, see [`sweep`]) and the skewed local costs; returns
/// the first column of minimal cost per row. Written with explicit vectors at each
/// [`crate::simd::level`]: the compiler's own vectorisation of the scalar loop spent
/// about twice the latency per step.
fn wavefront(above: &[f64], cost: &[f64], cells: &mut [f64]) -> [usize; STRIP] {
    assert!(cost.len() == cells.len() && cost.len().is_multiple_of(STRIP));
    // SAFETY: the slices' lengths are checked above; a level runs only where the CPU has
    // its features (`simd::level`).
    unsafe {
        match crate::simd::level() {
            #[cfg(target_arch = "x86_64")]
            crate::simd::Level::Avx512 => wavefront_v4(above, cost, cells),
            #[cfg(target_arch = "x86_64")]
            crate::simd::Level::Avx2 => wavefront_v3(above, cost, cells),
            _ => wavefront_body::<f64, STRIP>(above, cost, cells),
        }
    }
}

/// [`wavefront`] with AVX-512 (two vectors of eight rows).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
unsafe fn wavefront_v4(above: &[f64], cost: &[f64], cells: &mut [f64]) -> [usize; STRIP] {
    unsafe { wavefront_body::<std::arch::x86_64::__m512d, 2>(above, cost, cells) }
}

/// [`wavefront`] with AVX2 (four vectors of four rows).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn wavefront_v3(above: &[f64], cost: &[f64], cells: &mut [f64]) -> [usize; STRIP] {
    unsafe { wavefront_body::<std::arch::x86_64::__m256d, 4>(above, cost, cells) }
}

/// The body of [`wavefront`] for `V` vectors `S` of the strip's rows (`V * S::W ==
/// STRIP`). Per step, with `cur` the cells of the last step (each row's left neighbour)
/// and `old` the step before, every row's upper and diagonal neighbours are `cur` and
/// `old` shifted down one row (row 0's come from the row above the strip):
/// `new = c + min(min(diag, left), up)`. That is the textbook recurrence's value (a
/// `min` is exact; no NaN or `-0` occurs), ordered so that only the shift, one `min` and
/// the add wait for the last step.
///
/// # Safety
/// `cost` and `cells` hold whole steps of [`STRIP`] values and are as long as each other;
/// the CPU runs `S`'s instructions.
#[inline(always)]
unsafe fn wavefront_body<S: Doubles, const V: usize>(
    above: &[f64],
    cost: &[f64],
    cells: &mut [f64],
) -> [usize; STRIP] {
    debug_assert_eq!(V * S::W, STRIP);
    unsafe {
        let inf = S::splat(INF);
        let (mut cur, mut old) = ([inf; V], [inf; V]);
        // Per row the smallest cell so far and the step it was met at: strict `<` keeps
        // the first column on ties, since a row's column grows with the step; infinite
        // cells outside the matrix never win.
        let (mut best, mut at) = ([inf; V], [S::splat(0.0); V]);
        let m = above.len() - 1;
        let (c, w) = (cost.as_ptr(), cells.as_mut_ptr());
        for q in 0..cost.len() / STRIP {
            // Row 0 is at column q; its diagonal and upper neighbours are in the row above.
            let (diag, up) = if q < m {
                (above[q], above[q + 1])
            } else {
                (INF, INF)
            };
            let (mut diag_in, mut up_in) = (S::splat(diag), S::splat(up));
            let step = S::splat(q as f64);
            let mut new = [inf; V];
            for v in 0..V {
                let diag = old[v].shift_in(diag_in);
                let up = cur[v].shift_in(up_in);
                (diag_in, up_in) = (old[v], cur[v]);
                let at_c = c.add(q * STRIP + v * S::W);
                new[v] = S::load(at_c).add(diag.min(cur[v]).min(up));
                new[v].store(w.add(q * STRIP + v * S::W));
                at[v] = S::pick_less(new[v], best[v], step, at[v]);
                best[v] = new[v].min(best[v]);
            }
            old = cur;
            cur = new;
        }
        let mut steps = [0.0f64; STRIP];
        for v in 0..V {
            at[v].store(steps.as_mut_ptr().add(v * S::W));
        }
        std::array::from_fn(|r| (steps[r] as usize).saturating_sub(r))
    }
}

/// A vector of `f64` lanes (one per strip row) and what [`wavefront_body`] does with it.
trait Doubles: Copy {
    const W: usize;
    unsafe fn splat(x: f64) -> Self;
    unsafe fn load(p: *const f64) -> Self;
    unsafe fn store(self, p: *mut f64);
    unsafe fn add(self, b: Self) -> Self;
    /// `if self < b { self } else { b }` per lane (the scalar [`min`]).
    unsafe fn min(self, b: Self) -> Self;
    /// The lanes shifted up one place: `[prev[W - 1], self[0], .., self[W - 2]]`.
    unsafe fn shift_in(self, prev: Self) -> Self;
    /// `if a < b { then } else { other }` per lane.
    unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self;
}

impl Doubles for f64 {
    const W: usize = 1;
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

    impl Doubles for __m512d {
        const W: usize = 8;
        #[inline(always)]
        unsafe fn splat(x: f64) -> Self {
            unsafe { _mm512_set1_pd(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            unsafe { _mm512_loadu_pd(p) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            unsafe { _mm512_storeu_pd(p, self) }
        }
        #[inline(always)]
        unsafe fn add(self, b: Self) -> Self {
            unsafe { _mm512_add_pd(self, b) }
        }
        #[inline(always)]
        unsafe fn min(self, b: Self) -> Self {
            // `vminpd` returns its second operand unless the first is smaller.
            unsafe { _mm512_min_pd(self, b) }
        }
        #[inline(always)]
        unsafe fn shift_in(self, prev: Self) -> Self {
            unsafe {
                let (a, b) = (_mm512_castpd_si512(self), _mm512_castpd_si512(prev));
                _mm512_castsi512_pd(_mm512_alignr_epi64::<7>(a, b))
            }
        }
        #[inline(always)]
        unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self {
            unsafe { _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b), other, then) }
        }
    }

    impl Doubles for __m256d {
        const W: usize = 4;
        #[inline(always)]
        unsafe fn splat(x: f64) -> Self {
            unsafe { _mm256_set1_pd(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            unsafe { _mm256_loadu_pd(p) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            unsafe { _mm256_storeu_pd(p, self) }
        }
        #[inline(always)]
        unsafe fn add(self, b: Self) -> Self {
            unsafe { _mm256_add_pd(self, b) }
        }
        #[inline(always)]
        unsafe fn min(self, b: Self) -> Self {
            // As `vminpd` above.
            unsafe { _mm256_min_pd(self, b) }
        }
        #[inline(always)]
        unsafe fn shift_in(self, prev: Self) -> Self {
            unsafe {
                // [prev2, prev3, self0, self1], then every other lane from `self`.
                let mid = _mm256_permute2f128_pd::<0x03>(self, prev);
                _mm256_shuffle_pd::<0b0101>(mid, self)
            }
        }
        #[inline(always)]
        unsafe fn pick_less(a: Self, b: Self, then: Self, other: Self) -> Self {
            unsafe { _mm256_blendv_pd(other, then, _mm256_cmp_pd::<_CMP_LT_OQ>(a, b)) }
        }
    }
}

/// Copies row `r` of a strip out of the skewed layout: `out[j] = cells[j + r][r]`.
fn unskew(cells: &[f64], r: usize, out: &mut [f64]) {
    for (j, o) in out.iter_mut().enumerate() {
        *o = cells[(j + r) * STRIP + r];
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

/// The DTW distance between `a` and `b` (dtaidistance `dtw_ndim.distance`).
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn distance(a: Series, b: Series, window: Window) -> f64 {
    sweep(a, b, window, |_, _, _, _| {}).sqrt()
}

/// The accumulated squared-cost matrix `W` (`n x m`, `inf` outside the window).
/// dtaidistance's `warping_paths` returns the element-wise `sqrt` of this matrix with an
/// extra first row and column.
pub fn accumulated_cost(a: Series, b: Series, window: Window) -> DMatrix<f64> {
    let mut w = DMatrix::from_element(a.len(), b.len(), f64::INFINITY);
    let mut row = vec![INF; b.len()];
    sweep(a, b, window, |i0, rows, cells, _| {
        for r in 0..rows {
            unskew(cells, r, &mut row);
            for (j, &v) in row.iter().enumerate() {
                w[(i0 + r, j)] = v;
            }
        }
    });
    w
}

/// Paper Eq. 5: aligns every step of `rl` with the step of `demo` of minimal accumulated
/// cost, `t' = argmin_j W(rl, demo)[t, j]`, and returns the DTW distance too.
pub fn align(rl: Series, demo: Series, window: Window) -> Alignment {
    let mut indices = Vec::with_capacity(rl.len());
    let total = sweep(rl, demo, window, |_, _, _, argmins| {
        indices.extend_from_slice(argmins);
    });
    Alignment {
        distance: total.sqrt(),
        indices,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_band_contains_both_corners() {
        for (n, m, w) in [(5, 9, 1), (9, 5, 1), (7, 7, 2), (3, 10, 4)] {
            assert_eq!(Window::Band(w).columns(0, n, m).0, 0);
            assert_eq!(Window::Band(w).columns(n - 1, n, m).1, m);
        }
    }

    #[test]
    fn align_picks_first_index_on_ties() {
        let a = Series::new(&[1.0], 1);
        let b = Series::new(&[1.0, 1.0, 1.0], 1);
        assert_eq!(align(a, b, Window::Full).indices, vec![0]);
    }
}
