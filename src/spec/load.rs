//! Loading a spec: built-in defaults < the `extends` chain < the spec file <
//! `DQAAS_*` environment variables < `--set key.path=value`, with errors that name the
//! file, the line and column, the key, what was expected and what was found.

// A spec error is made at most once per command, on a cold path: carrying every piece of
// its location by value is worth more than a small `Result`.
#![allow(clippy::result_large_err)]

use super::error::{
    locate, method_names, moved, nearest, plain_actual, plain_type, syntax_error, SpecError,
};
use super::sweep::{points, Point};
use super::warnings::{
    budget_warnings, ignored_env_vars, is_spec_key, shadowed_sets, spec_sections, ENV_PREFIX,
};
use super::{Settings, Spec};
use crate::learn::method::MethodName;
use figment::providers::{Env, Format, Serialized, Toml};
use figment::Figment;
use std::path::{Path, PathBuf};

/// What the embedded quickstart is called in messages.
const QUICKSTART_NAME: &str = "<quickstart>";

/// Which layer of a spec a value came from, for the layers figment cannot name itself
/// (it names a serialised layer after its Rust type, which must not reach the user).
#[derive(Clone, Debug)]
enum Origin {
    /// The built-in defaults.
    Defaults,
    /// `--set`, with the argument as given.
    Set(String),
    /// A job's `[sweep]` value: the entry's key and the value.
    Sweep(String, toml::Value),
    /// A job's `[overrides.<method>]` table.
    Override(String),
}

/// Names the layers of [`Origin`] in figment's metadata: this prefix and an index.
const LAYER: &str = "dqaas layer #";

/// A layer of values with its [`Origin`]'s index as its name.
struct Layer {
    index: usize,
    value: toml::Value,
}

impl figment::Provider for Layer {
    fn metadata(&self) -> figment::Metadata {
        figment::Metadata::named(format!("{LAYER}{}", self.index))
    }

    fn data(
        &self,
    ) -> Result<figment::value::Map<figment::Profile, figment::value::Dict>, figment::Error> {
        Serialized::defaults(&self.value).data()
    }
}

/// The layered values of one spec with where each came from: what turns a figment error
/// into a [`SpecError`] that names the file and line, `--set`, the variable or the entry.
#[derive(Clone, Debug)]
struct Layers {
    figment: Figment,
    origins: Vec<Origin>,
    /// The spec's files (bases first) and their text, to locate keys in.
    files: Vec<(PathBuf, String)>,
    /// The spec being loaded.
    spec: PathBuf,
}

impl Layers {
    /// Adds a layer that sets `key` (a dotted path; `None`: the root) to `value`.
    fn merge(&mut self, origin: Origin, key: Option<&str>, value: toml::Value) {
        let mut value = value;
        if let Some(key) = key {
            for part in key.rsplit('.') {
                value = toml::Value::Table(toml::Table::from_iter([(part.to_string(), value)]));
            }
        }
        let index = self.origins.len();
        self.origins.push(origin);
        self.figment = std::mem::take(&mut self.figment).merge(Layer { index, value });
    }

    /// Where `key` is written in the spec's files, the last layer first.
    fn find_in_files(&self, key: &str) -> Option<(PathBuf, (usize, usize))> {
        let path: Vec<&str> = key.split('.').collect();
        self.files
            .iter()
            .rev()
            .find_map(|(file, text)| locate(text, &path).map(|at| (file.clone(), at)))
    }

    /// An error about `key`, blamed on the layer that set it.
    fn blame(&self, key: &str, message: String) -> SpecError {
        let meta = self.figment.find_metadata(key);
        self.error_at(meta, key, message)
    }

