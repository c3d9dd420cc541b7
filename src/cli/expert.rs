//! `dqaas expert chase ...`: train the chase DQN expert for long, with a learning curve,
//! snapshots to resume from, and the finished networks installed where the runner finds
//! them.

use super::{CliError, CliResult};
use dqaas::tasks::chase::env::Observation;
use dqaas::tasks::chase::training::{expert_file, experts_dir, train_chase_expert, ExpertOutput};
use dqaas::tasks::chase::ChaseSpec;
use std::path::PathBuf;

/// Which expert to train.
#[derive(clap::Subcommand)]
pub enum Command {
    /// The chase 2vs1 DQN expert (both predators and the prey learn).
    Chase(ChaseArgs),
}

/// The observation of the expert's agents.
#[derive(Clone, Copy, clap::ValueEnum)]
enum ObservationArg {
    /// Ours: the frame towards the target.
    Ours,
    /// The reference environment's: the frame of the own position angle.
    Reference,
}

/// Arguments of `dqaas expert chase`.
#[derive(clap::Args)]
pub struct ChaseArgs {
    /// Training steps (environment steps of the three agents together).
    #[arg(long)]
    steps: usize,
    /// Directory of the learning curve (curve.csv, curve.png), the snapshots and the
    /// final networks (expert.bpk, expert.json). Rerun the same command to resume.
    #[arg(long)]
    out: PathBuf,
    /// Seed (the demonstrations' seed, `demos.seed`, when the runner uses the expert).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Mobility ratio of the source environment (`task.chase.source_ratio`).
    #[arg(long, default_value_t = 1.2)]
    ratio: f64,
    /// Time limit in steps (`task.chase.max_steps`).
    #[arg(long, default_value_t = 300)]
    max_steps: usize,
    /// Observation (`task.chase.observation`).
    #[arg(long, value_enum, default_value_t = ObservationArg::Ours)]
    observation: ObservationArg,
    /// A capture cancels the exit penalties of the same step (`task.chase.capture_wins`).
    #[arg(long)]
    capture_wins: bool,
    /// Steps between learning-curve points (a multiple of 8).
    #[arg(long, default_value_t = 100_000)]
    log_every: usize,
    /// Steps between snapshots (a multiple of --log-every).
    #[arg(long, default_value_t = 1_000_000)]
    snapshot_every: usize,
    /// Where to install the finished networks as `<key>.bpk` for the runner (default:
    /// data/experts/chase, or $DQAAS_DATA/experts/chase).
    #[arg(long)]
    install: Option<PathBuf>,
}

/// Trains (or resumes) the expert, then writes and installs it.
pub fn run(cmd: Command) -> CliResult {
    let Command::Chase(args) = cmd;
    if !(args.ratio.is_finite() && args.ratio > 0.0) {
        return Err(CliError::Input(format!(
            "--ratio: expected a positive number, found {}",
            args.ratio
        )));
    }
    if args.max_steps == 0 {
        return Err(CliError::Input(
            "--max-steps: expected at least 1, found 0".into(),
        ));
    }
    let spec = ChaseSpec {
        source_ratio: args.ratio,
        max_steps: args.max_steps,
        observation: match args.observation {
            ObservationArg::Ours => Observation::Ours,
            ObservationArg::Reference => Observation::Reference,
        },
        capture_wins: args.capture_wins,
        ..ChaseSpec::default()
    };
    let out = ExpertOutput {
        dir: args.out.clone(),
        log_every: args.log_every,
        snapshot_every: args.snapshot_every,
    };
    out.check().map_err(CliError::Input)?;
    std::fs::create_dir_all(&out.dir).map_err(|e| {
        CliError::Input(format!(
            "--out {}: cannot create it: {e}",
            out.dir.display()
        ))
    })?;
    let cfg = spec.env(spec.source_ratio);
    let (expert, report) = train_chase_expert(cfg, args.steps, args.seed, Some(&out), &mut |n| {
        eprintln!("{n}")
    })?;
    let json = serde_json::to_string_pretty(&report).map_err(anyhow::Error::from)?;
    let install = args.install.unwrap_or_else(experts_dir);
    let installed = expert_file(&install, &report.key);
    for file in [out.dir.join("expert.bpk"), installed.clone()] {
        expert.save_file(&file)?;
        dqaas::fsio::write_atomic(&file.with_extension("json"), json.as_bytes())
            .map_err(|e| CliError::Failed(anyhow::anyhow!("writing {}: {e}", file.display())))?;
    }
    let e = &report.eval;
    outln!(
        "trained the DQN expert {} for {} steps ({:.0} s here, resumed from step {}): greedy capture rate {:.2}, mean length {:.1} steps on {} random initial states",
        report.key,
        report.steps,
        report.seconds,
        report.resumed_from,
        e.reward,
        e.length,
        e.episodes
    )?;
    if let Some(p) = report.curve.last() {
        outln!(
            "last curve point (step {}): training capture rate {:.3}, mean length {:.1}, returns predator {:.3} prey {:.3}",
            p.step, p.capture_rate, p.mean_length, p.predator_return, p.prey_return
        )?;
    }
    outln!(
        "wrote {}/{{curve.csv,curve.png,expert.bpk,expert.json}}; installed {} (the runner uses it for specs with these settings and demos.seed = {})",
        out.dir.display(),
        installed.display(),
        args.seed
    )?;
    Ok(())
}
