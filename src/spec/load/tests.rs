//! Loading specs in-process: every check's error names the file, line, key or layer it
//! blames, and the layers apply in order.

use super::*;

/// A valid spec of three lines: what each case adds to comes after line 3.
const MINI: &str = "name = \"t\"\nmethods = [\"DQN\", \"DQAAS\"]\nseeds = 2\n";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn sets(sets: &[&str]) -> Vec<String> {
    sets.iter().map(|s| s.to_string()).collect()
}

/// Loads `text` as `bad.toml` with `--set`s; the file's path and the error.
fn error_of(text: &str, set: &[&str]) -> (PathBuf, SpecError) {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.toml", text);
    let e = load(Some(&p), &sets(set)).expect_err(text);
    (p, e)
}

/// The error's file, place and key.
fn placed(e: &SpecError) -> (Option<&Path>, Option<(usize, usize)>, Option<&str>) {
    (e.file.as_deref(), e.at, e.key.as_deref())
}

#[test]
fn a_small_spec_and_the_quickstart_load_with_every_jobs_settings() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "ok.toml", MINI);
    let loaded = load(Some(&p), &[]).unwrap();
    assert_eq!(loaded.file, p);
    assert_eq!(loaded.spec.methods, ["DQN", "DQAAS"]);
    assert_eq!((loaded.points.len(), loaded.warnings.len()), (1, 0));
    assert!(loaded.settings(&loaded.points[0], "DQAAS").is_ok());
    let quick = load(None, &[]).unwrap();
    assert_eq!(quick.file, Path::new(QUICKSTART_NAME));
    assert_eq!(quick.spec.name, "quickstart");
}

#[test]
fn unknown_and_moved_keys_are_placed_with_a_hint() {
    let (p, e) = error_of(&format!("{MINI}[train]\npretrain_update = 5\n"), &[]);
    assert_eq!(
        placed(&e),
        (
            Some(p.as_path()),
            Some((5, 1)),
            Some("train.pretrain_update")
        )
    );
    assert!(
        e.message.starts_with("unknown key; expected one of: ") && e.message.contains("lr"),
        "{}",
        e.message
    );
    assert_eq!(e.hint.as_deref(), Some("did you mean `pretrain_updates`?"));
    assert_eq!(e.spec.as_deref(), Some(p.as_path()));
    assert!(!e.to_string().contains("in spec"), "{e}");

    let (p, e) = error_of(&format!("{MINI}[task]\nsource_ratio = 1.3\n"), &[]);
    assert_eq!(
        placed(&e),
        (Some(p.as_path()), Some((5, 1)), Some("task.source_ratio"))
    );
    assert_eq!(
        e.message,
        "this key moved to `task.chase.source_ratio` (task-specific keys live in their task's table)"
    );
    assert_eq!(
        e.hint.as_deref(),
        Some("write it as `task.chase.source_ratio`, e.g. under a `[task.chase]` header")
    );
}

#[test]
fn wrong_values_say_what_was_expected_and_found() {
    let (p, e) = error_of(&format!("{MINI}[task]\nkind = \"chase\"\n"), &[]);
    assert_eq!(
        placed(&e),
        (Some(p.as_path()), Some((5, 1)), Some("task.kind"))
    );
    assert_eq!(
        e.message,
        "expected one of chase_2vs1, football_2vs2, football_4vs8, found \"chase\""
    );
    assert_eq!(e.hint.as_deref(), Some("did you mean \"chase_2vs1\"?"));

    let (_, e) = error_of(&format!("{MINI}[train]\ntarget_steps = -5\n"), &[]);
    assert_eq!(
        (e.at, e.key.as_deref()),
        (Some((5, 1)), Some("train.target_steps"))
    );
    assert_eq!(e.message, "expected a whole number >= 0, found -5");
    assert_eq!(e.hint, None);

    // `seeds` says what it expects in its own words (`#[serde(expecting)]`).
    let (_, e) = error_of("name = \"t\"\nmethods = [\"DQN\"]\nseeds = \"five\"\n", &[]);
    assert_eq!((e.at, e.key.as_deref()), (Some((3, 1)), Some("seeds")));
    assert_eq!(
        e.message,
        "expected a seed count (a whole number >= 1) or a list of seed indices (whole numbers >= 0), found \"five\""
    );
}

