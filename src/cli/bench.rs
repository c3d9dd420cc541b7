//! `dqaas bench env|dtw|update|profile|parallel|football|football-env [--family dq|cds]
//! [--python PATH] [--json]`: the hot paths on one thread, the CPU they ran on and, with
//! `--python`, the Python anchors measured in the same run beside them.

use super::CliResult;
use dqaas::bench::anchor::{self, Anchors, CdsAnchor, UpdateShape};
use dqaas::bench::machine::{Cpu, MATMUL_KERNELS};
use dqaas::bench::{
    cds_update_ms, dtw_us_per_call, env_steps_per_s, football_env_steps_per_s,
    football_read_export, parallel_jobs, streaming_speedup, update_4vs8_ms, update_ms, CdsShapes,
    PARALLEL_ROUNDS,
};
use serde_json::{json, Value};

mod profile;

/// What to time.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Target {
    /// Chase 2vs1 steps per second (random actions, observations included).
    Env,
    /// 150 x 150 x 6 and 85 x 85 x 4 (football) DTW alignments, microseconds per call.
    Dtw,
    /// One update of two agents on 32 episodes x 150 steps and on 32 transitions, and of
    /// four on the football 4vs8 shapes (8 episodes x 85 steps), ms.
    Update,
    /// The episode-batch update pass by pass: FLOP, time, GFLOP/s, share of the rate gemm
    /// attains on the same matrix products. With `--family cds`: the CDS update part by
    /// part at both football shapes against gemm's rate on its products, and a job's
    /// acting and predictor training per update.
    Profile,
    /// Two quickstart jobs one after the other, then on two threads, best of five rounds
    /// each: the speed-up, beside the machine's own on a loop streaming through 1 MiB and
    /// 64 MiB.
    Parallel,
    /// Reading a whole SkillCorner match (`--match`) and exporting it as CSV, seconds.
    Football,
    /// NFootball 2vs2 and 4vs8 steps per second (random actions, observations included).
    FootballEnv,
    /// Cost against team size, football 1v1 to 11v11: environment step, acting and the
    /// DQN-family update of the attackers, with the fitted exponents; and against episode
    /// length (4vs8 at 85 and 170 steps).
    Scaling,
}

/// Which learner family `update` and `profile` time.
#[derive(Clone, Copy, clap::ValueEnum)]
enum UpdateFamily {
    /// The DQN family: two chase agents.
    Dq,
    /// CDS (QMIX): football 4vs8 and 2vs2 shapes, 8 episodes x 86 steps, and a predictor
    /// minibatch of 256.
    Cds,
}

/// Arguments of `dqaas bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The hot path to time.
    target: Target,
    /// Learner family of `update` and `profile`.
    #[arg(long, value_enum, default_value = "dq")]
    family: UpdateFamily,
    /// Seconds to measure each figure of `env`, `dtw`, `update`, `profile` and
    /// `football-env` for (`parallel` times two fixed jobs, `football` one read).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Print one JSON object only.
    #[arg(long)]
    json: bool,
    /// The match `bench football` reads.
    #[arg(long = "match", default_value = "data/skillcorner/2417")]
    match_dir: std::path::PathBuf,
    /// A Python interpreter that imports numpy, torch and dtaidistance: runs the matching
    /// anchor script (`ref_env.py`, `ref_dtw.py`, `ref_update.py`, `ref_cds_update.py`) on
    /// one thread after our measurement and prints ours, theirs and the ratio (`parallel`,
    /// `football` and `football-env` have none). Without it no anchor runs. An interpreter
    /// that cannot import the anchor's modules, or an `--anchors` folder without its
    /// script, is an error before anything is timed (exit status 2); an anchor that fails
    /// while running exits with status 1 after our figures are printed.
    #[arg(long, value_name = "PATH")]
    python: Option<std::path::PathBuf>,
    /// Folder of the anchor scripts.
    #[arg(long, value_name = "DIR", default_value = anchor::default_dir().as_os_str())]
    anchors: std::path::PathBuf,
}

