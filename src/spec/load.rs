//! Loading a spec: built-in defaults < the `extends` chain < the spec file <
//! `DQAAS_*` environment variables < `--set key.path=value`, with errors that name the
//! file, the line and column, the key, what was expected and what was found.

use super::sweep::{points, Point};
use super::{Settings, Spec};
use crate::learn::dq::method::MethodName;
use figment::providers::{Env, Format, Serialized, Toml};
use figment::Figment;
use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with a spec, located as precisely as possible.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    /// The file the problem is in, when it comes from one.
    pub file: Option<PathBuf>,
    /// 1-based line and column of the key, when found.
    pub at: Option<(usize, usize)>,
    /// The key path, e.g. `loss.sup`.
    pub key: Option<String>,
    /// What is wrong: what was expected and what was found.
    pub message: String,
    /// A suggestion, e.g. the nearest valid key.
    pub hint: Option<String>,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.at) {
            (Some(p), Some((l, c))) => write!(f, "{}:{l}:{c}: ", p.display())?,
            (Some(p), None) => write!(f, "{}: ", p.display())?,
            _ => {}
        }
        if let Some(k) = &self.key {
            write!(f, "key `{k}`: ")?;
        }
        f.write_str(&self.message)?;
        if let Some(h) = &self.hint {
            write!(f, "\n  hint: {h}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecError {}

impl SpecError {
    fn new(file: Option<&Path>, key: Option<String>, message: String) -> Self {
        let mut e = Self {
            file: file.map(Path::to_path_buf),
            at: None,
            key,
            message,
            hint: None,
        };
        e.locate();
        e
    }

    /// Finds the key's line and column in its file.
    fn locate(&mut self) {
        if let (Some(file), Some(key)) = (&self.file, &self.key) {
            if let Ok(text) = std::fs::read_to_string(file) {
                let path: Vec<&str> = key.split('.').collect();
                self.at = locate(&text, &path);
            }
        }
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
    figment: Figment,
}

/// The spec run by `dqaas run` without arguments.
pub const QUICKSTART: &str = include_str!("../../experiments/quickstart.toml");

/// Loads `path` (or, for `None`, the embedded quickstart) with its layers and `--set`
/// overrides, and validates everything the jobs will need.
pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Loaded, SpecError> {
    let mut figment = Figment::from(Serialized::defaults(Spec::default()));
    let file = match path {
        Some(p) => {
            for layer in extends_chain(p)? {
                figment = figment.merge(Toml::file_exact(layer));
            }
            p.to_path_buf()
        }
        None => {
            figment = figment.merge(Toml::string(QUICKSTART));
            PathBuf::from("<quickstart>")
        }
    };
    figment = figment.merge(Env::prefixed("DQAAS_").split("__"));
    for set in sets {
        let (key, value) = parse_set(set)?;
        figment = figment.merge(Serialized::default(&key, value));
    }
    let spec: Spec = extract(&figment)?;
    let in_file = |key: &str, message: String| SpecError::new(path, Some(key.to_string()), message);
    if let Some((key, task)) = spec.task.foreign_tables().first() {
        return Err(in_file(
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
            let mut e = in_file("methods", format!("method {} is {m:?}, which does not exist; expected one of DQN, DQfD, DQfAD, DQAS, DQAAS", i + 1));
            e.hint = nearest(m, &method_names()).map(|n| format!("did you mean {n:?}?"));
            return Err(e);
        }
    }
    if spec.methods.is_empty() {
        return Err(in_file(
            "methods",
            "expected at least one method, found an empty list".into(),
        ));
    }
    for m in spec.overrides.keys() {
        if MethodName::parse(m).is_none() {
            let mut e = in_file(
                &format!("overrides.{m}"),
                format!("overrides for {m:?}, which is not a method"),
            );
            e.hint = nearest(m, &method_names()).map(|n| format!("did you mean [overrides.{n}]?"));
            return Err(e);
        }
    }
    if spec.seeds.indices().is_empty() {
        return Err(in_file("seeds", "expected at least one seed".into()));
    }
    if spec.name.is_empty() || spec.name.contains(['/', '\\']) {
        return Err(in_file(
            "name",
            format!("expected a plain experiment name, found {:?}", spec.name),
        ));
    }
    let points = points(&spec.sweep).map_err(|(key, msg)| in_file(&key, msg))?;
    let loaded = Loaded {
        file,
        spec,
        points,
        figment,
    };
    // Resolve every job's settings once now, so that errors surface before anything runs.
    for point in &loaded.points {
        for m in &loaded.spec.methods {
            loaded.settings(point, m)?;
        }
    }
    Ok(loaded)
}

impl Loaded {
    /// The settings of one job: the spec with the sweep point's values, then the
    /// method's overrides, validated.
    pub fn settings(&self, point: &Point, method: &str) -> Result<Settings, SpecError> {
        let mut fig = self.figment.clone();
        for (key, value) in &point.assignments {
            fig = fig.merge(Serialized::default(key, value.clone()));
        }
        if let Some(over) = self.spec.overrides.get(method) {
            fig = fig.merge(Serialized::defaults(over.clone()));
        }
        let spec: Spec = extract(&fig)?;
        let settings = spec.settings();
        if let Some((key, expected, found)) = settings.check().into_iter().next() {
            let source = if point.assignments.iter().any(|(k, _)| *k == key) {
                format!(" (set by the sweep point {})", point.label())
            } else {
                String::new()
            };
            let file = (self.file.to_str() != Some("<quickstart>")).then_some(self.file.as_path());
            return Err(SpecError::new(
                file,
                Some(key),
                format!("expected {expected}, found {found}{source}"),
            ));
        }
        Ok(settings)
    }

    /// The resolved spec as TOML (what `dqaas check` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.spec).expect("a spec serialises")
    }
}

/// The files of the `extends` layers, bases first (in the order listed, each after its
/// own bases), ending with `path`. A file reached twice is layered once, where first met.
fn extends_chain(path: &Path) -> Result<Vec<PathBuf>, SpecError> {
    let mut layers = Vec::new();
    collect_layers(path, &mut Vec::new(), &mut layers)?;
    Ok(layers)
}

/// Appends `file`'s bases, then `file`, to `layers`; `ancestors` detects cycles.
fn collect_layers(
    file: &Path,
    ancestors: &mut Vec<PathBuf>,
    layers: &mut Vec<PathBuf>,
) -> Result<(), SpecError> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| SpecError::new(Some(file), None, format!("cannot read the spec: {e}")))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| syntax_error(file, &text, &e))?;
    ancestors.push(file.to_path_buf());
    let bad = |message: String| SpecError::new(Some(file), Some("extends".into()), message);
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
    if !layers.iter().any(|p| same_file(p, file)) {
        layers.push(file.to_path_buf());
    }
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

fn syntax_error(file: &Path, text: &str, e: &toml::de::Error) -> SpecError {
    let at = e.span().map(|s| line_col(text, s.start));
    SpecError {
        file: Some(file.to_path_buf()),
        at,
        key: None,
        message: format!("invalid TOML: {}", e.message()),
        hint: None,
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// `key.path=value`, the value in TOML syntax (a bare word is taken as a string).
fn parse_set(set: &str) -> Result<(String, toml::Value), SpecError> {
    let bad = |m: String| SpecError::new(None, None, format!("--set {set:?}: {m}"));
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

/// Extracts a spec from layered providers, turning figment's error into a located one.
fn extract(figment: &Figment) -> Result<Spec, SpecError> {
    figment.extract::<Spec>().map_err(|err| {
        let e = err
            .into_iter()
            .next()
            .expect("an error has at least one entry");
        let file = e
            .metadata
            .as_ref()
            .and_then(|m| m.source.as_ref())
            .and_then(|s| s.file_path())
            .map(Path::to_path_buf);
        let origin = e.metadata.as_ref().map(|m| m.name.to_string());
        let mut key: Vec<String> = e.path.clone();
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
            Kind::InvalidType(actual, expected) => {
                (format!("expected {expected}, found {actual}"), None)
            }
            Kind::InvalidValue(actual, expected) => {
                (format!("expected {expected}, found {actual}"), None)
            }
            other => (other.to_string(), None),
        };
        let message = match (&file, origin) {
            (None, Some(o)) if !o.contains("Serialized") => format!("{message} (from {o})"),
            _ => message,
        };
        let mut out = SpecError::new(
            file.as_deref(),
            (!key.is_empty()).then(|| key.join(".")),
            message,
        );
        out.hint = hint;
        out
    })
}

/// Keys of earlier dqaas versions that now live elsewhere: `(old, new)`.
const MOVED: [(&str, &str); 5] = [
    ("task.source_ratio", "task.chase.source_ratio"),
    ("task.target_ratio", "task.chase.target_ratio"),
    ("task.max_steps", "task.chase.max_steps"),
    ("demos.expert", "task.chase.expert"),
    ("demos.expert_steps", "task.chase.expert_steps"),
];

/// Where the key `path.field` moved, if it is one of [`MOVED`].
fn moved(path: &[String], field: &str) -> Option<&'static str> {
    let mut old = path.to_vec();
    if old.last().map(String::as_str) != Some(field) {
        old.push(field.to_string());
    }
    let old = old.join(".");
    MOVED.iter().find(|(o, _)| *o == old).map(|(_, n)| *n)
}

fn method_names() -> Vec<String> {
    MethodName::ALL
        .iter()
        .map(|m| m.as_str().to_string())
        .collect()
}

/// The candidate closest to `word` (case-insensitive), if it is close enough.
fn nearest(word: &str, candidates: &[String]) -> Option<String> {
    candidates
        .iter()
        .map(|c| {
            (
                strsim::jaro_winkler(&word.to_lowercase(), &c.to_lowercase()),
                c,
            )
        })
        .filter(|(score, _)| *score > 0.7)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.clone())
}

/// The 1-based line and column where `path` is set in a TOML text, found by following
/// `[table]` headers and (dotted) keys.
fn locate(text: &str, path: &[&str]) -> Option<(usize, usize)> {
    let mut table: Vec<String> = Vec::new();
    let clean = |s: &str| s.trim().trim_matches('"').trim_matches('\'').to_string();
    for (n, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        if let Some(header) = trimmed.strip_prefix('[') {
            let header = header.trim_start_matches('[');
            let end = header.find(']')?;
            table = header[..end].split('.').map(clean).collect();
            if table.iter().map(String::as_str).eq(path.iter().copied()) {
                return Some((n + 1, indent + 1));
            }
            continue;
        }
        let Some((lhs, _)) = trimmed.split_once('=') else {
            continue;
        };
        if trimmed.starts_with('#') {
            continue;
        }
        let mut full = table.clone();
        full.extend(lhs.split('.').map(clean));
        let matches_prefix = full.len() <= path.len()
            && full
                .iter()
                .map(String::as_str)
                .eq(path[..full.len()].iter().copied());
        if matches_prefix {
            return Some((n + 1, indent + 1));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_keys_under_headers_and_dotted() {
        let text =
            "name = \"x\"\n[loss]\nsup = 1\n[train]\nlr = 0.1\n[overrides.DQAS]\nloss.sup = 5\n";
        assert_eq!(locate(text, &["loss", "sup"]), Some((3, 1)));
        assert_eq!(locate(text, &["train", "lr"]), Some((5, 1)));
        assert_eq!(
            locate(text, &["overrides", "DQAS", "loss", "sup"]),
            Some((7, 1))
        );
        assert_eq!(locate(text, &["name"]), Some((1, 1)));
    }

    #[test]
    fn set_values_use_toml_syntax() {
        assert_eq!(parse_set("loss.sup=5").unwrap().1, toml::Value::Integer(5));
        assert_eq!(
            parse_set("a.b = [1, 2]")
                .unwrap()
                .1
                .as_array()
                .unwrap()
                .len(),
            2
        );
        assert_eq!(
            parse_set("demos.expert=scripted").unwrap().1,
            toml::Value::String("scripted".into())
        );
        assert!(parse_set("novalue").is_err());
    }
}
