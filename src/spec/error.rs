//! What goes wrong in a spec, in the user's words: [`SpecError`] with the file, line and
//! column, key, what was expected and what was found, and the helpers that find those
//! (serde's type names made plain, a key's place in a file, the nearest valid name).

// A spec error is made at most once per command, on a cold path: carrying every piece of
// its location by value is worth more than a small `Result`.
#![allow(clippy::result_large_err)]

use crate::learn::method::MethodName;
use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with a spec, located as precisely as possible.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    /// The file the problem is in, when it comes from one.
    pub file: Option<PathBuf>,
    /// 1-based line and column of the key, when found.
    pub at: Option<(usize, usize)>,
    /// Where the value came from when that is not plainly `file`: `--set K=V`, an
    /// environment variable, a `[sweep]` entry or an `[overrides.M]` table.
    pub origin: Option<String>,
    /// The key path, e.g. `loss.sup`.
    pub key: Option<String>,
    /// What is wrong: what was expected and what was found.
    pub message: String,
    /// A suggestion, e.g. the nearest valid key.
    pub hint: Option<String>,
    /// The spec being loaded; named unless the problem is in that very file, so that a
    /// command given several specs says which one failed.
    pub spec: Option<PathBuf>,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.at) {
            (Some(p), Some((l, c))) => write!(f, "{}:{l}:{c}: ", p.display())?,
            (Some(p), None) => write!(f, "{}: ", p.display())?,
            _ => {}
        }
        if let Some(o) = &self.origin {
            write!(f, "{o}: ")?;
        }
        if let Some(k) = &self.key {
            write!(f, "key `{k}`: ")?;
        }
        f.write_str(&self.message)?;
        match &self.spec {
            Some(s) if self.file.as_ref() != Some(s) => write!(f, "\n  in spec {}", s.display())?,
            _ => {}
        }
        if let Some(h) = &self.hint {
            write!(f, "\n  hint: {h}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecError {}

impl SpecError {
    /// An error about the whole of `file` (or of no file).
    pub(super) fn new(file: Option<&Path>, key: Option<String>, message: String) -> Self {
        Self {
            file: file.map(Path::to_path_buf),
            at: None,
            origin: None,
            key,
            message,
            hint: None,
            spec: None,
        }
    }

    pub(super) fn with_hint(mut self, hint: Option<String>) -> Self {
        self.hint = hint;
        self
    }
}

/// serde's name of an expected type in the words of a spec: no Rust type names.
pub(super) fn plain_type(expected: &str) -> String {
    match expected {
        "f32" | "f64" => "a number".into(),
        "u8" | "u16" | "u32" | "u64" | "u128" | "usize" => "a whole number >= 0".into(),
        "i8" | "i16" | "i32" | "i64" | "i128" | "isize" => "a whole number".into(),
        "a boolean" => "true or false".into(),
        "a sequence" => "a list".into(),
        "a map" => "a table".into(),
        s if s.starts_with("struct ") => "a table".into(),
        s if s.contains("variant") || s.starts_with("enum ") => "a name (a string)".into(),
        s => s.into(),
    }
}

/// A found value as a spec would write it.
pub(super) fn plain_actual(actual: &figment::error::Actual) -> String {
    use figment::error::Actual;
    match actual {
        Actual::Bool(v) => v.to_string(),
        Actual::Unsigned(v) => v.to_string(),
        Actual::Signed(v) => v.to_string(),
        Actual::Float(v) => v.to_string(),
        Actual::Str(s) => format!("the string {s:?}"),
        Actual::Seq => "a list".into(),
        Actual::Map => "a table".into(),
        other => other.to_string(),
    }
}

pub(super) fn syntax_error(file: &Path, text: &str, e: &toml::de::Error) -> SpecError {
    let mut out = SpecError::new(Some(file), None, format!("invalid TOML: {}", e.message()));
    out.at = e.span().map(|s| line_col(text, s.start));
    out
}

pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// Keys of earlier dqaas versions that now live elsewhere: `(old, new)`.
pub(super) const MOVED: [(&str, &str); 5] = [
    ("task.source_ratio", "task.chase.source_ratio"),
    ("task.target_ratio", "task.chase.target_ratio"),
    ("task.max_steps", "task.chase.max_steps"),
    ("demos.expert", "task.chase.expert"),
    ("demos.expert_steps", "task.chase.expert_steps"),
];

/// Where the key `path.field` moved, if it is one of [`MOVED`].
pub(super) fn moved(path: &[String], field: &str) -> Option<&'static str> {
    let mut old = path.to_vec();
    if old.last().map(String::as_str) != Some(field) {
        old.push(field.to_string());
    }
    let old = old.join(".");
    MOVED.iter().find(|(o, _)| *o == old).map(|(_, n)| *n)
}

pub(super) fn method_names() -> Vec<String> {
    MethodName::ALL
        .iter()
        .map(|m| m.as_str().to_string())
        .collect()
}

/// The candidate closest to `word` (case-insensitive), if it is close enough.
pub fn nearest(word: &str, candidates: &[String]) -> Option<String> {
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
pub(super) fn locate(text: &str, path: &[&str]) -> Option<(usize, usize)> {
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
        // A comment's left-hand side starts with `#`, which no key does: it never matches.
        let Some((lhs, _)) = trimmed.split_once('=') else {
            continue;
        };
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
    use figment::error::Actual;

    fn error() -> SpecError {
        SpecError::new(None, None, "expected a number, found a list".into())
    }

    #[test]
    fn an_error_reads_file_line_origin_key_message_spec_and_hint_in_that_order() {
        let mut e = error();
        assert_eq!(e.to_string(), "expected a number, found a list");
        e.file = Some("base.toml".into());
        assert_eq!(e.to_string(), "base.toml: expected a number, found a list");
        e.at = Some((3, 7));
        e.origin = Some("--set train.lr=x".into());
        e.key = Some("train.lr".into());
        assert_eq!(
            e.to_string(),
            "base.toml:3:7: --set train.lr=x: key `train.lr`: expected a number, found a list"
        );
        // The spec is named only when the problem is in another file.
        e.spec = Some("base.toml".into());
        assert!(!e.to_string().contains("in spec"));
        e.spec = Some("child.toml".into());
        e = e.with_hint(Some("write a number".into()));
        assert_eq!(
            e.to_string(),
            "base.toml:3:7: --set train.lr=x: key `train.lr`: expected a number, found a list\n  in spec child.toml\n  hint: write a number"
        );
        // A place without a file is not printed (there is nothing to place it in).
        let mut e = error();
        e.at = Some((1, 1));
        e.spec = Some("child.toml".into());
        assert_eq!(
            e.to_string(),
            "expected a number, found a list\n  in spec child.toml"
        );
    }

    #[test]
    fn serde_types_and_found_values_read_as_a_spec_writes_them() {
        for (rust, plain) in [
            ("f32", "a number"),
            ("f64", "a number"),
            ("u8", "a whole number >= 0"),
            ("u64", "a whole number >= 0"),
            ("usize", "a whole number >= 0"),
            ("i32", "a whole number"),
            ("isize", "a whole number"),
            ("a boolean", "true or false"),
            ("a sequence", "a list"),
            ("a map", "a table"),
            ("struct Train", "a table"),
            ("enum TaskKind", "a name (a string)"),
            ("one of the variants", "a name (a string)"),
            ("a path", "a path"),
        ] {
            assert_eq!(plain_type(rust), plain, "{rust}");
        }
        for (actual, plain) in [
            (Actual::Bool(true), "true"),
            (Actual::Unsigned(7), "7"),
            (Actual::Signed(-5), "-5"),
            (Actual::Float(0.5), "0.5"),
            (Actual::Str("five".into()), "the string \"five\""),
            (Actual::Seq, "a list"),
            (Actual::Map, "a table"),
            (Actual::Unit, "unit"),
        ] {
            assert_eq!(plain_actual(&actual), plain, "{actual:?}");
        }
    }

    #[test]
    fn offsets_are_one_based_lines_and_columns() {
        let text = "ab\ncde\n";
        assert_eq!(line_col(text, 0), (1, 1));
        assert_eq!(line_col(text, 1), (1, 2));
        assert_eq!(line_col(text, 3), (2, 1));
        assert_eq!(line_col(text, 5), (2, 3));
        // Past the end: the end.
        assert_eq!(line_col(text, 99), (3, 1));
    }

    #[test]
    fn a_syntax_error_is_placed_where_toml_stops() {
        let text = "name = \"x\"\n[loss\n";
        let err = toml::from_str::<toml::Table>(text).unwrap_err();
        let e = syntax_error(Path::new("bad.toml"), text, &err);
        assert_eq!(e.file.as_deref(), Some(Path::new("bad.toml")));
        assert_eq!(e.at.map(|(line, _)| line), Some(2));
        assert!(e.message.starts_with("invalid TOML: "), "{}", e.message);
        assert_eq!((e.key, e.hint, e.origin), (None, None, None));
    }

    #[test]
    fn moved_keys_are_found_with_or_without_the_field_in_the_path() {
        let path = |p: &[&str]| p.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            moved(&path(&["task"]), "source_ratio"),
            Some("task.chase.source_ratio")
        );
        assert_eq!(
            moved(&path(&["task", "max_steps"]), "max_steps"),
            Some("task.chase.max_steps")
        );
        assert_eq!(
            moved(&path(&["demos"]), "expert_steps"),
            Some("task.chase.expert_steps")
        );
        assert_eq!(moved(&path(&["demos"]), "episodes"), None);
        assert_eq!(moved(&path(&["train"]), "source_ratio"), None);
    }

    #[test]
    fn the_nearest_name_ignores_case_and_needs_to_be_close() {
        let names: Vec<String> = ["pretrain_updates", "target_steps", "lr"]
            .map(String::from)
            .to_vec();
        assert_eq!(
            nearest("pretrain_update", &names).as_deref(),
            Some("pretrain_updates")
        );
        assert_eq!(
            nearest("TARGET_STEP", &names).as_deref(),
            Some("target_steps")
        );
        assert_eq!(nearest("zzzz", &names), None);
        assert_eq!(nearest("x", &[]), None);
        assert!(method_names().contains(&"DQAAS".to_string()));
        assert_eq!(method_names().len(), MethodName::ALL.len());
    }

    #[test]
    fn keys_are_located_under_headers_dotted_keys_and_indents() {
        let text = "name = \"x\"\n# train.lr = 9\n[train]\n  lr = 0.1\n[[sweep.zip]]\n\"train.lr\" = [1]\n[overrides.DQAS]\n";
        assert_eq!(locate(text, &["train", "lr"]), Some((4, 3)));
        assert_eq!(locate(text, &["train"]), Some((3, 1)));
        assert_eq!(locate(text, &["sweep", "zip", "train", "lr"]), Some((6, 1)));
        assert_eq!(locate(text, &["overrides", "DQAS"]), Some((7, 1)));
        // A key under a dotted key's table is found at the dotted key.
        assert_eq!(
            locate("loss = { sup = 1 }\n", &["loss", "sup"]),
            Some((1, 1))
        );
        assert_eq!(locate(text, &["train", "gamma"]), None);
        assert_eq!(locate(text, &["seeds"]), None);
        // A header that never closes ends the search.
        assert_eq!(locate("[train\nlr = 1\n", &["lr"]), None);
    }
}