    /// An error about `key`, whose value came from the layer `meta` describes.
    fn error_at(&self, meta: Option<&figment::Metadata>, key: &str, message: String) -> SpecError {
        let mut e = SpecError::new(None, (!key.is_empty()).then(|| key.to_string()), message);
        e.spec = Some(self.spec.clone());
        let mut place = None;
        match meta {
            Some(m) if m.source.as_ref().and_then(|s| s.file_path()).is_some() => {
                let file = m
                    .source
                    .as_ref()
                    .and_then(|s| s.file_path())
                    .expect("checked");
                let at = self
                    .files
                    .iter()
                    .find(|(f, _)| f == file)
                    .and_then(|(_, text)| locate(text, &key.split('.').collect::<Vec<_>>()));
                e.file = Some(file.to_path_buf());
                e.at = at;
            }
            Some(m) if m.name.starts_with(LAYER) => {
                let index: usize = m.name[LAYER.len()..].parse().expect("our own layer name");
                match &self.origins[index] {
                    Origin::Defaults => e.origin = Some("the built-in default".into()),
                    Origin::Set(raw) => e.origin = Some(format!("--set {raw}")),
                    Origin::Sweep(entry, value) => {
                        e.origin = Some(format!("[sweep] entry `{entry}`, value {value}"));
                        place = self.find_in_files(&format!("sweep.{entry}"));
                    }
                    Origin::Override(method) => {
                        e.origin = Some(format!("[overrides.{method}]"));
                        place = self
                            .find_in_files(&format!("overrides.{method}.{key}"))
                            .or_else(|| self.find_in_files(&format!("overrides.{method}")));
                    }
                }
            }
            Some(m) if m.name.contains("environment") => {
                let var = format!("DQAAS_{}", key.replace('.', "__").to_uppercase());
                e.origin = Some(format!("environment variable {var}"));
            }
            // The quickstart is a string layer, and some keys are not values (a list's
            // entry, a key given twice): look for them in the files.
            _ => place = self.find_in_files(key),
        }
        if let Some((file, at)) = place {
            e.file = Some(file);
            e.at = Some(at);
        }
        e
    }

    /// Extracts a spec from the layers, turning figment's error into a located one.
    fn extract(&self) -> Result<Spec, SpecError> {
        self.figment.extract::<Spec>().map_err(|err| {
            let e = err
                .into_iter()
                .next()
                .expect("an error has at least one entry");
            let mut key: Vec<String> = e.path.clone();
            let found = |key: &[String]| {
                self.figment
                    .find_value(&key.join("."))
                    .ok()
                    .and_then(|v| v.deserialize::<toml::Value>().ok())
                    .map_or_else(|| "something else".into(), |v| v.to_string())
            };
            use figment::error::Kind;
            let (message, hint) = match &e.kind {
                Kind::UnknownField(field, _) if moved(&key, field).is_some() => {
                    let to = moved(&key, field).expect("checked");
                    if key.last() != Some(field) {
                        key.push(field.clone());
                    }
                    (
                        format!(
                            "this key moved to `{to}` (task-specific keys live in their task's table)"
                        ),
                        Some(format!(
                            "write it as `{to}`, e.g. under a `[task.chase]` header"
                        )),
                    )
                }
                Kind::UnknownField(field, expected) => {
                    if key.last() != Some(field) {
                        key.push(field.clone());
                    }
                    let names: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
                    (
                        format!("unknown key; expected one of: {}", names.join(", ")),
                        nearest(field, &names).map(|n| format!("did you mean `{n}`?")),
                    )
                }
                Kind::UnknownVariant(found, expected) => {
                    let names: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
                    (
                        format!("expected one of {}, found {found:?}", names.join(", ")),
                        nearest(found, &names).map(|n| format!("did you mean {n:?}?")),
                    )
                }
                Kind::InvalidType(actual, expected) | Kind::InvalidValue(actual, expected) => (
                    format!("expected {}, found {}", plain_type(expected), plain_actual(actual)),
                    None,
                ),
                // A message of our own (`#[serde(expecting)]`) says what is expected.
                Kind::Message(expected) => (
                    format!("expected {expected}, found {}", found(&key)),
                    None,
                ),
                other => (other.to_string(), None),
            };
            let joined = key.join(".");
            let meta = self.figment.find_metadata(&joined).or(e.metadata.as_ref());
            self.error_at(meta, &joined, message).with_hint(hint)
        })
    }
}

/// A spec loaded with all its layers, ready to expand into jobs.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The spec file.
    pub file: PathBuf,
    /// The resolved spec.
    pub spec: Spec,
    /// The sweep points (one empty point without a sweep).
    pub points: Vec<Point>,
    /// Things accepted but probably not meant: ignored variables and overrides, `--set`
    /// values that a sweep or an override replaces.
    pub warnings: Vec<String>,
    layers: Layers,
}

/// The spec run by `dqaas run` without arguments.
pub const QUICKSTART: &str = include_str!("../../experiments/quickstart.toml");

/// Loads `path` (or, for `None`, the embedded quickstart) with its layers and `--set`
/// overrides, and validates everything the jobs will need. Every error names this spec
/// unless it is in this spec's own file.
pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Loaded, SpecError> {
    load_limited(path, sets, DEFAULT_MAX_JOBS)
}

