//! Tasks: what is specific to one problem (its data, environment and plotting).

pub mod football;
