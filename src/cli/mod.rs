//! Subcommands. Each module holds one command's arguments and its `run`.

/// `print!` to stdout that returns [`CliError::Closed`] when the reader has gone
/// (`dqaas plan --json | head -1`) instead of panicking like `print!`.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!($($arg)*))
    };
}

/// [`out!`] with a newline, like `println!`.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

pub mod bench;
pub mod check;
pub mod compare;
pub mod demos;
pub mod dtw;
pub mod expert;
pub mod football;
pub mod keys;
pub mod plot;
pub mod reproduce;
pub mod run;
pub mod slurm;
pub mod spec_args;
pub mod status;
pub mod table;
pub mod verify;

pub mod interrupt;

use std::fmt;
use std::io::Write;

/// A failed command: bad input from the user (exit status 2) or a failure while running
/// (exit status 1).
#[derive(Debug)]
pub enum CliError {
    /// The user's input is wrong: a file, a flag, a value.
    Input(String),
    /// Something went wrong while working.
    Failed(anyhow::Error),
    /// Standard output was closed by its reader (`| head`): stop quietly, successfully.
    Closed,
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Closed => 0,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Input(msg) => f.write_str(msg),
            CliError::Failed(e) => write!(f, "{e:#}"),
            CliError::Closed => f.write_str("standard output closed"),
        }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Failed(e)
    }
}

/// Writes to stdout and flushes, so that a closed pipe is seen here, as
/// [`CliError::Closed`], and not by a panic in the standard library's printing.
pub fn write_stdout(args: fmt::Arguments) -> CliResult {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.flush())
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => CliError::Closed,
            _ => CliError::Failed(anyhow::anyhow!("writing to standard output: {e}")),
        })
}

/// Result of a subcommand.
pub type CliResult = Result<(), CliError>;

/// ` (K copied from other experiments)` when jobs were reused, else nothing.
pub fn copied(reused: usize) -> String {
    if reused > 0 {
        format!(" ({reused} copied from other experiments)")
    } else {
        String::new()
    }
}
