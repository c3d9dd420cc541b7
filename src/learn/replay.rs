//! Prioritized replay of whole episodes (Schaul et al.; DQfD's demonstration bonus).
//!
//! Episodes are stored whole, because the adaptive methods align a complete RL
//! trajectory with the demonstration from the same initial state (the alignment is done
//! once, when the episode is stored, see [`crate::learn::targets`]). Demonstration
//! episodes occupy fixed slots for the whole run and are never overwritten; agent episodes
//! live in a ring of `capacity` slots.
//!
//! Sampling is over *transitions*: slot `e` owns sum-tree leaves `e * max_len ..` (one
//! per step), each with priority `(|delta| + eps)^alpha`, `eps = eps_demo` for
//! demonstration and `eps_agent` for agent data. New transitions get the largest priority
//! seen so far. Importance weights `(N P(i))^-beta`, normalised by their batch maximum,
//! correct the bias; `beta` is annealed to 1 by the trainer.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Marks a step without an expert action (e.g. an RL step past the end of a shorter
/// demonstration, for same-time targets).
pub const NO_TARGET: u8 = u8::MAX;

/// Replay settings. `batch_size` counts transitions or episodes, after `sampling`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Agent episodes kept (ring buffer); demonstrations are kept in addition.
    pub capacity: usize,
    /// Transitions (or episodes) per update.
    pub batch_size: usize,
    /// Priority exponent.
    pub alpha: f64,
    /// Initial importance-sampling exponent (annealed to 1).
    pub beta0: f64,
    /// Priority bonus of demonstration transitions.
    pub eps_demo: f64,
    /// Priority bonus of agent transitions.
    pub eps_agent: f64,
    /// Transitions by priority, or whole episodes.
    pub sampling: Sampling,
    /// When the demonstrations of the target-training initial states enter the buffer.
    pub target_demos: TargetDemos,
}

/// When the demonstrations of the target-training initial states (the paper's 50 "train"
/// episodes of the target RL) join the pre-training demonstrations in replay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetDemos {
    /// When target training starts: pre-training sees only the pre-training split, as
    /// the paper's 400/50/50 split says.
    #[default]
    TargetTraining,
    /// From the start: pre-training sees them too.
    FromStart,
    /// Never: they only serve as references for the RL episodes' action targets.
    Never,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity: 5000,
            batch_size: 32,
            alpha: 0.4,
            beta0: 0.6,
            eps_demo: 1.0,
            eps_agent: 0.001,
            sampling: Sampling::Transitions,
            target_demos: TargetDemos::default(),
        }
    }
}

/// A binary sum tree over `leaves` priorities: O(log n) update and proportional lookup.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// A tree of `n` zero-priority leaves.
    pub fn new(n: usize) -> Self {
        let leaves = n.max(1).next_power_of_two();
        Self {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// Priority of leaf `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[self.leaves + i]
    }

    /// Sets the priority of leaf `i`.
    pub fn set(&mut self, i: usize, p: f64) {
        let mut k = self.leaves + i;
        self.nodes[k] = p;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }

    /// The leaf where the prefix sum of priorities passes `u` (`u >= 0`). Never returns a
    /// zero-priority leaf while the total is positive: a `u` at or past the total (a
    /// stratified draw's last rounding) gives the last positive leaf.
    pub fn find(&self, mut u: f64) -> usize {
        let mut k = 1;
        while k < self.leaves {
            let left = 2 * k;
            if u < self.nodes[left] || self.nodes[left + 1] <= 0.0 {
                k = left;
            } else {
                u -= self.nodes[left];
                k = left + 1;
            }
        }
        k - self.leaves
    }
}

/// One stored episode of the learning agents. Arrays are time-major, then agent-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredEpisode {
    /// Steps.
    pub len: usize,
    /// `(len + 1) x n_learners x input_dim` network inputs, one per state.
    pub inputs: Vec<f32>,
    /// `len x n_learners` actions taken.
    pub actions: Vec<u8>,
    /// `len x n_learners` rewards.
    pub rewards: Vec<f32>,
    /// `len x n_learners` expert actions supervising each step, or [`NO_TARGET`].
    pub targets: Vec<u8>,
    /// Whether the last state is terminal (no bootstrap); false after a time limit.
    pub terminal: bool,
    /// Whether this is a demonstration.
    pub demo: bool,
    /// `(len + 1) x n_learners x n_actions`: which actions each learner may take in each
    /// state (football: ball actions only with the ball); empty when every action always is.
    pub masks: Vec<bool>,
}

