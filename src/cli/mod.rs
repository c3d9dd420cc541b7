//! Subcommands. Each module holds one command's arguments and its `run`.

pub mod bench;
pub mod check;
pub mod compare;
pub mod demos;
pub mod dtw;
pub mod football;
pub mod plot;
pub mod run;
pub mod slurm;
pub mod spec_args;
pub mod status;
pub mod table;

use std::fmt;

/// A failed command: bad input from the user (exit status 2) or a failure while running
/// (exit status 1).
#[derive(Debug)]
pub enum CliError {
    /// The user's input is wrong: a file, a flag, a value.
    Input(String),
    /// Something went wrong while working.
    Failed(anyhow::Error),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Input(msg) => f.write_str(msg),
            CliError::Failed(e) => write!(f, "{e:#}"),
        }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Failed(e)
    }
}

/// Result of a subcommand.
pub type CliResult = Result<(), CliError>;
