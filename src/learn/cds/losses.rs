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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn values<const D: usize>(v: &[f32], shape: [usize; D]) -> Tensor<D> {
        Tensor::from_data(TensorData::new(v.to_vec(), shape), &Device::default())
    }

    fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    #[test]
    fn the_td_target_adds_the_weighted_intrinsic_reward_and_the_discounted_next_value() {
        // beta 0.5, gamma 0.25; the second step is terminal. Exact in binary.
        let y = td_target(
            values(&[1.0, 2.0], [2]),
            values(&[4.0, 8.0], [2]),
            values(&[10.0, 20.0], [2]),
            values(&[1.0, 0.0], [2]),
            0.5,
            0.25,
        );
        assert_eq!(host(y), vec![1.0 + 2.0 + 2.5, 2.0 + 4.0]);
    }

    #[test]
    fn the_td_loss_is_the_mean_square_over_real_steps() {
        let (loss, squares) = td_loss(
            values(&[1.0, 3.0, 5.0], [3]),
            values(&[0.0, 1.0, 0.0], [3]),
            values(&[1.0, 1.0, 0.0], [3]),
        );
        assert_eq!(host(loss), vec![2.5]);
        assert_eq!(host(squares), vec![1.0, 4.0, 0.0]);
        // No real step: the loss is 0, not a division by zero.
        let (empty, _) = td_loss(
            values(&[1.0], [1]),
            values(&[0.0], [1]),
            values(&[0.0], [1]),
        );
        assert_eq!(host(empty), vec![0.0]);
    }

    #[test]
    fn the_head_regulariser_is_the_mean_absolute_output_over_real_steps() {
        // 2 agents x 2 steps x 3 actions (agents x actions differs from their sum); the
        // second step is padding.
        let local = values(
            &[
                1.0, -2.0, 3.0, 100.0, 100.0, 100.0, -4.0, 5.0, -6.0, -100.0, 100.0, 100.0,
            ],
            [2, 2, 3],
        );
        let loss = head_l1_loss(local, values(&[1.0, 0.0], [2]));
        assert_eq!(host(loss), vec![3.5]);
    }
}
