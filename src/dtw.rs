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

crate::simd::leveled! {
    /// [`wavefront_body`] at the [`crate::simd::level`].
    fn wavefront<>(above: &[f64], cost: &[f64], cells: &mut [f64]) -> [usize; STRIP] = wavefront_body;
}

/// One strip of the recurrence in skewed layout: `cells[q][r] = W[i0 + r][q - r]`, from
/// the row above the strip (`above`, see [`sweep`]) and the skewed local costs.
#[inline(always)]
fn wavefront_body(above: &[f64], cost: &[f64], cells: &mut [f64]) -> [usize; STRIP] {
    // cur[r]: row r's cell from the last step (its left neighbour now); old[r]: the step
    // before (the diagonal neighbour of row r + 1 now).
    let mut cur = [INF; STRIP];
    let mut old = [INF; STRIP];
    // Per row the smallest cell so far and the step it was met at: strict `<` keeps the
    // first column on ties, since a row's column grows with the step; infinite cells
    // outside the matrix never win.
    let mut best = [INF; STRIP];
    let mut at = [0u64; STRIP];
    let m = above.len() - 1;
    for (q, (c, w)) in cost
        .chunks_exact(STRIP)
        .zip(cells.chunks_exact_mut(STRIP))
        .enumerate()
    {
        // Row 0 is at column q; its diagonal and upper neighbours are in the row above.
        let (diag, up) = if q < m {
            (above[q], above[q + 1])
        } else {
            (INF, INF)
        };
        let mut new = [INF; STRIP];
        new[0] = c[0] + min(min(diag, up), cur[0]);
        for r in 1..STRIP {
            new[r] = c[r] + min(min(old[r - 1], cur[r - 1]), cur[r]);
        }
        w.copy_from_slice(&new);
        for r in 0..STRIP {
            let better = new[r] < best[r];
            best[r] = if better { new[r] } else { best[r] };
            at[r] = if better { q as u64 } else { at[r] };
        }
        old = cur;
        cur = new;
    }
    std::array::from_fn(|r| (at[r] as usize).saturating_sub(r))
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
