//! The losses one DQN update applies (Eq. 2, 3, 4/6 and 7) and their gradient with respect
//! to the online Q-values, on the host rows in one pass: burn's numbers, bit for bit.
//!
//! [`super::losses`] holds the same losses as tensor functions, which burn's autodiff
//! differentiates (CDS uses them so, and the tests check this module against them). Here
//! each value and each gradient term is the f32 operation burn-flex and its autodiff
//! perform, in their order: sums run left to right from `-0.0` (burn-flex's sum over a
//! row), a mean over agents from `+0.0` and then a division, a division by a scalar is a
//! multiplication by its reciprocal in the backward pass, `ln` is `f32::ln`, which
//! burn-flex's unary operations call, and `exp` is [`expf`]'s, vectorized, the bits of
//! `f32::exp` where glibc picks its FMA variant (x86-64 with FMA and AVX2; elsewhere
//! burn's `exp` may differ in a last bit, ours does not), a gather's
//! gradient is `0.0 + g` at the index and `+0.0` elsewhere, and the gradient of a tensor
//! used two or three times is the sum of its terms in autodiff's order. (A NaN anywhere
//! makes the losses NaN either way, and the update fails; only the NaN's bits may differ
//! from burn's canonical one.) In burn's graph the tensor forms took about 3 ms of an
//! episode batch's update (an allocation per operation); this takes under 1 ms.

use super::method::{LossWeights, Method};
use crate::learn::expf;
use crate::learn::replay::{Batch, NO_TARGET};
use crate::learn::supervision::Supervision;

/// What [`losses`] computes for one update of `K` agents on `m` rows of `A` actions (the
/// row-sized buffers `y`, `dq` and the TD errors are reused by the next update).
#[derive(Default)]
pub struct HostLosses {
    /// The Double-DQN target `y` of every agent's row (`[K, m]`, Eq. 2).
    pub y: Vec<f32>,
    /// Per agent the TD loss (Eq. 2).
    pub td: Vec<f32>,
    /// Per agent the supervised loss (Eq. 3 or 4/6); `None` without supervision.
    pub sup: Option<Vec<f32>>,
    /// Per row the agents' mean absolute TD error, 0 on rows without a transition (the
    /// replay priorities).
    pub abs_td: Vec<f32>,
    /// The gradient of `sum_k (w_td J_DQ,k + w_sup J_sup,k)` (Eq. 7 without the L2 term)
    /// with respect to the online Q-values (`[K, m, A]`).
    pub dq: Vec<f32>,
    /// Per agent and row the TD error where the row has a transition, else 0.
    td_err: Vec<f32>,
    /// The maxima of every agent's online Q-values per row (`[K, m]`).
    pub maxima: RowMaxima,
}

/// A row's first NaN in [`RowMaxima::nan_at`] when it has none.
const NO_NAN: u32 = u32::MAX;

/// Per row of a matrix, its maxima: the values of one chain of comparisons over the row,
/// from the first value to the last (NaN passed over), found once per update for the
/// losses and the training diagnostics.
#[derive(Default)]
pub struct RowMaxima {
    /// The largest value (`-inf` when none is larger).
    pub best: Vec<f32>,
    /// The first index of `best` (0 when no value is larger than `-inf`).
    pub at: Vec<u32>,
    /// The largest of the other values: the first `best` is left out.
    pub second: Vec<f32>,
    /// The first NaN's index, [`NO_NAN`] when there is none.
    nan_at: Vec<u32>,
}

impl RowMaxima {
    /// Sets these to the maxima of the `a`-wide rows of `q` (`a > 0`; the buffers are
    /// reused), eight rows side by side: one row's comparisons are a chain of `a`
    /// dependent steps, eight rows' chains run in step.
    pub fn fill(&mut self, q: &[f32], a: usize) {
        self.best.clear();
        self.at.clear();
        self.second.clear();
        self.nan_at.clear();
        let mut blocks = q.chunks_exact(8 * a);
        for block in &mut blocks {
            self.push::<8>(block, a);
        }
        for row in blocks.remainder().chunks_exact(a) {
            self.push::<1>(row, a);
        }
    }

