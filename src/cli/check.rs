//! `dqaas check SPEC` and `dqaas plan SPEC [--json]`.

use super::spec_args::SpecArgs;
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
    /// Print every job's full config as JSON (one array).
    #[arg(long)]
    json: bool,
}

/// Lists the jobs the specs expand to.
pub fn plan(args: PlanArgs) -> CliResult {
    let (_, jobs) = args.spec.jobs()?;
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
