//! Weight gradients `a^T d` summed block by block as `gemm` does, column sums, and the
//! row blocks they run over (see the module docs of [`super`]).

use super::*;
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
    pub(super) fn add_at(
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
pub(super) fn column_sums_body(d: &[f32], p: usize, sums: &mut [f32]) {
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
