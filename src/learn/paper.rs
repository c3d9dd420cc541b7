//! The paper on one page: every equation of Fujii et al. (and of CDS, Li et al. 2021)
//! as the function the update runs, and the test that pins it. The DQN family's update
//! runs the host-row functions, one call per row, inside [`super::dq::host_losses::losses`];
//! their tensor forms in [`super::dq::losses`] are what CDS's update runs and what burn's
//! autodiff differentiates, and the DQN family's update is tested equal to autodiff over
//! those forms to the last bit (`dq::learner::tests::the_hand_written_passes_give_burns_update_bit_for_bit`,
//! at every kind of supervision, both L2 forms, transition- and episode-sized batches).
//!
//! | equation | what | runs as (host row / tensor) | pinned by |
//! |---|---|---|---|
//! | Eq. 2 | double-DQN target and TD loss | `host_losses::double_dqn_target`, `host_losses::td_term` / [`super::dq::losses::double_q_next`], [`super::dq::losses::double_dqn_target`], [`super::dq::losses::td_loss`] | `dq::losses::tests::double_dqn_target_takes_the_online_argmax_from_the_target_net`, `td_loss_is_the_weighted_squared_error_over_transitions` |
//! | Eq. 3 | DQfD's large-margin loss | `host_losses::margin` / [`super::dq::losses::margin_loss`] | `dq::losses::tests::margin_loss_matches_eq_3` |
//! | Eq. 4 | action supervision (cross-entropy of softmax Q) | `host_losses::cross_entropy` / [`super::dq::losses::action_supervision_loss`] | `dq::losses::tests::action_supervision_is_the_cross_entropy_of_softmax_q`, `every_agent_gets_its_own_loss` |
//! | Eq. 5 | DTW alignment `t' = argmin_j W[t, j]` | [`crate::dtw::align`] inside [`super::targets::adapted_targets`] | `tests/integration/dtw.rs` (dtaidistance's vectors, a naive reference), `targets::tests::adapted_targets_follow_a_slower_rl_episode` |
//! | Eq. 6 | Eq. 4 on adapted targets `a_E(t')`, clamped to the last action | [`super::targets::adapted_targets`] (labels), then Eq. 4 | `targets::tests::adapted_targets_past_the_demonstration_take_its_last_action`, `adapted_equals_same_time_when_aligned_with_itself` |
//! | Eq. 7 | `J = J_DQ + lambda_1 J_sup + lambda_2 J_L2` | the sums in `host_losses::losses`, [`super::dq::losses::l2_regulariser`] / [`super::dq::losses::total_loss`] (test form) | `dq::losses::tests::total_loss_weights_each_term`, `mean_abs_is_the_mean_absolute_parameter_per_agent` |
//! | CDS TD | `y = r + beta r_int + gamma Q_tot'(s', argmax Q)` | [`super::cds::losses::td_target`], [`super::cds::losses::td_loss`], [`super::dq::losses::double_q_next`] | `tests/integration/cds.rs` |
//! | CDS intrinsic | `r_int = mean_i (obs_div_i + beta2 pi_div_i)` | [`super::cds::intrinsic::obs_divergence`], [`super::cds::intrinsic::policy_divergence`], [`super::cds::intrinsic::intrinsic_reward`] | `cds::intrinsic::tests::a_hand_computed_intrinsic_reward` |
//! | CDS L1 | the local heads' L1 norm | [`super::cds::losses::head_l1_loss`] | `tests/integration/cds.rs` |
//!
//! This module holds no code: each function lives with its family, and this table is
//! where to start reading.
