//! `dqaas bench env|dtw|update|parallel|football [--family dq|cds] [--json]`: the hot paths,
//! on one thread.

use super::CliResult;
use dqaas::bench::{
    cds_update_ms, dtw_us_per_call, env_steps_per_s, football_env_steps_per_s,
    football_read_export, parallel_jobs, update_4vs8_ms, update_ms, CdsShapes,
};

/// What to time.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Target {
    /// Chase 2vs1 steps per second (random actions, observations included).
    Env,
    /// 150 x 150 x 6 DTW alignment, microseconds per call.
    Dtw,
    /// One update of two agents on 32 episodes x 150 steps and on 32 transitions, ms.
    Update,
    /// Two quickstart jobs one after the other, then on two threads: the speed-up.
    Parallel,
    /// Reading a whole SkillCorner match (`--match`) and exporting it as CSV, seconds.
    Football,
    /// NFootball 2vs2 and 4vs8 steps per second (random actions, observations included).
    FootballEnv,
}

/// Which learner family `update` times.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Family {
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
    /// Learner family of `update`.
    #[arg(long, value_enum, default_value = "dq")]
    family: Family,
    /// Seconds to measure for.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Print one JSON object only.
    #[arg(long)]
    json: bool,
    /// The match `bench football` reads.
    #[arg(long = "match", default_value = "data/skillcorner/2417")]
    match_dir: std::path::PathBuf,
}

/// Runs the chosen measurement and prints it.
pub fn run(args: Args) -> CliResult {
    match args.target {
        Target::Env => {
            let sps = env_steps_per_s(args.seconds);
            if args.json {
                outln!("{}", serde_json::json!({ "steps_per_s": sps }))?;
            } else {
                outln!("chase 2vs1: {sps:.0} steps/s on one thread")?;
            }
        }
        Target::Dtw => {
            let (n, m, d) = (150, 150, 6);
            let us = dtw_us_per_call(n, m, d, args.seconds);
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({ "us_per_call": us, "n": n, "m": m, "d": d })
                )?;
            } else {
                outln!("DTW {n} x {m} x {d} (matrix + alignment): {us:.2} us per call")?;
            }
        }
        Target::Update if matches!(args.family, Family::Cds) => {
            let mut rows = Vec::new();
            for (name, shapes) in [
                ("4v8", CdsShapes::Football4v8),
                ("2v2", CdsShapes::Football2v2),
            ] {
                let (update, predictor) = cds_update_ms(shapes, args.seconds);
                let (k, od, sd) = shapes.dims();
                if !args.json {
                    outln!(
                        "CDS update {name} ({k} agents, obs {od}, state {sd}, 8 episodes x 86 steps): {update:.2} ms; predictor minibatch of 256: {predictor:.3} ms"
                    )?;
                }
                rows.push(serde_json::json!({
                    "preset": name, "update_ms": update, "predictor_step_256_ms": predictor
                }));
            }
            if args.json {
                outln!("{}", serde_json::Value::Array(rows))?;
            }
        }
        Target::Update => {
            let episodes = update_ms(32 * 150, args.seconds);
            let transitions = update_ms(32, args.seconds);
            let football = update_4vs8_ms(args.seconds);
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({ "episode_batch_ms": episodes, "transition_batch_ms": transitions, "football_4vs8_ms": football })
                )?;
            } else {
                outln!("update of 2 agents, 32 episodes x 150 steps: {episodes:.2} ms")?;
                outln!("update of 2 agents, 32 transitions: {transitions:.3} ms")?;
                outln!("update of 4 agents (football 4vs8, obs 64), 8 episodes x 85 steps: {football:.2} ms")?;
            }
        }
        Target::FootballEnv => {
            let two = football_env_steps_per_s(2, 2, args.seconds);
            let four = football_env_steps_per_s(4, 8, args.seconds);
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({ "football_2vs2_steps_per_s": two, "football_4vs8_steps_per_s": four })
                )?;
            } else {
                outln!("NFootball 2vs2: {two:.0} steps/s; 4vs8: {four:.0} steps/s, one thread")?;
            }
        }
        Target::Parallel => {
            let (serial, parallel) = parallel_jobs()?;
            let speedup = serial / parallel;
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({ "serial_s": serial, "parallel_s": parallel, "speedup": speedup })
                )?;
            } else {
                outln!("2 jobs one after the other: {serial:.2} s; on 2 threads: {parallel:.2} s; speed-up {speedup:.2}")?;
            }
        }
        Target::Football => {
            let (read, export, rows) = football_read_export(&args.match_dir)
                .map_err(|e| super::CliError::Input(format!("{e:#}")))?;
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({ "read_s": read, "export_s": export, "rows": rows })
                )?;
            } else {
                outln!(
                    "{}: read {read:.2} s, CSV export {export:.2} s ({rows} rows), one thread",
                    args.match_dir.display()
                )?;
            }
        }
    }
    Ok(())
}
