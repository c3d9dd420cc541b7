//! The DQN family: stacked dueling Q-networks ([`qnet`]), the learner that applies a
//! method's losses ([`learner`]), the paper's losses, one function per equation
//! ([`losses`]), and the methods as data ([`method`]).

pub mod learner;
pub mod losses;
pub mod method;
pub mod qnet;
