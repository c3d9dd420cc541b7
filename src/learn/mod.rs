//! Q-learning from demonstrations: networks, replay, losses, methods, training and
//! evaluation.

pub mod eval;
pub mod learner;
pub mod losses;
pub mod method;
pub mod qnet;
pub mod replay;
pub mod targets;
pub mod train;
