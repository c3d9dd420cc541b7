//! The spec keys' reference, read from the tables of `docs/specs.md` (compiled in), so
//! `dqaas keys` and the documentation never disagree: one row per key, with its default
//! and meaning.

/// The reference document.
const SPECS_MD: &str = include_str!("../../docs/specs.md");

/// One documented key.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyDoc {
    /// Full dotted key, e.g. `train.lr`.
    pub key: String,
    /// The default as the docs write it.
    pub default: String,
    /// What it means.
    pub meaning: String,
}

/// Every documented key whose dotted name starts with `prefix`, in the docs' order.
pub fn keys(prefix: &str) -> Vec<KeyDoc> {
    SPECS_MD
        .lines()
        .filter_map(row)
        .flatten()
        .filter(|k| k.key.starts_with(prefix))
        .collect()
}

/// The keys of a table row `` | `a.b` / `c` | `1` / `2` | meaning | ``: a row naming
/// several keys names the later ones by their last part, and gives one default each
/// (or one for all).
fn row(line: &str) -> Option<Vec<KeyDoc>> {
    let cells: Vec<&str> = line.strip_prefix("| `")?.splitn(3, " | ").collect();
    let [names, default, meaning] = cells[..] else {
        return None;
    };
    let meaning = meaning.trim_end_matches(" |").trim_end_matches('|').trim();
    let names: Vec<&str> = names.split(" / ").map(|n| n.trim_matches('`')).collect();
    let defaults: Vec<&str> = default.split(" / ").collect();
    let first = names[0];
    let section = first.rsplit_once('.').map_or("", |(s, _)| s);
    Some(
        names
            .iter()
            .enumerate()
            .map(|(i, name)| KeyDoc {
                key: if i == 0 || section.is_empty() {
                    (*name).to_string()
                } else {
                    format!("{section}.{name}")
                },
                default: defaults
                    .get(if defaults.len() == names.len() { i } else { 0 })
                    .map_or(default, |d| d)
                    .trim()
                    .to_string(),
                meaning: meaning.to_string(),
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_of_several_keys_expand_with_their_own_defaults() {
        let ks = keys("cds.epsilon");
        let names: Vec<&str> = ks.iter().map(|k| k.key.as_str()).collect();
        assert_eq!(
            names,
            [
                "cds.epsilon_start",
                "cds.epsilon_end",
                "cds.epsilon_decay_steps"
            ]
        );
        assert_eq!(ks[1].default, "`0.05`");
        assert!(keys("train.lr").iter().any(|k| k.key == "train.lr"));
        assert!(keys("no.such").is_empty());
    }
}

#[cfg(test)]
mod complete {
    use super::keys;

    fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(&key, v, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }

    /// Every key a resolved spec has, for every task, is in the reference.
    #[test]
    fn every_key_of_a_resolved_spec_is_documented() {
        let documented: Vec<String> = keys("").into_iter().map(|k| k.key).collect();
        let mut missing = Vec::new();
        for spec in [
            "experiments/quickstart.toml",
            "experiments/football_4vs8_quick.toml",
        ] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(spec);
            let loaded = crate::spec::load::load(Some(&path), &[]).unwrap();
            let v = toml::Value::try_from(&loaded.spec).unwrap();
            let mut all = Vec::new();
            leaves("", &v, &mut all);
            for k in all {
                let general = k.starts_with("overrides.") || k.starts_with("sweep.");
                if !general && !documented.contains(&k) && !missing.contains(&k) {
                    missing.push(k);
                }
            }
        }
        assert!(missing.is_empty(), "not in docs/specs.md: {missing:?}");
    }
}
