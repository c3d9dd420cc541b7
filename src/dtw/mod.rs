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

mod wavefront;

use nalgebra::DMatrix;

use wavefront::{sweep, unskew, INF};

/// A borrowed trajectory: `len` rows of `dim` values, stored row-major.
#[derive(Clone, Copy, Debug)]
pub struct Series<'a> {
    values: &'a [f64],
    dim: usize,
}

impl<'a> Series<'a> {
    /// Wraps row-major `values` with `dim` values per time step. The values should be
    /// finite (the CSV reader rejects others): with a NaN the distance depends on the
    /// order of the recurrence's `min`s.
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

/// The DTW distance between `a` and `b` (dtaidistance `dtw_ndim.distance`).
///
/// # Panics
/// If a series is empty or the dimensions differ.
pub fn distance(a: Series, b: Series, window: Window) -> f64 {
    sweep(a, b, window, crate::simd::level(), |_, _, _, _| {}).sqrt()
}

/// The accumulated squared-cost matrix `W` (`n x m`, `inf` outside the window).
/// dtaidistance's `warping_paths` returns the element-wise `sqrt` of this matrix with an
/// extra first row and column.
pub fn accumulated_cost(a: Series, b: Series, window: Window) -> DMatrix<f64> {
    let mut w = DMatrix::from_element(a.len(), b.len(), f64::INFINITY);
    let mut row = vec![INF; b.len()];
    sweep(a, b, window, crate::simd::level(), |i0, rows, cells, _| {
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
    let total = sweep(
        rl,
        demo,
        window,
        crate::simd::level(),
        |_, _, _, argmins| {
            indices.extend_from_slice(argmins);
        },
    );
    Alignment {
        distance: total.sqrt(),
        indices,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_series_is_rows_of_its_dimension() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let s = Series::new(&v, 3);
        assert_eq!((s.len(), s.dim(), s.is_empty()), (2, 3, false));
        assert_eq!(s.row(0), &[1.0, 2.0, 3.0]);
        assert_eq!(s.row(1), &[4.0, 5.0, 6.0]);
        let empty = Series::new(&[], 2);
        assert_eq!((empty.len(), empty.is_empty()), (0, true));
    }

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

    #[test]
    fn every_level_gives_the_same_cells_and_alignment() {
        use crate::simd::Level;
        // Pseudo-random series with ties (values on a coarse grid), every specialised
        // dimension count and two others, full and banded, more and fewer rows.
        let values = |len: usize, seed: u64| -> Vec<f64> {
            (0..len as u64)
                .map(|i| ((i.wrapping_mul(2654435761) ^ seed.wrapping_mul(97)) % 7) as f64 * 0.5)
                .collect()
        };
        for d in 1..=9 {
            // Also: AVX2's fallback without phases (m < 9), its first phased width, last
            // strips of 9 to 15 rows and of 8 (half the lanes), a single strip of 12.
            for (n, m) in [
                (37, 23),
                (16, 40),
                (50, 50),
                (24, 30),
                (3, 1),
                (28, 5),
                (28, 8),
                (28, 9),
                (12, 3),
                (40, 12),
            ] {
                for window in [Window::Full, Window::Band(3)] {
                    let (av, bv) = (values(n * d, 1), values(m * d, 2));
                    let (a, b) = (Series::new(&av, d), Series::new(&bv, d));
                    let run = |level: Level| {
                        let mut out = (Vec::new(), Vec::new());
                        let mut row = vec![0.0; m];
                        let total = sweep(a, b, window, level, |_, rows, cells, argmins| {
                            for r in 0..rows {
                                unskew(cells, r, &mut row);
                                out.0.extend_from_slice(&row);
                            }
                            out.1.extend_from_slice(&argmins[..rows]);
                        });
                        (
                            total.to_bits(),
                            out.0.iter().map(|c| c.to_bits()).collect::<Vec<_>>(),
                            out.1,
                        )
                    };
                    let scalar = run(Level::Scalar);
                    for level in Level::available_levels() {
                        assert!(run(level) == scalar, "{level} d={d} {n}x{m} {window:?}");
                    }
                }
            }
        }
    }
}
