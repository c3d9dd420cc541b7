//! Football data: the SkillCorner reader on an excerpt of match 2417 and on malformed
//! variants of it, the CSV export against an independent `serde_json::Value` reading,
//! labels of synthetic motion, and the dataset end to end.

use dqaas::tasks::football::dataset::{describe, split, Provenance};
use dqaas::tasks::football::labels::{self, Pitch};
use dqaas::tasks::football::sequences::{Ending, Rules};
use dqaas::tasks::football::tracking::{read_match, TrackingError};
use dqaas::tasks::football::{demos, frames, FootballDemoConfig, Formation};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

const EXCERPT: &str = "tests/data/skillcorner_excerpt";

fn excerpt_json() -> Value {
    let raw = std::fs::read(Path::new(EXCERPT).join("structured_data.json.zst")).unwrap();
    serde_json::from_slice(&zstd::decode_all(&raw[..]).unwrap()).unwrap()
}

fn match_json() -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(Path::new(EXCERPT).join("match_data.json")).unwrap(),
    )
    .unwrap()
}

/// A match directory holding `match_data` and the tracking text `frames`, plain.
fn write_dir(match_data: &Value, frames: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("match_data.json"), match_data.to_string()).unwrap();
    std::fs::write(dir.path().join("structured_data.json"), frames).unwrap();
    dir
}

#[test]
fn excerpt_reads_compressed_and_plain_alike() {
    let m = read_match(Path::new(EXCERPT)).unwrap();
    assert_eq!(m.info.id, 2417);
    assert_eq!(m.frames.len(), 1560);
    assert_eq!(
        (m.frames[0].frame, m.frames.last().unwrap().frame),
        (40450, 42009)
    );
    assert_eq!(m.info.players.len(), 38);
    let plain = write_dir(&match_json(), &excerpt_json().to_string());
    assert_eq!(read_match(plain.path()).unwrap().frames, m.frames);
}

/// The CSV export, row by row, against a traversal of the raw JSON values.
#[test]
fn frames_csv_matches_an_independent_reading() {
    let m = read_match(Path::new(EXCERPT)).unwrap();
    let mut csv = Vec::new();
    let rows = frames::write_csv(&m, &mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    let md = match_json();
    let home = md["home_team"]["id"].as_u64().unwrap();
    let ball = md["ball"]["trackable_object"].as_u64().unwrap();
    let referee = md["referees"][0]["trackable_object"].as_u64().unwrap();
    let player = |id: u64| {
        md["players"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["trackable_object"] == id)
            .unwrap()
    };
    let mut expected = vec![frames::HEADER.to_string()];
    for f in excerpt_json().as_array().unwrap() {
        let period = f["period"]
            .as_u64()
            .map(|p| p.to_string())
            .unwrap_or_default();
        let time = f["time"].as_str().map(|t| {
            let (mm, ss) = t.split_once(':').unwrap();
            format!(
                "{:.2}",
                mm.parse::<f64>().unwrap() * 60.0 + ss.parse::<f64>().unwrap()
            )
        });
        for d in f["data"].as_array().unwrap() {
            let (object, team, id, number) = match d["trackable_object"].as_u64() {
                Some(b) if b == ball => ("ball", String::new(), String::new(), String::new()),
                Some(r) if r == referee => ("referee", String::new(), String::new(), String::new()),
                Some(id) => {
                    let p = player(id);
                    let team = if p["team_id"] == home { "home" } else { "away" };
                    (
                        "player",
                        team.to_string(),
                        id.to_string(),
                        p["number"].to_string(),
                    )
                }
                None => {
                    let team = d["group_name"].as_str().unwrap().trim_end_matches(" team");
                    ("player", team.to_string(), String::new(), String::new())
                }
            };
            let z = match (object, d.get("z").and_then(Value::as_f64)) {
                ("ball", Some(z)) => z.to_string(),
                _ => String::new(),
            };
            expected.push(format!(
                "{period},{},{},{object},{team},{id},{number},{},{},{z}",
                f["frame"],
                time.clone().unwrap_or_default(),
                d["x"].as_f64().unwrap(),
                d["y"].as_f64().unwrap()
            ));
        }
    }
    let got: Vec<&str> = csv.lines().collect();
    assert_eq!(got.len() as u64, rows + 1);
    assert!(rows > 2000, "{rows} rows");
    assert_eq!(got, expected);
}

/// The frames as text with each record's keys in the file's order (`frame` before
/// `data`), which `Value` (sorted keys) does not keep.
fn ordered(frames: &Value) -> String {
    let records: Vec<String> = frames
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let o = f.as_object().unwrap();
            let fields: Vec<String> = ["possession", "frame", "data", "period", "time"]
                .iter()
                .filter_map(|k| o.get(*k).map(|v| format!("{k:?}:{v}")))
                .collect();
            format!("{{{}}}", fields.join(","))
        })
        .collect();
    format!("[{}]", records.join(","))
}

