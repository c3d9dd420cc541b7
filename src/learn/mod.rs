//! Q-learning from demonstrations: networks, replay, losses, methods, training and
//! evaluation.

pub mod agent;
pub mod eval;
pub mod losses;
pub mod method;
pub mod qnet;
pub mod replay;
pub mod targets;
pub mod train;
