//! The chase expert's long training: snapshots that resume to the very same networks, the
//! learning curve, and the key the runner finds a committed expert by.

use dqaas::tasks::chase::env::{ChaseConfig, Observation};
use dqaas::tasks::chase::learned::LearnedChase;
use dqaas::tasks::chase::training::{expert_key, train_chase_expert, ExpertOutput};

/// Q-values of `expert` on a fixed set of inputs: equal networks give equal values.
fn fingerprint(expert: &LearnedChase) -> Vec<f32> {
    let nets = expert.networks();
    let d = nets.input_dim();
    let inputs: Vec<f32> = (0..nets.agents() * 5 * d)
        .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
        .collect();
    nets.q_values(&inputs)
}

#[test]
fn an_interrupted_expert_training_resumes_to_the_same_networks() {
    let cfg = ChaseConfig::default();
    let steps = 6000;
    let (straight, _) = train_chase_expert(cfg, steps, 3, None, &mut |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = ExpertOutput {
        dir: dir.path().to_path_buf(),
        log_every: 800,
        snapshot_every: 1600,
    };
    let (logged, report) = train_chase_expert(cfg, steps, 3, Some(&out), &mut |_| {}).unwrap();
    assert_eq!(
        fingerprint(&logged),
        fingerprint(&straight),
        "logging and snapshots change no number"
    );
    let steps_logged: Vec<usize> = report.curve.iter().map(|p| p.step).collect();
    assert_eq!(
        steps_logged,
        [800, 1600, 2400, 3200, 4000, 4800, 5600, 6000]
    );
    for p in &report.curve {
        assert!(
            p.episodes > 0 && (0.0..=1.0).contains(&p.capture_rate),
            "{p:?}"
        );
        assert!(p.mean_length >= 1.0 && p.prey_return <= 0.0, "{p:?}");
    }
    let csv = std::fs::read_to_string(dir.path().join("curve.csv")).unwrap();
    assert!(csv.starts_with("step,episodes,capture_rate,mean_length,predator_return,prey_return"));
    assert_eq!(csv.lines().count(), 1 + 8);
    assert!(dir.path().join("curve.png").metadata().unwrap().len() > 1000);

    // As if the process had died after the last snapshot (step 4800, episodes in
    // progress): the rerun resumes there and ends with the same networks and curve.
    let mut heard = Vec::new();
    let (resumed, again) = train_chase_expert(cfg, steps, 3, Some(&out), &mut |n| {
        heard.push(n.to_string())
    })
    .unwrap();
    assert_eq!(again.resumed_from, 4800, "{heard:?}");
    assert!(heard
        .iter()
        .any(|n| n.contains("resuming from the snapshot at step 4800")));
    assert_eq!(fingerprint(&resumed), fingerprint(&straight));
    // The same networks give the same file, byte for byte (parameter ids are numbered).
    let (a, b) = (dir.path().join("a.bpk"), dir.path().join("b.bpk"));
    straight.save_file(&a).unwrap();
    resumed.save_file(&b).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(again.curve, report.curve);
    assert_eq!(again.eval, report.eval);
    let snapshots: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("snapshot-"))
        .collect();
    assert_eq!(snapshots, ["snapshot-4800"], "older snapshots are removed");
}

#[test]
fn the_expert_key_follows_every_setting() {
    let base = ChaseConfig::default();
    let k = expert_key(&base, 1000, 0);
    assert_eq!(k, expert_key(&base, 1000, 0));
    assert_eq!(k.len(), 16);
    let reference = ChaseConfig {
        observation: Observation::Reference,
        ..base
    };
    for other in [
        expert_key(&base, 1001, 0),
        expert_key(&base, 1000, 1),
        expert_key(&ChaseConfig::with_ratio(1.1), 1000, 0),
        expert_key(&reference, 1000, 0),
    ] {
        assert_ne!(k, other);
    }
}

#[test]
fn an_installed_expert_is_used_for_matching_settings_and_described_by_demos_info() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_dqaas");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(bin)
            .args(args)
            .env("DQAAS_DATA", dir.path().join("data"))
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let (trained, _) = run(&[
        "expert",
        "chase",
        "--steps",
        "1600",
        "--out",
        "exp",
        "--log-every",
        "800",
        "--snapshot-every",
        "800",
    ]);
    assert!(trained.contains("installed"), "{trained}");
    assert!(dir.path().join("exp/curve.png").exists());
    let (_, heard) = run(&[
        "demos",
        "chase",
        "--expert",
        "dqn",
        "--expert-steps",
        "1600",
        "--episodes",
        "20",
        "--out",
        "demos",
    ]);
    assert!(heard.contains("using the committed DQN expert"), "{heard}");
    let (info, _) = run(&["demos", "info", "demos/demos.dqd"]);
    assert!(
        info.contains("capture rate") && info.contains("mean length"),
        "{info}"
    );
    assert!(
        info.contains("DQN expert") && info.contains("1600 training steps"),
        "{info}"
    );
    // Another budget is another expert: trained, not looked up.
    let (_, heard) = run(&[
        "demos",
        "chase",
        "--expert",
        "dqn",
        "--expert-steps",
        "800",
        "--episodes",
        "20",
        "--out",
        "other",
    ]);
    assert!(heard.contains("no committed DQN expert"), "{heard}");
}
