//! `dqaas demos chase|football ...`: record or extract a demonstration dataset.

use super::{CliError, CliResult};
use dqaas::demo::format;
use dqaas::demo::record::SplitSizes;
use dqaas::tasks::chase::training::ExpertReport;
use dqaas::tasks::chase::{expert_report_file, record_demos, save_expert, ChaseSpec, ExpertKind};
use dqaas::tasks::football::dataset::{describe, Provenance};
use dqaas::tasks::football::{self, FootballDemoConfig, FootballError, Formation};
use dqaas::tasks::TaskKind;
use std::path::PathBuf;

/// Which demonstration set to record.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Chase 2vs1 demonstrations recorded in the source environment.
    Chase(ChaseArgs),
    /// Football 2vs2 or 4vs8 demonstrations from real tracking data (last-pass sequences).
    Football(FootballArgs),
    /// Describe a demonstration file.
    Info {
        /// A `.dqd` file.
        file: PathBuf,
    },
}

/// The expert that acts in the source environment.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Expert {
    /// Hand-written interception (predators) and evasion (prey).
    Scripted,
    /// A DQN trained in the source environment for predators and prey (the paper's).
    Dqn,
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
    /// Training steps of the DQN expert (`--expert dqn`).
    #[arg(long, default_value_t = 1_000_000)]
    expert_steps: usize,
    /// Output directory; the dataset is written to DIR/demos.dqd (and the DQN expert's
    /// networks to DIR/demos.expert.bpk).
    #[arg(long)]
    out: PathBuf,
}

/// Arguments of `dqaas demos football`.
#[derive(clap::Args)]
pub struct FootballArgs {
    /// SkillCorner open-data match directories (match_data.json and structured_data.json,
    /// each plain or .zst).
    #[arg(long = "match", required = true, num_args = 1..)]
    matches: Vec<PathBuf>,
    /// 2vs2 or 4vs8.
    #[arg(long)]
    task: Formation,
    /// Seed of the split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output file (default: football_<task>.dqd).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Makes, saves and describes a football dataset.
fn football(args: FootballArgs) -> CliResult {
    let cfg = FootballDemoConfig {
        matches: args.matches,
        task: args.task,
        seed: args.seed,
        rules: Default::default(),
    };
    let t = std::time::Instant::now();
    let data = football::demos(&cfg).map_err(|e| match e {
        FootballError::Tracking(_) | FootballError::Config(_) => CliError::Input(e.to_string()),
    })?;
    let path = args
        .out
        .unwrap_or_else(|| PathBuf::from(format!("football_{}.dqd", args.task.name())));
    format::save(&data, &path).map_err(|e| CliError::Failed(e.into()))?;
    outln!(
        "wrote {} ({} episodes in {:.2} s)",
        path.display(),
        data.episodes.len(),
        t.elapsed().as_secs_f64()
    )?;
    out!("{}", describe(&data).map_err(CliError::Input)?)?;
    Ok(())
}

/// Records, saves and summarises the dataset.
pub fn run(cmd: Command) -> CliResult {
    let args = match cmd {
        Command::Chase(args) => args,
        Command::Football(args) => return football(args),
        Command::Info { file } => {
            let data = format::load(&file).map_err(|e| CliError::Input(e.to_string()))?;
            outln!(
                "{}: {} episodes, task {}, expert {}, seed {}, written by dqaas {}",
                file.display(),
                data.episodes.len(),
                data.meta.task,
                data.meta.expert,
                data.meta.seed,
                data.meta.dqaas_version
            )?;
            if Provenance::of(&data).is_some() {
                out!("{}", describe(&data).map_err(CliError::Input)?)?;
                return Ok(());
            }
            outln!("source environment: {}", data.meta.env)?;
            summarise(&data)?;
            return expert_info(&file);
        }
    };
    if !(args.ratio.is_finite() && args.ratio > 0.0) {
        return Err(CliError::Input(format!(
            "--ratio: expected a positive number, found {}",
            args.ratio
        )));
    }
    let spec = ChaseSpec {
        source_ratio: args.ratio,
        expert: match args.expert {
            Expert::Scripted => ExpertKind::Scripted,
            Expert::Dqn => ExpertKind::Dqn,
        },
        expert_steps: args.expert_steps,
        ..ChaseSpec::default()
    };
    let path = args.out.join("demos.dqd");
    let t = std::time::Instant::now();
    SplitSizes::paper(args.episodes)
        .check(args.episodes)
        .map_err(|e| CliError::Input(format!("--episodes {}: {e}", args.episodes)))?;
    let recorded = record_demos(&spec, args.episodes, args.seed, &mut |n| eprintln!("{n}"))?;
    if let Some((expert, report)) = &recorded.expert {
        if let Some(r) = report {
            outln!(
                "trained the DQN expert {} for {} steps in {:.1} s: greedy capture rate {:.2}, mean length {:.1} steps on {} random initial states",
                r.key,
                r.steps,
                r.seconds,
                r.eval.reward,
                r.eval.length,
                r.eval.episodes
            )?;
        }
        save_expert(&path, expert, report.as_ref())?;
    }
    let data = recorded.data;
    format::save(&data, &path).map_err(|e| CliError::Failed(e.into()))?;
    outln!(
        "wrote {} ({} episodes by the {} expert in {:.2} s; ratio {}; seed {})",
        path.display(),
        data.episodes.len(),
        data.meta.expert,
        t.elapsed().as_secs_f64(),
        args.ratio,
        args.seed
    )?;
    summarise(&data)
}

/// Prints how the DQN expert beside a chase dataset `file` played after its training,
/// when its report is there.
fn expert_info(file: &std::path::Path) -> CliResult {
    let report = expert_report_file(file);
    let Ok(text) = std::fs::read_to_string(&report) else {
        return Ok(());
    };
    let r: ExpertReport = serde_json::from_str(&text).map_err(|e| {
        CliError::Input(format!(
            "{}: expected a DQN expert report: {e}",
            report.display()
        ))
    })?;
    outln!(
        "DQN expert {} ({} training steps): greedy capture rate {:.3}, mean length {:.1} steps on {} random initial states",
        r.key, r.steps, r.eval.reward, r.eval.length, r.eval.episodes
    )?;
    if let Some(p) = r.curve.last() {
        outln!(
            "  its last training episodes (step {}): capture rate {:.3}, mean length {:.1} steps",
            p.step,
            p.capture_rate,
            p.mean_length
        )?;
    }
    Ok(())
}

/// Prints the success rate of the learning team, the mean length and the split.
fn summarise(data: &dqaas::demo::Dataset) -> CliResult {
    let s = &data.split;
    let (rate, learners) = match TaskKind::parse(&data.meta.task).map(TaskKind::info) {
        Some(info) => (
            format!("{} {:.3}", info.reward, data.success_rate(&info.learners)),
            info.learners
                .iter()
                .map(|&i| info.agents[i])
                .collect::<Vec<_>>()
                .join(" and "),
        ),
        None => ("success rate unknown (unknown task)".into(), "?".into()),
    };
    outln!(
        "{rate} (of the {learners}), mean length {:.1} steps; split: pre-training {}/{}/{}, target train {}, target test {}",
        data.mean_len(),
        s.pretrain_train.len(),
        s.pretrain_valid.len(),
        s.pretrain_test.len(),
        s.target_train.len(),
        s.target_test.len()
    )?;
    Ok(())
}
