//! Football 2vs2 and 4vs8 (paper Section 5.2): the SkillCorner open-data reader
//! ([`tracking`]), the CSV export ([`frames`]), last-pass sequences ([`sequences`]) with
//! their 12-action labels ([`labels`]) as demonstration datasets ([`dataset`]), pictures of
//! them ([`plot`]), the NFootball environment ([`env`]) and the task in the registry with
//! its fixed defenders ([`task`]).

pub mod dataset;
pub mod env;
pub mod frames;
pub mod labels;
pub mod matches;
pub mod neutral;
pub mod pitch;
pub mod plot;
pub mod sequences;
pub mod task;
pub mod tracking;

pub use dataset::{demos, FootballDemoConfig, FootballError, Formation};
pub use task::{FootballSpec, FootballTask};
