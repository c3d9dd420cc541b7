//! `dqaas expert chase ...`: train the chase DQN expert for long, with a learning curve,
//! snapshots to resume from, and the finished networks installed where the runner finds
//! them; `dqaas expert play ...`: cross-play any chase policies.

use super::{CliError, CliResult};
use dqaas::tasks::chase::crossplay::{cross_play, Player};
use dqaas::tasks::chase::env::Observation;
use dqaas::tasks::chase::learned::LearnedChase;
use dqaas::tasks::chase::training::{expert_file, experts_dir, train_chase_expert, ExpertOutput};
use dqaas::tasks::chase::ChaseSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// Which expert to train.
#[derive(clap::Subcommand)]
pub enum Command {
    /// The chase 2vs1 DQN expert (both predators and the prey learn).
    Chase(ChaseArgs),
    /// Plays chase predators against a prey (either an expert's networks, scripted,
    /// random, idle, pursuit or flee) and reports how the episodes end.
    Play(PlayArgs),
}

/// A chase policy for one role.
#[derive(Clone, Copy, clap::ValueEnum)]
enum PlayerArg {
    /// The networks of `--expert` (default: the committed expert).
    Expert,
    /// The scripted expert.
    Scripted,
    /// A random action every step.
    Random,
    /// No acceleration.
    Idle,
    /// Always action 0, straight at the target.
    Pursuit,
    /// Always action 6, straight away from the target.
    Flee,
}

/// Arguments of `dqaas expert play`.
#[derive(clap::Args)]
pub struct PlayArgs {
    /// Who acts for the two predators.
    #[arg(long, value_enum)]
    predators: PlayerArg,
    /// Who acts for the prey.
    #[arg(long, value_enum)]
    prey: PlayerArg,
    /// Mobility ratio (predator / prey speed).
    #[arg(long, default_value_t = 1.1)]
    ratio: f64,
    /// Episodes, from random initial states.
    #[arg(long, default_value_t = 300)]
    episodes: usize,
    /// Seed of the initial states and of the random players.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Time limit in steps.
    #[arg(long, default_value_t = 300)]
    max_steps: usize,
    /// The expert's networks (a `.bpk` file; default: the one committed expert in
    /// data/experts/chase).
    #[arg(long)]
    expert: Option<PathBuf>,
    /// Print JSON instead of a line.
    #[arg(long)]
    json: bool,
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

/// Runs an expert command.
pub fn run(cmd: Command) -> CliResult {
    match cmd {
        Command::Chase(args) => chase(args),
        Command::Play(args) => play(args),
    }
}

/// The committed chase expert's file: the one `.bpk` in the experts folder.
fn committed_expert() -> Result<PathBuf, CliError> {
    let dir = experts_dir();
    let found: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| CliError::Input(format!("{}: {e}; give --expert FILE", dir.display())))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "bpk"))
        .collect();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        _ => Err(CliError::Input(format!(
            "{} holds {} expert files; choose one with --expert FILE",
            dir.display(),
            found.len()
        ))),
    }
}

/// Plays the two roles against each other and prints how the episodes ended.
fn play(args: PlayArgs) -> CliResult {
    if !(args.ratio.is_finite() && args.ratio > 0.0) {
        return Err(CliError::Input(format!(
            "--ratio: expected a positive number, found {}",
            args.ratio
        )));
    }
    if args.episodes == 0 || args.max_steps == 0 {
        return Err(CliError::Input(
            "--episodes and --max-steps: expected at least 1".into(),
        ));
    }
    let player = |arg: PlayerArg, stream: u64| -> Result<Player, CliError> {
        Ok(match arg {
            PlayerArg::Expert => {
                let file = match &args.expert {
                    Some(f) => f.clone(),
                    None => committed_expert()?,
                };
                let nets = LearnedChase::load_file(&file)
                    .map_err(|e| CliError::Input(format!("--expert {}: {e:#}", file.display())))?;
                Player::Learned(Box::new(nets))
            }
            PlayerArg::Scripted => Player::Scripted,
            PlayerArg::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
                rng.set_stream(stream);
                Player::Random(Box::new(rng))
            }
            PlayerArg::Idle => Player::Idle,
            PlayerArg::Pursuit => Player::Pursuit,
            PlayerArg::Flee => Player::Flee,
        })
    };
    let (mut predators, mut prey) = (player(args.predators, 1)?, player(args.prey, 2)?);
    let spec = ChaseSpec {
        max_steps: args.max_steps,
        ..ChaseSpec::default()
    };
    let r = cross_play(
        spec.env(args.ratio),
        &mut predators,
        &mut prey,
        args.episodes,
        args.seed,
    );
    if args.json {
        let json = serde_json::to_string_pretty(&r).map_err(anyhow::Error::from)?;
        return outln!("{json}");
    }
    outln!(
        "ratio {}: {} episodes: capture {:.2}, predator exit {:.2}, prey exit {:.2}, time-out {:.2}, mean length {:.1} steps",
        args.ratio, r.episodes, r.capture, r.predator_exit, r.prey_exit, r.timeout, r.mean_length
    )
}

/// Trains (or resumes) the expert, then writes and installs it.
fn chase(args: ChaseArgs) -> CliResult {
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