    /// Appends the maxima of the `L` rows of `rows`.
    #[inline(always)]
    fn push<const L: usize>(&mut self, rows: &[f32], a: usize) {
        let row: [&[f32]; L] = std::array::from_fn(|j| &rows[j * a..(j + 1) * a]);
        let (mut best, mut second) = ([f32::NEG_INFINITY; L], [f32::NEG_INFINITY; L]);
        let (mut at, mut nan_at) = ([0u32; L], [NO_NAN; L]);
        for i in 0..a {
            for j in 0..L {
                let v = row[j][i];
                // Selects, not branches: a row's order is random, so branches would
                // mispredict. A NaN is passed over, as the comparisons pass over it.
                let above = v > best[j];
                second[j] = second[j].max(if above { best[j] } else { v });
                at[j] = if above { i as u32 } else { at[j] };
                best[j] = if above { v } else { best[j] };
                nan_at[j] = if v.is_nan() {
                    nan_at[j].min(i as u32)
                } else {
                    nan_at[j]
                };
            }
        }
        self.best.extend_from_slice(&best);
        self.at.extend_from_slice(&at);
        self.second.extend_from_slice(&second);
        self.nan_at.extend_from_slice(&nan_at);
    }

    /// burn-flex's argmax of row `r`: the first of the largest values, or the first NaN
    /// (what [`first_max`] gives on the row; the tests check both).
    fn first_max(&self, r: usize) -> usize {
        match self.nan_at[r] {
            NO_NAN => self.at[r] as usize,
            nan => nan as usize,
        }
    }
}

/// The method's losses on `q` and `target`, the online and the target networks' Q-values
/// of every row of `batch` (`[K, m, A]` row-major; `target` matters on the rows that are
/// some transition's next state, but is read on every row after the first: the others
/// must be finite, e.g. zero, since their weight 0 multiplies them), and their gradient
/// with respect to `q`, into `out`.
///
/// Kept in one piece: it is the one pass over the rows the module doc describes, each
/// term's value and gradient taken in burn's order while the row is in the cache; split by
/// term it would walk the batch once per term.
pub fn losses(
    q: &[f32],
    target: &[f32],
    batch: &Batch,
    a: usize,
    method: &Method,
    gamma: f32,
    out: &mut HostLosses,
) {
    let (k, m) = (batch.actions.len(), batch.rows());
    assert!(
        q.len() == k * m * a && target.len() == k * m * a,
        "losses: bad shape"
    );
    let w = &method.weights;
    let n = (batch.transitions as f32).max(1.0);
    // Eq. 7's weights: the TD loss's gradient per weighted squared error (`sum` gives 1,
    // `* w_td` and `/ n`, a multiplication by the reciprocal backwards, scale it); the
    // supervised loss's per row, `w_sup` times the row's weight in the masked mean.
    let g_td = (1.0 * w.td) * (1.0 / n);
    // Every element of `y` and `td_err` is written below; `dq` is summed into.
    let refill = |v: &mut Vec<f32>, n: usize| {
        v.clear();
        v.resize(n, 0.0);
    };
    refill(&mut out.y, k * m);
    refill(&mut out.td, k);
    refill(&mut out.dq, k * m * a);
    refill(&mut out.td_err, k * m);
    out.sup = (method.supervision != Supervision::None).then(|| vec![0.0; k]);
    let td_err = &mut out.td_err;
    let mut exps = vec![0.0f32; a];
    out.maxima.fill(q, a);
    let maxima = &out.maxima;
    for agent in 0..k {
        let rows = |r: usize| (agent * m + r) * a..(agent * m + r + 1) * a;
        let mask = |r: usize| {
            batch
                .masks
                .get(agent)
                .and_then(|m| m.get(r * a..(r + 1) * a))
        };
        let n_expert = batch.targets[agent]
            .iter()
            .filter(|&&e| e != NO_TARGET)
            .count()
            .max(1);
        let (mut td_sum, mut sup_sum) = (-0.0f32, -0.0f32);
        // Each row's first largest Q-value: the softmax's shift of row r and the greedy
        // action of row r - 1's next state (when no action is masked).
        let first_max_of = |r: usize| maxima.first_max(agent * m + r);
        let mut here = first_max_of(0);
        for r in 0..m {
            // Eq. 2: the target of row r from row r + 1 (none after the last row).
            let next_max = (r + 1 < m).then(|| first_max_of(r + 1));
            let q_next = match next_max {
                Some(best) => {
                    let next = rows(r + 1);
                    let best = match mask(r + 1) {
                        Some(ok) => greedy(&q[next.clone()], ok),
                        None => best,
                    };
                    target[next][best]
                }
                None => 0.0,
            };
            let y = double_dqn_target(batch.rewards[agent][r], q_next, batch.not_done[r], gamma);
            out.y[agent * m + r] = y;
            let qs = &q[rows(r)];
            let grad = &mut out.dq[rows(r)];
            let act = batch.actions[agent][r] as usize;
            let weight = batch.weights[r];
            let td = y - qs[act];
            let (term, g) = td_term(td, weight, g_td);
            td_sum += term;
            grad[act] = g;
            td_err[agent * m + r] = td * sign(weight);
            // Rows without an expert action weigh 0 (their terms are zeros) and take
            // action 0, as the tensor forms do.
            let expert = batch.targets[agent][r];
            let (e, ew) = if expert == NO_TARGET {
                (0, 0.0)
            } else {
                (usize::from(expert), 1.0 / n_expert as f32)
            };
            match method.supervision {
                Supervision::None => {}
                Supervision::CrossEntropy => {
                    let g = (-(1.0 * w.sup)) * ew;
                    sup_sum += cross_entropy(qs, qs[here], e, g, grad, &mut exps) * ew;
                }
                Supervision::Margin => {
                    sup_sum += margin(qs, e, w, (1.0 * w.sup) * ew, grad) * ew;
                }
            }
            here = next_max.unwrap_or(0);
        }
        out.td[agent] = td_sum / n;
        if let Some(sup) = &mut out.sup {
            sup[agent] = match method.supervision {
                Supervision::CrossEntropy => -sup_sum,
                _ => sup_sum,
            };
        }
    }
    // The mean over agents: a sum from +0.0, then a division.
    out.abs_td = (0..m)
        .map(|r| (0..k).fold(0.0f32, |s, agent| s + td_err[agent * m + r].abs()) / k as f32)
        .collect();
}

