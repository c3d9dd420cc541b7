//! Sweep expansion: `[sweep]` lists are crossed (cartesian product); each
//! `[[sweep.zip]]` group's lists, of equal length, vary together and are crossed with
//! the rest.
//!
//! ```toml
//! [sweep]
//! "loss.sup" = [0.0, 1.0, 10.0]      # 3 values
//! [[sweep.zip]]
//! "task.target_ratio" = [1.0, 1.1]   # varied together with
//! "train.lr" = [1e-3, 5e-4]          # this list
//! ```
//! gives 3 x 2 = 6 points. Keys may be quoted dotted paths or nested tables.

/// One sweep point: the values it sets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Point {
    /// `(key path, value)` pairs, in a stable order.
    pub assignments: Vec<(String, toml::Value)>,
}

impl Point {
    /// A short label, e.g. `loss.sup=1, train.lr=0.001` (empty without a sweep).
    pub fn label(&self) -> String {
        self.assignments
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Flattens nested tables into `(dotted path, list)`; errors name the key.
fn axes(
    prefix: &str,
    table: &toml::Table,
    out: &mut Vec<(String, Vec<toml::Value>)>,
) -> Result<(), (String, String)> {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Array(list) if !list.is_empty() => out.push((key, list.clone())),
            toml::Value::Array(_) => {
                return Err((
                    format!("sweep.{key}"),
                    "expected a non-empty list of values, found []".into(),
                ))
            }
            toml::Value::Table(t) => axes(&key, t, out)?,
            other => {
                return Err((
                    format!("sweep.{key}"),
                    format!("expected a list of values to sweep over, found {other}"),
                ))
            }
        }
    }
    Ok(())
}

/// Checks that no key of `axes` is in `seen` (then adds them): a quoted `"loss.sup"`, a
/// nested `[sweep.loss]` table's `sup` and `--set sweep.loss.sup=...` are the same key, and
/// giving it twice would cross the key with itself.
fn once_each(
    axes: &[(String, Vec<toml::Value>)],
    table: &str,
    seen: &mut Vec<String>,
) -> Result<(), (String, String)> {
    for (key, _) in axes {
        if seen.contains(key) {
            return Err((
                format!("{table}.{key}"),
                format!(
                    "the sweep key `{key}` is given twice (a quoted \"{key}\", a nested table, \
                     a [[sweep.zip]] group or --set sweep.{key}=... all name it); give its values once"
                ),
            ));
        }
        seen.push(key.clone());
    }
    Ok(())
}

/// A sweep error: the key and what is wrong.
pub type SweepError = (String, String);

/// One axis of a sweep: its assignment sets (a plain list: one assignment each; a
/// `[[sweep.zip]]` group: one assignment per list each).
type Axis = Vec<Vec<(String, toml::Value)>>;

/// How many points a `[sweep]` table has, and how many values each axis contributes
/// (`(first key, size)`), without expanding it.
pub fn count(sweep: &toml::Table) -> Result<(u128, Vec<(String, usize)>), SweepError> {
    let sets = sweep_axes(sweep)?;
    let sizes: Vec<(String, usize)> = sets
        .iter()
        .map(|a| {
            let key = a.first().and_then(|set| set.first());
            (key.map_or(String::new(), |kv| kv.0.clone()), a.len())
        })
        .collect();
    let total = sizes
        .iter()
        .fold(1u128, |n, (_, s)| n.saturating_mul(*s as u128));
    Ok((total, sizes))
}

/// All points of a `[sweep]` table (one empty point when there is none).
pub fn points(sweep: &toml::Table) -> Result<Vec<Point>, (String, String)> {
    let sets = sweep_axes(sweep)?;
    let mut out = vec![Point::default()];
    for axis in sets {
        out = out
            .into_iter()
            .flat_map(|p| {
                axis.iter().map(move |set| {
                    let mut q = p.clone();
                    q.assignments.extend(set.iter().cloned());
                    q
                })
            })
            .collect();
    }
    Ok(out)
}

/// The axes of a `[sweep]` table, checked (keys given once, zip lists of equal length).
fn sweep_axes(sweep: &toml::Table) -> Result<Vec<Axis>, (String, String)> {
    let mut rest = sweep.clone();
    let zip = rest.remove("zip");
    let mut grid = Vec::new();
    axes("", &rest, &mut grid)?;
    let mut seen: Vec<String> = Vec::new();
    once_each(&grid, "sweep", &mut seen)?;
    // Every axis is a list of assignment sets; a plain list gives one assignment each.
    let mut sets: Vec<Axis> = grid
        .into_iter()
        .map(|(k, vs)| vs.into_iter().map(|v| vec![(k.clone(), v)]).collect())
        .collect();
    if let Some(zip) = zip {
        let groups = zip.as_array().ok_or_else(|| {
            (
                "sweep.zip".to_string(),
                "expected [[sweep.zip]] tables".to_string(),
            )
        })?;
        for (g, group) in groups.iter().enumerate() {
            let table = group.as_table().ok_or_else(|| {
                (
                    "sweep.zip".to_string(),
                    format!("group {} is not a table", g + 1),
                )
            })?;
            let mut lists = Vec::new();
            axes("", table, &mut lists)?;
            once_each(&lists, "sweep.zip", &mut seen)?;
            let len = lists.first().map_or(0, |l| l.1.len());
            if let Some((k, l)) = lists.iter().find(|l| l.1.len() != len) {
                return Err((
                    format!("sweep.zip.{k}"),
                    format!(
                        "zip group {} needs lists of equal length: {} has {}, the first has {len}",
                        g + 1,
                        k,
                        l.len()
                    ),
                ));
            }
            sets.push(
                (0..len)
                    .map(|i| {
                        lists
                            .iter()
                            .map(|(k, vs)| (k.clone(), vs[i].clone()))
                            .collect()
                    })
                    .collect(),
            );
        }
    }
    Ok(sets)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartesian_and_zip() {
        let t: toml::Table = toml::from_str(
            r#"
            "loss.sup" = [0.0, 1.0, 10.0]
            [[zip]]
            "task.target_ratio" = [1.0, 1.1]
            train.lr = [1e-3, 5e-4]
            "#,
        )
        .unwrap();
        let p = points(&t).unwrap();
        assert_eq!(p.len(), 6);
        assert_eq!(
            p[0].label(),
            "loss.sup=0.0, task.target_ratio=1.0, train.lr=0.001"
        );
        assert_eq!(
            p[5].label(),
            "loss.sup=10.0, task.target_ratio=1.1, train.lr=0.0005"
        );
    }

    #[test]
    fn no_sweep_is_one_point_and_bad_zip_is_an_error() {
        assert_eq!(points(&toml::Table::new()).unwrap(), vec![Point::default()]);
        let t: toml::Table = toml::from_str("[[zip]]\na = [1, 2]\nb = [1]\n").unwrap();
        assert!(points(&t).unwrap_err().1.contains("equal length"));
    }

    #[test]
    fn a_key_given_twice_in_any_spelling_is_an_error() {
        for text in [
            "\"loss.sup\" = [1.0]\n[loss]\nsup = [2.0]\n",
            "\"loss.sup\" = [1.0]\n[[zip]]\n\"loss.sup\" = [2.0]\n",
        ] {
            let t: toml::Table = toml::from_str(text).unwrap();
            let (key, msg) = points(&t).unwrap_err();
            assert!(
                key.ends_with("loss.sup") && msg.contains("given twice"),
                "{key}: {msg}"
            );
        }
    }
}
