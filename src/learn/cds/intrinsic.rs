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
