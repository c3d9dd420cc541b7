//! Records the git revision the binary is built from, for the job result files.

fn main() {
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    // A build of uncommitted changes to what is compiled says so, so a job file never
    // names code it did not run; results, specs and docs do not make a build dirty.
    const COMPILED: [&str; 4] = ["src", "build.rs", "Cargo.toml", "Cargo.lock"];
    // `--no-optional-locks`: `git status` would otherwise refresh `.git/index`, which
    // this script watches, and the next build would run it again (a fresh clone built
    // twice).
    let dirty = std::process::Command::new("git")
        .args(["--no-optional-locks", "status", "--porcelain"])
        .args(["--untracked-files=all", "--"])
        .args(COMPILED)
        .output()
        .ok()
        .is_some_and(|o| o.status.success() && !o.stdout.is_empty());
    let rev = if dirty { format!("{rev}-dirty") } else { rev };
    println!("cargo:rustc-env=BUILD_GIT_REVISION={rev}");
    for path in COMPILED
        .iter()
        .chain(&[".git/HEAD", ".git/refs/heads", ".git/index"])
    {
        println!("cargo:rerun-if-changed={path}");
    }
}
