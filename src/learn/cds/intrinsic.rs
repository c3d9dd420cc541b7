//! The CDS intrinsic reward, as the public GFootball code computes it (`obs_diverge`,
//! `pi_diverge` and `intrinsic_rewards` in `CDS_QMIX.train`); no gradient flows through
//! it. Per agent `i` and transition:
//!
//! - observation term: `beta1 log q(o'|tau, a, id_i) - log p(o'|tau, a)` (the information
//!   the agent's identity carries about its next observation);
//! - policy term: `KL(softmax(beta1 Q_i) || mean_j softmax(fc2(h_j) + head_i(h_j)))`, the
//!   mean over the agents' hidden states `h_j` (the code's cyclic permutations of the
//!   agents' inputs) of agent `i`'s head;
//!
//! `r_int = mean_i (obs term + beta2 policy term)` (`ifaver`: the agent-id classifier of
//! the other variant is unused).
//!
//! Shapes: per-agent values are `[agents, R]`, Q-values `[agents, R, A]`.

use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::Tensor;

/// CDS `obs_diverge`: `beta1 log q(o'|., id) - log p(o'|.)`.
pub fn obs_divergence(log_q: Tensor<2>, log_p: Tensor<2>, beta1: f32) -> Tensor<2> {
    log_q * beta1 - log_p
}

/// CDS `pi_diverge`: `KL(softmax(beta1 Q_i) || mean_j softmax(cross_q[i, j]))`, where
/// `q` is `[agents, R, A]` and `cross_q` `[agents i, agents j, R, A]` holds agent `i`'s
/// head on agent `j`'s hidden state (see [`super::agent::CdsAgent::cross_q`]).
pub fn policy_divergence(q: Tensor<3>, cross_q: Tensor<4>, beta1: f32) -> Tensor<2> {
    let [k, r, a] = q.dims();
    let log_pi = log_softmax(q * beta1, 2);
    let mean_p = softmax(cross_q, 3).mean_dim(1).reshape([k, r, a]);
    (log_pi.clone().exp() * (log_pi - mean_p.log()))
        .sum_dim(2)
        .reshape([k, r])
}

/// CDS `intrinsic_rewards`: `r_int = mean_i (obs_div_i + beta2 pi_div_i)`, `[R]`.
pub fn intrinsic_reward(obs_div: Tensor<2>, pi_div: Tensor<2>, beta2: f32) -> Tensor<1> {
    let r = obs_div.dims()[1];
    (obs_div + pi_div * beta2).mean_dim(0).reshape([r])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::cds::dense::Dense;
    use crate::learn::cds::predictor::{Predictor, Predictors};
    use crate::learn::cds::predictor_fit::{PredictorParams, PredictorRows};
    use burn::tensor::{Device, TensorData};

    fn t<const D: usize>(v: &[f32], shape: [usize; D]) -> Tensor<D> {
        Tensor::from_data(TensorData::new(v.to_vec(), shape), &Device::flex())
    }

    #[test]
    fn a_hand_computed_intrinsic_reward() {
        // Two agents, one transition, one observation value, two actions.
        // Predictors with fixed weights: input 1 value, hidden 1, output 1, ReLU.
        // p: pred = 2 * relu(3 * relu(x)) = 6x for x > 0; x = 0.5 -> 3; o' = 1 -> log p = -4.
        // q (with id): l1 sees [x, id0, id1], l2 sees [h, id0, id1].
        let dev = Device::flex();
        let d = |w: &[f32], b: &[f32], i: usize, o: usize| {
            Dense::from_values(w.to_vec(), b.to_vec(), i, o, &dev)
        };
        let p = Predictor::from_layers(
            d(&[1.], &[0.], 1, 1),
            d(&[3.], &[0.], 1, 1),
            d(&[2.], &[0.], 1, 1),
        );
        // q: h1 = relu(x + id0 - id1), h2 = relu(h1 + 2 id1), pred = h2.
        let q = Predictor::from_layers(
            d(&[1., 1., -1.], &[0.], 3, 1),
            d(&[1., 0., 2.], &[0.], 3, 1),
            d(&[1.], &[0.], 1, 1),
        );
        // One transition per agent: features [0.5], next observation [1], ids one-hot.
        let rows = PredictorRows {
            features: vec![0.5, 0.5],
            next_obs: vec![1.0, 1.0],
            ids: vec![1., 0., 0., 1.],
        };
        let [log_p, log_q] = PredictorParams::new(&Predictors {
            no_id: p,
            with_id: q,
        })
        .log_liks(&rows)
        .map(|v| t(&v, [2, 1]));
        // Agent 0: q pred = relu(0.5 + 1) = 1.5 -> log q = -0.25.
        // Agent 1: h1 = relu(0.5 - 1) = 0, h2 = 2 -> log q = -1.
        let obs = obs_divergence(log_q, log_p, 0.5);
        let obs_want = [4.0 - 0.5 * 0.25, 4.0 - 0.5];
        // Policy term: Q_0 = [ln 2, 0] / 0.5 (so softmax(0.5 Q_0) = [2/3, 1/3]), Q_1 = [0, 0];
        // cross: agent 0's head gives probabilities [1/2, 1/2] on both hidden states,
        // agent 1's [3/4, 1/4] and [1/4, 3/4] (mean [1/2, 1/2]).
        let l2 = 2f32.ln();
        let qv = t(&[2. * l2, 0., 0., 0.], [2, 1, 2]);
        let cross = t(
            &[0., 0., 0., 0., 3f32.ln(), 0., 0., 3f32.ln()],
            [2, 2, 1, 2],
        );
        let pi = host_f64(policy_divergence(qv, cross, 0.5));
        let kl0 = (2.0f64 / 3.0) * (4.0f64 / 3.0).ln() + (1.0 / 3.0) * (2.0f64 / 3.0).ln();
        assert!((pi[0] - kl0).abs() < 1e-6, "{pi:?}");
        assert!(pi[1].abs() < 1e-6, "{pi:?}");
        let pi_t = t(&[pi[0] as f32, pi[1] as f32], [2, 1]);
        let r = intrinsic_reward(obs, pi_t, 1.0)
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let want = (obs_want[0] + obs_want[1] + kl0) / 2.0;
        assert!((f64::from(r[0]) - want).abs() < 1e-5, "{r:?} vs {want}");
    }

    fn host_f64(t: Tensor<2>) -> Vec<f64> {
        t.into_data()
            .try_into_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect()
    }
}