/// A sampled batch on the host, laid out as *rows of states*: row `i` holds a state and,
/// when `weights[i] > 0`, the transition from it to row `i + 1`. Transition sampling
/// stores pairs (`s_t`, then `s_{t+1}`); episode sampling stores whole episodes back to
/// back (every row but an episode's last has a transition). One forward pass over the
/// rows then gives both `Q(s_t)` and `Q(s_{t+1})`.
///
/// - per learning agent `k`: `inputs[k]` (`rows x input_dim`), `actions[k]`,
///   `rewards[k]` and `targets[k]` (`rows` each; meaningful on transition rows);
/// - shared: `not_done` (0 when the next row is terminal) and `weights` (importance
///   weights, 0 on rows without a transition);
/// - `leaves`: `(row, sum-tree leaf)` of prioritized transitions.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Per agent, `rows x input_dim` network inputs.
    pub inputs: Vec<Vec<f32>>,
    /// Per agent, action taken at each row.
    pub actions: Vec<Vec<i64>>,
    /// Per agent, reward of each row's transition.
    pub rewards: Vec<Vec<f32>>,
    /// Per agent, expert action of each row or [`NO_TARGET`].
    pub targets: Vec<Vec<u8>>,
    /// 0 where the next row is terminal, else 1.
    pub not_done: Vec<f32>,
    /// Importance weights; 0 on rows without a transition.
    pub weights: Vec<f32>,
    /// `(row, leaf)` of every prioritized transition.
    pub leaves: Vec<(usize, usize)>,
    /// Number of transitions.
    pub transitions: usize,
    /// Per agent, `rows x n_actions` allowed actions of each row's state; empty when every
    /// action is allowed in every row (the Double-DQN argmax then needs no mask).
    pub masks: Vec<Vec<bool>>,
}

impl Batch {
    /// An empty batch for `k` agents with room for `rows` rows of `d` inputs.
    pub fn with_capacity(k: usize, rows: usize, d: usize) -> Self {
        Self {
            inputs: vec![Vec::with_capacity(rows * d); k],
            actions: vec![Vec::with_capacity(rows); k],
            rewards: vec![Vec::with_capacity(rows); k],
            targets: vec![Vec::with_capacity(rows); k],
            masks: vec![Vec::new(); k],
            ..Self::default()
        }
    }

    /// Number of state rows.
    pub fn rows(&self) -> usize {
        self.weights.len()
    }

    /// Appends state `t` of `ep`; with `weight > 0` the row carries the transition to
    /// state `t + 1`, which the caller appends next.
    pub fn push_row(&mut self, ep: &StoredEpisode, t: usize, weight: f32) {
        let k = self.inputs.len();
        let d = ep.inputs.len() / ((ep.len + 1) * k);
        let has = weight > 0.0;
        for a in 0..k {
            let at = (t * k + a) * d;
            self.inputs[a].extend_from_slice(&ep.inputs[at..at + d]);
            let step = t * k + a;
            self.actions[a].push(if has { i64::from(ep.actions[step]) } else { 0 });
            self.rewards[a].push(if has { ep.rewards[step] } else { 0.0 });
            self.targets[a].push(if has { ep.targets[step] } else { NO_TARGET });
        }
        self.push_masks(ep, t);
        let last = t + 1 == ep.len;
        self.not_done
            .push(if has && last && ep.terminal { 0.0 } else { 1.0 });
        self.weights.push(weight);
        self.transitions += usize::from(has);
    }
}

impl Batch {
    /// Appends the allowed actions of state `t` of `ep` (all allowed when it records none),
    /// keeping the masks empty while every row so far allows everything.
    fn push_masks(&mut self, ep: &StoredEpisode, t: usize) {
        let k = self.inputs.len();
        if ep.masks.is_empty() && self.masks.iter().all(Vec::is_empty) {
            return;
        }
        let a = if ep.masks.is_empty() {
            self.masks[0].len() / (self.weights.len().max(1))
        } else {
            ep.masks.len() / ((ep.len + 1) * k)
        };
        let rows_before = self.weights.len();
        for (i, m) in self.masks.iter_mut().enumerate() {
            if m.is_empty() {
                m.resize(rows_before * a, true);
            }
            if ep.masks.is_empty() {
                m.extend(std::iter::repeat_n(true, a));
            } else {
                let at = (t * k + i) * a;
                m.extend_from_slice(&ep.masks[at..at + a]);
            }
        }
    }
}