/// Most jobs a spec may expand to unless `--max-jobs` says otherwise (a 2-core machine
/// runs a few hundred Table 1 jobs an hour).
pub const DEFAULT_MAX_JOBS: u128 = 10_000;

/// [`load`], refusing specs of more than `max_jobs` jobs before anything is expanded.
pub fn load_limited(
    path: Option<&Path>,
    sets: &[String],
    max_jobs: u128,
) -> Result<Loaded, SpecError> {
    let spec = path.map_or_else(|| PathBuf::from(QUICKSTART_NAME), Path::to_path_buf);
    load_layers(path, sets, max_jobs).map_err(|mut e| {
        e.spec.get_or_insert(spec);
        e
    })
}

/// Loads the spec in the order its checks need: the layers, the name an override run
/// gets, what each key means, the job count (before anything is expanded), then every
/// job's settings, so that errors surface before anything runs.
fn load_layers(path: Option<&Path>, sets: &[String], max_jobs: u128) -> Result<Loaded, SpecError> {
    let (layers, mut warnings, set_keys) = assemble(path, sets)?;
    let mut spec: Spec = layers.extract()?;
    let overrides = overrides(sets, &spec_sections());
    if !overrides.is_empty() && !overrides.iter().any(|(k, _)| k == "name") {
        let name = overridden_name(&spec.name, &overrides);
        warnings.push(format!(
            "results go to {name:?}, not {:?}: a run with --set or DQAAS_* overrides is its own experiment, so that it never mixes with (or overwrites) the spec's own results; set `name` to choose the folder",
            spec.name
        ));
        spec.name = name;
    }
    check_methods(&spec, &layers, &mut warnings)?;
    let jobs = check_size(&spec, &layers, max_jobs)?;
    check_seeds_and_name(&spec, &layers)?;
    check_not_empty(&spec, &layers, path.is_some(), jobs)?;
    warnings.extend(budget_warnings(&spec, &layers.spec));
    let points = points(&spec.sweep).map_err(|(key, msg)| layers.blame(&key, msg))?;
    warnings.extend(shadowed_sets(&set_keys, &points, &spec));
    let loaded = Loaded {
        file: layers.spec.clone(),
        spec,
        points,
        warnings,
        layers,
    };
    for point in &loaded.points {
        for m in &loaded.spec.methods {
            loaded.settings(point, m)?;
        }
    }
    Ok(loaded)
}

/// The layers, the warnings so far and each `--set`'s key with its text.
type Assembled<'s> = (Layers, Vec<String>, Vec<(String, &'s String)>);

/// The spec's layers, lowest first: the defaults, its `extends` chain (or the
/// quickstart), `DQAAS_*` variables and `--set`s; with the warnings about ignored
/// variables and each `--set`'s key.
fn assemble<'s>(path: Option<&Path>, sets: &'s [String]) -> Result<Assembled<'s>, SpecError> {
    let mut layers = Layers {
        figment: Figment::new(),
        origins: Vec::new(),
        files: Vec::new(),
        spec: path.map_or_else(|| PathBuf::from(QUICKSTART_NAME), Path::to_path_buf),
    };
    let defaults = toml::Value::try_from(Spec::default()).expect("the defaults serialise");
    layers.merge(Origin::Defaults, None, defaults);
    match path {
        Some(p) => {
            for (file, text) in extends_chain(p)? {
                layers.figment = layers.figment.merge(Toml::file_exact(&file));
                layers.files.push((file, text));
            }
        }
        None => {
            layers.figment = layers.figment.merge(Toml::string(QUICKSTART));
            layers
                .files
                .push((PathBuf::from(QUICKSTART_NAME), QUICKSTART.to_string()));
        }
    }
    let sections = spec_sections();
    let warnings = ignored_env_vars(&sections);
    layers.figment = layers.figment.merge(
        Env::prefixed(ENV_PREFIX)
            .split("__")
            .filter(move |k| is_spec_key(k.as_str(), &sections)),
    );
    let mut set_keys = Vec::new();
    for set in sets {
        let (key, value) = parse_set(set)?;
        layers.merge(Origin::Set(set.clone()), Some(&key), value);
        set_keys.push((key, set));
    }
    Ok((layers, warnings, set_keys))
}