#[test]
fn methods_and_overrides_must_exist() {
    let (p, e) = error_of("name = \"t\"\nmethods = [\"DQAAS\", \"DQASS\"]\n", &[]);
    assert_eq!(
        placed(&e),
        (Some(p.as_path()), Some((2, 1)), Some("methods"))
    );
    assert_eq!(
        e.message,
        format!(
            "method 2 is \"DQASS\", which does not exist; expected one of {}",
            MethodName::list()
        )
    );
    assert_eq!(e.hint.as_deref(), Some("did you mean \"DQAS\"?"));

    let (_, e) = error_of("name = \"t\"\nmethods = []\n", &[]);
    assert_eq!((e.at, e.key.as_deref()), (Some((2, 1)), Some("methods")));
    assert_eq!(
        e.message,
        "expected at least one method, found an empty list"
    );

    let (_, e) = error_of(&format!("{MINI}[overrides.DQNN]\nloss.sup = 2.0\n"), &[]);
    assert_eq!(
        (e.at, e.key.as_deref()),
        (Some((4, 1)), Some("overrides.DQNN"))
    );
    assert_eq!(e.message, "overrides for \"DQNN\", which is not a method");
    assert_eq!(e.hint.as_deref(), Some("did you mean [overrides.DQN]?"));
}

#[test]
fn overrides_apply_to_their_method_and_are_warned_about_only_where_written() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "o.toml",
        &format!("{MINI}[overrides.DQAAS]\nloss.sup = 2.5\n[overrides.DQAS]\nloss.sup = 3.0\n"),
    );
    let loaded = load(Some(&p), &[]).unwrap();
    let point = &loaded.points[0];
    assert_eq!(loaded.settings(point, "DQAAS").unwrap().loss.sup, 2.5);
    assert_eq!(
        loaded.settings(point, "DQN").unwrap().loss.sup,
        loaded.spec.loss.sup
    );
    assert_eq!(
        loaded.warnings,
        [format!(
            "[overrides.DQAS] is ignored: DQAS is not in `methods` (DQN, DQAAS) of {}",
            p.display()
        )]
    );
    // A base's overrides for methods this spec does not run are expected.
    let base = write(
        dir.path(),
        "base.toml",
        "[overrides.DQAS]\nloss.sup = 3.0\n",
    );
    let child = write(
        dir.path(),
        "child.toml",
        &format!("extends = \"{}\"\n{MINI}", base.display()),
    );
    assert_eq!(
        load(Some(&child), &[]).unwrap().warnings,
        Vec::<String>::new()
    );
}

#[test]
fn a_spec_of_too_many_jobs_is_refused_with_its_count() {
    let dir = tempfile::tempdir().unwrap();
    let swept = write(
        dir.path(),
        "s.toml",
        "name = \"t\"\nmethods = [\"DQN\", \"DQAAS\"]\nseeds = 5\n[sweep]\n\"loss.sup\" = [0.0, 1.0, 2.0]\n",
    );
    assert_eq!(load_limited(Some(&swept), &[], 30).unwrap().points.len(), 3);
    let e = load_limited(Some(&swept), &[], 29).unwrap_err();
    assert_eq!((e.at, e.key.as_deref()), (Some((4, 1)), Some("sweep")));
    assert_eq!(
        e.message,
        "this spec expands to 30 jobs (2 methods x 5 seeds x 3 sweep points: loss.sup: 3), more than the limit of 29"
    );
    assert_eq!(
        e.hint.as_deref(),
        Some("fewer seeds or sweep values, or raise the limit with --max-jobs N")
    );
    let listed = write(
        dir.path(),
        "l.toml",
        "name = \"t\"\nmethods = [\"DQN\", \"DQAAS\"]\nseeds = [3, 7, 9]\n",
    );
    assert!(load_limited(Some(&listed), &[], 6).is_ok());
    let e = load_limited(Some(&listed), &[], 5).unwrap_err();
    assert_eq!((e.at, e.key.as_deref()), (Some((3, 1)), Some("seeds")));
    assert_eq!(
        e.message,
        "this spec expands to 6 jobs (2 methods x 3 seeds x 1 sweep points), more than the limit of 5"
    );
}

