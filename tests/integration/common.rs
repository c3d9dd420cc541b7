//! What the test modules share: the binary under test and small file helpers.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dqaas"))
}

/// The binary with `args` in `dir`, with `env` set and no `DQAAS_*` variable of the
/// tests' own environment (they would set spec keys).
pub fn command(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Command {
    let mut c = bin();
    c.current_dir(dir).args(args);
    for (k, _) in std::env::vars_os() {
        if k.to_string_lossy().starts_with("DQAAS_") {
            c.env_remove(k);
        }
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c
}

/// [`command`], run to completion.
pub fn dqaas(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    command(dir, args, env).output().expect("the binary runs")
}

/// Runs `command` to completion and fails the test, with its standard error, unless it
/// succeeds.
pub fn succeed(command: &mut Command) -> Output {
    let out = command.output().expect("the binary runs");
    assert!(out.status.success(), "{}", stderr(&out));
    out
}

/// A command's standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
