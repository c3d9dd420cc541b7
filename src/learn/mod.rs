//! Q-learning from demonstrations: networks, replay, losses, methods, training and
//! evaluation.

/// Version of the numbers training produces: bumped whenever a change gives other results
/// for the same spec and seed (learner, network, expert), so that job results and cached
/// demonstrations of an earlier version are never resumed as if they were current.
pub const NUMERICS_VERSION: u32 = 2;

pub mod eval;
pub mod learner;
pub mod losses;
pub mod method;
pub mod qnet;
pub mod replay;
pub mod targets;
pub mod train;