/// The anchor of `target`: the modules its interpreter must import and its script.
fn anchor_of(
    target: Target,
    family: UpdateFamily,
) -> Option<(&'static [&'static str], &'static str)> {
    match (target, family) {
        (Target::Env, _) => Some((&["numpy"], anchor::ENV_SCRIPT)),
        (Target::Dtw, _) => Some((&["numpy", "dtaidistance"], anchor::DTW_SCRIPT)),
        (Target::Update | Target::Profile, UpdateFamily::Cds) => {
            Some((&["numpy", "torch"], anchor::CDS_SCRIPT))
        }
        (Target::Update | Target::Profile, _) => Some((&["torch"], anchor::UPDATE_SCRIPT)),
        (Target::Parallel | Target::Football | Target::FootballEnv | Target::Scaling, _) => None,
    }
}

/// The anchors to run, or why none run (a note printed instead of their figures), and
/// whether one that was asked for failed while running.
struct AnchorRun {
    anchors: Result<Anchors, String>,
    failed: std::cell::RefCell<Option<String>>,
}

impl AnchorRun {
    /// Checked before anything is timed: with `--python`, an interpreter that cannot
    /// import the anchor's modules or an anchor folder without its script is a bad flag.
    fn new(args: &Args) -> Result<Self, super::CliError> {
        let anchors = match (&args.python, anchor_of(args.target, args.family)) {
            (None, _) => Err(
                "not run (pass --python PATH, an interpreter that imports numpy, torch and dtaidistance, e.g. /tmp/anchors/bin/python)"
                    .to_string(),
            ),
            // `parallel`, `football` and `football-env`: nothing to run (and to show).
            (Some(_), None) => Err(String::new()),
            (Some(py), Some((modules, script))) => {
                let a = Anchors::new(py, &args.anchors);
                a.check(modules)
                    .map_err(|e| format!("--python: {e}"))
                    .and_then(|()| {
                        a.script(script).map_err(|e| {
                            let default = args.anchors == anchor::default_dir();
                            let hint = if default {
                                " (the default --anchors, relative to the current directory: pass --anchors DIR)"
                            } else {
                                ""
                            };
                            format!("--anchors {}: {e}{hint}", args.anchors.display())
                        })
                    })
                    .map_err(super::CliError::Input)?;
                Ok(a)
            }
        };
        Ok(Self {
            anchors,
            failed: Default::default(),
        })
    }

    /// `f` on the anchors, or the note; a failure is also kept for [`AnchorRun::outcome`].
    fn run<T>(&self, f: impl FnOnce(&Anchors) -> Result<T, String>) -> Result<T, String> {
        match &self.anchors {
            Ok(a) => f(a).map_err(|e| {
                self.failed.replace(Some(e.clone()));
                format!("failed: {e}")
            }),
            Err(note) => Err(note.clone()),
        }
    }

    /// An error (exit status 1) when an anchor that was asked for failed while running.
    fn outcome(&self) -> CliResult {
        match self.failed.take() {
            Some(e) => Err(super::CliError::Failed(anyhow::anyhow!(
                "the anchor failed (our figures are printed above): {e}"
            ))),
            None => Ok(()),
        }
    }
}

/// Ours beside the anchor's: `ours` and `theirs` in `unit`; `higher_is_better` for rates.
fn beside(
    what: &str,
    ours: f64,
    theirs: &Result<f64, String>,
    unit: &str,
    digits: usize,
    higher_is_better: bool,
) -> String {
    match theirs {
        Ok(t) => {
            let ratio = if higher_is_better { ours / t } else { t / ours };
            format!(
                "{what}: dqaas {ours:.digits$} {unit} | anchor {t:.digits$} {unit} | dqaas {ratio:.2}x faster"
            )
        }
        Err(note) => format!("{what}: dqaas {ours:.digits$} {unit} | anchor {note}"),
    }
}

/// `{"dqaas": ours, "anchor": theirs, "ratio": faster-by}` (anchor and ratio null without one).
fn pair(ours: f64, theirs: &Result<f64, String>, higher_is_better: bool) -> Value {
    match theirs {
        Ok(t) => {
            let ratio = if higher_is_better { ours / t } else { t / ours };
            json!({ "dqaas": ours, "anchor": t, "faster": ratio })
        }
        Err(note) => json!({ "dqaas": ours, "anchor": null, "note": note }),
    }
}