/// What one update draws from the buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// `batch_size` transitions by priority (DQfD).
    Transitions,
    /// `batch_size` whole episodes, uniformly (the authors' pymarl-style learner).
    Episodes,
}

/// The replay buffer (serialisable whole, for training snapshots).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Replay {
    cfg: ReplayConfig,
    n_learners: usize,
    input_dim: usize,
    max_len: usize,
    slots: Vec<Option<StoredEpisode>>,
    n_demo: usize,
    /// Demonstration slots filled so far (`add_demo` fills the rest).
    placed_demos: usize,
    next_agent: usize,
    tree: SumTree,
    transitions: usize,
    max_priority: f64,
}

impl Replay {
    /// A buffer holding `demos` permanently, room for `later_demos` more demonstrations
    /// ([`Replay::add_demo`]), plus `cfg.capacity` agent episodes of at most `max_len` steps.
    pub fn new(
        cfg: ReplayConfig,
        n_learners: usize,
        input_dim: usize,
        max_len: usize,
        demos: Vec<StoredEpisode>,
        later_demos: usize,
    ) -> Self {
        let n_demo = demos.len() + later_demos;
        let slots_total = n_demo + cfg.capacity;
        let mut r = Self {
            cfg,
            n_learners,
            input_dim,
            max_len,
            slots: vec![None; slots_total],
            n_demo,
            placed_demos: 0,
            next_agent: 0,
            tree: SumTree::new(slots_total * max_len),
            transitions: 0,
            max_priority: 1.0,
        };
        for ep in demos {
            r.add_demo(ep);
        }
        r
    }

    /// Stores a demonstration permanently in the next free demonstration slot.
    ///
    /// # Panics
    /// When every slot reserved by [`Replay::new`] is taken (a caller's bug).
    pub fn add_demo(&mut self, ep: StoredEpisode) {
        assert!(
            self.placed_demos < self.n_demo,
            "all {} demonstration slots are taken",
            self.n_demo
        );
        self.placed_demos += 1;
        self.place(self.placed_demos - 1, ep);
    }

    /// Stored transitions.
    pub fn transitions(&self) -> usize {
        self.transitions
    }

    fn place(&mut self, slot: usize, ep: StoredEpisode) {
        assert!(
            ep.len <= self.max_len,
            "episode of {} steps exceeds {}",
            ep.len,
            self.max_len
        );
        if let Some(old) = self.slots[slot].take() {
            for t in 0..old.len {
                self.tree.set(slot * self.max_len + t, 0.0);
            }
            self.transitions -= old.len;
        }
        let p = self.max_priority;
        for t in 0..ep.len {
            self.tree.set(slot * self.max_len + t, p);
        }
        self.transitions += ep.len;
        self.slots[slot] = Some(ep);
    }

    /// Stores an agent episode, overwriting the oldest agent episode when full.
    pub fn push(&mut self, ep: StoredEpisode) {
        let slot = self.n_demo + self.next_agent;
        self.next_agent = (self.next_agent + 1) % self.cfg.capacity.max(1);
        self.place(slot, ep);
    }

