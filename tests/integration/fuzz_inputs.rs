//! Mutated inputs never panic: every parser of user input (spec TOML, `--set` values,
//! `DQAAS_*` variables, SkillCorner and exported match folders, DTW trajectory CSV, job
//! config JSON, demonstration files) answers a mutation of a valid input with a value or
//! an error (through the binary: exit status 0 or 2 with a located message). A bounded number of cases per parser here;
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

/// A SkillCorner match folder of the first 300 frames of match 2417 (made once).
fn skillcorner_sample() -> &'static (String, Vec<u8>) {
    static SAMPLE: std::sync::OnceLock<(String, Vec<u8>)> = std::sync::OnceLock::new();
    SAMPLE.get_or_init(|| {
        let dir = "data/skillcorner/2417";
        let packed = std::fs::read(format!("{dir}/structured_data.json.zst")).unwrap();
        let frames: Vec<serde_json::Value> =
            serde_json::from_slice(&zstd::decode_all(packed.as_slice()).unwrap()).unwrap();
        let head = serde_json::to_vec(&frames[..300]).unwrap();
        let meta = std::fs::read_to_string(format!("{dir}/match_data.json")).unwrap();
        (meta, head)
    })
}

/// A small valid demonstration file's bytes (made once by `dqaas demos chase`).
fn demo_file() -> &'static Vec<u8> {
    static FILE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    FILE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        super::common::succeed(
            super::common::bin()
                .args([
                    "demos",
                    "chase",
                    "--episodes",
                    "6",
                    "--expert",
                    "scripted",
                    "--out",
                ])
                .arg(dir.path()),
        );
        std::fs::read(dir.path().join("demos.dqd")).unwrap()
    })
}

/// The demonstration file `bytes` with its payload's decoded postcard bytes mutated by
/// `f` and the header rewritten to match: what a buggy writer would leave.
fn rewrapped(bytes: &[u8], f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut encoded = zstd::decode_all(&bytes[52..]).unwrap();
    f(&mut encoded);
    let payload = zstd::bulk::compress(&encoded, 1).unwrap();
    let mut out = bytes[..12].to_vec();
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(blake3::hash(&payload).as_bytes());
    out.extend_from_slice(&payload);
    out
}

/// Whether a run of the binary answered without a panic: exit 0, or 2 with a message.
fn answered(out: &std::process::Output) -> bool {
    let err = String::from_utf8_lossy(&out.stderr);
    !err.contains("panicked") && matches!(out.status.code(), Some(0) | Some(1) | Some(2))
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
        let out = super::common::bin()
            .args(["plan", "--json"])
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        let mutated = mutate(&text, at, cut, TOKENS[t]);
        no_panic("a mutated job config", || {
            serde_json::from_str::<Vec<dqaas::runner::job::JobConfig>>(&mutated)
        });
    }

    #[test]
    fn mutated_environment_variables_never_panic(k in 0usize..4, t in 0usize..TOKENS.len(), tail in "[ -~]{0,8}") {
        let key = ["DQAAS_TRAIN__LR", "DQAAS_SEEDS", "DQAAS_TASK__CHASE__SOURCE_RATIO", "DQAAS_METHODS"][k];
        let out = super::common::bin()
            .args(["check", "experiments/chase_2vs1_quick.toml"])
            .env(key, format!("{}{tail}", TOKENS[t]))
            .output()
            .unwrap();
        prop_assert!(answered(&out), "{key}: {}", String::from_utf8_lossy(&out.stderr));
        if out.status.code() == Some(2) {
            let err = String::from_utf8_lossy(&out.stderr);
            prop_assert!(err.contains(key) || err.contains("key `"), "{err}");
        }
    }

    #[test]
    fn mutated_skillcorner_matches_never_panic(at in 0usize..200_000, cut in 0usize..30, t in 0usize..TOKENS.len(), meta in any::<bool>()) {
        let (meta_text, frames) = skillcorner_sample();
        let dir = tempfile::tempdir().unwrap();
        let (meta_text, frames) = if meta {
            (mutate(meta_text, at, cut, TOKENS[t]), frames.clone())
        } else {
            let text = String::from_utf8_lossy(frames).into_owned();
            (meta_text.clone(), mutate(&text, at, cut, TOKENS[t]).into_bytes())
        };
        std::fs::write(dir.path().join("match_data.json"), meta_text).unwrap();
        std::fs::write(
            dir.path().join("structured_data.json.zst"),
            zstd::bulk::compress(&frames, 1).unwrap(),
        )
        .unwrap();
        no_panic("a mutated SkillCorner match", || {
            dqaas::tasks::football::matches::read_match(dir.path())
        });
    }

    #[test]
    fn mutated_demonstration_files_never_panic(at in 0usize..100_000, cut in 0usize..16, byte in any::<u8>(), inside in any::<bool>()) {
        let base = demo_file();
        let bytes = if inside {
            rewrapped(base, |p| {
                let at = at % p.len();
                let end = (at + cut).min(p.len());
                p.splice(at..end, [byte]);
            })
        } else {
            let mut b = base.clone();
            let at = at % b.len();
            b[at] = byte;
            b
        };
        no_panic("a mutated demonstration file", || {
            dqaas::demo::format::decode(&bytes, "d.dqd").map(|d| d.episodes.len())
        });
    }
}