/// The online network's greedy action in a next state (Eq. 2's inner argmax) among the
/// actions `ok` allows (the others get `-1e9` added, as in the tensor form).
fn greedy(qs: &[f32], ok: &[bool]) -> usize {
    first_max(
        qs.iter()
            .zip(ok)
            .map(|(&q, &ok)| q + if ok { 0.0 } else { -1e9 }),
    )
}

/// burn-flex's argmax: the first of the largest values, or the first NaN.
fn first_max(values: impl Iterator<Item = f32>) -> usize {
    let (mut best, mut at) = (f32::NEG_INFINITY, 0);
    for (i, v) in values.enumerate() {
        if v.is_nan() {
            return i;
        }
        // Selects, not a branch, which a row's random order would mispredict.
        let up = i == 0 || v > best;
        at = if up { i } else { at };
        best = if up { v } else { best };
    }
    at
}

/// Eq. 2's target `y = r + gamma (1 - done) Q(s', argmax_a Q(s', a; theta); theta')`, with
/// `q_next` the target network's value of the online greedy action in the next state.
fn double_dqn_target(reward: f32, q_next: f32, not_done: f32, gamma: f32) -> f32 {
    reward + (q_next * not_done) * gamma
}

/// Eq. 2 for one row: the weighted squared TD error `w td^2`, and its gradient with
/// respect to `Q(s, a)` for `g`, the loss's gradient per weighted squared error:
/// `-2 g w td`, as autodiff forms it from `td * td`.
fn td_term(td: f32, weight: f32, g: f32) -> (f32, f32) {
    let t = (g * weight) * td;
    ((td * td) * weight, 0.0 + -(t + t))
}

