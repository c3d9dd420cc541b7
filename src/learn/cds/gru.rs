//! The CDS agents' GRU cell, PyTorch's `nn.GRU` equations (gate order r, z, n, the reset
//! gate applied after the hidden product), its unroll over whole episodes and its
//! back-propagation through time, by hand on host rows.
//!
//! Autodiff through a step-by-step unroll costs a graph node per small operation per
//! step, and each of burn's element-wise operations an allocation and a pass (about
//! fifteen per step on rows of 64 to 192 values), so the recurrence runs on host values:
//! per step one hidden product through [`Weights`] and one pass over the gates. That pass
//! performs, element by element, the tensor operations the cell is written in (`exp`
//! then `+ 1` then the reciprocal for a sigmoid, `2 sigmoid(2 x) - 1` for tanh; burn-flex's
//! are single IEEE operations and glibc's `expf`, which [`expf`] reproduces), so it gives
//! their bits. The unroll keeps what the backward pass needs ([`GruTape`]); the backward
//! pass runs per step only the recurrence and takes every weight gradient as one product
//! over all steps.

use super::dense::uniform;
use crate::learn::expf;
use crate::learn::linalg::{
    column_sums, gather_rows, scatter_rows, times, times_transposed_values_of,
    transpose_times_values_of, values, Weights,
};
use burn::module::{Module, Param, ParamId};
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use std::borrow::Cow;
use std::ops::Range;

/// One GRU cell: `r = s(W_ir x + b_ir + W_hr h + b_hr)`, `z = s(W_iz x + .. )`,
/// `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`, `h' = (1 - z) n + z h`.
#[derive(Module, Debug)]
pub struct GruCell {
    /// `[d_in, 3 H]`, columns r, z, n.
    pub(super) w_ih: Param<Tensor<2>>,
    /// `[1, 3 H]`.
    pub(super) b_ih: Param<Tensor<2>>,
    /// `[H, 3 H]`.
    pub(super) w_hh: Param<Tensor<2>>,
    /// `[1, 3 H]`.
    pub(super) b_hh: Param<Tensor<2>>,
}

/// What [`GruCell::backward`] needs of an unroll of `steps` steps of `rows` rows: per
/// step the hidden state after it, the gates `[r, z]`, the candidate `n` and the hidden
/// product `W_hn h + b_hn`, step-major.
pub struct GruTape {
    steps: usize,
    rows: usize,
    /// The steps each row ran ([`GruCell::unroll`]'s `lens`); `None`: every step.
    lens: Option<Vec<usize>>,
    /// `[steps, rows, H]`.
    hs: Vec<f32>,
    /// `[steps, rows, 2 H]`.
    rz: Vec<f32>,
    /// `[steps, rows, H]`.
    n: Vec<f32>,
    /// `[steps, rows, H]`.
    ghn: Vec<f32>,
}

impl GruTape {
    /// The hidden state after every step, `[steps, rows, H]`.
    pub fn hidden_states(&self) -> &[f32] {
        &self.hs
    }

    /// [`Self::hidden_states`], taken.
    pub fn into_hidden_states(self) -> Vec<f32> {
        self.hs
    }
}

/// The gradients [`GruCell::backward`] gives: the cell's, and its input's.
pub struct GruGradients {
    /// `(id, gradient)` of `W_ih`, `b_ih`, `W_hh`, `b_hh`.
    pub params: Vec<(ParamId, Tensor<2>)>,
    /// The loss gradient of the inputs, `[steps * rows, d_in]` values.
    pub input: Vec<f32>,
}

impl GruCell {
    /// A fresh cell of `d_in` inputs and width `h`, PyTorch's default initialisation.
    pub(super) fn init<R: Rng>(d_in: usize, h: usize, rng: &mut R, device: &Device) -> Self {
        let bound = 1.0 / (h as f32).sqrt();
        let mut p = |rows: usize| {
            Param::from_data(
                TensorData::new(uniform(rng, bound, rows * 3 * h), [rows, 3 * h]),
                device,
            )
        };
        Self {
            w_ih: p(d_in),
            b_ih: p(1),
            w_hh: p(h),
            b_hh: p(1),
        }
    }

