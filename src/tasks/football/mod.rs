//! Football from real tracking data: the SkillCorner open-data reader, the CSV export,
//! last-pass sequences with their 12-action labels, and their conversion into
//! demonstration datasets for the 2vs2 and 4vs8 tasks.

pub mod dataset;
pub mod frames;
pub mod labels;
pub mod plot;
pub mod sequences;
pub mod tracking;

pub use dataset::{demos, FootballDemoConfig, FootballError, Task};
