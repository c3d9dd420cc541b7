//! `dqaas bench env|dtw [--json]`: the hot paths, on one thread.

use super::CliResult;
use dqaas::bench::{dtw_us_per_call, env_steps_per_s};

/// What to time.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Target {
    /// Chase 2vs1 steps per second (random actions, observations included).
    Env,
    /// 150 x 150 x 6 DTW alignment, microseconds per call.
    Dtw,
}

/// Arguments of `dqaas bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The hot path to time.
    target: Target,
    /// Seconds to measure for.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Print one JSON object only.
    #[arg(long)]
    json: bool,
}

/// Runs the chosen measurement and prints it.
pub fn run(args: Args) -> CliResult {
    match args.target {
        Target::Env => {
            let sps = env_steps_per_s(args.seconds);
            if args.json {
                println!("{}", serde_json::json!({ "steps_per_s": sps }));
            } else {
                println!("chase 2vs1: {sps:.0} steps/s on one thread");
            }
        }
        Target::Dtw => {
            let (n, m, d) = (150, 150, 6);
            let us = dtw_us_per_call(n, m, d, args.seconds);
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({ "us_per_call": us, "n": n, "m": m, "d": d })
                );
            } else {
                println!("DTW {n} x {m} x {d} (matrix + alignment): {us:.2} us per call");
            }
        }
    }
    Ok(())
}