/// Runs the chosen measurement and prints it.
pub fn run(args: Args) -> CliResult {
    let cpu = Cpu::detect();
    let anchors = AnchorRun::new(&args)?;
    let mut out: Vec<String> = Vec::new();
    let mut fields = serde_json::Map::new();
    match args.target {
        Target::Env => env(&args, &anchors, &mut out, &mut fields)?,
        Target::Dtw => dtw(&args, &anchors, &mut out, &mut fields)?,
        Target::Update if matches!(args.family, UpdateFamily::Cds) => {
            cds_update(&args, &anchors, &mut out, &mut fields)?
        }
        Target::Update => dq_update(&args, &anchors, &mut out, &mut fields)?,
        Target::Profile if matches!(args.family, UpdateFamily::Cds) => {
            profile::cds(&args, &anchors, &mut out, &mut fields)?
        }
        Target::Profile => profile::dq(&args, &cpu, &anchors, &mut out, &mut fields)?,
        Target::Scaling => scaling(&args, &mut out, &mut fields),
        Target::FootballEnv => football_env(&args, &mut out, &mut fields)?,
        Target::Parallel => parallel(&mut out, &mut fields)?,
        Target::Football => football(&args, &mut out, &mut fields)?,
    }
    if args.json {
        fields.insert("cpu".into(), json!(cpu));
        fields.insert("matmul_kernels".into(), json!(MATMUL_KERNELS));
        fields.insert("kernel_level".into(), json!(dqaas::simd::level().name()));
        outln!("{}", Value::Object(fields))?;
    } else {
        outln!("{cpu}")?;
        for line in out {
            outln!("{line}")?;
        }
    }
    anchors.outcome()
}

/// `bench env`: chase 2vs1 steps per second beside numpy's.
fn env(
    args: &Args,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let sps = env_steps_per_s(args.seconds);
    let theirs = anchors.run(Anchors::env);
    out.push(beside(
        "chase 2vs1 steps/s, one thread",
        sps,
        &theirs,
        "steps/s",
        0,
        true,
    ));
    fields.insert("steps_per_s".into(), json!(sps));
    fields.insert("env".into(), pair(sps, &theirs, true));
    Ok(())
}

/// `bench dtw`: both DTW shapes beside dtaidistance's C.
fn dtw(
    args: &Args,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let shapes = [(150, 150, 6), (85, 85, 4)];
    let ours: Vec<f64> = shapes
        .iter()
        .map(|&(n, m, d)| dtw_us_per_call(n, m, d, args.seconds))
        .collect();
    let theirs = anchors.run(Anchors::dtw);
    let mut rows = Vec::new();
    for (&(n, m, d), &us) in shapes.iter().zip(&ours) {
        let row = theirs.as_ref().map_err(Clone::clone).and_then(|rows| {
            rows.iter()
                .find(|r| r.shape == (n, m, d))
                .copied()
                .ok_or_else(|| format!("has no {n} x {m} x {d} row"))
        });
        let c = row.as_ref().map(|r| r.paths_c_us).map_err(Clone::clone);
        out.push(beside(
            &format!(
                "DTW {n} x {m} x {d} (matrix + alignment) vs dtaidistance C warping_paths_fast"
            ),
            us,
            &c,
            "us",
            2,
            false,
        ));
        if let Ok(r) = &row {
            out.push(format!(
                    "  dtaidistance in the same run: C distance (no matrix) {:.1} us, pure-Python warping_paths {:.0} us",
                    r.distance_c_us, r.paths_py_us
                ));
        }
        rows.push(json!({
            "n": n, "m": m, "d": d, "us_per_call": us,
            "vs_warping_paths_fast": pair(us, &c, false),
            "anchor_distance_c_us": row.as_ref().ok().map(|r| r.distance_c_us),
            "anchor_warping_paths_py_us": row.as_ref().ok().map(|r| r.paths_py_us),
        }));
    }
    // The first row's fields at the top level, as before.
    fields.insert("us_per_call".into(), json!(ours[0]));
    for (k, v) in [("n", 150), ("m", 150), ("d", 6)] {
        fields.insert(k.into(), json!(v));
    }
    fields.insert("rows".into(), Value::Array(rows));
    Ok(())
}