    /// Draws a batch: prioritized transitions (stratified, importance weights with
    /// exponent `beta`, normalised by their maximum) or uniform whole episodes.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, beta: f64) -> Batch {
        match self.cfg.sampling {
            Sampling::Transitions => self.sample_transitions(rng, beta),
            Sampling::Episodes => self.sample_episodes(rng),
        }
    }

    fn sample_transitions<R: Rng + ?Sized>(&self, rng: &mut R, beta: f64) -> Batch {
        let n = self.cfg.batch_size;
        let (total, count) = (self.tree.total(), self.transitions);
        assert!(total > 0.0, "sampling from an empty replay buffer");
        let mut b = Batch::with_capacity(self.n_learners, 2 * n, self.input_dim);
        let seg = total / n as f64;
        let mut picks = Vec::with_capacity(n);
        let mut max_w = 0.0f64;
        for i in 0..n {
            let u = (i as f64 + rng.random::<f64>()) * seg;
            let leaf = self.tree.find(u);
            let w = (count as f64 * self.tree.get(leaf) / total).powf(-beta);
            max_w = max_w.max(w);
            picks.push((leaf, w));
        }
        for (leaf, w) in picks {
            let (slot, t) = (leaf / self.max_len, leaf % self.max_len);
            let ep = self.slots[slot]
                .as_ref()
                .expect("sampled leaves belong to stored episodes");
            b.leaves.push((b.rows(), leaf));
            b.push_row(ep, t, (w / max_w) as f32);
            b.push_row(ep, t + 1, 0.0);
        }
        b
    }

    fn sample_episodes<R: Rng + ?Sized>(&self, rng: &mut R) -> Batch {
        let stored: Vec<&StoredEpisode> = self.slots.iter().flatten().collect();
        assert!(!stored.is_empty(), "sampling from an empty replay buffer");
        let rows = self.cfg.batch_size * (self.max_len + 1);
        let mut b = Batch::with_capacity(self.n_learners, rows, self.input_dim);
        for _ in 0..self.cfg.batch_size {
            let ep = stored[rng.random_range(0..stored.len())];
            for t in 0..ep.len {
                b.push_row(ep, t, 1.0);
            }
            b.push_row(ep, ep.len, 0.0);
        }
        b
    }

    /// Sets new priorities `(|delta| + eps)^alpha` for the batch's prioritized
    /// transitions; `abs_td[row]` is the absolute TD error of each row (for several
    /// agents, their mean).
    pub fn update_priorities(&mut self, leaves: &[(usize, usize)], abs_td: &[f32]) {
        for &(row, leaf) in leaves {
            let d = abs_td[row];
            let demo = leaf / self.max_len < self.n_demo;
            let eps = if demo {
                self.cfg.eps_demo
            } else {
                self.cfg.eps_agent
            };
            let p = (f64::from(d) + eps).powf(self.cfg.alpha);
            self.max_priority = self.max_priority.max(p);
            self.tree.set(leaf, p);
        }
    }
}

/// The priority a newly stored agent episode gets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NewPriority {
    /// 1 (the public CDS code's `ReplayBuffer_Prior`).
    #[default]
    One,
    /// The largest priority so far (prioritized replay's usual rule, Schaul et al.).
    Max,
}

/// Prioritized replay of whole episodes (the CDS family's, as pymarl's prioritized
/// episode buffer): demonstrations in fixed slots, agent episodes in a ring of
/// `capacity` slots, each episode drawn with probability proportional to its priority
/// (`p^alpha`; a new episode's is `new`'s). `T` is what an episode carries.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeReplay<T> {
    alpha: f64,
    new: NewPriority,
    capacity: usize,
    slots: Vec<Option<T>>,
    n_demo: usize,
    next_agent: usize,
    /// Agent episodes pushed so far, slot order: the most recent ones for on-policy use.
    pushed: usize,
    tree: SumTree,
    max_priority: f64,
}

impl<T> EpisodeReplay<T> {
    /// A buffer holding `demos` permanently (at priority 1) plus `capacity` agent
    /// episodes.
    pub fn new(capacity: usize, alpha: f64, new: NewPriority, demos: Vec<T>) -> Self {
        let capacity = capacity.max(1);
        let n_demo = demos.len();
        let mut r = Self {
            alpha,
            new,
            capacity,
            slots: (0..n_demo + capacity).map(|_| None).collect(),
            n_demo,
            next_agent: 0,
            pushed: 0,
            tree: SumTree::new(n_demo + capacity),
            max_priority: 1.0,
        };
        for (i, ep) in demos.into_iter().enumerate() {
            r.slots[i] = Some(ep);
            r.tree.set(i, r.max_priority);
        }
        r
    }

    /// Stored episodes (demonstrations included).
    pub fn len(&self) -> usize {
        self.n_demo + self.pushed.min(self.capacity)
    }

