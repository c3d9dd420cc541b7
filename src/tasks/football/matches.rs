//! A match folder of any format we read: SkillCorner's open data ([`super::tracking`]) or
//! a provider-neutral export ([`super::neutral`], told apart by its `meta.json`).

use super::neutral::{self, META_FILE};
use super::tracking::{self, Match, TrackingError};
use std::path::{Path, PathBuf};

/// Reads the match folder `dir`, whichever its format.
pub fn read_match(dir: &Path) -> Result<Match, TrackingError> {
    if dir.join(META_FILE).is_file() {
        return neutral::read_match(dir);
    }
    if !dir.is_dir() {
        return Err(TrackingError::file(
            dir,
            "not a directory; expected a SkillCorner open-data match directory or an exported match folder (meta.json and frames.csv.gz)".into(),
        ));
    }
    tracking::read_match(dir)
}

/// Reads several match folders (in parallel); the first error is returned.
pub fn read_matches(dirs: &[PathBuf]) -> Result<Vec<Match>, TrackingError> {
    use rayon::prelude::*;
    dirs.par_iter().map(|d| read_match(d)).collect()
}
