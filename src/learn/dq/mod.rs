//! The DQN family: stacked dueling Q-networks ([`qnet`]), the learner that applies a
//! method's losses ([`learner`]), the paper's losses, one function per equation
//! ([`losses`]), the methods as data ([`method`]) and the family's place in the training
//! loop ([`family`]).

pub mod family;
pub mod learner;
pub mod losses;
pub mod method;
pub mod qnet;
