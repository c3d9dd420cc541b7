//! `dqaas dtw` end to end: the binary on CSV files, good and bad.

use std::process::Output;

use super::common::{stderr, write_file as write};

fn dqaas(args: &[&str]) -> Output {
    super::common::bin()
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn json_output_matches_the_library_on_a_shared_vector() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/dtw.json"))
        .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let case = &v["cases"][4]; // has a window
    let dir = tempfile::tempdir().unwrap();
    let to_csv = |rows: &serde_json::Value| {
        let mut s = String::new();
        let dims = rows[0].as_array().unwrap().len();
        let header: Vec<String> = (0..dims).map(|k| format!("x{k}")).collect();
        s.push_str(&header.join(","));
        s.push('\n');
        for r in rows.as_array().unwrap() {
            let cells: Vec<String> = r
                .as_array()
                .unwrap()
                .iter()
                .map(|x| format!("{}", x.as_f64().unwrap()))
                .collect();
            s.push_str(&cells.join(","));
            s.push('\n');
        }
        s
    };
    let a = write(dir.path(), "a.csv", &to_csv(&case["a"]));
    let b = write(dir.path(), "b.csv", &to_csv(&case["b"]));
    let w = case["window"].as_u64().unwrap().to_string();
    let out = dqaas(&[
        "dtw",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--window",
        &w,
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys: Vec<&String> = got.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["alignment", "distance"]);
    let d = got["distance"].as_f64().unwrap();
    let want = case["distance"].as_f64().unwrap();
    assert!((d - want).abs() <= 1e-9 * want, "{d} vs {want}");
    assert_eq!(got["alignment"], case["alignment"]);
}

#[test]
fn plain_output_shows_distance_and_alignment() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.csv", "0\n1\n2\n");
    let b = write(dir.path(), "b.csv", "0\n0\n1\n2\n");
    let out = dqaas(&["dtw", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("distance: 0\n"), "{text}");
    assert!(text.trim_end().ends_with("0 2 3"), "{text}");
}

#[test]
fn bad_files_exit_2_naming_file_line_and_problem() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(dir.path(), "good.csv", "1,2\n3,4\n");
    let cases = [
        (
            "ragged.csv",
            "1,2\n3,4,5\n",
            "ragged.csv:2: 3 columns, but line 1 has 2",
        ),
        (
            "text.csv",
            "x,y\n1,2\n3,abc\n",
            "text.csv:3: column 2: expected a finite number, found \"abc\"",
        ),
        ("empty.csv", "", "empty.csv: no data rows"),
        (
            "nan.csv",
            "1,nan\n",
            "nan.csv:1: column 2: expected a finite number",
        ),
        ("three.csv", "1,2,3\n", "has 2 columns but"),
    ];
    for (name, text, needle) in cases {
        let bad = write(dir.path(), name, text);
        let out = dqaas(&["dtw", good.to_str().unwrap(), bad.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "{name}: {}", stderr(&out));
        let msg = stderr(&out);
        assert!(msg.contains(needle), "{name}: {msg}");
        assert!(!msg.contains("panicked"), "{name}: {msg}");
    }
    let missing = dir.path().join("missing.csv");
    let out = dqaas(&["dtw", missing.to_str().unwrap(), good.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("missing.csv: cannot read the file"),
        "{}",
        stderr(&out)
    );
}