/// Task tables match `task.kind`, `methods` names existing methods (at least one), and
/// every `[overrides.M]` a method; warns about the spec's own overrides of methods it
/// does not run.
fn check_methods(
    spec: &Spec,
    layers: &Layers,
    warnings: &mut Vec<String>,
) -> Result<(), SpecError> {
    if let Some((key, task)) = spec.task.foreign_tables().first() {
        return Err(layers.blame(
            key,
            format!(
                "this table is for the task {}, but task.kind = {:?}",
                task.as_str(),
                spec.task.kind.as_str()
            ),
        ));
    }
    for (i, m) in spec.methods.iter().enumerate() {
        if MethodName::parse(m).is_none() {
            let e = layers.blame(
                "methods",
                format!(
                    "method {} is {m:?}, which does not exist; expected one of {}",
                    i + 1,
                    MethodName::list()
                ),
            );
            return Err(
                e.with_hint(nearest(m, &method_names()).map(|n| format!("did you mean {n:?}?")))
            );
        }
    }
    if spec.methods.is_empty() {
        return Err(layers.blame(
            "methods",
            "expected at least one method, found an empty list".into(),
        ));
    }
    for m in spec.overrides.keys() {
        if MethodName::parse(m).is_none() {
            let e = layers.blame(
                &format!("overrides.{m}"),
                format!("overrides for {m:?}, which is not a method"),
            );
            return Err(e.with_hint(
                nearest(m, &method_names()).map(|n| format!("did you mean [overrides.{n}]?")),
            ));
        }
        // Overrides a base spec holds for methods this spec does not run are expected
        // (Table 1's `[overrides.DQN]` under an ablation without DQN): warn only about
        // the spec's own.
        let own = layers
            .files
            .iter()
            .find(|(f, _)| *f == layers.spec)
            .is_none_or(|(_, text)| locate(text, &["overrides", m]).is_some());
        if own && !spec.methods.contains(m) {
            warnings.push(format!(
                "[overrides.{m}] is ignored: {m} is not in `methods` ({}) of {}",
                spec.methods.join(", "),
                layers.spec.display()
            ));
        }
    }
    Ok(())
}

/// The number of jobs the spec expands to, counted before anything is expanded so that
/// a huge count is refused at once.
fn check_size(spec: &Spec, layers: &Layers, max_jobs: u128) -> Result<u128, SpecError> {
    let (points_n, axes) =
        super::sweep::count(&spec.sweep).map_err(|(key, msg)| layers.blame(&key, msg))?;
    let seeds_n = match &spec.seeds {
        super::Seeds::Count(n) => *n as u128,
        super::Seeds::List(v) => v.len() as u128,
    };
    let jobs = points_n
        .saturating_mul(spec.methods.len() as u128)
        .saturating_mul(seeds_n);
    if jobs > max_jobs {
        let sweep: Vec<String> = axes.iter().map(|(k, n)| format!("{k}: {n}")).collect();
        let key = if points_n > 1 { "sweep" } else { "seeds" };
        return Err(layers.blame(
            key,
            format!(
                "this spec expands to {jobs} jobs ({} methods x {seeds_n} seeds x {points_n} sweep points{}), more than the limit of {max_jobs}",
                spec.methods.len(),
                if sweep.is_empty() { String::new() } else { format!(": {}", sweep.join(", ")) }
            ),
        ).with_hint(Some("fewer seeds or sweep values, or raise the limit with --max-jobs N".into())));
    }
    Ok(jobs)
}

/// At least one seed index, none twice, and a name that is one plain folder.
fn check_seeds_and_name(spec: &Spec, layers: &Layers) -> Result<(), SpecError> {
    let seeds = spec.seeds.indices();
    if seeds.is_empty() {
        return Err(layers.blame("seeds", "expected at least one seed".into()));
    }
    if let Some(s) = seeds
        .iter()
        .enumerate()
        .find_map(|(i, s)| seeds[..i].contains(s).then_some(s))
    {
        return Err(layers.blame(
            "seeds",
            format!("seed index {s} is listed twice; expected distinct seed indices (each is one job per method and sweep point)"),
        ));
    }
    if !is_plain_name(&spec.name) {
        return Err(layers.blame(
            "name",
            format!("expected a plain experiment name, one folder under --out, found {:?}", spec.name),
        ).with_hint(Some("no `/`, `\\`, `.` or `..`, not absolute, and not `cache` (it holds the generated demonstrations)".into())));
    }
    Ok(())
}

