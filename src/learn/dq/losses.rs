//! The paper's losses, one function each, as tensor functions that burn's autodiff
//! differentiates. Every function takes the online Q-values of a batch of transitions of
//! every learning agent and returns one loss per agent, so a method is a weighted sum of
//! them (Eq. 7, `total_loss`). CDS trains with the supervised ones (Eq. 3, 4/6); the DQN
//! learner runs all of them on host rows with their gradient ([`super::host_losses`]),
//! tested bit for bit against these (Eq. 2's and Eq. 7's forms are built for that test
//! only).
//!
//! Shapes: `q` is `[K, N, A]` (agents, rows, actions); actions are `[K, N, 1]` integer
//! tensors; per-transition values are `[K, N]`; losses are `[K]`. Sums over time in the
//! paper become means over the batch here (the scale is absorbed by the learning rate);
//! masked means divide by the number of transitions that have an expert action.

use super::host_losses::sign;
use super::method::L2Form;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};

/// `[K, N, 1]` -> `[K, N]`.
fn squeeze(t: Tensor<3>) -> Tensor<2> {
    t.squeeze_dim::<2>(2)
}

/// Sum over rows: `[K, N]` -> `[K]`.
fn per_agent(t: Tensor<2>) -> Tensor<1> {
    let k = t.dims()[0];
    t.sum_dim(1).reshape([k])
}

/// Eq. 2's inner argmax, the double-Q next-state values of both families (CDS's update
/// runs it; the DQN family's host form is tested equal to it): the target network's Q-value `[agents, R]` of
/// the online network's greedy action, both `[agents, R, A]` in the next states.
/// `disallowed` (`[agents, R, A]`, a large negative value on the actions an agent could
/// not take, as in [`super::host_losses`]) keeps the argmax on
/// allowed actions.
pub fn double_q_next(
    online_next: Tensor<3>,
    target_next: Tensor<3>,
    disallowed: Option<Tensor<3>>,
) -> Tensor<2> {
    let [k, r, _] = online_next.dims();
    let greedy = match disallowed {
        Some(penalty) => (online_next + penalty).argmax(2),
        None => online_next.argmax(2),
    };
    target_next.gather(2, greedy).reshape([k, r])
}

/// Eq. 2 target: `y = r + gamma (1 - done) Q(s', argmax_a Q(s', a; theta); theta')`.
/// `online` and `target` are the online and target networks' Q-values (both without
/// gradient) of every row of a batch in row layout, where the next state of row `t` is
/// row `t + 1` (see [`crate::learn::replay::Batch`]); the last row has no next state and
/// gets `y = r`. Only the target's rows that are some transition's next state are read
/// into a weighted loss (the learner computes only those). `disallowed`, when some
/// actions are masked, is `[K, N, A]` with a large negative value on each row's
/// unavailable actions, so the argmax only picks actions the agent could take (their
/// values are never trained and would otherwise leak in).
#[cfg(test)]
pub fn double_dqn_target(
    online: Tensor<3>,
    target: Tensor<3>,
    rewards: Tensor<2>,
    not_done: Tensor<2>,
    gamma: f32,
    disallowed: Option<Tensor<3>>,
) -> Tensor<2> {
    let q_best = double_q_next(online, target, disallowed);
    let [k, n] = q_best.dims();
    let q_next = Tensor::cat(
        vec![
            q_best.narrow(1, 1, n - 1),
            Tensor::zeros([k, 1], &rewards.device()),
        ],
        1,
    );
    rewards + q_next * not_done * gamma
}

/// Eq. 2: the importance-weighted squared TD error `w (y - Q(s, a))^2`, summed and
/// divided by the `n` transitions (rows with `w = 0` carry no transition). Also returns
/// the TD errors `y - Q(s, a)` (for replay priorities).
#[cfg(test)]
pub fn td_loss(
    q: Tensor<3>,
    actions: Tensor<3, Int>,
    y: Tensor<2>,
    weights: Tensor<2>,
    n: f32,
) -> (Tensor<1>, Tensor<2>) {
    let td = y - squeeze(q.gather(2, actions));
    let loss = per_agent(td.clone().powi_scalar(2) * weights.clone()) / n.max(1.0);
    (loss, (td * weights.sign()).detach())
}

/// Eq. 3: large-margin classification
/// `max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`, with `l = margin` for `a != a_E`, 0 otherwise.
/// `expert_onehot` is `[K, N, A]`; `expert_weight` is `1 / n_E` on the `n_E` rows of an
/// agent that have an expert action and 0 elsewhere, so the sum is the masked mean.
pub fn margin_loss(
    q: Tensor<3>,
    expert: Tensor<3, Int>,
    expert_onehot: Tensor<3>,
    expert_weight: Tensor<2>,
    margin: f32,
) -> Tensor<1> {
    let margins = expert_onehot.neg().add_scalar(1.0) * margin;
    let best = squeeze((q.clone() + margins).max_dim(2));
    let q_expert = squeeze(q.gather(2, expert));
    per_agent((best - q_expert) * expert_weight)
}

