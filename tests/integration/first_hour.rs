//! A newcomer's first hour through the binary: every bad input is reported with its source
//! and without internals, accepted-but-wrong specs are refused or warned about, output to
//! a closed pipe does not panic, long steps and Ctrl-C explain themselves, ad-hoc results
//! stay out of git.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};

use super::common::{command, dqaas, stderr, write_file as spec};

const PLAIN: &str = "name = \"plain\"\nseeds = 2\n\n[train]\nlr = 0.1\n";

/// Words of Rust, serde, toml or figment that must never reach the user.
const INTERNALS: [&str; 12] = [
    "toml::",
    "alloc::",
    "untagged enum",
    "figment",
    "Serialized",
    "(from ",
    "struct ",
    "f64",
    "usize",
    "u64",
    "panicked",
    "variant identifier",
];

/// A bad input: its arguments, its environment, and what stderr must say.
type Case<'a> = (Vec<&'a str>, Vec<(&'a str, &'a str)>, Vec<&'a str>);

#[test]
fn every_bad_input_names_its_source_without_internals() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "plain.toml", PLAIN);
    spec(
        dir.path(),
        "swept.toml",
        "name = \"swept\"\nmethods = [\"DQfD\"]\n\n[sweep]\n\"loss.sup\" = [1.0, \"fast\"]\n",
    );
    spec(
        dir.path(),
        "over.toml",
        "name = \"over\"\nmethods = [\"DQfD\"]\n\n[overrides.DQfD]\ntrain.lr = \"fast\"\n",
    );
    spec(
        dir.path(),
        "kinds.toml",
        "name = \"kinds\"\nmethods = \"DQN\"\n",
    );
    let cases: Vec<Case> = vec![
        (
            vec!["check", "plain.toml", "--set", "train.lr=fast"],
            vec![],
            vec![
                "--set train.lr=fast: key `train.lr`: expected a number, found the string \"fast\"",
                "in spec plain.toml",
            ],
        ),
        (
            vec!["check", "plain.toml"],
            vec![("DQAAS_TRAIN__LR", "fast")],
            vec![
                "environment variable DQAAS_TRAIN__LR: key `train.lr`: expected a number",
                "in spec plain.toml",
            ],
        ),
        (
            vec!["check", "swept.toml"],
            vec![],
            vec!["swept.toml:5:1: [sweep] entry `loss.sup`, value \"fast\": key `loss.sup`: expected a number"],
        ),
        (
            vec!["check", "over.toml"],
            vec![],
            vec!["over.toml:5:1: [overrides.DQfD]: key `train.lr`: expected a number"],
        ),
        (
            vec!["check", "plain.toml", "--set", "seeds=-2"],
            vec![],
            vec!["--set seeds=-2: key `seeds`: expected a seed count", "found -2"],
        ),
        (
            vec!["check", "plain.toml", "--set", "train.lrr=1"],
            vec![],
            vec!["--set train.lrr=1: key `train.lrr`: unknown key", "did you mean `lr`?"],
        ),
        (
            vec!["check", "kinds.toml"],
            vec![],
            vec!["kinds.toml:2:1: key `methods`: expected a list, found the string \"DQN\""],
        ),
        // Two specs: the error of the second says it is the second's.
        (
            vec!["plan", "kinds.toml", "plain.toml", "--set", "methods=[\"DQN\"]", "--set", "train.lr=x"],
            vec![],
            vec!["--set train.lr=x", "in spec kinds.toml"],
        ),
    ];
    for (args, env, expected) in cases {
        let out = dqaas(dir.path(), &args, &env);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        for e in expected {
            assert!(
                err.contains(e),
                "{args:?} {env:?}: expected {e:?} in:\n{err}"
            );
        }
        for word in INTERNALS {
            assert!(!err.contains(word), "{args:?}: {word:?} leaked:\n{err}");
        }
    }
}

