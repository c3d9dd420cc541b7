//! Arguments shared by the commands that read specs, and their loading.

use super::CliError;
use dqaas::runner::expand;
use dqaas::runner::job::JobConfig;
use dqaas::spec::load::{load_limited, Loaded};
use std::path::PathBuf;

/// Spec files and overrides.
#[derive(clap::Args, Clone)]
pub struct SpecArgs {
    /// Spec files (TOML). Without one, the embedded quickstart.
    pub specs: Vec<PathBuf>,
    /// Override a key after every other layer: `--set train.target_steps=20000` (TOML
    /// value syntax; repeatable). Below it, environment variables set keys too:
    /// DQAAS_<KEY> or DQAAS_<SECTION>__<KEY> (DQAAS_TRAIN__LR=0.001); other DQAAS_*
    /// variables are ignored with a warning. A sweep or a method's override of the same
    /// key wins over both (a warning says so).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Refuse a spec that expands to more jobs than this (counted before expanding).
    #[arg(long, value_name = "N", default_value_t = dqaas::spec::load::DEFAULT_MAX_JOBS)]
    pub max_jobs: u128,
}

impl SpecArgs {
    /// Loads every spec (or the quickstart) and prints their warnings, each once.
    pub fn load(&self) -> Result<Vec<Loaded>, CliError> {
        let input = |e: dqaas::spec::error::SpecError| CliError::Input(e.to_string());
        let loaded: Vec<Loaded> = if self.specs.is_empty() {
            vec![load_limited(None, &self.sets, self.max_jobs).map_err(input)?]
        } else {
            self.specs
                .iter()
                .map(|p| load_limited(Some(p), &self.sets, self.max_jobs).map_err(input))
                .collect::<Result<_, _>>()?
        };
        let mut warned = std::collections::BTreeSet::new();
        for w in loaded.iter().flat_map(|l| &l.warnings) {
            if warned.insert(w) {
                eprintln!("warning: {w}");
            }
        }
        Ok(loaded)
    }

    /// Loads and expands every spec into jobs.
    pub fn jobs(&self) -> Result<(Vec<Loaded>, Vec<JobConfig>), CliError> {
        let loaded = self.load()?;
        let mut jobs = Vec::new();
        for l in &loaded {
            jobs.extend(expand(l).map_err(|e| CliError::Input(e.to_string()))?);
        }
        Ok((loaded, jobs))
    }
}