    /// The width `H`.
    pub fn hidden(&self) -> usize {
        self.w_hh.dims()[0]
    }

    /// `x W_ih + b_ih` for inputs `x` `[R, d_in]`: every step's input product at once.
    pub fn input_product(&self, x: &Tensor<2>) -> Tensor<2> {
        times(x, &self.w_ih.val(), Some(&self.b_ih.val()))
    }

    /// [`Self::input_product`] on host rows: `x` is `rows x d_in` values.
    pub fn input_product_values(&self, x: &[f32], rows: usize) -> Vec<f32> {
        Weights::new(&self.w_ih.val(), Some(&self.b_ih.val())).times_values(x, rows)
    }

    /// [`Self::input_product_values`] of `rows` rows out of a product of `whole` rows,
    /// each row the bits the whole product gives it.
    pub fn input_product_values_of(&self, x: &[f32], rows: usize, whole: usize) -> Vec<f32> {
        Weights::new(&self.w_ih.val(), Some(&self.b_ih.val())).times_values_of(x, rows, whole)
    }

    /// The next hidden state `[N, H]` from the input `x` `[N, d_in]` and `h` `[N, H]`.
    pub fn forward(&self, x: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
        let n = x.dims()[0];
        let tape = self.unroll(
            &values(&self.input_product(&x)),
            &values(&h),
            1,
            n,
            false,
            None,
        );
        Tensor::from_data(TensorData::new(tape.hs, [n, self.hidden()]), &x.device())
    }

    /// Runs `steps` steps of `rows` rows from the state `h0` (`rows x H`), given every
    /// step's input product `gi` (`[steps, rows, 3 H]`, [`Self::input_product`]). With
    /// `taped`, the tape keeps every step's gates for [`Self::backward`]; without, only
    /// the hidden states are whole. `lens` (one per row) stops a row after that many
    /// steps (an episode's padding): its later hidden states and gates stay zero, the
    /// other rows' are the bits of the whole unroll.
    pub fn unroll(
        &self,
        gi: &[f32],
        h0: &[f32],
        steps: usize,
        rows: usize,
        taped: bool,
        lens: Option<&[usize]>,
    ) -> GruTape {
        let hd = self.hidden();
        let (size, kept) = (rows * hd, if taped { steps } else { 1 });
        assert_eq!(gi.len(), steps * 3 * size, "gi is [steps, rows, 3 H]");
        assert_eq!(h0.len(), size, "h0 is [rows, H]");
        let mut tape = GruTape {
            steps,
            rows,
            lens: lens.map(<[usize]>::to_vec),
            hs: vec![0.0; steps * size],
            rz: vec![0.0; kept * 2 * size],
            n: vec![0.0; kept * size],
            ghn: vec![0.0; kept * size],
        };
        let hh = Weights::new(&self.w_hh.val(), Some(&self.b_hh.val()));
        let mut scratch = vec![0.0; 2 * size];
        for t in 0..steps {
            let live = live_rows(lens, t, rows);
            let (done, rest) = tape.hs.split_at_mut(t * size);
            let h = if t == 0 { h0 } else { &done[(t - 1) * size..] };
            let gi = &gi[t * 3 * size..(t + 1) * 3 * size];
            let s = if taped { t } else { 0 };
            let out = StepOut {
                rz: &mut tape.rz[s * 2 * size..(s + 1) * 2 * size],
                n: &mut tape.n[s * size..(s + 1) * size],
                ghn: &mut tape.ghn[s * size..(s + 1) * size],
                next: &mut rest[..size],
            };
            if live.len() == rows {
                let gh = hh.times_values(h, rows);
                gates(gi, &gh, h, hd, &mut scratch, out);
            } else if !live.is_empty() {
                live_step(&hh, [gi, h], &live, hd, &mut scratch, out);
            }
        }
        tape
    }