/// Index of a record with at least three detections.
fn busy_record(frames: &Value) -> usize {
    frames
        .as_array()
        .unwrap()
        .iter()
        .position(|f| f["data"].as_array().unwrap().len() >= 3)
        .unwrap()
}

fn read_err(match_data: &Value, frames: &str) -> TrackingError {
    let dir = write_dir(match_data, frames);
    read_match(dir.path()).unwrap_err()
}

#[test]
fn malformed_tracking_files_name_file_frame_and_key() {
    let good = excerpt_json();
    let md = match_json();
    let i = busy_record(&good);
    let frame = good[i]["frame"].as_u64().unwrap();
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v = good.clone();
        f(&mut v);
        ordered(&v)
    };
    let cases: Vec<(String, &str, &str)> = vec![
        (
            edit(&|v| {
                v[i]["data"][2].as_object_mut().unwrap().remove("x");
            }),
            "data[2].x",
            "missing",
        ),
        (
            edit(&|v| v[i]["data"][2]["y"] = json!("north")),
            "data[2].y",
            "invalid type: string \"north\", expected f64",
        ),
        (
            edit(&|v| v[i]["data"][2]["trackable_object"] = json!(999999)),
            "data[2].trackable_object",
            "unknown trackable_object 999999",
        ),
        (
            edit(&|v| v[i]["possession"]["group"] = json!("both teams")),
            "possession.group",
            "expected \"home team\", \"away team\" or null",
        ),
        (
            edit(&|v| v[i]["time"] = json!("soon")),
            "time",
            "expected a clock",
        ),
        (
            edit(&|v| {
                v[i].as_object_mut().unwrap().remove("period");
            }),
            "period",
            "missing",
        ),
    ];
    for (text, key, what) in cases {
        let e = read_err(&md, &text);
        let msg = e.to_string();
        assert!(msg.contains("structured_data.json"), "{msg}");
        assert!(
            msg.contains(&format!("frame {frame} (record {i})")),
            "{msg}"
        );
        assert!(msg.contains(&format!("key `{key}`")), "{msg}");
        assert!(msg.contains(what), "{msg}");
    }
    // Frames out of order.
    let swapped = edit(&|v| v.as_array_mut().unwrap().swap(i, i + 1));
    let msg = read_err(&md, &swapped).to_string();
    assert!(
        msg.contains(&format!("frame {frame} (record {})", i + 1)),
        "{msg}"
    );
    assert!(
        msg.contains("key `frame`") && msg.contains("increasing order"),
        "{msg}"
    );
    // Truncated: every cut is an error naming the file and the record, never a panic.
    let text = ordered(&good);
    for cut in (1..text.len()).step_by(text.len() / 40) {
        let e = read_err(&md, &text[..cut]);
        assert!(
            e.file.ends_with("structured_data.json") && e.record.is_some(),
            "{e}"
        );
        assert!(e.to_string().contains("EOF"), "{e}");
    }
    let e = read_err(&md, "{\"frames\": []}");
    assert!(e.to_string().contains("an array of frame records"), "{e}");
    let e = read_err(&md, &format!("{text} []"));
    assert!(e.to_string().contains("trailing"), "{e}");
}

