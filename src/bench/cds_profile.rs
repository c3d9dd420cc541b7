//! `dqaas bench profile --family cds`: where the time of a CDS job goes. One update of the
//! bench's batch (8 episodes x 86 steps, football 4vs8 or 2vs2 shapes) part by part, each
//! part's matrix products beside the time `gemm` takes for them on one thread, then the
//! other calls of a job (an acting step, a predictor minibatch) and what they add up to at
//! the default schedule.
//!
//! A part's time is measured inside the real update ([`CdsLearner::update_marked`]);
//! its products are counted from the shapes (`2 m k n` FLOP each, as in
//! [`super::profile`]) and timed through `gemm` at those shapes, the sum of which is the
//! part's floor. Elementwise work, reductions and autodiff's bookkeeping are not counted:
//! the time above the floor is theirs.
//!
//! [`CdsLearner::update_marked`]: crate::learn::cds::learner::CdsLearner::update_marked

use super::profile::{median, product_rate, time_passes, Product, ProductRate};
use super::{median_ms, CdsShapes, CdsUpdateWorkload};
use crate::learn::cds::learner::CdsPass;

/// The sizes of one CDS update.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CdsSizes {
    /// Agents (one head each).
    pub agents: usize,
    /// Episodes in the batch.
    pub episodes: usize,
    /// Transitions per episode (the unroll runs one more step).
    pub steps: usize,
    /// Observation width (the network's input adds the one-hot previous action).
    pub obs: usize,
    /// Global state width (the mixer's input).
    pub state: usize,
    /// Actions.
    pub actions: usize,
    /// GRU width.
    pub hidden: usize,
    /// Mixer embedding width.
    pub embed: usize,
    /// Hypernetworks' hidden width.
    pub hyper: usize,
    /// Predictors' hidden width.
    pub predictor: usize,
}

impl CdsSizes {
    fn of(w: &CdsUpdateWorkload) -> Self {
        let (b, cfg) = (&w.batch, w.learner.config());
        let actions = w.learner.networks().agent.actions();
        Self {
            agents: b.agents,
            episodes: b.episodes,
            steps: b.steps,
            obs: b.input_dim - actions,
            state: b.state_dim,
            actions,
            hidden: cfg.hidden,
            embed: cfg.mixer_embed,
            hyper: cfg.hypernet_embed,
            predictor: cfg.predictor_hidden,
        }
    }
}

/// How a product reads its operands: as stored, the left one transposed (a weight
/// gradient `X^T dY`) or the right one (an input gradient `dY W^T`).
#[derive(Clone, Copy)]
enum Read {
    Plain,
    LhsT,
    RhsT,
}