#[test]
fn specs_that_would_run_the_wrong_jobs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "plain.toml", PLAIN);
    spec(
        dir.path(),
        "quoted.toml",
        "name = \"q\"\n\n[sweep]\n\"loss.sup\" = [0.0, 1.0]\n",
    );
    spec(
        dir.path(),
        "both.toml",
        "name = \"b\"\n\n[sweep]\n\"loss.sup\" = [0.0, 1.0]\n\n[sweep.loss]\nsup = [2.0]\n",
    );
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        (
            "quoted.toml",
            vec!["--set", "sweep.loss.sup=[5.0]"],
            "the sweep key `loss.sup` is given twice",
        ),
        (
            "both.toml",
            vec![],
            "the sweep key `loss.sup` is given twice",
        ),
        (
            "plain.toml",
            vec!["--set", "name=.."],
            "key `name`: expected a plain experiment name",
        ),
        (
            "plain.toml",
            vec!["--set", "name=/tmp/x"],
            "expected a plain experiment name",
        ),
        (
            "plain.toml",
            vec!["--set", "name=a/b"],
            "expected a plain experiment name",
        ),
        (
            "plain.toml",
            vec!["--set", "name=cache"],
            "expected a plain experiment name",
        ),
        (
            "plain.toml",
            vec!["--set", "seeds=[0, 0]"],
            "seed index 0 is listed twice",
        ),
    ];
    for (file, sets, expected) in cases {
        let mut args = vec!["plan", file];
        args.extend(sets);
        let out = dqaas(dir.path(), &args, &[]);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(
            stderr(&out).contains(expected),
            "{args:?}: {}",
            stderr(&out)
        );
    }
}

#[test]
fn ignored_and_shadowed_inputs_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "w.toml",
        "name = \"w\"\nmethods = [\"DQfD\"]\n\n[sweep]\n\"loss.sup\" = [1.0]\n\n\
         [overrides.DQN]\nloss.sup = 2.0\n\n[overrides.DQfD]\ntrain.lr = 0.1\n",
    );
    let out = dqaas(
        dir.path(),
        &[
            "plan",
            "w.toml",
            "--set",
            "loss.sup=3",
            "--set",
            "train.lr=0.2",
        ],
        &[("DQAAS_JOBS", "4"), ("DQAAS_SIMD", "scalar")],
    );
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    // dqaas's own variables (the kernels' level here) are not spec keys, and no typo.
    assert!(!err.contains("DQAAS_SIMD"), "{err}");
    for expected in [
        "warning: ignoring the environment variable DQAAS_JOBS: not a spec key",
        "warning: [overrides.DQN] is ignored: DQN is not in `methods` (DQfD)",
        "warning: --set loss.sup=3 has no effect: the [sweep] entry `loss.sup` sets it",
        "warning: --set train.lr=0.2 has no effect on DQfD: [overrides.DQfD] sets `train.lr`",
    ] {
        assert!(err.contains(expected), "expected {expected:?} in:\n{err}");
    }

    // A base spec's overrides for a method the extending spec does not run: no warning.
    spec(
        dir.path(),
        "child.toml",
        "extends = \"w.toml\"\nname = \"child\"\nmethods = [\"DQAS\"]\n",
    );
    let out = dqaas(dir.path(), &["plan", "child.toml"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stderr(&out).contains("is ignored"), "{}", stderr(&out));
}

#[test]
fn a_closed_pipe_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "plain.toml", PLAIN);
    // Hundreds of jobs: more JSON than a pipe buffers, so that writing does hit the
    // closed pipe.
    let args = ["plan", "--json", "plain.toml", "--set", "seeds=200"];
    let mut child = command(dir.path(), &args, &[])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Like `| head -1`: read one line, then close the pipe.
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert_eq!(first.trim(), "[");
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
}

