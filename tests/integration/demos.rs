//! Chase demonstrations: recorded by the CLI, loaded by the library, replayable, and
//! protected against corruption.

use dqaas::demo::format::{self, FormatError};
use dqaas::env::MultiAgentEnv;
use dqaas::tasks::chase::env::{Chase, ChaseConfig};

fn record(dir: &std::path::Path, episodes: &str, seed: &str) -> std::path::PathBuf {
    super::common::succeed(
        super::common::bin()
            .args([
                "demos",
                "chase",
                "--episodes",
                episodes,
                "--seed",
                seed,
                "--out",
            ])
            .arg(dir),
    );
    dir.join("demos.dqd")
}

#[test]
fn recorded_dataset_loads_splits_and_replays_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "500", "3");
    let data = format::load(&path).unwrap();
    assert_eq!(data.episodes.len(), 500);
    let s = &data.split;
    assert_eq!(
        [
            s.pretrain_train.len(),
            s.pretrain_valid.len(),
            s.pretrain_test.len()
        ],
        [400, 50, 50]
    );
    assert_eq!([s.target_train.len(), s.target_test.len()], [50, 10]);
    // Target states come from outside pre-training and do not overlap.
    for i in s.target_train.iter().chain(&s.target_test) {
        assert!(*i >= 400);
        assert!(!(s.target_train.contains(i) && s.target_test.contains(i)));
    }
    let cfg: ChaseConfig = serde_json::from_str(&data.meta.env).unwrap();
    assert_eq!(cfg.ratio, 1.2);
    // Replaying the recorded actions from the initial state reproduces the episode.
    let spec = data.meta.spec;
    let mut env = Chase::new(cfg);
    let mut rewards = vec![0.0f32; 3];
    let mut pos = vec![0.0f64; 6];
    for ep in data.episodes.iter().take(50) {
        env.reset(&ep.initial);
        for t in 0..ep.len {
            let a: Vec<usize> = ep.actions[t * 3..t * 3 + 3]
                .iter()
                .map(|&a| a as usize)
                .collect();
            let status = env.step(&a, &mut rewards);
            assert_eq!(status.is_done(), t + 1 == ep.len);
            assert_eq!(&rewards[..], &ep.rewards[t * 3..t * 3 + 3]);
            env.positions(&mut pos);
            let rec = &ep.positions[(t + 1) * 6..(t + 2) * 6];
            for (p, r) in pos.iter().zip(rec) {
                assert_eq!(*p as f32, *r);
            }
        }
        assert_eq!(ep.observations.len(), (ep.len + 1) * 3 * spec.obs_dim);
    }
    // The scripted predators capture the prey in most episodes.
    assert!(data.success_rate(&[0, 1]) > 0.8);
}

#[test]
fn same_seed_same_bytes_other_seed_other_data() {
    let (d1, d2, d3) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let a = std::fs::read(record(d1.path(), "60", "9")).unwrap();
    let b = std::fs::read(record(d2.path(), "60", "9")).unwrap();
    let c = std::fs::read(record(d3.path(), "60", "10")).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn corrupt_truncated_foreign_and_future_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "60", "1");
    let bytes = std::fs::read(&path).unwrap();
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0xff;
    assert!(matches!(
        format::decode(&flipped, "x.dqd"),
        Err(FormatError::Corrupt { .. })
    ));
    assert!(matches!(
        format::decode(&bytes[..bytes.len() - 10], "x.dqd"),
        Err(FormatError::Corrupt { .. })
    ));
    assert!(matches!(
        format::decode(b"hello world", "x.dqd"),
        Err(FormatError::Magic { .. })
    ));
    let mut future = bytes.clone();
    future[8] = 99;
    let err = format::decode(&future, "x.dqd").unwrap_err();
    assert!(matches!(err, FormatError::Version { found: 99, .. }));
    assert!(
        err.to_string()
            .contains("x.dqd: demonstration format version 99"),
        "{err}"
    );
}

#[test]
fn impossible_split_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = super::common::bin()
        .args(["demos", "chase", "--episodes", "3", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--episodes 3"));
}
