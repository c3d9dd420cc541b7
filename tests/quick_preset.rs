//! The quick preset of the paper's chase 2vs1 spec: the same code path as the full run
//! (DQN expert, demonstrations, five methods), with a tiny budget.

use std::process::Command;

#[test]
fn quick_chase_preset_gives_a_full_table() {
    let out_dir = tempfile::tempdir().unwrap();
    let spec = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/chase_2vs1_quick.toml"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_dqaas"))
        .args(["run", spec, "--out"])
        .arg(out_dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.path().join("chase_2vs1_quick/summary.json")).unwrap(),
    )
    .unwrap();
    let rows = summary.as_array().unwrap();
    let methods: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(methods, ["DQN", "DQfD", "DQfAD", "DQAS", "DQAAS"]);
    for r in rows {
        assert_eq!(r["n"], 2, "{r}");
        let cps = r["checkpoints"].as_array().unwrap();
        assert_eq!(
            cps.iter()
                .map(|c| c["step"].as_u64().unwrap())
                .collect::<Vec<_>>(),
            [0, 5000]
        );
        for c in cps {
            for m in ["reward", "dtw", "length"] {
                let v = c[m]["mean"].as_f64().unwrap();
                assert!(v.is_finite() && v >= 0.0, "{m} = {v} in {r}");
            }
        }
    }
    let table = std::fs::read_to_string(out_dir.path().join("chase_2vs1_quick/table.md")).unwrap();
    assert!(
        table.contains("Reward (pre-trained)") && table.contains("DTW distance (5k steps)"),
        "{table}"
    );
}