#[test]
fn a_bench_anchor_that_cannot_run_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    // A bad --python or --anchors is refused before anything is timed.
    let cases = [
        (
            vec!["bench", "env", "--python", "/nonexistent/python"],
            "--python: cannot run /nonexistent/python: No such file",
        ),
        (
            vec!["bench", "dtw", "--python", "/bin/true", "--anchors", d],
            "no anchor script",
        ),
    ];
    for (args, expected) in cases {
        let out = dqaas(dir.path(), &args, &[]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expected),
            "{args:?}: expected {expected:?} in:\n{err}"
        );
        assert!(out.stdout.is_empty(), "{args:?} timed something");
    }
    // An anchor that fails while running: our figure is printed, the exit status is 1.
    let python = dir.path().join("python");
    std::fs::write(
        &python,
        "#!/bin/sh\n[ \"$1\" = -c ] && exit 0\necho 'RuntimeError: boom' >&2\nexit 1\n",
    )
    .unwrap();
    let mut perms = std::fs::metadata(&python).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&python, perms).unwrap();
    std::fs::write(dir.path().join("ref_env.py"), "").unwrap();
    let py = python.to_str().unwrap();
    let args = [
        "bench",
        "env",
        "--seconds",
        "0.05",
        "--python",
        py,
        "--anchors",
        d,
    ];
    let out = dqaas(dir.path(), &args, &[]);
    let (text, err) = (String::from_utf8_lossy(&out.stdout), stderr(&out));
    assert_eq!(out.status.code(), Some(1), "{text}{err}");
    assert!(
        text.contains("steps/s | anchor failed: RuntimeError: boom"),
        "{text}"
    );
    assert!(err.contains("the anchor failed"), "{err}");
}

#[test]
fn ctrl_c_says_what_is_saved_and_how_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "long.toml",
        "name = \"long\"\nmethods = [\"DQN\"]\nseeds = 1\n[demos]\nepisodes = 40\n\
         [train]\npretrain_updates = 10\ntarget_steps = 100000000\neval_every = 100000000\ncurve_every = 0\n",
    );
    let mut child = command(dir.path(), &["run", "long.toml", "--out", "r"], &[])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    while !line.starts_with("start") {
        line.clear();
        assert!(
            err.read_line(&mut line).unwrap() > 0,
            "ended before a job started"
        );
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let mut rest = String::new();
    err.read_to_string(&mut rest).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{rest}");
    assert!(
        rest.contains("interrupted: 0 of 1 jobs finished")
            && rest.contains("Rerun the same command to resume"),
        "{rest}"
    );
}

#[test]
fn generating_a_dqn_experts_demonstrations_shows_progress() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "expert.toml",
        "name = \"expert\"\nmethods = [\"DQN\"]\nseeds = 1\n[task.chase]\nexpert = \"dqn\"\nexpert_steps = 2000\n\
         [demos]\nepisodes = 40\n[train]\npretrain_updates = 10\ntarget_steps = 200\neval_every = 200\n",
    );
    let out = dqaas(dir.path(), &["run", "expert.toml", "--out", "r"], &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    for expected in [
        "generating demonstrations: 40 chase episodes at ratio 1.2 by a DQN expert of 2000 steps (the committed one when its key matches, else trained first)",
        "DQN expert: 200/2000 training steps (10%)",
        "DQN expert: 2000/2000 training steps (100%)",
        "recording 40 episodes with the trained expert",
        "demonstrations ready in",
        "held-out episodes",
    ] {
        assert!(err.contains(expected), "expected {expected:?} in:\n{err}");
    }
}

#[test]
fn ad_hoc_results_are_ignored_by_git_and_committed_ones_are_not() {
    let root = env!("CARGO_MANIFEST_DIR");
    let ignored = |path: &str| {
        Command::new("git")
            .args(["check-ignore", "-q", path])
            .current_dir(root)
            .status()
            .unwrap()
            .code()
    };
    // `git check-ignore` exits 0 for an ignored path, 1 for a tracked or unignored one.
    assert_eq!(ignored("results/quickstart/jobs/0123.json"), Some(0));
    assert_eq!(ignored("results/my_ablation/table.md"), Some(0));
    assert_eq!(ignored("results/chase_2vs1/table.md"), Some(1));
    assert_eq!(ignored("results/ablation_mobility/summary.json"), Some(1));
    assert_eq!(ignored("results/expert_chase/curve.csv"), Some(1));
    assert_eq!(
        ignored("results/expert_chase/snapshot-1000000/online.bpk"),
        Some(0)
    );
    assert_eq!(ignored("results/expert_chase/snapshot.json"), Some(0));
}

