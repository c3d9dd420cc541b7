//! Trajectories read from CSV files: one row per time step, one column per dimension,
//! an optional header row.

use std::path::Path;

/// A trajectory loaded from a file: `len` rows of `dim` values, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Row-major values.
    pub values: Vec<f64>,
    /// Values per row.
    pub dim: usize,
}

impl Trajectory {
    /// The trajectory as a DTW series.
    pub fn series(&self) -> crate::dtw::Series<'_> {
        crate::dtw::Series::new(&self.values, self.dim)
    }

    /// Number of rows (time steps).
    pub fn len(&self) -> usize {
        self.values.len() / self.dim
    }

    /// True when there is no row.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

/// A problem with a trajectory file, phrased for the user: file, line, what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CsvError(pub String);

/// Reads a numeric CSV trajectory. A first row without any number is taken as a header.
/// Every other row must have as many finite numbers as the first data row.
pub fn read_csv(path: &Path) -> Result<Trajectory, CsvError> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CsvError(format!("{name}: cannot read the file: {e}")))?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut values = Vec::new();
    let mut dim: Option<(usize, u64)> = None;
    for (k, record) in reader.records().enumerate() {
        let record = record.map_err(|e| CsvError(format!("{name}: {e}")))?;
        let line = record.position().map_or(k as u64 + 1, |p| p.line());
        if record.iter().all(|f| f.is_empty()) {
            continue;
        }
        let is_header = k == 0 && record.iter().all(|f| f.parse::<f64>().is_err());
        if is_header {
            continue;
        }
        match dim {
            None => dim = Some((record.len(), line)),
            Some((d, first)) if d != record.len() => {
                return Err(CsvError(format!(
                    "{name}:{line}: {} columns, but line {first} has {d}; every row needs the same number of columns",
                    record.len()
                )))
            }
            Some(_) => {}
        }
        for (col, field) in record.iter().enumerate() {
            match field.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => {
                    return Err(CsvError(format!(
                        "{name}:{line}: column {}: expected a finite number, found {field:?}",
                        col + 1
                    )))
                }
            }
        }
    }
    match dim {
        Some((dim, _)) => Ok(Trajectory { values, dim }),
        None => Err(CsvError(format!(
            "{name}: no data rows; expected one row of numbers per time step"
        ))),
    }
}