    /// Stored agent episodes.
    pub fn agent_episodes(&self) -> usize {
        self.pushed.min(self.capacity)
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores an agent episode, overwriting the oldest agent episode when full.
    pub fn push(&mut self, ep: T) {
        let slot = self.n_demo + self.next_agent;
        self.next_agent = (self.next_agent + 1) % self.capacity;
        self.pushed += 1;
        self.slots[slot] = Some(ep);
        let p = match self.new {
            NewPriority::One => 1.0,
            NewPriority::Max => self.max_priority,
        };
        self.tree.set(slot, p);
    }

    /// The episode in `slot`.
    pub fn get(&self, slot: usize) -> &T {
        self.slots[slot].as_ref().expect("a stored episode")
    }

    /// The slots of the `n` most recent agent episodes (fewer when fewer were pushed).
    pub fn latest(&self, n: usize) -> Vec<usize> {
        let n = n.min(self.pushed).min(self.capacity);
        (1..=n)
            .map(|back| self.n_demo + (self.next_agent + self.capacity - back) % self.capacity)
            .collect()
    }

    /// Draws `n` of the stored slots uniformly, with replacement.
    pub fn uniform<R: Rng + ?Sized>(&self, rng: &mut R, n: usize) -> Vec<usize> {
        let stored = self.len();
        assert!(stored > 0, "sampling from an empty episode replay");
        (0..n).map(|_| rng.random_range(0..stored)).collect()
    }

    /// Draws `n` slots by priority (stratified over the total, with replacement).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, n: usize) -> Vec<usize> {
        let total = self.tree.total();
        assert!(total > 0.0, "sampling from an empty episode replay");
        let seg = total / n as f64;
        (0..n)
            .map(|i| self.tree.find((i as f64 + rng.random::<f64>()) * seg))
            .collect()
    }