/// The x coordinate of the SVG text element whose content is `label`.
fn text_x(svg: &str, label: &str) -> f64 {
    let at = svg
        .find(&format!("\n{label}\n</text>"))
        .unwrap_or_else(|| panic!("no text {label:?}"));
    let open = svg[..at].rfind("<text x=\"").expect("a text element") + 9;
    let end = open + svg[open..].find('"').unwrap();
    svg[open..end].parse().unwrap()
}

#[test]
fn figures_have_axis_labels_captions_and_legends_beside_the_data() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "fig.toml",
        "name = \"fig\"\nmethods = [\"DQfD\", \"DQAAS\"]\nseeds = 2\n[demos]\nepisodes = 40\n\
         [train]\npretrain_updates = 10\ntarget_steps = 400\neval_every = 400\ncurve_every = 200\nparallel_envs = 4\n",
    );
    let out = dqaas(dir.path(), &["run", "fig.toml", "--out", "r"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = dqaas(dir.path(), &["plot", "r/fig"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let read = |f: &str| std::fs::read_to_string(dir.path().join("r/fig/figures").join(f)).unwrap();
    let (traj, curves) = (read("trajectories.svg"), read("curves.svg"));
    for expected in [
        "x (arena units)",
        "y (arena units)",
        "Q-value",
        "Held-out initial state 0 of",
        "(of 2 seeds)",
        "target step 400",
    ] {
        assert!(traj.contains(expected), "trajectories: no {expected:?}");
    }
    for expected in [
        "target steps",
        "reward (capture rate)",
        "DTW distance",
        "Mean ± standard error over 2 seeds",
        "target step 400",
    ] {
        assert!(curves.contains(expected), "curves: no {expected:?}");
    }
    // The curves' legend stands right of both panels (the figure is 1450 wide, the
    // panels end at 1200); the agents' legend is above the panels' titles.
    assert!(text_x(&curves, "DQAAS") > 1200.0);
    let title_y = |svg: &str, title: &str| {
        let at = svg.find(title).unwrap();
        let open = svg[..at].rfind(" y=\"").unwrap() + 4;
        svg[open..open + svg[open..].find('"').unwrap()]
            .parse::<f64>()
            .unwrap()
    };
    assert!(title_y(&traj, "\nprey\n") < title_y(&traj, "Demonstration (source"));
}

#[test]
fn the_readme_command_table_matches_the_help() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let table = &readme[readme.find("## Commands").expect("a Commands section")..];
    let table = &table[..table[3..].find("\n## ").map_or(table.len(), |i| i + 3)];
    let help = |args: &[&str]| {
        let out = dqaas(root, args, &[]);
        assert!(out.status.success(), "{args:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let mut documented = Vec::new();
    for row in table.lines().filter(|l| l.starts_with("| `dqaas ")) {
        let usage = row.split('`').nth(1).unwrap();
        let words: Vec<&str> = usage.split_whitespace().collect();
        // `dqaas demos chase ...`, `dqaas expert chase ...` and `dqaas football frames ...`
        // document sub-subcommands.
        let command: Vec<&str> = words[1..]
            .iter()
            .take_while(|w| w.chars().all(|c| c.is_ascii_lowercase()))
            .take(if matches!(words[1], "demos" | "expert" | "football") {
                2
            } else {
                1
            })
            .copied()
            .collect();
        documented.push(command[0].to_string());
        let mut args = command.clone();
        args.push("--help");
        let text = help(&args);
        for flag in usage
            .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
            .filter(|w| w.starts_with("--"))
        {
            assert!(
                text.contains(flag),
                "README: `{usage}`: {flag} is not in `dqaas {} --help`",
                command.join(" ")
            );
        }
    }
    let main_help = help(&["--help"]);
    let commands =
        &main_help[main_help.find("Commands:").unwrap()..main_help.find("Options:").unwrap()];
    for name in commands
        .lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().next())
    {
        if name != "help" {
            assert!(
                documented.iter().any(|d| d == name),
                "`dqaas {name}` is not in the README's command table"
            );
        }
    }
    // The environment layer is documented where specs are read.
    assert!(
        help(&["run", "--help"]).contains("DQAAS_"),
        "run --help names no DQAAS_ variable"
    );
}
