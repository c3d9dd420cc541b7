//! `dqaas football frames|replay|plot`: inspect real tracking data and football
//! demonstrations.

use super::{CliError, CliResult};
use dqaas::tasks::football::frames;
use std::path::PathBuf;

/// What to do with football data.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Export a match's tracking data as one CSV row per detected object per frame.
    Frames {
        /// A SkillCorner open-data match directory (match_data.json and
        /// structured_data.json, each plain or .zst).
        match_dir: PathBuf,
        /// Output CSV file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Replay every demonstration's own action labels open loop in NFootball and report
    /// the DTW distance to the real trajectories (the size of the domain gap).
    Replay {
        /// A football `.dqd` file (`dqaas demos football`).
        file: PathBuf,
        /// Print one JSON object only.
        #[arg(long)]
        json: bool,
    },
    /// Draw a demonstration sequence on a pitch (SVG and PNG).
    Plot {
        /// A football `.dqd` file (`dqaas demos football`).
        file: PathBuf,
        /// Which episode.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
}

/// Runs a football subcommand.
pub fn run(cmd: Command) -> CliResult {
    match cmd {
        Command::Replay { file, json } => {
            let data =
                dqaas::demo::format::load(&file).map_err(|e| CliError::Input(e.to_string()))?;
            let cfg = dqaas::tasks::football::env::FootballConfig::default();
            let gap = dqaas::tasks::football::task::replay_gap(&data, cfg)
                .map_err(|e| CliError::Input(format!("{}: {e:#}", file.display())))?;
            let mut sorted = gap.clone();
            sorted.sort_by(f64::total_cmp);
            let mean = gap.iter().sum::<f64>() / gap.len().max(1) as f64;
            let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
            if json {
                outln!(
                    "{}",
                    serde_json::json!({ "episodes": gap.len(), "mean_dtw": mean, "median_dtw": median, "dtw": gap })
                )?;
            } else {
                outln!(
                    "{}: {} demonstrations replayed open loop in NFootball (default mechanics): DTW to the real trajectories mean {mean:.2}, median {median:.2}, max {:.2}",
                    file.display(),
                    gap.len(),
                    sorted.last().copied().unwrap_or(f64::NAN)
                )?;
            }
            Ok(())
        }
        Command::Frames { match_dir, out } => {
            let m = dqaas::tasks::football::matches::read_match(&match_dir)
                .map_err(|e| CliError::Input(e.to_string()))?;
            let rows = match &out {
                Some(path) => {
                    let file = std::fs::File::create(path)
                        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
                    frames::write_csv(&m, file)
                }
                None => frames::write_csv(&m, std::io::stdout().lock()),
            }
            .map_err(|e| CliError::Failed(e.into()))?;
            if let Some(path) = out {
                eprintln!(
                    "wrote {} ({rows} rows from {} frames of match {})",
                    path.display(),
                    m.frames.len(),
                    m.info.id
                );
            }
            Ok(())
        }
        Command::Plot { file, episode, out } => {
            let data =
                dqaas::demo::format::load(&file).map_err(|e| CliError::Input(e.to_string()))?;
            let files = dqaas::tasks::football::plot::plot(&data, episode, &out)
                .map_err(|e| CliError::Input(format!("{}: {e:#}", file.display())))?;
            for f in files {
                outln!("wrote {}", f.display())?;
            }
            Ok(())
        }
    }
}
