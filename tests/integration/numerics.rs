//! The same numbers on every CPU: the quick presets give the committed golden metrics
//! (whatever x86-64 CPU runs the tests), and the same metrics at every SIMD level this
//! CPU runs (`DQAAS_SIMD`).
//!
//! After a change that is meant to change numbers (and bumps `learn::NUMERICS_VERSION`),
//! rewrite the golden files with `DQAAS_BLESS=1 cargo test --release --test numerics`
//! and commit them with the change.

use dqaas::simd::Level;
use std::path::{Path, PathBuf};

/// Runs a quick preset at `level` (`None`: the default) and returns its `summary.json`.
fn summary(preset: &str, level: Option<Level>) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = tempfile::tempdir().unwrap();
    let mut cmd = super::common::bin();
    cmd.current_dir(root)
        .args([
            "run",
            &format!("experiments/{preset}.toml"),
            "--jobs",
            "2",
            "--out",
        ])
        .arg(out.path())
        .env_remove("DQAAS_SIMD");
    if let Some(l) = level {
        cmd.env("DQAAS_SIMD", l.name());
    }
    let run = cmd.output().unwrap();
    assert!(
        run.status.success(),
        "{preset} at {level:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::read_to_string(out.path().join(preset).join("summary.json")).unwrap()
}

fn golden(preset: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{preset}.summary.json"))
}

/// The preset's metrics equal the committed ones, to the last digit.
fn check_golden(preset: &str) -> String {
    let got = summary(preset, None);
    let path = golden(preset);
    if std::env::var_os("DQAAS_BLESS").is_some() {
        std::fs::write(&path, &got).unwrap();
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; write it with DQAAS_BLESS=1", path.display()));
    assert!(
        got == want,
        "{preset} gave other metrics than {} on this CPU (level {}): a kernel or a \
         summation order depends on the CPU, or a change altered numbers (then bump \
         NUMERICS_VERSION and bless).\n--- got\n{got}",
        path.display(),
        dqaas::simd::Level::detected()
    );
    got
}

/// The preset gives the same metrics at every other level this CPU runs.
fn check_levels(preset: &str, default: &str) {
    for level in Level::available_levels() {
        if level == Level::detected() {
            continue;
        }
        assert!(
            summary(preset, Some(level)) == default,
            "{preset}: other metrics at DQAAS_SIMD={level} than at {}",
            Level::detected()
        );
    }
}

#[test]
fn chase_quick_preset_reproduces_golden_metrics_at_every_level() {
    let got = check_golden("chase_2vs1_quick");
    check_levels("chase_2vs1_quick", &got);
}

#[test]
fn football_quick_presets_reproduce_golden_metrics() {
    check_golden("football_2vs2_quick");
    let got = check_golden("football_4vs8_quick");
    check_levels("football_4vs8_quick", &got);
}