/// The update's matrix products, part by part (`batch` counts the online and the target
/// network's alike where both run).
pub fn products(s: &CdsSizes) -> Vec<Product<CdsPass>> {
    use CdsPass::*;
    use Read::*;
    let (k, b, t) = (s.agents, s.episodes, s.steps);
    let (l, n, d, h, a) = (t + 1, k * b, s.obs + s.actions, s.hidden, s.actions);
    let (all, rows, kr, (sd, e, y)) = (l * n, t * b, k * t * b, (s.state, s.embed, s.hyper));
    let (p, f, o) = (s.predictor, h + s.obs + a, s.obs);
    // Each mixer layer: name, input and output widths, and whether its input needs a
    // gradient (the hypernetworks' first layers read the state, which needs none).
    let mixer = [
        ("w1 hidden", sd, y, false),
        ("w1 out", y, e * k, true),
        ("wf hidden", sd, y, false),
        ("wf out", y, e, true),
        ("b1", sd, e, false),
        ("v hidden", sd, e, false),
        ("v out", e, 1, true),
    ];
    // A table, a product a line.
    #[rustfmt::skip]
    let mut list: Vec<(String, CdsPass, usize, [usize; 3], Read)> = [
        ("fc1 X W (online, target)", Unroll, 2, [all, d, h], Plain),
        ("GRU X W_ih (online, target)", Unroll, 2, [all, h, 3 * h], Plain),
        ("GRU h W_hh, per step (online, target)", Unroll, 2 * l, [n, h, 3 * h], Plain),
        ("fc2 h W, per agent (online, target)", Heads, 2 * k, [l * b, h, a], Plain),
        ("head_i h W_i (online, target)", Heads, 2 * k, [l * b, h, a], Plain),
        ("predictor p l1", Intrinsic, 1, [kr, f, p], Plain),
        ("predictor p l2", Intrinsic, 1, [kr, p, p], Plain),
        ("predictor p out", Intrinsic, 1, [kr, p, o], Plain),
        ("predictor q l1 (with ids)", Intrinsic, 1, [kr, f + k, p], Plain),
        ("predictor q l2 (with ids)", Intrinsic, 1, [kr, p + k, p], Plain),
        ("predictor q out", Intrinsic, 1, [kr, p, o], Plain),
        ("every head on every h", Intrinsic, k, [kr, h, a], Plain),
        ("fc2 on every h", Intrinsic, k, [rows, h, a], Plain),
        ("fc2, head_i dW = h^T dQ", Backward, 2 * k, [h, l * b, a], LhsT),
        ("fc2, head_i dh = dQ W^T", Backward, 2 * k, [l * b, a, h], RhsT),
        ("GRU dh W_hh^T, per step", Through, l, [n, 3 * h, h], RhsT),
        ("GRU da1 = dG W_ih^T", Through, 1, [all, 3 * h, h], RhsT),
        ("GRU dW_ih = a1^T dG", Through, 1, [h, all, 3 * h], LhsT),
        ("GRU dW_hh = h^T dG", Through, 1, [h, all, 3 * h], LhsT),
        ("fc1 dW = X^T dA", Through, 1, [d, all, h], LhsT),
    ]
    .into_iter()
    .map(|(label, pass, batch, mkn, read)| (label.to_string(), pass, batch, mkn, read))
    .collect();
    for (name, d_in, d_out, input_grad) in mixer {
        let mixed = format!("mixer {name} (online, target)");
        list.push((mixed, Mixer, 2, [rows, d_in, d_out], Plain));
        list.push((
            format!("mixer {name} dW"),
            Backward,
            1,
            [d_in, rows, d_out],
            LhsT,
        ));
        if input_grad {
            list.push((
                format!("mixer {name} dX"),
                Backward,
                1,
                [rows, d_out, d_in],
                RhsT,
            ));
        }
    }
    // In update order, as the parts run.
    list.sort_by_key(|p| p.1.index());
    list.into_iter()
        .map(|(label, pass, batch, [m, k, n], read)| Product {
            label,
            pass,
            batch,
            m,
            k,
            n,
            lhs_t: matches!(read, LhsT),
            rhs_t: matches!(read, RhsT),
        })
        .collect()
}

/// One part of the update.
#[derive(Clone, Debug, PartialEq)]
pub struct CdsPassRow {
    /// Which part.
    pub pass: CdsPass,
    /// Median milliseconds inside the update.
    pub ms: f64,
    /// FLOP of its products.
    pub matmul_flop: f64,
    /// Milliseconds its products take at `gemm`'s rate on their shapes.
    pub gemm_floor_ms: f64,
}

/// The profile of a CDS update and of the other calls of a job.
#[derive(Clone, Debug, PartialEq)]
pub struct CdsProfile {
    /// The shapes profiled.
    pub sizes: CdsSizes,
    /// One row per part, in update order.
    pub passes: Vec<CdsPassRow>,
    /// Median milliseconds of a whole update.
    pub update_ms: f64,
    /// Each product's rates.
    pub products: Vec<ProductRate<CdsPass>>,
    /// Median milliseconds of one acting step of 8 parallel episodes (the training loop's).
    pub acting_ms: f64,
    /// Median milliseconds of one predictor minibatch (both predictors, 256 rows).
    pub predictor_ms: f64,
    /// Predictor minibatches per update at the default schedule: `predictor_epochs`
    /// passes over the batch every `predictor_every` updates.
    pub predictor_steps_per_update: f64,
    /// Acting steps per update at the default schedule: `update_every` target steps,
    /// 8 episodes a step.
    pub acting_steps_per_update: f64,
}