#[test]
fn seeds_must_be_distinct_and_names_one_plain_folder() {
    for seeds in ["0", "[]"] {
        let (_, e) = error_of(
            &format!("name = \"t\"\nmethods = [\"DQN\"]\nseeds = {seeds}\n"),
            &[],
        );
        assert_eq!((e.at, e.key.as_deref()), (Some((3, 1)), Some("seeds")));
        assert_eq!(e.message, "expected at least one seed");
    }
    let (_, e) = error_of(
        "name = \"t\"\nmethods = [\"DQN\"]\nseeds = [1, 2, 2]\n",
        &[],
    );
    assert_eq!(
        e.message,
        "seed index 2 is listed twice; expected distinct seed indices (each is one job per method and sweep point)"
    );
    let (_, e) = error_of("name = \"a/b\"\nmethods = [\"DQN\"]\n", &[]);
    assert_eq!((e.at, e.key.as_deref()), (Some((1, 1)), Some("name")));
    assert_eq!(
        e.message,
        "expected a plain experiment name, one folder under --out, found \"a/b\""
    );
    assert!(e.hint.unwrap().contains("not `cache`"));
    for (name, plain) in [
        ("x", true),
        ("t+train.lr=0.5", true),
        ("cache", false),
        ("a/b", false),
        ("a\\b", false),
        ("..", false),
        (".", false),
        ("/x", false),
        ("", false),
    ] {
        assert_eq!(is_plain_name(name), plain, "{name:?}");
    }
}

#[test]
fn an_empty_spec_file_is_refused_and_says_what_it_would_run() {
    let defaults = Spec::default();
    let jobs = defaults.methods.len() * defaults.seeds.indices().len();
    for text in ["", "# only a comment\n"] {
        let (p, e) = error_of(text, &[]);
        assert_eq!(placed(&e), (Some(p.as_path()), None, None));
        assert_eq!(
            e.message,
            format!(
                "the spec is empty, so it would run every default: {jobs} jobs of {} target steps each; write the keys you want (experiments/quickstart.toml is a small example)",
                defaults.train.target_steps
            )
        );
        assert_eq!(
            e.hint.as_deref(),
            Some("`dqaas run` without a spec runs the quickstart")
        );
    }
}

#[test]
fn set_values_are_blamed_on_their_argument_and_make_their_own_experiment() {
    let (p, e) = error_of(MINI, &["train.lr=-1"]);
    assert_eq!(placed(&e), (None, None, Some("train.lr")));
    assert_eq!(e.origin.as_deref(), Some("--set train.lr=-1"));
    assert_eq!(
        e.to_string(),
        format!(
            "--set train.lr=-1: key `train.lr`: expected a positive number, found -1\n  in spec {}",
            p.display()
        )
    );
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "s.toml", &format!("{MINI}[train]\nlr = 0.01\n"));
    let loaded = load(Some(&p), &sets(&["train.lr=0.5"])).unwrap();
    assert_eq!(loaded.spec.train.lr, 0.5);
    assert_eq!(loaded.spec.name, "t+train.lr=0.5");
    assert!(
        loaded.warnings[0].starts_with("results go to \"t+train.lr=0.5\", not \"t\""),
        "{:?}",
        loaded.warnings
    );
    let named = load(Some(&p), &sets(&["train.lr=0.5", "name=x"])).unwrap();
    assert_eq!((named.spec.name.as_str(), named.warnings.len()), ("x", 0));
}

#[test]
fn sweep_and_override_values_are_blamed_on_their_entry() {
    let (p, e) = error_of(&format!("{MINI}[sweep]\n\"train.lr\" = [0.1, -1.0]\n"), &[]);
    assert_eq!(
        placed(&e),
        (Some(p.as_path()), Some((5, 1)), Some("train.lr"))
    );
    assert_eq!(
        e.origin.as_deref(),
        Some("[sweep] entry `train.lr`, value -1.0")
    );
    let (p, e) = error_of(&format!("{MINI}[overrides.DQAAS]\ntrain.lr = -1.0\n"), &[]);
    assert_eq!(
        placed(&e),
        (Some(p.as_path()), Some((5, 1)), Some("train.lr"))
    );
    assert_eq!(e.origin.as_deref(), Some("[overrides.DQAAS]"));
}