/// Refuses an empty spec file (not the quickstart), which would run every default.
fn check_not_empty(
    spec: &Spec,
    layers: &Layers,
    from_file: bool,
    jobs: u128,
) -> Result<(), SpecError> {
    let Some((file, text)) = layers.files.iter().find(|(f, _)| *f == layers.spec) else {
        return Ok(());
    };
    let empty = text.parse::<toml::Table>().is_ok_and(|t| t.is_empty());
    if empty && from_file {
        return Err(SpecError::new(
            Some(file),
            None,
            format!(
                "the spec is empty, so it would run every default: {jobs} jobs of {} target steps each; write the keys you want (experiments/quickstart.toml is a small example)",
                spec.train.target_steps
            ),
        )
        .with_hint(Some("`dqaas run` without a spec runs the quickstart".into())));
    }
    Ok(())
}

/// The spec keys set by `--set` and by `DQAAS_*` variables, as `(dotted key, value)`,
/// in that order.
fn overrides(sets: &[String], sections: &[String]) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::env::vars_os()
        .filter_map(|(k, v)| Some((k.into_string().ok()?, v.into_string().ok()?)))
        .filter_map(|(k, v)| {
            let rest = k.strip_prefix(ENV_PREFIX)?;
            let key = rest.replace("__", ".").to_lowercase();
            is_spec_key(rest, sections).then_some((key, v))
        })
        .collect();
    out.sort();
    out.extend(sets.iter().filter_map(|set| {
        let (k, v) = set.split_once('=')?;
        Some((k.trim().to_string(), v.trim().to_string()))
    }));
    out
}

/// `name+key=value,...` for a run with `overrides`: one folder name (characters outside
/// letters, digits and `._=,+-` become `_`), cut with a hash of the whole when long.
fn overridden_name(name: &str, overrides: &[(String, String)]) -> String {
    let slug: String = overrides
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(",")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=,+-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if slug.len() <= 80 {
        return format!("{name}+{slug}");
    }
    let hash = blake3::hash(slug.as_bytes()).to_hex();
    format!("{name}+{}-{}", &slug[..64], &hash[..8])
}

/// Whether `name` is one plain folder name under `--out` (and not the demonstration cache).
fn is_plain_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(std::path::Component::Normal(_)), None)
    ) && !name.contains(['/', '\\'])
        && name != "cache"
}

impl Loaded {
    /// The settings of one job: the spec with the sweep point's values, then the
    /// method's overrides, validated.
    pub fn settings(&self, point: &Point, method: &str) -> Result<Settings, SpecError> {
        let mut layers = self.layers.clone();
        for (key, value) in &point.assignments {
            layers.merge(
                Origin::Sweep(key.clone(), value.clone()),
                Some(key),
                value.clone(),
            );
        }
        if let Some(over) = self.spec.overrides.get(method) {
            layers.merge(
                Origin::Override(method.to_string()),
                None,
                toml::Value::Table(over.clone()),
            );
        }
        let spec: Spec = layers.extract()?;
        let name = MethodName::parse(method).expect("methods are validated on load");
        let mut settings = spec.settings(name);
        if let Some(football) = settings.task.football.as_mut() {
            let base = self.file.parent().unwrap_or(Path::new(""));
            for m in &mut football.matches {
                *m = spec_relative(base, m);
            }
        }
        if let Some((key, expected, found)) = settings.check().into_iter().next() {
            return Err(layers.blame(&key, format!("expected {expected}, found {found}")));
        }
        Ok(settings)
    }