/// Eq. 4 (and Eq. 6 with adapted targets): action supervision, the cross-entropy
/// `-a_E . log softmax(q_s)` of the Q-values against the expert action (masked mean with
/// `expert_weight` as in [`margin_loss`]).
pub fn action_supervision_loss(
    q: Tensor<3>,
    expert: Tensor<3, Int>,
    expert_weight: Tensor<2>,
) -> Tensor<1> {
    let log_p = squeeze(log_softmax(q, 2).gather(2, expert));
    per_agent(log_p * expert_weight).neg()
}

/// Eq. 7's regulariser `J_L2` on the parameter tensors `params` (agent-major, each
/// `[agents, rows[t], ..]`), in one of its two forms: per agent its value (the sum of the
/// squared parameters, or their mean absolute value as the authors' code computes it),
/// summed as burn sums `t.powi(2)` or `t.abs()` over `sum_dim(2).sum_dim(1)` tensor by
/// tensor; and, per tensor, the gradient term of `weight * J_L2`: `weight * w` (of which
/// the square contributes two, see `add_l2` in [`super::learner`]) or
/// `weight / count * sign(w)`.
pub fn l2_regulariser(
    params: &[Vec<f32>],
    rows: &[usize],
    agents: usize,
    form: L2Form,
    weight: f32,
) -> (Vec<f32>, Vec<Vec<f32>>) {
    let count: usize = params.iter().map(|p| p.len() / agents).sum();
    let term = |x: f32| match form {
        L2Form::SumSquares => x * x,
        L2Form::MeanAbs => x.abs(),
    };
    let mut value: Option<Vec<f32>> = None;
    for pair in params.chunks(2).zip(rows.chunks(2)) {
        let per_tensor = |p: &[f32], r: usize| -> Vec<f32> {
            let per_agent = p.len() / agents;
            p.chunks_exact(per_agent)
                .map(|a| {
                    a.chunks_exact(per_agent / r)
                        .map(|row| row.iter().fold(0.0f32, |s, &x| s + term(x)))
                        .fold(0.0f32, |s, v| s + v)
                })
                .collect()
        };
        let (w, b) = (
            per_tensor(&pair.0[0], pair.1[0]),
            per_tensor(&pair.0[1], pair.1[1]),
        );
        let layer: Vec<f32> = w.iter().zip(&b).map(|(w, b)| w + b).collect();
        value = Some(match value {
            None => layer,
            Some(acc) => acc.iter().zip(&layer).map(|(a, l)| a + l).collect(),
        });
    }
    let mut value = value.unwrap_or_else(|| vec![0.0; agents]);
    let grads = match form {
        L2Form::SumSquares => params
            .iter()
            .map(|p| p.iter().map(|&x| weight * x).collect())
            .collect(),
        L2Form::MeanAbs => {
            let n = count.max(1) as f32;
            for v in &mut value {
                *v /= n;
            }
            let g = weight / n;
            params
                .iter()
                .map(|p| p.iter().map(|&x| g * sign(x)).collect())
                .collect()
        }
    };
    (value, grads)
}