#[test]
fn a_bases_value_is_blamed_on_the_base_and_names_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let base = write(dir.path(), "base.toml", "[train]\nlr = -1.0\n");
    // The second child writes the value's table inline: the blame goes to the file the
    // value came from, not to the last file that writes its table.
    for (name, extra) in [
        ("child.toml", ""),
        ("inline.toml", "train = { gamma = 0.3 }\n"),
    ] {
        let child = write(
            dir.path(),
            name,
            &format!("extends = \"base.toml\"\n{MINI}{extra}"),
        );
        let e = load(Some(&child), &[]).unwrap_err();
        assert_eq!(
            placed(&e),
            (Some(base.as_path()), Some((2, 1)), Some("train.lr"))
        );
        assert_eq!(e.spec.as_deref(), Some(child.as_path()));
        assert!(
            e.to_string()
                .ends_with(&format!("\n  in spec {}", child.display())),
            "{e}"
        );
    }
}

#[test]
fn extends_chains_layer_in_order_and_refuse_cycles_and_missing_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "common.toml", "[train]\nlr = 0.5\ngamma = 0.25\n");
    write(
        d,
        "task_base.toml",
        "extends = \"common.toml\"\n[task.chase]\ntarget_ratio = 1.05\n[train]\ngamma = 0.3\n",
    );
    write(
        d,
        "method_base.toml",
        "extends = \"common.toml\"\n[loss]\nsup = 7.0\n[train]\nlr = 0.02\n",
    );
    let both = write(
        d,
        "both.toml",
        &format!("extends = [\"task_base.toml\", \"method_base.toml\"]\n{MINI}"),
    );
    let spec = load(Some(&both), &[]).unwrap().spec;
    // `common` is layered once, first, so it cannot undo the task base.
    assert_eq!(
        (spec.train.gamma, spec.train.lr, spec.loss.sup),
        (0.3, 0.02, 7.0)
    );
    assert_eq!(spec.task.chase.unwrap().target_ratio, 1.05);

    let refused = |text: &str| {
        let p = write(d, "x.toml", text);
        let e = load(Some(&p), &[]).unwrap_err();
        assert_eq!(
            placed(&e),
            (Some(p.as_path()), Some((1, 1)), Some("extends"))
        );
        e.message
    };
    assert_eq!(
        refused("extends = \"missing.toml\"\n"),
        format!(
            "expected an existing spec file, found {} (no such file)",
            d.join("missing.toml").display()
        )
    );
    assert_eq!(
        refused("extends = \"x.toml\"\n"),
        format!(
            "{} is already in the extends chain (a cycle)",
            d.join("x.toml").display()
        )
    );
    // The same file spelt another way is the same file.
    std::fs::create_dir_all(d.join("sub")).unwrap();
    assert_eq!(
        refused("extends = \"sub/../x.toml\"\n"),
        format!(
            "{} is already in the extends chain (a cycle)",
            d.join("sub/../x.toml").display()
        )
    );
    assert_eq!(
        refused("extends = 5\n"),
        "expected a file path string or a list of them, found 5"
    );
    assert_eq!(
        refused("extends = [\"common.toml\", 3]\n"),
        "expected a list of file path strings, found 3 in it"
    );
    let e = load(Some(&d.join("none.toml")), &[]).unwrap_err();
    assert!(e.message.starts_with("cannot read the spec: "), "{e}");
    let e = load(Some(&write(d, "y.toml", "name = \"x\"\n[loss\n")), &[]).unwrap_err();
    assert!(e.message.starts_with("invalid TOML: "), "{e}");
}

#[test]
fn set_values_use_toml_syntax() {
    assert_eq!(parse_set("loss.sup=5").unwrap().1, toml::Value::Integer(5));
    assert_eq!(
        parse_set("a.b = [1, 2]").unwrap(),
        ("a.b".into(), toml::Value::Array(vec![1.into(), 2.into()]))
    );
    assert_eq!(
        parse_set("demos.expert=scripted").unwrap().1,
        toml::Value::String("scripted".into())
    );
    for (set, message) in [
        ("novalue", "expected key.path=value"),
        ("=5", "expected a dotted key path before '='"),
        ("a..b=1", "expected a dotted key path before '='"),
    ] {
        let e = parse_set(set).unwrap_err();
        assert_eq!(e.message, message, "{set}");
        assert_eq!(e.origin, Some(format!("--set {set}")));
    }
}