/// The anchor's row of CDS preset `name`, or why there is none.
fn cds_anchor(theirs: &Result<Vec<CdsAnchor>, String>, name: &str) -> Result<CdsAnchor, String> {
    theirs.as_ref().map_err(Clone::clone).and_then(|rows| {
        rows.iter()
            .find(|r| r.preset == name)
            .cloned()
            .ok_or_else(|| format!("has no {name} row"))
    })
}

/// `bench update --family cds`: the CDS update and predictor step at both football shapes beside PyTorch.
fn cds_update(
    args: &Args,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let ours: Vec<(f64, f64)> = CdsShapes::ALL
        .iter()
        .map(|&s| cds_update_ms(s, args.seconds))
        .collect();
    let theirs = anchors.run(|a| a.cds(20));
    let mut rows = Vec::new();
    for (&shapes, &(update, predictor)) in CdsShapes::ALL.iter().zip(&ours) {
        let (name, (k, od, sd)) = (shapes.name(), shapes.dims());
        let row = cds_anchor(&theirs, name);
        let (tu, tp) = (
            row.as_ref().map(|r| r.update_ms).map_err(Clone::clone),
            row.as_ref().map(|r| r.predictor_ms).map_err(Clone::clone),
        );
        out.push(beside(
                &format!("CDS update {name} ({k} agents, obs {od}, state {sd}, 8 episodes x 86 steps; medians)"),
                update,
                &tu,
                "ms",
                2,
                false,
            ));
        out.push(beside(
            &format!("CDS predictor minibatch of 256, {name} (median)"),
            predictor,
            &tp,
            "ms",
            3,
            false,
        ));
        rows.push(json!({
            "preset": name, "update_ms": update, "predictor_step_256_ms": predictor,
            "update": pair(update, &tu, false),
            "predictor_step_256": pair(predictor, &tp, false),
        }));
    }
    fields.insert("rows".into(), Value::Array(rows));
    Ok(())
}

/// `bench update`: the DQN-family update at the episode-batch, transition-batch and football 4vs8 shapes beside PyTorch.
fn dq_update(
    args: &Args,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let episodes = update_ms(32 * 150, args.seconds);
    let transitions = update_ms(32, args.seconds);
    let football = update_4vs8_ms(args.seconds);
    // ref_update.py's bench on our shapes: observations 18 (chase) and 64
    // (football 4vs8) plus one-hot last actions.
    let shape = |episodes, steps, agents, obs, actions, reps| UpdateShape {
        episodes,
        steps,
        agents,
        obs,
        actions,
        reps,
    };
    let theirs = anchors.run(|a| {
        a.update(&[
            shape(32, 150, 2, 18, 13, 20),
            shape(32, 1, 2, 18, 13, 200),
            shape(8, 85, 4, 64, 12, 20),
        ])
    });
    let nth = |i: usize| theirs.as_ref().map(|v| v[i]).map_err(Clone::clone);
    for (i, (key, what, ours, digits)) in [
        (
            "episode_batch_ms",
            "update of 2 agents, 32 episodes x 150 steps",
            episodes,
            2,
        ),
        (
            "transition_batch_ms",
            "update of 2 agents, 32 transitions",
            transitions,
            3,
        ),
        (
            "football_4vs8_ms",
            "update of 4 agents (football 4vs8, obs 64), 8 episodes x 85 steps",
            football,
            2,
        ),
    ]
    .into_iter()
    .enumerate()
    {
        out.push(beside(
            &format!("{what} vs PyTorch"),
            ours,
            &nth(i),
            "ms",
            digits,
            false,
        ));
        fields.insert(key.into(), json!(ours));
        fields.insert(
            key.trim_end_matches("_ms").into(),
            pair(ours, &nth(i), false),
        );
    }
    Ok(())
}

/// `bench football-env`: NFootball 2vs2 and 4vs8 steps per second.
fn football_env(
    args: &Args,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let two = football_env_steps_per_s(2, 2, args.seconds);
    let four = football_env_steps_per_s(4, 8, args.seconds);
    fields.insert("football_2vs2_steps_per_s".into(), json!(two));
    fields.insert("football_4vs8_steps_per_s".into(), json!(four));
    out.push(format!(
        "NFootball 2vs2: {two:.0} steps/s; 4vs8: {four:.0} steps/s, one thread (no anchor)"
    ));
    Ok(())
}

