//! The CDS learner's losses (the public code's `CDS_QMIX.train`), one function each.
//! The supervised terms of the demonstration variants are the DQN family's
//! ([`crate::learn::dq::losses::margin_loss`], Eq. 3, and
//! [`crate::learn::dq::losses::action_supervision_loss`], Eq. 4/6), applied to each
//! agent's Q-values, and so is the double-Q argmax
//! ([`crate::learn::dq::losses::double_q_next`]).
//!
//! Shapes: per-agent Q-values are `[agents, R, A]`, team values (`Q_tot`, rewards, masks)
//! `[R]`, where the `R` rows are an episode batch's transitions, time-major.

use burn::tensor::Tensor;

/// CDS TD target: `y = r + beta r_int + gamma (1 - done) Q_tot'(s', argmax Q)`.
pub fn td_target(
    rewards: Tensor<1>,
    r_int: Tensor<1>,
    q_tot_next: Tensor<1>,
    not_done: Tensor<1>,
    beta: f32,
    gamma: f32,
) -> Tensor<1> {
    rewards + r_int * beta + q_tot_next * not_done * gamma
}

/// CDS TD loss: `sum mask (Q_tot - y)^2 / sum mask` (padded steps have `mask = 0`).
/// Also returns the masked squared errors `[R]` (for episode priorities).
pub fn td_loss(q_tot: Tensor<1>, y: Tensor<1>, mask: Tensor<1>) -> (Tensor<1>, Tensor<1>) {
    let n = mask.clone().sum().clamp_min(1.0);
    let sq = (q_tot - y).powi_scalar(2) * mask;
    (sq.clone().sum() / n, sq.detach())
}

/// CDS head regulariser: the masked mean absolute output of the per-agent heads
/// `[agents, R, A]`, over agents, actions and real steps (the code's `norm_loss`).
pub fn head_l1_loss(local: Tensor<3>, mask: Tensor<1>) -> Tensor<1> {
    let [k, r, a] = local.dims();
    let n = (mask.clone().sum() * (k * a) as f32).clamp_min(1.0);
    (local.abs() * mask.reshape([1, r, 1])).sum() / n
}