#[test]
fn an_override_runs_name_is_one_folder_cut_with_a_hash_when_long() {
    let kv = |k: &str, v: &str| (k.to_string(), v.to_string());
    assert_eq!(
        overridden_name("t", &[kv("train.lr", "0.5")]),
        "t+train.lr=0.5"
    );
    assert_eq!(
        overridden_name("t", &[kv("a", "x y/z"), kv("b", "1")]),
        "t+a=x_y_z,b=1"
    );
    // 80 characters stay whole; 81 are cut to 64 and a hash of the whole.
    let whole = overridden_name("t", &[kv("k", &"v".repeat(78))]);
    assert_eq!(whole.len(), 2 + 80);
    let long = [kv("k", &"v".repeat(79))];
    let slug = format!("k={}", "v".repeat(79));
    let hash = blake3::hash(slug.as_bytes()).to_hex();
    assert_eq!(
        overridden_name("t", &long),
        format!("t+{}-{}", &slug[..64], &hash[..8])
    );
    assert_eq!(
        // `--set`s come after any `DQAAS_*` variable, trimmed; one without `=` is not one.
        overrides(&sets(&[" train.lr = 0.5 ", "no_equals"]), &spec_sections()).pop(),
        Some(kv("train.lr", "0.5"))
    );
}

#[test]
fn data_folders_resolve_against_the_spec_file_when_they_are_there() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("exp")).unwrap();
    std::fs::create_dir_all(dir.path().join("data/x")).unwrap();
    let base = dir.path().join("exp");
    let want = dir.path().join("data/x").display().to_string();
    assert_eq!(spec_relative(&base, "../data/x"), want);
    assert_eq!(spec_relative(dir.path(), "./data/../data/x"), want);
    assert_eq!(spec_relative(&base, "missing"), "missing");
    assert_eq!(spec_relative(Path::new(""), "data/x"), "data/x");
    assert_eq!(spec_relative(&base, &want), want);
    // An absolute path is taken as written, even where it could be shortened.
    let long = format!("{}/exp/../data/x", dir.path().display());
    assert_eq!(spec_relative(&base, &long), long);
    // A `..` with nothing before it to cancel stays.
    let here = std::env::current_dir().unwrap();
    let crate_dir = here.file_name().unwrap().to_str().unwrap();
    assert_eq!(
        spec_relative(Path::new(".."), &format!("{crate_dir}/src")),
        format!("../{crate_dir}/src")
    );
    // A relative base keeps the path relative to the working directory.
    assert_eq!(spec_relative(Path::new("src"), "../src/spec"), "src/spec");
}

#[test]
fn the_resolved_spec_leaves_out_what_its_methods_and_task_do_not_use() {
    let dir = tempfile::tempdir().unwrap();
    let dq = load(Some(&write(dir.path(), "dq.toml", MINI)), &[])
        .unwrap()
        .to_toml();
    assert!(
        dq.starts_with("# [cds] left out: it does not apply (no CDS method)\n"),
        "{dq}"
    );
    assert!(!dq.contains("\n[cds]") && dq.contains("\n[replay]") && dq.contains("\n[network]"));
    assert!(dq.contains("episodes = "));
    let cds = load(
        Some(&write(
            dir.path(),
            "cds.toml",
            "name = \"c\"\nmethods = [\"CDS\"]\n",
        )),
        &[],
    )
    .unwrap()
    .to_toml();
    for note in ["[network]", "[replay]"] {
        let line = format!("# {note} left out: it does not apply (no DQN-family method)\n");
        assert_eq!(cds.matches(&line).count(), 1, "{cds}");
        assert!(!cds.contains(&format!("\n{note}\n")), "{cds}");
    }
    assert!(
        cds.contains("\n[cds]\n") && !cds.contains("\n\n\n"),
        "{cds}"
    );
    let football = load(Some(Path::new("experiments/football_2vs2_quick.toml")), &[])
        .unwrap()
        .to_toml();
    assert!(
        football.contains(
            "# demos.episodes left out: it does not apply (football: the sequences of the matches)\n"
        ),
        "{football}"
    );
    assert!(!football.contains("\nepisodes = "), "{football}");
    assert!(
        football.contains("\n[demos]\n"),
        "the rest of [demos] stays: {football}"
    );
}

#[test]
fn the_quickstarts_values_are_placed_in_the_quickstart() {
    let e = load(None, &sets(&["task.kind=football_2vs2"])).unwrap_err();
    assert_eq!(
        placed(&e),
        (
            Some(Path::new(QUICKSTART_NAME)),
            Some((10, 1)),
            Some("task.chase")
        )
    );
    assert_eq!(e.origin, None);
    assert_eq!(
        e.message,
        "this table is for the task chase_2vs1, but task.kind = \"football_2vs2\""
    );
}