    /// Back-propagation through time of a taped unroll from a zero state, given the loss
    /// gradient `dh` of every step's hidden state (`[steps, rows, H]`) and the unroll's
    /// inputs `x` (`[steps * rows, d_in]` values). The steps an unroll's `lens` left out
    /// have no gradient (their `dh` must be zero) and are left out here too.
    pub fn backward(&self, tape: &GruTape, x: &[f32], dh: &[f32]) -> GruGradients {
        let (hd, rows, steps) = (self.hidden(), tape.rows, tape.steps);
        let size = rows * hd;
        assert_eq!(tape.rz.len(), steps * 2 * size, "a taped unroll");
        assert_eq!(dh.len(), steps * size, "dh is [steps, rows, H]");
        let w_hh_t = Weights::new(&self.w_hh.val().inner().transpose(), None);
        let (mut dgi, mut dgh) = (vec![0.0; steps * 3 * size], vec![0.0; steps * 3 * size]);
        let mut carry = vec![0.0; size];
        let zeros = vec![0.0; size];
        for t in (0..steps).rev() {
            let live = live_rows(tape.lens.as_deref(), t, rows);
            let h_prev = if t == 0 {
                &zeros[..]
            } else {
                &tape.hs[(t - 1) * size..t * size]
            };
            let step = StepTape {
                rz: &tape.rz[t * 2 * size..(t + 1) * 2 * size],
                n: &tape.n[t * size..(t + 1) * size],
                ghn: &tape.ghn[t * size..(t + 1) * size],
                h_prev,
            };
            let dh_t = &dh[t * size..(t + 1) * size];
            let out = [
                &mut dgi[t * 3 * size..(t + 1) * 3 * size],
                &mut dgh[t * 3 * size..(t + 1) * 3 * size],
            ];
            step_back(&w_hh_t, step, dh_t, &live, hd, &mut carry, out);
        }
        let mut h_prev = zeros;
        h_prev.extend_from_slice(&tape.hs[..steps.saturating_sub(1) * size]);
        let active = live_slots(tape.lens.as_deref(), 0..steps, rows);
        self.gradients(x, &h_prev, [&dgi, &dgh], &active)
    }

    /// The weight gradients and the input's from every step's gradients of the input and
    /// hidden products (`[dgi, dgh]`, zero outside the slots `active`), each product
    /// over the rows `active` of all steps.
    fn gradients(
        &self,
        x: &[f32],
        h_prev: &[f32],
        [dgi, dgh]: [&[f32]; 2],
        active: &[usize],
    ) -> GruGradients {
        let (hd, all) = (self.hidden(), h_prev.len() / self.hidden());
        let (d_in, dev) = (x.len() / all, self.w_ih.val().device());
        let tensor = |v: Vec<f32>, shape: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v, shape), &dev)
        };
        let (dgi_a, dgh_a) = (rows_of(dgi, 3 * hd, active), rows_of(dgh, 3 * hd, active));
        let w_ih = values(&self.w_ih.val());
        let input = times_transposed_values_of(&dgi_a, active.len(), all, &w_ih, d_in);
        let input = match active.len() == all {
            true => input,
            false => scatter_rows(&input, d_in, active, all),
        };
        let (x, h_prev) = (rows_of(x, d_in, active), rows_of(h_prev, hd, active));
        let dw_ih = transpose_times_values_of(&x, d_in, &dgi_a, 3 * hd, active, all);
        let dw_hh = transpose_times_values_of(&h_prev, hd, &dgh_a, 3 * hd, active, all);
        GruGradients {
            params: vec![
                (self.w_ih.id, tensor(dw_ih, [d_in, 3 * hd])),
                (self.b_ih.id, tensor(column_sums(dgi, 3 * hd), [1, 3 * hd])),
                (self.w_hh.id, tensor(dw_hh, [hd, 3 * hd])),
                (self.b_hh.id, tensor(column_sums(dgh, 3 * hd), [1, 3 * hd])),
            ],
            input,
        }
    }

    /// The ids of `W_ih`, `b_ih`, `W_hh`, `b_hh`.
    pub fn param_ids(&self) -> [ParamId; 4] {
        [self.w_ih.id, self.b_ih.id, self.w_hh.id, self.b_hh.id]
    }
}

/// Where [`gates`] writes one step (rows of `H` values but `rz`'s of `2 H`).
struct StepOut<'a> {
    rz: &'a mut [f32],
    n: &'a mut [f32],
    ghn: &'a mut [f32],
    next: &'a mut [f32],
}

