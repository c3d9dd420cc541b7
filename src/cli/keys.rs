//! `dqaas keys [PREFIX]`: what each spec key means, from the spec reference
//! (`docs/specs.md`).

use super::{CliError, CliResult};
use dqaas::spec::reference::keys;

/// Arguments of `dqaas keys`.
#[derive(clap::Args)]
pub struct Args {
    /// Only the keys that start with this, e.g. `cds.` or `train.epsilon`.
    #[arg(default_value = "")]
    prefix: String,
}

/// Prints every matching key with its default and meaning.
pub fn run(args: Args) -> CliResult {
    let found = keys(&args.prefix);
    if found.is_empty() {
        return Err(CliError::Input(format!(
            "no spec key starts with `{}`; `dqaas keys` lists them all (sections: name, \
             methods, seeds, task, demos, loss, network, replay, train, eval, cds)",
            args.prefix
        )));
    }
    for k in found {
        outln!("{}  (default {})\n    {}", k.key, k.default, k.meaning)?;
    }
    Ok(())
}
