//! Expert action targets for the supervised losses: the demonstration action at the same
//! time step, or the DTW-adapted one (paper Eq. 5-6).

use super::replay::NO_TARGET;
use crate::dtw::{align, Series, Window};

/// Same-time targets `a_E(t)` for the `rl_len` steps of an RL episode whose demonstration
/// has `demo_actions` (`len_d x k`); steps past the demonstration's end get [`NO_TARGET`].
pub fn same_time_targets(rl_len: usize, demo_actions: &[u8], k: usize) -> Vec<u8> {
    let mut out = vec![NO_TARGET; rl_len * k];
    let n = rl_len.min(demo_actions.len() / k);
    out[..n * k].copy_from_slice(&demo_actions[..n * k]);
    out
}

/// Eq. 5-6: DTW-adapted targets `a_E(t')`, `t' = argmin_j W(s, s^E)[t, j]`, where `W` is
/// the accumulated DTW cost between the RL episode's states `rl_positions` and the
/// demonstration's `demo_positions` (rows of the learning agents' positions, `dim`
/// values each, one row per state). `t'` is clamped to the demonstration's last action
/// (its final state has none).
pub fn adapted_targets(
    rl_positions: &[f64],
    demo_positions: &[f64],
    dim: usize,
    demo_actions: &[u8],
    k: usize,
) -> Vec<u8> {
    let rl = Series::new(rl_positions, dim);
    let demo = Series::new(demo_positions, dim);
    let demo_len = demo_actions.len() / k;
    let rl_len = rl.len() - 1;
    let alignment = align(rl, demo, Window::Full);
    let mut out = Vec::with_capacity(rl_len * k);
    for &j in &alignment.indices[..rl_len] {
        let j = j.min(demo_len - 1);
        out.extend_from_slice(&demo_actions[j * k..(j + 1) * k]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adapted_equals_same_time_when_aligned_with_itself() {
        // A trajectory moving steadily: every state differs, so the diagonal is the
        // unique zero-cost path.
        let pos: Vec<f64> = (0..11)
            .flat_map(|t| {
                [
                    t as f64 * 0.1,
                    (t as f64 * 0.3).sin(),
                    -(t as f64) * 0.05,
                    0.2,
                ]
            })
            .collect();
        let actions: Vec<u8> = (0..20).map(|i| (i * 5 % 13) as u8).collect();
        assert_eq!(
            adapted_targets(&pos, &pos, 4, &actions, 2),
            same_time_targets(10, &actions, 2)
        );
    }

    #[test]
    fn adapted_targets_past_the_demonstration_take_its_last_action() {
        // The RL agent reaches the demonstration's final state (which has no action) and
        // stays there: those steps align with it and are clamped to the last action.
        let demo: Vec<f64> = (0..4).map(|t| t as f64).collect();
        let rl = [0.0, 1.0, 2.0, 3.0, 3.0, 3.0, 3.0];
        let demo_actions = [7u8, 8, 9];
        let got = adapted_targets(&rl, &demo, 1, &demo_actions, 1);
        assert_eq!(got, vec![7, 8, 9, 9, 9, 9]);
    }

    #[test]
    fn targets_of_several_agents_stop_at_the_demonstrations_end() {
        // Two agents and a demonstration of two steps: same-time targets past its end are
        // NO_TARGET, DTW-adapted ones clamp to its last joint action (the RL episode
        // reaches the demonstration's final state, which has none, at its second step).
        let demo_actions = [1u8, 2, 3, 4];
        assert_eq!(
            same_time_targets(4, &demo_actions, 2),
            vec![1, 2, 3, 4, NO_TARGET, NO_TARGET, NO_TARGET, NO_TARGET]
        );
        let demo = [0.0, 1.0, 2.0];
        let rl = [0.0, 2.0, 2.0, 2.0];
        assert_eq!(
            adapted_targets(&rl, &demo, 1, &demo_actions, 2),
            vec![1, 2, 3, 4, 3, 4]
        );
    }

    #[test]
    fn adapted_targets_follow_a_slower_rl_episode() {
        // The RL agent covers the demonstration's path at half speed: step t matches
        // demonstration step t / 2.
        let demo: Vec<f64> = (0..6).map(|t| t as f64).collect();
        let rl: Vec<f64> = (0..11).map(|t| t as f64 * 0.5).collect();
        let demo_actions = [0u8, 1, 2, 3, 4];
        let got = adapted_targets(&rl, &demo, 1, &demo_actions, 1);
        assert_eq!(got, vec![0, 0, 1, 1, 2, 2, 3, 3, 4, 4]);
        assert_eq!(same_time_targets(10, &demo_actions, 1)[5..], [NO_TARGET; 5]);
    }
}