/// One step's gates from the input product `gi` and the hidden product `gh` (rows of
/// `[r, z, n]`, `3 hd` values) and the state `h`: `rz = s(gi + gh)` over the first
/// `2 hd` columns, `n = tanh(gi_n + r ghn)`, `h' = n + z (h - n)`, each operation the
/// tensor formulation's (see the module docs); `scratch` holds `2 hd` values a row.
fn gates(gi: &[f32], gh: &[f32], h: &[f32], hd: usize, scratch: &mut [f32], out: StepOut) {
    let (w, rows) = (3 * hd, h.len() / hd);
    for r in 0..rows {
        for c in 0..2 * hd {
            out.rz[r * 2 * hd + c] = -(gi[r * w + c] + gh[r * w + c]);
        }
    }
    sigmoid_of_negated(out.rz, scratch);
    let q = &mut scratch[..rows * hd];
    for r in 0..rows {
        for c in 0..hd {
            let (i, g) = (r * hd + c, r * w + 2 * hd + c);
            out.ghn[i] = gh[g];
            q[i] = -((gi[g] + out.rz[r * 2 * hd + c] * gh[g]) * 2.0);
        }
    }
    let (q, e) = scratch.split_at_mut(rows * hd);
    expf::exp_each(q, &mut e[..rows * hd]);
    for r in 0..rows {
        for c in 0..hd {
            let i = r * hd + c;
            let n = (1.0 / (e[i] + 1.0)) * 2.0 - 1.0;
            let z = out.rz[r * 2 * hd + hd + c];
            out.n[i] = n;
            out.next[i] = n + z * (h[i] - n);
        }
    }
}

/// One step of the rows `live` only: [`gates`] on those rows of `gi` and `h` (`[gi, h]`),
/// written to their places in `out` (the other rows left as they are).
fn live_step(
    hh: &Weights,
    [gi, h]: [&[f32]; 2],
    live: &[usize],
    hd: usize,
    scratch: &mut [f32],
    out: StepOut,
) {
    let (m, rows) = (live.len(), h.len() / hd);
    let (gi, h) = (gather_rows(gi, 3 * hd, live), gather_rows(h, hd, live));
    let gh = hh.times_values_of(&h, m, rows);
    let (mut rz, mut n) = (vec![0.0; m * 2 * hd], vec![0.0; m * hd]);
    let (mut ghn, mut next) = (vec![0.0; m * hd], vec![0.0; m * hd]);
    let compact = StepOut {
        rz: &mut rz,
        n: &mut n,
        ghn: &mut ghn,
        next: &mut next,
    };
    gates(&gi, &gh, &h, hd, scratch, compact);
    for (i, &r) in live.iter().enumerate() {
        out.rz[r * 2 * hd..(r + 1) * 2 * hd].copy_from_slice(&rz[i * 2 * hd..(i + 1) * 2 * hd]);
        for (dst, src) in [
            (&mut *out.n, &n),
            (&mut *out.ghn, &ghn),
            (&mut *out.next, &next),
        ] {
            dst[r * hd..(r + 1) * hd].copy_from_slice(&src[i * hd..(i + 1) * hd]);
        }
    }
}

/// `1 / (exp(q) + 1)` for each `q` of `v`, in place (the sigmoid of `-q`, in the
/// operations of `1 / (1 + exp(-x))`); `scratch` is as long as `v`.
fn sigmoid_of_negated(v: &mut [f32], scratch: &mut [f32]) {
    let e = &mut scratch[..v.len()];
    expf::exp_each(v, e);
    for (v, &e) in v.iter_mut().zip(e.iter()) {
        *v = 1.0 / (e + 1.0);
    }
}

/// The rows that run at step `t` (every row without `lens`).
fn live_rows(lens: Option<&[usize]>, t: usize, rows: usize) -> Vec<usize> {
    (0..rows)
        .filter(|&r| lens.is_none_or(|l| l[r] > t))
        .collect()
}

/// The slots `t * rows + r` of the steps `steps` whose row `r` runs at step `t`.
pub fn live_slots(lens: Option<&[usize]>, steps: Range<usize>, rows: usize) -> Vec<usize> {
    steps
        .flat_map(|t| {
            live_rows(lens, t, rows)
                .into_iter()
                .map(move |r| t * rows + r)
        })
        .collect()
}

