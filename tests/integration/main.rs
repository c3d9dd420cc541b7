//! The integration tests, one crate (one link of the library and burn) with a module per
//! area; `cargo test --release --test integration MODULE::` runs one area.

mod cds;
mod cli_dtw;
mod common;
mod demos;
mod dtw;
mod expert;
mod first_hour;
mod football_data;
mod football_env;
mod fuzz_inputs;
mod learn;
mod numerics;
mod quick_preset;
mod runner;
mod slurm;
mod stats;
mod tracking_export;
