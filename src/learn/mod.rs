//! Q-learning from demonstrations. The generic part, shared by every learner family:
//! what is learned where ([`task`]), acting in many episodes at once ([`acting`]), the
//! training loop ([`train`]), evaluation ([`eval`]), episode replay ([`replay`]) and the
//! expert action targets ([`targets`]). Families: [`dq`] (DQN, DQfD, DQfAD, DQAS, DQAAS)
//! and [`cds`] (CDS and its four demonstration variants).

/// Version of the numbers training produces: bumped whenever a change gives other results
/// for the same spec and seed (learner, network, expert), so that job results and cached
/// demonstrations of an earlier version are never resumed as if they were current.
///
/// 3: `DQN` learns without demonstrations (the former `DQN` is `DQN+TD`), the L2 term is
/// the authors' mean absolute value, the target-training demonstrations enter replay when
/// target training starts.
pub const NUMERICS_VERSION: u32 = 3;

pub mod acting;
pub mod cds;
pub mod dq;
pub mod eval;
pub mod replay;
pub mod targets;
pub mod task;
pub mod train;
