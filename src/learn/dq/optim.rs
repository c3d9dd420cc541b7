//! The optimiser step of the DQN update on host vectors: each agent's gradient clipped to
//! a norm, then Adam. The arithmetic is burn's (`burn-optim`'s Adam with its default
//! configuration, burn-flex's sequential sums), operation for operation, so the numbers
//! are the same bit for bit (`learner` tests compare them), without a tensor operation
//! per step of the formula (a few hundred per update for eight parameter tensors).

use serde::{Deserialize, Serialize};

/// Adam's `beta_1` and `beta_2` (burn's `AdamConfig` defaults).
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
/// Adam's `epsilon`, burn's `AdamConfig` default (the DQN family's).
pub const EPSILON: f32 = 1e-5;

/// Rescales each agent's whole gradient (all its parameter tensors together) to an L2
/// norm of at most `max_norm`, as `torch.nn.utils.clip_grad_norm_` does per network.
/// Every tensor of `grads` is agent-major with `agents` equal slices.
///
/// Sums as burn's `g.powi(2).sum_dim(2).sum_dim(1)` per `[agents, a, b]` tensor, added
/// tensor after tensor: the squares of each row of `b` in order, then the rows in order.
pub fn clip_per_agent(grads: &mut [Vec<f32>], rows: &[usize], agents: usize, max_norm: f32) {
    let mut squared: Option<Vec<f32>> = None;
    for (g, &r) in grads.iter().zip(rows) {
        let per_agent = g.len() / agents;
        let b = per_agent / r;
        let sums: Vec<f32> = g
            .chunks_exact(per_agent)
            .map(|agent| {
                agent
                    .chunks_exact(b)
                    .map(|row| row.iter().map(|v| v * v).fold(0.0f32, |s, v| s + v))
                    .fold(0.0f32, |s, v| s + v)
            })
            .collect();
        squared = Some(match squared {
            None => sums,
            Some(acc) => acc.iter().zip(&sums).map(|(a, b)| a + b).collect(),
        });
    }
    let Some(squared) = squared else { return };
    for (k, sq) in squared.into_iter().enumerate() {
        let scale = clip_scale(sq, max_norm);
        for g in grads.iter_mut() {
            let per_agent = g.len() / agents;
            for v in &mut g[k * per_agent..(k + 1) * per_agent] {
                *v *= scale;
            }
        }
    }
}

/// The factor that clips a gradient of squared L2 norm `squared` to norm `max_norm`, as
/// burn computes `clamp_max(max_norm / (norm + 1e-6), 1)` (a NaN kept).
pub fn clip_scale(squared: f32, max_norm: f32) -> f32 {
    let scale = (squared.sqrt() + 1e-6).recip() * max_norm;
    if scale.is_nan() || scale < 1.0 {
        scale
    } else {
        1.0
    }
}

/// Adam's state: the step count and each parameter tensor's two moments.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    time: i32,
    moment_1: Vec<Vec<f32>>,
    moment_2: Vec<Vec<f32>>,
}

impl Adam {
    /// One Adam step with learning rate `lr` and epsilon `epsilon` ([`EPSILON`]: burn's
    /// default) on every parameter tensor of `params`, whose gradients are `grads` (same
    /// order and lengths).
    pub fn step(&mut self, lr: f64, epsilon: f32, params: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        let (f1, f2) = (1.0 - BETA_1, 1.0 - BETA_2);
        let first = self.time == 0;
        if first {
            self.moment_1 = grads.iter().map(|g| vec![0.0; g.len()]).collect();
            self.moment_2 = self.moment_1.clone();
        }
        self.time += 1;
        let bias_correction2_sqrt = (1.0 - BETA_2.powi(self.time)).sqrt();
        let combined = bias_correction2_sqrt / (1.0 - BETA_1.powi(self.time));
        let eps = epsilon * bias_correction2_sqrt;
        let coefs = [f1, f2, combined, eps, lr as f32];
        for (((w, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.moment_1)
            .zip(&mut self.moment_2)
        {
            adam_update(w, g, m, v, coefs, first);
        }
    }
}

crate::simd::leveled! {
    /// [`adam_update_body`] at the [`crate::simd::level`] (element-wise: the same bits at
    /// every level).
    fn adam_update<>(
        w: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        coefs: [f32; 5],
        first: bool,
    ) = adam_update_body;
}

/// One Adam step of one tensor, burn's operations in burn's order; `coefs` are
/// `1 - beta_1`, `1 - beta_2`, the combined bias correction, epsilon (bias-corrected) and
/// the learning rate.
#[inline(always)]
fn adam_update_body(
    w: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    coefs: [f32; 5],
    first: bool,
) {
    let [f1, f2, combined, eps, lr] = coefs;
    let n = w.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        // burn's first step starts the moments from the gradient, not from zero.
        (m[i], v[i]) = if first {
            (g[i] * f1, (g[i] * g[i]) * f2)
        } else {
            (
                m[i] * BETA_1 + g[i] * f1,
                v[i] * BETA_2 + (g[i] * g[i]) * f2,
            )
        };
        w[i] -= ((m[i] * combined) / (v[i].sqrt() + eps)) * lr;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_bounds_each_agent_by_its_own_norm() {
        // Agent 0: norm 50 over two tensors -> scaled to 10; agent 1: norm 5 -> unchanged.
        let mut grads = vec![vec![30.0, 0.0, 3.0, 0.0], vec![0.0, 40.0, 0.0, 4.0]];
        clip_per_agent(&mut grads, &[1, 1], 2, 10.0);
        let got = grads.concat();
        for (got, want) in got.iter().zip([6.0, 0.0, 3.0, 0.0, 0.0, 8.0, 0.0, 4.0]) {
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        }
    }

    #[test]
    fn adam_moves_against_the_gradient_by_about_the_learning_rate() {
        let mut adam = Adam::default();
        let mut params = vec![vec![1.0, -1.0, 0.5]];
        adam.step(0.01, EPSILON, &mut params, &[vec![2.0, -3.0, 0.0]]);
        let p = &params[0];
        assert!(
            (p[0] - 0.99).abs() < 1e-4 && (p[1] + 0.99).abs() < 1e-4,
            "{p:?}"
        );
        assert_eq!(p[2], 0.5);
    }
}