    /// Sets the priorities `(p + 1e-6)^alpha` of `slots` from their new `p`.
    pub fn update_priorities(&mut self, slots: &[usize], p: &[f32]) {
        for (&slot, &p) in slots.iter().zip(p) {
            let q = (f64::from(p) + 1e-6).powf(self.alpha);
            self.max_priority = self.max_priority.max(q);
            self.tree.set(slot, q);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn episode(len: usize, demo: bool) -> StoredEpisode {
        StoredEpisode {
            len,
            inputs: (0..(len + 1) * 2).map(|i| i as f32).collect(),
            actions: vec![1; len],
            rewards: vec![0.5; len],
            targets: vec![2; len],
            terminal: true,
            demo,
            masks: Vec::new(),
        }
    }

    #[test]
    fn sampling_frequencies_follow_priorities() {
        let cfg = ReplayConfig {
            batch_size: 8,
            alpha: 1.0,
            eps_demo: 0.0,
            eps_agent: 0.0,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, vec![episode(4, true)], 0);
        r.push(episode(4, false));
        // Priorities 1..=8 over the eight transitions (leaves 0-3 and 4-7).
        let leaves: Vec<(usize, usize)> = (0..8).map(|i| (i, i)).collect();
        let td: Vec<f32> = (1..=8).map(|p| p as f32).collect();
        r.update_priorities(&leaves, &td);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut counts = [0usize; 8];
        let draws = 40_000;
        for _ in 0..draws / 8 {
            for &(_, leaf) in &r.sample(&mut rng, 1.0).leaves {
                counts[leaf] += 1;
            }
        }
        for (i, &c) in counts.iter().enumerate() {
            let p = (i + 1) as f64 / 36.0;
            let sd = (draws as f64 * p * (1.0 - p)).sqrt();
            // Stratified sampling has less variance than independent draws; 5 sd is safe.
            assert!(
                (c as f64 - draws as f64 * p).abs() < 5.0 * sd,
                "leaf {i}: {c} vs {}",
                draws as f64 * p
            );
        }
    }

    #[test]
    fn importance_weights_correct_for_priority_and_rows_pair_up() {
        let cfg = ReplayConfig {
            batch_size: 4,
            alpha: 1.0,
            eps_demo: 0.0,
            eps_agent: 0.0,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, vec![episode(2, true)], 0);
        r.update_priorities(&[(0, 0), (1, 1)], &[1.0, 3.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let b = r.sample(&mut rng, 1.0);
        assert_eq!(b.rows(), 8);
        for &(row, leaf) in &b.leaves {
            // w = (N P)^-1 normalised by the largest: the rarer transition weighs 1.
            let want = if leaf == 0 { 1.0 } else { 1.0 / 3.0 };
            assert!((b.weights[row] - want).abs() < 1e-6);
            assert_eq!(
                b.weights[row + 1],
                0.0,
                "the next-state row carries no transition"
            );
            // Row t holds state t, row t + 1 state t + 1 (inputs are 2 values per state).
            assert_eq!(b.inputs[0][2 * (row + 1)], b.inputs[0][2 * row] + 2.0);
            assert_eq!(b.not_done[row], if leaf == 1 { 0.0 } else { 1.0 });
        }
    }

    #[test]
    fn demonstrations_are_never_overwritten() {
        let cfg = ReplayConfig {
            capacity: 2,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, vec![episode(3, true)], 1);
        for _ in 0..5 {
            r.push(episode(4, false));
        }
        assert_eq!(r.transitions(), 3 + 2 * 4);
        // A demonstration added later takes its reserved slot, not an agent one.
        r.add_demo(episode(2, true));
        r.push(episode(4, false));
        assert_eq!(r.transitions(), 3 + 2 + 2 * 4);
        assert!(r.slots[0].as_ref().unwrap().demo && r.slots[1].as_ref().unwrap().demo);
    }

    #[test]
    fn an_episode_replay_is_empty_until_it_holds_an_episode() {
        let mut r = EpisodeReplay::new(2, 1.0, NewPriority::One, Vec::new());
        assert!(r.is_empty());
        r.push('a');
        assert!(!r.is_empty());
        assert!(!EpisodeReplay::new(2, 1.0, NewPriority::One, vec!['d']).is_empty());
    }

    #[test]
    fn the_latest_episodes_go_back_round_the_ring() {
        let mut r = EpisodeReplay::new(3, 1.0, NewPriority::One, vec!['d']);
        for c in ['a', 'b', 'c', 'e'] {
            r.push(c);
        }
        let latest: Vec<char> = r.latest(3).into_iter().map(|s| *r.get(s)).collect();
        assert_eq!(latest, ['e', 'c', 'b']);
    }

    #[test]
    fn episode_priorities_are_the_new_values_above_a_floor_to_the_alpha() {
        let mut r = EpisodeReplay::new(2, 0.5, NewPriority::One, Vec::new());
        r.push('a');
        r.push('b');
        r.update_priorities(&[0, 1], &[0.0, 3.0]);
        assert_eq!(
            [r.tree.get(0), r.tree.get(1)],
            [1e-6f64.powf(0.5), (3.0f64 + 1e-6).powf(0.5)]
        );
    }

    #[test]
    fn priority_draws_cover_the_whole_total() {
        let mut r = EpisodeReplay::new(2, 1.0, NewPriority::One, Vec::new());
        r.push('a');
        r.push('b');
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut counts = [0usize; 2];
        for _ in 0..200 {
            counts[r.sample(&mut rng, 1)[0]] += 1;
        }
        assert!(counts.iter().all(|&n| n > 70), "{counts:?}");
    }

    #[test]
    fn episode_replay_draws_by_priority_and_keeps_demonstrations() {
        let mut r = EpisodeReplay::new(2, 1.0, NewPriority::Max, vec!['d']);
        for c in ['a', 'b', 'c'] {
            r.push(c);
        }
        // The ring holds the two latest agent episodes, the demonstration stays.
        assert_eq!(r.len(), 3);
        assert_eq!(*r.get(0), 'd');
        let latest: Vec<char> = r.latest(5).into_iter().map(|s| *r.get(s)).collect();
        assert_eq!(latest, vec!['c', 'b']);
        r.update_priorities(&[0, 1, 2], &[0.0, 3.0, 1.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut counts = [0usize; 3];
        for _ in 0..1000 {
            for s in r.sample(&mut rng, 4) {
                counts[s] += 1;
            }
        }
        assert!(counts[0] < 5, "{counts:?}");
        assert!(
            (counts[1] as f64 / counts[2] as f64 - 3.0).abs() < 0.3,
            "{counts:?}"
        );
    }

    #[test]
    fn new_episodes_take_priority_one_or_the_largest_and_uniform_draws_cover_all() {
        for (new, expected) in [(NewPriority::One, 1.0), (NewPriority::Max, 9.0f64)] {
            let mut r = EpisodeReplay::new(4, 1.0, new, vec!['d']);
            r.push('a');
            r.update_priorities(&[1], &[9.0]);
            r.push('b');
            assert!((r.tree.get(2) - expected).abs() < 1e-4, "{new:?}");
            assert_eq!(r.agent_episodes(), 2);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let mut counts = [0usize; 3];
            for s in r.uniform(&mut rng, 3000) {
                counts[s] += 1;
            }
            assert!(
                counts.iter().all(|&c| (900..1100).contains(&c)),
                "{counts:?}"
            );
        }
    }

    #[test]
    fn sum_tree_finds_by_prefix_sum() {
        let mut t = SumTree::new(5);
        for (i, p) in [1.0, 0.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
            t.set(i, p);
        }
        assert_eq!(t.total(), 10.0);
        assert_eq!(t.find(0.5), 0);
        assert_eq!(t.find(1.0), 2);
        assert_eq!(t.find(2.99), 2);
        assert_eq!(t.find(3.0), 3);
        assert_eq!(t.find(9.99), 4);
    }

    #[test]
    fn an_overwritten_episode_leaves_no_priority_behind() {
        let cfg = ReplayConfig {
            capacity: 1,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, vec![episode(1, true)], 0);
        r.push(episode(4, false));
        assert_eq!((r.transitions(), r.tree.total()), (5, 5.0));
        // A shorter episode in the same slot: its leaves at priority 1, the rest at 0.
        r.push(episode(2, false));
        assert_eq!((r.transitions(), r.tree.total()), (3, 3.0));
        let leaves: Vec<f64> = (0..8).map(|i| r.tree.get(i)).collect();
        assert_eq!(leaves, [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn episode_sampling_draws_whole_episodes_uniformly() {
        let cfg = ReplayConfig {
            batch_size: 3,
            sampling: Sampling::Episodes,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, vec![episode(2, true)], 0);
        r.push(episode(3, false));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut drawn = [0usize; 2];
        for _ in 0..200 {
            let b = r.sample(&mut rng, 0.6);
            assert!(b.leaves.is_empty(), "episodes carry no priority leaves");
            // Every episode's states back to back: its steps carry transitions at weight
            // 1, its last state none; the terminal step does not bootstrap.
            let (mut row, mut transitions) = (0, 0);
            while row < b.rows() {
                let len = if b.weights[row + 2] == 0.0 { 2 } else { 3 };
                drawn[len - 2] += 1;
                assert_eq!(
                    b.inputs[0][2 * row],
                    0.0,
                    "an episode starts at its state 0"
                );
                let weights = &b.weights[row..=row + len];
                assert_eq!(weights.iter().filter(|&&w| w == 1.0).count(), len);
                assert_eq!((weights[len], b.not_done[row + len - 1]), (0.0, 0.0));
                transitions += len;
                row += len + 1;
            }
            assert_eq!((row, b.transitions), (b.rows(), transitions));
        }
        assert!(drawn.iter().all(|&n| (250..350).contains(&n)), "{drawn:?}");
    }

    #[test]
    fn new_priorities_add_the_demonstrations_or_the_agents_epsilon() {
        let cfg = ReplayConfig {
            capacity: 2,
            alpha: 0.5,
            ..ReplayConfig::default()
        };
        let (eps_demo, eps_agent) = (cfg.eps_demo, cfg.eps_agent);
        let mut r = Replay::new(cfg, 1, 2, 2, vec![episode(2, true)], 0);
        r.push(episode(2, false));
        // Leaf 1 is the demonstration's second step, leaf 2 the agent episode's first.
        r.update_priorities(&[(0, 1), (1, 2)], &[3.0, 8.0]);
        let want = [(3.0 + eps_demo).powf(0.5), (8.0 + eps_agent).powf(0.5)];
        assert_eq!([r.tree.get(1), r.tree.get(2)], want);
        assert_eq!((r.tree.get(0), r.tree.get(3)), (1.0, 1.0));
        // The next episode starts at the largest priority so far.
        r.push(episode(1, false));
        assert_eq!(r.tree.get(4), want[1]);
    }

    #[test]
    fn agent_episodes_overwrite_the_oldest_in_a_ring() {
        let cfg = ReplayConfig {
            capacity: 3,
            ..ReplayConfig::default()
        };
        let mut r = Replay::new(cfg, 1, 2, 4, Vec::new(), 0);
        for len in 1..=4 {
            r.push(episode(len, false));
        }
        let lens: Vec<usize> = r.slots.iter().flatten().map(|e| e.len).collect();
        assert_eq!((lens, r.transitions()), (vec![4, 2, 3], 9));
    }

    /// Two agents, two steps, two inputs and three actions each, every value distinct.
    fn two_agent_episode(masks: bool) -> StoredEpisode {
        StoredEpisode {
            len: 2,
            inputs: (0..12).map(|i| i as f32).collect(),
            actions: vec![0, 1, 2, 1],
            rewards: vec![0.5, 1.5, 2.5, 3.5],
            targets: vec![1, NO_TARGET, 2, 0],
            terminal: true,
            demo: false,
            masks: if masks {
                (0..18).map(|i| i % 4 == 0).collect()
            } else {
                Vec::new()
            },
        }
    }

    #[test]
    fn a_batch_row_holds_each_agents_state_transition_and_allowed_actions() {
        let ep = two_agent_episode(true);
        let mut b = Batch::with_capacity(2, 4, 2);
        b.push_row(&ep, 1, 0.5);
        b.push_row(&ep, 2, 0.0);
        assert_eq!(b.inputs, [[4.0, 5.0, 8.0, 9.0], [6.0, 7.0, 10.0, 11.0]]);
        assert_eq!(b.actions, [[2, 0], [1, 0]]);
        assert_eq!(b.rewards, [[2.5, 0.0], [3.5, 0.0]]);
        assert_eq!(b.targets, [[2, NO_TARGET], [0, NO_TARGET]]);
        // The last step of a terminal episode does not bootstrap.
        assert_eq!(
            (b.not_done.as_slice(), b.weights.as_slice()),
            (&[0.0, 1.0][..], &[0.5, 0.0][..])
        );
        assert_eq!((b.rows(), b.transitions), (2, 1));
        let (f, t) = (false, true);
        assert_eq!(b.masks, [[f, f, t, t, f, f], [f, f, f, f, t, f]]);

        // Rows of an episode without masks allow every action, before or after masked rows.
        let plain = two_agent_episode(false);
        let mut b = Batch::with_capacity(2, 4, 2);
        b.push_row(&plain, 0, 1.0);
        assert_eq!(b.masks, [Vec::<bool>::new(), Vec::new()]);
        b.push_row(&ep, 0, 1.0);
        b.push_row(&plain, 1, 1.0);
        assert_eq!(
            b.masks,
            [[t, t, t, t, f, f, t, t, t], [t, t, t, f, t, f, t, t, t]]
        );
        assert_eq!(b.not_done, [1.0, 1.0, 0.0]);

        // Three actions of two agents over four states, where `(len + 1) + k` would read 4.
        let long = StoredEpisode {
            len: 3,
            inputs: vec![0.0; 16],
            actions: vec![0; 6],
            rewards: vec![0.0; 6],
            targets: vec![0; 6],
            terminal: false,
            demo: false,
            masks: vec![true; 24],
        };
        let mut b = Batch::with_capacity(2, 1, 2);
        b.push_row(&long, 0, 1.0);
        assert_eq!(b.masks, [[true; 3], [true; 3]]);
    }

    #[test]
    fn sum_tree_never_finds_a_zero_priority_leaf_at_either_end() {
        // `u = 0` with zero leaves in front, and `u = total` (a rounding's worth past the
        // last prefix sum) with zero leaves behind: both must land on a positive leaf.
        let mut t = SumTree::new(4);
        for (i, p) in [0.0, 0.0, 2.0, 0.0].into_iter().enumerate() {
            t.set(i, p);
        }
        assert_eq!(t.find(0.0), 2);
        assert_eq!(t.find(t.total()), 2);
        let mut t = SumTree::new(2);
        t.set(0, 1.0);
        assert_eq!((t.find(0.0), t.find(1.0)), (0, 0));
        t.set(0, 0.0);
        t.set(1, 1.0);
        assert_eq!((t.find(0.0), t.find(1.0)), (1, 1));
    }
}