/// Eq. 7: `J = lambda_td J_DQ + lambda_sup J_sup + lambda_l2 J_L2`, where `J_sup` is the
/// margin (Eq. 3) or the action-supervision (Eq. 4/6) loss and `J_L2` the regulariser
/// ([`l2_regulariser`]), per agent.
#[cfg(test)]
pub fn total_loss(
    td: Tensor<1>,
    sup: Option<Tensor<1>>,
    l2: Option<Tensor<1>>,
    w: &super::method::LossWeights,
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

    // One agent unless a test says otherwise: `[1, N]` rows, `[1, N, A]` Q-values.
    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &Device::flex())
    }
    fn rows(v: &[f32]) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [1, v.len()]), &Device::flex())
    }
    fn q3(v: &[f32], agents: usize, cols: usize) -> Tensor<3> {
        let n = v.len() / (agents * cols);
        Tensor::from_data(
            TensorData::new(v.to_vec(), [agents, n, cols]),
            &Device::flex(),
        )
    }
    fn col(v: &[i64], agents: usize) -> Tensor<3, Int> {
        let n = v.len() / agents;
        Tensor::from_data(TensorData::new(v.to_vec(), [agents, n, 1]), &Device::flex())
    }
    fn vals<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }
    fn close(a: f32, b: f32) {
        assert!((a - b).abs() < 1e-5, "{a} != {b}");
    }

    #[test]
    fn double_dqn_target_takes_the_online_argmax_from_the_target_net() {
        // Next states are rows 1 and 2: online argmax [1, 0], target values there [40, 50];
        // row 2 has no next state.
        let y = |disallowed| {
            vals(double_dqn_target(
                q3(&[9., 9., 1., 3., 2., 0.], 1, 2),
                q3(&[0., 0., 30., 40., 50., 60.], 1, 2),
                rows(&[1., 2., 3.]),
                rows(&[1., 0., 1.]),
                0.5,
                disallowed,
            ))
        };
        assert_eq!(y(None), vec![21.0, 2.0, 3.0]);
        // Masking action 1 in row 1 moves its online argmax to action 0 (target 30).
        let penalty = q3(&[0., 0., 0., -1e9, 0., 0.], 1, 2);
        assert_eq!(y(Some(penalty)), vec![16.0, 2.0, 3.0]);
    }

    #[test]
    fn td_loss_is_the_weighted_squared_error_over_transitions() {
        // Q(s, a) = [2, 3]; errors [1, -2]; (1 * 1 + 0.5 * 4) / 2 = 1.5.
        let (loss, err) = td_loss(
            q3(&[1., 2., 3., 4.], 1, 2),
            col(&[1, 0], 1),
            rows(&[3., 1.]),
            rows(&[1., 0.5]),
            2.0,
        );
        close(vals(loss)[0], 1.5);
        assert_eq!(vals(err), vec![1.0, -2.0]);
    }

    #[test]
    fn margin_loss_matches_eq_3() {
        // Row 1: max(1, 2.8, 3.8) - 1 = 2.8; row 2: expert already best by > margin: 0.
        let q = q3(&[1., 2., 3., 0., 0., 5.], 1, 3);
        let onehot = q3(&[1., 0., 0., 0., 0., 1.], 1, 3);
        let loss = margin_loss(q, col(&[0, 2], 1), onehot, rows(&[0.5, 0.5]), 0.8);
        close(vals(loss)[0], 1.4);
    }

    #[test]
    fn action_supervision_is_the_cross_entropy_of_softmax_q() {
        // -log(1/2) and -log(3/4), averaged; the third row has no expert action.
        let q = q3(&[0., 0., 3f32.ln(), 0., 9., -9.], 1, 2);
        let loss = action_supervision_loss(q, col(&[0, 0, 1], 1), rows(&[0.5, 0.5, 0.]));
        close(vals(loss)[0], (2f32.ln() + (4f32 / 3.).ln()) / 2.0);
    }

    #[test]
    fn every_agent_gets_its_own_loss() {
        // Agent 0 as in the test above; agent 1 has one expert row: -log(1/2).
        let q = q3(
            &[0., 0., 3f32.ln(), 0., 9., -9., 0., 0., 1., 1., 2., 2.],
            2,
            2,
        );
        let weight = Tensor::from_data(
            TensorData::new(vec![0.5, 0.5, 0., 0., 1., 0.], [2, 3]),
            &Device::flex(),
        );
        let loss = vals(action_supervision_loss(
            q,
            col(&[0, 0, 1, 1, 0, 1], 2),
            weight,
        ));
        close(loss[0], (2f32.ln() + (4f32 / 3.).ln()) / 2.0);
        close(loss[1], 2f32.ln());
    }

    #[test]
    fn mean_abs_is_the_mean_absolute_parameter_per_agent() {
        // Agent 0: |1| + |-2| + |3| over 3 values; agent 1: |-6| + 0 + 0.
        let params = [vec![1., -2., -6., 0.], vec![3., 0.]];
        let (got, grads) = l2_regulariser(&params, &[2, 1], 2, L2Form::MeanAbs, 0.3);
        close(got[0], 2.0);
        close(got[1], 2.0);
        assert_eq!(grads[0], vec![0.1, -0.1, -0.1, 0.0]);
    }

    #[test]
    fn sum_squares_is_the_sum_of_squared_parameters_per_agent() {
        let params = [vec![1., -2., -6., 0.], vec![3., 0.5]];
        let (got, grads) = l2_regulariser(&params, &[2, 1], 2, L2Form::SumSquares, 0.5);
        close(got[0], 1. + 4. + 9.);
        close(got[1], 36.25);
        assert_eq!(grads[1], vec![1.5, 0.25]);
    }

    #[test]
    fn the_regulariser_sums_over_every_layer() {
        // One agent, two layers: a 2 x 1 weight and its bias, a 1 x 2 weight and its bias.
        let params = [vec![1., -2.], vec![3.], vec![-1., 2.], vec![0.5, -0.5]];
        let rows = [2, 1, 1, 1];
        let (squares, _) = l2_regulariser(&params, &rows, 1, L2Form::SumSquares, 1.0);
        close(squares[0], 1. + 4. + 9. + 1. + 4. + 0.25 + 0.25);
        let (abs, _) = l2_regulariser(&params, &rows, 1, L2Form::MeanAbs, 1.0);
        close(abs[0], (1. + 2. + 3. + 1. + 2. + 0.5 + 0.5) / 7.0);
    }

    #[test]
    fn total_loss_weights_each_term() {
        let w = crate::learn::dq::method::LossWeights {
            td: 1.0,
            sup: 0.5,
            l2: 0.1,
            ..Default::default()
        };
        let j = total_loss(t1(&[1.]), Some(t1(&[2.])), Some(t1(&[3.])), &w);
        close(vals(j)[0], 2.3);
        close(vals(total_loss(t1(&[1.]), None, None, &w))[0], 1.0);
    }
}