impl CdsProfile {
    /// Milliseconds of acting, updating and predictor training per update at the
    /// default schedule (what a job's target phase spends, environment aside).
    pub fn per_update_ms(&self) -> [f64; 3] {
        [
            self.acting_ms * self.acting_steps_per_update,
            self.update_ms,
            self.predictor_ms * self.predictor_steps_per_update,
        ]
    }
}

/// Profiles the update of `shapes` for about `seconds` (at least 10 updates), times each
/// product for `seconds / 10`, then an acting step and a predictor minibatch.
pub fn cds_profile(shapes: CdsShapes, seconds: f64) -> CdsProfile {
    let mut w = CdsUpdateWorkload::new(shapes);
    let sizes = CdsSizes::of(&w);
    let (mut times, mut totals) = time_passes(seconds, CdsPass::ALL.len(), |mark| {
        w.learner
            .update_marked(&w.batch, None, &mut |pass| mark(pass.index()))
            .expect("finite losses");
    });
    let each = (seconds / 10.0).max(0.05);
    let rates: Vec<ProductRate<CdsPass>> = products(&sizes)
        .iter()
        .map(|p| product_rate(p, each))
        .collect();
    let passes = CdsPass::ALL
        .iter()
        .zip(&mut times)
        .map(|(&pass, t)| {
            let mine = rates.iter().filter(|r| r.product.pass == pass);
            CdsPassRow {
                pass,
                ms: median(t),
                // Folded from +0 (an empty `sum` of floats is -0).
                matmul_flop: mine.clone().fold(0.0, |a, r| a + r.product.flop()),
                gemm_floor_ms: mine.fold(0.0, |a, r| a + r.product.flop() / r.gemm_gflops / 1e6),
            }
        })
        .collect();
    let acting_ms = w.acting_ms(8, seconds);
    let predictor_ms = median_ms(seconds, || w.train_predictors());
    let cfg = crate::learn::cds::config::CdsConfig::default();
    let minibatches = (sizes.episodes * sizes.steps * sizes.agents).div_ceil(cfg.predictor_batch);
    CdsProfile {
        sizes,
        passes,
        update_ms: median(&mut totals),
        products: rates,
        acting_ms,
        predictor_ms,
        predictor_steps_per_update: (cfg.predictor_epochs * minibatches) as f64
            / cfg.predictor_every as f64,
        acting_steps_per_update: cfg.update_every as f64 / 8.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_4vs8_update_multiplies_what_its_networks_hold() {
        let w = CdsUpdateWorkload::new(CdsShapes::Football4v8);
        let s = CdsSizes::of(&w);
        assert_eq!(
            (s.agents, s.episodes, s.steps, s.obs, s.state),
            (4, 8, 86, 64, 64)
        );
        assert_eq!(
            (s.actions, s.hidden, s.embed, s.hyper, s.predictor),
            (12, 64, 32, 64, 128)
        );
        let ps = products(&s);
        let flop = |pass| -> f64 {
            ps.iter()
                .filter(|p| p.pass == pass)
                .map(Product::flop)
                .sum()
        };
        // Online and target unrolls over 87 steps of 32 rows: fc1 76 -> 64, then the
        // GRU's input and hidden products 64 -> 192.
        let rows = 87.0 * 32.0;
        let unroll = 2.0 * 2.0 * rows * (76.0 * 64.0 + 2.0 * 64.0 * 192.0);
        assert_eq!(flop(CdsPass::Unroll), unroll);
        // The hand-written pass through time: the hidden and input gradients, then the
        // three weight gradients.
        let through = 2.0 * rows * (4.0 * 192.0 * 64.0 + 76.0 * 64.0);
        assert_eq!(flop(CdsPass::Through), through);
        // The predictors dominate the intrinsic reward: 4 agents x 688 rows.
        let kr = 4.0 * 688.0;
        let p = 2.0 * kr * (140.0 * 128.0 + 128.0 * 128.0 + 128.0 * 64.0);
        let q = 2.0 * kr * (144.0 * 128.0 + 132.0 * 128.0 + 128.0 * 64.0);
        let heads = 2.0 * 4.0 * (kr + 688.0) * 64.0 * 12.0;
        assert_eq!(flop(CdsPass::Intrinsic), p + q + heads);
        assert_eq!(flop(CdsPass::Losses), 0.0);
        assert_eq!(flop(CdsPass::Optimizer), 0.0);
    }
}