#[test]
fn malformed_match_files_name_the_key() {
    let frames = excerpt_json().to_string();
    let mut md = match_json();
    md["players"][3].as_object_mut().unwrap().remove("team_id");
    let msg = read_err(&md, &frames).to_string();
    assert!(
        msg.contains("match_data.json") && msg.contains("key `players[3].team_id`: missing"),
        "{msg}"
    );
    let mut md = match_json();
    md["pitch_length"] = json!("105 m");
    let msg = read_err(&md, &frames).to_string();
    assert!(
        msg.contains("key `pitch_length`: expected a positive number, found string \"105 m\""),
        "{msg}"
    );
    let dir = tempfile::tempdir().unwrap();
    let msg = read_match(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("match_data.json: not found"), "{msg}");
}

#[test]
fn movement_labels_turn_counter_clockwise_from_the_goal() {
    let pitch = Pitch::new(105.0, 68.0);
    let p = [0.2, 0.0];
    for k in 0..8u8 {
        let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
        // 3 m/s in direction k (in metres, converted to normalised units).
        let q = [
            p[0] + 0.3 * a.cos() / pitch.metres_x,
            p[1] + 0.3 * a.sin() / pitch.metres_y,
        ];
        // In normalised units the diagonal bends (x and y scale differently); label the
        // normalised direction the environment moves along.
        let qn = [p[0] + 0.01 * a.cos(), p[1] + 0.01 * a.sin()];
        assert_eq!(
            labels::movement(p, qn, labels::goal_of(true), &pitch, 0.1, 1.0),
            k
        );
        // Defenders: their action 0 points to the goal at -x.
        let back = (k + 4) % 8;
        assert_eq!(
            labels::movement(p, qn, labels::goal_of(false), &pitch, 0.1, 1.0),
            back
        );
        if k % 2 == 0 {
            assert_eq!(
                labels::movement(p, q, labels::goal_of(true), &pitch, 0.1, 1.0),
                k
            );
        }
    }
    let slow = [p[0] + 0.05 / pitch.metres_x, p[1]];
    assert_eq!(
        labels::movement(p, slow, [1.0, 0.0], &pitch, 0.1, 1.0),
        labels::IDLE
    );
    let flight = |max_z, off_pitch, length_m| labels::Flight {
        max_z,
        off_pitch,
        length_m,
    };
    assert_eq!(
        labels::pass(&flight(Some(0.3), false, 40.0), 1.5, 30.0),
        labels::SHORT_PASS
    );
    assert_eq!(
        labels::pass(&flight(Some(2.0), false, 10.0), 1.5, 30.0),
        labels::HIGH_PASS
    );
    assert_eq!(
        labels::pass(&flight(None, false, 35.0), 1.5, 30.0),
        labels::HIGH_PASS
    );
    assert_eq!(
        labels::pass(&flight(None, true, 10.0), 1.5, 30.0),
        labels::HIGH_PASS
    );
    assert_eq!(
        labels::pass(&flight(None, false, 10.0), 1.5, 30.0),
        labels::SHORT_PASS
    );
}

