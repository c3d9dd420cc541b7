//! Provider-neutral match folders (`docs/tracking_format.md`): match 2417 exported through
//! kloppy gives the native reader's demonstrations; a 25 Hz full-pitch fixture is
//! resampled to 10 Hz with all 22 players; inconsistent exports get located errors.
//!
//! The kloppy test needs a Python with the pinned kloppy (`pip install -r
//! tools/kloppy_export/requirements.txt`; `DQAAS_PYTHON` names the interpreter, default
//! `python3`). Without one it says so and passes, unless `CI_REQUIRE_KLOPPY=1` (set by
//! `.ci/run`), which makes it fail.

use dqaas::demo::format::load;
use dqaas::tasks::football::matches::read_match;
use dqaas::tasks::football::tracking::Object;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

const FIXTURE: &str = "tests/data/tracking_fixture";

fn python() -> String {
    std::env::var("DQAAS_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Why kloppy cannot run here, if it cannot.
fn no_kloppy() -> Option<String> {
    let out = Command::new(python())
        .args(["-c", "import kloppy, zstandard; print(kloppy.__version__)"])
        .output();
    match out {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(String::from_utf8_lossy(&o.stderr).trim().to_string()),
        Err(e) => Some(format!("{}: {e}", python())),
    }
}

fn demos(dir: &Path, task: &str, out: &Path) {
    let o = super::common::bin()
        .args(["demos", "football", "--match"])
        .arg(dir)
        .args(["--task", task, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn match_2417_through_kloppy_gives_the_native_demonstrations() {
    if let Some(why) = no_kloppy() {
        assert!(
            std::env::var("CI_REQUIRE_KLOPPY").as_deref() != Ok("1"),
            "CI_REQUIRE_KLOPPY=1 but kloppy cannot run: {why}"
        );
        eprintln!(
            "skipped: no kloppy ({why}); pip install -r tools/kloppy_export/requirements.txt"
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let export = tmp.path().join("2417");
    let o = Command::new(python())
        .arg("tools/kloppy_export/export.py")
        .args(["--provider", "skillcorner"])
        .args(["--meta-data", "data/skillcorner/2417/match_data.json"])
        .args([
            "--raw-data",
            "data/skillcorner/2417/structured_data.json.zst",
        ])
        .arg("--out")
        .arg(&export)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for task in ["2vs2", "4vs8"] {
        let (a, b) = (
            tmp.path().join(format!("native_{task}.dqd")),
            tmp.path().join(format!("export_{task}.dqd")),
        );
        demos(Path::new("data/skillcorner/2417"), task, &a);
        demos(&export, task, &b);
        let (native, ours) = (load(&a).unwrap(), load(&b).unwrap());
        // Counts exact: the same sequences, the same splits, the same lengths.
        assert_eq!(native.split, ours.split, "{task}");
        assert_eq!(native.episodes.len(), ours.episodes.len(), "{task}");
        let (mut labels, mut agree, mut worst) = (0usize, 0usize, 0f64);
        for (n, e) in native.episodes.iter().zip(&ours.episodes) {
            assert_eq!(n.len, e.len, "{task}");
            for (x, y) in n.initial.iter().zip(&e.initial) {
                worst = worst.max((x - y).abs());
            }
            labels += n.actions.len();
            agree += n
                .actions
                .iter()
                .zip(&e.actions)
                .filter(|(a, b)| a == b)
                .count();
        }
        // The export rounds positions to the millimetre; initial states hold positions and
        // velocities (0.1 s differences), so up to 1 cm/s, 2e-4 in pitch units (52.5 m).
        // A label near a speed or angle threshold may flip with it.
        assert!(worst < 3e-4, "{task}: initial states differ by {worst}");
        let share = agree as f64 / labels as f64;
        assert!(share > 0.99, "{task}: {agree} of {labels} labels agree");
        eprintln!("{task}: {agree} of {labels} labels agree ({share:.4}); initial states within {worst:.1e}");
    }
}

#[test]
fn a_25_hz_full_pitch_fixture_reads_at_10_hz_with_every_player() {
    let m = read_match(Path::new(FIXTURE)).unwrap();
    // 20 s per period at 25 Hz: 0.1 s steps from 0 to 19.9 s.
    let per_period = |p| m.frames.iter().filter(|f| f.period == Some(p)).count();
    assert_eq!((per_period(1), per_period(2)), (200, 200));
    let players = |f: &dqaas::tasks::football::tracking::Frame| {
        f.detections
            .iter()
            .filter(|d| matches!(d.object, Object::Player { .. }))
            .count()
    };
    assert!(m.frames.iter().all(|f| players(f) == 22));
    // Consecutive frame numbers within a period, a gap between periods.
    for w in m.frames.windows(2) {
        if w[0].period == w[1].period {
            assert_eq!(w[1].frame, w[0].frame + 1);
            assert!((w[1].time.unwrap() - w[0].time.unwrap() - 0.1).abs() < 1e-9);
        } else {
            assert!(w[1].frame > w[0].frame + 1);
        }
    }
    // The stated directions: home attacks +x in period 1, -x in period 2.
    assert_eq!(m.info.attack.get(&1), Some(&1.0));
    assert_eq!(m.info.attack.get(&2), Some(&-1.0));
    assert!(m
        .frames
        .iter()
        .any(|f| f.team.is_some() && f.holder.is_some()));
}

/// The fixture copied to a temporary folder with `edit` applied to its frames' CSV text
/// and `meta` to its metadata.
fn broken(edit: impl Fn(String) -> String, meta: impl Fn(String) -> String) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::new();
    flate2::read::GzDecoder::new(
        std::fs::File::open(Path::new(FIXTURE).join("frames.csv.gz")).unwrap(),
    )
    .read_to_string(&mut text)
    .unwrap();
    let mut gz = flate2::write::GzEncoder::new(
        std::fs::File::create(dir.path().join("frames.csv.gz")).unwrap(),
        flate2::Compression::fast(),
    );
    gz.write_all(edit(text).as_bytes()).unwrap();
    gz.finish().unwrap();
    let m = std::fs::read_to_string(Path::new(FIXTURE).join("meta.json")).unwrap();
    std::fs::write(dir.path().join("meta.json"), meta(m)).unwrap();
    dir
}

/// Replaces the first occurrence of `field` (a whole CSV field) in data row `row`.
fn set_field(text: &str, row: usize, column: &str, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let at = lines[0].split(',').position(|h| h == column).unwrap();
    let mut fields: Vec<String> = lines[row].split(',').map(String::from).collect();
    fields[at] = value.into();
    lines[row] = fields.join(",");
    lines.join("\n") + "\n"
}

#[test]
fn inconsistent_exports_get_errors_naming_the_file_row_and_column() {
    let same = |s: String| s;
    let cases: Vec<(tempfile::TempDir, &[&str])> = vec![
        (
            broken(|t| set_field(&t, 5, "h9_x", "NaN"), same),
            &["frames.csv.gz", "record 5", "h9_x", "finite number"],
        ),
        (
            broken(|t| set_field(&t, 7, "time", "0.01"), same),
            &[
                "frames.csv.gz",
                "record 7",
                "`time`",
                "ordered by period, then time",
            ],
        ),
        (
            broken(|t| t.replacen("h9_x,h9_y", "h99_x,h99_y", 1), same),
            &["frames.csv.gz", "h99_x", "not in meta.json"],
        ),
        (
            broken(|t| set_field(&t, 3, "ball_owner_team", "7"), same),
            &["record 3", "ball_owner_team", "not one of the teams"],
        ),
        (
            broken(same, |m| m.replacen("\"+x\"", "\"up\"", 1)),
            &["meta.json", "home_attacks", "expected \"+x\" or \"-x\""],
        ),
        (
            broken(same, |m| m.replacen("\"version\": 1", "\"version\": 7", 1)),
            &["meta.json", "version 7"],
        ),
        (
            broken(|t| t[..t.len() / 2].to_string(), same),
            &["frames.csv.gz"],
        ),
    ];
    for (dir, wants) in cases {
        let err = read_match(dir.path())
            .expect_err("a broken export is refused")
            .to_string();
        for w in wants {
            assert!(err.contains(w), "{w:?} missing from: {err}");
        }
    }
    let missing = PathBuf::from("tests/data/no_such_match");
    let err = read_match(&missing).unwrap_err().to_string();
    assert!(
        err.contains("no_such_match") && err.contains("exported match folder"),
        "{err}"
    );
}
