//! dqaas: deep Q-learning with adaptive action supervision from real-world multi-agent
//! demonstrations (Fujii et al.), in Rust.
//!
//! The pipeline, one module per stage:
//!
//! - [`env`]: the multi-agent environment interface and the tasks (chase 2vs1);
//! - [`demo`]: demonstration datasets, experts and their recording;
//! - [`dtw`]: dynamic time warping, the paper's Eq. 5 alignment and its distance metric;
//! - [`trajectory`]: reading trajectories from CSV files;
//! - [`tasks`]: task-specific code (football: real tracking data into demonstrations);
//! - [`bench`]: the workloads the `bench` command and the criterion benches time.

pub mod bench;
pub mod demo;
pub mod dtw;
pub mod env;
pub mod learn;
pub mod report;
pub mod runner;
pub mod spec;
pub mod tasks;
pub mod trajectory;
