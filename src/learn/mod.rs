//! Q-learning from demonstrations; the paper's equations and where they run: [`paper`].
//! The generic part, shared by every learner family:
//! what is learned where ([`task`]), acting in many episodes at once ([`acting`]), the
//! training loop ([`train`]) and what it asks of a family ([`family`]), evaluation
//! ([`eval`]), episode replay ([`replay`]), the expert action targets ([`targets`]), the
//! products' kernels ([`kernels`], [`linalg`]), glibc's `expf` in our own code
//! ([`expf`]) and the methods of every family by name ([`method`]). Families: [`dq`]
//! (DQN, DQN+TD, DQfD, DQfAD, DQAS, DQAAS) and [`cds`] (CDS and its four demonstration
//! variants).

/// Version of the numbers training produces: bumped whenever a change gives other results
/// for the same spec and seed (learner, network, expert), so that job results and cached
/// demonstrations of an earlier version are never resumed as if they were current. A
/// family may be ahead of it ([`dq::NUMERICS_VERSION`]); [`method::MethodName::numerics`]
/// is a method's.
///
/// 3: sums independent of the CPU (gemm's AVX2+FMA kernels everywhere, row-blocked
/// weight gradients).
pub const NUMERICS_VERSION: u32 = 3;

pub mod acting;
pub mod cds;
pub mod diagnostics;
pub mod dq;
pub mod eval;
pub mod expf;
pub mod family;
pub mod kernels;
pub mod linalg;
pub mod method;
pub mod paper;
pub mod replay;
pub mod supervision;
pub mod targets;
pub mod task;
pub mod train;
