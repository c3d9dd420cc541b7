//! Mutated inputs never panic: every parser of user input (spec TOML, `--set` values,
//! exported match folders, DTW trajectory CSV, job config JSON) answers a mutation of a
//! valid input with a value or an error. A bounded number of cases per parser here;
//! `PROPTEST_CASES=100000 cargo test --release --test fuzz_inputs` runs a long campaign.

use dqaas::spec::load::load;
use proptest::prelude::*;
use std::io::{Read, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Tokens that break parsers: empty, NaN, huge, negative, wrong types, separators.
const TOKENS: [&str; 14] = [
    "",
    "NaN",
    "inf",
    "-1",
    "1e309",
    "99999999999999999999",
    "abc",
    "\"",
    "[",
    "]",
    "=",
    ",",
    "\n",
    "0.5",
];

/// `text` with the byte range `at..at + cut` replaced by `token`.
fn mutate(text: &str, at: usize, cut: usize, token: &str) -> String {
    let bytes = text.as_bytes();
    let at = at % (bytes.len() + 1);
    let end = (at + cut).min(bytes.len());
    let mut out = bytes[..at].to_vec();
    out.extend_from_slice(token.as_bytes());
    out.extend_from_slice(&bytes[end..]);
    String::from_utf8_lossy(&out).into_owned()
}

fn no_panic<T>(what: &str, f: impl FnOnce() -> T) {
    let r = catch_unwind(AssertUnwindSafe(f));
    assert!(r.is_ok(), "{what} panicked");
}

fn fixture_frames() -> String {
    let mut text = String::new();
    flate2::read::GzDecoder::new(
        std::fs::File::open("tests/data/tracking_fixture/frames.csv.gz").unwrap(),
    )
    .read_to_string(&mut text)
    .unwrap();
    text
}

/// Cases per parser: 64, or `PROPTEST_CASES`.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(64)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn mutated_specs_never_panic(at in 0usize..4000, cut in 0usize..40, t in 0usize..TOKENS.len()) {
        let base = std::fs::read_to_string("experiments/chase_2vs1_quick.toml").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("spec.toml");
        std::fs::write(&file, mutate(&base, at, cut, TOKENS[t])).unwrap();
        // The base spec extends chase_2vs1.toml beside it.
        std::fs::copy("experiments/chase_2vs1.toml", dir.path().join("chase_2vs1.toml")).unwrap();
        no_panic("a mutated spec", || load(Some(&file), &[]).is_ok());
    }

    #[test]
    fn random_set_values_never_panic(key in "[a-z_.]{0,24}", t in 0usize..TOKENS.len(), tail in "[ -~]{0,12}") {
        let set = format!("{key}={}{tail}", TOKENS[t]);
        no_panic("a --set value", || load(None, &[set]).is_ok());
    }

    #[test]
    fn mutated_exports_never_panic(at in 0usize..200_000, cut in 0usize..30, t in 0usize..TOKENS.len(), meta in any::<bool>()) {
        let dir = tempfile::tempdir().unwrap();
        let (mut frames, mut meta_text) = (
            fixture_frames(),
            std::fs::read_to_string("tests/data/tracking_fixture/meta.json").unwrap(),
        );
        if meta {
            meta_text = mutate(&meta_text, at, cut, TOKENS[t]);
        } else {
            frames = mutate(&frames, at, cut, TOKENS[t]);
        }
        let mut gz = flate2::write::GzEncoder::new(
            std::fs::File::create(dir.path().join("frames.csv.gz")).unwrap(),
            flate2::Compression::fast(),
        );
        gz.write_all(frames.as_bytes()).unwrap();
        gz.finish().unwrap();
        std::fs::write(dir.path().join("meta.json"), meta_text).unwrap();
        no_panic("a mutated export", || {
            dqaas::tasks::football::matches::read_match(dir.path())
        });
    }

    #[test]
    fn mutated_trajectory_csv_never_panics(at in 0usize..200, cut in 0usize..10, t in 0usize..TOKENS.len()) {
        let base = "x,y\n0,0\n1,0.5\n2,1\n3,1.5\n";
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.csv");
        std::fs::write(&file, mutate(base, at, cut, TOKENS[t])).unwrap();
        no_panic("a mutated trajectory", || dqaas::trajectory::read_csv(&file));
    }

    #[test]
    fn mutated_job_configs_never_panic(at in 0usize..6000, cut in 0usize..20, t in 0usize..TOKENS.len()) {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_dqaas"))
            .args(["plan", "--json"])
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        let mutated = mutate(&text, at, cut, TOKENS[t]);
        no_panic("a mutated job config", || {
            serde_json::from_str::<Vec<dqaas::runner::job::JobConfig>>(&mutated)
        });
    }
}
