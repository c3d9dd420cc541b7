//! The paper's losses, one function each. Every function takes the online Q-values of a
//! batch of transitions and returns a scalar tensor, so a method is a weighted sum of
//! them (Eq. 7, [`total_loss`]).
//!
//! Shapes: `q` is `[N, A]`; actions are `[N, 1]` integer tensors; per-transition values
//! are `[N]`. Sums over time in the paper become means over the batch here (the scale is
//! absorbed by the learning rate); masked means divide by the number of transitions that
//! have an expert action.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};

/// Eq. 2 target: `y = r + gamma (1 - done) Q(s', argmax_a Q(s', a; theta); theta')`.
/// `online_next` and `target_next` are the online and target networks' Q-values at `s'`
/// (both without gradient).
pub fn double_dqn_target(
    online_next: Tensor<2>,
    target_next: Tensor<2>,
    rewards: Tensor<1>,
    not_done: Tensor<1>,
    gamma: f32,
) -> Tensor<1> {
    let a_max = online_next.argmax(1);
    let q_next = target_next.gather(1, a_max).squeeze_dim::<1>(1);
    rewards + q_next * not_done * gamma
}

/// Eq. 2: the importance-weighted squared TD error `w (y - Q(s, a))^2`, summed and
/// divided by the `n` transitions (rows with `w = 0` carry no transition). Also returns
/// the TD errors `y - Q(s, a)` (for replay priorities).
pub fn td_loss(
    q: Tensor<2>,
    actions: Tensor<2, Int>,
    y: Tensor<1>,
    weights: Tensor<1>,
    n: f32,
) -> (Tensor<1>, Tensor<1>) {
    let q_taken = q.gather(1, actions).squeeze_dim::<1>(1);
    let td = y - q_taken;
    let loss = (td.clone().powi_scalar(2) * weights.clone()).sum() / n.max(1.0);
    (loss, (td * weights.sign()).detach())
}

/// Eq. 3: large-margin classification
/// `max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`, with `l = margin` for `a != a_E`, 0 otherwise.
/// `expert_onehot` is `[N, A]`; `has_expert` masks transitions without an expert action.
pub fn margin_loss(
    q: Tensor<2>,
    expert: Tensor<2, Int>,
    expert_onehot: Tensor<2>,
    has_expert: Tensor<1>,
    n_expert: f32,
    margin: f32,
) -> Tensor<1> {
    let margins = expert_onehot.neg().add_scalar(1.0) * margin;
    let best = (q.clone() + margins).max_dim(1).squeeze_dim::<1>(1);
    let q_expert = q.gather(1, expert).squeeze_dim::<1>(1);
    ((best - q_expert) * has_expert).sum() / n_expert.max(1.0)
}

/// Eq. 4 (and Eq. 6 with adapted targets): action supervision, the cross-entropy
/// `-a_E . log softmax(q_s)` of the Q-values against the expert action.
pub fn action_supervision_loss(
    q: Tensor<2>,
    expert: Tensor<2, Int>,
    has_expert: Tensor<1>,
    n_expert: f32,
) -> Tensor<1> {
    let log_p = log_softmax(q, 1).gather(1, expert).squeeze_dim::<1>(1);
    (log_p * has_expert).sum().neg() / n_expert.max(1.0)
}

/// Eq. 7: `J = lambda_td J_DQ + lambda_sup J_sup + lambda_l2 J_L2`, where `J_sup` is the
/// margin (Eq. 3) or the action-supervision (Eq. 4/6) loss and `J_L2` the sum of squared
/// network parameters.
pub fn total_loss(
    td: Tensor<1>,
    sup: Option<Tensor<1>>,
    l2: Option<Tensor<1>>,
    w: &crate::learn::method::LossWeights,
) -> Tensor<1> {
    let mut loss = td * w.td;
    if let Some(s) = sup {
        loss = loss + s * w.sup;
    }
    if let Some(r) = l2 {
        loss = loss + r * w.l2;
    }
    loss
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &Device::flex())
    }
    fn t2(v: &[f32], cols: usize) -> Tensor<2> {
        Tensor::from_data(
            TensorData::new(v.to_vec(), [v.len() / cols, cols]),
            &Device::flex(),
        )
    }
    fn col(v: &[i64]) -> Tensor<2, Int> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len(), 1]), &Device::flex())
    }
    fn vals(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }
    fn close(a: f32, b: f32) {
        assert!((a - b).abs() < 1e-5, "{a} != {b}");
    }

    #[test]
    fn double_dqn_target_takes_the_online_argmax_from_the_target_net() {
        // argmax of the online net: [1, 0]; target values there: [20, 30].
        let y = double_dqn_target(
            t2(&[1., 3., 2., 0.], 2),
            t2(&[10., 20., 30., 40.], 2),
            t1(&[1., 2.]),
            t1(&[1., 0.]),
            0.5,
        );
        assert_eq!(vals(y), vec![11.0, 2.0]);
    }

    #[test]
    fn td_loss_is_the_weighted_squared_error_over_transitions() {
        // Q(s, a) = [2, 3]; errors [1, -2]; (1 * 1 + 0.5 * 4) / 2 = 1.5.
        let (loss, err) = td_loss(
            t2(&[1., 2., 3., 4.], 2),
            col(&[1, 0]),
            t1(&[3., 1.]),
            t1(&[1., 0.5]),
            2.0,
        );
        close(vals(loss)[0], 1.5);
        assert_eq!(vals(err), vec![1.0, -2.0]);
    }

    #[test]
    fn margin_loss_matches_eq_3() {
        // Row 1: max(1, 2.8, 3.8) - 1 = 2.8; row 2: expert already best by > margin: 0.
        let q = t2(&[1., 2., 3., 0., 0., 5.], 3);
        let onehot = t2(&[1., 0., 0., 0., 0., 1.], 3);
        let loss = margin_loss(q, col(&[0, 2]), onehot, t1(&[1., 1.]), 2.0, 0.8);
        close(vals(loss)[0], 1.4);
    }

    #[test]
    fn action_supervision_is_the_cross_entropy_of_softmax_q() {
        // -log(1/2) and -log(3/4), averaged; the third row has no expert action.
        let q = t2(&[0., 0., 3f32.ln(), 0., 9., -9.], 2);
        let loss = action_supervision_loss(q, col(&[0, 0, 1]), t1(&[1., 1., 0.]), 2.0);
        close(vals(loss)[0], (2f32.ln() + (4f32 / 3.).ln()) / 2.0);
    }

    #[test]
    fn total_loss_weights_each_term() {
        let w = crate::learn::method::LossWeights {
            td: 1.0,
            sup: 0.5,
            l2: 0.1,
            margin: 0.8,
        };
        let j = total_loss(t1(&[1.]), Some(t1(&[2.])), Some(t1(&[3.])), &w);
        close(vals(j)[0], 2.3);
        close(vals(total_loss(t1(&[1.]), None, None, &w))[0], 1.0);
    }
}