/// Eq. 4/6 for one row: returns `log softmax(qs)[e]`, and adds its gradient times `g`
/// (the loss's gradient with respect to that value) to `grad`, through burn's
/// `log_softmax(q) = (q - top) - ln(sum exp(q - top))` with `top` the row's largest value
/// (NaN if the row has one). `exps` holds the row's exponentials.
fn cross_entropy(
    qs: &[f32],
    top: f32,
    e: usize,
    g: f32,
    grad: &mut [f32],
    exps: &mut [f32],
) -> f32 {
    expf::exp_shifted(qs, top, exps);
    let sum = exps.iter().fold(-0.0f32, |s, &x| s + x);
    let log_p = (qs[e] - top) - sum.ln();
    // The output's gradient is `0.0 + g` at `e` and `+0.0` elsewhere; the negated terms
    // summed from -0.0 give `-(0.0 + g)`, which reaches the sum through `ln`.
    let g_e = 0.0 + g;
    let g_sum = -g_e * (1.0 / sum);
    let at_e = grad[e];
    for (d, &x) in grad.iter_mut().zip(exps.iter()) {
        *d += g_sum * x + 0.0;
    }
    grad[e] = at_e + (g_sum * exps[e] + g_e);
    log_p
}

/// Eq. 3 for one row: returns `max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`, and adds its
/// gradient times `g` to `grad` in autodiff's order (the expert's term, then the max's).
fn margin(qs: &[f32], e: usize, w: &LossWeights, g: f32, grad: &mut [f32]) -> f32 {
    let lifted = |i: usize| qs[i] + ((-f32::from(u8::from(i == e))) + 1.0) * w.margin;
    // The first largest value, or the first NaN (burn's max is NaN then too).
    let best = first_max((0..qs.len()).map(lifted));
    let top = lifted(best);
    for (i, d) in grad.iter_mut().enumerate() {
        let g_expert = if i == e { 0.0 + -g } else { 0.0 };
        let g_max = if i == best { 0.0 + g } else { 0.0 };
        *d += g_expert + g_max;
    }
    top - qs[e]
}

/// burn's `sign`: -1 or 1, and 0 for zeros and NaN.
pub(super) fn sign(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One row's maxima the plain way: the first largest value and its index, the largest
    /// of the others, the first NaN, all with NaN passed over.
    fn plain(row: &[f32]) -> (f32, u32, f32, u32) {
        let finite: Vec<(usize, f32)> = row
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .collect();
        let best = finite.iter().fold(f32::NEG_INFINITY, |b, &(_, v)| b.max(v));
        let at = finite
            .iter()
            .find(|&&(_, v)| v == best && v > f32::NEG_INFINITY)
            .map_or(0, |&(i, _)| i);
        let second = finite
            .iter()
            .filter(|&&(i, _)| i != at || best == f32::NEG_INFINITY)
            .fold(f32::NEG_INFINITY, |s, &(_, v)| s.max(v));
        let nan = row
            .iter()
            .position(|v| v.is_nan())
            .map_or(NO_NAN, |i| i as u32);
        (best, at as u32, second, nan)
    }

    #[test]
    fn row_maxima_are_each_rows_first_largest_and_the_largest_of_the_rest() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Ties, NaN, infinities and zeros of both signs, few distinct values so ties are
        // common; rows of every count around the blocks of eight.
        let pool = [
            -1.0,
            0.5,
            2.0,
            2.0,
            0.0,
            -0.0,
            f32::NAN,
            f32::NEG_INFINITY,
            f32::INFINITY,
        ];
        for a in [1, 2, 5, 13] {
            for rows in [0, 1, 7, 8, 9, 17, 40] {
                let q: Vec<f32> = (0..rows * a)
                    .map(|_| pool[rng.random_range(0..pool.len())])
                    .collect();
                let mut got = RowMaxima::default();
                // Over a longer matrix's maxima: the buffers are reused.
                got.fill(&vec![1.0; (rows + 9) * a], a);
                got.fill(&q, a);
                assert_eq!(got.best.len(), rows);
                for (r, row) in q.chunks_exact(a).enumerate() {
                    let (best, at, second, nan) = plain(row);
                    let same = |x: f32, y: f32| x == y || (x.is_nan() && y.is_nan());
                    assert!(same(got.best[r], best), "{row:?}: best {}", got.best[r]);
                    assert_eq!(got.at[r], at, "{row:?}");
                    // `max` may give either zero: compared as values.
                    assert!(same(got.second[r], second), "{row:?}: {}", got.second[r]);
                    assert_eq!(got.nan_at[r], nan, "{row:?}");
                    let argmax = if nan == NO_NAN { at } else { nan };
                    assert_eq!(got.first_max(r), argmax as usize);
                    assert_eq!(first_max(row.iter().copied()), argmax as usize);
                }
            }
        }
    }
}
