//! The DQN family: stacked dueling Q-networks ([`qnet`]), the learner that applies a
//! method's losses ([`learner`]), the paper's losses, one function per equation, as
//! tensor functions ([`losses`]) and on host rows with their gradient ([`host_losses`]),
//! the optimiser step on host vectors ([`optim`]), the methods as data
//! ([`method`]) and the family's place in the training loop ([`family`]).

/// The DQN family's version of [`crate::learn::NUMERICS_VERSION`] (of its jobs, the chase
/// expert and the football defenders). 4: `DQN` learns without demonstrations (the
/// former `DQN` is `DQN+TD`), the L2 term has a form (`loss.l2_form`, default the authors'
/// mean absolute value), the target-training demonstrations enter replay as
/// `replay.target_demos` says (default: when target training starts).
pub const NUMERICS_VERSION: u32 = 4;

pub mod family;
pub mod host_losses;
pub mod learner;
pub mod losses;
pub mod method;
pub mod optim;
pub mod qnet;