/// The rows `at` of `v` (rows of `width`), borrowed when they are all of them.
fn rows_of<'a>(v: &'a [f32], width: usize, at: &[usize]) -> Cow<'a, [f32]> {
    match at.len() * width == v.len() {
        true => Cow::Borrowed(v),
        false => Cow::Owned(gather_rows(v, width, at)),
    }
}

/// One step back through the rows `live` of a step: [`gates_backward`] and the hidden
/// product's transpose on those rows, their `[dgi, dgh]` written to `out` and `carry`
/// (the gradient reaching the step before) updated; the other rows' stay zero.
fn step_back(
    w_hh_t: &Weights,
    s: StepTape,
    dh: &[f32],
    live: &[usize],
    hd: usize,
    carry: &mut [f32],
    [dgi, dgh]: [&mut [f32]; 2],
) {
    let (rows, m) = (dh.len() / hd, live.len());
    if m == 0 {
        return;
    }
    let step = StepTape {
        rz: &rows_of(s.rz, 2 * hd, live),
        n: &rows_of(s.n, hd, live),
        ghn: &rows_of(s.ghn, hd, live),
        h_prev: &rows_of(s.h_prev, hd, live),
    };
    let w = 3 * hd;
    let (mut dgi_l, mut dgh_l, mut gz) = (vec![0.0; m * w], vec![0.0; m * w], vec![0.0; m * hd]);
    let carry_l = rows_of(carry, hd, live).into_owned();
    let dh = rows_of(dh, hd, live);
    gates_backward(step, &dh, &carry_l, hd, &mut dgi_l, &mut dgh_l, &mut gz);
    let through = w_hh_t.times_values_of(&dgh_l, m, rows);
    for (i, &r) in live.iter().enumerate() {
        dgi[r * w..(r + 1) * w].copy_from_slice(&dgi_l[i * w..(i + 1) * w]);
        dgh[r * w..(r + 1) * w].copy_from_slice(&dgh_l[i * w..(i + 1) * w]);
        for c in 0..hd {
            carry[r * hd + c] = gz[i * hd + c] + through[i * hd + c];
        }
    }
}

/// What [`gates_backward`] reads of one step's tape.
struct StepTape<'a> {
    rz: &'a [f32],
    n: &'a [f32],
    ghn: &'a [f32],
    h_prev: &'a [f32],
}

