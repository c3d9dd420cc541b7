//! Specs and the runner end to end through the binary: located errors, layering,
//! sweeps, resume, determinism across `--jobs`, failed jobs, and table rebuilds.

use std::path::{Path, PathBuf};
use std::process::Output;

use super::common::{dqaas, stderr, write_file as spec};

const TINY: &str = r#"
name = "tiny"
methods = ["DQN", "DQAAS"]
seeds = 2

[demos]
episodes = 40

[train]
pretrain_updates = 20
target_steps = 300
eval_every = 300
parallel_envs = 4
"#;

#[test]
fn spec_errors_name_file_line_key_and_suggest() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[train]\npretrain_update = 5\n",
            "bad.toml:2:1: key `train.pretrain_update`: unknown key",
            Some("did you mean `pretrain_updates`?"),
        ),
        (
            "[task]\nsource_ratio = 1.3\n",
            "bad.toml:2:1: key `task.source_ratio`: this key moved to `task.chase.source_ratio`",
            Some("write it as `task.chase.source_ratio`"),
        ),
        (
            "[demos]\nexpert = \"dqn\"\n",
            "bad.toml:2:1: key `demos.expert`: this key moved to `task.chase.expert`",
            None,
        ),
        (
            "[task.chase]\ntarget_ratio = -1.0\n",
            "bad.toml:2:1: key `task.chase.target_ratio`: expected a positive number, found -1",
            None,
        ),
        (
            "methods = [\"DQAAS\", \"DQASS\"]\n",
            "bad.toml:1:1: key `methods`: method 2 is \"DQASS\", which does not exist",
            Some("did you mean"),
        ),
        (
            "[train]\ntarget_steps = -5\n",
            "key `train.target_steps`: expected",
            None,
        ),
        ("seeds = \"five\"\n", "key `seeds`", None),
        (
            "[task]\nkind = \"chase\"\n",
            "key `task.kind`: expected one of chase_2vs1, football_2vs2, football_4vs8, found \"chase\"",
            Some("did you mean \"chase_2vs1\"?"),
        ),
        (
            "[overrides.DQNN]\nloss.sup = 2.0\n",
            "key `overrides.DQNN`",
            Some("did you mean [overrides.DQN]?"),
        ),
        ("name = \"x\"\n[loss\n", "bad.toml:2:", None),
        (
            "extends = \"missing.toml\"\n",
            "key `extends`: expected an existing spec file",
            None,
        ),
    ];
    for (text, needle, hint) in cases {
        spec(dir.path(), "bad.toml", text);
        for cmd in ["check", "plan", "run"] {
            let out = dqaas(dir.path(), &[cmd, "bad.toml"], &[]);
            let msg = stderr(&out);
            assert_eq!(out.status.code(), Some(2), "{cmd} {text:?}: {msg}");
            assert!(msg.contains(needle), "{cmd} {text:?}: {msg}");
            if let Some(h) = hint {
                assert!(msg.contains(h), "{cmd} {text:?}: {msg}");
            }
            assert!(!msg.contains("panicked"), "{msg}");
        }
        assert!(
            !dir.path().join("results").exists(),
            "nothing is written for a bad spec"
        );
    }
    let out = dqaas(dir.path(), &["check", "--set", "train.lr=-1"], &[]);
    // An experiment whose every job failed has no table, and says so.
    spec(
        dir.path(),
        "doomed.toml",
        &format!(
            "{}\n[overrides.DQN]\ntrain.lr = 1e38\n[overrides.DQAAS]\ntrain.lr = 1e38\n",
            TINY.replace("name = \"tiny\"", "name = \"doomed\"")
        ),
    );
    let run = dqaas(dir.path(), &["run", "doomed.toml", "--out", "d"], &[]);
    assert_eq!(run.status.code(), Some(1));
    let table = std::fs::read_to_string(dir.path().join("d/doomed/table.md")).unwrap();
    assert!(
        table.starts_with("No job of") && !table.contains("held-out"),
        "{table}"
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("key `train.lr`: expected a positive number"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn layers_apply_in_order_defaults_extends_file_env_set() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "base.toml",
        "name = \"base\"\nseeds = 3\n[train]\nlr = 0.01\ntarget_steps = 100\ngamma = 0.5\n",
    );
    spec(dir.path(), "child.toml", "extends = \"base.toml\"\nname = \"child\"\n[train]\ntarget_steps = 200\nupdate_every = 3\n");
    let out = dqaas(
        dir.path(),
        &["check", "child.toml", "--set", "train.update_every=7"],
        &[
            ("DQAAS_TRAIN__TARGET_STEPS", "300"),
            ("DQAAS_TRAIN__GAMMA", "0.8"),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    for want in [
        // Overrides make their own experiment (the file's name stays the stem).
        "name = \"child+train.gamma=0.8,train.target_steps=300,train.update_every=7\"",
        "lr = 0.01",
        "target_steps = 300",
        "gamma = 0.8",
        "update_every = 7",
        "seeds = 3",
    ] {
        assert!(text.contains(want), "{want} missing from\n{text}");
    }
    // A list of bases layers in order (a task base, then a method base); a base shared by
    // both is layered once, first, so it cannot undo the task base.
    spec(
        dir.path(),
        "common.toml",
        "[train]\nlr = 0.5\ngamma = 0.25\n",
    );
    spec(
        dir.path(),
        "task_base.toml",
        "extends = \"common.toml\"\n[task.chase]\ntarget_ratio = 1.05\n[train]\ngamma = 0.3\n",
    );
    spec(
        dir.path(),
        "method_base.toml",
        "extends = \"common.toml\"\n[loss]\nsup = 7.0\n[train]\nlr = 0.02\n",
    );
    spec(
        dir.path(),
        "both.toml",
        "extends = [\"task_base.toml\", \"method_base.toml\"]\nname = \"both\"\n",
    );
    let out = dqaas(dir.path(), &["check", "both.toml"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    for want in [
        "target_ratio = 1.05",
        "sup = 7.0",
        "lr = 0.02",
        "gamma = 0.3",
    ] {
        assert!(text.contains(want), "{want} missing from\n{text}");
    }
    // A cycle is an error.
    spec(dir.path(), "a.toml", "extends = \"b.toml\"\n");
    spec(dir.path(), "b.toml", "extends = \"a.toml\"\n");
    let out = dqaas(dir.path(), &["check", "a.toml"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("a cycle"), "{}", stderr(&out));
}

#[test]
fn sweeps_expand_to_stable_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{TINY}\n[sweep]\n\"loss.sup\" = [0.0, 1.0, 5.0]\n[[sweep.zip]]\n\"task.chase.target_ratio\" = [1.0, 1.1]\n\"train.lr\" = [0.001, 0.0005]\n");
    spec(dir.path(), "sweep.toml", &text);
    let plan = |d: &Path| {
        let out = dqaas(d, &["plan", "sweep.toml", "--json"], &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_slice::<Vec<serde_json::Value>>(&out.stdout).unwrap()
    };
    let jobs = plan(dir.path());
    assert_eq!(
        jobs.len(),
        3 * 2 * 2 * 2,
        "3 x 2 points, 2 methods, 2 seeds"
    );
    let ids: std::collections::BTreeSet<&str> =
        jobs.iter().map(|j| j["id"].as_str().unwrap()).collect();
    assert_eq!(ids.len(), jobs.len(), "ids are distinct");
    assert_eq!(plan(dir.path()), jobs, "expansion is stable");
    let point = &jobs[jobs.len() - 1]["point"];
    assert_eq!(
        point,
        &serde_json::json!([
            "loss.sup=5.0",
            "task.chase.target_ratio=1.1",
            "train.lr=0.0005"
        ])
    );

    // Fine-tuning values equal to the ones they override are hashed as unset.
    spec(dir.path(), "ft.toml", TINY);
    let ids_of = |set: &[&str]| {
        // An explicit name keeps every variant in one experiment, so ids compare.
        let mut args = vec!["plan", "ft.toml", "--json", "--set", "name=ft"];
        for s in set {
            args.extend(["--set", s]);
        }
        let out = dqaas(dir.path(), &args, &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        let v: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
        v.iter().map(|j| j["id"].clone()).collect::<Vec<_>>()
    };
    let plain = ids_of(&[]);
    assert_eq!(
        ids_of(&["loss.finetune_sup=1.0", "train.finetune_lr=0.0005"]),
        plain
    );
    assert_ne!(ids_of(&["loss.finetune_sup=10.0"]), plain);
}

#[test]
fn runs_resume_are_deterministic_and_tables_rebuild_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "tiny.toml", TINY);
    let first = dqaas(
        dir.path(),
        &["run", "tiny.toml", "--jobs", "2", "--out", "a"],
        &[],
    );
    assert!(first.status.success(), "{}", stderr(&first));
    let table = String::from_utf8(first.stdout).unwrap();
    assert!(
        table.contains("| DQN ") && table.contains("| DQAAS "),
        "{table}"
    );
    let store = dir.path().join("a/tiny");
    let jobs: Vec<PathBuf> = std::fs::read_dir(store.join("jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(jobs.len(), 4);
    assert!(
        store.join("checkpoints").read_dir().unwrap().count() == 4,
        "networks saved per job"
    );

    // A rerun skips every finished job.
    let again = dqaas(dir.path(), &["run", "tiny.toml", "--out", "a"], &[]);
    assert!(again.status.success());
    assert!(
        stderr(&again).contains("4 finished jobs skipped"),
        "{}",
        stderr(&again)
    );

    // One job at a time gives the same numbers.
    let serial = dqaas(
        dir.path(),
        &["run", "tiny.toml", "--jobs", "1", "--out", "b"],
        &[],
    );
    assert!(serial.status.success());
    for job in &jobs {
        let read = |p: &Path| {
            serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap()
        };
        let a = read(job);
        let b = read(
            &dir.path()
                .join("b/tiny/jobs")
                .join(job.file_name().unwrap()),
        );
        assert_eq!(a["checkpoints"], b["checkpoints"], "{}", job.display());
    }

    // `dqaas table` rebuilds the four reports exactly.
    // The training diagnostics: DQAAS has labels, DQN has none (`-`).
    let diag = std::fs::read_to_string(store.join("diagnostics.md")).unwrap();
    let line = |m: &str| {
        diag.lines()
            .find(|l| l.starts_with(&format!("| {m} ")))
            .unwrap()
            .to_string()
    };
    assert!(
        !line("DQAAS").trim_end().ends_with("| -   |") && line("DQN").contains("| -"),
        "{diag}"
    );
    let names = ["summary.json", "summary.csv", "table.md", "diagnostics.md"];
    let before: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(store.join(n)).unwrap())
        .collect();
    for n in names {
        std::fs::remove_file(store.join(n)).unwrap();
    }
    let rebuilt = dqaas(dir.path(), &["table", "a/tiny"], &[]);
    assert!(rebuilt.status.success(), "{}", stderr(&rebuilt));
    for (n, b) in names.iter().zip(before) {
        assert_eq!(std::fs::read(store.join(n)).unwrap(), b, "{n}");
    }
}

/// `--fresh` reruns finished jobs (and gives their numbers again); without it a second
/// run skips them.
#[test]
fn fresh_reruns_finished_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = spec(d, "tiny.toml", TINY);
    let run = |extra: &[&str]| {
        let mut args = vec!["run", s.to_str().unwrap(), "--out", "res"];
        args.extend(extra);
        let o = dqaas(d, &args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let table = || std::fs::read(d.join("res/tiny/summary.csv")).unwrap();
    assert!(run(&[]).contains("4 jobs run, 0 skipped"));
    let first = table();
    assert!(run(&[]).contains("0 jobs run, 4 skipped"));
    let again = run(&["--fresh"]);
    assert!(again.contains("4 jobs run, 0 skipped"), "{again}");
    assert_eq!(table(), first);
}

/// Two experiments that hold the same jobs (here all copied) give the same means to the
/// last bit: a table adds its seeds in seed order, not in the order of the job ids, which
/// differ between experiments.
#[test]
fn experiments_with_the_same_jobs_give_the_same_means() {
    let dir = tempfile::tempdir().unwrap();
    let many = TINY.replace("seeds = 2", "seeds = 8");
    spec(dir.path(), "tiny.toml", &many);
    spec(
        dir.path(),
        "copy.toml",
        "extends = \"tiny.toml\"\nname = \"tiny_copy\"\n",
    );
    for s in ["tiny.toml", "copy.toml"] {
        let out = dqaas(dir.path(), &["run", s, "--out", "a"], &[]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let means = |exp: &str| -> Vec<String> {
        let text = std::fs::read_to_string(dir.path().join("a").join(exp).join("summary.csv"));
        text.unwrap().lines().map(str::to_string).collect()
    };
    let (a, b) = (means("tiny"), means("tiny_copy"));
    assert!(a.len() > 2, "{a:?}");
    assert_eq!(a, b);
}

#[test]
fn an_ablation_reuses_identical_finished_jobs_of_another_experiment() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "tiny.toml", TINY);
    let sweep = "extends = \"tiny.toml\"\nname = \"tiny_sup\"\nmethods = [\"DQAAS\"]\n\
                 [sweep]\n\"loss.sup\" = [1.0, 2.0]\n";
    spec(dir.path(), "sup.toml", sweep);
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let jobs_of = |exp: &str| -> Vec<serde_json::Value> {
        let mut v: Vec<_> = std::fs::read_dir(dir.path().join(exp).join("jobs"))
            .unwrap()
            .map(|e| read(&e.unwrap().path()))
            .collect();
        v.sort_by_key(|j| {
            (
                j["config"]["point"].to_string(),
                j["config"]["seed_index"].as_u64(),
            )
        });
        v
    };
    assert!(dqaas(dir.path(), &["run", "tiny.toml", "--out", "a"], &[])
        .status
        .success());
    // A job file that claims other settings than its id says (as one written by another
    // numerics version would) must not be reused: here DQAAS seed 0 claims loss.sup = 2.
    let forged = jobs_of("a/tiny")
        .into_iter()
        .find(|j| j["config"]["method"] == "DQAAS" && j["config"]["seed_index"] == 0)
        .unwrap();
    let id = forged["config"]["id"].as_str().unwrap().to_string();
    let mut copy = forged.clone();
    copy["config"]["id"] = "forged0000000000".into();
    copy["config"]["settings"]["loss"]["sup"] = 2.0.into();
    std::fs::write(
        dir.path().join("a/tiny/jobs/forged0000000000.json"),
        serde_json::to_string(&copy).unwrap(),
    )
    .unwrap();

    let out = dqaas(dir.path(), &["run", "sup.toml", "--out", "a"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("2 jobs copied from identical finished jobs"),
        "{}",
        stderr(&out)
    );
    let reused = jobs_of("a/tiny_sup");
    assert_eq!(reused.len(), 4);
    let from: Vec<_> = reused.iter().map(|j| j["reused_from"].clone()).collect();
    assert_eq!(from[0], format!("tiny/{id}").as_str(), "{from:?}");
    assert!(
        from[1].is_string() && from[2].is_null() && from[3].is_null(),
        "{from:?}"
    );
    assert!(dir
        .path()
        .join("a/tiny_sup/checkpoints")
        .join(reused[0]["config"]["id"].as_str().unwrap())
        .is_dir());

    // Copied results are the numbers the jobs give when they run.
    let alone = dqaas(dir.path(), &["run", "sup.toml", "--out", "b"], &[]);
    assert!(alone.status.success(), "{}", stderr(&alone));
    for (r, a) in reused.iter().zip(jobs_of("b/tiny_sup")) {
        assert_eq!(r["config"], a["config"]);
        assert_eq!(r["checkpoints"], a["checkpoints"]);
    }
}

#[test]
fn a_failing_job_is_recorded_and_the_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "tiny.toml",
        &format!("{TINY}\n[overrides.DQN]\ntrain.lr = 1e38\n"),
    );
    let out = dqaas(dir.path(), &["run", "tiny.toml", "--out", "r"], &[]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("2 jobs failed"), "{}", stderr(&out));
    let table = std::fs::read_to_string(dir.path().join("r/tiny/table.md")).unwrap();
    assert!(table.contains("| DQN    | 0 (2 failed)"), "{table}");
    assert!(table.contains("| DQAAS  | 2 "), "{table}");
    // The table says which jobs failed and why.
    assert!(
        table.contains("Failed jobs (left out of the table")
            && table.matches("DQN seed ").count() == 2
            && table.contains("non-finite"),
        "{table}"
    );
    let failed: Vec<serde_json::Value> = std::fs::read_dir(dir.path().join("r/tiny/jobs"))
        .unwrap()
        .map(|e| {
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap()
        })
        .filter(|j: &serde_json::Value| j["status"] == "failed")
        .collect();
    assert_eq!(failed.len(), 2);
    // DQN has no pre-training (no demonstrations): it fails at its first updates.
    assert!(
        failed[0]["error"]
            .as_str()
            .unwrap()
            .contains("target training"),
        "{}",
        failed[0]["error"]
    );
}

#[test]
fn swept_experiments_plot_at_any_point() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{TINY}curve_every = 150\n[sweep]\n\"loss.sup\" = [1.0, 5.0]\n")
        .replace("seeds = 2\n", "seeds = 1\n");
    spec(dir.path(), "swept.toml", &text);
    let out = dqaas(dir.path(), &["run", "swept.toml", "--out", "res"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    // No DQfD ran: the figure takes the first two methods at the first sweep point.
    let out = dqaas(dir.path(), &["plot", "res/tiny"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    for f in [
        "trajectories.svg",
        "trajectories.png",
        "curves.svg",
        "curves.png",
    ] {
        assert!(dir.path().join("res/tiny/figures").join(f).exists(), "{f}");
    }
    let svg =
        std::fs::read_to_string(dir.path().join("res/tiny/figures/trajectories.svg")).unwrap();
    assert!(
        svg.contains("DQAAS [loss.sup=1.0]"),
        "the panel names its sweep point"
    );
    let out = dqaas(
        dir.path(),
        &[
            "plot",
            "res/tiny",
            "--method",
            "DQAAS",
            "--point",
            "loss.sup=5.0",
        ],
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let svg =
        std::fs::read_to_string(dir.path().join("res/tiny/figures/trajectories.svg")).unwrap();
    assert!(svg.contains("DQAAS [loss.sup=5.0]"), "{svg:.300}");
    let out = dqaas(
        dir.path(),
        &["plot", "res/tiny", "--point", "loss.sup=2.0"],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--point loss.sup=2.0: no such sweep point")
            && stderr(&out).contains("loss.sup=1.0; loss.sup=5.0"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn plan_output_goes_straight_into_job_and_jobs_never_share_files() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "tiny.toml", TINY);
    let out = dqaas(dir.path(), &["plan", "tiny.toml", "--json"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::write(dir.path().join("plan.json"), &out.stdout).unwrap();
    let plan: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    let ids: Vec<&str> = plan.iter().map(|j| j["id"].as_str().unwrap()).collect();
    // The whole array needs --id ...
    let out = dqaas(dir.path(), &["job", "plan.json", "--out", "r.json"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("choose one with --id"),
        "{}",
        stderr(&out)
    );
    // ... and with it two jobs run from the same folder keep their networks apart.
    for id in &ids[..2] {
        let result = format!("res/tiny/jobs/{id}.json");
        let out = dqaas(
            dir.path(),
            &["job", "plan.json", "--id", id, "--out", &result],
            &[],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let ckpt = dir.path().join("res/tiny/checkpoints").join(id);
        assert!(ckpt.join("step-0.bpk").exists(), "{}", ckpt.display());
    }
    let out = dqaas(
        dir.path(),
        &["job", "plan.json", "--id", "nope", "--out", "r.json"],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--id nope: no such job"),
        "{}",
        stderr(&out)
    );
    // `plan --split` writes one config per job, each runnable as it is.
    let out = dqaas(
        dir.path(),
        &["plan", "tiny.toml", "--split", "configs"],
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let file = format!("configs/{}.json", ids[2]);
    let out = dqaas(
        dir.path(),
        &["job", &file, "--out", "elsewhere/r.json"],
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir
        .path()
        .join("elsewhere/r.checkpoints/step-0.bpk")
        .exists());
    // The table built from job results written by `dqaas job` is the `dqaas run` table.
    let out = dqaas(dir.path(), &["run", "tiny.toml", "--out", "res"], &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("2 skipped"), "{}", stderr(&out));
}

#[test]
fn runs_of_other_settings_never_mix_in_one_table() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "tiny.toml", TINY);
    let run = |args: &[&str]| {
        let out = dqaas(dir.path(), args, &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        out
    };
    let jobs_in = |exp: &str| -> usize {
        std::fs::read_dir(dir.path().join("out").join(exp).join("jobs")).map_or(0, |d| d.count())
    };
    run(&["run", "tiny.toml", "--out", "out"]);
    let table = std::fs::read_to_string(dir.path().join("out/tiny/table.md")).unwrap();
    assert!(
        !dir.path().join("out/tiny/configs").exists(),
        "no empty configs/ is left after a run"
    );
    // An overridden run is its own experiment: the spec's table is untouched.
    let out = run(&[
        "run",
        "tiny.toml",
        "--out",
        "out",
        "--set",
        "train.target_steps=200",
        "--set",
        "seeds=1",
    ]);
    let name = "tiny+train.target_steps=200,seeds=1";
    assert!(stderr(&out).contains(name), "{}", stderr(&out));
    assert_eq!(jobs_in(name), 2);
    assert_eq!(jobs_in("tiny"), 4);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("out/tiny/table.md")).unwrap(),
        table
    );
    // The spec edited in place: the earlier jobs are set aside, not pooled or deleted.
    spec(
        dir.path(),
        "tiny.toml",
        &TINY.replace("target_steps = 300", "target_steps = 200"),
    );
    let out = run(&["run", "tiny.toml", "--out", "out"]);
    assert!(stderr(&out).contains("set aside"), "{}", stderr(&out));
    assert_eq!(jobs_in("tiny"), 4);
    assert_eq!(jobs_in("tiny/stale"), 4);
    for target in [
        &["status", "out/tiny"][..],
        &["status", "tiny.toml", "--out", "out"],
    ] {
        let status = dqaas(dir.path(), target, &[]);
        let text = String::from_utf8(status.stdout).unwrap();
        assert!(text.contains("out/tiny: 4 jobs: 4 done"), "{text}");
    }
}

#[test]
fn an_absurd_spec_is_refused_at_once_with_its_count() {
    let dir = tempfile::tempdir().unwrap();
    spec(
        dir.path(),
        "big.toml",
        "name = \"big\"\nseeds = 1000000000000\n[sweep]\n\"loss.sup\" = [1.0, 2.0, 3.0]\n",
    );
    let t = std::time::Instant::now();
    for cmd in ["check", "plan"] {
        let out = dqaas(dir.path(), &[cmd, "big.toml"], &[]);
        assert_eq!(out.status.code(), Some(2));
        let err = stderr(&out);
        assert!(
            err.contains("15000000000000 jobs (5 methods x 1000000000000 seeds x 3 sweep points: loss.sup: 3)")
                && err.contains("--max-jobs"),
            "{err}"
        );
    }
    assert!(t.elapsed().as_secs() < 10, "answered at once");
    let out = dqaas(
        dir.path(),
        &["plan", "big.toml", "--set", "seeds=2", "--max-jobs", "30"],
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn two_runs_of_one_experiment_share_its_jobs_and_never_run_one_twice() {
    let dir = tempfile::tempdir().unwrap();
    // Jobs long enough (about a second each) that the first run still holds them.
    let text = TINY
        .replace("seeds = 2", "seeds = 4")
        .replace("target_steps = 300", "target_steps = 30000")
        .replace("eval_every = 300", "eval_every = 30000");
    spec(dir.path(), "tiny.toml", &text);
    let first = super::common::bin()
        .current_dir(dir.path())
        .args(["run", "tiny.toml", "--out", "o", "--jobs", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let second = dqaas(
        dir.path(),
        &["run", "tiny.toml", "--out", "o", "--jobs", "1"],
        &[],
    );
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success() && second.status.success());
    let ran = |o: &Output| -> usize {
        let err = stderr(o);
        let line = err
            .lines()
            .find(|l| l.contains(" jobs run, "))
            .unwrap_or_else(|| panic!("{err}"));
        line.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert_eq!(ran(&first) + ran(&second), 8, "every job ran once");
    assert!(
        stderr(&second).contains("jobs that another run of this experiment (pid"),
        "{}",
        stderr(&second)
    );
    assert!(
        !dir.path().join("o/tiny/claims").exists(),
        "no claim is left"
    );
}

#[test]
fn empty_specs_short_budgets_and_misspelt_baselines_are_told() {
    let dir = tempfile::tempdir().unwrap();
    spec(dir.path(), "empty.toml", "");
    let out = dqaas(dir.path(), &["run", "empty.toml"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains(
            "the spec is empty, so it would run every default: 25 jobs of 500000 target steps"
        ),
        "{}",
        stderr(&out)
    );
    assert!(!dir.path().join("results").exists(), "nothing ran");
    // A schedule longer than the run is a warning that says what the run gets.
    let out = dqaas(
        dir.path(),
        &["check", "--set", "train.epsilon_decay_steps=50000"],
        &[],
    );
    assert!(
        stderr(&out).contains("train.epsilon_decay_steps = 50000 is longer than train.target_steps = 10000: exploration ends at"),
        "{}",
        stderr(&out)
    );
    spec(dir.path(), "tiny.toml", TINY);
    assert!(dqaas(dir.path(), &["run", "tiny.toml", "--out", "r"], &[])
        .status
        .success());
    let out = dqaas(
        dir.path(),
        &["compare", "r/tiny", "--baseline", "DQaas"],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("(did you mean DQAAS?)"),
        "{}",
        stderr(&out)
    );
}

/// A folder with the TINY spec, run into `res/tiny`; the spec's path.
fn tiny_in_res() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let s = spec(dir.path(), "tiny.toml", TINY);
    let run = dqaas(
        dir.path(),
        &["run", s.to_str().unwrap(), "--out", "res"],
        &[],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    (dir, s)
}

/// `dqaas verify` reruns a finished job's first checkpoint (or the whole job, `--whole`)
/// and says whether it is the job file's; an altered number or a job file of another
/// numerics version makes it fail.
#[test]
fn verify_tells_same_differing_and_stale_job_files() {
    let (dir, _) = tiny_in_res();
    let d = dir.path();
    let verify = || dqaas(d, &["verify", "res/tiny"], &[]);
    let ok = verify();
    let out = String::from_utf8_lossy(&ok.stdout).into_owned();
    assert!(ok.status.success(), "{out}{}", stderr(&ok));
    assert!(out.starts_with("same"), "{out}");
    // The job verify picks (the first by seed index, then id) with a reward altered:
    // its last checkpoint's, which only `--whole` reruns, then its first.
    let mut files: Vec<(u64, PathBuf)> = std::fs::read_dir(d.join("res/tiny/jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let job: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (job["config"]["seed_index"].as_u64().unwrap(), p)
        })
        .collect();
    files.sort();
    let file = &files[0].1;
    let text = std::fs::read_to_string(file).unwrap();
    let mut job: serde_json::Value = serde_json::from_str(&text).unwrap();
    let last = job["checkpoints"].as_array().unwrap().len() - 1;
    assert!(last > 0, "{text}");
    let altered = |job: &mut serde_json::Value, i: usize| {
        let reward = job["checkpoints"][i]["reward"].as_f64().unwrap();
        job["checkpoints"][i]["reward"] = serde_json::json!(reward + 0.5);
        std::fs::write(file, job.to_string()).unwrap();
    };
    altered(&mut job, last);
    // The first checkpoint alone is still the job file's (the tables are not).
    let first = String::from_utf8_lossy(&verify().stdout).into_owned();
    assert!(
        first.starts_with("same") && !first.contains("DIFFERS"),
        "{first}"
    );
    let whole = dqaas(d, &["verify", "res/tiny", "--whole"], &[]);
    let out = String::from_utf8_lossy(&whole.stdout).into_owned();
    assert_eq!(whole.status.code(), Some(1), "{out}");
    let step = job["checkpoints"][last]["step"].as_u64().unwrap();
    assert!(
        out.contains(&format!("committed: step {step}: reward")),
        "{out}"
    );
    // A curve point missing from the job file: today's run has one more.
    let mut job: serde_json::Value = serde_json::from_str(&text).unwrap();
    let curve = job["curve"].as_array_mut().unwrap();
    let last_curve = curve.pop().unwrap();
    std::fs::write(file, job.to_string()).unwrap();
    let whole = dqaas(d, &["verify", "res/tiny", "--whole"], &[]);
    let out = String::from_utf8_lossy(&whole.stdout).into_owned();
    assert_eq!(whole.status.code(), Some(1), "{out}");
    let step = last_curve["step"].as_u64().unwrap();
    assert!(
        out.contains("committed: no such curve evaluation")
            && out.contains(&format!("today:     curve step {step}: reward")),
        "{out}"
    );
    let mut job: serde_json::Value = serde_json::from_str(&text).unwrap();
    altered(&mut job, 0);
    let bad = verify();
    let out = String::from_utf8_lossy(&bad.stdout).into_owned();
    assert_eq!(bad.status.code(), Some(1), "{out}");
    assert!(
        out.contains("DIFFERS") && out.contains("committed: step 0: reward"),
        "{out}"
    );
    // A job file whose id is not the one today's code gives its content.
    job["config"]["id"] = serde_json::json!("0000000000000000");
    std::fs::write(file, job.to_string()).unwrap();
    let old = verify();
    let out = String::from_utf8_lossy(&old.stdout).into_owned();
    assert_eq!(old.status.code(), Some(1), "{out}");
    assert!(out.contains("STALE   tiny/0000000000000000"), "{out}");
    assert!(
        stderr(&old).contains("earlier numerics version"),
        "{}",
        stderr(&old)
    );
}

/// `verify` also rebuilds a folder's derived files from its job files: a table or
/// comparison that is not what they give today (edited, or left from other jobs) fails it,
/// and `--rebuild` writes today's back.
#[test]
fn verify_tells_derived_files_that_are_not_what_the_jobs_give() {
    let (dir, _) = tiny_in_res();
    let d = dir.path();
    let compare = dqaas(
        d,
        &[
            "compare",
            "res/tiny",
            "--baseline",
            "DQN",
            "--metric",
            "reward",
        ],
        &[],
    );
    assert!(compare.status.success(), "{}", stderr(&compare));
    let verify = || {
        let v = dqaas(d, &["verify", "res/tiny"], &[]);
        (
            v.status.code(),
            String::from_utf8_lossy(&v.stdout).into_owned(),
        )
    };
    let (code, out) = verify();
    assert_eq!(code, Some(0), "{out}");
    assert!(!out.contains("STALE"), "{out}");
    assert!(
        out.contains("same    res/tiny: summaries, table and comparisons"),
        "{out}"
    );
    let edit = |name: &str, from: &str, to: &str| {
        let path = d.join("res/tiny").join(name);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(from), "{text}");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        text
    };
    let md = edit("compare_DQN_reward.md", "| DQAAS", "| DQAAS ");
    let table = edit("table.md", "DQN", "DQN*");
    let (code, out) = verify();
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("STALE   res/tiny/compare_DQN_reward.md: not what the job files give today"),
        "{out}"
    );
    assert!(out.contains("STALE   res/tiny/table.md"), "{out}");
    assert!(!out.contains("compare_DQN_reward.csv"), "{out}");
    // `--rebuild` writes today's files back.
    let rebuilt = dqaas(d, &["verify", "res/tiny", "--rebuild"], &[]);
    let out = String::from_utf8_lossy(&rebuilt.stdout).into_owned();
    assert!(rebuilt.status.success(), "{out}{}", stderr(&rebuilt));
    assert!(out.contains("REBUILT res/tiny/table.md"), "{out}");
    let read = |name: &str| std::fs::read_to_string(d.join("res/tiny").join(name)).unwrap();
    assert_eq!(read("compare_DQN_reward.md"), md);
    assert_eq!(read("table.md"), table);
    // A comparison whose file name says one metric and whose rows hold two.
    std::fs::rename(
        d.join("res/tiny/compare_DQN_reward.csv"),
        d.join("res/tiny/compare_DQN_dtw.csv"),
    )
    .unwrap();
    let (code, out) = verify();
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("STALE   res/tiny/compare_DQN_dtw.csv"),
        "{out}"
    );
}

/// `verify --rebuild` keeps the spread a table is committed with, and a folder whose jobs
/// record no training diagnostics (the CDS family's) has no `diagnostics.md` to miss.
#[test]
fn verify_rebuilds_with_the_tables_spread_and_misses_no_absent_file() {
    let (dir, s) = tiny_in_res();
    let d = dir.path();
    let sd = dqaas(d, &["table", "res/tiny", "--spread", "sd"], &[]);
    assert!(sd.status.success(), "{}", stderr(&sd));
    let table = std::fs::read_to_string(d.join("res/tiny/table.md")).unwrap();
    std::fs::write(
        d.join("res/tiny/table.md"),
        table.replacen("DQN", "DQN*", 1),
    )
    .unwrap();
    let rebuilt = dqaas(d, &["verify", "res/tiny", "--rebuild"], &[]);
    assert!(rebuilt.status.success(), "{}", stderr(&rebuilt));
    assert_eq!(
        std::fs::read_to_string(d.join("res/tiny/table.md")).unwrap(),
        table
    );

    let cds = [
        "run",
        s.to_str().unwrap(),
        "--out",
        "res",
        "--set",
        "name=\"tiny_cds\"",
        "--set",
        "methods=[\"CDS\"]",
    ];
    let run = dqaas(d, &cds, &[]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(!d.join("res/tiny_cds/diagnostics.md").exists());
    let v = dqaas(d, &["verify", "res/tiny_cds"], &[]);
    let out = String::from_utf8_lossy(&v.stdout).into_owned();
    assert!(v.status.success(), "{out}{}", stderr(&v));
    assert!(!out.contains("STALE"), "{out}");
}

/// Writes `dqaas plan SPEC --json SET` to `d/plan.json` and returns its job ids.
fn plan_json(d: &Path, spec: &Path, set: &[&str]) -> Vec<String> {
    let mut args = vec!["plan", spec.to_str().unwrap(), "--json"];
    args.extend(set);
    let plan = dqaas(d, &args, &[]);
    assert!(plan.status.success(), "{}", stderr(&plan));
    std::fs::write(d.join("plan.json"), &plan.stdout).unwrap();
    let configs: Vec<serde_json::Value> = serde_json::from_slice(&plan.stdout).unwrap();
    configs
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect()
}

/// A shared pre-training is computed once, by the first job that needs it, and read by
/// the other seeds from `cache/pretrained/` beside the demonstrations: the same numbers
/// as a job that pre-trains itself. A cached one that cannot be read is an error that
/// names it, and `--fresh` replaces it.
#[test]
fn a_shared_pretraining_is_computed_once_and_gives_the_same_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = spec(d, "tiny.toml", TINY);
    let set = [
        "--set",
        "name=\"tiny_shared\"",
        "--set",
        "train.pretraining=\"shared\"",
        "--set",
        "methods=[\"DQAAS\"]",
    ];
    let mut args = vec!["run", s.to_str().unwrap(), "--out", "res", "--jobs", "1"];
    args.extend(set);
    let run = dqaas(d, &args, &[]);
    assert!(run.status.success(), "{}", stderr(&run));
    let cached: Vec<_> = std::fs::read_dir(d.join("res/cache/pretrained"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(cached.len(), 1, "{cached:?}");
    // Each seed alone, pre-training itself (an empty cache): whichever job computed it
    // and whichever read it, the numbers are these.
    let ids = plan_json(d, &s, &set);
    let job = |id: &str, cache: &str| {
        dqaas(
            d,
            &[
                "job",
                "plan.json",
                "--id",
                id,
                "--out",
                "alone.json",
                "--demo-cache",
                "res/cache/demos",
                "--pretrained-cache",
                cache,
            ],
            &[],
        )
    };
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    assert_eq!(ids.len(), 2);
    for id in &ids {
        let alone = job(id, "empty");
        assert!(alone.status.success(), "{}", stderr(&alone));
        let (a, b) = (
            read(&d.join("alone.json")),
            read(&d.join(format!("res/tiny_shared/jobs/{id}.json"))),
        );
        assert_eq!(a["checkpoints"], b["checkpoints"], "{id}");
        assert_eq!(a["curve"], b["curve"], "{id}");
    }
    // A cached pre-training that cannot be read.
    let state = std::fs::read_dir(&cached[0])
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().contains("trainer"))
        .unwrap();
    std::fs::write(&state, b"not a snapshot").unwrap();
    let broken = job(ids[1], "res/cache/pretrained");
    assert_eq!(broken.status.code(), Some(1), "{}", stderr(&broken));
    assert!(
        stderr(&broken).contains("it is a cached pre-training: delete"),
        "{}",
        stderr(&broken)
    );
    // `--fresh` computes every pre-training again: the broken one is not read.
    args.push("--fresh");
    let fresh = dqaas(d, &args, &[]);
    assert!(fresh.status.success(), "{}", stderr(&fresh));
}

/// Twin methods (DQfD/DQfAD, CDS+AS/CDS+AAS, ...) pre-train the same: the first computes
/// it into `cache/pretrained/`, the other reads it there, each giving the numbers it gives
/// alone. The run removes the cached pre-training once both have finished; a twin reading
/// a broken one names it.
#[test]
fn twin_methods_pretrain_once_and_keep_their_own_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = spec(d, "tiny.toml", TINY);
    let set = [
        "--set",
        "name=\"tiny_twins\"",
        "--set",
        "seeds=1",
        "--set",
        "methods=[\"DQfD\", \"DQfAD\", \"CDS+AS\", \"CDS+AAS\"]",
        // Long enough for CDS to update in target training.
        "--set",
        "train.target_steps=8000",
        "--set",
        "train.eval_every=8000",
    ];
    let mut args = vec!["run", s.to_str().unwrap(), "--out", "res", "--jobs", "2"];
    args.extend(set);
    let run = dqaas(d, &args, &[]);
    assert!(run.status.success(), "{}", stderr(&run));
    let left = std::fs::read_dir(d.join("res/cache/pretrained")).map_or(0, |r| r.count());
    assert_eq!(
        left, 0,
        "the twins' pre-trainings are removed once both finished"
    );
    let ids = plan_json(d, &s, &set);
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    let job = |id: &str, cache: &str| {
        let out = format!("{id}-{cache}.json");
        let args = ["job", "plan.json", "--id", id, "--out", &out];
        let more = [
            "--demo-cache",
            "res/cache/demos",
            "--pretrained-cache",
            cache,
        ];
        let o = dqaas(d, &[&args[..], &more[..]].concat(), &[]);
        let r = std::fs::read_to_string(d.join(&out)).ok();
        (
            o,
            r.map(|t| serde_json::from_str::<serde_json::Value>(&t).unwrap()),
        )
    };
    let read = |id: &str| -> serde_json::Value {
        let file = d.join(format!("res/tiny_twins/jobs/{id}.json"));
        serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap()
    };
    // Each job alone, pre-training itself: the run's numbers.
    for id in &ids {
        let (o, r) = job(id, &format!("alone-{id}"));
        assert!(o.status.success(), "{}", stderr(&o));
        let r = r.unwrap();
        assert_eq!(r["checkpoints"], read(id)["checkpoints"], "{id}");
        assert_eq!(r["curve"], read(id)["curve"], "{id}");
    }
    for pair in [0, 2] {
        // The second of a pair reads the first's pre-training (its networks are tested in
        // `learn.rs`): a broken one is its error.
        let cache = format!("cache{pair}");
        let (o, _) = job(ids[pair], &cache);
        assert!(o.status.success(), "{}", stderr(&o));
        let cached: Vec<_> = std::fs::read_dir(d.join(&cache)).unwrap().collect();
        assert_eq!(cached.len(), 1, "{cached:?}");
        let snapshot = cached[0].as_ref().unwrap().path();
        let state = std::fs::read_dir(&snapshot)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().contains("trainer"))
            .unwrap();
        std::fs::write(&state, b"not a snapshot").unwrap();
        let (o, _) = job(ids[pair + 1], &cache);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("it is a cached pre-training: delete"), "{e}");
    }
    // A cache that cannot be written costs the sharing, not the job.
    std::fs::write(d.join("a-file"), "").unwrap();
    let (o, r) = job(ids[0], "a-file");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the pre-training is not cached"),
        "{}",
        stderr(&o)
    );
    assert_eq!(r.unwrap()["curve"], read(ids[0])["curve"]);
}

/// `train.pretraining = "shared"`: every seed of a pre-training method starts target
/// training from seed index 0's pre-trained networks (the same first checkpoint), then
/// goes its own way; DQN, which does not pre-train, keeps its own networks; seed index 0
/// computes what it computes per seed.
#[test]
fn a_shared_pretraining_gives_every_seed_seed_zeros_pretrained_networks() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = spec(d, "tiny.toml", TINY);
    let jobs = |name: &str, set: &[&str]| -> Vec<serde_json::Value> {
        let mut args = vec!["run", s.to_str().unwrap(), "--out", "res"];
        args.extend(set.iter().flat_map(|kv| ["--set", kv]));
        let run = dqaas(d, &args, &[]);
        assert!(run.status.success(), "{}", stderr(&run));
        let mut all: Vec<serde_json::Value> =
            std::fs::read_dir(d.join("res").join(name).join("jobs"))
                .unwrap()
                .map(|e| {
                    serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap())
                        .unwrap()
                })
                .collect();
        all.sort_by_key(|j| {
            (
                j["config"]["method"].to_string(),
                j["config"]["seed_index"].as_u64(),
            )
        });
        all
    };
    let own = jobs("tiny", &[]);
    let shared = jobs(
        "tiny_shared",
        &["name=\"tiny_shared\"", "train.pretraining=\"shared\""],
    );
    let first = |j: &serde_json::Value| j["checkpoints"][0].clone();
    // Sorted: DQAAS seeds 0, 1, then DQN seeds 0, 1.
    assert_eq!(shared[0]["config"]["method"], "DQAAS");
    assert_eq!(first(&shared[0]), first(&shared[1]));
    assert_ne!(first(&own[0]), first(&own[1]));
    assert_ne!(
        first(&shared[2]),
        first(&shared[3]),
        "DQN draws its own networks"
    );
    for (a, b) in [
        (&own[0], &shared[0]),
        (&own[2], &shared[2]),
        (&own[3], &shared[3]),
    ] {
        assert_eq!(a["checkpoints"], b["checkpoints"]);
    }
    assert_ne!(shared[0]["checkpoints"], shared[1]["checkpoints"]);
}

/// `dqaas check` prints only the sections that apply: no `[cds]` for a DQN-only spec, no
/// `demos.episodes` for football, no `[network]` / `[replay]` for a CDS-only one.
#[test]
fn check_prints_only_the_sections_that_apply() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let check = |spec: &str, set: &[&str]| -> String {
        let mut args = vec!["check", spec];
        args.extend(set.iter().flat_map(|kv| ["--set", kv]));
        let o = dqaas(root, &args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let chase = check("experiments/quickstart.toml", &[]);
    assert!(
        !chase.contains("\n[cds]") && chase.contains("# [cds] left out"),
        "{chase}"
    );
    assert!(
        chase.contains("\n[demos]\n") && chase.contains("episodes = "),
        "{chase}"
    );
    let football = check("experiments/football_2vs2_quick.toml", &[]);
    assert!(football.contains("# demos.episodes left out"), "{football}");
    assert!(!football.contains("episodes = 500"), "{football}");
    let cds = check(
        "experiments/football_4vs8_quick.toml",
        &["methods=[\"CDS\"]"],
    );
    assert!(
        cds.contains("\n[cds]\n") && !cds.contains("\n[network]"),
        "{cds}"
    );
    assert!(cds.contains("# [replay] left out"), "{cds}");
}

/// `dqaas keys` explains spec keys from the reference; an unknown prefix is an input
/// error; `compare`'s usage line names every way to call it.
#[test]
fn keys_explain_spec_keys_and_usage_lines_are_complete() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = dqaas(root, &["keys", "train.finetune"], &[]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success() && out.starts_with("train.finetune_lr  (default none)"),
        "{out}"
    );
    let bad = dqaas(root, &["keys", "trian."], &[]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("no spec key starts with `trian.`"),
        "{}",
        stderr(&bad)
    );
    let usage = stderr(&dqaas(root, &["compare"], &[]));
    assert!(
        usage.contains("--baseline-point <KEY=VALUE>") && usage.contains("--metric"),
        "{usage}"
    );
}

/// `task.football.matches` resolves against the spec file (as `extends` does), else the
/// working directory; a folder in neither is an input error that `check` reports.
#[test]
fn match_folders_resolve_against_the_spec_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data/m1");
    std::fs::create_dir_all(&data).unwrap();
    for f in ["frames.csv.gz", "meta.json"] {
        std::fs::copy(
            root.join("tests/data/tracking_fixture").join(f),
            data.join(f),
        )
        .unwrap();
    }
    let specs = dir.path().join("specs");
    std::fs::create_dir_all(&specs).unwrap();
    let text = |m: &str| {
        format!("name = \"own\"\nmethods = [\"DQN\"]\nseeds = 1\n[task]\nkind = \"football_2vs2\"\n[task.football]\nmatches = [\"{m}\"]\n")
    };
    let ok = spec(&specs, "own.toml", &text("../data/m1"));
    let o = dqaas(root, &["check", ok.to_str().unwrap()], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bad = spec(&specs, "bad.toml", &text("../data/none"));
    let o = dqaas(root, &["check", bad.to_str().unwrap()], &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("relative to the spec file or to the working directory"),
        "{}",
        stderr(&o)
    );
}

/// `dqaas reproduce` reruns every committed experiment (a spec under `experiments/` with a
/// folder under `results/`) into another folder and tells, per experiment, whether every
/// job file's numbers and every table came out the same; it never writes `results/`.
#[test]
fn reproduce_reruns_committed_experiments_and_tells_what_differs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir_all(d.join("experiments/ablations")).unwrap();
    spec(d, "experiments/ablations/tiny.toml", TINY);
    // The same jobs under another name: one run computes them once and copies them.
    spec(
        d,
        "experiments/tiny_copy.toml",
        "extends = \"ablations/tiny.toml\"\nname = \"tiny_copy\"\n",
    );
    // A spec without committed results is not an experiment to reproduce.
    spec(d, "experiments/other.toml", "name = \"other\"\nseeds = 1\n");
    let run = dqaas(
        d,
        &[
            "run",
            "experiments/ablations/tiny.toml",
            "experiments/tiny_copy.toml",
        ],
        &[],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stderr(&run).contains("4 jobs copied"), "{}", stderr(&run));
    let stdout = |o: &Output| String::from_utf8_lossy(&o.stdout).into_owned();
    let plan = dqaas(d, &["reproduce", "--plan"], &[]);
    let out = stdout(&plan);
    assert!(plan.status.success(), "{out}{}", stderr(&plan));
    assert!(out.contains("tiny") && out.contains("4 jobs"), "{out}");
    assert!(out.contains("8 jobs, 4 of them distinct work"), "{out}");
    assert!(!out.lines().any(|l| l.starts_with("other")), "{out}");
    let same = dqaas(d, &["reproduce"], &[]);
    let out = stdout(&same);
    assert!(same.status.success(), "{out}{}", stderr(&same));
    assert!(
        out.starts_with("same    tiny: 4/4 jobs, table.md summary.csv summary.json"),
        "{out}"
    );
    assert!(out.contains("same    tiny_copy: 4/4 jobs"), "{out}");
    assert!(out.contains("4 jobs run, 4 copied"), "{out}");
    assert!(d.join("results/reproduced/tiny/jobs").is_dir());
    // A committed number and a committed table the code does not give.
    let mut files: Vec<PathBuf> = std::fs::read_dir(d.join("results/tiny/jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut job: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&files[0]).unwrap()).unwrap();
    let dtw = job["checkpoints"][0]["dtw"].as_f64().unwrap();
    job["checkpoints"][0]["dtw"] = serde_json::json!(dtw * 1.000001);
    std::fs::write(&files[0], job.to_string()).unwrap();
    let table = d.join("results/tiny/table.md");
    let text = std::fs::read_to_string(&table).unwrap();
    std::fs::write(&table, text.replacen("DQN", "DQfD", 1)).unwrap();
    let differ = dqaas(d, &["reproduce"], &[]);
    let out = stdout(&differ);
    assert_eq!(differ.status.code(), Some(1), "{out}");
    let id = job["config"]["id"].as_str().unwrap();
    assert!(out.starts_with("DIFFERS tiny: 3/4 jobs"), "{out}");
    assert!(out.contains(&format!("other numbers: {id}")), "{out}");
    assert!(out.contains("other table:   table.md"), "{out}");
    let refused = dqaas(d, &["reproduce", "--out", "results"], &[]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    let unknown = dqaas(d, &["reproduce", "--only", "other"], &[]);
    assert_eq!(unknown.status.code(), Some(2), "{}", stderr(&unknown));
}
