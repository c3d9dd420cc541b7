//! dqaas: deep Q-learning with adaptive action supervision from real-world multi-agent
//! demonstrations (Fujii et al.), in Rust.
//!
//! The layers, each importing only the ones below it:
//!
//! - [`spec`] -> [`runner`] -> [`report`]: experiment specs, jobs and their executors,
//!   tables and figures;
//! - [`tasks`]: the task registry and one folder per task (chase 2vs1; football: real
//!   tracking data into demonstrations);
//! - [`learn`]: the generic training loop, acting, evaluation, replay and action targets,
//!   and the learner families ([`learn::dq`]);
//! - [`demo`]: demonstration datasets, their file format and recording;
//! - [`env`], [`dtw`], [`simd`], [`fsio`], [`figure`], [`trajectory`]: the environment
//!   interface, dynamic time warping (Eq. 5 and the distance metric), the SIMD level of
//!   our kernels, atomic file writes, per-job peak memory, what every figure shares, CSV trajectories;
//! - [`bench`]: the workloads the `bench` command and the criterion benches time.

pub mod bench;
pub mod demo;
pub mod dtw;
pub mod env;
pub mod figure;
pub mod fsio;
pub mod learn;
pub mod memory;
pub mod report;
pub mod runner;
pub mod simd;
pub mod spec;
pub mod tasks;
pub mod trajectory;