    /// The resolved spec as TOML (what `dqaas check` prints), without the sections and
    /// keys its methods and task do not use, each named in a comment line.
    pub fn to_toml(&self) -> String {
        let methods: Vec<MethodName> = self
            .spec
            .methods
            .iter()
            .filter_map(|m| MethodName::parse(m))
            .collect();
        let mut unused: Vec<(&str, Option<&str>, &str)> = Vec::new();
        if !methods.iter().any(|m| matches!(m, MethodName::Cds(_))) {
            unused.push(("cds", None, "no CDS method"));
        }
        if !methods.iter().any(|m| matches!(m, MethodName::Dq(_))) {
            unused.push(("network", None, "no DQN-family method"));
            unused.push(("replay", None, "no DQN-family method"));
        }
        if self.spec.task.kind != crate::tasks::TaskKind::Chase2vs1 {
            unused.push((
                "demos",
                Some("episodes"),
                "football: the sequences of the matches",
            ));
        }
        let text = toml::to_string(&self.spec).expect("a spec serialises");
        let (mut out, mut notes, mut section) = (String::new(), String::new(), String::new());
        for line in text.lines() {
            if let Some(h) = line.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
                section = h.to_string();
            }
            let key = line.split_once(" = ").map(|(k, _)| k);
            let left_out = unused.iter().find(|(s, k, _)| match k {
                None => section == *s || section.starts_with(&format!("{s}.")),
                Some(k) => section == *s && key == Some(*k),
            });
            match left_out {
                Some((s, k, why)) => {
                    let name = k.map_or(format!("[{s}]"), |k| format!("{s}.{k}"));
                    let note = format!("# {name} left out: it does not apply ({why})\n");
                    if !notes.contains(&note) {
                        notes.push_str(&note);
                    }
                }
                None => {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
        notes + &out.replace("\n\n\n", "\n\n")
    }
}

/// A data folder a spec names: relative to the spec file when it is there (as `extends`
/// and `demos.path`), else as written, relative to the working directory (earlier specs'
/// form). The result is what the working directory sees, normalised
/// (`experiments/../data/x` is `data/x`), so that a job's id does not depend on which of
/// the two forms its spec used.
fn spec_relative(base: &Path, path: &str) -> String {
    let p = Path::new(path);
    let joined = base.join(p);
    if p.is_absolute() || base.as_os_str().is_empty() || !joined.is_dir() {
        return path.to_string();
    }
    let mut parts: Vec<std::path::Component> = Vec::new();
    for c in joined.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir
                if matches!(parts.last(), Some(std::path::Component::Normal(_))) =>
            {
                parts.pop();
            }
            c => parts.push(c),
        }
    }
    parts.iter().collect::<PathBuf>().display().to_string()
}

/// The files of the `extends` layers, bases first (in the order listed, each after its
/// own bases), ending with `path`, each with its text. A file reached twice is layered
/// once, where first met.
fn extends_chain(path: &Path) -> Result<Vec<(PathBuf, String)>, SpecError> {
    let mut layers = Vec::new();
    collect_layers(path, &mut Vec::new(), &mut layers)?;
    Ok(layers)
}

/// Appends `file`'s bases, then `file`, to `layers`; `ancestors` detects cycles.
fn collect_layers(
    file: &Path,
    ancestors: &mut Vec<PathBuf>,
    layers: &mut Vec<(PathBuf, String)>,
) -> Result<(), SpecError> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| SpecError::new(Some(file), None, format!("cannot read the spec: {e}")))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| syntax_error(file, &text, &e))?;
    ancestors.push(file.to_path_buf());
    let bad = |message: String| {
        let mut e = SpecError::new(Some(file), Some("extends".into()), message);
        e.at = locate(&text, &["extends"]);
        e
    };
    let bases: Vec<&str> = match table.get("extends") {
        None => Vec::new(),
        Some(toml::Value::String(p)) => vec![p.as_str()],
        Some(toml::Value::Array(list)) => list
            .iter()
            .map(|v| {
                v.as_str().ok_or_else(|| {
                    bad(format!(
                        "expected a list of file path strings, found {v} in it"
                    ))
                })
            })
            .collect::<Result<_, _>>()?,
        Some(other) => {
            return Err(bad(format!(
                "expected a file path string or a list of them, found {other}"
            )))
        }
    };
    for base in bases {
        let next = file.parent().unwrap_or(Path::new(".")).join(base);
        if ancestors.iter().any(|p| same_file(p, &next)) {
            return Err(bad(format!(
                "{} is already in the extends chain (a cycle)",
                next.display()
            )));
        }
        if !next.exists() {
            return Err(bad(format!(
                "expected an existing spec file, found {} (no such file)",
                next.display()
            )));
        }
        collect_layers(&next, ancestors, layers)?;
    }
    ancestors.pop();
    if !layers.iter().any(|(p, _)| same_file(p, file)) {
        layers.push((file.to_path_buf(), text));
    }
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// `key.path=value`, the value in TOML syntax (a bare word is taken as a string).
fn parse_set(set: &str) -> Result<(String, toml::Value), SpecError> {
    let bad = |m: String| {
        let mut e = SpecError::new(None, None, m);
        e.origin = Some(format!("--set {set}"));
        e
    };
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| bad("expected key.path=value".into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad("expected a dotted key path before '='".into()));
    }
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed key"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    Ok((key.to_string(), value))
}

#[cfg(test)]
mod tests;