/// A synthetic match: home (attacking +x in period 1) passes from player 2 to player 3,
/// who shoots into the goal; `pass_z` is the ball's height during the pass.
fn synthetic(pass_z: f64) -> tempfile::TempDir {
    let player = |id: u32, team: u32, role: &str| json!({"trackable_object": id, "team_id": team, "number": id, "player_role": {"acronym": role}, "first_name": "P", "last_name": id.to_string()});
    let md = json!({
        "id": 1, "date_time": "2020-01-01", "pitch_length": 105, "pitch_width": 68,
        "home_team": {"id": 1, "name": "Home"}, "away_team": {"id": 2, "name": "Away"},
        "ball": {"trackable_object": 100}, "referees": [],
        "players": [player(1, 1, "GK"), player(2, 1, "CM"), player(3, 1, "CF"), player(11, 2, "GK"), player(12, 2, "CB"), player(13, 2, "CB")],
    });
    let mut frames = Vec::new();
    for k in 0..40u32 {
        let t = f64::from(k) * 0.1;
        let passer = [20.0 - 3.0 * t, 0.0];
        let receiver = [30.0, 2.0 * t];
        let (ball, z, holder) = match k {
            0..=4 => (passer, 0.1, Some(2)),
            5..=9 => {
                let (a, b) = ([18.8, 0.0], [30.0, 2.0]);
                let w = f64::from(k - 4) / 6.0;
                (
                    [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])],
                    pass_z,
                    None,
                )
            }
            10..=14 => (receiver, 0.1, Some(3)),
            _ => {
                let d = 2.5 * f64::from(k - 14);
                ([30.0 + d, 2.8 * (1.0 - d / 22.5)], 0.5, None)
            }
        };
        let stopped = k >= 25;
        let mut data = vec![
            json!({"trackable_object": 1, "track_id": 1, "x": -50.0, "y": 0.0}),
            json!({"trackable_object": 2, "track_id": 2, "x": passer[0], "y": passer[1]}),
            json!({"trackable_object": 3, "track_id": 3, "x": receiver[0], "y": receiver[1]}),
            json!({"trackable_object": 11, "track_id": 11, "x": 51.0, "y": 0.0}),
            json!({"trackable_object": 12, "track_id": 12, "x": 40.0 - 2.0 * t, "y": -3.0}),
            json!({"trackable_object": 13, "track_id": 13, "x": 45.0, "y": -5.0}),
        ];
        if ball[0] <= 54.0 {
            data.push(
                json!({"trackable_object": 100, "track_id": 0, "x": ball[0], "y": ball[1], "z": z}),
            );
        }
        frames.push(json!({
            "frame": k, "period": 1, "time": format!("0:{:05.2}", t),
            "possession": {"trackable_object": holder, "group": if stopped { Value::Null } else { json!("home team") }},
            "data": data,
        }));
    }
    write_dir(&md, &Value::Array(frames).to_string())
}

fn config(dir: &Path, task: Formation) -> FootballDemoConfig {
    FootballDemoConfig {
        matches: vec![dir.to_path_buf()],
        task,
        seed: 0,
        rules: Rules::default(),
    }
}

#[test]
fn synthetic_pass_and_goal_get_known_labels_and_rewards() {
    for (z, pass) in [(0.2, labels::SHORT_PASS), (3.0, labels::HIGH_PASS)] {
        let dir = synthetic(z);
        let data = demos(&config(dir.path(), Formation::TwoVsTwo)).unwrap();
        assert_eq!(data.episodes.len(), 1);
        let e = &data.episodes[0];
        let prov = Provenance::of(&data).unwrap().unwrap();
        let rec = &prov.sequences[0];
        assert_eq!((rec.start_frame, rec.end_frame), (4, 15));
        assert_eq!(rec.ending, Ending::Goal);
        assert!(rec.target && e.terminal);
        assert_eq!(prov.goals.len(), 1);
        let ids: Vec<u32> = rec.players.iter().map(|p| p.id).collect();
        assert_eq!(ids, [2, 3, 12, 13]);
        assert_eq!(e.len, 11);
        let n = 4;
        for t in 0..e.len {
            let a = &e.actions[t * n..(t + 1) * n];
            let passer = if t == 0 { pass } else { 4 };
            let receiver = if t == e.len - 1 { labels::SHOT } else { 2 };
            assert_eq!(a, [passer, receiver, 0, labels::IDLE], "step {t}");
        }
        let last = &e.rewards[(e.len - 1) * n..];
        assert_eq!(last, [11.0, 11.0, -10.0, -10.0]);
        assert!(e.rewards[..(e.len - 1) * n].iter().all(|&r| r == 0.0));
        // Normalised, attacking +x: the passer starts at 18.8 m / 52.5.
        assert!(
            (e.positions[0] - 18.8 / 52.5).abs() < 1e-6,
            "{}",
            e.positions[0]
        );
        assert_eq!(e.initial.len(), 2 + 4 * n + 4 + 1);
        assert_eq!(
            (e.initial[0], e.initial[1], *e.initial.last().unwrap()),
            (2.0, 2.0, 0.0)
        );
        assert_eq!(e.objects.len(), (e.len + 1) * 2);
        assert_eq!(
            e.observations.len(),
            (e.len + 1) * n * data.meta.spec.obs_dim
        );
        let text = describe(&data).unwrap();
        assert!(
            text.contains("goals found: 1") && text.contains("ball in the goal"),
            "{text}"
        );
    }
}

