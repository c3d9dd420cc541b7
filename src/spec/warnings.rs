//! Warnings about a spec that loads but may not do what its author meant: budgets that
//! defeat a schedule, `--set` keys a sweep or an override replaces, `DQAAS_*` variables
//! that set nothing.

use super::sweep::Point;
use super::Spec;
use std::path::Path;

/// Warnings for budgets that defeat a schedule of `train` (or, with CDS methods, of
/// `[cds]`'s exploration): exploration that has not decayed by the end, evaluation or
/// curve intervals longer than the run.
pub(super) fn budget_warnings(spec: &Spec, file: &Path) -> Vec<String> {
    let train = &spec.train;
    let (steps, mut out) = (train.target_steps, Vec::new());
    let at = file.display();
    let cds = spec.methods.iter().any(|m| m.starts_with("CDS"));
    let schedules = [
        (
            "train",
            train.epsilon_start,
            train.epsilon_end,
            train.epsilon_decay_steps,
        ),
        (
            "cds",
            spec.cds.epsilon_start,
            spec.cds.epsilon_end,
            spec.cds.epsilon_decay_steps,
        ),
    ];
    for (section, start, end_value, decay) in schedules.into_iter().take(1 + usize::from(cds)) {
        if steps > 0 && decay > steps {
            let end = start + (end_value - start) * steps as f64 / decay as f64;
            out.push(format!(
                "{at}: {section}.epsilon_decay_steps = {decay} is longer than train.target_steps = {steps}: exploration ends at {end:.3}, not {end_value}"
            ));
        }
    }
    if train.curve_every > steps && steps > 0 {
        out.push(format!(
            "{at}: train.curve_every = {} is longer than train.target_steps = {steps}: the learning curves hold the checkpoints only",
            train.curve_every
        ));
    }
    if train.eval_every > steps && steps > 0 {
        out.push(format!(
            "{at}: train.eval_every = {} is longer than train.target_steps = {steps}: the only checkpoints are after pre-training and at the end",
            train.eval_every
        ));
    }
    out
}

/// Warnings for `--set` keys that a sweep or a running method's override replaces.
pub(super) fn shadowed_sets(
    sets: &[(String, &String)],
    points: &[Point],
    spec: &Spec,
) -> Vec<String> {
    let overlaps = |a: &str, b: &str| {
        a == b || a.starts_with(&format!("{b}.")) || b.starts_with(&format!("{a}."))
    };
    let mut out = Vec::new();
    for (key, set) in sets {
        let swept = points
            .iter()
            .flat_map(|p| &p.assignments)
            .map(|(k, _)| k)
            .find(|k| overlaps(key, k));
        if let Some(k) = swept {
            out.push(format!(
                "--set {set} has no effect: the [sweep] entry `{k}` sets it for every job (sweep values and overrides are applied after --set)"
            ));
        }
        for m in &spec.methods {
            let Some(over) = spec.overrides.get(m) else {
                continue;
            };
            if let Some(k) = table_keys(over).into_iter().find(|k| overlaps(key, k)) {
                out.push(format!(
                    "--set {set} has no effect on {m}: [overrides.{m}] sets `{k}` (overrides are applied after --set)"
                ));
            }
        }
    }
    out
}

/// The dotted paths of a table's values.
pub(super) fn table_keys(table: &toml::Table) -> Vec<String> {
    table
        .iter()
        .flat_map(|(k, v)| match v {
            toml::Value::Table(t) => table_keys(t)
                .into_iter()
                .map(|sub| format!("{k}.{sub}"))
                .collect(),
            _ => vec![k.clone()],
        })
        .collect()
}

/// The prefix of the environment variables that set spec keys.
pub(super) const ENV_PREFIX: &str = "DQAAS_";

/// The top-level keys of a spec.
pub(super) fn spec_sections() -> Vec<String> {
    let defaults = toml::Table::try_from(Spec::default()).expect("the defaults serialise");
    defaults
        .keys()
        .cloned()
        .chain(["extends".to_string()])
        .collect()
}

/// Whether a `DQAAS_` variable (without the prefix, `__` or `.` between levels) names a
/// spec key: its first level is a top-level key of a spec. Other `DQAAS_*` variables
/// belong to someone else and are ignored.
pub(super) fn is_spec_key(var: &str, sections: &[String]) -> bool {
    let first = var.split("__").next().unwrap_or("");
    let first = first.split('.').next().unwrap_or("");
    sections.iter().any(|s| s.eq_ignore_ascii_case(first))
}

/// The `DQAAS_*` environment variables dqaas reads itself: no spec key, no warning.
pub(super) const OWN_ENV_VARS: [&str; 3] = [
    crate::simd::ENV_VAR,
    crate::tasks::chase::training::DATA_ENV_VAR,
    "DQAAS_BLESS",
];

/// Warnings for the `DQAAS_*` environment variables that are neither spec keys nor
/// dqaas's own ([`OWN_ENV_VARS`]).
pub(super) fn ignored_env_vars(sections: &[String]) -> Vec<String> {
    std::env::vars_os()
        .filter_map(|(k, _)| k.into_string().ok())
        .filter(|k| !OWN_ENV_VARS.contains(&k.as_str()))
        .filter(|k| {
            k.strip_prefix(ENV_PREFIX)
                .is_some_and(|rest| !is_spec_key(rest, sections))
        })
        .map(|k| {
            format!(
                "ignoring the environment variable {k}: not a spec key (spec keys are set by {ENV_PREFIX}<KEY> or {ENV_PREFIX}<SECTION>__<KEY>, e.g. DQAAS_TRAIN__LR=0.001)"
            )
        })
        .collect()
}