/// `bench parallel`: two jobs one after the other and side by side, beside the machine's own speed-up.
fn parallel(out: &mut Vec<String>, fields: &mut serde_json::Map<String, Value>) -> CliResult {
    let (serial, parallel) = parallel_jobs()?;
    let speedup = serial / parallel;
    fields.insert("serial_s".into(), json!(serial));
    fields.insert("parallel_s".into(), json!(parallel));
    fields.insert("speedup".into(), json!(speedup));
    fields.insert("rounds".into(), json!(PARALLEL_ROUNDS));
    let (cached, memory) = (streaming_speedup(1), streaming_speedup(64));
    fields.insert("streaming_1mib_speedup".into(), json!(cached));
    fields.insert("streaming_64mib_speedup".into(), json!(memory));
    out.push(format!(
            "2 jobs one after the other: {serial:.2} s; on 2 threads: {parallel:.2} s; speed-up {speedup:.2} (best of {PARALLEL_ROUNDS} rounds each)"
        ));
    out.push(format!(
            "  this machine's own speed-up on a loop streaming through 1 MiB (cache): {cached:.2}; through 64 MiB (memory): {memory:.2}"
        ));
    Ok(())
}

/// `bench football`: reading and exporting a whole match.
fn football(
    args: &Args,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let (read, export, rows) = football_read_export(&args.match_dir)
        .map_err(|e| super::CliError::Input(format!("{e:#}")))?;
    fields.insert("read_s".into(), json!(read));
    fields.insert("export_s".into(), json!(export));
    fields.insert("rows".into(), json!(rows));
    out.push(format!(
        "{}: read {read:.2} s, CSV export {export:.2} s ({rows} rows), one thread",
        args.match_dir.display()
    ));
    Ok(())
}

/// Team sizes `bench scaling` measures, from one a side to the full game.
const TEAM_SIZES: [(usize, usize); 6] = [(1, 1), (2, 2), (4, 4), (4, 8), (8, 8), (11, 11)];

/// `bench scaling`: a row per team size and episode length, then the exponents of each
/// cost in the number of players (environment, acting) and of learners (update).
fn scaling(
    args: &Args,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, serde_json::Value>,
) {
    use dqaas::bench::{power_law_exponent, team_scaling};
    let mut rows: Vec<_> = TEAM_SIZES
        .iter()
        .map(|&(a, d)| team_scaling(a, d, 85, args.seconds))
        .collect();
    rows.push(team_scaling(4, 8, 170, args.seconds));
    out.push("attackers v defenders, episode steps: env step us / acting step us (8 episodes) / update ms (8 episodes), one thread".into());
    for r in &rows {
        out.push(format!(
            "  {:>2}v{:<2} {:>3} steps: {:8.3} / {:8.2} / {:8.2}",
            r.attackers, r.defenders, r.episode_len, r.env_us, r.acting_us, r.update_ms
        ));
    }
    let by_size = &rows[..TEAM_SIZES.len()];
    let fit = |x: &dyn Fn(&dqaas::bench::ScalingRow) -> f64,
               y: &dyn Fn(&dqaas::bench::ScalingRow) -> f64| {
        power_law_exponent(&by_size.iter().map(|r| (x(r), y(r))).collect::<Vec<_>>())
    };
    let players = |r: &dqaas::bench::ScalingRow| (r.attackers + r.defenders) as f64;
    let learners = |r: &dqaas::bench::ScalingRow| r.attackers as f64;
    let env = fit(&players, &|r| r.env_us);
    let acting = fit(&players, &|r| r.acting_us);
    let update = fit(&players, &|r| r.update_ms);
    let per_learner = fit(&learners, &|r| r.update_ms);
    let length = rows[TEAM_SIZES.len()].update_ms / rows[3].update_ms;
    out.push(format!(
        "exponents in players: env {env:.2}, acting {acting:.2}, update {update:.2} (update in learners: {per_learner:.2}); update at 170 steps / 85 steps: {length:.2}"
    ));
    fields.insert("rows".into(), serde_json::json!(rows));
    fields.insert(
        "exponents".into(),
        serde_json::json!({"env": env, "acting": acting, "update": update, "update_in_learners": per_learner, "update_length_ratio": length}),
    );
}