#[test]
fn excerpt_dataset_is_deterministic_and_finds_the_goal() {
    let cfg = config(Path::new(EXCERPT), Formation::TwoVsTwo);
    let a = demos(&cfg).unwrap();
    let b = demos(&cfg).unwrap();
    assert_eq!(
        postcard::to_stdvec(&a).unwrap(),
        postcard::to_stdvec(&b).unwrap()
    );
    let prov = Provenance::of(&a).unwrap().unwrap();
    assert_eq!(prov.goals.len(), 1, "{:?}", prov.goals);
    let g = &prov.goals[0];
    assert!(
        g.by_restart && g.shot_seen && g.clock.starts_with("46:07"),
        "{g:?}"
    );
    assert_eq!(a.episodes.len(), 1);
    assert!(prov.sequences[0].target);
    let four = demos(&FootballDemoConfig {
        task: Formation::FourVsEight,
        ..cfg
    })
    .unwrap();
    assert_eq!(four.meta.spec.n_agents, 12);
}

#[test]
fn split_is_seeded_and_keeps_targets_apart() {
    let dir = synthetic(0.2);
    let data = demos(&config(dir.path(), Formation::TwoVsTwo)).unwrap();
    let rec = Provenance::of(&data).unwrap().unwrap().sequences[0].clone();
    let records: Vec<_> = (0..121)
        .map(|i| {
            let mut r = rec.clone();
            r.target = i % 6 == 0;
            r
        })
        .collect();
    let s = split(&records, 3);
    assert_eq!(s, split(&records, 3));
    assert_ne!(s, split(&records, 4));
    assert_eq!(
        (
            s.pretrain_train.len(),
            s.pretrain_valid.len(),
            s.pretrain_test.len()
        ),
        (80, 10, 10)
    );
    assert_eq!((s.target_train.len(), s.target_test.len()), (16, 5));
    assert!(s
        .target_train
        .iter()
        .chain(&s.target_test)
        .all(|&i| records[i].target));
    let mut all: Vec<usize> = [
        s.pretrain_train,
        s.pretrain_valid,
        s.pretrain_test,
        s.target_train,
        s.target_test,
    ]
    .concat();
    all.sort();
    assert_eq!(all, (0..121).collect::<Vec<_>>());
}

#[test]
fn cli_frames_and_demos_info() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("f.csv");
    let run = |args: &[&str], extra: &[PathBuf]| {
        super::common::bin()
            .args(args)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(
        &["football", "frames", EXCERPT, "--out"],
        std::slice::from_ref(&csv),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::read_to_string(&csv)
        .unwrap()
        .starts_with(frames::HEADER));
    let dqd = dir.path().join("x.dqd");
    let out = run(
        &[
            "demos", "football", "--task", "2vs2", "--match", EXCERPT, "--out",
        ],
        std::slice::from_ref(&dqd),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(&["demos", "info"], &[dqd]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("1 target") && text.contains("goals found: 1"),
        "{text}"
    );
    let out = run(&["football", "frames", "no/such/dir"], &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no/such/dir: not a directory") && err.contains("exported match folder"),
        "{err}"
    );
}
