//! `dqaas check SPEC` and `dqaas plan SPEC [--json]`.

use super::spec_args::SpecArgs;
use super::CliError;
use super::CliResult;

/// Arguments of `dqaas check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    #[command(flatten)]
    spec: SpecArgs,
}

/// Validates the specs and prints each resolved spec.
pub fn check(args: CheckArgs) -> CliResult {
    let (loaded, jobs) = args.spec.jobs()?;
    for l in &loaded {
        outln!("# {} (resolved)\n{}", l.file.display(), l.to_toml())?;
    }
    eprintln!("ok: {} jobs", jobs.len());
    Ok(())
}

/// Arguments of `dqaas plan`.
#[derive(clap::Args)]
pub struct PlanArgs {
    #[command(flatten)]
    spec: SpecArgs,
    /// Print every job's full config as JSON (one array; `dqaas job` takes it with `--id`).
    #[arg(long)]
    json: bool,
    /// Write every job's config to DIR/<id>.json, one file per job for `dqaas job`.
    #[arg(long, value_name = "DIR")]
    split: Option<std::path::PathBuf>,
}

/// Lists the jobs the specs expand to.
pub fn plan(args: PlanArgs) -> CliResult {
    let (_, jobs) = args.spec.jobs()?;
    if let Some(dir) = &args.split {
        for j in &jobs {
            let file = dir.join(format!("{}.json", j.id));
            let text = serde_json::to_string_pretty(j).expect("serialises") + "\n";
            dqaas::fsio::write_atomic(&file, text.as_bytes())
                .map_err(|e| CliError::Failed(anyhow::anyhow!("{}: {e}", file.display())))?;
        }
        eprintln!("wrote {} job configs to {}", jobs.len(), dir.display());
        return Ok(());
    }
    if args.json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&jobs).expect("serialises")
        )?;
        return Ok(());
    }
    for j in &jobs {
        outln!(
            "{}  {:<12} seed {:<3} {}",
            j.id,
            j.experiment,
            j.seed_index,
            j.row_label()
        )?;
    }
    eprintln!("{} jobs", jobs.len());
    Ok(())
}