/// One step back through [`gates`]: from the gradient `dh + carry` of its output, the
/// gradients of the input product `dgi` and of the hidden product `dgh` (rows of
/// `[r, z, n]`) and `gz = g z`, the part of the carry that bypasses the hidden product.
#[allow(clippy::too_many_arguments)]
fn gates_backward(
    s: StepTape,
    dh: &[f32],
    carry: &[f32],
    hd: usize,
    dgi: &mut [f32],
    dgh: &mut [f32],
    gz: &mut [f32],
) {
    let rows = dh.len() / hd;
    for r in 0..rows {
        for c in 0..hd {
            let (i, j, o) = (r * hd + c, r * 2 * hd + c, r * 3 * hd + c);
            let (rg, z, n) = (s.rz[j], s.rz[j + hd], s.n[i]);
            let g = dh[i] + carry[i];
            // h' = n + z (h - n): through n (tanh), z (sigmoid) and the carried h.
            let dn_pre = g * (-z + 1.0) * (-(n * n) + 1.0);
            let dz = g * (s.h_prev[i] - n);
            let dr = dn_pre * s.ghn[i];
            let (dr_pre, dz_pre) = (dr * (rg * (-rg + 1.0)), dz * (z * (-z + 1.0)));
            dgi[o] = dr_pre;
            dgi[o + hd] = dz_pre;
            dgi[o + 2 * hd] = dn_pre;
            dgh[o] = dr_pre;
            dgh[o + hd] = dz_pre;
            dgh[o + 2 * hd] = dn_pre * rg;
            gz[i] = g * z;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The cell as burn tensor operations (the formulation whose bits [`GruCell::unroll`]
    /// gives, and a graph for autodiff): `steps` steps of the inputs `x` (`[steps * N,
    /// d_in]`) from a zero state, the hidden states `[steps, N, H]`.
    pub(crate) fn tensor_unroll(cell: &GruCell, x: Tensor<2>, steps: usize) -> Tensor<3> {
        let sigmoid = |x: Tensor<2>| x.neg().exp().add_scalar(1.0).recip();
        let (hd, rows) = (cell.hidden(), x.dims()[0] / steps);
        let gi = cell.input_product(&x);
        let hh = Weights::new(&cell.w_hh.val(), Some(&cell.b_hh.val()));
        let mut h = Tensor::<2>::zeros([rows, hd], &x.device());
        let mut out = Vec::with_capacity(steps);
        for t in 0..steps {
            let gi = gi.clone().narrow(0, t * rows, rows);
            let gh = hh.times(&h);
            let rz = sigmoid(gi.clone().narrow(1, 0, 2 * hd) + gh.clone().narrow(1, 0, 2 * hd));
            let (r, z) = (rz.clone().narrow(1, 0, hd), rz.narrow(1, hd, hd));
            let pre = gi.narrow(1, 2 * hd, hd) + r * gh.narrow(1, 2 * hd, hd);
            let n = sigmoid(pre * 2.0) * 2.0 - 1.0;
            h = n.clone() + z * (h - n);
            out.push(h.clone());
        }
        Tensor::stack(out, 0)
    }

    #[test]
    fn a_fresh_cell_draws_within_pytorchs_bound() {
        // U(-1/sqrt(H), 1/sqrt(H)) for every weight: H = 16, a bound of 0.25, which
        // hundreds of draws come close to.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let cell = GruCell::init(8, 16, &mut rng, &Device::flex());
        for w in [&cell.w_ih, &cell.w_hh] {
            let largest = values(&w.val()).iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!((0.24..0.25).contains(&largest), "{largest}");
        }
    }

    #[test]
    fn the_unroll_gives_the_tensor_operations_bits() {
        // The exponentials are glibc's FMA variant's bits (`expf`), burn's those of this
        // process's `f32::exp`: the same on x86-64 with FMA.
        if !expf::libm_is_ours() {
            assert!(
                !crate::simd::Level::Avx2.available(),
                "f32::exp is not glibc's FMA variant on a CPU with FMA"
            );
            eprintln!("not compared: this CPU has no FMA");
            return;
        }
        let dev = Device::flex();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // CDS's rows at 4vs8 and 2vs2 (agents x 8 episodes, width 64), and a cell small
        // enough for burn's own products.
        for (rows, d, hd, steps) in [(32, 64, 64, 20), (16, 64, 64, 20), (3, 4, 5, 6)] {
            let cell = GruCell::init(d, hd, &mut rng, &dev);
            let x: Vec<f32> = (0..steps * rows * d)
                .map(|i| (i as f32 * 0.37).sin() * 2.0)
                .collect();
            let x = Tensor::<2>::from_data(TensorData::new(x, [steps * rows, d]), &dev);
            let want = values(&tensor_unroll(&cell, x.clone(), steps));
            let gi = values(&cell.input_product(&x));
            let tape = cell.unroll(&gi, &vec![0.0; rows * hd], steps, rows, true, None);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(tape.hidden_states()), bits(&want), "{rows} x {hd}");
            let last = cell.unroll(&gi, &vec![0.0; rows * hd], steps, rows, false, None);
            assert_eq!(
                bits(last.hidden_states()),
                bits(&want),
                "untaped {rows} x {hd}"
            );
        }
    }

    #[test]
    fn rows_stopped_by_their_lengths_keep_the_whole_unrolls_bits() {
        // 8 rows of 64 (a 2vs2 batch's): lengths from 1 to every step; the one-row tail
        // is a product `gemm` would not pack on its own.
        let (rows, d, hd, steps) = (8, 64, 64, 9);
        let cell = GruCell::init(
            d,
            hd,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(4),
            &Device::flex(),
        );
        let gi: Vec<f32> = (0..steps * rows * 3 * hd)
            .map(|i| (i as f32 * 0.13).sin())
            .collect();
        let lens = [9, 1, 4, 9, 2, 7, 3, 5];
        let h0 = vec![0.0; rows * hd];
        let whole = cell.unroll(&gi, &h0, steps, rows, true, None);
        let cut = cell.unroll(&gi, &h0, steps, rows, true, Some(&lens));
        for t in 0..steps {
            for r in 0..rows {
                let at = (t * rows + r) * hd..(t * rows + r + 1) * hd;
                let (w, c) = (&whole.hs[at.clone()], &cut.hs[at.clone()]);
                if t < lens[r] {
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(w), bits(c), "step {t}, row {r}");
                    assert_eq!(whole.ghn[at.clone()], cut.ghn[at], "step {t}, row {r}");
                } else {
                    assert!(c.iter().all(|&v| v == 0.0), "padding at step {t}, row {r}");
                }
            }
        }
    }

    #[test]
    fn back_through_time_without_the_padding_gives_the_whole_gradients_bits() {
        // 4vs8's 32 rows over 20 steps: 640 slots, more than one block of a weight
        // gradient's contraction, so leaving rows out must keep the blocks.
        let (rows, d, hd, steps) = (32, 64, 64, 20);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let cell = GruCell::init(d, hd, &mut rng, &Device::flex());
        let wave = |n: usize, f: f32| (0..n).map(|i| (i as f32 * f).sin()).collect::<Vec<_>>();
        let (x, gi) = (
            wave(steps * rows * d, 0.29),
            wave(steps * rows * 3 * hd, 0.13),
        );
        let lens: Vec<usize> = (0..rows).map(|r| 1 + (r * 7) % steps).collect();
        let h0 = vec![0.0; rows * hd];
        // The loss gradient of the padding is zero, as in the update.
        let mut dh = wave(steps * rows * hd, 0.71);
        for (i, v) in dh.iter_mut().enumerate() {
            if lens[(i / hd) % rows] <= i / hd / rows {
                *v = 0.0;
            }
        }
        let whole = cell.unroll(&gi, &h0, steps, rows, true, None);
        let cut = cell.unroll(&gi, &h0, steps, rows, true, Some(&lens));
        let (w, c) = (cell.backward(&whole, &x, &dh), cell.backward(&cut, &x, &dh));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for ((_, gw), (_, gc)) in w.params.iter().zip(&c.params) {
            assert_eq!(bits(&values(gw)), bits(&values(gc)));
        }
        assert_eq!(w.input, c.input);
    }

    #[test]
    fn the_gru_cell_follows_pytorch_equations() {
        let dev = Device::flex();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (d, h) = (3, 2);
        let cell = GruCell::init(d, h, &mut rng, &dev);
        let vals = |p: &Param<Tensor<2>>| p.val().into_data().try_into_vec::<f32>().unwrap();
        let (wi, bi, wh, bh) = (
            vals(&cell.w_ih),
            vals(&cell.b_ih),
            vals(&cell.w_hh),
            vals(&cell.b_hh),
        );
        let x = [0.3f32, -0.7, 1.1];
        let h0 = [0.5f32, -0.2];
        let got = cell
            .forward(
                Tensor::from_data(TensorData::new(x.to_vec(), [1, d]), &dev),
                Tensor::from_data(TensorData::new(h0.to_vec(), [1, h]), &dev),
            )
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        // Gate g's column c: W[i][g * h + c].
        let gi = |g: usize, c: usize| {
            f64::from(bi[g * h + c])
                + (0..d)
                    .map(|i| f64::from(x[i] * wi[i * 3 * h + g * h + c]))
                    .sum::<f64>()
        };
        let gh = |g: usize, c: usize| {
            f64::from(bh[g * h + c])
                + (0..h)
                    .map(|i| f64::from(h0[i] * wh[i * 3 * h + g * h + c]))
                    .sum::<f64>()
        };
        for c in 0..h {
            let r = sig(gi(0, c) + gh(0, c));
            let z = sig(gi(1, c) + gh(1, c));
            let n = (gi(2, c) + r * gh(2, c)).tanh();
            let want = (1.0 - z) * n + z * f64::from(h0[c]);
            assert!((f64::from(got[c]) - want).abs() < 1e-6, "{got:?} vs {want}");
        }
    }
}
