//! `dqaas demos chase ...`: record a demonstration dataset.

use super::{CliError, CliResult};
use dqaas::demo::expert::ScriptedChase;
use dqaas::demo::format;
use dqaas::demo::record::{record_chase, SplitSizes};
use dqaas::env::chase::ChaseConfig;
use std::path::PathBuf;

/// Which demonstration set to record.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Chase 2vs1 demonstrations recorded in the source environment.
    Chase(ChaseArgs),
}

/// The expert that acts in the source environment.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Expert {
    /// Hand-written interception (predators) and evasion (prey).
    Scripted,
}

/// Arguments of `dqaas demos chase`.
#[derive(clap::Args)]
pub struct ChaseArgs {
    /// Episodes to record (split 80/10/10 for pre-training).
    #[arg(long, default_value_t = 500)]
    episodes: usize,
    /// Mobility ratio of the source environment (predator / prey speed).
    #[arg(long, default_value_t = 1.2)]
    ratio: f64,
    /// Seed of the initial states and of the split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Who acts.
    #[arg(long, value_enum, default_value_t = Expert::Scripted)]
    expert: Expert,
    /// Output directory; the dataset is written to DIR/demos.dqd.
    #[arg(long)]
    out: PathBuf,
}

/// Records, saves and summarises the dataset.
pub fn run(cmd: Command) -> CliResult {
    let Command::Chase(args) = cmd;
    if !(args.ratio.is_finite() && args.ratio > 0.0) {
        return Err(CliError::Input(format!(
            "--ratio: expected a positive number, found {}",
            args.ratio
        )));
    }
    let cfg = ChaseConfig::with_ratio(args.ratio);
    let sizes = SplitSizes::paper(args.episodes);
    let (mut policy, name) = match args.expert {
        Expert::Scripted => (ScriptedChase, "scripted"),
    };
    let t = std::time::Instant::now();
    let data = record_chase(cfg, &mut policy, name, args.episodes, sizes, args.seed)
        .map_err(|e| CliError::Input(format!("--episodes {}: {e}", args.episodes)))?;
    let path = args.out.join("demos.dqd");
    format::save(&data, &path).map_err(|e| CliError::Failed(e.into()))?;
    let s = &data.split;
    println!(
        "wrote {} ({} episodes by the {name} expert in {:.2} s; ratio {}; seed {})",
        path.display(),
        data.episodes.len(),
        t.elapsed().as_secs_f64(),
        args.ratio,
        args.seed
    );
    println!(
        "capture rate {:.3}, mean length {:.1} steps; split: pre-training {}/{}/{}, target train {}, target test {}",
        data.success_rate(&[0, 1]),
        data.mean_len(),
        s.pretrain_train.len(),
        s.pretrain_valid.len(),
        s.pretrain_test.len(),
        s.target_train.len(),
        s.target_test.len()
    );
    Ok(())
}
