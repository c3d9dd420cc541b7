//! The quick presets of the paper's specs (chase 2vs1, football 2vs2 and 4vs8): the same
//! code paths as the full runs (experts or fixed defenders, demonstrations, five methods),
//! with tiny budgets.

#[test]
fn quick_chase_preset_gives_a_full_table() {
    let out_dir = tempfile::tempdir().unwrap();
    let spec = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/chase_2vs1_quick.toml"
    );
    super::common::succeed(
        super::common::bin()
            .args(["run", spec, "--out"])
            .arg(out_dir.path()),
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
    // The caption says what the numbers are.
    assert!(
        table.contains(
            "Reward: the capture rate of the greedy learners on 2 held-out initial states"
        ) && table.contains("(lower is closer)")
            && table.contains("Mean ± standard error over the n seeds"),
        "{table}"
    );
}

/// The football quick presets: real tracking data into demonstrations, the defenders
/// trained with DQAAS and fixed, then five methods for the attackers (ten in 4vs8: both
/// families, every number finite).
#[test]
fn quick_football_presets_give_full_tables() {
    let out_dir = tempfile::tempdir().unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    // Held-out states, each also mirrored: 2vs2 2 target test and 12 pre-training test
    // states, 4vs8 1 and 4.
    for (name, episodes) in [("football_2vs2_quick", 28), ("football_4vs8_quick", 10)] {
        let spec = format!("{root}/experiments/{name}.toml");
        let out = super::common::bin()
            .current_dir(root)
            .args(["run", &spec, "--out"])
            .arg(out_dir.path())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{name}: {stderr}");
        assert!(
            stderr.contains("training the football defenders"),
            "{stderr}"
        );
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out_dir.path().join(name).join("summary.json")).unwrap(),
        )
        .unwrap();
        let rows = summary.as_array().unwrap();
        let methods: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
        let dq = ["DQN", "DQfD", "DQfAD", "DQAS", "DQAAS"];
        let cds = ["CDS", "CDS+fD", "CDS+fAD", "CDS+AS", "CDS+AAS"];
        // 4vs8 runs both families: the CDS path through pre-training and target training.
        let want: Vec<&str> = match name {
            "football_4vs8_quick" => dq.iter().chain(&cds).copied().collect(),
            _ => dq.to_vec(),
        };
        assert_eq!(methods, want, "{name}");
        for r in rows {
            assert_eq!(r["n"], 2, "{r}");
            for c in r["checkpoints"].as_array().unwrap() {
                // Rewards are mean attacker returns: goals +10 (+1 for the shot), -1 for a
                // lost ball, so they lie in [-1, 11].
                let reward = c["reward"]["mean"].as_f64().unwrap();
                assert!((-1.0..=11.0).contains(&reward), "{name}: reward {reward}");
                let dtw = c["dtw"]["mean"].as_f64().unwrap();
                assert!(dtw.is_finite() && dtw > 0.0, "{name}: dtw {dtw}");
            }
        }
        // The figures: every text box inside the canvas, none over another.
        super::common::succeed(
            super::common::bin()
                .current_dir(root)
                .arg("plot")
                .arg(out_dir.path().join(name)),
        );
        for figure in ["trajectories.svg", "curves.svg"] {
            let svg =
                std::fs::read_to_string(out_dir.path().join(name).join("figures").join(figure))
                    .unwrap();
            text_boxes_fit(&svg, &format!("{name} {figure}"));
        }
        let job = std::fs::read_dir(out_dir.path().join(name).join("jobs"))
            .unwrap()
            .next()
            .unwrap()
            .unwrap();
        let job: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(job.path()).unwrap()).unwrap();
        assert_eq!(job["checkpoints"][0]["episodes"], episodes, "{name}");
    }
    let cache = std::fs::read_dir(out_dir.path().join("cache/demos")).unwrap();
    let defenders = cache
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(".defenders-"))
        .count();
    assert_eq!(defenders, 2, "one set of fixed defenders per task");
}

/// A text's box `(x0, y0, x1, y1)` and the text.
type TextBox = (f64, f64, f64, f64, String);

/// The text elements of a plotters SVG as boxes, the width estimated at 0.6 em per
/// character (DejaVu Sans averages 0.55), and the canvas width.
fn text_boxes(svg: &str) -> (Vec<TextBox>, f64) {
    let attr = |tag: &str, name: &str| -> Option<String> {
        let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(tag[at..at + tag[at..].find('"')?].to_string())
    };
    let width: f64 = attr(&svg[svg.find("<svg").unwrap()..], "width")
        .unwrap()
        .parse()
        .unwrap();
    let mut boxes = Vec::new();
    for piece in svg.split("<text").skip(1) {
        let (tag, rest) = piece.split_once('>').unwrap();
        let text = rest.split("</text>").next().unwrap().trim().to_string();
        let num = |n: &str| {
            attr(tag, n)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        let (x, y, size) = (num("x"), num("y"), num("font-size"));
        let w = 0.6 * size * text.chars().count() as f64;
        let x0 = match attr(tag, "text-anchor").as_deref() {
            Some("middle") => x - w / 2.0,
            Some("end") => x - w,
            _ => x,
        };
        if attr(tag, "transform").is_none() && !text.is_empty() {
            boxes.push((x0, y, x0 + w, y + size, text));
        }
    }
    (boxes, width)
}

/// Every text box of `svg` lies inside the canvas and overlaps no other.
fn text_boxes_fit(svg: &str, what: &str) {
    let (boxes, width) = text_boxes(svg);
    assert!(boxes.len() > 10, "{what}: {} texts", boxes.len());
    for (i, a) in boxes.iter().enumerate() {
        assert!(
            a.0 >= 0.0 && a.2 <= width,
            "{what}: {:?} leaves the canvas ({width})",
            a.4
        );
        for b in &boxes[i + 1..] {
            let apart = a.2 <= b.0 || b.2 <= a.0 || a.3 <= b.1 || b.3 <= a.1;
            assert!(apart, "{what}: {:?} overlaps {:?}", a.4, b.4);
        }
    }
}
